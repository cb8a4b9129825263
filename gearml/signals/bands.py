"""Band powers: 1/3-octave bands fixed in shaft orders (moving with each record's speed) or in Hz.

A band fixed in orders (frequency / reference-shaft speed) puts the same gear and bearing lines in the
same band at 30 Hz and at 50 Hz; a band fixed in Hz keeps a structural resonance in one band whatever
the speed. :func:`third_octave_bands` gives a band plan (centres ``reference·2^((k + offset)/3)``, edges
centre·2^(∓1/6), inside [low, high]); :func:`band_powers` the power of each record in each band from its
Hann-windowed power spectral density (``P(f) = 2|X(f)|² / (fs Σw²)``, units²/Hz, the mean removed
first), summed over the bins with ``f`` in ``[lo·scale, hi·scale)`` (scale: the record's shaft speed in
Hz for order bands, 1 for Hz bands): units² per band. ``offset`` (a fraction of a band) places a second
plan between the first's edges. Cost: one rfft per record plus two searchsorted per band (about 0.1 ms
for a 1 s record at 5120 Hz).
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

from gearml.errors import InputError

THIRD_OCTAVE_HALF_WIDTH = 2.0 ** (1.0 / 6.0)


def third_octave_bands(low: float, high: float, reference: float = 1.0, offset: float = 0.0) -> np.ndarray:
    """Band edges, shape (n_bands, 2): centres ``reference·2^((k + offset)/3)`` for every integer k
    whose band [centre·2^(-1/6), centre·2^(1/6)) lies inside [low, high] (same unit as ``reference``:
    orders with reference 1, Hz with reference 1000)."""
    if not (np.isfinite(low) and np.isfinite(high) and 0 < low < high):
        raise InputError(f"band limits must satisfy 0 < low < high, got {low!r}, {high!r}")
    if not 0.0 <= offset < 1.0:
        raise InputError(f"offset must be a fraction of a band in [0, 1), got {offset!r}")
    k_lo = int(np.ceil(3.0 * np.log2(low * THIRD_OCTAVE_HALF_WIDTH / reference) - offset - 1e-9))
    k_hi = int(np.floor(3.0 * np.log2(high / THIRD_OCTAVE_HALF_WIDTH / reference) - offset + 1e-9))
    if k_hi < k_lo:
        raise InputError(f"no 1/3-octave band fits between {low:g} and {high:g}")
    # every edge computed once, so that neighbours share it exactly (a line on an edge falls in one band)
    edges = reference * 2.0 ** ((np.arange(k_lo, k_hi + 2) + offset - 0.5) / 3.0)
    return np.column_stack([edges[:-1], edges[1:]])


def third_octave_order_bands(max_order: float, offset: float = 0.0) -> np.ndarray:
    """Order bands from the one centred on order 1 (or the first after it, with ``offset``) up to
    ``max_order`` (the Nyquist order of the fastest record: fs / 2 / speed)."""
    if not (np.isfinite(max_order) and max_order >= THIRD_OCTAVE_HALF_WIDTH):
        raise InputError(f"max_order must be at least {THIRD_OCTAVE_HALF_WIDTH:.3f}, got {max_order!r}")
    return third_octave_bands(1.0 / THIRD_OCTAVE_HALF_WIDTH, max_order, 1.0, offset)


def band_names(edges: np.ndarray, unit: str = "o") -> list[str]:
    """Feature names of the bands: ``band_<unit><centre>`` (``o``: orders, ``hz``: Hz; 3 significant
    digits of the centre)."""
    centres = np.sqrt(edges[:, 0] * edges[:, 1])
    return [f"band_{unit}{c:.3g}" for c in centres]


def band_powers(X, fs_hz: float, edges, scale_hz=1.0) -> np.ndarray:
    """Power of every record of ``X`` (n_records, n_samples) in every band: (n_records, n_bands).

    ``edges`` from :func:`third_octave_bands`, in Hz times ``scale_hz`` (for order bands: the reference
    shaft's speed in Hz, one value per record or a scalar). A band reaching above a record's Nyquist
    frequency is an ``InputError`` (for order bands: the record is faster than the band plan allows).
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] < 8:
        raise InputError(f"records must be 2-D (n_records, n_samples >= 8), got shape {X.shape}")
    edges = np.asarray(edges, dtype=np.float64)
    speed = np.broadcast_to(np.asarray(scale_hz, dtype=np.float64), (len(X),))
    if not np.all(np.isfinite(speed) & (speed > 0)):
        raise InputError("the band scale (shaft speed, Hz) must be positive and finite for every record")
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
    cumulative = _cumulative_psd(X, float(fs_hz))
    freqs = np.fft.rfftfreq(n, d=1.0 / fs_hz)
    lo = np.searchsorted(freqs, edges[None, :, 0] * speed[:, None], side="left")
    hi = np.searchsorted(freqs, edges[None, :, 1] * speed[:, None], side="left")
    rows = np.arange(len(X))[:, None]
    return cumulative[rows, hi] - cumulative[rows, lo]


#: The last records' cumulative power spectra (:func:`_cumulative_psd`), keyed by a digest of their
#: samples: the order and Hz band families of a channel read the same spectrum of the same records.
_SPECTRA: dict[tuple, np.ndarray] = {}


def _cumulative_psd(X: np.ndarray, fs_hz: float) -> np.ndarray:
    """(n_records, n_lines + 1): the cumulative one-sided PSD × line width of every record (periodic Hann,
    mean removed), starting at 0; computed once for records seen by the previous call."""
    import hashlib

    X = np.ascontiguousarray(X)
    key = (X.shape, fs_hz.hex(), hashlib.blake2b(X.view(np.uint8), digest_size=20).digest())
    found = _SPECTRA.get(key)
    if found is not None:
        return found
    n = X.shape[1]
    w = np.hanning(n + 1)[:-1]  # periodic Hann
    spectrum = sfft.rfft((X - X.mean(axis=1, keepdims=True)) * w, axis=1)
    psd = np.abs(spectrum) ** 2 * (2.0 / (fs_hz * np.sum(w**2)))
    df = fs_hz / n
    cumulative = np.concatenate([np.zeros((len(X), 1)), np.cumsum(psd * df, axis=1)], axis=1)
    cumulative.setflags(write=False)
    _SPECTRA.clear()  # one entry: the next family of the same channel and records reads it
    _SPECTRA[key] = cumulative
    return cumulative
