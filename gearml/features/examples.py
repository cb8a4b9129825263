"""Example factories for tests and docs: analytic test signals and a synthetic gear-fault sweep."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .classical import GearSpec

__all__ = [
    "whole_period_sine",
    "square_wave",
    "two_tones",
    "synthetic_fault_sweep",
    "synthetic_fault_metadata",
]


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
    from gearml.datasets.metadata import RecordingInfo, metadata_table, record_metadata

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
