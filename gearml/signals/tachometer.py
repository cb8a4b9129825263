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

:class:`ShaftAngle`: pulse k sits at angle k / pulses_per_rev revolutions; θ(t) is a least-squares
cubic spline through those points with knots every ``smoothing_rev`` revolutions (default 2: the
speed may change over a few revolutions; ``None``: interpolate every pulse), linear with the end
speeds beyond the first / last pulse; the speed is its derivative. Smoothing removes the timing
jitter of single pulses (a pulse edge between two samples is only known to a fraction of a
sample). ``correct_marks`` (default on, with ≥ 3 revolutions) also removes the unequal spacing of
the pulse wheel's marks (the PHM 2009 tachometer's intervals vary by ±1 % within a revolution,
angle errors up to 1e-3 rev, which would put phase-modulation sidebands at ±1 order around every
mesh line): each mark's mean residual from the first fit is its position error; the fit is
repeated with the corrected mark angles (``ShaftAngle.mark_errors_rev``). On a synthetic 10-pulse
wheel with 3e-3 rev mark errors the angle error drops from 3.4e-3 to 5e-4 rev.

Cost per record (1 s at 66,667 Hz, 300 pulses; ``benchmarks/bench_signals.py``): pulse detection
1.6 ms; pulses, fit and angle at every sample (``shaft_angle_from_tachometer``) 5.3 ms.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline, make_lsq_spline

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
        half = 4 if dt.size > 4 else 1  # the median of up to 8 neighbours: robust to one bad pulse
        windows = np.lib.stride_tricks.sliding_window_view(np.pad(dt, half, mode="reflect"), 2 * half + 1)
        ratio = dt / np.median(np.delete(windows, half, axis=1), axis=1)
        bad = np.abs(ratio - 1.0) > max_jump
        if bad.any():
            i = int(np.argmax(np.where(bad, np.abs(np.log(ratio)), -1.0)))
            kind = "a missing pulse" if ratio[i] > 1 else "an extra pulse"
            raise InputError(
                f"tachometer pulses are irregular: the interval at t = {times[i]:.4f} s is {ratio[i]:.2f} x "
                f"its neighbours' median (allowed 1 ± {max_jump:g}; {kind}?); {int(bad.sum())} such "
                "interval(s)"
            )
    return times


@dataclass(frozen=True, eq=False)
class ShaftAngle:
    """Angle of a shaft from its tachometer pulses (module docstring): θ = 0 at the first pulse."""

    pulse_times_s: np.ndarray
    pulses_per_rev: int
    smoothing_rev: float | None = 2.0
    correct_marks: bool = True
    _spline: BSpline = field(init=False, repr=False)
    mark_errors_rev: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        t = np.asarray(self.pulse_times_s, dtype=float)
        ppr = self.pulses_per_rev
        if isinstance(ppr, bool) or not isinstance(ppr, int | np.integer) or ppr < 1:
            raise InputError(f"pulses_per_rev must be a positive integer, got {ppr!r}")
        if t.ndim != 1 or t.size < 2 or not (np.diff(t) > 0).all():
            raise InputError(f"ShaftAngle needs at least 2 increasing pulse times, got {t.size}")
        if self.smoothing_rev is not None and not self.smoothing_rev > 0:
            raise InputError(f"smoothing_rev must be > 0 revolutions or None, got {self.smoothing_rev!r}")
        angle = np.arange(t.size) / ppr
        spline = self._fit(t, angle)
        marks = np.zeros(ppr)
        if self.correct_marks and ppr > 1 and t.size >= 3 * ppr and self.smoothing_rev is not None:
            which = np.arange(t.size) % ppr
            resid = angle - spline(t)
            marks = np.bincount(which, resid, ppr) / np.bincount(which, None, ppr)
            marks -= marks.mean()
            spline = self._fit(t, angle - marks[which])
        object.__setattr__(self, "_spline", spline)
        object.__setattr__(self, "mark_errors_rev", marks)

    def _fit(self, t: np.ndarray, angle: np.ndarray) -> BSpline:
        k = min(3, t.size - 1)
        if self.smoothing_rev is None or t.size <= k + 1:
            return make_interp_spline(t, angle, k=k)
        n_int = max(1, int((angle[-1] - angle[0]) // self.smoothing_rev))
        knots = np.r_[[t[0]] * (k + 1), np.linspace(t[0], t[-1], n_int + 1)[1:-1], [t[-1]] * (k + 1)]
        try:
            return make_lsq_spline(t, angle, knots, k=k)
        except (ValueError, np.linalg.LinAlgError):
            return make_interp_spline(t, angle, k=k)

    @property
    def span_s(self) -> tuple[float, float]:
        """First and last pulse time (s)."""
        t = np.asarray(self.pulse_times_s, dtype=float)
        return float(t[0]), float(t[-1])

    @property
    def mean_speed_hz(self) -> float:
        """Revolutions between the first and last pulse over the time between them (Hz)."""
        t0, t1 = self.span_s
        a = self._spline(np.array([t0, t1]))
        return float((a[1] - a[0]) / (t1 - t0))

    def revolutions(self, t_s) -> np.ndarray:
        """θ(t) in revolutions; linear with the end speeds outside the pulses."""
        t = np.asarray(t_s, dtype=float)
        t0, t1 = self.span_s
        out = self._spline(np.clip(t, t0, t1))
        d = self._spline.derivative()(np.array([t0, t1]))
        out = np.where(t < t0, out + (t - t0) * d[0], out)
        return np.where(t > t1, out + (t - t1) * d[1], out)

    def speed_hz(self, t_s) -> np.ndarray:
        """Instantaneous speed dθ/dt (Hz = rev/s), held at the end values outside the pulses."""
        t0, t1 = self.span_s
        return self._spline.derivative()(np.clip(np.asarray(t_s, dtype=float), t0, t1))

    def at_samples(self, n_samples: int, fs_hz: float) -> np.ndarray:
        """θ at the samples 0..n_samples−1 of a record at ``fs_hz`` (revolutions)."""
        return self.revolutions(np.arange(n_samples) / float(fs_hz))

    def to_dataframe(self):
        """One row per pulse: time_s, angle_rev (fitted), speed_hz."""
        import pandas as pd

        t = np.asarray(self.pulse_times_s, dtype=float)
        return pd.DataFrame({"time_s": t, "angle_rev": self._spline(t), "speed_hz": self.speed_hz(t)})


def shaft_angle_from_tachometer(
    tach,
    fs_hz: float,
    pulses_per_rev: int,
    *,
    smoothing_rev: float | None = 2.0,
    correct_marks: bool = True,
    **pulse_options,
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
        angle = ShaftAngle(times, pulses_per_rev, smoothing_rev, correct_marks)
        out[r] = angle.at_samples(T.shape[1], fs_hz)
    return out[0] if one else out
