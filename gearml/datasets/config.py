"""Configuration of a simulated dataset sweep, read from TOML (or YAML) with every key checked.

A config file (``experiments/datasets/*.toml``)::

    name = "default"          # dataset folder datasets/<name>/
    seed = 2024
    design = "grid"           # "grid": full factorial; "random": n_points draws
    [grid]
    crack_levels = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]   # fractions of the full crack length
    loads_nm = [0, 200, 600, 1000]
    speeds_rpm = [700]
    snr_db = [20]             # per-channel signal-to-noise ratio, dB; inf = no noise
    noise_colors = ["white"]  # white | pink (1/f power) | brown (1/f^2 power)
    repeats = 3               # recordings per grid point
    [recording]
    fs_hz = 5120.0
    duration_s = 6.0          # simulated length of one recording (after the transient)
    record_duration_s = 2.0   # each recording is cut into records of this length
    [scatter]
    speed_std_fraction = 0.005   # recording-to-recording scatter of the mean input speed
    speed_fluctuation_fraction = 0.002  # within-recording speed ripple amplitude (fraction) ...
    speed_fluctuation_hz = 0.5          # ... at this frequency, random phase per recording
    tolerance_fraction = 0.01    # std of the multiplicative tolerances on masses, supports, damping
    random_phase = true          # random mesh phase per stage (where the cracked tooth starts)

Without ``machine`` the sweep is the paper preset's sun-2 crack (``grid.crack_levels``, ``[gearset]``
overrides of :func:`gearml.physics.presets.paper_gearset`). With ``machine = "MACHINE.toml"`` (a machine
description, ``docs/physics.md`` section 7; a relative path is resolved against the repository when the
config sits under an ``experiments/`` folder, else against the config's own folder) it sweeps damage
states of named gears::

    machine = "experiments/machines/phm09_spur.toml"
    [grid]
    damage = ["healthy", "input_32t:chip=0.5", "output_80t:missing"]   # least to most damaged
    labels = ["healthy", "chipped", "broken"]    # optional (default: healthy, input_32t-chip50, ...)
    loads_nm = [25, 75]
    speeds_rpm = [1800, 2400, 3000]

Each ``damage`` entry is ``healthy`` or a damage spec of :func:`gearml.physics.damage.parse_damage`
(several gears joined by ``,``); its ``damage_level`` is the position of its label among the distinct
labels in list order (entries sharing a label share a level: a class holding several severities), and
``healthy`` comes first when present. ``recording.channels`` defaults to every sensor of the machine and
its ``[tachometer]`` channel.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from gearml.signals.noise import NOISE_COLORS

DESIGNS = ("grid", "random")


GENERATOR_REVISION = 9
"""The generator's revision, part of every dataset's config hash: bumped whenever the same config would
generate different data (simulator, noise, segmentation or metadata), so that an old dataset under the
same name is regenerated instead of served as a cache hit. The history of the bumps is in CHANGELOG.md."""


@dataclass(frozen=True)
class GridConfig:
    """Levels swept: crack levels as fractions (or a machine's damage states), loads in N·m, input speeds
    in rpm, SNR in dB."""

    crack_levels: tuple[float, ...] | None = None
    """The paper preset's sun-2 crack levels (default 0-0.7 in steps of 0.1 without a machine)."""
    damage: tuple[str, ...] | None = None
    """A machine's damage states (``machine`` configs): ``healthy`` or damage specs, least damaged first."""
    labels: tuple[str, ...] | None = None
    """The label of every ``damage`` entry (default: its name, ``input_32t-chip50``)."""
    loads_nm: tuple[float, ...] = (0.0, 200.0, 600.0, 1000.0)
    speeds_rpm: tuple[float, ...] = (700.0,)
    snr_db: tuple[float, ...] = (20.0,)
    noise_colors: tuple[str, ...] = ("white",)
    repeats: int = 3


@dataclass(frozen=True)
class RecordingConfig:
    """One simulated recording: sampled at ``fs_hz`` for ``duration_s`` and cut into records."""

    fs_hz: float = 5120.0
    duration_s: float = 6.0
    record_duration_s: float = 2.0
    overlap: float = 0.0
    transient_s: float | None = None
    channels: tuple[str, ...] | None = None
    """Sensors stored (default: ``sun2_accel``, ``housing_accel`` of the paper preset; a machine's sensors
    and tachometer)."""


@dataclass(frozen=True)
class ScatterConfig:
    """Realistic scatter between repeats (all fractions are relative standard deviations or amplitudes)."""

    speed_std_fraction: float = 0.005
    speed_fluctuation_fraction: float = 0.0
    speed_fluctuation_hz: float = 0.5
    tolerance_fraction: float = 0.01
    random_phase: bool = True


@dataclass(frozen=True)
class GenerationConfig:
    """A simulated sweep: design, levels, recording layout, scatter, gear-set and solver overrides."""

    name: str = "default"
    seed: int = 0
    description: str = ""
    design: str = "grid"
    n_points: int = 0
    grid: GridConfig = field(default_factory=GridConfig)
    recording: RecordingConfig = field(default_factory=RecordingConfig)
    scatter: ScatterConfig = field(default_factory=ScatterConfig)
    gearset: dict[str, Any] = field(default_factory=dict)
    simulation: dict[str, Any] = field(default_factory=dict)
    machine: str | None = None
    """A machine description file (absolute once loaded; relative: against the working directory)."""

    def __post_init__(self) -> None:
        _validate(self)

    def to_dict(self) -> dict[str, Any]:
        """The config as plain data (the manifest's ``config``); a paper-preset config has the keys it had
        before machines existed (so its hash is unchanged)."""
        content = json.loads(json.dumps(asdict(self), default=_float_default))
        if self.machine is None:
            content.pop("machine")
            content["grid"].pop("damage")
            content["grid"].pop("labels")
        else:
            content["grid"].pop("crack_levels")
        return content

    def config_hash(self) -> str:
        """SHA-256 of everything that determines the data (all but ``description``), the gearml
        version and :data:`GENERATOR_REVISION`; a machine by its file's content (its table), not its path."""
        from gearml import __version__

        content = self.to_dict()
        content.pop("description")
        if self.machine is not None:
            content["machine"] = machine_digest(self.machine)
        content["gearml_version"] = __version__
        content["generator_revision"] = GENERATOR_REVISION
        return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()

    @property
    def record_samples(self) -> int:
        return int(round(self.recording.record_duration_s * self.recording.fs_hz))


def _float_default(value: Any) -> Any:
    raise TypeError(f"config value {value!r} of type {type(value).__name__} is not storable")


MIN_SNR_DB = -100.0
"""Lowest SNR a sweep may ask for (dB): noise 10^5 times the signal's RMS; below it the records are noise
(and far below, 10^(-SNR/10) overflows)."""
SIMULATION_KEYS_OF_THE_CONFIG = {
    "fs_hz": "set it as recording.fs_hz",
    "duration_s": "set it as recording.duration_s",
    "transient_s": "set it as recording.transient_s",
    "seed": "each recording's seed is drawn from the config's seed",
    "random_mesh_phase": "set it as scatter.random_phase",
    "store_dofs": "a dataset keeps the sensors of recording.channels only",
}
"""``SimulationOptions`` fields a ``[simulation]`` table may not set, and why: an override there would make
the data disagree with what the manifest says (a rate, a length)."""


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _is_count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _numbers(key: str, values: Any, check, allowed: str) -> None:
    """``ValueError`` naming ``key`` unless ``values`` is a non-empty tuple of distinct numbers that all
    pass ``check`` (NaN never does)."""
    if not isinstance(values, tuple) or not values:
        raise ValueError(f"{key} must be a non-empty list, got {values!r}")
    bad = [v for v in values if not _is_number(v) or math.isnan(v) or not check(v)]
    if bad:
        raise ValueError(f"{key} must be {allowed}, got {bad[0]!r} in {_shown(values)}")
    if len(set(values)) != len(values):
        raise ValueError(f"{key} has duplicates: {_shown(values)}")


def _not_finite(value: Any) -> float | None:
    """The first NaN or infinite number in an override value (nested lists and tables too), or None."""
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, float) and not math.isfinite(item):
            return item
        if isinstance(item, dict):
            stack.extend(item.values())
        elif isinstance(item, list | tuple):
            stack.extend(item)
    return None


def _shown(values: tuple) -> str:
    return str(list(values)) if len(values) <= 8 else f"[{', '.join(map(repr, values[:8]))}, ...]"


def _validate(cfg: GenerationConfig) -> None:
    """Every value of the config, before any work: ``ValueError`` naming the key (a bad type, a
    non-finite or out-of-range number, an empty or repeated list, a record that does not fit the
    recording; a machine file that does not load, a damage naming no gear of it, a channel that is none
    of its sensors). What needs the simulator (sampling against the mesh frequencies, step counts, the
    built model) is checked by :func:`gearml.datasets.plan.check_config`. Fills in the defaults that
    depend on the machine (``grid.crack_levels``, ``recording.channels``)."""
    from gearml.paths import check_name

    if cfg.machine is None:
        _paper_defaults(cfg)
    else:
        _validate_machine(cfg)
    g, r, s = cfg.grid, cfg.recording, cfg.scatter
    check_name(cfg.name, "name (the dataset folder)")
    if not _is_count(cfg.seed) or cfg.seed < 0:
        raise ValueError(f"seed must be a whole number >= 0, got {cfg.seed!r}")
    if not isinstance(cfg.description, str):
        raise ValueError(f"description must be text, got {cfg.description!r}")
    if cfg.design not in DESIGNS:
        raise ValueError(f"design must be one of {DESIGNS}, got {cfg.design!r}")
    if not _is_count(cfg.n_points) or cfg.n_points < 0:
        raise ValueError(f"n_points must be a whole number, got {cfg.n_points!r}")
    if cfg.design == "random" and cfg.n_points < 1:
        raise ValueError(f"n_points must be >= 1 for design = 'random', got {cfg.n_points}")
    if cfg.design == "grid" and cfg.n_points:
        raise ValueError(f"n_points = {cfg.n_points} applies to design = 'random' only; leave it out")
    for key in ("gearset", "simulation"):
        if not isinstance(getattr(cfg, key), dict):
            raise ValueError(f"[{key}] must be a table of keyword overrides")
    for key in ("gearset", "simulation"):
        for name, value in getattr(cfg, key).items():
            bad = _not_finite(value)
            if bad is not None:
                raise ValueError(f"[{key}] {name} must be finite, got {bad!r}")
    owned = sorted(set(cfg.simulation) & set(SIMULATION_KEYS_OF_THE_CONFIG))
    if owned:
        why = SIMULATION_KEYS_OF_THE_CONFIG[owned[0]]
        raise ValueError(f"[simulation] {owned[0]} is not taken from [simulation] ({why}); remove it there")
    if cfg.machine is None:
        _numbers("grid.crack_levels", g.crack_levels, lambda c: 0.0 <= c < 1.0, "fractions in [0, 1)")
    _numbers("grid.loads_nm", g.loads_nm, lambda x: 0 <= x < math.inf, "finite loads >= 0 N·m")
    _numbers("grid.speeds_rpm", g.speeds_rpm, lambda x: 0 < x < math.inf, "finite speeds > 0 rpm")
    _numbers(
        "grid.snr_db",
        g.snr_db,
        lambda x: MIN_SNR_DB <= x <= math.inf,
        f"SNRs in dB, finite and >= {MIN_SNR_DB:g}, or inf (no noise)",
    )
    if not isinstance(g.noise_colors, tuple) or not g.noise_colors:
        raise ValueError(f"grid.noise_colors must be a non-empty list, got {g.noise_colors!r}")
    bad = [c for c in g.noise_colors if c not in NOISE_COLORS]
    if bad:
        raise ValueError(f"grid.noise_colors {bad} unknown; allowed: {NOISE_COLORS}")
    if len(set(g.noise_colors)) != len(g.noise_colors):
        raise ValueError(f"grid.noise_colors has duplicates: {list(g.noise_colors)}")
    if not _is_count(g.repeats) or g.repeats < 1:
        raise ValueError(f"grid.repeats must be a whole number >= 1, got {g.repeats!r}")
    for key in ("fs_hz", "duration_s", "record_duration_s"):
        value = getattr(r, key)
        if not _is_number(value) or not 0 < value < math.inf:
            raise ValueError(f"recording.{key} must be a positive finite number, got {value!r}")
    if r.record_duration_s > r.duration_s:
        raise ValueError(
            f"recording.record_duration_s must be in (0, duration_s={r.duration_s}] s, "
            f"got {r.record_duration_s}"
        )
    record_samples = int(round(r.record_duration_s * r.fs_hz))
    if record_samples < 1:
        raise ValueError(
            f"recording.record_duration_s={r.record_duration_s} s at fs_hz={r.fs_hz:g} is shorter than one "
            "sample"
        )
    if record_samples > int(round(r.duration_s * r.fs_hz)):
        raise ValueError(
            f"recording.record_duration_s={r.record_duration_s} s is {record_samples} samples, more than the "
            f"{int(round(r.duration_s * r.fs_hz))} of duration_s={r.duration_s} s at fs_hz={r.fs_hz:g}"
        )
    if not _is_number(r.overlap) or not 0 <= r.overlap < 1:
        raise ValueError(f"recording.overlap must be a fraction in [0, 1), got {r.overlap!r}")
    if r.transient_s is not None and (not _is_number(r.transient_s) or not 0 <= r.transient_s < math.inf):
        raise ValueError(f"recording.transient_s must be a finite number >= 0 s, got {r.transient_s!r}")
    if not isinstance(r.channels, tuple) or not r.channels:
        raise ValueError(f"recording.channels must be a non-empty list of sensor names, got {r.channels!r}")
    if any(not isinstance(c, str) or not c for c in r.channels):
        raise ValueError(f"recording.channels must be sensor names (text), got {list(r.channels)}")
    if len(set(r.channels)) != len(r.channels):
        raise ValueError(f"recording.channels has duplicates: {list(r.channels)}")
    for key in ("speed_std_fraction", "speed_fluctuation_fraction", "tolerance_fraction"):
        value = getattr(s, key)
        if not _is_number(value) or not 0 <= value < 0.2:
            raise ValueError(f"scatter.{key} must be in [0, 0.2), got {value!r}")
    if not _is_number(s.speed_fluctuation_hz) or not 0 < s.speed_fluctuation_hz < math.inf:
        raise ValueError(
            f"scatter.speed_fluctuation_hz must be a positive finite frequency in Hz, got "
            f"{s.speed_fluctuation_hz!r}"
        )
    if not isinstance(s.random_phase, bool):
        raise ValueError(f"scatter.random_phase must be true or false, got {s.random_phase!r}")


PAPER_CRACK_LEVELS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
"""``grid.crack_levels`` of a paper-preset config that gives none (fractions of the full crack length)."""
PAPER_CHANNELS = ("sun2_accel", "housing_accel")
"""``recording.channels`` of a paper-preset config that gives none."""
_LABEL = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


def _replace_part(cfg: GenerationConfig, part: str, **changes: Any) -> None:
    object.__setattr__(cfg, part, dataclasses.replace(getattr(cfg, part), **changes))


def _paper_defaults(cfg: GenerationConfig) -> None:
    g = cfg.grid
    if g.damage is not None or g.labels is not None:
        key = "grid.damage" if g.damage is not None else "grid.labels"
        raise ValueError(
            f'{key} sweeps damage on the gears of a machine: give machine = "MACHINE.toml" (a machine '
            "description); without one the sweep is the paper preset's sun-2 crack, grid.crack_levels"
        )
    if g.crack_levels is None:
        _replace_part(cfg, "grid", crack_levels=PAPER_CRACK_LEVELS)
    if cfg.recording.channels is None:
        _replace_part(cfg, "recording", channels=PAPER_CHANNELS)


def load_machine_of(path: str):
    """The :class:`~gearml.physics.machine.Machine` of a config's ``machine`` (``ValueError`` naming the
    key for a missing or refused file)."""
    from gearml.physics.machine import load_machine

    if not isinstance(path, str) or not path:
        raise ValueError(f"machine must be the path of a machine file (text), got {path!r}")
    try:
        return load_machine(path)
    except FileNotFoundError:
        raise ValueError(f"machine = {path!r}: no such machine file") from None
    except ValueError as exc:  # InputError: the machine's own message names its file and key
        raise ValueError(f"machine: {exc}") from None


def machine_digest(path: str) -> str:
    """SHA-256 of a machine file's table (what the data depend on: its content, not its path or layout)."""
    from gearml.configfile import read_file

    table = json.dumps(read_file(path), sort_keys=True, default=str)
    return hashlib.sha256(table.encode()).hexdigest()


def machine_channels(machine) -> tuple[str, ...]:
    """Every channel a machine's simulation gives: its sensors, then its tachometer's channel."""
    tach = machine.gearbox.tachometer
    return tuple(s.name for s in machine.sensors) + (() if tach is None else (tach.channel,))


def _validate_machine(cfg: GenerationConfig) -> None:
    """The keys of a ``machine`` config (see the module docstring), checked against the machine."""
    from gearml.physics.damage import damage_name, parse_damage, resolve_gear

    g = cfg.grid
    if g.crack_levels is not None:
        raise ValueError(
            "grid.crack_levels is the paper preset's sun-2 crack sweep; with machine = ... give the damage "
            'states as grid.damage = ["healthy", "GEAR:crack=0.3", ...]'
        )
    if cfg.gearset:
        raise ValueError(
            f"[gearset] {sorted(cfg.gearset)} overrides the paper preset; with machine = ... change the "
            "machine file instead"
        )
    machine = load_machine_of(cfg.machine)
    if not isinstance(g.damage, tuple) or not g.damage:
        raise ValueError(
            'grid.damage must be a non-empty list of damage states (e.g. ["healthy", "GEAR:chip=0.5", '
            f'"GEAR:missing"]) in a machine config, got {g.damage!r}'
        )
    canonical = []
    for i, text in enumerate(g.damage):
        if not isinstance(text, str):
            raise ValueError(f"grid.damage[{i}] must be text (a damage spec or healthy), got {text!r}")
        try:
            damage = tuple(resolve_gear(machine, d) for d in parse_damage(text))
        except ValueError as exc:
            raise ValueError(f"grid.damage[{i}] {text!r}: {exc}") from None
        canonical.append(damage)
    specs = [",".join(d.label for d in damage) or "healthy" for damage in canonical]
    repeated = sorted({s for s in specs if specs.count(s) > 1})
    if repeated:
        raise ValueError(f"grid.damage repeats the damage state(s) {repeated}")
    labels = g.labels
    if labels is None:
        labels = tuple(damage_name(damage) for damage in canonical)
    elif not isinstance(labels, tuple) or len(labels) != len(g.damage):
        raise ValueError(
            f"grid.labels must give one label per grid.damage entry ({len(g.damage)}), got {labels!r}"
        )
    bad = [x for x in labels if not isinstance(x, str) or not _LABEL.match(x)]
    if bad:
        raise ValueError(
            f"grid.labels: {bad[0]!r} is not a label (letters, digits and _ . + -, starting with a letter or "
            "digit)"
        )
    order = list(dict.fromkeys(labels))
    for spec, label in zip(specs, labels, strict=True):
        if spec == "healthy" and label != order[0]:
            raise ValueError(
                f"grid.damage: the healthy state (label {label!r}) must come first (damage level 0); the "
                f"list goes from the least to the most damaged"
            )
    pairs = list(zip(specs, labels, strict=True))
    healthy = {label for spec, label in pairs if spec == "healthy"}
    mixed = sorted(label for label in healthy if any(lab == label and s != "healthy" for s, lab in pairs))
    if mixed:
        raise ValueError(f"grid.labels: {mixed[0]!r} labels both the healthy state and a damage")
    _replace_part(cfg, "grid", damage=tuple(specs), labels=tuple(labels))
    available = machine_channels(machine)
    channels = cfg.recording.channels
    if channels is None:
        if not available:
            raise ValueError(f"machine {machine.name!r} has no [[sensors]]: a simulation records nothing")
        _replace_part(cfg, "recording", channels=available)
    elif isinstance(channels, tuple) and all(isinstance(c, str) for c in channels):
        unknown = [c for c in channels if c not in available]
        if unknown:
            raise ValueError(
                f"recording.channels: {unknown} are not channels of machine {machine.name!r}; its sensors "
                f"and tachometer: {list(available)}"
            )


def tachometer_channel(config: GenerationConfig) -> str | None:
    """The channel of ``config.recording.channels`` that is its machine's tachometer, if any."""
    if config.machine is None:
        return None
    tach = load_machine_of(config.machine).gearbox.tachometer
    return tach.channel if tach is not None and tach.channel in config.recording.channels else None


@dataclass(frozen=True)
class DamageState:
    """One damage state of a sweep: its ``label``, ``level`` (``damage_level``, 0 = healthy),
    ``crack_level`` (fraction of the full crack length: the paper preset's sun-2 crack or a machine's
    single crack; 0 healthy; NaN for a chip or a missing tooth) and, in a machine config, ``damage``
    (the spec: ``healthy`` or ``gear:kind=level[,...]``)."""

    label: str
    level: int
    crack_level: float
    damage: str | None = None


def crack_label(crack_level: float) -> str:
    """Class label of a crack level (fraction): 0.3 -> ``"crack_30"``."""
    return f"crack_{round(100 * crack_level):02d}"


def damage_states(config: GenerationConfig) -> tuple[DamageState, ...]:
    """The sweep's damage states in level order: the crack levels sorted, or a machine's ``grid.damage``
    in list order."""
    g = config.grid
    if config.machine is None:
        return tuple(DamageState(crack_label(c), i, float(c)) for i, c in enumerate(sorted(g.crack_levels)))
    from gearml.physics.damage import parse_damage

    order = list(dict.fromkeys(g.labels))
    out = []
    for spec, label in zip(g.damage, g.labels, strict=True):
        damage = parse_damage(spec)
        if not damage:
            crack = 0.0
        elif len(damage) == 1 and damage[0].kind == "crack":
            crack = damage[0].level
        else:
            crack = math.nan
        out.append(DamageState(label, order.index(label), crack, spec))
    return tuple(out)


def n_units(config: GenerationConfig) -> int:
    """Recordings (work units) of the sweep, counted without building them (a grid's product of list
    lengths × repeats, or ``n_points`` × repeats)."""
    g = config.grid
    states = g.crack_levels if config.machine is None else g.damage
    points = (
        config.n_points
        if config.design == "random"
        else math.prod(len(v) for v in (states, g.loads_nm, g.speeds_rpm, g.snr_db, g.noise_colors))
    )
    return points * g.repeats


def records_per_unit(config: GenerationConfig) -> int:
    """Records cut from one simulated recording (as :func:`gearml.datasets.segment.segment_starts`)."""
    r = config.recording
    n_total = int(round(r.duration_s * r.fs_hz))
    hop = max(1, int(round(config.record_samples * (1.0 - r.overlap))))
    return (n_total - config.record_samples) // hop + 1


def _section(cls, data: Any, where: str, source: str):
    """The keys of table ``[where]`` converted by the field types of ``cls`` (:func:`gearml.configfile.
    convert`: a number where a number belongs, a whole number for counts, true/false, text)."""
    import typing

    from gearml.configfile import convert

    if not isinstance(data, dict):
        raise ValueError(f"{source}: [{where}] must be a table, got {type(data).__name__}")
    allowed = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ValueError(
            f"{source}: unknown config key(s) {[f'{where}.{k}' for k in unknown]}; "
            f"allowed in [{where}]: {sorted(allowed)}"
        )
    hints = typing.get_type_hints(cls)
    return {key: convert(value, hints[key], f"{where}.{key}", source) for key, value in data.items()}


def config_from_dict(
    data: dict[str, Any], source: str = "config", base_dir: str | os.PathLike | None = None
) -> GenerationConfig:
    """A :class:`GenerationConfig` from a parsed TOML/YAML mapping; unknown keys and bad values raise
    ``ValueError`` (an ``InputError``) naming ``source`` and the key. A relative ``machine`` path is
    resolved against ``base_dir`` (default: the working directory)."""
    from gearml.errors import InputError

    if not isinstance(data, dict):
        raise InputError(f"{source}: a config holds a table of keys, got {type(data).__name__}")
    data = dict(data)
    top = {f.name for f in fields(GenerationConfig)}
    unknown = sorted(set(data) - top)
    if unknown:
        raise InputError(f"{source}: unknown config key(s) {unknown}; allowed: {sorted(top)}")
    sections = {
        "grid": GridConfig(**_section(GridConfig, data.pop("grid", {}), "grid", source)),
        "recording": RecordingConfig(
            **_section(RecordingConfig, data.pop("recording", {}), "recording", source)
        ),
        "scatter": ScatterConfig(**_section(ScatterConfig, data.pop("scatter", {}), "scatter", source)),
    }
    for key in ("gearset", "simulation"):
        if key in data and not isinstance(data[key], dict):
            raise InputError(f"{source}: [{key}] must be a table of keyword overrides")
    if "machine" in data:
        machine = data["machine"]
        if not isinstance(machine, str) or not machine.strip():
            raise InputError(f"{source}: machine must be the path of a machine file (text), got {machine!r}")
        path = Path(os.path.expanduser(machine))
        if not path.is_absolute():
            path = Path(base_dir if base_dir is not None else Path.cwd()) / path
        data["machine"] = str(path.resolve())
    try:
        return GenerationConfig(**data, **sections)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{source}: {exc}") from exc


def load_config(path: str | os.PathLike) -> GenerationConfig:
    """Read a dataset config from ``.toml`` (or ``.yaml``/``.yml``) with :func:`gearml.configfile.read_file`
    (bounded: no YAML aliases, no deep nesting, at most 1 MiB); errors name the file and key."""
    from gearml.configfile import read_file

    return config_from_dict(read_file(path), source=str(Path(path)), base_dir=config_base_dir(path))


def config_base_dir(path: str | os.PathLike) -> Path:
    """Where a dataset config's relative paths start: the repository (the parent of the ``experiments/``
    folder the config sits in, at any depth), else the config's own folder."""
    folder = Path(path).resolve().parent
    for parent in (folder, *folder.parents):
        if parent.name == "experiments":
            return parent.parent
    return folder
