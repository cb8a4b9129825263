"""The mesh-stiffness representation the solvers integrate, and its cheap lookup.

A :class:`~gearml.physics.stiffness.MeshStiffnessTable` (issue 2) is a sampled, piecewise-linear
curve with kinks and smeared jumps. The solvers integrate a smooth version of it, built in two steps:

1. **Smooth definition** (:func:`fit_table`, :func:`smooth_stiffness`): each mesh cycle is cut at the
   contact changes (phase fraction 0 and ε − 1, ε the contact ratio) into a double- and a
   single-contact segment (and at a chipped tooth's edges, the table's ``breakpoints_cycles``); on
   each, the table is fitted by a degree-8 Chebyshev polynomial from
   interior samples, and every contact change is blended over ``CONTACT_RAMP_CYCLES`` with a C²
   smoothstep (an assumption standing in for tip relief / load-induced early contact).
2. **Lookup** (:func:`lookup_table`, :func:`lookup_lanes`): the smooth curve sampled at
   ``LOOKUP_POINTS_PER_CYCLE`` points per mesh cycle and interpolated by a periodic C² cubic spline,
   stored as 4 coefficients per interval. Evaluating it costs one floor, one gather and a cubic
   (instead of locating the segment, a degree-8 Horner scheme and, near a contact change, a second
   polynomial and the smoothstep); it deviates from the smooth definition by < 1e-4 of the mean at
   the edges of the contact ramps (where the smoothstep is C² only), < 1e-7 in the median
   (``tests/test_solver.py``). Both the fast solver and the ``solve_ivp`` reference use the lookup.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import scipy.interpolate
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from gearml.physics import simd

POLY_DEGREE = 8
CONTACT_RAMP_CYCLES = 0.04
LOOKUP_POINTS_PER_CYCLE = 512


@dataclass(frozen=True)
class PiecewiseFit:
    """A table's smooth definition: polynomial ``coef`` (n_seg, degree+1), the power basis in
    s ∈ [−1, 1] over segment i = [``bounds[i]``, ``bounds[i+1]``) (phases, cycles), over ``period``."""

    coef: np.ndarray
    bounds: np.ndarray
    period: float


def fit_table(stiffness, degree: int = POLY_DEGREE) -> PiecewiseFit:
    """Piecewise-polynomial form of a stiffness table.

    Each mesh cycle is cut at the contact changes into a double- and a single-contact segment (and
    further at the table's ``breakpoints_cycles``, a chipped tooth's edges); on each, the table is
    fitted by a Chebyshev polynomial (power basis in s ∈ [−1, 1] over the segment) from interior
    samples, away from the table's smeared jumps. The cycles' standard segments are fitted in one
    least-squares product.
    """
    if isinstance(stiffness, (int, float)):
        coef = np.zeros((1, degree + 1))
        coef[0, 0] = float(stiffness)
        return PiecewiseFit(coef, np.array([0.0, 1.0]), 1.0)
    period = float(stiffness.period_cycles)
    n_cycles = max(int(round(period)), 1)
    eps = float(getattr(stiffness, "contact_ratio", float("nan")))
    split = eps - math.floor(eps) if math.isfinite(eps) and eps > 1.0 else 0.0
    table_step = period / max(len(stiffness.phase_cycles), 1)
    nodes = np.cos(np.pi * (np.arange(4 * degree) + 0.5) / (4 * degree))  # Chebyshev nodes in (-1, 1)
    cheb_to_power = np.zeros((degree + 1, degree + 1))  # row d: T_d's power coefficients in s
    for d in range(degree + 1):
        power = np.polynomial.chebyshev.cheb2poly(np.eye(degree + 1)[d])
        cheb_to_power[d, : len(power)] = power

    def fit(lo, hi, offsets):
        """Fits of the segment [lo, hi) shifted by each of ``offsets`` (cycles): (len(offsets), degree+1)."""
        margin = min(1.5 * table_step, 0.1 * (hi - lo))
        a, b = lo + margin, hi - margin
        x = 0.5 * (a + b) + 0.5 * (b - a) * nodes
        s_local = 2.0 * (x - lo) / (hi - lo) - 1.0
        solve = np.linalg.pinv(np.polynomial.chebyshev.chebvander(s_local, degree))  # least squares
        grid = np.asarray(offsets, dtype=float)[:, None] + x[None, :]
        samples = np.asarray(stiffness.at(grid.ravel())).reshape(grid.shape)
        return samples @ (solve.T @ cheb_to_power)

    segments = [(0.0, split), (split, 1.0)] if split > 0 else [(0.0, 1.0)]
    out = np.empty((n_cycles, len(segments), degree + 1))
    for k, (lo, hi) in enumerate(segments):  # the same interior nodes, in s, on every cycle
        out[:, k] = fit(lo, hi, np.arange(n_cycles))
    breaks = np.asarray(getattr(stiffness, "breakpoints_cycles", ()), dtype=float)
    coef, bounds = [], []
    for c in range(n_cycles):
        for k in range(len(segments)):
            lo, hi = _segment_bounds(c * len(segments) + k, split)
            inner = np.sort(breaks[(breaks > lo + 1e-9) & (breaks < hi - 1e-9)])
            if not len(inner):
                coef.append(out[c, k])
                bounds.append(lo)
                continue
            edges = [lo, *inner, hi]
            for a, b in zip(edges[:-1], edges[1:], strict=True):
                coef.append(fit(a, b, [0.0])[0])
                bounds.append(a)
    bounds.append(period)
    return PiecewiseFit(np.array(coef), np.array(bounds), period)


def ramp_widths(fit: PiecewiseFit, contact_ramp_cycles: float) -> np.ndarray:
    """Blend width (cycles) of each segment boundary (n_seg + 1, the last = the first): at most half
    the shorter segment beside it; 0 for a constant."""
    lengths = np.diff(fit.bounds)
    if len(lengths) <= 1:
        return np.zeros(len(fit.bounds))
    shortest = np.minimum(lengths, np.roll(lengths, 1))  # boundary i between segments i-1 and i
    ramps = np.minimum(contact_ramp_cycles, 0.5 * shortest)
    return np.append(ramps, ramps[0])


@numba.njit(cache=True)
def _segment_bounds(seg, split):
    if split > 0.0:
        c = seg // 2
        if seg % 2 == 0:
            return c * 1.0, c + split
        return c + split, c + 1.0
    return seg * 1.0, seg + 1.0


@numba.njit(cache=True)
def _segment_poly(row, x, lo, hi, coef):
    s = 2.0 * (x - lo) / (hi - lo) - 1.0
    deg = coef.shape[1] - 1
    k = coef[row, deg]
    for d in range(deg - 1, -1, -1):
        k = k * s + coef[row, d]
    return k


@numba.njit(cache=True)
def _smoothstep(z):
    if z <= 0.0:
        return 0.0
    if z >= 1.0:
        return 1.0
    return z * z * z * (10.0 - 15.0 * z + 6.0 * z * z)


@numba.njit(cache=True)
def smooth_stiffness(coef, bounds, ramps, period, phases):
    """The smooth definition at ``phases`` (cycles): piecewise polynomial on the segments of
    ``bounds``, each boundary i blended over ``ramps[i]`` cycles with a C² smoothstep. Returns N/m,
    same shape as ``phases``."""
    out = np.empty(phases.shape[0])
    nseg = coef.shape[0]
    for n in range(phases.shape[0]):
        p = phases[n] % period
        seg = np.searchsorted(bounds, p, side="right") - 1
        if seg >= nseg:
            seg = nseg - 1
        if seg < 0:
            seg = 0
        lo, hi = bounds[seg], bounds[seg + 1]
        k = _segment_poly(seg, p, lo, hi, coef)
        hw_lo, hw_hi = 0.5 * ramps[seg], 0.5 * ramps[seg + 1]
        if p - lo < hw_lo:
            prev = seg - 1
            x = p
            if prev < 0:
                prev = nseg - 1
                x = p + period
            kp = _segment_poly(prev, x, bounds[prev], bounds[prev + 1], coef)
            h = _smoothstep((p - lo + hw_lo) / ramps[seg])
            k = (1.0 - h) * kp + h * k
        elif hi - p < hw_hi:
            nxt = seg + 1
            x = p
            if nxt >= nseg:
                nxt = 0
                x = p - period
            kn = _segment_poly(nxt, x, bounds[nxt], bounds[nxt + 1], coef)
            h = _smoothstep((p - hi + hw_hi) / ramps[seg + 1])
            k = (1.0 - h) * k + h * kn
        out[n] = k
    return out


@dataclass(frozen=True)
class StiffnessLookup:
    """Periodic cubic lookup of one mesh's stiffness: ``coef`` (n_intervals, 4), the cubic in the local
    coordinate s ∈ [0, 1) of each interval (k = c0 + s(c1 + s(c2 + s c3))), over ``period_cycles``."""

    coef: np.ndarray
    period_cycles: float

    @property
    def n_intervals(self) -> int:
        return self.coef.shape[0]

    def at(self, phase_cycles) -> np.ndarray:
        """Stiffness (N/m) at the phases (cycles), vectorised numpy (the arithmetic of
        :func:`lookup_lanes`)."""
        phase = np.asarray(phase_cycles, dtype=np.float64)
        u = phase * (1.0 / self.period_cycles)
        u = u - np.floor(u)
        x = u * self.n_intervals
        i = np.minimum(x.astype(np.int64), self.n_intervals - 1)
        s = x - i
        c = self.coef[i]
        return c[..., 0] + s * (c[..., 1] + s * (c[..., 2] + s * c[..., 3]))


def build_lookup(
    stiffness,
    contact_ramp_cycles: float = CONTACT_RAMP_CYCLES,
    points_per_cycle: int = LOOKUP_POINTS_PER_CYCLE,
) -> StiffnessLookup:
    """The lookup of a table (or a constant stiffness): spline of the smooth definition."""
    fit = fit_table(stiffness)
    coef, period = fit.coef, fit.period
    if len(coef) == 1 and not np.any(coef[0, 1:]):
        return StiffnessLookup(np.array([[coef[0, 0], 0.0, 0.0, 0.0]]), 1.0)
    n = int(round(points_per_cycle * period))
    x = np.arange(n + 1) * (period / n)
    y = smooth_stiffness(coef, fit.bounds, ramp_widths(fit, contact_ramp_cycles), period, x)
    y[-1] = y[0]
    spline = scipy.interpolate.CubicSpline(x, y, bc_type="periodic")
    h = period / n
    c = spline.c  # (4, n): c[0] (x-xi)^3 + c[1] (x-xi)^2 + c[2] (x-xi) + c[3]
    local = np.stack([c[3], c[2] * h, c[1] * h**2, c[0] * h**3], axis=1)
    return StiffnessLookup(np.ascontiguousarray(local), period)


_LOOKUP_CACHE: dict[tuple[int, float], tuple[object, StiffnessLookup]] = {}


def lookup_table(stiffness, contact_ramp_cycles: float = CONTACT_RAMP_CYCLES) -> StiffnessLookup:
    """Cached :func:`build_lookup` (keyed by the table object: stiffness tables are immutable)."""
    if isinstance(stiffness, (int, float)):
        return build_lookup(stiffness, contact_ramp_cycles)
    key = (id(stiffness), float(contact_ramp_cycles))
    hit = _LOOKUP_CACHE.get(key)
    if hit is not None and hit[0] is stiffness:
        return hit[1]
    if len(_LOOKUP_CACHE) > 256:
        _LOOKUP_CACHE.clear()
    result = build_lookup(stiffness, contact_ramp_cycles)
    _LOOKUP_CACHE[key] = (stiffness, result)
    return result


@intrinsic
def lookup_lanes(typingctx, coef, start, n_intervals, inv_period, phase, index, lanes):
    """Stiffness (N/m) of W = ``len(lanes)`` consecutive meshes ``index .. index + W`` at their
    ``phase`` (cycles), each from its rows ``start .. start + n_intervals`` of ``coef`` (rows, 4),
    ``inv_period`` (1/cycles): a :class:`~gearml.physics.simd.LaneVector`. Lane by lane the scalar
    arithmetic of :meth:`StiffnessLookup.at`: ``u = phase·inv_period``, ``u -= floor(u)``,
    ``x = u·n``, ``i = min(trunc(x), n - 1)``, ``s = x - i``, ``c0 + s(c1 + s(c2 + s c3))`` of row
    ``start + i`` (the floor as LLVM's, exact; no fused multiply-add)."""
    f64, u64 = types.float64, types.uint64
    ok = (
        isinstance(coef, types.Array) and coef.ndim == 2 and coef.layout == "C" and coef.dtype == f64
        and all(isinstance(a, types.Array) and a.ndim == 1 for a in (start, n_intervals, inv_period, phase))
        and start.dtype == n_intervals.dtype == u64 and inv_period.dtype == phase.dtype == f64
    )  # fmt: skip
    if not ok:
        return None
    vector = simd.LaneVector(simd.lane_count(lanes))

    def codegen(context, builder, sig, args):
        width = vector.width
        doubles, ints = ir.VectorType(ir.DoubleType(), width), ir.VectorType(ir.IntType(64), width)
        at = context.cast(builder, args[5], sig.args[5], u64)

        def load(k, llvm_type):
            data = context.make_array(sig.args[k])(context, builder, args[k]).data
            return builder.load(builder.bitcast(builder.gep(data, [at]), llvm_type.as_pointer()), align=8)

        first, count = load(1, ints), load(2, ints)
        u = builder.fmul(load(4, doubles), load(3, doubles))
        u = builder.fsub(u, simd.emit_floor(builder, u))
        x = builder.fmul(u, builder.uitofp(count, doubles))
        i = builder.fptoui(x, ints)
        last = builder.sub(count, ir.Constant(ints, [1] * width))
        i = builder.select(builder.icmp_unsigned(">=", i, count), last, i)
        s = builder.fsub(x, builder.uitofp(i, doubles))
        row = builder.add(first, i)
        table = context.make_array(sig.args[0])(context, builder, args[0])
        rows = builder.bitcast(table.data, ir.VectorType(ir.DoubleType(), 4).as_pointer())
        c = [ir.Constant(doubles, ir.Undefined) for _ in range(4)]
        for lane in range(width):
            position = ir.Constant(ir.IntType(32), lane)
            values = builder.load(builder.gep(rows, [builder.extract_element(row, position)]), align=8)
            for k in range(4):
                c[k] = builder.insert_element(
                    c[k], builder.extract_element(values, ir.Constant(ir.IntType(32), k)), position
                )
        result = builder.fadd(c[2], builder.fmul(s, c[3]))
        result = builder.fadd(c[1], builder.fmul(s, result))
        return builder.fadd(c[0], builder.fmul(s, result))

    return vector(coef, start, n_intervals, inv_period, phase, index, lanes), codegen
