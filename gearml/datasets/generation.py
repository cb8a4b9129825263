"""Simulated datasets: a sweep of the simulator over crack level, load, speed and noise, cut into records.

Every grid point × repeat is one *work unit* = one simulated recording, cut into equal records that keep
the unit's ``recording_id``. Units are seeded from ``numpy.random.SeedSequence(seed, spawn_key=(index,))``
so the result does not depend on the order or place they run (local worker threads or a Dask cluster).
Finished units are stored as they complete in ``datasets/.<name>.partial-<hash>/units/`` (each written
under a temporary name and renamed), so an interrupted run resumes where it stopped; the dataset is then
assembled and renamed into ``datasets/<name>/`` in one step. A dataset whose manifest carries the same
config hash is a cache hit. Before any work :mod:`gearml.datasets.plan` checks the config with the
simulator, estimates the run and applies its limits; a full disk or a unit failing in the physics ends
in one line, the finished units kept. (Over 600 lines: the units, their persistence, the executors and
the run's failure paths are one loop and stay together.)
"""

from __future__ import annotations

import dataclasses
import functools
import glob
import json
import math
import os
import queue
import shutil
import sys
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

from gearml.errors import DiskFullError, GearmlError, InputError
from gearml.signals.noise import add_noise

from .budget import MemoryBudget, budget_of
from .config import (
    DamageState,
    GenerationConfig,
    crack_label,  # noqa: F401 (re-exported)
    damage_states,
    load_config,
    n_units,
    records_per_unit,
    tachometer_channel,
)
from .folders import NO_ROOM
from .metadata import RecordingInfo, metadata_table, record_metadata
from .plan import check_config, check_limits, estimate_generation
from .segment import segment_channels
from .store import (
    MANIFEST_FILE,
    Dataset,
    check_target,
    dataset_dir,
    datasets_root,
    is_dataset_dir,
    load,
    write_dataset,
)

UNIT_SUFFIX = ".npz"
SIGNAL_UNIT = "m/s^2"
TACHOMETER_UNIT = "V"
DEFAULT_BATCH_SIZE = 8
"""Units simulated together in one compiled loop (one task of a worker); does not change the data."""


@dataclass(frozen=True)
class WorkUnit:
    """One simulated recording of the sweep (nominal values; scatter is drawn from the unit's seed)."""

    index: int
    state: DamageState
    load_nm: float
    speed_rpm: float
    snr_db: float
    noise_color: str
    run: int

    @property
    def label(self) -> str:
        return self.state.label

    @property
    def damage_level(self) -> int:
        return self.state.level

    @property
    def crack_level(self) -> float:
        return self.state.crack_level

    @property
    def recording_id(self) -> str:
        what = f"c{round(100 * self.crack_level):02d}" if self.state.damage is None else self.label
        return f"sim{self.index:05d}_{what}_l{self.load_nm:g}_s{self.speed_rpm:g}_r{self.run}"

    @property
    def file_name(self) -> str:
        return f"{self.index:06d}{UNIT_SUFFIX}"


def work_units(config: GenerationConfig) -> list[WorkUnit]:
    """The sweep's units in a fixed order (index = position), full grid or seeded random design."""
    g = config.grid
    states = damage_states(config)
    points: list[tuple[DamageState, float, float, float, str]] = []
    if config.design == "grid":
        for state in states:
            for load_nm in g.loads_nm:
                for speed in g.speeds_rpm:
                    for snr in g.snr_db:
                        for color in g.noise_colors:
                            points.append((state, load_nm, speed, snr, color))
    else:  # random: states, loads, colours drawn from the lists, speed and SNR uniform over their ranges
        rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(2**32 - 1,)))
        for _ in range(config.n_points):
            state = states[int(rng.choice(len(states)))]
            load_nm = float(rng.choice(g.loads_nm))
            speed = float(rng.uniform(min(g.speeds_rpm), max(g.speeds_rpm)))
            finite = [s for s in g.snr_db if math.isfinite(s)]
            snr = float(rng.uniform(min(finite), max(finite))) if finite else math.inf
            color = str(rng.choice(g.noise_colors))
            points.append((state, load_nm, speed, snr, color))
    units = []
    for state, load_nm, speed, snr, color in points:
        for run in range(g.repeats):
            units.append(WorkUnit(len(units), state, load_nm, speed, snr, color, run))
    return units


def perturb_gearset(gearset, rng: np.random.Generator, tolerance: float):
    """Small multiplicative tolerances (std ``tolerance``, clipped at ±3σ) on every body's mass and
    inertia, every support's and coupling's stiffness and damping (bearings, held shafts, the housing's
    mounts, the motor; shaft torsion, bearings in a housing) and every mesh's damping: the scatter between
    nominally identical builds. Drawn in that order (a set without couplings draws what it always did)."""
    if tolerance == 0:
        return gearset

    def factor() -> float:
        return float(1.0 + tolerance * np.clip(rng.standard_normal(), -3, 3))

    def scaled(obj, names):
        changes = {n: getattr(obj, n) * factor() for n in names if isinstance(getattr(obj, n, None), float)}
        return dataclasses.replace(obj, **changes) if changes else obj

    bodies = tuple(
        scaled(b, [f.name for f in dataclasses.fields(b) if f.name.startswith(("mass", "inertia"))])
        for b in gearset.bodies
    )
    supports = tuple(scaled(s, ("stiffness_n_per_m", "damping_ns_per_m")) for s in gearset.supports)
    meshes = tuple(scaled(m, ("damping_coefficient_s",)) for m in gearset.meshes)
    couplings = tuple(scaled(c, ("stiffness", "damping")) for c in gearset.couplings)
    return dataclasses.replace(gearset, bodies=bodies, supports=supports, meshes=meshes, couplings=couplings)


@functools.lru_cache(maxsize=64)
def _nominal_gearset(crack_level: float, overrides_json: str):
    """The paper preset at a crack level with the config's ``[gearset]`` overrides (JSON): built once per
    process and level (about 8 ms each time otherwise); gear sets are immutable."""
    from gearml.physics.presets import paper_gearset

    return paper_gearset(crack_level=crack_level, **json.loads(overrides_json))


@functools.lru_cache(maxsize=64)
def _machine_gearset(path: str, modified_ns: int, damage: str):
    """The gear set of a machine file with a damage spec (``healthy`` or ``gear:kind=level[,...]``):
    built once per process, file version and spec; gear sets are immutable."""
    from gearml.physics.damage import parse_damage
    from gearml.physics.machine import load_machine

    return load_machine(path).gearset(parse_damage(damage))


def state_gearset(config: GenerationConfig, state: DamageState):
    """The nominal gear set of a damage state: the paper preset with the config's ``[gearset]`` at its
    crack level, or the config's machine with its damage (cached per process)."""
    if state.damage is None:
        return _nominal_gearset(state.crack_level, json.dumps(config.gearset, sort_keys=True))
    return _machine_gearset(config.machine, Path(config.machine).stat().st_mtime_ns, state.damage)


def _unit_run(config: GenerationConfig, unit: WorkUnit):
    """The simulation of one unit (gear set, condition, options) with the scatter drawn from the unit's
    own seed, the unit's generator (for the noise after the simulation) and its actual speed."""
    from gearml.physics.simulate import OperatingCondition, SimulationOptions

    sc = config.scatter
    rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(unit.index,)))
    speed = unit.speed_rpm * (1.0 + sc.speed_std_fraction * float(np.clip(rng.standard_normal(), -3, 3)))
    # random phase: the simulator shifts each stage's mesh phases (where the cracked tooth starts)
    phase_seed = int(rng.integers(2**63)) if sc.random_phase else None
    fluctuation_phase = float(rng.uniform(0.0, 2 * math.pi))
    gearset = perturb_gearset(state_gearset(config, unit.state), rng, sc.tolerance_fraction)
    condition = OperatingCondition(
        speed_rpm=speed,
        load_nm=unit.load_nm,
        speed_fluctuation=sc.speed_fluctuation_fraction,
        speed_fluctuation_hz=sc.speed_fluctuation_hz if sc.speed_fluctuation_fraction > 0 else 0.0,
        speed_fluctuation_phase_rad=fluctuation_phase if sc.speed_fluctuation_fraction > 0 else 0.0,
    )
    return (gearset, condition, SimulationOptions(**_options_kwargs(config, phase_seed))), rng, speed


def _options_kwargs(config: GenerationConfig, phase_seed: int | None) -> dict[str, Any]:
    """``SimulationOptions`` keywords of a unit (the recording section, the phase seed, ``[simulation]``)."""
    rec = config.recording
    kwargs: dict[str, Any] = {
        "fs_hz": rec.fs_hz,
        "duration_s": rec.duration_s,
        "seed": phase_seed,
        "random_mesh_phase": config.scatter.random_phase,
        "warn_contact_loss": False,
        "store_dofs": False,
        **config.simulation,
    }
    if rec.transient_s is not None:
        kwargs["transient_s"] = rec.transient_s
    return kwargs


def _unit_records(config: GenerationConfig, unit: WorkUnit, result, rng, speed: float) -> dict[str, Any]:
    """Cut a unit's simulated recording into records and add noise per record and vibration channel at the
    unit's SNR (:func:`add_noise`: ``SNR_dB = 10·log10(mean(x²) of the record / noise variance)``, so
    every record carries its labelled ``snr_db``; overlapping records get independent noise draws); the
    tachometer channel gets none."""
    rec = config.recording
    n_total = int(round(rec.duration_s * rec.fs_hz))
    signals = {}
    for channel in rec.channels:
        if channel not in result.sensors:
            raise ValueError(
                f"recording.channels: {channel!r} is not a sensor of the simulation; "
                f"sensors: {sorted(result.sensors)}"
            )
        raw = np.asarray(result.sensors[channel], dtype=np.float64)[:n_total]
        if raw.size < n_total or not np.all(np.isfinite(raw)):
            problem = "non-finite samples" if raw.size == n_total else f"{raw.size} < {n_total} samples"
            raise ValueError(
                f"simulation of unit {unit.index} ({unit.recording_id}) gave {problem} on {channel!r}"
            )
        signals[channel] = raw
    records, starts = segment_channels(signals, config.record_samples, rec.overlap, name=unit.recording_id)
    tach = tachometer_channel(config)
    for channel in rec.channels:  # noise per record and channel at the record's own power (add_noise)
        if channel != tach:  # the tachometer's pulses stay clean
            records[channel] = add_noise(records[channel], unit.snr_db, unit.noise_color, rng)
    stats = result.stats
    return {
        "index": unit.index,
        "records": records,
        "start_s": starts / rec.fs_hz,
        "speed_actual_rpm": speed,
        "contact_loss_fraction": max(dict(result.contact_loss_fraction or {0: 0.0}).values()),
        "sim_wall_s": float(stats.get("total_s", stats.get("wall_time_s", 0.0))),
        "sim_cpu_s": float(stats.get("cpu_time_s", math.nan)),
        "stats": {k: float(v) for k, v in stats.items() if isinstance(v, (int, float, np.number))},
    }


def simulate_units(config: GenerationConfig, units: list[WorkUnit]) -> list[dict[str, Any] | Exception]:
    """Simulate a batch of units in one compiled loop (:func:`gearml.physics.simulate.simulate_batch`) and
    cut each into noisy records. Each unit's data depend on its seed alone (bit-identical in any batch,
    thread or cluster); a failing unit gives its exception in its place. Runs in a worker thread or on a
    Dask worker."""
    from gearml.physics.simulate import simulate_batch

    prepared: list[tuple | Exception] = []
    for unit in units:
        try:
            prepared.append(_unit_run(config, unit))
        except Exception as exc:
            prepared.append(exc)
    ok = [i for i, p in enumerate(prepared) if not isinstance(p, Exception)]
    t0, cpu0 = time.perf_counter(), time.thread_time()
    with threadpool_limits(1):  # one BLAS thread: the same rounding in any thread, process or Dask worker
        results = simulate_batch([prepared[i][0] for i in ok], return_exceptions=True)
    wall_s, cpu_s = time.perf_counter() - t0, time.thread_time() - cpu0
    out: list[dict[str, Any] | Exception] = list(prepared)
    for i, result in zip(ok, results, strict=True):
        if isinstance(result, Exception):
            out[i] = result
            continue
        result.stats["total_s"] = wall_s / len(ok)
        result.stats["cpu_time_s"] = cpu_s / len(ok)
        _, rng, speed = prepared[i]
        try:
            out[i] = _unit_records(config, units[i], result, rng, speed)
        except Exception as exc:
            out[i] = exc
    return out


def simulate_unit(config: GenerationConfig, unit: WorkUnit) -> dict[str, Any]:
    """One unit alone (:func:`simulate_units` of a batch of one); raises the unit's error."""
    (outcome,) = simulate_units(config, [unit])
    if isinstance(outcome, Exception):
        raise outcome
    return outcome


# --- persistence of finished units ---------------------------------------------------------------------


def _save_unit(folder: Path, unit: WorkUnit, result: dict[str, Any]) -> None:
    payload = {f"records__{c}": v for c, v in result["records"].items()}
    payload["start_s"] = result["start_s"]
    payload["info"] = np.array(
        json.dumps(
            {
                k: result[k]
                for k in (
                    "index",
                    "speed_actual_rpm",
                    "contact_loss_fraction",
                    "sim_wall_s",
                    "sim_cpu_s",
                    "stats",
                )
            }
        )
    )
    tmp = folder / f".{unit.file_name}.{uuid.uuid4().hex[:8]}.tmp.npz"
    try:
        np.savez(tmp, **payload)
        os.replace(tmp, folder / unit.file_name)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)  # never a half-written unit file
        if isinstance(exc, OSError) and exc.errno in NO_ROOM:
            kept = sum(1 for _ in folder.glob(f"[0-9]*{UNIT_SUFFIX}"))
            raise DiskFullError(
                f"{folder.parent}: {exc.strerror or 'no space left'} while storing work unit {unit.index}; "
                f"the {kept} finished unit(s) are kept there, nothing looks complete: free space and run "
                "the same command again (it resumes)"
            ) from None
        raise


def _load_unit(path: Path, config: GenerationConfig) -> dict[str, Any] | None:
    """A finished unit, or None when the file is unreadable or not of this config's shape (channels,
    records, samples): then it is recomputed."""
    shape = (records_per_unit(config), config.record_samples)
    try:
        with np.load(path, allow_pickle=False) as npz:
            records = {k.split("__", 1)[1]: npz[k] for k in npz.files if k.startswith("records__")}
            info = json.loads(str(npz["info"]))
            start_s = npz["start_s"]
    except Exception:  # a damaged unit file: recompute it
        return None
    if set(records) != set(config.recording.channels) or any(
        r.shape != shape or r.dtype != np.float64 or not np.isfinite(r).all() for r in records.values()
    ):
        return None  # damaged in a way the zip's CRC did not see: recomputed, never stored
    return {"records": records, "start_s": start_s, **info}


# --- executors -------------------------------------------------------------------------------------------


class WorkUnitError(GearmlError, RuntimeError):
    """A work unit failed in the physics (a value error, a diverging simulation, memory); the units
    finished before it stay stored and a rerun of the same config resumes after them. One line on the
    command line; a unit's other exceptions (bugs) are raised as they are, with their traceback."""


#: What a unit may raise for its inputs (reported as a :class:`WorkUnitError`); anything else is a bug.
_UNIT_FAILURES = (ValueError, ArithmeticError, MemoryError, OSError, RuntimeError)


def _unit_error(unit: WorkUnit, exc: BaseException) -> BaseException:
    if not isinstance(exc, _UNIT_FAILURES) or isinstance(exc, NotImplementedError | RecursionError):
        return exc
    error = WorkUnitError(
        f"work unit {unit.index} ({unit.recording_id}) failed: {type(exc).__name__}: {exc}; "
        "finished units are kept, a rerun of the same config resumes after them"
    )
    error.__cause__ = exc
    return error


def batches(units: list[WorkUnit], batch_size: int, workers: int = 1) -> list[list[WorkUnit]]:
    """Units in index order cut into batches of at most ``batch_size``, at least one batch per worker
    (when there are enough units) so that every worker has work."""
    if not units:
        return []
    size = max(1, min(batch_size, math.ceil(len(units) / max(workers, 1))))
    return [units[i : i + size] for i in range(0, len(units), size)]


def _run_local(config, work: list[list[WorkUnit]], workers: int) -> Iterable[tuple[WorkUnit, Any]]:
    """Batches on ``workers`` threads of this process, results in the order they finish. The compiled
    simulation releases the GIL (``kernels.multistep`` is ``nogil``), so threads run it side by side
    on the cores without a process pool's start-up (a forkserver importing gearml: about 1.6 s), pickling or
    per-process caches. The threads are daemons: on Ctrl-C or an error the command returns at once and
    the batches still running are dropped (their units are recomputed by a rerun)."""
    if workers == 1 or len(work) <= 1:
        for batch in work:
            yield from zip(batch, simulate_units(config, batch), strict=True)
        return
    todo = deque(work)
    finished: queue.SimpleQueue = queue.SimpleQueue()
    stop = threading.Event()

    def worker() -> None:
        while not stop.is_set():
            try:
                batch = todo.popleft()
            except IndexError:
                return
            try:
                finished.put((batch, simulate_units(config, batch)))
            except BaseException as exc:  # a unit's own failure comes back in its place; this is the batch's
                finished.put((batch, exc))

    # one BLAS thread in every worker thread, set once here (threadpool limits are process-wide)
    with threadpool_limits(1):
        threads = [
            threading.Thread(target=worker, name=f"gearml-generate-{i}", daemon=True)
            for i in range(min(workers, len(work)))
        ]
        for thread in threads:
            thread.start()
        try:
            for _ in range(len(work)):
                batch, outcome = finished.get()
                if isinstance(outcome, BaseException):
                    raise outcome
                yield from zip(batch, outcome, strict=True)
        finally:
            stop.set()


DASK_CONNECT_TIMEOUT_S = 5.0


def _dask_client(scheduler):
    """A ``distributed.Client`` for ``scheduler`` (an address or a Client); an unreachable address is an
    ``InputError`` after ``DASK_CONNECT_TIMEOUT_S`` (one line, before any work folder is made)."""
    from distributed import Client

    if isinstance(scheduler, Client):
        return scheduler
    try:
        return Client(scheduler, timeout=DASK_CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(
            f"cannot reach the Dask scheduler {scheduler!r} within {DASK_CONNECT_TIMEOUT_S:g} s ({reason}); "
            "check the address (tcp://host:port) and that the scheduler runs"
        ) from None


def _run_dask(config, work: list[list[WorkUnit]], client) -> Iterable[tuple[WorkUnit, Any]]:
    from distributed import as_completed

    futures = {client.submit(simulate_units, config, batch, pure=False): batch for batch in work}
    try:
        for future in as_completed(futures):
            yield from zip(futures[future], future.result(), strict=True)
    finally:
        for future in futures:
            future.cancel()


# --- the generation ------------------------------------------------------------------------------------


def check_overrides(config: GenerationConfig) -> None:
    """:func:`gearml.datasets.plan.check_config` (the name it had when it checked the overrides only)."""
    check_config(config)


@dataclass
class GenerationReport:
    """Outcome of :func:`run_generation`: the dataset and the work counters."""

    dataset: Dataset
    cache_hit: bool
    n_units: int
    n_computed: int
    n_resumed: int
    n_records: int
    wall_time_s: float
    workers: int | str

    @property
    def records_per_minute(self) -> float:
        """Records computed per minute of wall time (resumed units excluded)."""
        computed = self.n_records * self.n_computed / max(self.n_units, 1)
        return 60.0 * computed / self.wall_time_s if self.wall_time_s > 0 else math.nan

    def to_dict(self) -> dict[str, Any]:
        return {k: v for k, v in dataclasses.asdict(self).items() if k != "dataset"} | {
            "name": self.dataset.name,
            "records_per_minute": self.records_per_minute,
        }


def _damage_columns(state: DamageState) -> dict[str, Any]:
    """A machine state's metadata: ``damage`` (the spec), ``damage_gear``, ``damage_kind`` and
    ``damage_severity`` (fraction: crack of the full crack length, chip of the addendum, 1 missing; 0
    healthy), several damages joined by ``,``."""
    from gearml.physics.damage import parse_damage

    damage = parse_damage(state.damage)
    return {
        "damage": state.damage,
        "damage_gear": ",".join(d.gear if d.planet is None else f"{d.gear}_{d.planet}" for d in damage),
        "damage_kind": ",".join(d.kind for d in damage),
        "damage_severity": max((d.level for d in damage), default=0.0),
    }


def _metadata(units: list[WorkUnit], results: dict[int, dict]) -> pd.DataFrame:
    frames = []
    for unit in units:
        res = results[unit.index]
        machine = {} if unit.state.damage is None else _damage_columns(unit.state)
        info = RecordingInfo(
            recording_id=unit.recording_id,
            label=unit.label,
            damage_level=unit.damage_level,
            source="simulation",
            crack_level=unit.crack_level,
            speed_rpm=unit.speed_rpm,
            load_nm=unit.load_nm,
            snr_db=unit.snr_db,
            run=unit.run,
            extra={
                "noise_color": unit.noise_color,
                "speed_actual_rpm": res["speed_actual_rpm"],
                "unit_index": unit.index,
                "contact_loss_fraction": res["contact_loss_fraction"],
                **machine,
            },
        )
        frames.append(record_metadata(info, res["start_s"]))
    return metadata_table(frames)


def run_generation(
    config: GenerationConfig | str | os.PathLike,
    *,
    datasets_dir: str | os.PathLike | None = None,
    workers: int | None = None,
    scheduler: Any = None,
    overwrite: bool = False,
    progress: bool = True,
    on_unit_done: Callable[[WorkUnit], None] | None = None,
    batch_size: int = DEFAULT_BATCH_SIZE,
    budget: MemoryBudget | None = None,
    allow_large: bool = False,
) -> GenerationReport:
    """Generate (or find cached) the dataset of ``config``; see the module docstring.

    ``workers``: local threads (default all cores; 1 runs in the calling thread); ``scheduler``: a Dask
    scheduler address (or ``distributed.Client``) to run the units there instead (an unreachable one is
    an ``InputError`` within ``DASK_CONNECT_TIMEOUT_S``, before any work folder is made).
    ``batch_size``: units simulated together in one compiled loop per task (does not change the data).
    An existing dataset of the same name but another config raises ``FileExistsError`` unless
    ``overwrite``. Before any work: :func:`check_config` (what the simulator would refuse), then
    :func:`estimate_generation` against the limits (:func:`check_limits`: the memory ``budget``, default
    4 GiB, :mod:`gearml.datasets.budget`; unless ``allow_large``, :data:`MAX_ESTIMATED_HOURS` and the free
    disk); with ``progress`` the estimate is printed to stderr. Ctrl-C (KeyboardInterrupt) stops the
    workers quietly and keeps the resumable ``.partial-*`` folder; so does a full disk
    (:class:`~gearml.errors.DiskFullError`, one line).
    """
    if not isinstance(config, GenerationConfig):
        config = load_config(config)
    t0 = time.perf_counter()
    root = datasets_root(datasets_dir)
    target = dataset_dir(config.name, datasets_dir)
    config_hash = config.config_hash()
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers or workers < 1):
        raise InputError(f"workers must be a whole number >= 1 (local threads), got {workers!r}")
    if int(batch_size) != batch_size or batch_size < 1:
        raise InputError(f"batch_size must be a whole number >= 1, got {batch_size!r}")
    budget = budget_of(budget)
    n_workers: int | str = (
        scheduler
        if isinstance(scheduler, str)
        else ("dask" if scheduler else int(workers or os.cpu_count() or 1))
    )
    if (target / MANIFEST_FILE).is_file() and is_dataset_dir(target):
        existing = json.loads((target / MANIFEST_FILE).read_text())
        if existing.get("config_hash") == config_hash:
            dataset = load(target)
            return GenerationReport(
                dataset, True, n_units(config), 0, 0, dataset.n_records, time.perf_counter() - t0, n_workers
            )
        if not overwrite:
            raise FileExistsError(
                f"{target} holds a dataset of another config (hash "
                f"{str(existing.get('config_hash'))[:12]} != {config_hash[:12]}); "
                "pass overwrite=True (--overwrite) to replace it"
            )
    check_target(target, overwrite=True)  # a folder, file or link that is not a dataset: refused now
    work = _work_folder(root, config, config_hash)
    n_done = len(list((work / "units").glob(f"[0-9]*{UNIT_SUFFIX}"))) if work.is_dir() else 0
    on = n_workers if isinstance(n_workers, int) else 1
    # the records alone first (a product of list lengths: a huge grid is refused at once), then all of it
    check_limits(config, estimate_generation(config, on, batch_size, n_done, 0), root, budget, allow_large)
    estimate = estimate_generation(config, on, batch_size, n_done, check_config(config))
    check_limits(config, estimate, root, budget, allow_large)
    if progress:
        print(f"dataset {config.name}: {estimate.describe()}", file=sys.stderr, flush=True)
    units = work_units(config)
    client = _dask_client(scheduler) if scheduler is not None else None
    held = budget.charge(estimate.memory_bytes - estimate.signal_bytes, f"dataset {config.name!r}")
    try:
        return _generate(
            config,
            units,
            root,
            target,
            config_hash,
            n_workers,
            client,
            progress,
            on_unit_done,
            batch_size,
            t0,
            budget,
        )
    finally:
        budget.release(held)
        if client is not None and client is not scheduler:
            client.close()


def _work_folder(root: Path, config: GenerationConfig, config_hash: str) -> Path:
    return root / f".{config.name}.partial-{config_hash[:16]}"


def _start_clean_if_broken(work: Path) -> None:
    """Remove a work folder no run could resume (a file or link under its name, a ``units`` that is not a
    folder): gearml's own hidden name, so only a broken earlier run put it there; a link is removed,
    never followed."""
    units = work / "units"
    if work.is_symlink() or (work.exists() and not work.is_dir()):
        work.unlink()
    elif units.is_symlink() or (units.exists() and not units.is_dir()):
        units.unlink()


def _remove_stale_partials(root: Path, config: GenerationConfig, keep: Path) -> None:
    """Remove the ``.partial-*`` folders of other configs under this dataset's name once it holds this
    config's dataset: no rerun finishes them any more (their config would need ``--overwrite``)."""
    for folder in root.glob(f".{glob.escape(config.name)}.partial-*"):
        if folder != keep and folder.is_dir() and not folder.is_symlink():
            shutil.rmtree(folder, ignore_errors=True)


def _generate(
    config,
    units,
    root,
    target,
    config_hash,
    n_workers,
    client,
    progress,
    on_unit_done,
    batch_size,
    t0,
    budget,
):
    from tqdm.auto import tqdm

    work = _work_folder(root, config, config_hash)
    unit_dir = work / "units"
    _start_clean_if_broken(work)
    fresh = not work.exists()
    try:
        unit_dir.mkdir(parents=True, exist_ok=True)
        (work / "config.json").write_text(json.dumps(config.to_dict(), indent=2))
    except OSError as exc:
        if fresh:
            shutil.rmtree(work, ignore_errors=True)
        if exc.errno in NO_ROOM:
            raise DiskFullError(f"{work}: {exc.strerror} while starting the generation; free space") from None
        raise

    results: dict[int, dict] = {}
    for unit in units:
        path = unit_dir / unit.file_name
        if path.is_file():
            loaded = _load_unit(path, config)
            if loaded is not None:
                results[unit.index] = loaded
            else:
                path.unlink()
    n_resumed = len(results)
    todo = [u for u in units if u.index not in results]
    if client is not None:
        workers = max(len(client.scheduler_info().get("workers", {})), 1)
        runner = _run_dask(config, batches(todo, batch_size, workers), client)
    else:
        runner = _run_local(config, batches(todo, batch_size, n_workers), n_workers)
    try:
        with tqdm(
            total=len(units),
            initial=n_resumed,
            desc=f"dataset {config.name}",
            unit="recording",
            disable=not progress,
        ) as bar:
            for unit, result in runner:
                if isinstance(result, BaseException):
                    runner.close()  # stop the other workers' batches; the finished units stay stored
                    raise _unit_error(unit, result)
                _save_unit(unit_dir, unit, result)
                results[unit.index] = result
                bar.update(1)
                if on_unit_done is not None:
                    on_unit_done(unit)
    except BaseException:
        if not any(unit_dir.glob(f"[0-9]*{UNIT_SUFFIX}")):  # nothing to resume: leave nothing behind
            shutil.rmtree(work, ignore_errors=True)
        raise

    channels = config.recording.channels
    # blocks of one unit each, written one after the other (never concatenated: half the memory)
    signals = {c: [results[u.index]["records"][c] for u in units] for c in channels}
    try:
        dataset = _write(config, units, results, target, config_hash, signals, budget)
    except DiskFullError as exc:
        raise DiskFullError(
            f"{exc}; the {len(units)} finished units stay in {work}, so the same command only writes"
        ) from None
    shutil.rmtree(work, ignore_errors=True)
    _remove_stale_partials(root, config, work)
    return GenerationReport(
        dataset,
        False,
        len(units),
        len(todo),
        n_resumed,
        dataset.n_records,
        time.perf_counter() - t0,
        n_workers,
    )


def _write(config, units, results, target, config_hash, signals, budget) -> Dataset:
    channels = config.recording.channels
    tach = tachometer_channel(config)
    sim_wall = sum(results[u.index]["sim_wall_s"] for u in units)
    sim_cpu = sum(results[u.index].get("sim_cpu_s", math.nan) for u in units)
    return write_dataset(
        target,
        signals,
        _metadata(units, results),
        config.recording.fs_hz,
        units={c: TACHOMETER_UNIT if c == tach else SIGNAL_UNIT for c in channels},
        tachometer_channel=tach,
        config=config.to_dict(),
        seed=config.seed,
        extra={
            "kind": "simulation",
            "config_hash": config_hash,
            "n_recordings": len(units),
            "simulation_wall_time_s_total": sim_wall,
            "simulation_cpu_time_s_total": sim_cpu,
        },
        overwrite=True,
        budget=budget,
    )


def generate(config: GenerationConfig | str | os.PathLike, **kwargs: Any) -> Dataset:
    """Generate the dataset of a config (object or TOML/YAML path) and return it (:func:`run_generation`)."""
    return run_generation(config, **kwargs).dataset


def default_config_path(name: str = "default") -> Path:
    """``experiments/datasets/<name>.toml`` in the working directory, else in the gearml checkout."""
    for base in (Path.cwd(), Path(__file__).resolve().parents[2]):
        path = base / "experiments" / "datasets" / f"{name}.toml"
        if path.is_file():
            return path
    raise FileNotFoundError(
        f"no config experiments/datasets/{name}.toml in {Path.cwd()} or the gearml checkout"
    )


def ensure(name: str = "default", *, datasets_dir: str | os.PathLike | None = None, **kwargs: Any) -> Dataset:
    """The dataset ``name``: loaded when it is up to date with ``experiments/datasets/<name>.toml``,
    (re)generated from that config otherwise (what ``python -m gearml.train`` calls)."""
    try:
        path = default_config_path(name)
    except FileNotFoundError:
        return load(name, datasets_dir=datasets_dir)  # an imported dataset has no generation config
    kwargs.setdefault("overwrite", True)
    return generate(path, datasets_dir=datasets_dir, **kwargs)
