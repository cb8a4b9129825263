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
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tomllib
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
    """Levels swept: crack levels as fractions, loads in N·m, input speeds in rpm, SNR in dB."""

    crack_levels: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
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
    channels: tuple[str, ...] = ("sun2_accel", "housing_accel")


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

    def __post_init__(self) -> None:
        _validate(self)

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self), default=_float_default))

    def config_hash(self) -> str:
        """SHA-256 of everything that determines the data (all but ``description``), the gearml
        version and :data:`GENERATOR_REVISION`."""
        from gearml import __version__

        content = self.to_dict()
        content.pop("description")
        content["gearml_version"] = __version__
        content["generator_revision"] = GENERATOR_REVISION
        return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()

    @property
    def record_samples(self) -> int:
        return int(round(self.recording.record_duration_s * self.recording.fs_hz))


def _float_default(value: Any) -> Any:
    raise TypeError(f"config value {value!r} of type {type(value).__name__} is not storable")


def _validate(cfg: GenerationConfig) -> None:
    g, r, s = cfg.grid, cfg.recording, cfg.scatter
    if not cfg.name or any(c in cfg.name for c in "/\\") or cfg.name.startswith("."):
        raise ValueError(f"name must be a plain folder name, got {cfg.name!r}")
    if cfg.design not in DESIGNS:
        raise ValueError(f"design must be one of {DESIGNS}, got {cfg.design!r}")
    if cfg.design == "random" and cfg.n_points < 1:
        raise ValueError(f"n_points must be >= 1 for design = 'random', got {cfg.n_points}")
    for key, values in (
        ("crack_levels", g.crack_levels),
        ("loads_nm", g.loads_nm),
        ("speeds_rpm", g.speeds_rpm),
        ("snr_db", g.snr_db),
        ("noise_colors", g.noise_colors),
    ):
        if len(values) == 0:
            raise ValueError(f"grid.{key} must not be empty")
        if len(set(values)) != len(values):
            raise ValueError(f"grid.{key} has duplicates: {list(values)}")
    if any(not 0.0 <= c < 1.0 for c in g.crack_levels):
        raise ValueError(f"grid.crack_levels are fractions in [0, 1), got {list(g.crack_levels)}")
    if any(x < 0 for x in g.loads_nm):
        raise ValueError(f"grid.loads_nm must be >= 0 N·m, got {list(g.loads_nm)}")
    if any(not x > 0 for x in g.speeds_rpm):
        raise ValueError(f"grid.speeds_rpm must be > 0 rpm, got {list(g.speeds_rpm)}")
    if any(math.isnan(x) for x in g.snr_db):
        raise ValueError("grid.snr_db must be numbers in dB (inf = no noise)")
    bad = [c for c in g.noise_colors if c not in NOISE_COLORS]
    if bad:
        raise ValueError(f"grid.noise_colors {bad} unknown; allowed: {NOISE_COLORS}")
    if g.repeats < 1:
        raise ValueError(f"grid.repeats must be >= 1, got {g.repeats}")
    if not r.fs_hz > 0:
        raise ValueError(f"recording.fs_hz must be > 0 Hz, got {r.fs_hz}")
    if not 0 < r.record_duration_s <= r.duration_s:
        raise ValueError(
            f"recording.record_duration_s must be in (0, duration_s={r.duration_s}] s, "
            f"got {r.record_duration_s}"
        )
    if not 0 <= r.overlap < 1:
        raise ValueError(f"recording.overlap must be in [0, 1), got {r.overlap}")
    if r.transient_s is not None and r.transient_s < 0:
        raise ValueError(f"recording.transient_s must be >= 0 s, got {r.transient_s}")
    if not r.channels:
        raise ValueError("recording.channels must not be empty")
    for key in ("speed_std_fraction", "speed_fluctuation_fraction", "tolerance_fraction"):
        value = getattr(s, key)
        if not 0 <= value < 0.2:
            raise ValueError(f"scatter.{key} must be in [0, 0.2), got {value}")
    if not s.speed_fluctuation_hz > 0:
        raise ValueError(f"scatter.speed_fluctuation_hz must be > 0 Hz, got {s.speed_fluctuation_hz}")


def _section(cls, data: Any, where: str, source: str):
    if not isinstance(data, dict):
        raise ValueError(f"{source}: [{where}] must be a table, got {type(data).__name__}")
    allowed = {f.name: f for f in fields(cls)}
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise ValueError(
            f"{source}: unknown config key(s) {[f'{where}.{k}' for k in unknown]}; "
            f"allowed in [{where}]: {sorted(allowed)}"
        )
    values = {}
    for key, value in data.items():
        type_text = str(allowed[key].type)
        if type_text.startswith("tuple"):
            value = tuple(value) if isinstance(value, (list, tuple)) else (value,)
            if "float" in type_text:
                value = tuple(_as_float(v, f"{where}.{key}", source) for v in value)
        elif "float" in type_text and value is not None:
            value = _as_float(value, f"{where}.{key}", source)
        values[key] = value
    return values


def _as_float(value: Any, key: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{source}: {key} must be a number, got {value!r}")
    return float(value)


def config_from_dict(data: dict[str, Any], source: str = "config") -> GenerationConfig:
    """A :class:`GenerationConfig` from a parsed TOML/YAML mapping; unknown keys raise ``ValueError``."""
    data = dict(data)
    top = {f.name for f in fields(GenerationConfig)}
    unknown = sorted(set(data) - top)
    if unknown:
        raise ValueError(f"{source}: unknown config key(s) {unknown}; allowed: {sorted(top)}")
    sections = {
        "grid": GridConfig(**_section(GridConfig, data.pop("grid", {}), "grid", source)),
        "recording": RecordingConfig(
            **_section(RecordingConfig, data.pop("recording", {}), "recording", source)
        ),
        "scatter": ScatterConfig(**_section(ScatterConfig, data.pop("scatter", {}), "scatter", source)),
    }
    for key in ("gearset", "simulation"):
        if key in data and not isinstance(data[key], dict):
            raise ValueError(f"{source}: [{key}] must be a table of keyword overrides")
    if "seed" in data and (
        not isinstance(data["seed"], int) or isinstance(data["seed"], bool) or data["seed"] < 0
    ):
        raise ValueError(f"{source}: seed must be a non-negative integer, got {data['seed']!r}")
    try:
        return GenerationConfig(**data, **sections)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: {exc}") from exc


def load_config(path: str | os.PathLike) -> GenerationConfig:
    """Read a dataset config from ``.toml`` (or ``.yaml``/``.yml``); errors name the file and key."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such config file")
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(path.read_text()) or {}
        else:
            data = tomllib.loads(path.read_text())
    except Exception as exc:  # tomllib.TOMLDecodeError, yaml.YAMLError
        raise ValueError(f"{path}: cannot parse config ({type(exc).__name__}: {exc})") from exc
    return config_from_dict(data, source=str(path))
