"""What a simulated sweep will do, checked before any work: every value the simulator would refuse in a
work unit (:func:`check_config`), its size and time (:func:`estimate_generation`) and the limits it must
stay within (:func:`check_limits`). :func:`gearml.datasets.generation.run_generation` calls all three
before it makes a work folder, so a refused config leaves nothing behind.

The checks use the simulator's public API (``SimulationOptions``, ``OperatingCondition``,
``check_sampling``, ``choose_substeps``, ``stable_substeps``, ``MAX_STEPS``, ``check_crack_level``) on the
gear sets and options the work units themselves use (``generation.state_gearset``,
``generation._options_kwargs``): a change of how units build them changes what is checked.
"""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass
from pathlib import Path

from gearml.errors import InputError

from .budget import MemoryBudget, array_bytes, format_bytes
from .config import GenerationConfig, damage_states, load_machine_of, n_units, records_per_unit


def _unit_parts():
    """How work units build their gear set and options (imported lazily: generation imports this)."""
    from . import generation

    return generation.state_gearset, generation._options_kwargs


def _check_states(config: GenerationConfig, state_gearset) -> list:
    """The gear sets of the sweep's damage states that bound its cost (``InputError`` naming the key for
    what the physics refuses): the paper preset's healthy and deepest crack, every crack level checked;
    every state of a machine, each damage checked and built."""
    from gearml.physics.damage import check_damage, parse_damage
    from gearml.physics.presets import check_crack_level

    states = damage_states(config)
    if config.machine is None:
        overrides = f"[gearset] {sorted(config.gearset)}"
        try:
            healthy = state_gearset(config, states[0])
        except (TypeError, ValueError) as exc:
            raise InputError(f"config {overrides}: {exc}") from None
        levels = [s.crack_level for s in states]
        try:  # a deeper crack leaves less material: if the deepest builds, every level does
            check_crack_level(levels[-1], **config.gearset)
        except ValueError:
            for level in levels:  # the first one refused, with the physics' message
                try:
                    check_crack_level(level, **config.gearset)
                except ValueError as exc:
                    raise InputError(f"config grid.crack_levels: {exc}") from None
        chosen = [states[0]] if len(states) == 1 else [states[0], states[-1]]
        return [healthy] + [state_gearset(config, s) for s in chosen[1:]]
    machine = load_machine_of(config.machine)
    where = f"config machine {machine.name!r}"
    if machine.motor is None or machine.load_shaft is None:
        missing = "[motor]" if machine.motor is None else "load_shaft"
        raise InputError(
            f"{where} ({config.machine}) has no {missing}: it can be analysed (gearml modal) but not "
            "simulated; add its drive ([motor] stiffness_nm_per_rad) and load_shaft"
        )
    try:
        machine.gearbox.check_speed(_speed_span(config))
    except InputError as exc:
        raise InputError(f"config grid.speeds_rpm (with the speed scatter of 3 std): {exc}") from None
    out = []
    for i, state in enumerate(states):
        try:
            for damage in parse_damage(state.damage):
                check_damage(machine, damage)
            out.append(state_gearset(config, state))
        except (TypeError, ValueError) as exc:
            raise InputError(f"config grid.damage[{i}] {state.damage!r} on {where}: {exc}") from None
    return out


def _speed_span(config: GenerationConfig) -> list[float]:
    """The slowest and the fastest input speed of the sweep's units (nominal ± 3σ scatter, ripple)."""
    sc = config.scatter
    spread = 3.0 * sc.speed_std_fraction
    ripple = sc.speed_fluctuation_fraction
    low = min(config.grid.speeds_rpm) * (1.0 - spread) * (1.0 - ripple)
    return [low, max(config.grid.speeds_rpm) * (1.0 + spread) * (1.0 + ripple)]


def check_config(config: GenerationConfig) -> int:
    """Everything the simulator would refuse in a work unit, checked once before any work, with the
    simulator's public checks (``ValueError``/``InputError`` naming the config key): the ``[gearset]``
    overrides (the gear set built once) and ``[simulation]`` overrides (the units' own options), every
    crack level (:func:`gearml.physics.presets.check_crack_level`) or, for a machine, every damage state
    (:func:`gearml.physics.damage.check_damage`, its model built: a gear without tooth geometry, damage on
    a constant-stiffness mesh), its drive and load, the speeds against its range,
    ``recording.channels`` against the gear set's sensors and tachometer, and at the sweep's fastest
    condition (the largest speed with its 3σ scatter and ripple) the sampling rate against the mesh
    frequencies (``check_sampling``) and the tachometer's pulses, and the steps a recording takes
    (``choose_substeps``: at most ``MAX_STEPS``); a ``[simulation] substeps`` below the multistep
    scheme's margin-free stability bound of any of those gear sets is refused (its recordings diverge or
    are several % off: the physics only warns, a dataset would store them as the simulator's answer).
    Returns the steps of one recording at the fastest condition (for :func:`estimate_generation`)."""
    import warnings

    from gearml.physics import simulate as sim
    from gearml.physics.tachometer import check_rate

    state_gearset, _options_kwargs = _unit_parts()
    gearsets = _check_states(config, state_gearset)
    gearset = gearsets[0]
    where = f"[simulation] {sorted(config.simulation)}" if config.simulation else "[recording]"
    try:
        options = sim.SimulationOptions(**_options_kwargs(config, phase_seed=0))
    except (TypeError, ValueError) as exc:
        raise InputError(f"config {where}: {exc}") from None
    tach = gearset.tachometer
    sensors = sorted([sensor.name for sensor in gearset.sensor_list] + ([tach.channel] if tach else []))
    unknown = [c for c in config.recording.channels if c not in sensors]
    if unknown:
        raise InputError(
            f"config recording.channels: {unknown} are not sensors of the simulation; sensors: {sensors}"
        )
    sc = config.scatter
    fastest = _speed_span(config)[1] / (1.0 + sc.speed_fluctuation_fraction)  # the units clip at 3σ
    condition = sim.OperatingCondition(
        speed_rpm=fastest,
        load_nm=max(config.grid.loads_nm),
        speed_fluctuation=sc.speed_fluctuation_fraction,
        speed_fluctuation_hz=sc.speed_fluctuation_hz if sc.speed_fluctuation_fraction > 0 else 0.0,
    )
    try:
        sim.check_sampling(gearset, condition, options)
    except InputError as exc:
        raise InputError(
            f"config recording.fs_hz: {exc} (in a dataset config: [simulation] allow_aliasing = true)"
        ) from None
    if tach is not None and tach.channel in config.recording.channels:
        try:
            check_rate(tach, condition.speed_hz, condition.speed_fluctuation, options.fs_hz)
        except InputError as exc:
            raise InputError(f"config recording.fs_hz: {exc}") from None
    n_out = (
        int(round(options.transient_s * options.fs_hz))
        + int(round(options.duration_s * options.fs_hz))
        + sim.DECIMATION_TAIL_SAMPLES
    )
    steps = 0
    for model in gearsets:  # the stiffest and the softest gear set (every state of a machine)
        if options.substeps is not None:
            stable = sim.stable_substeps(model, options.fs_hz, 1.0)
            if options.substeps < stable:
                raise InputError(
                    f"config [simulation] substeps={options.substeps} is below {stable}, the fewest at which "
                    f"the multistep scheme is stable on the modes of gear set {model.name!r} at "
                    f"fs_hz={options.fs_hz:g}: its recordings would diverge or be several % off; leave "
                    f"substeps out (the simulator chooses) or give at least {stable}"
                )
            substeps = int(options.substeps)
        else:
            try:
                with warnings.catch_warnings():  # the units warn themselves (a shortened step)
                    warnings.simplefilter("ignore", RuntimeWarning)
                    substeps = sim.choose_substeps(model, condition, options)
            except InputError as exc:
                raise InputError(
                    f"config (recording.fs_hz={options.fs_hz:g}, duration_s, grid.speeds_rpm up to "
                    f"{max(config.grid.speeds_rpm):g} with scatter): {exc}"
                ) from None
        steps = max(steps, substeps * n_out)
    if steps > sim.MAX_STEPS:
        raise InputError(
            f"config: a recording of {config.recording.duration_s:g} s (+ the transient) at "
            f"fs_hz={options.fs_hz:g} with {options.substeps} substeps takes {steps:.3g} steps, more than "
            f"the simulator's limit of {sim.MAX_STEPS:.0e} (gearml.physics.simulate.MAX_STEPS): shorten "
            "duration_s, lower fs_hz or leave substeps out"
        )
    return steps


SECONDS_PER_RECORDING = 0.02
"""Set-up, decimation and storing of one simulated recording, CPU s (``bench_dataset``: 0.061 CPU s per
recording of 214,320 steps, of which the compiled loop takes 0.04 s)."""
SECONDS_PER_STEP = 1.9e-7
"""The compiled loop's cost per step and recording, CPU s (``bench_simulate``'s profile: 186 ns per step
in a batch of 8 on the shared 2-core machine; the machine's runs vary by 15-30 %)."""
MAX_ESTIMATED_HOURS = 2.0
"""A generation estimated to take longer (wall time on its workers) is refused unless confirmed
(``allow_large=True``, ``--allow-large``)."""
SENSOR_BYTES_PER_STEP = 8
"""The simulator keeps every sensor at every step of a batch until it decimates (float64)."""
BYTES_PER_UNIT = 4096
"""Python objects of one unit beside its records (the unit, its result, its metadata rows), bytes."""


@dataclass(frozen=True)
class GenerationEstimate:
    """Size and time of a generation, known before it starts (:func:`estimate_generation`).

    ``signal_bytes``: the records (float64); ``memory_bytes``: the most the run holds at once (the
    finished units' records, the HDF5 file built from them, the simulation batches in flight);
    ``disk_bytes``: the most it stores at once (the work units, uncompressed, and the final
    ``signals.h5``, at most the samples' size); ``time_s``: wall time on ``workers`` from
    :data:`SECONDS_PER_RECORDING` and :data:`SECONDS_PER_STEP`, for the units still to compute.
    """

    n_recordings: int
    n_todo: int
    n_records: int
    n_samples: int
    n_channels: int
    steps_per_recording: int
    signal_bytes: int
    memory_bytes: int
    disk_bytes: int
    time_s: float
    workers: int

    def describe(self) -> str:
        """One line: what will be generated, how large, how long."""
        todo = "" if self.n_todo == self.n_recordings else f" ({self.n_todo} to simulate)"
        return (
            f"{self.n_recordings} recordings{todo} -> {self.n_records} records × {self.n_samples} samples × "
            f"{self.n_channels} channel(s): {format_bytes(self.signal_bytes)} of signals, up to "
            f"{format_bytes(self.memory_bytes)} in memory and {format_bytes(self.disk_bytes)} on disk"
            + (
                f"; about {_duration(self.time_s)} on {self.workers} worker(s)"
                if self.steps_per_recording
                else ""
            )
        )


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s" if seconds >= 10 else f"{seconds:.2g} s"
    if seconds < 2 * 3600:
        return f"{seconds / 60:.0f} min"
    if seconds < 3 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.3g} days"


def estimate_generation(
    config: GenerationConfig,
    workers: int = 1,
    batch_size: int | None = None,
    n_done: int = 0,
    steps_per_recording: int | None = None,
) -> GenerationEstimate:
    """The :class:`GenerationEstimate` of ``config`` on ``workers`` threads with ``n_done`` units already
    stored, counted without building the units (a 2.4-PB grid is a product of list lengths);
    ``steps_per_recording`` from :func:`check_config` (run here when None; 0 counts the records alone,
    without the simulator's cost and memory); ``batch_size``: units per task
    (default ``generation.DEFAULT_BATCH_SIZE``)."""
    from .generation import DEFAULT_BATCH_SIZE

    batch_size = DEFAULT_BATCH_SIZE if batch_size is None else batch_size
    state_gearset, _ = _unit_parts()
    steps = check_config(config) if steps_per_recording is None else int(steps_per_recording)
    n = n_units(config)
    todo = max(n - n_done, 0)
    per_unit = records_per_unit(config)
    channels = len(config.recording.channels)
    signal = array_bytes(n * per_unit, config.record_samples, channels)
    in_flight = 0
    if steps:  # the simulation batches in flight (steps 0: a first count of the records alone)
        n_sensors = len(state_gearset(config, damage_states(config)[0]).sensor_list)
        batch = max(1, min(batch_size, math.ceil(todo / max(workers, 1)) if todo else 1))
        in_flight = min(workers, max(todo, 1)) * batch * steps * n_sensors * SENSOR_BYTES_PER_STEP
    memory = 2 * signal + in_flight + n * BYTES_PER_UNIT
    disk = 2 * signal + n * (BYTES_PER_UNIT + per_unit * 64)
    seconds = todo * (SECONDS_PER_RECORDING + SECONDS_PER_STEP * steps) / max(workers, 1)
    return GenerationEstimate(
        n, todo, n * per_unit, config.record_samples, channels, steps, signal, memory, disk, seconds, workers
    )


def _free_disk_bytes(folder: Path) -> int:
    """Free bytes of the file system holding ``folder`` (or its nearest existing parent)."""
    folder = folder.absolute()
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return shutil.disk_usage(folder).free


def check_limits(
    config: GenerationConfig,
    estimate: GenerationEstimate,
    root: Path,
    budget: MemoryBudget,
    allow_large: bool,
) -> None:
    """Refuse, before any work, a generation above its limits: more memory than the run's ``budget``
    (:class:`~gearml.errors.MemoryBudgetError` naming ``--max-memory-gb``), and unless ``allow_large``
    (``--allow-large``) more than :data:`MAX_ESTIMATED_HOURS` or more disk than is free."""
    what = f"dataset {config.name!r}: {estimate.describe()}"
    budget.check(estimate.memory_bytes, what)
    if allow_large:
        return
    if estimate.time_s > MAX_ESTIMATED_HOURS * 3600:
        raise InputError(
            f"{what}: longer than the {MAX_ESTIMATED_HOURS:g} h a generation may take unasked; confirm with "
            "--allow-large (allow_large=True), add workers (--workers, --scheduler), or shrink the sweep"
        )
    free = _free_disk_bytes(root)
    if estimate.disk_bytes > free:
        _check_writable(root)  # /proc/x: "0 B free" is not what is wrong
        raise InputError(
            f"{what}: {format_bytes(free)} are free on the disk of {root}; free space, choose another "
            "--datasets-dir, or confirm with --allow-large (allow_large=True) if the samples compress well"
        )


def _check_writable(root: Path) -> None:
    """:class:`InputError` when no folder can be made where ``root`` would be (a folder made and removed
    at once in its nearest existing parent)."""
    import tempfile

    parent = root.absolute()
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    try:
        tempfile.TemporaryDirectory(dir=parent).cleanup()
    except OSError as exc:
        raise InputError(
            f"--datasets-dir {root}: no folder can be made in {parent} ({exc.strerror or exc}); choose "
            "another --datasets-dir"
        ) from exc
