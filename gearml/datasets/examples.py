"""Small synthetic examples for docs, benchmarks and tests: gear-like recordings over levels and loads.

One generator, :func:`example_recording`, makes every piece of synthetic example data in gearml:
gear-like records whose impulse amplitude grows with the damage level: a mesh tone with a
load-dependent amplitude plus one decaying resonance burst per fault period of height
``impulse_amplitude * level`` (times the load factor), on one or more channels, then white noise
added per record and channel at that record's labelled ``snr_db`` by
:func:`gearml.signals.noise.add_noise` (``SNR_dB = 10·log10(mean(x²) / noise variance)`` of the
record), so the ``snr_db`` column is the SNR the record really has. :func:`example_signals` lays
recordings out over levels × loads (with their metadata: write them with
:func:`gearml.datasets.write_dataset`). Levels are separable from the
crest/impulse/kurtosis indicators at every load, so a correct pipeline reaches an accuracy near 0.9-1
under leave-one-load-out.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd


def example_recording(
    level: int,
    load_percent: float,
    rng: np.random.Generator,
    *,
    snr_db: Sequence[float] | float = (10.0, 20.0),
    records_per_recording: int = 3,
    n_samples: int = 1024,
    fs_hz: float = 1024.0,
    channels: Sequence[str] = ("acc_x", "acc_y"),
    fault_hz: float = 8.0,
    mesh_hz: float = 96.0,
    impulse_amplitude: float = 3.0,
    resonance_hz: float = 300.0,
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """One synthetic recording cut into records: (channel -> (records_per_recording, n_samples), SNR per
    record in dB). Record k gets ``snr_db[k % len(snr_db)]`` (a number: every record); ``inf`` = no noise.
    """
    from gearml.signals.noise import add_noise

    if int(level) != level or level < 0:
        raise ValueError(f"level must be an integer >= 0, got {level!r}")
    if records_per_recording < 1 or n_samples < 1:
        raise ValueError(
            f"records_per_recording and n_samples must be >= 1, got {records_per_recording}, {n_samples}"
        )
    if not fs_hz > 2 * max(fault_hz, mesh_hz, resonance_hz) or not fault_hz > 0:
        raise ValueError(
            f"fs_hz={fs_hz} Hz must exceed twice fault_hz, mesh_hz and resonance_hz (> 0), got "
            f"{fault_hz}, {mesh_hz}, {resonance_hz} Hz"
        )
    levels_db = np.atleast_1d(np.asarray(snr_db, dtype=float))
    if levels_db.ndim != 1 or levels_db.size == 0:
        raise ValueError(f"snr_db must be a number or a non-empty sequence of dB values, got {snr_db!r}")
    record_snr = levels_db[np.arange(records_per_recording) % levels_db.size]
    t = np.arange(n_samples * records_per_recording) / fs_hz
    t_ring = np.arange(int(0.03 * fs_hz)) / fs_hz
    ring = np.exp(-t_ring / 0.004) * np.sin(2 * np.pi * resonance_hz * t_ring)
    gain = 1.0 + load_percent / 100.0
    start = rng.integers(0, int(fs_hz / fault_hz))
    pulses = np.zeros(t.size)
    pulses[start :: int(round(fs_hz / fault_hz))] = 1.0
    bursts = np.convolve(pulses, ring)[: t.size]  # one decaying resonance per fault period
    out = {}
    for c_index, c in enumerate(channels):
        tone = gain * np.sin(2 * np.pi * mesh_hz * t + c_index)
        x = tone + impulse_amplitude * level * gain * bursts * (1.0 + 0.2 * c_index)
        out[c] = add_noise(x.reshape(records_per_recording, n_samples), record_snr, "white", rng)
    return out, record_snr


def example_signals(
    n_levels: int = 3,
    loads_percent=(0.0, 50.0, 100.0),
    recordings_per_condition: int = 2,
    records_per_recording: int = 3,
    n_samples: int = 1024,
    fs_hz: float = 1024.0,
    channels=("acc_x", "acc_y"),
    fault_hz: float = 8.0,
    mesh_hz: float = 96.0,
    snr_db=(10.0, 20.0),
    impulse_amplitude: float = 3.0,
    resonance_hz: float = 300.0,
    seed: int = 0,
) -> tuple[dict[str, np.ndarray], pd.DataFrame]:
    """Synthetic records (channel -> (n_records, n_samples)) and their metadata (one row per record):
    :func:`example_recording` for every level × load × ``recordings_per_condition``; the records of a
    recording cycle through ``snr_db`` (dB, the noise they really carry; ``inf`` = noise-free)."""
    from .metadata import RecordingInfo, metadata_table, record_metadata

    rng = np.random.default_rng(seed)
    signals: dict[str, list[np.ndarray]] = {c: [] for c in channels}
    rows = []
    for level in range(n_levels):
        for load in loads_percent:
            for rep in range(recordings_per_condition):
                recording_id = f"L{level}_load{load:g}_r{rep}"
                records, record_snr = example_recording(
                    level,
                    load,
                    rng,
                    snr_db=snr_db,
                    records_per_recording=records_per_recording,
                    n_samples=n_samples,
                    fs_hz=fs_hz,
                    channels=channels,
                    fault_hz=fault_hz,
                    mesh_hz=mesh_hz,
                    impulse_amplitude=impulse_amplitude,
                    resonance_hz=resonance_hz,
                )
                for c in channels:
                    signals[c].append(records[c])
                info = RecordingInfo(
                    recording_id=recording_id,
                    label="healthy" if level == 0 else f"damage{level}",
                    damage_level=level,
                    source="example",
                    crack_level=level / max(n_levels - 1, 1),
                    speed_rpm=600.0,
                    load_percent=float(load),
                    run=rep,
                )
                starts = np.arange(records_per_recording) * n_samples / fs_hz
                rows.append(record_metadata(info, starts, snr_db=record_snr))
    return {c: np.concatenate(v, axis=0) for c, v in signals.items()}, metadata_table(rows)
