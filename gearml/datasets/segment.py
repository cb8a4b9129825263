"""Cutting recordings into equal records, as the paper cuts 36 s at 5120 Hz into 18 records of 2 s."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


def record_length(
    fs_hz: float, record_duration_s: float | None = None, record_samples: int | None = None
) -> int:
    """Samples per record from a duration (s) or a sample count (exactly one of the two)."""
    if (record_duration_s is None) == (record_samples is None):
        raise ValueError("give exactly one of record_duration_s (s) and record_samples")
    if record_samples is not None:
        if int(record_samples) != record_samples or record_samples < 1:
            raise ValueError(f"record_samples must be a positive integer, got {record_samples}")
        return int(record_samples)
    if not record_duration_s > 0:
        raise ValueError(f"record_duration_s must be > 0 s, got {record_duration_s}")
    n = int(round(record_duration_s * fs_hz))
    if n < 1:
        raise ValueError(
            f"record_duration_s={record_duration_s} s at fs={fs_hz} Hz is shorter than one sample"
        )
    return n


def _count(param: str, value, minimum: int, name: str, extra: str = "") -> int:
    """``value`` as an int, or ``ValueError`` naming ``param`` unless it is a whole number >= ``minimum``."""
    try:
        ok = not isinstance(value, bool) and int(value) == value and value >= minimum
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        allowed = f"an integer >= {minimum}" + (f" {extra}" if extra else "")
        raise ValueError(f"{name}: {param} must be {allowed}, got {value!r}")
    return int(value)


def segment_starts(
    n_samples: int,
    record_samples: int,
    overlap: float = 0.0,
    max_records: int | None = None,
    name: str = "signal",
) -> np.ndarray:
    """Start indices of equal records of ``record_samples`` with fractional ``overlap`` in [0, 1).

    The hop is ``round(record_samples * (1 - overlap))``; the remainder at the end is dropped.
    Raises ``ValueError`` naming ``name`` when the recording is shorter than one record, and naming the
    parameter for ``n_samples`` < 0, ``record_samples`` < 1, ``overlap`` outside [0, 1) (NaN included) or
    ``max_records`` < 1 (counts must be integers).
    """
    n_samples = _count("n_samples", n_samples, 0, name)
    record_samples = _count("record_samples", record_samples, 1, name)
    if not 0.0 <= overlap < 1.0:
        raise ValueError(f"{name}: overlap must be a fraction in [0, 1), got {overlap!r}")
    if max_records is not None:
        max_records = _count("max_records", max_records, 1, name, "or None")
    if n_samples < record_samples:
        raise ValueError(
            f"{name}: recording of {n_samples} samples is shorter than one record of {record_samples} samples"
        )
    hop = max(1, int(round(record_samples * (1.0 - overlap))))
    starts = np.arange(0, n_samples - record_samples + 1, hop, dtype=np.int64)
    if max_records is not None:
        starts = starts[:max_records]
    return starts


def segment(
    signal: np.ndarray,
    record_samples: int,
    overlap: float = 0.0,
    max_records: int | None = None,
    name: str = "signal",
) -> tuple[np.ndarray, np.ndarray]:
    """Cut a 1-D signal into records: returns (records (n_records, record_samples), start indices)."""
    signal = np.asarray(signal)
    if signal.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D signal, got shape {signal.shape}")
    starts = segment_starts(signal.size, record_samples, overlap, max_records, name)
    # rows of a strided view, copied: no (n_records, record_samples) index array beside the records
    windows = np.lib.stride_tricks.sliding_window_view(signal, int(record_samples))
    return windows[starts], starts


def segment_channels(
    signals: Mapping[str, np.ndarray],
    record_samples: int,
    overlap: float = 0.0,
    max_records: int | None = None,
    name: str = "recording",
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Cut equal-length channels at the same start indices: (channel -> records, start indices)."""
    lengths = {c: np.asarray(v).size for c, v in signals.items()}
    if len(set(lengths.values())) != 1:
        raise ValueError(f"{name}: channels differ in length {lengths}")
    out: dict[str, np.ndarray] = {}
    starts = np.empty(0, dtype=np.int64)
    for channel, values in signals.items():
        out[channel], starts = segment(
            values, record_samples, overlap, max_records, name=f"{name}[{channel}]"
        )
    return out, starts
