"""One-sided spectra: the one spectrum convention of gearml (feature bank, simulator plots, order analysis).

Amplitude spectrum: a sinusoid of amplitude A on a bin shows A (``2|X_k|/Σw``, DC and Nyquist not
doubled); power spectrum: the mean power on the bin (``A²/2`` for that sinusoid).
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

from .windows import get_window

SPECTRUM_KINDS = ("amplitude", "power")


def one_sided_spectrum(
    X, fs_hz: float, *, spectrum: str = "amplitude", window: str = "boxcar", remove_mean: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """One-sided spectrum of each row of ``X`` (n_records, n_samples): ``(freqs_hz (K,), s (n_records, K))``.

    ``spectrum``: ``"amplitude"`` or ``"power"`` (see the module docstring); ``window``: any
    ``scipy.signal.get_window`` name (periodic form); ``remove_mean``: subtract each row's mean first.
    ``fs_hz`` is the sampling rate (Hz): with samples per revolution instead, the axis is in orders.
    """
    if spectrum not in SPECTRUM_KINDS:
        raise ValueError(f"spectrum must be one of {SPECTRUM_KINDS}, got {spectrum!r}")
    if not (np.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"fs_hz must be a positive sampling rate, got {fs_hz!r}")
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] < 2:
        raise ValueError(f"X must be 2-D (n_records, n_samples >= 2), got shape {X.shape}")
    n = X.shape[1]
    w = get_window(window, n, fftbins=True)
    y = X - X.mean(axis=1, keepdims=True) if remove_mean else X
    spec = np.abs(sfft.rfft(y * w, axis=1)) / w.sum()
    interior = slice(1, None) if n % 2 else slice(1, -1)
    if spectrum == "power":
        spec **= 2
    spec[:, interior] *= 2.0
    return np.fft.rfftfreq(n, d=1.0 / fs_hz), spec


def amplitude_spectrum(signal, fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Single-sided amplitude spectrum of one record with a Hann window (a pure sine of amplitude A
    on a bin shows A), mean removed: ``(freq_hz (K,), amplitude (K,))`` in the signal's units."""
    x = np.asarray(signal, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"signal must be one record (1-D), got shape {x.shape}")
    freq, amp = one_sided_spectrum(x[None, :], fs_hz, window="hann")
    return freq, amp[0]
