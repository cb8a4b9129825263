"""Envelope analysis: analytic band signal, envelope, squared-envelope order spectrum.

A local fault (a cracked tooth, a bearing spall) excites a structural resonance once per fault
period; demodulating a band around the resonance and taking the spectrum of the squared envelope
shows lines at the fault order and its harmonics (Randall & Antoni 2011). The band is in Hz (a
resonance does not move with speed); the envelope is then order-tracked, so the fault lines sit at
fixed orders.

- :func:`analytic_band`: analytic signal of ``band_hz = (f_lo, f_hi)`` by FFT masking (positive
  frequencies in the band doubled, the rest zeroed; an ideal band-pass, zero phase; ``None``: the
  whole band above DC).
- :func:`envelope`: its magnitude; :func:`squared_envelope`: its squared magnitude.
- :func:`squared_envelope_order_spectrum`: squared envelope → angle resampling
  (:func:`gearml.signals.order_tracking.angle_resample`) → one-sided amplitude order spectrum
  (Hann, mean removed). A tone a·cos carrier modulated as (1 + m cos 2π q θ) shows a line of
  a² m at order q (the squared envelope is a² (1 + m cos)²).

Cost per record (1 s at 5120 Hz): analytic band ~0.15 ms (FFT + inverse FFT of n points); the
order spectrum adds the resampling (~0.1 ms) and one rFFT.
"""

from __future__ import annotations

import math

import numpy as np

from gearml.errors import InputError

from .order_tracking import _check_fs, _records, angle_resample, order_spectrum

__all__ = ["analytic_band", "envelope", "squared_envelope", "squared_envelope_order_spectrum", "check_band"]


def check_band(band_hz, fs_hz: float) -> tuple[float, float] | None:
    """``band_hz`` as (f_lo, f_hi) with 0 <= f_lo < f_hi <= fs/2, or None; else ``InputError``."""
    if band_hz is None:
        return None
    try:
        lo, hi = (float(v) for v in band_hz)
    except (TypeError, ValueError):
        raise InputError(f"band_hz must be (f_lo, f_hi) in Hz or None, got {band_hz!r}") from None
    if not (0.0 <= lo < hi <= fs_hz / 2 * (1 + 1e-12)):
        raise InputError(f"band_hz must satisfy 0 <= f_lo < f_hi <= fs/2 = {fs_hz / 2:g} Hz, got {band_hz!r}")
    return lo, hi


def analytic_band(X, fs_hz: float, band_hz=None) -> np.ndarray:
    """Analytic signal of each record restricted to ``band_hz``: complex (n_records, n_samples)."""
    X = _records(X)
    fs_hz = _check_fs(fs_hz)
    band = check_band(band_hz, fs_hz)
    n = X.shape[1]
    f = np.fft.fftfreq(n, 1.0 / fs_hz)
    lo, hi = band if band is not None else (0.0, fs_hz / 2)
    gain = np.where((f > max(lo, 0.0)) & (f <= hi), 2.0, 0.0)
    if n % 2 == 0 and hi >= fs_hz / 2:
        gain[n // 2] = 1.0  # Nyquist bin is shared by both sides
    if not gain.any():
        raise InputError(f"band_hz {band_hz!r} holds no frequency bin of a {n}-sample record at {fs_hz:g} Hz")
    return np.fft.ifft(np.fft.fft(X, axis=1) * gain, axis=1)


def envelope(X, fs_hz: float, band_hz=None) -> np.ndarray:
    """|analytic band signal|: (n_records, n_samples)."""
    return np.abs(analytic_band(X, fs_hz, band_hz))


def squared_envelope(X, fs_hz: float, band_hz=None) -> np.ndarray:
    """|analytic band signal|²: (n_records, n_samples)."""
    a = analytic_band(X, fs_hz, band_hz)
    return a.real**2 + a.imag**2


def squared_envelope_order_spectrum(
    X,
    fs_hz: float,
    band_hz=None,
    *,
    speed_hz=None,
    angle_rev=None,
    max_order: float | None = None,
    samples_per_rev: int | None = None,
    window: str = "hann",
) -> tuple[np.ndarray, np.ndarray]:
    """Order spectrum of the squared envelope of ``band_hz``: ``(orders (K,), amplitude (n_records, K))``.

    Orders of the rotation given by ``speed_hz`` or ``angle_rev`` (as in ``angle_resample``).
    ``max_order`` sets the angular sampling (next power of two ≥ 2.5 · max_order samples/rev, the
    envelope low-passed to match) when ``samples_per_rev`` is not given.
    """
    env2 = squared_envelope(X, fs_hz, band_hz)
    if samples_per_rev is None and max_order is not None:
        if not (np.isfinite(max_order) and max_order > 0):
            raise InputError(f"max_order must be positive, got {max_order!r}")
        samples_per_rev = max(8, int(2 ** math.ceil(math.log2(2.5 * max_order))))
    xa, spr = angle_resample(
        env2, fs_hz, speed_hz=speed_hz, angle_rev=angle_rev, samples_per_rev=samples_per_rev
    )
    return order_spectrum(xa, spr, window=window)
