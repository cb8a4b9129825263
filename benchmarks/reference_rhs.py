"""The gear-set equations of motion as a plain numpy right-hand side (no numba): the baseline a user
would write for ``scipy.integrate.solve_ivp``, and an independent check of the compiled kernels
(``tests/test_solver.py`` compares the two).

    from gearml.physics.simulate import simulate_reference
    simulate_reference(gearset, condition, options, method="LSODA", rhs=python_rhs)
"""

from __future__ import annotations

import numpy as np

from gearml.physics.model import CompiledModel, KinematicParameters


def python_rhs(model: CompiledModel, kin: KinematicParameters):
    """``f(t, y)`` (y = [q, v]) of the same model as :func:`gearml.physics.kernels.rhs_state`."""
    n = model.n_dof
    k_s, c_s, g = model.k_support, model.c_support, model.mesh_rows()
    rate = np.asarray(kin.mesh_rate_hz, dtype=float)
    dead_zone = ~model.mesh_linear
    lookups = model.stiffness

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        q, v = y[:n], y[n:]
        tau, dtau = kin.kinematic_time(t)
        phase = rate * tau + model.mesh_offset
        arg = 2 * np.pi * phase
        delta = g @ q - model.mesh_te_amp * np.sin(arg)
        ddelta = g @ v - model.mesh_te_amp * 2 * np.pi * rate * dtau * np.cos(arg)
        k = np.array([float(lookup.at(p)) for lookup, p in zip(lookups, phase, strict=True)])
        back = delta < -model.mesh_backlash
        elastic = np.where(delta > 0, delta, np.where(back, delta + model.mesh_backlash, 0.0))
        in_contact = (delta > 0) | back
        elastic = np.where(dead_zone, elastic, delta)
        in_contact = np.where(dead_zone, in_contact, True)
        f_mesh = np.where(in_contact, k * elastic + model.mesh_mu * k * ddelta, 0.0)
        acc = (model.force - k_s @ q - c_s @ v - g.T @ f_mesh) * model.inv_mass
        return np.concatenate([v, acc])

    return rhs
