"""Levels of spectral lines at given orders (or frequencies), within a stated tolerance.

:func:`line_levels` reads a one-sided spectrum (amplitude or power, from
:func:`gearml.signals.order_tracking.order_spectrum` or ``one_sided_spectrum``) at a set of centres:

- ``how="peak"``: the largest value within ``centre ± tolerance`` (an amplitude spectrum gives the
  line's amplitude when the line sits on a bin; a Hann window loses at most 15 % between bins);
- ``how="sum"``: the sum over the same band divided by ``enbw_bins`` (pass the window's equivalent
  noise bandwidth in bins, 1.5 for Hann, with a power spectrum: the line's power A²/2 whatever
  leakage spreads it over the band).

The tolerance is in the axis' unit (orders for an order spectrum). It must cover the uncertainty of
where the line is: the resolution (1 / n_revolutions orders; at least half a bin is always used) plus
order × the relative error of the speed the angle came from. A centre outside the axis gives NaN.

Cost: two ``searchsorted`` and one max/sum per centre over the batch (~2 µs per centre).
"""

from __future__ import annotations

import numpy as np

from gearml.errors import InputError

__all__ = ["line_levels"]


def line_levels(
    axis, spectrum, centres, tolerance, *, how: str = "peak", enbw_bins: float = 1.0
) -> np.ndarray:
    """Per record and centre, the spectrum's peak (or sum) within ``centre ± tolerance``:
    (n_records, n_centres). ``tolerance``: scalar or one per centre."""
    axis = np.asarray(axis, dtype=float)
    S = np.atleast_2d(np.asarray(spectrum, dtype=float))
    if axis.ndim != 1 or S.shape[1] != axis.size or axis.size < 2:
        raise InputError(f"spectrum {S.shape} does not match its axis {axis.shape}")
    if how not in ("peak", "sum"):
        raise InputError(f"how must be 'peak' or 'sum', got {how!r}")
    centres = np.atleast_1d(np.asarray(centres, dtype=float))
    tol = np.broadcast_to(np.asarray(tolerance, dtype=float), centres.shape)
    if (tol < 0).any() or not np.isfinite(tol).all():
        raise InputError(f"tolerance must be >= 0, got {tolerance!r}")
    half_bin = 0.5 * (axis[1] - axis[0])
    tol = np.maximum(tol, half_bin * (1 + 1e-9))
    lo = np.searchsorted(axis, centres - tol, side="left")
    hi = np.searchsorted(axis, centres + tol, side="right")
    out = np.full((S.shape[0], centres.size), np.nan)
    for j in range(centres.size):
        if hi[j] > lo[j] and axis[0] - half_bin <= centres[j] <= axis[-1] + half_bin:
            band = S[:, lo[j] : hi[j]]
            out[:, j] = band.max(axis=1) if how == "peak" else band.sum(axis=1) / enbw_bins
    return out
