"""Band powers in shaft orders: 1/3-octave bands whose edges move with each record's shaft speed.

A band is fixed in orders (frequency / reference-shaft speed), so a record at 30 Hz and one at 50 Hz
put the same gear and bearing lines in the same band; structural resonances (fixed in Hz) move across
bands with speed. :func:`third_octave_order_bands` gives the band plan (centres 2^(k/3) orders, edges
centre·2^(∓1/6), k >= 0, up to a highest order), :func:`order_band_powers` the power of each record in
each band from its Hann-windowed power spectral density (``P(f) = 2|X(f)|² / (fs Σw²)``, units²/Hz, the
mean removed first), summed over the bins with ``f`` in ``[lo·f_ref, hi·f_ref)``: units² per band.
Cost: one rfft per record plus two searchsorted per band (about 0.1 ms for a 1 s record at 5120 Hz).
"""

from __future__ import annotations

import numpy as np

from gearml.errors import InputError

THIRD_OCTAVE_HALF_WIDTH = 2.0 ** (1.0 / 6.0)


def third_octave_order_bands(max_order: float) -> np.ndarray:
    """Band edges in orders, shape (n_bands, 2): centres 2^(k/3) for k = 0, 1, ... with the upper edge
    at most ``max_order`` (the Nyquist order of the fastest record: fs / 2 / speed)."""
    if not (np.isfinite(max_order) and max_order >= THIRD_OCTAVE_HALF_WIDTH):
        raise InputError(f"max_order must be at least {THIRD_OCTAVE_HALF_WIDTH:.3f}, got {max_order!r}")
    k_max = int(np.floor(3.0 * np.log2(max_order / THIRD_OCTAVE_HALF_WIDTH) + 1e-9))
    centres = 2.0 ** (np.arange(k_max + 1) / 3.0)
    return np.column_stack([centres / THIRD_OCTAVE_HALF_WIDTH, centres * THIRD_OCTAVE_HALF_WIDTH])


def band_names(edges_orders: np.ndarray) -> list[str]:
    """Feature names of the bands: ``band_o<centre>`` (centre in orders, 3 significant digits)."""
    centres = np.sqrt(edges_orders[:, 0] * edges_orders[:, 1])
    return [f"band_o{c:.3g}" for c in centres]


def order_band_powers(X, fs_hz: float, speed_hz, edges_orders) -> np.ndarray:
    """Power of every record of ``X`` (n_records, n_samples) in every order band: (n_records, n_bands).

    ``speed_hz``: the reference shaft's speed, one value per record (or a scalar); ``edges_orders``
    from :func:`third_octave_order_bands`. A band reaching above a record's Nyquist frequency is an
    ``InputError`` (the record is faster than the band plan allows).
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] < 8:
        raise InputError(f"records must be 2-D (n_records, n_samples >= 8), got shape {X.shape}")
    edges = np.asarray(edges_orders, dtype=np.float64)
    speed = np.broadcast_to(np.asarray(speed_hz, dtype=np.float64), (len(X),))
    if not np.all(np.isfinite(speed) & (speed > 0)):
        raise InputError("speed_hz must be a positive finite shaft speed for every record")
    nyquist = fs_hz / 2.0
    too_fast = edges[-1, 1] * speed > nyquist * (1 + 1e-9)
    if too_fast.any():
        fastest = speed[too_fast].max() * 60
        raise InputError(
            f"records {np.flatnonzero(too_fast)[:5].tolist()} turn at up to {fastest:.0f} rpm: the top band "
            f"(order {edges[-1, 1]:.1f}) lies above their Nyquist frequency {nyquist:g} Hz; the band plan "
            f"reaches {nyquist / edges[-1, 1] * 60:.0f} rpm at most"
        )
    n = X.shape[1]
    w = np.hanning(n + 1)[:-1]  # periodic Hann
    spectrum = np.fft.rfft((X - X.mean(axis=1, keepdims=True)) * w, axis=1)
    psd = np.abs(spectrum) ** 2 * (2.0 / (fs_hz * np.sum(w**2)))
    df = fs_hz / n
    cumulative = np.concatenate([np.zeros((len(X), 1)), np.cumsum(psd * df, axis=1)], axis=1)
    freqs = np.fft.rfftfreq(n, d=1.0 / fs_hz)
    lo = np.searchsorted(freqs, edges[None, :, 0] * speed[:, None], side="left")
    hi = np.searchsorted(freqs, edges[None, :, 1] * speed[:, None], side="left")
    rows = np.arange(len(X))[:, None]
    return cumulative[rows, hi] - cumulative[rows, lo]
