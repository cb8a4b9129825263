"""Tachometer processing: pulse times, shaft angle θ(t) and instantaneous speed.

Pulse detection (:func:`pulse_times`): a Schmitt trigger. The signal's low and high levels are
its 0.1 and 99.9 percentiles (robust to a few spikes); a pulse starts where the signal, having been
below ``low = level_lo + (0.5 − hysteresis/2)·range``, rises above
``high = level_lo + (0.5 + hysteresis/2)·range`` (default hysteresis 0.2 of the range, so noise
up to ±10 % of the pulse height cannot chatter). The pulse time is the last crossing of the mid
level before that, linearly interpolated between the two samples around it (sub-sample: the
error on a clean edge is a small fraction of a sample). ``edge="falling"`` detects the other edge.

Checks, each an ``InputError`` naming the problem: a flat channel or no pulses; fewer than
``min_pulses`` pulses (default one revolution + 1); irregular pulses: an interval that differs by
more than ``max_jump`` (default 30 %) from the median of its neighbours (a missed or extra pulse),
named by its time.

:class:`ShaftAngle`: pulse k sits at angle k / pulses_per_rev revolutions; θ(t) is the cubic
spline through those points (linear with the end speeds beyond the first / last pulse), the speed
its derivative. Unequal spacing of the pulse wheel's marks (the PHM 2009 tachometer has ±1 %)
shows as a speed ripple at pulses_per_rev orders; ``once_per_rev=True`` uses every
pulses_per_rev-th pulse only, which removes it at the cost of time resolution.

Cost per record (1 s at 66,667 Hz, 300 pulses): pulse detection ~1 ms; ``ShaftAngle`` ~0.2 ms;
angle at every sample ~1 ms.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline

from gearml.errors import InputError

__all__ = ["pulse_times", "ShaftAngle", "shaft_angle_from_tachometer"]


def pulse_times(
    tach,
    fs_hz: float,
    *,
    hysteresis: float = 0.2,
    edge: str = "rising",
    min_pulses: int = 2,
    max_jump: float = 0.3,
    levels: tuple[float, float] | None = None,
) -> np.ndarray:
    """Pulse times (s, from the first sample) of one tachometer record (1-D), see the module docstring.

    ``levels``: (low, high) signal levels of the pulses (default: 0.1 / 99.9 percentiles).
    """
    x = np.asarray(tach, dtype=float)
    if x.ndim != 1 or x.size < 3:
        raise InputError(f"tachometer record must be 1-D with at least 3 samples, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise InputError("tachometer record contains NaN or inf")
    if edge not in ("rising", "falling"):
        raise InputError(f"edge must be 'rising' or 'falling', got {edge!r}")
    if not 0.0 <= hysteresis < 1.0:
        raise InputError(f"hysteresis must be a fraction in [0, 1), got {hysteresis!r}")
    lo, hi = np.percentile(x, [0.1, 99.9]) if levels is None else levels
    span = hi - lo
    if not span > 1e-12 * max(1.0, abs(hi)):
        raise InputError(f"tachometer channel is flat (levels {lo:.4g} to {hi:.4g}): no pulses")
    y = (x - lo) / span if edge == "rising" else (hi - x) / span  # rising edges of y in 0..1
    above, below = y > 0.5 + hysteresis / 2, y < 0.5 - hysteresis / 2
    # Schmitt trigger state: the last definite level (forward fill of the above/below decisions)
    definite = above | below
    last = np.maximum.accumulate(np.where(definite, np.arange(y.size), -1))
    state = np.where(last >= 0, above[np.maximum(last, 0)], False) & (last >= 0)
    known = last >= 0
    starts = np.flatnonzero(state[1:] & ~state[:-1] & known[:-1]) + 1  # low -> high transitions
    # the mid-level crossing at or before each transition
    mid = np.flatnonzero((y[:-1] < 0.5) & (y[1:] >= 0.5)) + 1
    k = np.searchsorted(mid, starts, side="right") - 1
    ok = k >= 0
    j = mid[k[ok]]
    frac = (0.5 - y[j - 1]) / (y[j] - y[j - 1])
    times = (j - 1 + frac) / float(fs_hz)
    if times.size == 0:
        raise InputError(
            f"tachometer channel shows no pulses (levels {lo:.4g} to {hi:.4g}, no {edge} edge through the "
            f"hysteresis band)"
        )
    if times.size < max(2, min_pulses):
        raise InputError(
            f"tachometer channel has {times.size} pulse(s); at least {max(2, min_pulses)} needed"
        )
    dt = np.diff(times)
    if dt.size >= 3:
        pad = np.pad(dt, 2, mode="reflect")
        windows = np.lib.stride_tricks.sliding_window_view(pad, 5)
        neighbours = np.median(np.delete(windows, 2, axis=1), axis=1)
        ratio = dt / neighbours
        bad = np.flatnonzero(np.abs(ratio - 1.0) > max_jump)
        if bad.size:
            i = int(bad[0])
            kind = "a missing pulse" if ratio[i] > 1 else "an extra pulse"
            raise InputError(
                f"tachometer pulses are irregular: the interval at t = {times[i]:.4f} s is {ratio[i]:.2f} x "
                f"its neighbours' median (allowed 1 ± {max_jump:g}; {kind}?); {bad.size} such interval(s)"
            )
    return times


@dataclass(frozen=True, eq=False)
class ShaftAngle:
    """Angle of a shaft from its tachometer pulses: pulse k at k / pulses_per_rev revolutions."""

    pulse_times_s: np.ndarray
    pulses_per_rev: int
    once_per_rev: bool = False
    _spline: CubicSpline = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        t = np.asarray(self.pulse_times_s, dtype=float)
        if isinstance(self.pulses_per_rev, bool) or not isinstance(self.pulses_per_rev, int | np.integer):
            raise InputError(f"pulses_per_rev must be a positive integer, got {self.pulses_per_rev!r}")
        if self.pulses_per_rev < 1:
            raise InputError(f"pulses_per_rev must be a positive integer, got {self.pulses_per_rev!r}")
        step = self.pulses_per_rev if self.once_per_rev else 1
        t = t[::step]
        if t.size < 2 or not (np.diff(t) > 0).all():
            raise InputError(f"ShaftAngle needs at least 2 increasing pulse times, got {t.size}")
        angle = np.arange(t.size) * step / self.pulses_per_rev
        bc = "natural" if t.size > 2 else "not-a-knot"
        object.__setattr__(self, "_spline", CubicSpline(t, angle, bc_type=bc, extrapolate=False))

    @property
    def span_s(self) -> tuple[float, float]:
        """First and last pulse time used (s)."""
        x = self._spline.x
        return float(x[0]), float(x[-1])

    @property
    def mean_speed_hz(self) -> float:
        """Revolutions between the first and last pulse over the time between them (Hz)."""
        x, c = self._spline.x, self._spline(self._spline.x[[0, -1]])
        return float((c[1] - c[0]) / (x[-1] - x[0]))

    def revolutions(self, t_s) -> np.ndarray:
        """θ(t) in revolutions (0 at the first pulse); linear with the end speeds outside the pulses."""
        t = np.asarray(t_s, dtype=float)
        t0, t1 = self.span_s
        inside = np.clip(t, t0, t1)
        out = self._spline(inside)
        d = self._spline(np.array([t0, t1]), 1)
        out = np.where(t < t0, out + (t - t0) * d[0], out)
        return np.where(t > t1, out + (t - t1) * d[1], out)

    def speed_hz(self, t_s) -> np.ndarray:
        """Instantaneous speed dθ/dt (Hz = rev/s), held at the end values outside the pulses."""
        t0, t1 = self.span_s
        return self._spline(np.clip(np.asarray(t_s, dtype=float), t0, t1), 1)

    def at_samples(self, n_samples: int, fs_hz: float) -> np.ndarray:
        """θ at the samples 0..n_samples−1 of a record at ``fs_hz`` (revolutions)."""
        return self.revolutions(np.arange(n_samples) / float(fs_hz))

    def to_dataframe(self):
        """One row per pulse used: time_s, angle_rev, speed_hz."""
        import pandas as pd

        t = self._spline.x
        return pd.DataFrame({"time_s": t, "angle_rev": self._spline(t), "speed_hz": self._spline(t, 1)})


def shaft_angle_from_tachometer(
    tach, fs_hz: float, pulses_per_rev: int, *, once_per_rev: bool = False, **pulse_options
) -> np.ndarray:
    """Shaft angle (revolutions) at every sample of tachometer records (n_records, n_samples) or one
    record: same shape as ``tach``. Each record is processed on its own (pulses, spline, angle);
    ``pulse_options`` go to :func:`pulse_times` (``min_pulses`` defaults to one revolution + 1)."""
    T = np.asarray(tach, dtype=float)
    one = T.ndim == 1
    T = np.atleast_2d(T)
    pulse_options.setdefault("min_pulses", int(pulses_per_rev) + 1)
    out = np.empty_like(T)
    for r, row in enumerate(T):
        try:
            times = pulse_times(row, fs_hz, **pulse_options)
        except InputError as exc:
            raise InputError(f"record {r}: {exc}") from None
        out[r] = ShaftAngle(times, pulses_per_rev, once_per_rev).at_samples(T.shape[1], fs_hz)
    return out[0] if one else out
