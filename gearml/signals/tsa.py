"""Time-synchronous average (angle domain) and the regular / residual / difference signals of a gear.

TSA: the record resampled to ``samples_per_rev`` points per revolution of the synchronising rotation
(:func:`gearml.signals.order_tracking.angle_resample`, constant speed or sampled angle) and averaged
over its whole revolutions: (n_records, samples_per_rev); FFT bin k of the TSA is order k of that
rotation. Non-synchronous content falls as 1/sqrt(n_revolutions).

With Z the mesh order (tooth count) and q the sideband spacing (fault order / rotation order, both
in orders of the synchronising rotation), :func:`tsa_components` splits a TSA into

- regular signal: shaft orders 1..``shaft_orders`` and mesh harmonics h·Z (h = 1..``n_harmonics``);
- residual r = TSA − mean − regular;
- difference d = residual − sidebands h·Z ± m·q (m = 1..``n_sidebands``);
- envelope: |analytic signal| of the TSA band-passed to Z ± Z/2 (for NB4);
- line amplitudes A(h·Z) and A(h·Z ± m·q) (one-sided amplitude spectrum of the TSA).

Cost per record (``benchmarks/bench_signals.py``; 1 s at 5120 Hz synchronised to 6 Hz: 6 revolutions
× 1024 points): TSA 0.2 ms (2× band-limited upsampling and cubic interpolation, as
``angle_resample``), components 0.04 ms; 22 ms for 1 s at 66,667 Hz with a sampled angle (29
revolutions × 4096 points).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gearml.errors import InputError

from .order_tracking import _CHUNK, _check_fs, _check_upsample, _records, _resample, resample_positions

__all__ = ["TSAComponents", "time_synchronous_average", "tsa_components", "gear_line_orders"]


def time_synchronous_average(
    X,
    fs_hz: float,
    *,
    speed_hz=None,
    angle_rev=None,
    samples_per_rev: int | None = None,
    n_revolutions: int | None = None,
    upsample: int = 2,
) -> np.ndarray:
    """TSA of each record over the whole revolutions of the rotation at ``speed_hz`` (scalar or per
    record) or with sampled angle ``angle_rev`` (revolutions): (n_records, samples_per_rev).

    ``samples_per_rev`` defaults to the next power of two ≥ fs / speed (no down-sampling, so no
    anti-alias filter is needed; a smaller one is low-passed as in ``angle_resample``); ``upsample``
    as there. Records shorter than one revolution raise ``InputError``.
    """
    X = _records(X)
    fs_hz = _check_fs(fs_hz)
    pos, spr, n_rev, min_speed = resample_positions(
        X.shape[1], fs_hz, speed_hz=speed_hz, angle_rev=angle_rev, samples_per_rev=samples_per_rev,
        n_revolutions=n_revolutions, n_records=len(X),
    )  # fmt: skip
    up = _check_upsample(upsample)
    cutoff = 0.45 * spr * min_speed
    cutoff = np.where(cutoff < 0.5 * fs_hz, cutoff, np.nan)
    out = np.empty((len(X), spr))
    for s in range(0, len(X), _CHUNK):
        x = X[s : s + _CHUNK]
        c = cutoff[s : s + _CHUNK]
        y = _resample(
            x, fs_hz, pos if pos.ndim == 1 else pos[s : s + _CHUNK], c if np.isfinite(c).any() else None, up
        )
        out[s : s + _CHUNK] = y.reshape(len(x), n_rev, spr).mean(axis=1)
    return out


@dataclass
class TSAComponents:
    """Signals derived from a batch of TSAs (n_records, samples_per_rev) and the line amplitudes."""

    tsa: np.ndarray
    regular: np.ndarray
    residual: np.ndarray
    difference: np.ndarray
    envelope: np.ndarray
    mesh_amplitudes: np.ndarray  # (n_records, n_harmonics)
    sideband_amplitudes: np.ndarray  # (n_records, n_harmonics, 2 * n_sidebands): lower (far..near), upper
    mesh_order: int
    sideband_order: int
    n_sidebands: int


def gear_line_orders(
    mesh_order: int,
    sideband_order: int,
    n_harmonics: int,
    n_sidebands: int,
    shaft_orders: int,
    samples_per_rev: int,
):
    """Integer orders (mesh (H,), sidebands (H, 2M), shaft (S,)) of :func:`tsa_components`;
    ``InputError`` when the TSA spectrum (samples_per_rev / 2 orders) cannot hold them."""
    for name, v in (("mesh_order", mesh_order), ("sideband_order", sideband_order),
                    ("n_harmonics", n_harmonics), ("n_sidebands", n_sidebands)):  # fmt: skip
        if isinstance(v, bool) or int(v) != v or v < 1:
            raise InputError(f"{name} must be a positive integer, got {v!r}")
    mesh = int(mesh_order) * np.arange(1, int(n_harmonics) + 1)
    m = int(sideband_order) * np.arange(1, int(n_sidebands) + 1)
    side = np.concatenate([mesh[:, None] - m[None, ::-1], mesh[:, None] + m[None, :]], axis=1)
    shaft = np.arange(1, int(shaft_orders) + 1)
    if side.min() < 0 or side.max() >= samples_per_rev // 2:
        raise InputError(
            f"samples_per_rev={samples_per_rev} cannot hold mesh harmonic {n_harmonics} of order "
            f"{mesh_order} "
            f"and its sidebands (order {side.max()}); raise samples_per_rev or lower n_harmonics/n_sidebands"
        )
    return mesh, side, shaft


def tsa_components(
    tsa,
    mesh_order: int,
    *,
    sideband_order: int = 1,
    n_harmonics: int = 3,
    n_sidebands: int = 1,
    shaft_orders: int = 1,
) -> TSAComponents:
    """Regular, residual, difference and envelope signals of TSAs (module docstring) and line amplitudes."""
    tsa = np.atleast_2d(np.asarray(tsa, dtype=float))
    spr = tsa.shape[1]
    mesh, side, shaft = gear_line_orders(
        mesh_order, sideband_order, n_harmonics, n_sidebands, shaft_orders, spr
    )
    F = np.fft.rfft(tsa, axis=1)
    amp = 2.0 * np.abs(F) / spr
    keep_regular = np.zeros(F.shape[1], bool)
    keep_regular[mesh] = True
    keep_regular[shaft] = True
    keep_side = np.zeros(F.shape[1], bool)
    keep_side[side.ravel()] = True
    keep_side &= ~keep_regular
    regular = np.fft.irfft(np.where(keep_regular, F, 0), n=spr, axis=1)
    residual_F = np.where(keep_regular, 0, F)
    residual_F[:, 0] = 0
    residual = np.fft.irfft(residual_F, n=spr, axis=1)
    difference = np.fft.irfft(np.where(keep_side, 0, residual_F), n=spr, axis=1)
    # envelope of the band Z ± Z/2 around the mesh fundamental (analytic signal from the one-sided FFT)
    z = int(mesh_order)
    half = max(1, z // 2)
    band = np.zeros(spr)
    band[max(1, z - half) : min(spr // 2, z + half + 1)] = 2.0
    envelope = np.abs(np.fft.ifft(np.fft.fft(tsa, axis=1) * band, axis=1))
    return TSAComponents(
        tsa, regular, residual, difference, envelope, amp[:, mesh], amp[:, side], z, int(sideband_order),
        int(n_sidebands),
    )  # fmt: skip
