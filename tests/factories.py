"""Factories for the tests alone: analytic test signals, a synthetic gear-fault sweep, a small raw-record
problem, the example dataset and a small training config (the package keeps what docs and benchmarks
use: :mod:`gearml.datasets.examples`)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gearml.datasets.examples import example_recording, example_signals
from gearml.datasets.metadata import RecordingInfo, metadata_table, record_metadata
from gearml.datasets.store import write_dataset
from gearml.features.classical import GearSpec


def whole_period_sine(
    n_periods: int = 4, samples_per_period: int = 4096, amplitude: float = 1.0
) -> np.ndarray:
    """A sine over whole periods, sampled so that its peak (±amplitude) is a sample."""
    n = n_periods * samples_per_period
    return amplitude * np.sin(2 * np.pi * n_periods * np.arange(n) / n)


def square_wave(n: int = 1024, amplitude: float = 1.0) -> np.ndarray:
    """±amplitude alternating in blocks of n/8 samples (4 whole periods)."""
    return amplitude * np.where((np.arange(n) // max(1, n // 8)) % 2 == 0, 1.0, -1.0)


def two_tones(
    f1_hz: float, f2_hz: float, fs_hz: float, n: int, a1: float = 1.0, a2: float = 1.0
) -> np.ndarray:
    t = np.arange(n) / fs_hz
    return a1 * np.sin(2 * np.pi * f1_hz * t) + a2 * np.cos(2 * np.pi * f2_hz * t)


def synthetic_fault_sweep(
    levels=(0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7),
    n_per_level: int = 4,
    fs_hz: float = 5120.0,
    n_samples: int = 4096,
    gear: GearSpec | None = None,
    noise: float = 0.2,
    seed: int = 0,
):
    """Synthetic gear vibration with a local fault growing with the level (not physics, a test signal).

    Mesh tone (amplitude 1) at the gear's mesh frequency, amplitude-modulated at the fault frequency
    by depth ``level``, plus a short decaying impact train at the fault frequency whose amplitude is
    ``4 level²``, plus white noise. Returns (X (n_levels * n_per_level, n_samples), levels per record).
    """
    gear = gear or GearSpec(rotation_frequency_hz=6.0, mesh_order=30, sideband_order=3)
    rng = np.random.default_rng(seed)
    t = np.arange(n_samples) / fs_hz
    fm, ff = gear.mesh_frequency_hz, gear.fault_frequency_hz
    since_impact_s = ((t * ff) % 1.0) / ff
    impact = np.exp(-since_impact_s / 2e-3) * np.sin(2 * np.pi * 1200.0 * since_impact_s)
    rows, lv = [], []
    for level in levels:
        for _ in range(n_per_level):
            am = 1.0 + level * np.cos(2 * np.pi * ff * t)
            x = (
                am * np.sin(2 * np.pi * fm * t)
                + 4.0 * level**2 * impact
                + noise * rng.standard_normal(n_samples)
            )
            rows.append(x)
            lv.append(level)
    return np.asarray(rows), np.asarray(lv)


def synthetic_fault_metadata(levels, loads_nm=(0.0,), speed_rpm: float = 700.0) -> pd.DataFrame:
    """Dataset metadata (:mod:`gearml.datasets.metadata`) for records of ``synthetic_fault_sweep`` x loads."""
    uniq = sorted(set(np.asarray(levels).tolist()))
    frames = []
    for load in loads_nm:
        for i, level in enumerate(levels):
            info = RecordingInfo(
                recording_id=f"synthetic-L{load:g}-c{level:.2f}",
                label=f"crack_{round(100 * level):d}",
                damage_level=uniq.index(level),
                source="synthetic",
                crack_level=float(level),
                speed_rpm=speed_rpm,
                load_nm=float(load),
                run=i,
            )
            frames.append(record_metadata(info, [0.0]))
    return metadata_table(frames)


def example_problem(
    n_recordings_per_level: int = 4,
    records_per_recording: int = 6,
    n_levels: int = 3,
    n_loads: int = 3,
    seed: int = 0,
    snr_db=(10.0, 20.0),
    fs_hz: float = 1024.0,
) -> tuple[np.ndarray, pd.DataFrame]:
    """A small raw-record problem for tests and docs, from the one example generator.

    Recording ``r`` of each damage level runs at load ``(0, 20, 40, 60, 80)[r % n_loads]`` % and is made
    by :func:`gearml.datasets.examples.example_recording` (one channel ``ch`` of 1 s records at
    ``fs_hz``: mesh tone + resonance bursts growing with the level + white noise at each record's
    labelled ``snr_db``, records cycling through ``snr_db``). Returns ``(records (n, n_samples), metadata)``.
    """
    loads = (0, 20, 40, 60, 80)
    if not 1 <= n_loads <= len(loads):
        raise ValueError(f"n_loads must be in 1..{len(loads)}, got {n_loads}")
    if n_levels < 1 or n_recordings_per_level < 1:
        raise ValueError(
            f"n_levels and n_recordings_per_level must be >= 1, got {n_levels}, {n_recordings_per_level}"
        )
    rng = np.random.default_rng(seed)
    rows, blocks = [], []
    for level in range(n_levels):
        for r in range(n_recordings_per_level):
            load = loads[r % n_loads]
            records, record_snr = example_recording(
                level,
                float(load),
                rng,
                snr_db=snr_db,
                records_per_recording=records_per_recording,
                n_samples=int(fs_hz),
                fs_hz=fs_hz,
                channels=("ch",),
            )
            blocks.append(records["ch"])
            info = RecordingInfo(
                f"rec{len(rows) + 1:03d}", f"level{level}", level, "example", load_percent=float(load), run=r
            )
            rows.append(record_metadata(info, np.arange(records_per_recording), snr_db=record_snr))
    return np.concatenate(blocks, axis=0), metadata_table(rows)


def example_dataset(
    datasets_dir: str | os.PathLike, name: str = "example", fs_hz: float = 1024.0, **kwargs: Any
):
    """Write :func:`example_signals` as dataset ``<datasets_dir>/<name>`` and return it loaded."""
    signals, metadata = example_signals(fs_hz=fs_hz, **kwargs)
    return write_dataset(
        Path(datasets_dir) / name,
        signals,
        metadata,
        fs_hz,
        units={c: "m/s^2" for c in signals},
        overwrite=True,
    )


def example_config(
    dataset: str = "example", models=("lda", "kfda"), name: str = "gearml-example", **sections: Any
) -> dict[str, Any]:
    """A small training config (the dict form of an experiment TOML) for the synthetic example dataset
    (:func:`example_dataset`)."""
    raw: dict[str, Any] = {
        "experiment": {"name": name, "registered_model": name, "seed": 0},
        "dataset": {"name": dataset},
        "features": {"set": "paper"},
        "ranking": {"method": "fisher", "k": "all"},
        "evaluation": {
            "schemes": ["grouped_cv", "leave_one_load_out"],
            "cv_folds": 3,
            "noise_snr_db": [10.0],
        },
        "models": [{"name": m} for m in models],
    }
    raw.update(sections)
    return raw


#: A one-pair gearbox (12 and 24 teeth) for angle-domain features of records at 300-900 rpm.
PAIR_GEARBOX = {
    "name": "pair",
    "input_shaft": "input",
    "speed_min_rpm": 300.0,
    "speed_max_rpm": 900.0,
    "shafts": [{"name": "input"}, {"name": "output"}],
    "gears": [
        {"name": "pinion", "teeth": 12, "shaft": "input"},
        {"name": "wheel", "teeth": 24, "shaft": "output"},
    ],
    "meshes": [{"name": "stage", "gears": ["pinion", "wheel"]}],
}


def pair_gearbox_toml(
    speed_min_rpm: float, speed_max_rpm: float, teeth=(20, 40), tachometer_pulses: int | None = None
) -> str:
    """A one-pair gearbox file (pinion on the input shaft, wheel on the output), as TOML text; with
    ``tachometer_pulses`` a tachometer on the input shaft."""
    tachometer = (
        f'[tachometer]\nshaft = "input"\npulses_per_rev = {tachometer_pulses}\n' if tachometer_pulses else ""
    )
    return f"""name = "pair"
input_shaft = "input"
speed_min_rpm = {float(speed_min_rpm)}
speed_max_rpm = {float(speed_max_rpm)}
{tachometer}[[shafts]]
name = "input"
[[shafts]]
name = "output"
[[gears]]
name = "pinion"
teeth = {teeth[0]}
shaft = "input"
[[gears]]
name = "wheel"
teeth = {teeth[1]}
shaft = "output"
[[meshes]]
name = "stage"
gears = ["pinion", "wheel"]
"""


def gear_train_records(
    gearbox,
    n: int,
    *,
    fs_hz: float = 8192.0,
    duration_s: float = 1.5,
    speed_hz: float = 30.0,
    load: float = 1.0,
    fault: str | None = None,
    depth: float = 0.25,
    seed: int = 0,
    tachometer: bool = True,
    noise: float = 0.3,
) -> np.ndarray:
    """Synthetic vibration of a gear train (not physics, a test signal): every mesh of ``gearbox`` (a
    ``Gearbox``) at its order of the input angle, three harmonics of amplitudes (1, 0.5, 0.3) × ``load``
    (each record ±2 %, its own phases), a line at every shaft's speed, white noise of std ``noise``; the
    input speed ``speed_hz`` ± 0.5 % per record with a 0.3 % ripple at 0.7 Hz. ``fault``: that gear's mesh
    amplitude- and phase-modulated once per turn of its own rotation (its ``sync_order``), depth
    ``depth`` (AM) and ``depth`` × harmonic rad (FM). Returns records (n, [1 or 2] × samples): the
    channel ``vib`` and, with ``tachometer``, ``tach`` (10 pulses per input revolution, 0-5 V)."""
    rng = np.random.default_rng(seed)
    N = int(round(fs_hz * duration_s))
    t = np.arange(N) / fs_hz
    rows = []
    for _ in range(n):
        f = speed_hz * (1 + 0.005 * rng.standard_normal())
        theta = f * t + 0.003 * f / (2 * np.pi * 0.7) * np.sin(2 * np.pi * 0.7 * t + rng.uniform(0, 6.3))
        theta += rng.uniform(0, 1)
        x = noise * rng.standard_normal(N)
        for mesh, order in gearbox.mesh_orders.items():
            env, pm = 1.0, 0.0
            for h, a in zip((1, 2, 3), (1.0, 0.5, 0.3), strict=True):
                if fault is not None and gearbox.gear_lines[fault].mesh == mesh:
                    phase = 2 * np.pi * gearbox.gear_lines[fault].sync_order * theta + 0.4
                    env, pm = 1 + depth * np.cos(phase), h * depth * np.sin(phase)
                amp = a * load * (1 + 0.02 * rng.standard_normal())
                x += amp * env * np.cos(2 * np.pi * h * order * theta + rng.uniform(0, 6.3) + pm)
        for order in {abs(o) for o in gearbox.shaft_orders.values() if abs(o) > 0}:
            x += 0.05 * load * np.cos(2 * np.pi * order * theta + 0.5)
        channels = [x]
        if tachometer:
            channels.append(np.where(np.mod(10 * theta, 1.0) < 0.5, 5.0, 0.0))
        rows.append(np.concatenate(channels))
    return np.asarray(rows)


def gear_train_conditions(
    n: int, speed_hz: float, load_class: str, recording: str, start: int = 0
) -> pd.DataFrame:
    """Conditions of ``n`` records of one recording (``speed_rpm``, ``load_class``, ``recording_id``)."""
    return pd.DataFrame(
        {
            "recording_id": [recording] * n,
            "speed_rpm": np.full(n, 60.0 * speed_hz),
            "load_nm": np.nan,
            "load_percent": np.nan,
            "load_class": [load_class] * n,
            "segment_index": np.arange(start, start + n),
        }
    )
