"""Shaft speed without a tachometer: the strongest spectral line near an expected order.

:func:`speed_from_spectrum` searches each record's Hann-windowed, zero-padded amplitude spectrum
between ``order · speed_min`` and ``order · speed_max`` (e.g. the mesh order of a gear, whose line
is usually the strongest), refines the peak by a parabola through the log amplitudes of the three
bins around it, and returns speed = line frequency / order.

Resolution: the record's spectral bin is fs / n_samples Hz, so the speed is resolved to
``resolution_rpm = 60 · fs / (n_samples · order)``; the interpolated peak is typically within a few
hundredths of a bin for a clean line (``tests/test_signals.py`` checks 0.1 bin). A higher order
gives a finer resolution, but a range wide enough to hold a neighbouring strong line (another mesh
harmonic, a sideband) can catch it: keep ``order · (speed_max − speed_min)`` below the spacing of
the strong lines. Peaks within two bins (the Hann main lobe) of the range's edges are flagged
(``at_range_edge``): the true line may lie outside and only its skirt be inside.

Cost per record: one rFFT of 2 · n_samples points (1 s at 5120 Hz: ~0.1 ms; at 66,667 Hz: ~3 ms).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gearml.errors import InputError

from .order_tracking import _check_fs, _records

__all__ = ["SpeedEstimate", "speed_from_spectrum"]


@dataclass(frozen=True, eq=False)
class SpeedEstimate:
    """Per-record speed estimates (rpm) from a spectral line, with the resolution they carry."""

    speed_rpm: np.ndarray
    line_frequency_hz: np.ndarray
    order: float
    resolution_rpm: float
    at_range_edge: np.ndarray

    def to_dataframe(self):
        import pandas as pd

        return pd.DataFrame(
            {
                "speed_rpm": self.speed_rpm,
                "line_frequency_hz": self.line_frequency_hz,
                "at_range_edge": self.at_range_edge,
                "resolution_rpm": self.resolution_rpm,
            }
        )


def speed_from_spectrum(
    X, fs_hz: float, order: float, speed_min_rpm: float, speed_max_rpm: float, *, zero_pad: int = 2
) -> SpeedEstimate:
    """Speed of the reference shaft of each record (n_records, n_samples) from the strongest line
    at ``order`` (line frequency / shaft speed) within [speed_min_rpm, speed_max_rpm]."""
    X = _records(X)
    fs_hz = _check_fs(fs_hz)
    if not (np.isfinite(order) and order > 0):
        raise InputError(f"order must be positive, got {order!r}")
    if not 0 < speed_min_rpm < speed_max_rpm:
        raise InputError(f"need 0 < speed_min_rpm < speed_max_rpm, got {speed_min_rpm!r}, {speed_max_rpm!r}")
    n = X.shape[1]
    f_lo, f_hi = order * speed_min_rpm / 60.0, order * speed_max_rpm / 60.0
    if f_hi >= fs_hz / 2:
        raise InputError(
            f"order {order:g} at speed_max_rpm {speed_max_rpm:g} is {f_hi:g} Hz, above the Nyquist frequency "
            f"{fs_hz / 2:g} Hz"
        )
    n_fft = int(zero_pad) * n
    df = fs_hz / n_fft
    k_lo, k_hi = int(np.ceil(f_lo / df)), int(np.floor(f_hi / df))
    if k_hi - k_lo < 2:
        raise InputError(
            f"the search range {f_lo:g}-{f_hi:g} Hz holds fewer than 3 spectral bins of {df:g} Hz; "
            "use longer records or a wider speed range"
        )
    w = np.hanning(n + 2)[1:-1]
    x = X - X.mean(axis=1, keepdims=True)
    spec = np.abs(np.fft.rfft(x * w, n=n_fft, axis=1))[:, k_lo - 1 : k_hi + 2]
    band = spec[:, 1:-1]
    k = np.argmax(band, axis=1) + 1  # index into spec (one guard bin each side)
    rows = np.arange(len(X))
    a, b, c = (np.log(np.maximum(spec[rows, k + d], 1e-300)) for d in (-1, 0, 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = np.where(a - 2 * b + c < 0, 0.5 * (a - c) / (a - 2 * b + c), 0.0)
    f_line = (k_lo - 1 + k + np.clip(delta, -0.5, 0.5)) * df
    lobe = 2.0 * fs_hz / n  # Hann main-lobe half width: a peak this close to an edge may be a line outside
    edge = (f_line - f_lo < lobe) | (f_hi - f_line < lobe)
    return SpeedEstimate(60.0 * f_line / order, f_line, float(order), 60.0 * fs_hz / (n * order), edge)
