"""Compiled kernels (numba, ``cache=True``: compiled once per machine) on the batch tuple of
:func:`gearml.physics.model.pack_batch`: every array carries the recordings of the batch in its last
index, so each operation runs as one vector loop over the batch. A recording's arithmetic does not
depend on the other recordings of its batch (bit-identical alone or in any batch).

- :func:`rk4` classical RK4 with a fixed step. The mesh stiffness depends on time only, so it is
  evaluated twice per step (t + dt/2 serves stages 2 and 3, t + dt serves stage 4 and the next step's
  stage 1), from the cubic lookup.
- :func:`rhs_state`, :func:`jac_state`, :func:`sensors_from_states`: the same equations for
  ``solve_ivp`` (one recording, first-order form) and its post-processing.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from gearml.physics.stiffness_fit import lookup

STATUS_OK, STATUS_DIVERGED = 0, 1


@numba.njit(cache=True)
def kinematic_time(t, time_params, b):
    """Kinematic time τ(t) (s at nominal speed) and dτ/dt of recording b (sinusoidal speed fluctuation)."""
    amp, freq, phase = time_params[1, b], time_params[2, b], time_params[3, b]
    if amp == 0.0 or freq == 0.0:
        return t, 1.0
    w = 2.0 * math.pi * freq
    return t + amp / w * (math.sin(w * t + phase) - math.sin(phase)), 1.0 + amp * math.cos(w * t + phase)


@numba.njit(cache=True)
def mesh_state(t, model, k_out, te_out, dte_out):
    """Mesh stiffness (N/m), transmission error (m) and its rate (m/s) at time t: (m, B) each."""
    tab_coef, tab_start, tab_n, tab_inv_period = model[7], model[8], model[9], model[10]
    mesh_rate, mesh_offset, mesh_te_amp, time_params = model[11], model[12], model[16], model[18]
    n_mesh, n_batch = mesh_rate.shape
    for b in range(n_batch):
        tau, dtau = kinematic_time(t, time_params, b)
        for j in range(n_mesh):
            phase = mesh_rate[j, b] * tau + mesh_offset[j, b]
            k_out[j, b] = lookup(tab_coef, tab_start[j, b], tab_n[j, b], tab_inv_period[j, b], phase)
            amp = mesh_te_amp[j, b]
            if amp != 0.0:
                arg = 2.0 * math.pi * phase
                te_out[j, b] = amp * math.sin(arg)
                dte_out[j, b] = amp * 2.0 * math.pi * mesh_rate[j, b] * dtau * math.cos(arg)
            else:
                te_out[j, b] = 0.0
                dte_out[j, b] = 0.0


@numba.njit(cache=True)
def accelerations(q, v, acc, k_mesh, te, dte, contact, model, lanes):
    """Accelerations ``acc`` (n, L) at (q, v) with the mesh state (k, e, ė) of the time;
    ``contact[j, b]`` = 1 in contact, 0 in the dead zone, -1 on the back flank. ``lanes``: a tuple of
    length L (the batch width, a compile-time constant: every inner loop is a fixed-length vector loop)."""
    inv_mass, indptr, indices, lin_k, lin_c = model[0], model[1], model[2], model[3], model[4]
    g_idx, g_val = model[5], model[6]
    mesh_mu, mesh_backlash, mesh_linear, force = model[13], model[14], model[15], model[17]
    n_lanes = len(lanes)
    n = q.shape[0]
    for i in range(n):
        for b in range(n_lanes):
            acc[i, b] = force[i, b]
        for p in range(indptr[i], indptr[i + 1]):
            c = indices[p]
            for b in range(n_lanes):
                acc[i, b] -= lin_k[p, b] * q[c, b] + lin_c[p, b] * v[c, b]
    for j in range(g_idx.shape[0]):  # the MAX_MESH_NNZ = 6 DOFs of a mesh row, unrolled
        c0, c1, c2, c3, c4, c5 = g_idx[j, 0], g_idx[j, 1], g_idx[j, 2], g_idx[j, 3], g_idx[j, 4], g_idx[j, 5]
        linear = mesh_linear[j]
        for b in range(n_lanes):
            g0, g1, g2 = g_val[j, 0, b], g_val[j, 1, b], g_val[j, 2, b]
            g3, g4, g5 = g_val[j, 3, b], g_val[j, 4, b], g_val[j, 5, b]
            d = g0 * q[c0, b] + g1 * q[c1, b] + g2 * q[c2, b] + g3 * q[c3, b] + g4 * q[c4, b] + g5 * q[c5, b]
            dd = g0 * v[c0, b] + g1 * v[c1, b] + g2 * v[c2, b] + g3 * v[c3, b] + g4 * v[c4, b] + g5 * v[c5, b]
            x = d - te[j, b]
            k = k_mesh[j, b]
            damp = mesh_mu[j, b] * k * (dd - dte[j, b])
            bl = mesh_backlash[j, b]
            front = linear or x > 0.0  # branch-free (vector selects over the batch)
            back = (not front) and x < -bl
            elastic = x if front else (x + bl if back else 0.0)
            f = k * elastic + damp * (1.0 if (front or back) else 0.0)
            contact[j, b] = 1 if front else (-1 if back else 0)
            acc[c0, b] -= g0 * f
            acc[c1, b] -= g1 * f
            acc[c2, b] -= g2 * f
            acc[c3, b] -= g3 * f
            acc[c4, b] -= g4 * f
            acc[c5, b] -= g5 * f
    for i in range(n):
        for b in range(n_lanes):
            acc[i, b] *= inv_mass[i, b]


@numba.njit(cache=True)
def sensor_values(t, q, v, acc, model, out, col):
    """Fixed-frame acceleration of each sensor body along its direction, R(θc)(a + 2Ω J v − Ω² d);
    a rotational sensor gives ü of its DOF. Writes ``out[b, s, col]``."""
    time_params, sensor_xy, sensor_cos, sensor_sin = model[18], model[19], model[20], model[21]
    n_batch = q.shape[1]
    for b in range(n_batch):
        tau, dtau = kinematic_time(t, time_params, b)
        theta = 2.0 * math.pi * time_params[0, b] * tau
        omega = 2.0 * math.pi * time_params[0, b] * dtau
        c, sn = math.cos(theta), math.sin(theta)
        for s in range(sensor_xy.shape[0]):
            ix, iy = sensor_xy[s, 0], sensor_xy[s, 1]
            if iy < 0:
                out[b, s, col] = acc[ix, b]
                continue
            ax = acc[ix, b] - 2.0 * omega * v[iy, b] - omega * omega * q[ix, b]
            ay = acc[iy, b] + 2.0 * omega * v[ix, b] - omega * omega * q[iy, b]
            fx = c * ax - sn * ay
            fy = sn * ax + c * ay
            out[b, s, col] = fx * sensor_cos[s] + fy * sensor_sin[s]


@numba.njit(cache=True)
def rk4(
    q0,
    v0,
    dt,
    n_out,
    sub,
    limit,
    store_dofs,
    out_q,
    out_v,
    out_a,
    out_sensor,
    contact_steps,
    status,
    model,
    lanes,
):
    """Classical RK4, step ``dt``, ``sub`` steps per output sample, ``n_out`` samples, from t = 0.

    q0, v0 (n, B); out_q/out_v/out_a (B, n_out, n) when ``store_dofs``; out_sensor (B, S, n_out·sub);
    contact_steps (m, B) counts steps out of contact on the loaded flank; status (B, 2): (code, step).
    A recording whose displacement leaves ±limit[b] (or is not finite) is marked diverged; the run
    stops when every recording has diverged. Returns the number of steps taken.
    """
    n = q0.shape[0]
    n_batch = len(lanes)
    n_mesh = model[5].shape[0]
    q = q0.copy()
    v = v0.copy()
    k1v = np.empty((n, n_batch))
    k2v = np.empty((n, n_batch))
    k3v = np.empty((n, n_batch))
    k4v = np.empty((n, n_batch))
    qt = np.empty((n, n_batch))
    vt = np.empty((n, n_batch))
    v2 = np.empty((n, n_batch))
    v3 = np.empty((n, n_batch))
    k_a = np.empty((n_mesh, n_batch))
    te_a = np.empty((n_mesh, n_batch))
    dte_a = np.empty((n_mesh, n_batch))
    k_m = np.empty((n_mesh, n_batch))
    te_m = np.empty((n_mesh, n_batch))
    dte_m = np.empty((n_mesh, n_batch))
    contact = np.zeros((n_mesh, n_batch), dtype=np.int64)
    scratch = np.zeros((n_mesh, n_batch), dtype=np.int64)
    mesh_state(0.0, model, k_a, te_a, dte_a)
    half = 0.5 * dt
    sixth = dt / 6.0
    step = 0
    n_diverged = 0
    for o in range(n_out):
        for s_ in range(sub):
            t = step * dt
            accelerations(q, v, k1v, k_a, te_a, dte_a, contact, model, lanes)
            for j in range(n_mesh):
                for b in range(n_batch):
                    if contact[j, b] != 1:
                        contact_steps[j, b] += 1
            if s_ == 0:
                if store_dofs:
                    for b in range(n_batch):
                        for i in range(n):
                            out_q[b, o, i] = q[i, b]
                            out_v[b, o, i] = v[i, b]
                            out_a[b, o, i] = k1v[i, b]
                for b in range(n_batch):
                    if status[b, 0] == STATUS_OK:
                        for i in range(n):
                            if not (abs(q[i, b]) < limit[b]):
                                status[b, 0] = STATUS_DIVERGED
                                status[b, 1] = step
                                n_diverged += 1
                                break
                if n_diverged == n_batch:
                    return step
            sensor_values(t, q, v, k1v, model, out_sensor, step)
            for i in range(n):
                for b in range(n_batch):
                    qt[i, b] = q[i, b] + half * v[i, b]
                    vt[i, b] = v[i, b] + half * k1v[i, b]
                    v2[i, b] = vt[i, b]
            mesh_state(t + half, model, k_m, te_m, dte_m)
            accelerations(qt, vt, k2v, k_m, te_m, dte_m, scratch, model, lanes)
            for i in range(n):
                for b in range(n_batch):
                    qt[i, b] = q[i, b] + half * v2[i, b]
                    vt[i, b] = v[i, b] + half * k2v[i, b]
                    v3[i, b] = vt[i, b]
            accelerations(qt, vt, k3v, k_m, te_m, dte_m, scratch, model, lanes)
            for i in range(n):
                for b in range(n_batch):
                    qt[i, b] = q[i, b] + dt * v3[i, b]
                    vt[i, b] = v[i, b] + dt * k3v[i, b]
            mesh_state(t + dt, model, k_a, te_a, dte_a)
            accelerations(qt, vt, k4v, k_a, te_a, dte_a, scratch, model, lanes)
            for i in range(n):
                for b in range(n_batch):
                    q[i, b] += sixth * (v[i, b] + 2.0 * v2[i, b] + 2.0 * v3[i, b] + vt[i, b])
                    v[i, b] += sixth * (k1v[i, b] + 2.0 * k2v[i, b] + 2.0 * k3v[i, b] + k4v[i, b])
            step += 1
    return step


@numba.njit(cache=True)
def rhs_state(t, y, model):
    """First-order form dy/dt (y = [q, v]) of a one-recording batch, for solve_ivp."""
    n = y.shape[0] // 2
    n_mesh = model[5].shape[0]
    q = np.empty((n, 1))
    v = np.empty((n, 1))
    for i in range(n):
        q[i, 0] = y[i]
        v[i, 0] = y[n + i]
    acc = np.empty((n, 1))
    k = np.empty((n_mesh, 1))
    te = np.empty((n_mesh, 1))
    dte = np.empty((n_mesh, 1))
    contact = np.zeros((n_mesh, 1), dtype=np.int64)
    mesh_state(t, model, k, te, dte)
    accelerations(q, v, acc, k, te, dte, contact, model, (0,))
    out = np.empty(2 * n)
    out[:n] = y[n:]
    for i in range(n):
        out[n + i] = acc[i, 0]
    return out


@numba.njit(cache=True)
def jac_state(t, y, model):
    """Analytic Jacobian of :func:`rhs_state` (contact states frozen at y)."""
    inv_mass, indptr, indices, lin_k, lin_c = model[0], model[1], model[2], model[3], model[4]
    g_idx, g_val = model[5], model[6]
    mesh_mu, mesh_backlash, mesh_linear = model[13], model[14], model[15]
    n = y.shape[0] // 2
    n_mesh = g_idx.shape[0]
    jac = np.zeros((2 * n, 2 * n))
    for i in range(n):
        jac[i, n + i] = 1.0
        for p in range(indptr[i], indptr[i + 1]):
            jac[n + i, indices[p]] -= lin_k[p, 0] * inv_mass[i, 0]
            jac[n + i, n + indices[p]] -= lin_c[p, 0] * inv_mass[i, 0]
    k = np.empty((n_mesh, 1))
    te = np.empty((n_mesh, 1))
    dte = np.empty((n_mesh, 1))
    mesh_state(t, model, k, te, dte)
    for j in range(n_mesh):
        d = -te[j, 0]
        for p in range(g_idx.shape[1]):
            d += g_val[j, p, 0] * y[g_idx[j, p]]
        if not mesh_linear[j] and not (d > 0.0 or d < -mesh_backlash[j, 0]):
            continue
        for a in range(g_idx.shape[1]):
            ga = g_val[j, a, 0]
            if ga == 0.0:
                continue
            ia = g_idx[j, a]
            for c in range(g_idx.shape[1]):
                gb = g_val[j, c, 0]
                if gb == 0.0:
                    continue
                ib = g_idx[j, c]
                jac[n + ia, ib] -= inv_mass[ia, 0] * ga * gb * k[j, 0]
                jac[n + ia, n + ib] -= inv_mass[ia, 0] * ga * gb * k[j, 0] * mesh_mu[j, 0]
    return jac


@numba.njit(cache=True)
def sensors_from_states(times, ys, model):
    """Sensor signals (S, n_t), accelerations (n_t, n) and contact-loss counts (m,) from states ys (2n, n_t)
    of a one-recording batch."""
    n = ys.shape[0] // 2
    nt = times.shape[0]
    n_mesh = model[5].shape[0]
    n_sensor = model[19].shape[0]
    out = np.empty((1, n_sensor, nt))
    accs = np.empty((nt, n))
    q = np.empty((n, 1))
    v = np.empty((n, 1))
    acc = np.empty((n, 1))
    k = np.empty((n_mesh, 1))
    te = np.empty((n_mesh, 1))
    dte = np.empty((n_mesh, 1))
    contact = np.zeros((n_mesh, 1), dtype=np.int64)
    lost = np.zeros(n_mesh, dtype=np.int64)
    for c in range(nt):
        for i in range(n):
            q[i, 0] = ys[i, c]
            v[i, 0] = ys[n + i, c]
        mesh_state(times[c], model, k, te, dte)
        accelerations(q, v, acc, k, te, dte, contact, model, (0,))
        for j in range(n_mesh):
            if contact[j, 0] != 1:
                lost[j] += 1
        for i in range(n):
            accs[c, i] = acc[i, 0]
        sensor_values(times[c], q, v, acc, model, out, c)
    return out[0], accs, lost
