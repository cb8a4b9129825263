"""Damping of the paper preset (gearml.physics.presets) against its construction, in modal terms.

Modal damping ratio of mode i with mass-normalised shape φ (φᵀMφ = 1, φᵀKφ = ω²): ζ = φᵀCφ / (2ω).

- Drive line: ``gearml.physics.build.drive_line_damped`` gives the motor-shaft dashpot (sun 1, torsional) the
  damping c = 2ζω/φ_u² on the lowest mode of the undamped modal analysis, so that this dashpot alone
  contributes φᵀC_shaftφ/(2ω) = c φ_u²/(2ω) = ζ = 0.1 (``[motor] damping_ratio`` of
  experiments/machines/paper.toml).
  The bearings (c = μ_b k) and meshes (c = μ k) add their own share on top.
- Meshes: c_j = μ k_j, so C_mesh = μ K_mesh and a mode's mesh damping ratio is exactly
  ζ_mesh = μ ω e_mesh / 2 with e_mesh = φᵀK_meshφ/ω² its fraction of strain energy in the meshes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gearml.physics.modal import modal_analysis
from gearml.physics.presets import paper_gearset, paper_machine

MACHINE = paper_machine()  # experiments/machines/paper.toml
DRIVE_LINE_ZETA = MACHINE.motor.damping_ratio
BEARING_MU_S = MACHINE.defaults.bearing_damping_s
MESH_MU_S = MACHINE.defaults.mesh_damping_s


def _shaft(gs):
    (shaft,) = [s for s in gs.supports if s.body == gs.input_body and s.kind == "torsional"]
    return shaft


def _parts(gs):
    """Mass, stiffness, damping, the mesh stiffness and damping matrices at mean mesh stiffness, and the
    stiffness and damping of the supports without the motor shaft (the bearings)."""
    k_support, c_support = gs.support_matrices()
    u = gs.dof(gs.input_body, "u")
    c_bearings = c_support.copy()
    c_bearings[u, u] -= _shaft(gs).damping_ns_per_m
    k_bearings = k_support.copy()
    k_bearings[u, u] -= _shaft(gs).stiffness_n_per_m
    K, C = gs.stiffness_matrix(), gs.damping_matrix()
    return {
        "M": gs.mass_matrix(),
        "K": K,
        "C": C,
        "K_mesh": K - k_support,
        "C_mesh": C - c_support,
        "C_bearings": c_bearings,
        "K_bearings": k_bearings,
    }


@pytest.fixture(scope="module")
def paper():
    gs = paper_gearset(0.0)
    return gs, modal_analysis(gs), _parts(gs)


def test_drive_line_mode_has_ten_percent_damping_from_the_shaft(paper):
    gs, modal, p = paper
    phi, omega = modal.shapes, 2 * np.pi * modal.frequencies_hz
    np.testing.assert_allclose(phi.T @ p["M"] @ phi, np.eye(gs.n_dof), atol=1e-10)  # mass-normalised
    # the lowest mode (no rigid-body mode: the shaft and the ring support hold the set) at 103.8 Hz
    # (docs/physics.md), a rotational mode: the drive-line mode
    assert modal.frequencies_hz[0] > 0 and modal.frequencies_hz[0] == pytest.approx(103.79, abs=0.01)
    assert modal.kinds[0] == "rotational" and modal.frequencies_hz[1] > 4 * modal.frequencies_hz[0]
    shape, w = phi[:, 0], omega[0]
    u = gs.dof("sun1", "u")
    c = _shaft(gs).damping_ns_per_m
    assert c == pytest.approx(2 * DRIVE_LINE_ZETA * w / shape[u] ** 2, rel=1e-12)
    zeta_shaft = shape @ (p["C"] - p["C_bearings"] - p["C_mesh"]) @ shape / (2 * w)
    assert zeta_shaft == pytest.approx(0.1, rel=1e-9)
    # everything together: 0.1 plus the bearings' and meshes' share, at most μ_b ω/2 (stiffness-
    # proportional damping with μ <= μ_b on a mode whose strain energy φᵀKφ = ω²)
    zeta = shape @ p["C"] @ shape / (2 * w)
    others = shape @ (p["C_bearings"] + p["C_mesh"]) @ shape / (2 * w)
    assert zeta == pytest.approx(0.1 + others, rel=1e-12)
    assert 0.1 < zeta <= 0.1 + BEARING_MU_S * w / 2
    assert zeta == pytest.approx(0.1001, abs=5e-5)


@pytest.mark.parametrize(
    "overrides", [{"input_shaft_damping_ratio": 0.05}, {"input_shaft_torsional_stiffness_nm_per_rad": 2e4}]
)
def test_drive_line_damping_ratio_is_kept_when_the_shaft_changes(overrides):
    gs = paper_gearset(0.0, **overrides)
    modal = modal_analysis(gs)
    shape, w = modal.shapes[:, 0], 2 * np.pi * modal.frequencies_hz[0]
    zeta = overrides.get("input_shaft_damping_ratio", DRIVE_LINE_ZETA)
    c = _shaft(gs).damping_ns_per_m
    assert c * shape[gs.dof("sun1", "u")] ** 2 / (2 * w) == pytest.approx(zeta, rel=1e-9)
    if "input_shaft_torsional_stiffness_nm_per_rad" in overrides:  # a stiffer shaft: a faster mode
        assert modal.frequencies_hz[0] > 1.5 * 103.79


def test_mesh_damping_is_mu_times_the_mesh_stiffness(paper):
    gs, _, p = paper
    mu = MESH_MU_S
    assert mu == 3e-6  # docs/physics.md: μ = 3e-6 s
    assert all(m.damping_coefficient_s == mu for m in gs.meshes)
    scale = np.abs(p["C"]).max()  # entries cancelling to ~0 carry rounding of the largest terms
    # C = C_supports + μ K_mesh entry-wise, at mean stiffness and at any mesh stiffness k(t)
    _, c_support = gs.support_matrices()
    np.testing.assert_allclose(p["C"], c_support + mu * p["K_mesh"], rtol=0, atol=1e-12 * scale)
    k_t = gs.mean_mesh_stiffness() * np.linspace(0.6, 1.4, len(gs.meshes))
    g = gs.mesh_rows()
    np.testing.assert_allclose(
        gs.damping_matrix(k_t), c_support + mu * (g.T * k_t) @ g, rtol=0, atol=1e-12 * scale
    )
    # the bearings: c_b = μ_b k_b for every support but the motor shaft
    for s in gs.supports:
        if s.body == gs.input_body and s.kind == "torsional":
            continue
        assert s.damping_ns_per_m == pytest.approx(BEARING_MU_S * s.stiffness_n_per_m, rel=1e-15)


def test_mesh_damping_ratio_of_the_mesh_dominated_modes(paper):
    """ζ_mesh = μ ω e_mesh / 2 exactly; the modes with more than 95 % of their strain energy in the meshes
    (6.1-17.4 kHz: 15 modes) have a mesh damping ratio of 5.5-16.4 %, inside the 0.03-0.17 range of
    Kahraman & Singh (1991) the preset quotes for these modes."""
    gs, modal, p = paper
    phi, omega = modal.shapes, 2 * np.pi * modal.frequencies_hz
    mu = MESH_MU_S
    e_mesh = np.einsum("ij,ik,kj->j", phi, p["K_mesh"], phi) / omega**2
    zeta_mesh = np.einsum("ij,ik,kj->j", phi, p["C_mesh"], phi) / (2 * omega)
    np.testing.assert_allclose(zeta_mesh, mu * omega * e_mesh / 2, rtol=1e-9, atol=1e-15)
    assert np.all((e_mesh > -1e-12) & (e_mesh < 1 + 1e-9))  # a share of the strain energy ω²
    dominated = e_mesh > 0.95
    assert dominated.sum() == 15
    freqs = modal.frequencies_hz[dominated]
    assert freqs.min() == pytest.approx(6146.0, abs=1.0) and freqs.max() == pytest.approx(17444.3, abs=1.0)
    ceiling = mu * omega[dominated] / 2
    assert np.all((zeta_mesh[dominated] >= 0.95 * ceiling) & (zeta_mesh[dominated] <= ceiling * (1 + 1e-12)))
    assert zeta_mesh[dominated].min() == pytest.approx(0.0553, abs=5e-4)
    assert zeta_mesh[dominated].max() == pytest.approx(0.1641, abs=5e-4)
    assert np.all((zeta_mesh[dominated] > 0.03) & (zeta_mesh[dominated] < 0.17))
    # the modes below 3 kHz hold at most 1.5 % of their strain energy in the meshes: bearing modes
    assert np.all(e_mesh[modal.frequencies_hz < 3000.0] < 0.015)
    assert math.isclose(mu * omega[0] / 2, 9.78e-4, rel_tol=1e-3)


def test_bearing_modes_are_damped_by_the_bearings(paper):
    """The 21 modes of 0.5-3 kHz (bearing modes: under 1.5 % of their strain energy in the meshes) are
    damped 1.8-6.8 %: by the bearings, ζ_b = μ_b ω e_b / 2 exactly (c_b = μ_b k_b, e_b their strain
    energy share, over 95 %), over 80 % of the total, but for the 782 Hz mode, which the motor-shaft
    dashpot damps about as much as the bearings."""
    gs, modal, p = paper
    phi, omega = modal.shapes, 2 * np.pi * modal.frequencies_hz
    e_b = np.einsum("ij,ik,kj->j", phi, p["K_bearings"], phi) / omega**2
    zeta_b = np.einsum("ij,ik,kj->j", phi, p["C_bearings"], phi) / (2 * omega)
    zeta = np.einsum("ij,ik,kj->j", phi, p["C"], phi) / (2 * omega)
    np.testing.assert_allclose(zeta_b, BEARING_MU_S * omega * e_b / 2, rtol=1e-9, atol=1e-15)
    band = (modal.frequencies_hz > 500.0) & (modal.frequencies_hz < 3000.0)
    assert band.sum() == 21 and np.all(e_b[band] > 0.95)
    assert zeta[band].min() == pytest.approx(0.0180, abs=5e-4)
    assert zeta[band].max() == pytest.approx(0.0677, abs=5e-4)
    share = zeta_b[band] / zeta[band]
    shaft_mode = np.isclose(modal.frequencies_hz[band], 782.0, atol=1.0)
    assert shaft_mode.sum() == 1 and share[shaft_mode][0] == pytest.approx(0.47, abs=0.01)
    assert np.all(share[~shaft_mode] > 0.8)
