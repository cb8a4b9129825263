"""Several rotations' time-synchronous averages from one upsampling; a shaft angle from the phase of a line.

A gearbox's components turn at their own rotations (the input shaft, an idler, the output, a sun
relative to its carrier): each needs a time-synchronous average (TSA) of its own. Here the record is
upsampled once, band-limited (FFT zero-padding to a fast length: ``scipy.fft.next_fast_len``, so a
record of 66,663 samples costs 1 ms, not 25), and every rotation reads it at its own angle grid:

- :func:`synchronous_averages`: records X (n, N) at ``fs_hz``, the input shaft's angle θ(t)
  (revolutions, (n, N)) and rotations ``(ratio, samples_per_rev, max_order)`` (a rotation turns
  ``ratio`` times per input revolution). Each rotation's grid is first at least as fine as the time
  samples (``fine`` points per revolution, the next power of two ≥ fs / the rotation's slowest
  frequency, so nothing folds), read by 4-point cubic convolution from the 2× upsampled record,
  averaged over the whole revolutions of the shortest record, then band-limited exactly in its own
  spectrum (orders ≤ ``max_order`` kept) and returned at ``samples_per_rev`` points per revolution;
  FFT bin k of a TSA is order k of its rotation.
- :func:`angle_domain`: one rotation's angle-domain records (no averaging), low-passed to
  ``max_order`` before the reading: the order spectrum of an envelope.
- :func:`line_angle`: no tachometer. The record's strongest line near ``order · speed`` (± ``search``,
  relative; refined in an 8× zero-padded spectrum by a parabola through the log magnitudes) is
  demodulated to base band and low-passed by a Gaussian (σ_t = 1 / (2π ``cutoff_hz``), applied in the
  frequency domain with the ends normalised as by a "constant" filter); its unwrapped phase gives
  θ(t) = (f_line t + Δφ(t) / 2π) / order. Keep ``cutoff_hz`` below the slowest shaft's frequency so a
  gear's own modulation (at its shaft order) is not taken into the angle.
- :func:`line_prominence`: how far each candidate order's line stands above its neighbourhood
  (median over records of log(peak within ±1 %) − log(median within ±5 %)): which mesh harmonic to
  track.

Cost per record (1 s at 66,667 Hz, three rotations; ``benchmarks/bench_signals.py`` has the TSA of one
rotation): about 6 ms for the three TSAs, most of it the cubic reading of 100,000 grid points.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.fft as sfft

from gearml.errors import InputError

from .order_tracking import _check_fs, _records, cubic_interpolate

__all__ = [
    "angle_domain",
    "whole_revolutions",
    "fast_length",
    "line_angle",
    "line_prominence",
    "synchronous_averages",
]

UPSAMPLE = 2
#: A rotation's grid keeps orders below this fraction of its samples per revolution (anti-alias edge).
MAX_ORDER_FRACTION = 0.45
_CHUNK = 16


def fast_length(n: int) -> int:
    """The next length ≥ ``n`` whose real FFT is fast (``scipy.fft.next_fast_len``)."""
    return int(sfft.next_fast_len(int(n), real=True))


def _check_angle(angle_rev, shape) -> np.ndarray:
    a = np.asarray(angle_rev, dtype=float)
    if a.ndim == 1:
        a = np.broadcast_to(a, shape)
    if a.shape != shape:
        raise InputError(f"angle_rev must have shape {shape[1:]} or {shape}, got {np.shape(angle_rev)}")
    if not (np.isfinite(a).all() and (np.diff(a, axis=1) > 0).all()):
        raise InputError("angle_rev must be finite and strictly increasing in every record")
    return a


def _positions(angle: np.ndarray, ratio: float, points_per_rev: int, n_rev: int) -> np.ndarray:
    """Fractional sample index of every grid point of the rotation (``ratio`` × the input angle)."""
    grid = np.arange(n_rev * points_per_rev) / points_per_rev / ratio  # input revolutions from the start
    index = np.arange(angle.shape[1], dtype=float)
    return np.stack([np.interp(grid + row[0], row, index) for row in angle])


def whole_revolutions(angle_rev, ratio: float = 1.0) -> np.ndarray:
    """Whole revolutions of a rotation (``ratio`` × the input angle) in every record: (n,) int;
    ``InputError`` for a record holding less than one."""
    angle = np.atleast_2d(np.asarray(angle_rev, dtype=float))
    span = ratio * (angle[:, -1] - angle[:, 0])
    whole = np.floor(span + 1e-9).astype(np.int64)
    if (whole < 1).any():
        worst = int(np.argmin(span))
        raise InputError(
            f"a rotation at {ratio:g} orders of the input shaft turns {span[worst]:.3f} times in record "
            f"{worst}; a time-synchronous average needs at least one whole revolution"
        )
    return whole


def _band_limit(F: np.ndarray, f_bin: float, cutoff_hz: float) -> None:
    """Low-pass one record's rFFT ``F`` in place at ``cutoff_hz`` (raised-cosine edge from 0.8 of it)."""
    lo, hi = int(0.8 * cutoff_hz / f_bin), int(math.ceil(cutoff_hz / f_bin))
    k = np.arange(lo, min(hi, F.shape[-1]))
    F[..., k] *= 0.5 * (1.0 + np.cos(np.pi * (k * f_bin - 0.8 * cutoff_hz) / (0.2 * cutoff_hz)))
    F[..., hi:] = 0.0


def _output_length(length: int, n_bins: int, f_bin: float, cutoff_hz: float) -> int:
    """Samples of a record resampled at four times its cutoff (2x the time rate without one)."""
    if not np.isfinite(cutoff_hz):
        return UPSAMPLE * length
    out = max(fast_length(int(math.ceil(UPSAMPLE * 2 * cutoff_hz / f_bin))), 2 * (n_bins - 1) // 4)
    return min(out, UPSAMPLE * length)


def synchronous_averages(X, fs_hz: float, angle_rev, rotations) -> list[np.ndarray]:
    """TSA of every rotation (module docstring): one (n, samples_per_rev) array per entry of
    ``rotations`` = ``[(ratio, samples_per_rev), ...]`` (the rotation turns ``ratio`` times per input
    revolution), from records X (n, N) and the input angle ``angle_rev`` (revolutions, (n, N)). Every
    record is averaged over its own whole revolutions: its TSA does not depend on the other records."""
    X = _records(X)
    fs_hz = _check_fs(fs_hz)
    angle = _check_angle(angle_rev, X.shape)
    n, N = X.shape
    length = fast_length(N)
    f_bin = fs_hz / length
    n_bins = length // 2 + 1
    slowest = np.min(np.diff(angle, axis=1), axis=1) * fs_hz  # input Hz, per record
    plans = []
    for ratio, spr in rotations:
        spr = int(spr)
        if not (ratio > 0 and spr >= 8):
            raise InputError(f"rotation {ratio!r}: need ratio > 0 and samples_per_rev >= 8, got {spr!r}")
        cutoff = MAX_ORDER_FRACTION * spr * ratio * slowest
        cutoff = np.where(cutoff < fs_hz / 2, cutoff, np.nan)
        out_length = np.array([_output_length(length, n_bins, f_bin, c) for c in cutoff])
        plans.append((float(ratio), spr, whole_revolutions(angle, ratio), cutoff, out_length))
    out = [np.empty((n, spr)) for _, spr, _, _, _ in plans]
    for start in range(0, n, _CHUNK):
        rows = np.arange(start, min(start + _CHUNK, n))
        F = sfft.rfft(X[rows], n=length, axis=1)
        if length % 2 == 0:
            F[:, -1] *= 0.5  # the Nyquist line splits into +/- fs/2 of the upsampled record
        for k, (ratio, spr, n_rev, cutoff, out_length) in enumerate(plans):
            G = F.copy()
            for j, r in enumerate(rows):
                if np.isfinite(cutoff[r]):
                    _band_limit(G[j], f_bin, cutoff[r])
            for revs, size in sorted({(int(n_rev[r]), int(out_length[r])) for r in rows}):
                sel = np.flatnonzero((n_rev[rows] == revs) & (out_length[rows] == size))
                Y = sfft.irfft(G[sel, : size // 2 + 1], n=size, axis=1) * (size / length)
                pos = _positions(angle[rows[sel]], ratio, spr, revs)
                tsa = cubic_interpolate(Y, (size / length) * pos).reshape(len(sel), revs, spr).mean(axis=1)
                out[k][rows[sel]] = tsa
    return out


def angle_domain(
    X, fs_hz: float, angle_rev, ratio: float, samples_per_rev: int, max_order: float, n_revolutions: int
):
    """Records on a uniform grid of one rotation (``ratio`` × the input angle) over ``n_revolutions`` from
    their start: (n, n_revolutions · samples_per_rev), each low-passed to ``max_order`` orders at its own
    fastest speed (raised-cosine edge from 0.8 of it) before the cubic reading, so nothing above the
    grid's Nyquist order folds (``max_order`` < samples_per_rev / 2)."""
    X = _records(X)
    fs_hz = _check_fs(fs_hz)
    angle = _check_angle(angle_rev, X.shape)
    if not 0 < max_order < samples_per_rev / 2:
        raise InputError("angle_domain: need 0 < max_order < samples_per_rev / 2")
    if (whole_revolutions(angle, ratio) < n_revolutions).any():
        raise InputError(f"angle_domain: a record holds fewer than {n_revolutions} revolutions")
    n, N = X.shape
    length = fast_length(N)
    f = sfft.rfftfreq(length, 1.0 / fs_hz)
    fastest = ratio * np.max(np.diff(angle, axis=1), axis=1) * fs_hz  # per record, Hz per order
    cut = max_order * fastest[:, None]
    edge = np.clip((f[None, :] - 0.8 * cut) / (0.2 * cut), 0.0, 1.0)
    low = sfft.irfft(sfft.rfft(X, n=length, axis=1) * (0.5 * (1.0 + np.cos(np.pi * edge))), n=length, axis=1)
    pos = _positions(angle, ratio, int(samples_per_rev), int(n_revolutions))
    return cubic_interpolate(low[:, :N], pos)


def _padded_spectrum(x: np.ndarray, factor: int):
    length = fast_length(factor * x.shape[1])
    return length, np.abs(sfft.rfft(x * np.hanning(x.shape[1]), n=length, axis=1))


def line_frequencies(X: np.ndarray, fs_hz: float, guess_hz, search: float) -> np.ndarray:
    """Frequency (Hz) of each record's strongest line within ``guess_hz`` ± ``search`` (relative), refined
    by a parabola through the log magnitudes of an 8× zero-padded Hann spectrum."""
    X = X - X.mean(axis=1, keepdims=True)
    length, S = _padded_spectrum(X, 8)
    guess = np.broadcast_to(np.asarray(guess_hz, dtype=float), (len(X),))
    out = np.empty(len(X))
    for r in range(len(X)):
        lo = max(1, int(math.ceil(guess[r] * (1 - search) * length / fs_hz)))
        hi = min(S.shape[1] - 2, int(math.floor(guess[r] * (1 + search) * length / fs_hz)))
        if hi < lo:
            raise InputError(f"no spectral line can be searched near {guess[r]:g} Hz at fs {fs_hz:g} Hz")
        k = lo + int(np.argmax(S[r, lo : hi + 1]))
        a, b, c = np.log(S[r, k - 1 : k + 2] + 1e-300)
        den = a - 2 * b + c
        shift = float(np.clip(0.5 * (a - c) / den, -0.5, 0.5)) if den < 0 else 0.0
        out[r] = (k + shift) * fs_hz / length
    return out


def line_angle(X, fs_hz: float, speed_hz, order: float, cutoff_hz: float, search: float = 0.02) -> np.ndarray:
    """Input-shaft angle (revolutions, (n, N)) of every sample from the phase of the line at ``order``
    (module docstring); ``speed_hz``: the input speed (one or per record) the search starts from."""
    X = _records(X)
    fs_hz = _check_fs(fs_hz)
    if not (order > 0 and cutoff_hz > 0):
        raise InputError(f"line_angle: order and cutoff_hz must be positive, got {order!r}, {cutoff_hz!r}")
    n, N = X.shape
    speed = np.broadcast_to(np.asarray(speed_hz, dtype=float), (n,))
    line = line_frequencies(X, fs_hz, order * speed, search)
    t = np.arange(N) / fs_hz
    sigma = fs_hz / (2 * np.pi * cutoff_hz)  # samples
    length = fast_length(N + int(math.ceil(4 * sigma)))
    f = sfft.fftfreq(length, 1.0 / fs_hz)
    gain = np.exp(-0.5 * (f / cutoff_hz) ** 2)
    ones = np.zeros(length)
    ones[:N] = 1.0
    weight = sfft.ifft(sfft.fft(ones) * gain).real[:N]
    out = np.empty((n, N))
    for r in range(n):
        z = (X[r] - X[r].mean()) * np.exp(-2j * np.pi * line[r] * t)
        base = sfft.ifft(sfft.fft(z, n=length) * gain)[:N] / weight
        phase = np.unwrap(np.angle(base))
        out[r] = (line[r] * t + (phase - phase[0]) / (2 * np.pi)) / order
    return out


def line_prominence(X, fs_hz: float, speed_hz, orders) -> np.ndarray:
    """Per candidate order (input orders): median over records of log(peak within ±1 %) − log(median
    within ±5 %) of the 4× zero-padded Hann spectrum; NaN for orders beyond 0.9 × Nyquist."""
    X = _records(X)
    fs_hz = _check_fs(fs_hz)
    X = X - X.mean(axis=1, keepdims=True)
    length, S = _padded_spectrum(X, 4)
    f = sfft.rfftfreq(length, 1.0 / fs_hz)
    speed = float(np.median(np.broadcast_to(np.asarray(speed_hz, dtype=float), (len(X),))))
    out = np.full(len(orders), np.nan)
    for j, order in enumerate(orders):
        fc = order * speed
        if fc > 0.9 * fs_hz / 2:
            continue
        near = (f > fc * 0.99) & (f < fc * 1.01)
        wide = (f > fc * 0.95) & (f < fc * 1.05)
        if near.any() and wide.any():
            out[j] = float(np.median(np.log(S[:, near].max(axis=1)) - np.log(np.median(S[:, wide], axis=1))))
    return out
