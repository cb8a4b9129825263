"""Computed order tracking: records resampled from uniform time to uniform shaft angle.

A record x(t) and the angle θ(t) of a chosen rotation (revolutions, increasing) give
x(θ) on the grid θ0 + k / samples_per_rev, k = 0 .. n_revolutions·samples_per_rev − 1, so FFT
bin j of n whole revolutions is order j / n: a line at a fixed order stays on one bin whatever the
speed, at 30 Hz as at 50 Hz and through a run-up.

The angle is either a constant speed (``speed_hz``, one value or one per record: θ = f t) or
sampled angles (``angle_rev``, shape (n_samples,) or (n_records, n_samples), e.g. from
:mod:`gearml.signals.tachometer`). Interpolation: the record is first upsampled 2× by FFT
zero-padding (band-limited, exact for content below fs/2 away from the record's ends), then read
by 4-point cubic convolution (Keys 1981, a = −1/2): a tone at 0.2 fs keeps its amplitude to 0.2 %
(cubic alone loses 2.5 %, linear interpolation ~13 %).

Anti-aliasing: where the angular grid is coarser than the time grid (samples_per_rev · f < fs at the
record's lowest speed f_min), the record is first low-passed at 0.45 · samples_per_rev · f_min
(FFT mask with a raised-cosine edge from 0.8 of it), so orders above the angle-domain Nyquist
cannot fold back. The default samples_per_rev (next power of two ≥ fs / f_mean) upsamples and
needs no filter at constant speed.

Why not a package: the maintained candidates found (rota-order: GPL-3.0-or-later, pre-alpha with
changing signatures; MATLAB-only tools) are either licence-incompatible with gearml (MIT) or not
Python; this is ~100 lines of numpy/scipy, vectorised over records and checked against analytic
signals in ``tests/test_signals.py``.

Cost per record (1 s at 5120 Hz; ``benchmarks/bench_signals.py``): 0.2 ms at constant speed (6
revolutions at 1024 samples/rev: one rFFT/irFFT pair for the upsampling and filter, four gathers);
1.1 ms with a sampled ``angle_rev`` (per-record ``np.interp`` and 2-D gathers).
"""

from __future__ import annotations

import math

import numpy as np

from gearml.errors import InputError

from .spectrum import one_sided_spectrum

__all__ = [
    "angle_resample",
    "cubic_interpolate",
    "default_samples_per_rev",
    "order_spectrum",
    "resample_positions",
]

_CHUNK = 256


def _records(X, name: str = "X") -> np.ndarray:
    X = np.asarray(X)
    if X.dtype == object or not np.issubdtype(X.dtype, np.number) or np.iscomplexobj(X):
        raise InputError(f"{name} must be a real numeric array, got dtype {X.dtype}")
    if X.ndim == 1:
        X = X[None, :]
    if X.ndim != 2 or X.shape[1] < 4:
        raise InputError(f"{name} must be (n_records, n_samples >= 4), got shape {X.shape}")
    return np.ascontiguousarray(X, dtype=np.float64)


def _check_fs(fs_hz) -> float:
    if isinstance(fs_hz, bool) or not np.isfinite(fs_hz) or fs_hz <= 0:
        raise InputError(f"fs_hz must be a positive sampling rate in Hz, got {fs_hz!r}")
    return float(fs_hz)


def default_samples_per_rev(fs_hz: float, speed_hz: float) -> int:
    """Next power of two at or above fs / speed: the angle grid is at least as fine as the time grid."""
    return int(2 ** math.ceil(math.log2(max(fs_hz / speed_hz, 2.0))))


def cubic_interpolate(X: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """``X`` (n_records, n) at fractional sample positions ``pos`` ((m,) shared or (n_records, m)),
    4-point cubic convolution (Keys, a = −1/2); positions are clipped to [0, n − 1]."""
    n = X.shape[1]
    pos = np.clip(pos, 0.0, n - 1.0)
    i = np.floor(pos).astype(np.intp)
    t = pos - i
    t2 = t * t
    t3 = t2 * t
    w = (
        -0.5 * t3 + t2 - 0.5 * t,
        1.5 * t3 - 2.5 * t2 + 1.0,
        -1.5 * t3 + 2.0 * t2 + 0.5 * t,
        0.5 * t3 - 0.5 * t2,
    )
    out = None
    for k, wk in zip((-1, 0, 1, 2), w, strict=True):
        idx = np.clip(i + k, 0, n - 1)
        v = X[:, idx] if idx.ndim == 1 else np.take_along_axis(X, idx, axis=1)
        out = v * wk if out is None else out + v * wk
    return out


def _angles(X, fs_hz, speed_hz, angle_rev):
    """(speed per record (n,), angle array or None) after checks."""
    n_rec, n = X.shape
    if (speed_hz is None) == (angle_rev is None):
        raise InputError("give exactly one of speed_hz (constant speed) and angle_rev (sampled angle)")
    if speed_hz is not None:
        s = np.broadcast_to(np.asarray(speed_hz, dtype=float), (n_rec,)).copy()
        if not (np.isfinite(s).all() and (s > 0).all()):
            raise InputError(f"speed_hz must be positive and finite, got {np.unique(s)[:5].tolist()}")
        return s, None
    a = np.asarray(angle_rev, dtype=float)
    if a.ndim == 1:
        a = np.broadcast_to(a, (n_rec, a.shape[0]))
    if a.shape != X.shape:
        raise InputError(f"angle_rev must have shape {(n,)} or {X.shape}, got {np.shape(angle_rev)}")
    d = np.diff(a, axis=1)
    if not (np.isfinite(a).all() and (d > 0).all()):
        rows = np.flatnonzero(~(np.isfinite(a).all(axis=1) & (d > 0).all(axis=1)))
        raise InputError(
            f"angle_rev must be finite and strictly increasing; not so in record(s) {rows[:10].tolist()}"
        )
    return d.mean(axis=1) * fs_hz, a


def resample_positions(
    n_samples: int,
    fs_hz: float,
    *,
    speed_hz=None,
    angle_rev=None,
    samples_per_rev: int | None = None,
    n_revolutions: int | None = None,
    n_records: int = 1,
):
    """Plan of :func:`angle_resample`: ``(pos, samples_per_rev, n_revolutions, min_speed_hz)``.

    ``pos``: fractional sample index of each angle-grid point, (m,) when every record has the same
    constant speed, else (n_records, m); ``min_speed_hz`` per record (for the anti-alias filter).
    Raises ``InputError`` when a record holds less than one revolution.
    """
    fs_hz = _check_fs(fs_hz)
    dummy = np.empty((n_records, n_samples))
    speeds, angles = _angles(dummy, fs_hz, speed_hz, angle_rev)
    if angles is None:
        span = (n_samples - 1) * speeds / fs_hz  # revolutions covered by each record
        min_speed = speeds
    else:
        span = angles[:, -1] - angles[:, 0]
        min_speed = np.diff(angles, axis=1).min(axis=1) * fs_hz
    whole = int(math.floor(span.min() + 1e-9))
    if whole < 1:
        worst = int(np.argmin(span))
        raise InputError(
            f"records of {n_samples} samples are shorter than one revolution (record {worst} covers "
            f"{span[worst]:.3f} rev at {speeds[worst]:g} Hz, fs {fs_hz:g} Hz); angle-domain processing needs "
            "at least one"
        )
    n_rev = whole if n_revolutions is None else int(n_revolutions)
    if not 1 <= n_rev <= whole:
        raise InputError(
            f"n_revolutions must be in 1..{whole} (whole revolutions in the records), got {n_revolutions!r}"
        )
    spr = default_samples_per_rev(fs_hz, float(speeds.mean())) if samples_per_rev is None else samples_per_rev
    if isinstance(spr, bool) or not isinstance(spr, int | np.integer) or spr < 4:
        raise InputError(f"samples_per_rev must be an integer >= 4, got {samples_per_rev!r}")
    grid = np.arange(n_rev * spr) / spr  # revolutions from the record's start angle
    if angles is None:
        if np.all(speeds == speeds[0]):
            pos = grid * (fs_hz / speeds[0])
        else:
            pos = grid[None, :] * (fs_hz / speeds)[:, None]
    else:
        idx = np.arange(n_samples, dtype=float)
        pos = np.empty((n_records, grid.size))
        for r in range(n_records):
            pos[r] = np.interp(grid + angles[r, 0], angles[r], idx)
    return pos, int(spr), n_rev, min_speed


def _band_limited(X: np.ndarray, fs_hz: float, cutoff_hz: np.ndarray | None, upsample: int) -> np.ndarray:
    """Records upsampled ``upsample``× by FFT zero-padding (band-limited interpolation) and, where
    ``cutoff_hz`` (one per record, NaN = none) is set, low-passed with a raised-cosine edge from 0.8
    to 1.0 of it; zero phase."""
    n = X.shape[1]
    F = np.fft.rfft(X, axis=1)
    if cutoff_hz is not None and np.isfinite(cutoff_hz).any():
        f = np.fft.rfftfreq(n, 1.0 / fs_hz)
        rows = np.flatnonzero(np.isfinite(cutoff_hz))
        c = np.asarray(cutoff_hz)[rows, None]
        edge = np.clip((f[None, :] - 0.8 * c) / (0.2 * c), 0.0, 1.0)
        F[rows] *= 0.5 * (1.0 + np.cos(np.pi * edge))
    if upsample == 1:
        return np.fft.irfft(F, n=n, axis=1)
    if n % 2 == 0:
        F[:, -1] *= 0.5  # the Nyquist line splits into +/- fs/2 of the longer record
    return np.fft.irfft(F, n=upsample * n, axis=1) * upsample


def _resample(X, fs_hz, pos, cutoff_hz, upsample):
    """Cubic interpolation at ``pos`` after band-limited upsampling (and the anti-alias filter)."""
    if upsample == 1 and cutoff_hz is None:
        return cubic_interpolate(X, pos)
    Y = _band_limited(X, fs_hz, cutoff_hz, upsample)
    return cubic_interpolate(Y, pos * upsample)


def angle_resample(
    X,
    fs_hz: float,
    *,
    speed_hz=None,
    angle_rev=None,
    samples_per_rev: int | None = None,
    n_revolutions: int | None = None,
    anti_alias: bool = True,
    upsample: int = 2,
) -> tuple[np.ndarray, int]:
    """Records ``X`` (n_records, n_samples) on a uniform angle grid: ``(x_angle, samples_per_rev)``.

    ``x_angle`` is (n_records, n_revolutions · samples_per_rev), starting at each record's first
    sample; ``n_revolutions`` defaults to the whole revolutions of the shortest record. Give
    ``speed_hz`` (Hz of the rotation to follow: scalar or (n_records,)) or ``angle_rev`` (its angle
    in revolutions at every sample). ``upsample``: band-limited (FFT) upsampling before the cubic
    interpolation (1 = none). Records shorter than one revolution raise ``InputError``.
    """
    X = _records(X)
    fs_hz = _check_fs(fs_hz)
    pos, spr, _, min_speed = resample_positions(
        X.shape[1], fs_hz, speed_hz=speed_hz, angle_rev=angle_rev, samples_per_rev=samples_per_rev,
        n_revolutions=n_revolutions, n_records=len(X),
    )  # fmt: skip
    up = _check_upsample(upsample)
    cutoff = 0.45 * spr * min_speed
    cutoff = np.where(anti_alias & (cutoff < 0.5 * fs_hz), cutoff, np.nan)
    out = np.empty((len(X), pos.shape[-1]))
    for s in range(0, len(X), _CHUNK):
        p = pos if pos.ndim == 1 else pos[s : s + _CHUNK]
        c = cutoff[s : s + _CHUNK]
        out[s : s + _CHUNK] = _resample(X[s : s + _CHUNK], fs_hz, p, c if np.isfinite(c).any() else None, up)
    return out, spr


def _check_upsample(upsample) -> int:
    if isinstance(upsample, bool) or not isinstance(upsample, int | np.integer) or upsample < 1:
        raise InputError(f"upsample must be a positive integer, got {upsample!r}")
    return int(upsample)


def order_spectrum(
    x_angle, samples_per_rev: int, *, window: str = "hann", spectrum: str = "amplitude"
) -> tuple[np.ndarray, np.ndarray]:
    """One-sided order spectrum of angle-domain records: ``(orders (K,), s (n_records, K))``.

    ``gearml.signals.spectrum.one_sided_spectrum`` with samples per revolution as the rate (a line
    of amplitude A at an order on a bin shows A); resolution 1 / n_revolutions orders.
    """
    return one_sided_spectrum(x_angle, float(samples_per_rev), spectrum=spectrum, window=window)
