"""The two time integrators on the same model arrays, with one result type (:class:`Solution`):

- :func:`integrate_fixed_step`: the compiled fixed-step multistep kernel over a batch of recordings
  (:func:`gearml.physics.kernels.multistep`: fourth-order explicit Störmer for the displacements,
  the velocities from them to second order, RK4 start-up), one :class:`Solution` per recording;
  :func:`stability_radius` is its amplification on a damped mode (the step bound of
  ``simulate.choose_substeps``);
- :func:`integrate_reference`: scipy ``solve_ivp`` (LSODA/Radau/BDF...) on one recording, with the
  compiled right-hand side and analytic Jacobian, or any right-hand side ``f(t, y)`` given (the
  plain-Python baseline of ``benchmarks/reference_rhs.py``), evaluated on a time grid.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.integrate

from gearml.physics import kernels
from gearml.physics.model import CompiledModel, KinematicParameters, pack_batch

STATUS_OK, STATUS_DIVERGED = kernels.STATUS_OK, kernels.STATUS_DIVERGED


@dataclass
class Solution:
    """Solver output before decimation: DOF states at the output instants ``time_s`` (empty (0, n) when
    not stored), sensor signals (S, n_internal) at the internal instants ``sensor_time_s``, fraction of
    the internal instants each mesh was out of contact on its loaded flank, ``status`` (STATUS_OK or
    STATUS_DIVERGED at ``failed_at_s``) and the work counters ``stats``."""

    time_s: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    sensor_time_s: np.ndarray
    sensor_signals: np.ndarray
    contact_loss_fraction: np.ndarray
    status: int
    failed_at_s: float
    stats: dict


def integrate_fixed_step(
    models: list[CompiledModel],
    kins: list[KinematicParameters],
    q0s: list[np.ndarray],
    v0s: list[np.ndarray],
    fs_hz: float,
    n_out: int,
    substeps: int,
    limits_m: list[float] | None = None,
    store_dofs: bool = True,
) -> list[Solution]:
    """The multistep scheme with step 1/(fs_hz·substeps) from t = 0 for ``n_out`` output samples, all
    recordings of the batch at once. A recording whose displacement leaves ±limit (default 1e-2 m) or
    is not finite is returned with ``status = STATUS_DIVERGED``. ``stats`` of each recording: steps, RHS
    evaluations (per recording), stiffness evaluations, the batch size and the batch's wall time
    shared equally."""
    n_batch = len(models)
    n = models[0].n_dof
    n_mesh = models[0].n_mesh
    n_sensor = models[0].sensor_xy.shape[0]
    dt = 1.0 / (fs_hz * substeps)
    packed = pack_batch(models, kins)
    q0 = np.ascontiguousarray(np.stack(q0s, axis=-1), dtype=np.float64).ravel()  # flat, batch index last
    v0 = np.ascontiguousarray(np.stack(v0s, axis=-1), dtype=np.float64).ravel()
    limit = np.asarray(limits_m if limits_m is not None else [1e-2] * n_batch, dtype=np.float64)
    shape = (n_batch, n_out, n) if store_dofs else (n_batch, 0, n)
    out_q, out_v, out_a = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    out_sensor = np.zeros((n_batch, n_sensor, n_out * substeps))
    contact_steps = np.zeros((n_mesh, n_batch), dtype=np.int64)
    status = np.zeros((n_batch, 2), dtype=np.int64)
    start = time.perf_counter()
    steps = kernels.multistep(
        q0,
        v0,
        dt,
        n_out,
        substeps,
        limit,
        store_dofs,
        out_q,
        out_v,
        out_a,
        out_sensor,
        contact_steps.reshape(-1),
        status,
        packed,
        tuple(range(n_batch)),
    )
    wall = time.perf_counter() - start
    started = min(int(steps), kernels.START_STEPS)  # RK4 start-up steps: 3 and 2 more of each
    evaluations = int(steps) + 3 * started
    solutions = []
    for b in range(n_batch):
        stats = {
            "method": "stormer4-fixed",
            "steps": int(steps),
            "rhs_evaluations": evaluations,
            "stiffness_evaluations": (int(steps) + 2 * started) * n_mesh,
            "dt_s": dt,
            "substeps": int(substeps),
            "batch_size": n_batch,
            "wall_time_s": wall / n_batch,
            "batch_wall_time_s": wall,
            "time_per_rhs_evaluation_s": wall / n_batch / max(evaluations, 1),
        }
        solutions.append(
            Solution(
                np.arange(n_out) / fs_hz if store_dofs else np.zeros(0),
                out_q[b],
                out_v[b],
                out_a[b],
                np.arange(n_out * substeps) * dt,
                out_sensor[b],
                contact_steps[:, b] / max(steps, 1),
                int(status[b, 0]),
                status[b, 1] * dt,
                stats,
            )
        )
    return solutions


def stability_radius(omega_dt: np.ndarray, zeta: np.ndarray) -> np.ndarray:
    """Spectral radius of one step of the multistep scheme on ÿ = −ω²y − 2ζωẏ (``omega_dt`` = ω·dt,
    any shapes that broadcast): <= 1 where the step is stable. State (y_n, y_{n-1}, y_{n-2}, a_{n-1},
    a_{n-2}, a_{n-3}), v_n = Σ α_j y_{n-j} + Σ δ_j a_{n-1-j} (:data:`~gearml.physics.kernels.VELOCITY_Q`,
    :data:`~gearml.physics.kernels.VELOCITY_A`) and a_n = −ω²y_n − 2ζωv_n, in units of dt = 1."""
    x, z = np.broadcast_arrays(np.asarray(omega_dt, dtype=float), np.asarray(zeta, dtype=float))
    n_q, n_a = len(kernels.VELOCITY_Q), len(kernels.STORMER) - 1
    eye = np.broadcast_to(np.eye(n_q + n_a), (*x.shape, n_q + n_a, n_q + n_a))
    v_n = sum(alpha * eye[..., j, :] for j, alpha in enumerate(kernels.VELOCITY_Q))
    v_n = v_n + sum(delta * eye[..., n_q + j, :] for j, delta in enumerate(kernels.VELOCITY_A))
    a_n = -(x**2)[..., None] * eye[..., 0, :] - (2.0 * z * x)[..., None] * v_n
    history = [a_n] + [eye[..., n_q + j, :] for j in range(n_a)]
    step = np.zeros((*x.shape, n_q + n_a, n_q + n_a))
    stormer = sum(b * r for b, r in zip(kernels.STORMER, history, strict=True))
    step[..., 0, :] = 2.0 * eye[..., 0, :] - eye[..., 1, :] + stormer
    for j in range(1, n_q):
        step[..., j, :] = eye[..., j - 1, :]
    step[..., n_q, :] = a_n
    for j in range(n_q + 1, n_q + n_a):
        step[..., j, :] = eye[..., j - 1, :]
    return np.max(np.abs(np.linalg.eigvals(step)), axis=-1)


def integrate_reference(
    model: CompiledModel,
    kin: KinematicParameters,
    q0: np.ndarray,
    v0: np.ndarray,
    t_grid: np.ndarray,
    out_index: np.ndarray,
    method: str = "LSODA",
    rtol: float = 1e-8,
    atol: float | np.ndarray | None = None,
    rhs=None,
    max_step: float = np.inf,
) -> Solution:
    """scipy ``solve_ivp`` on the same model from t = 0 to ``t_grid[-1]``, evaluated on ``t_grid``; DOF
    states kept at ``t_grid[out_index]``, sensors and contact state computed on the whole grid.

    ``rhs=None`` uses the compiled right-hand side with the analytic Jacobian (Radau/BDF/LSODA);
    a callable ``f(t, y)`` is used as given, with finite-difference Jacobians.
    """
    packed = pack_batch([model], [kin])
    jac = None
    if rhs is None:

        def fun(t, y):
            return kernels.rhs_state(t, y, packed)

        if method in ("Radau", "BDF", "LSODA"):

            def jac(t, y):
                return kernels.jac_state(t, y, packed)

        rhs_name = "compiled"
    else:
        fun = rhs
        rhs_name = getattr(rhs, "__qualname__", "callable")
    y0 = np.concatenate([q0, v0])
    if atol is None:  # 1e-12 m on displacements, 1e-9 m/s on velocities
        atol = np.concatenate([np.full(model.n_dof, 1e-12), np.full(model.n_dof, 1e-9)])
    extra = {"jac": jac} if jac is not None else {}
    start = time.perf_counter()
    sol = scipy.integrate.solve_ivp(
        fun,
        (0.0, float(t_grid[-1])),
        y0,
        method=method,
        t_eval=t_grid,
        rtol=rtol,
        atol=atol,
        max_step=max_step,
        **extra,
    )
    wall = time.perf_counter() - start
    if not sol.success:
        raise RuntimeError(f"solve_ivp ({method}) failed: {sol.message}")
    sensors, acc, lost = kernels.sensors_from_states(
        np.ascontiguousarray(t_grid), np.ascontiguousarray(sol.y), packed
    )
    n = model.n_dof
    ys = sol.y[:, out_index]
    stats = {
        "method": f"solve_ivp-{method}",
        "steps": None,
        "rhs_evaluations": int(sol.nfev),
        "jacobian_evaluations": int(sol.njev),
        "rtol": rtol,
        "rhs": rhs_name,
        "wall_time_s": wall,
        "time_per_rhs_evaluation_s": wall / max(int(sol.nfev), 1),
    }
    return Solution(
        t_grid[out_index],
        ys[:n].T.copy(),
        ys[n:].T.copy(),
        acc[out_index],
        t_grid,
        sensors,
        lost / max(len(t_grid), 1),
        STATUS_OK,
        float("nan"),
        stats,
    )
