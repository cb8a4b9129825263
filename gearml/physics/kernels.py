"""Compiled kernels (numba, ``cache=True``: compiled once per machine and batch width) on the batch
tuple of :func:`gearml.physics.model.pack_batch`.

Layout: every array with a batch index is flat with the batch index last (element (r, b) at
``r * L + b``, L recordings), indices are unsigned, and L is a compile-time constant (the length of
the ``lanes`` tuple). The accelerations, the kinematic time and mesh phases, the stiffness lookup,
the sensors and the step updates take W = 4 consecutive lanes at a time as one
:class:`~gearml.physics.simd.LaneVector` (numba alone leaves these loops scalar) and the lanes left
over one by one, through one body, so a recording's arithmetic does not depend on the other
recordings of its batch nor on where it falls in it (bit-identical alone or in any batch). numba's
cache checks this file only, so at import :func:`drop_stale_cache` drops the kernels' cache index
when ``simd.py`` or ``stiffness_fit.py`` (whose lane operations and lookup are compiled in) changed.

- :func:`multistep` the fixed-step multistep scheme (:data:`STORMER` for the displacements,
  :data:`VELOCITY_Q` and :data:`VELOCITY_A` for the velocities, :data:`START_STEPS` classical RK4
  steps first): one evaluation of the accelerations, one stiffness lookup (the cubic lookup; the
  stiffness depends on time only) and one sensor evaluation per step. It releases the GIL
  (``nogil``): dataset generation runs it on worker threads.
  The functions it calls once per step are inlined into its loop (numba's ``inline="always"``; the
  arithmetic is the same): left to LLVM, they stayed calls and took 160 of the 610 ns of a one-record
  step, and a helper crossing LLVM's inlining threshold cost 300 ns more.
- :func:`rhs_state`, :func:`jac_state`, :func:`sensors_from_states`: the same equations for
  ``solve_ivp`` (one recording, first-order form) and its post-processing.
- :func:`decimation_sums`: the sensors' anti-alias decimation (``simulate.decimate``).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numba
import numpy as np

from gearml.physics import simd, stiffness_fit
from gearml.physics.stiffness_fit import lookup_lanes

STATUS_OK, STATUS_DIVERGED = 0, 1
STORMER = (14.0 / 12.0, -5.0 / 12.0, 4.0 / 12.0, -1.0 / 12.0)
"""β_j of the explicit fourth-order Störmer formula q_{n+1} − 2 q_n + q_{n-1} = h² Σ β_j a_{n-j}."""
VELOCITY_Q = (1.5, -2.0, 0.5)
"""α_j of the velocity from the displacements, v_n = Σ α_j q_{n-j}/h + h Σ δ_j a_{n-1-j}: the
second-order backward difference (3 q_n − 4 q_{n-1} + q_{n-2})/(2h). Tied to q, the velocity has no
root of its own: an Adams formula integrating v apart from q keeps a neutral one (a velocity offset
that nothing damps)."""
VELOCITY_A = (-0.5, 1.0, -0.5)
"""δ_j (on a_{n-1}, a_{n-2}, a_{n-3}) of the same formula: −h/2 times the second difference of the
accelerations. A third-order term, so the velocity's error constant stays that of
(q_n − q_{n-1})/h + h·a_{n-1}/2 (the formula before it), while damping no longer shrinks the
scheme's stable step: ω·dt < √2 up to ζ = 0.18 (0.97 there before), 19 steps per sample on the paper
set instead of 28."""
START_STEPS = len(STORMER) - 1
"""Steps taken by RK4 before the multistep formulas have their history."""
_U1 = np.uint64(1)
_WIDE_LANES = (0,) * simd.WIDE  # the vector width, as a tuple's length (a compile-time constant)
_ONE_LANE = (0,)


@numba.njit(cache=True)
def kinematic_lanes(t, time_params, b, n_lanes, width):
    """Kinematic time τ(t) (s at nominal speed) and dτ/dt of recordings b .. b + W (W = ``len(width)``)
    as lane vectors: τ = t + a/ω·(sin(ωt + φ) − sin φ) for a sinusoidal speed fluctuation of amplitude
    a at ω = 2π f (rad/s), exactly (t, 1) for a recording without one. Sines from :func:`simd.sin_cos`."""
    amp = simd.load(time_params, b, width)
    freq = simd.load(time_params, n_lanes + b, width)
    phase = simd.load(time_params, 2 * n_lanes + b, width)
    time, zero, one = simd.splat(t, width), simd.splat(0.0, width), simd.splat(1.0, width)
    steady = ~((amp > zero) | (amp < zero)) | ~((freq > zero) | (freq < zero))
    if not simd.any_lane(~steady):  # no lane fluctuates: no sines to evaluate
        return time, one
    w = simd.splat(2.0 * math.pi, width) * freq
    sin_arg, cos_arg = simd.sin_cos(w * time + phase, width)
    sin_phase, _ = simd.sin_cos(phase, width)
    tau = time + amp / w * (sin_arg - sin_phase)
    return simd.where(steady, time, tau), simd.where(steady, one, one + amp * cos_arg)


@numba.njit(cache=True, inline="always")
def mesh_state(t, model, k_out, te_out, dte_out, lanes):
    """Mesh stiffness (N/m), transmission error (m) and its rate (m/s) at time t: flat (m·L,) each.
    The phases are written to ``k_out`` first, then looked up in place, in vectors of
    :data:`~gearml.physics.simd.WIDE` meshes and the rest one by one."""
    tab_coef, tab_start, tab_n, tab_inv_period = model[7], model[8], model[9], model[10]
    n_lanes = np.uint64(len(lanes))
    n_wide = n_lanes - n_lanes % np.uint64(simd.WIDE)
    for b in range(np.uint64(0), n_wide, np.uint64(simd.WIDE)):
        _mesh_phases_of_lanes(t, model, k_out, te_out, dte_out, n_lanes, b, _WIDE_LANES)
    for b in range(n_wide, n_lanes):
        _mesh_phases_of_lanes(t, model, k_out, te_out, dte_out, n_lanes, b, _ONE_LANE)
    size = np.uint64(model[5].shape[0]) * n_lanes
    n_wide = size - size % np.uint64(simd.WIDE)
    for r in range(np.uint64(0), n_wide, np.uint64(simd.WIDE)):
        simd.store(k_out, r, lookup_lanes(tab_coef, tab_start, tab_n, tab_inv_period, k_out, r, _WIDE_LANES))
    for r in range(n_wide, size):
        simd.store(k_out, r, lookup_lanes(tab_coef, tab_start, tab_n, tab_inv_period, k_out, r, _ONE_LANE))


@numba.njit(cache=True)
def _mesh_phases_of_lanes(t, model, phase_out, te_out, dte_out, n_lanes, b, width):
    """Mesh phases (cycles) of recordings b .. b + W into ``phase_out``, and the transmission error
    e = a·sin(2π phase) with its rate (sines only for meshes that have one: most gear sets do not)."""
    mesh_rate, mesh_offset, mesh_te_amp, time_params = model[11], model[12], model[16], model[18]
    tau, dtau = kinematic_lanes(t, time_params, b, n_lanes, width)
    zero, two_pi = simd.splat(0.0, width), simd.splat(2.0 * math.pi, width)
    for j in range(np.uint64(model[5].shape[0])):
        r = j * n_lanes + b
        rate = simd.load(mesh_rate, r, width)
        phase = rate * tau + simd.load(mesh_offset, r, width)
        simd.store(phase_out, r, phase)
        amp = simd.load(mesh_te_amp, r, width)
        if simd.any_lane((amp > zero) | (amp < zero)):
            sin_arg, cos_arg = simd.sin_cos(two_pi * phase, width)
            simd.store(te_out, r, amp * sin_arg)
            simd.store(dte_out, r, amp * two_pi * rate * dtau * cos_arg)
        else:
            simd.store(te_out, r, zero)
            simd.store(dte_out, r, zero)


@numba.njit(cache=True, inline="always")
def accelerations(q, v, acc, k_mesh, te, dte, contact, model, lanes):
    """Accelerations ``acc`` (n·L,) at (q, v) with the mesh state (k, e, ė) of the time;
    ``contact[j·L + b]`` = 1 in contact, 0 in the dead zone, -1 on the back flank.
    Lanes in vectors of :data:`~gearml.physics.simd.WIDE`, the rest one by one, through one body."""
    n_lanes = np.uint64(len(lanes))
    n_wide = n_lanes - n_lanes % np.uint64(simd.WIDE)
    for b in range(np.uint64(0), n_wide, np.uint64(simd.WIDE)):
        _accelerations_of_lanes(q, v, acc, k_mesh, te, dte, contact, model, n_lanes, b, _WIDE_LANES)
    for b in range(n_wide, n_lanes):
        _accelerations_of_lanes(q, v, acc, k_mesh, te, dte, contact, model, n_lanes, b, _ONE_LANE)


@numba.njit(cache=True)
def _accelerations_of_lanes(q, v, acc, k_mesh, te, dte, contact, model, n_lanes, b, width):
    """:func:`accelerations` of lanes ``b .. b + len(width)`` (rounding lane by lane as scalars do)."""
    inv_mass, indptr, indices, lin_k, lin_c = model[0], model[1], model[2], model[3], model[4]
    g_idx, g_val = model[5], model[6]
    mesh_mu, mesh_backlash, mesh_linear, force = model[13], model[14], model[15], model[17]
    n = np.uint64(indptr.shape[0] - 1)
    zero, one = simd.splat(0.0, width), simd.splat(1.0, width)
    for i in range(n):
        row = i * n_lanes + b
        a = simd.load(force, row, width)
        for p in range(indptr[i], indptr[i + _U1]):
            c = indices[p] * n_lanes + b
            pr = p * n_lanes + b
            a = a - (
                simd.load(lin_k, pr, width) * simd.load(q, c, width)
                + simd.load(lin_c, pr, width) * simd.load(v, c, width)
            )
        simd.store(acc, row, a)
    stride = np.uint64(g_idx.shape[1]) * n_lanes
    for j in range(np.uint64(g_idx.shape[0])):  # the MAX_MESH_NNZ = 6 DOFs of a mesh row, unrolled
        c0, c1, c2 = g_idx[j, 0] * n_lanes + b, g_idx[j, 1] * n_lanes + b, g_idx[j, 2] * n_lanes + b
        c3, c4, c5 = g_idx[j, 3] * n_lanes + b, g_idx[j, 4] * n_lanes + b, g_idx[j, 5] * n_lanes + b
        r0 = j * stride + b
        jr = j * n_lanes + b
        g0, g1 = simd.load(g_val, r0, width), simd.load(g_val, r0 + n_lanes, width)
        g2, g3 = simd.load(g_val, r0 + 2 * n_lanes, width), simd.load(g_val, r0 + 3 * n_lanes, width)
        g4, g5 = simd.load(g_val, r0 + 4 * n_lanes, width), simd.load(g_val, r0 + 5 * n_lanes, width)
        d = g0 * simd.load(q, c0, width) + g1 * simd.load(q, c1, width) + g2 * simd.load(q, c2, width)
        d = d + g3 * simd.load(q, c3, width) + g4 * simd.load(q, c4, width)
        d = d + g5 * simd.load(q, c5, width)
        dd = g0 * simd.load(v, c0, width) + g1 * simd.load(v, c1, width) + g2 * simd.load(v, c2, width)
        dd = dd + g3 * simd.load(v, c3, width) + g4 * simd.load(v, c4, width)
        dd = dd + g5 * simd.load(v, c5, width)
        x = d - simd.load(te, jr, width)
        k = simd.load(k_mesh, jr, width)
        damp = simd.load(mesh_mu, jr, width) * k * (dd - simd.load(dte, jr, width))
        bl = simd.load(mesh_backlash, jr, width)
        front = simd.splat(mesh_linear[j], width) | (x > zero)
        back = ~front & (x < zero - bl)
        elastic = simd.where(front, x, simd.where(back, x + bl, zero))
        f = k * elastic + damp * simd.where(front | back, one, zero)
        simd.store_sign(contact, jr, front, back)
        simd.store(acc, c0, simd.load(acc, c0, width) - g0 * f)
        simd.store(acc, c1, simd.load(acc, c1, width) - g1 * f)
        simd.store(acc, c2, simd.load(acc, c2, width) - g2 * f)
        simd.store(acc, c3, simd.load(acc, c3, width) - g3 * f)
        simd.store(acc, c4, simd.load(acc, c4, width) - g4 * f)
        simd.store(acc, c5, simd.load(acc, c5, width) - g5 * f)
    for i in range(n):
        row = i * n_lanes + b
        simd.store(acc, row, simd.load(acc, row, width) * simd.load(inv_mass, row, width))


@numba.njit(cache=True, inline="always")
def sensor_values(t, q, v, acc, model, out, col, lanes):
    """Fixed-frame acceleration of each sensor body along its direction, R(θ)(a + 2Ω J v − Ω² d) with θ,
    Ω its frame's angle and rate (a point p of a housing adds θ̈_h × p); a rotational sensor gives ü of
    its DOF. Writes ``out[b, s, col]``."""
    n_lanes = np.uint64(len(lanes))
    n_wide = n_lanes - n_lanes % np.uint64(simd.WIDE)
    for b in range(np.uint64(0), n_wide, np.uint64(simd.WIDE)):
        _sensor_values_of_lanes(t, q, v, acc, model, out, col, n_lanes, b, _WIDE_LANES)
    for b in range(n_wide, n_lanes):
        _sensor_values_of_lanes(t, q, v, acc, model, out, col, n_lanes, b, _ONE_LANE)


@numba.njit(cache=True)
def _sensor_values_of_lanes(t, q, v, acc, model, out, col, n_lanes, b, width):
    time_params, sensor_xy, sensor_cos, sensor_sin = model[18], model[19], model[20], model[21]
    lever, frame_rate, frame_start, frame_sensors = model[22], model[23], model[24], model[25]
    tau, dtau = kinematic_lanes(t, time_params, b, n_lanes, width)
    two = simd.splat(2.0, width)
    zero, one = simd.splat(0.0, width), simd.splat(1.0, width)
    for f in range(frame_start.shape[0] - 1):  # the sensors of each frame, turned by its angle
        rate = simd.load(frame_rate, np.uint64(f) * n_lanes + b, width)
        if simd.any_lane((rate > zero) | (rate < zero)):
            carrier = simd.splat(2.0 * math.pi, width) * rate
            omega = carrier * dtau
            sn, c = simd.sin_cos(carrier * tau, width)
        else:  # the fixed frame: no rotation to undo
            omega, sn, c = zero, zero, one
        for p in range(frame_start[f], frame_start[f + 1]):
            s = frame_sensors[p]
            ix = np.uint64(sensor_xy[s, 0]) * n_lanes + b
            if sensor_xy[s, 1] < 0:
                value = simd.load(acc, ix, width)
            else:
                iy = np.uint64(sensor_xy[s, 1]) * n_lanes + b
                qx, qy = simd.load(q, ix, width), simd.load(q, iy, width)
                vx, vy = simd.load(v, ix, width), simd.load(v, iy, width)
                ax, ay = simd.load(acc, ix, width), simd.load(acc, iy, width)
                if sensor_xy[s, 2] >= 0:  # a point of a housing: its rotation's share
                    au = simd.load(acc, np.uint64(sensor_xy[s, 2]) * n_lanes + b, width)
                    ax = ax + simd.splat(lever[s, 0], width) * au
                    ay = ay + simd.splat(lever[s, 1], width) * au
                ax = ax - two * omega * vy - omega * omega * qx
                ay = ay + two * omega * vx - omega * omega * qy
                fx = c * ax - sn * ay
                fy = sn * ax + c * ay
                value = fx * simd.splat(sensor_cos[s], width) + fy * simd.splat(sensor_sin[s], width)
            for lane in range(np.uint64(len(width))):
                out[b + lane, s, col] = simd.lane(value, lane)


@numba.njit(cache=True)
def _stage(q, vel, v, acc, h, q_out, v_out):
    """An RK4 stage's state, element-wise: ``q_out = q + h·vel``, ``v_out = v + h·acc``."""
    size = np.uint64(q.shape[0])
    n_wide = size - size % np.uint64(simd.WIDE)
    for i in range(np.uint64(0), n_wide, np.uint64(simd.WIDE)):
        _stage_of_lanes(q, vel, v, acc, h, q_out, v_out, i, _WIDE_LANES)
    for i in range(n_wide, size):
        _stage_of_lanes(q, vel, v, acc, h, q_out, v_out, i, _ONE_LANE)


@numba.njit(cache=True)
def _stage_of_lanes(q, vel, v, acc, h, q_out, v_out, i, width):
    step = simd.splat(h, width)
    simd.store(q_out, i, simd.load(q, i, width) + step * simd.load(vel, i, width))
    simd.store(v_out, i, simd.load(v, i, width) + step * simd.load(acc, i, width))


@numba.njit(cache=True)
def _advance(q, v, v2, v3, v4, a1, a2, a3, a4, sixth):
    """RK4's update from its stages: q += h/6 (v + 2 v2 + 2 v3 + v4), v likewise from the accelerations."""
    size = np.uint64(q.shape[0])
    n_wide = size - size % np.uint64(simd.WIDE)
    for i in range(np.uint64(0), n_wide, np.uint64(simd.WIDE)):
        _advance_lanes(q, v, v2, v3, v4, a1, a2, a3, a4, sixth, i, _WIDE_LANES)
    for i in range(n_wide, size):
        _advance_lanes(q, v, v2, v3, v4, a1, a2, a3, a4, sixth, i, _ONE_LANE)


@numba.njit(cache=True)
def _advance_lanes(q, v, v2, v3, v4, a1, a2, a3, a4, sixth, i, width):
    h6, two = simd.splat(sixth, width), simd.splat(2.0, width)
    vi = simd.load(v, i, width)
    moved = vi + two * simd.load(v2, i, width) + two * simd.load(v3, i, width) + simd.load(v4, i, width)
    simd.store(q, i, simd.load(q, i, width) + h6 * moved)
    accel = simd.load(a1, i, width) + two * simd.load(a2, i, width) + two * simd.load(a3, i, width)
    simd.store(v, i, vi + h6 * (accel + simd.load(a4, i, width)))


@numba.njit(cache=True)
def _rk4_step(t, dt, q, v, a1, model, lanes, work):
    """One classical RK4 step from (q, v) at t, in place, given a1 = a(t, q, v): the multistep
    scheme's start-up. ``work``: the (7, size) stage buffers, plus (3, m·L) mesh state and (m·L,)
    contact scratch."""
    stages, mesh, contact = work
    a2, a3, a4, qt, v2, v3, vt = stages[0], stages[1], stages[2], stages[3], stages[4], stages[5], stages[6]
    k, te, dte = mesh[0], mesh[1], mesh[2]
    half = 0.5 * dt
    _stage(q, v, v, a1, half, qt, v2)
    mesh_state(t + half, model, k, te, dte, lanes)
    accelerations(qt, v2, a2, k, te, dte, contact, model, lanes)
    _stage(q, v2, v, a2, half, qt, v3)
    accelerations(qt, v3, a3, k, te, dte, contact, model, lanes)
    _stage(q, v3, v, a3, dt, qt, vt)
    mesh_state(t + dt, model, k, te, dte, lanes)
    accelerations(qt, vt, a4, k, te, dte, contact, model, lanes)
    _advance(q, v, v2, v3, vt, a1, a2, a3, a4, dt / 6.0)


@numba.njit(cache=True, inline="always")
def _multistep(q, d, v, a0, a1, a2, a3, dt, inv_dt):
    """The multistep update from the accelerations a0 = a_n, a1 = a_{n-1}, ... (flat (n·L,) each;
    ``inv_dt`` = 1/dt):
    d += h² Σ β_j a_{n-j} and q += d (explicit Störmer, summed form: d = q_{n+1} − q_n), then v from
    the new and the previous d and a_n, a_{n-1}, a_{n-2} (:data:`VELOCITY_Q`, :data:`VELOCITY_A`)."""
    size = np.uint64(q.shape[0])
    n_wide = size - size % np.uint64(simd.WIDE)
    for i in range(np.uint64(0), n_wide, np.uint64(simd.WIDE)):
        _multistep_lanes(q, d, v, a0, a1, a2, a3, dt, inv_dt, i, _WIDE_LANES)
    for i in range(n_wide, size):
        _multistep_lanes(q, d, v, a0, a1, a2, a3, dt, inv_dt, i, _ONE_LANE)


@numba.njit(cache=True)
def _multistep_lanes(q, d, v, a0, a1, a2, a3, dt, inv_dt, i, width):
    x0, x1, x2 = simd.load(a0, i, width), simd.load(a1, i, width), simd.load(a2, i, width)
    s = simd.splat(STORMER[0], width) * x0 + simd.splat(STORMER[1], width) * x1
    s = s + simd.splat(STORMER[2], width) * x2
    s = s + simd.splat(STORMER[3], width) * simd.load(a3, i, width)
    bend = simd.splat(VELOCITY_A[0], width) * x0 + simd.splat(VELOCITY_A[1], width) * x1
    bend = bend + simd.splat(VELOCITY_A[2], width) * x2
    before = simd.load(d, i, width)
    moved = before + simd.splat(dt * dt, width) * s
    # Σ α_j q_{n+1-j} = α_0 d_{n+1} − α_2 d_n, as the α_j sum to zero
    slope = simd.splat(VELOCITY_Q[0], width) * moved - simd.splat(VELOCITY_Q[2], width) * before
    simd.store(d, i, moved)
    simd.store(q, i, simd.load(q, i, width) + moved)
    simd.store(v, i, slope * simd.splat(inv_dt, width) + simd.splat(dt, width) * bend)


@numba.njit(cache=True, nogil=True)
def multistep(q0, v0, dt, n_out, sub, limit, store_dofs, out_q, out_v, out_a, out_sensor, contact_steps,
              status, model, lanes):  # fmt: skip
    """The fixed-step multistep scheme (:data:`STORMER` for q, :data:`VELOCITY_Q` and
    :data:`VELOCITY_A` for v), step ``dt``, ``sub`` steps per output sample, ``n_out`` samples, from
    t = 0; the first :data:`START_STEPS` steps by classical RK4. One acceleration evaluation, one
    stiffness lookup and one sensor evaluation per step.

    q0, v0 flat (n·L,); out_q/out_v/out_a (L, n_out, n) when ``store_dofs``; out_sensor (L, S, n_out·sub);
    contact_steps (m·L,) counts steps out of contact on the loaded flank; status (L, 2): (code, step).
    A recording whose displacement leaves ±limit[b] (or is not finite) is marked diverged; the run
    stops when every recording has diverged. Returns the number of steps taken.
    """
    n_lanes = len(lanes)
    size = q0.shape[0]
    n = size // n_lanes
    n_mesh = model[5].shape[0]
    q = q0.copy()
    v = v0.copy()
    d = np.zeros(size)
    a0 = np.empty(size)
    a1 = np.zeros(size)
    a2 = np.zeros(size)
    a3 = np.zeros(size)
    k = np.empty(n_mesh * n_lanes)
    te = np.empty(n_mesh * n_lanes)
    dte = np.empty(n_mesh * n_lanes)
    contact = np.zeros(n_mesh * n_lanes, dtype=np.int64)
    work = (np.empty((7, size)), np.empty((3, n_mesh * n_lanes)), np.zeros(n_mesh * n_lanes, dtype=np.int64))
    q_before = np.empty(size)
    inv_dt = 1.0 / dt  # once: a division per step carries ZeroDivisionError's check (1.7x slower alone)
    step = 0
    n_diverged = 0
    for o in range(n_out):
        for s_ in range(sub):
            t = step * dt
            mesh_state(t, model, k, te, dte, lanes)
            accelerations(q, v, a0, k, te, dte, contact, model, lanes)
            for r in range(n_mesh * n_lanes):
                contact_steps[r] += contact[r] != 1
            if s_ == 0:
                if store_dofs:
                    for i in range(n):
                        for b in range(n_lanes):
                            out_q[b, o, i] = q[i * n_lanes + b]
                            out_v[b, o, i] = v[i * n_lanes + b]
                            out_a[b, o, i] = a0[i * n_lanes + b]
                for b in range(n_lanes):
                    if status[b, 0] == STATUS_OK:
                        for i in range(n):
                            if not (abs(q[i * n_lanes + b]) < limit[b]):
                                status[b, 0] = STATUS_DIVERGED
                                status[b, 1] = step
                                n_diverged += 1
                                break
                if n_diverged == n_lanes:
                    return step
            sensor_values(t, q, v, a0, model, out_sensor, step, lanes)
            if step < START_STEPS:
                q_before[:] = q
                _rk4_step(t, dt, q, v, a0, model, lanes, work)
                for i in range(size):
                    d[i] = q[i] - q_before[i]
            else:
                _multistep(q, d, v, a0, a1, a2, a3, dt, inv_dt)
            a0, a1, a2, a3 = a3, a0, a1, a2  # the oldest buffer takes the next step's evaluation
            step += 1
    return step


@numba.njit(cache=True)
def rhs_state(t, y, model):
    """First-order form dy/dt (y = [q, v]) of a one-recording batch, for solve_ivp."""
    n = y.shape[0] // 2
    n_mesh = model[5].shape[0]
    q = y[:n].copy()
    v = y[n:].copy()
    acc = np.empty(n)
    k = np.empty(n_mesh)
    te = np.empty(n_mesh)
    dte = np.empty(n_mesh)
    contact = np.zeros(n_mesh, dtype=np.int64)
    mesh_state(t, model, k, te, dte, (0,))
    accelerations(q, v, acc, k, te, dte, contact, model, (0,))
    out = np.empty(2 * n)
    out[:n] = y[n:]
    out[n:] = acc
    return out


@numba.njit(cache=True)
def jac_state(t, y, model):
    """Analytic Jacobian of :func:`rhs_state` (contact states frozen at y)."""
    inv_mass, indptr, indices, lin_k, lin_c = model[0], model[1], model[2], model[3], model[4]
    g_idx, g_val = model[5], model[6]
    mesh_mu, mesh_backlash, mesh_linear = model[13], model[14], model[15]
    n = y.shape[0] // 2
    n_mesh, n_nz = g_idx.shape
    jac = np.zeros((2 * n, 2 * n))
    for i in range(n):
        jac[i, n + i] = 1.0
        for p in range(np.int64(indptr[i]), np.int64(indptr[i + 1])):
            c = np.int64(indices[p])
            jac[n + i, c] -= lin_k[p] * inv_mass[i]
            jac[n + i, n + c] -= lin_c[p] * inv_mass[i]
    k = np.empty(n_mesh)
    te = np.empty(n_mesh)
    dte = np.empty(n_mesh)
    mesh_state(t, model, k, te, dte, (0,))
    for j in range(n_mesh):
        d = -te[j]
        for p in range(n_nz):
            d += g_val[j * n_nz + p] * y[np.int64(g_idx[j, p])]
        if not mesh_linear[j] and not (d > 0.0 or d < -mesh_backlash[j]):
            continue
        for a in range(n_nz):
            ga = g_val[j * n_nz + a]
            if ga == 0.0:
                continue
            ia = np.int64(g_idx[j, a])
            for c in range(n_nz):
                gb = g_val[j * n_nz + c]
                if gb == 0.0:
                    continue
                ib = np.int64(g_idx[j, c])
                jac[n + ia, ib] -= inv_mass[ia] * ga * gb * k[j]
                jac[n + ia, n + ib] -= inv_mass[ia] * ga * gb * k[j] * mesh_mu[j]
    return jac


@numba.njit(cache=True)
def sensors_from_states(times, ys, model):
    """Sensor signals (S, n_t), accelerations (n_t, n) and contact-loss counts (m,) from states ys (2n, n_t)
    of a one-recording batch."""
    n = ys.shape[0] // 2
    nt = times.shape[0]
    n_mesh = model[5].shape[0]
    n_sensor = model[19].shape[0]
    out = np.empty((1, n_sensor, nt))  # sensors by index
    accs = np.empty((nt, n))
    q = np.empty(n)
    v = np.empty(n)
    acc = np.empty(n)
    k = np.empty(n_mesh)
    te = np.empty(n_mesh)
    dte = np.empty(n_mesh)
    contact = np.zeros(n_mesh, dtype=np.int64)
    lost = np.zeros(n_mesh, dtype=np.int64)
    for c in range(nt):
        for i in range(n):
            q[i] = ys[i, c]
            v[i] = ys[n + i, c]
        mesh_state(times[c], model, k, te, dte, (0,))
        accelerations(q, v, acc, k, te, dte, contact, model, (0,))
        for j in range(n_mesh):
            if contact[j] != 1:
                lost[j] += 1
        accs[c] = acc
        sensor_values(times[c], q, v, acc, model, out, c, (0,))
    return out[0], accs, lost


@numba.njit(cache=True, nogil=True)
def decimation_sums(x, first, blocks, count):
    """FIR decimation by F = ``blocks.shape[1]``: ``out[m] = Σ_b Σ_p blocks[b, p]·x[first + (m + b)·F + p]``
    (zero outside ``x``), m < ``count``, each output summed in (b, p) order, as scipy's ``upfirdn``
    does, in one vectorised pass per tap over the signal's polyphase rows (no BLAS: the same bits on
    every machine and thread count)."""
    n_blocks, factor = blocks.shape
    rows = count + n_blocks - 1
    phases = np.empty((factor, rows))  # phases[p, r] = x[first + r·F + p]
    for r in range(rows):
        for p in range(factor):
            i = first + r * factor + p
            phases[p, r] = x[i] if 0 <= i < x.shape[0] else 0.0
    out = np.zeros(count)
    for b in range(n_blocks):
        for p in range(factor):
            tap = blocks[b, p]
            row = phases[p, b : b + count]
            for m in range(count):
                out[m] += tap * row[m]
    return out


def drop_stale_cache(cache_dir: Path, module: str, dependencies: list[Path]) -> bool:
    """Remove ``module``'s numba cache index files (``<module>.*.nbi``) in ``cache_dir`` unless the
    SHA-256 of the ``dependencies``' contents equals the one recorded beside them
    (``<module>.dependencies.sha256``), then record it. numba checks a cached function's own file
    only; this makes an edit of a file compiled into it recompile it too. Returns whether the index
    was dropped."""
    digest = hashlib.sha256(b"".join(Path(f).read_bytes() for f in dependencies)).hexdigest()
    stamp = Path(cache_dir) / f"{module}.dependencies.sha256"
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass  # no record yet
    for index in Path(cache_dir).glob(f"{module}.*.nbi"):
        index.unlink(missing_ok=True)
    try:
        stamp.write_text(digest)
    except OSError:
        pass  # a read-only cache: the index is dropped again next time
    return True


_cache_dir = getattr(getattr(multistep, "_cache", None), "cache_path", None)
if _cache_dir is not None:
    drop_stale_cache(Path(_cache_dir), "kernels", [Path(simd.__file__), Path(stiffness_fit.__file__)])
