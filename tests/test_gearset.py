"""Gear-set description and assembly: validation, mesh geometry (Lin & Parker 1999 Eq. 1),
static load sharing and torque balance, the TOML format."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gearml.physics.gearset import Body, GearSet, Mesh, Support, gearset_from_dict, load_gearset
from gearml.physics.presets import lin_parker_1999, paper_gearset
from tests.conftest import REPO_ROOT


def test_mesh_rows_match_lin_parker_deflections():
    """δ_sn of Lin & Parker (1999) in their rotating-frame coordinates (ζ radial, η tangential); the
    ring mesh's line of action along ψ_rn = ψ_n + α_r."""
    gs = lin_parker_1999(3)
    alpha = math.radians(24.6)
    rng = np.random.default_rng(1)
    q = rng.normal(size=gs.n_dof)
    for i in range(3):
        planet = f"stage_planet_{i + 1}"
        psi = 2 * math.pi * i / 3
        x_p, y_p = q[gs.dof(planet, "x")], q[gs.dof(planet, "y")]
        zeta = x_p * math.cos(psi) + y_p * math.sin(psi)
        eta = -x_p * math.sin(psi) + y_p * math.cos(psi)
        xs, ys, us = (q[gs.dof("sun", c)] for c in "xyu")
        xr, yr, ur = (q[gs.dof("ring", c)] for c in "xyu")
        u_n = q[gs.dof(planet, "u")]
        psi_s, psi_r = psi - alpha, psi + alpha
        d_sun = (
            -xs * math.sin(psi_s)
            + ys * math.cos(psi_s)
            - zeta * math.sin(alpha)
            - eta * math.cos(alpha)
            + us
            + u_n
        )
        ring_translation = (
            xr * math.sin(psi_r) - yr * math.cos(psi_r) - zeta * math.sin(alpha) + eta * math.cos(alpha)
        )
        rows = {m.name: gs.mesh_row(m) @ q for m in gs.meshes}
        assert rows[f"stage_sun_planet_{i + 1}"] == pytest.approx(d_sun, rel=1e-12)
        ring_row = gs.mesh_row(next(m for m in gs.meshes if m.name == f"stage_planet_ring_{i + 1}"))
        q_t = q.copy()
        for body in gs.bodies:
            q_t[gs.dof(body.name, "u")] = 0.0
        assert abs(ring_row @ q_t) == pytest.approx(abs(ring_translation), rel=1e-12)


def test_mesh_rows_vanish_for_rigid_motions():
    """A common translation, and rolling without slip (equal base-circle displacements), leave every
    mesh undeformed."""
    for gs in (lin_parker_1999(4), paper_gearset(0.0)):
        g = gs.mesh_rows()
        for coord in ("x", "y"):
            q = np.zeros(gs.n_dof)
            q[[gs.dof(b.name, coord) for b in gs.bodies]] = 1.0
            np.testing.assert_allclose(g @ q, 0.0, atol=1e-12)
        for m, row in zip(gs.meshes, g, strict=True):
            q = np.zeros(gs.n_dof)
            a, b = gs.body(m.body_a), gs.body(m.body_b)
            ra = (m.radius_a_m or a.radius_m) / a.radius_m
            rb = (m.radius_b_m or b.radius_m) / b.radius_m
            # rolling: base-circle speeds equal, opposite senses (external) or same sense (internal)
            q[gs.dof(a.name, "u")] = 1.0 / ra
            q[gs.dof(b.name, "u")] = (-1.0 if m.kind == "external" else 1.0) / rb
            assert row @ q == pytest.approx(0.0, abs=1e-12), m.name


def test_paper_static_load_sharing_and_torque_balance():
    gs = paper_gearset(0.0)
    load = 600.0
    forces = dict(zip((m.name for m in gs.meshes), gs.static_mesh_forces(load_nm=load), strict=True))
    assert all(f > 0 for f in forces.values())  # every loaded flank in contact
    r_s2 = gs.body("sun2").radius_m
    r_s1 = gs.body("sun1").radius_m
    sun2 = sum(forces[f"stage2_sun_planet_{i}"] for i in (1, 2, 3)) * r_s2
    assert sun2 == pytest.approx(load + gs.drag_torque_nm, rel=1e-9)
    # power balance: T_s1 ω_s1 = T_s2 |ω_s2| with ω_s2/ω_s1 = -0.32 (ring held)
    sun1 = sum(forces[f"stage1_sun_planet_{i}"] for i in (1, 2, 3)) * r_s1
    assert sun1 == pytest.approx((load + gs.drag_torque_nm) * 0.32, rel=1e-6)
    # pin errors: planet 1 of each stage is off its nominal share (unequal load sharing), within 30 %
    s2 = np.array([forces[f"stage2_sun_planet_{i}"] for i in (1, 2, 3)])
    assert s2.max() / s2.min() > 1.01 and s2.max() / s2.mean() < 1.3


def test_paper_gearset_frequencies_and_overrides():
    gs = paper_gearset(0.0)
    assert gs.frequency_markers["f1"] * 700 / 60 == pytest.approx(168.0)
    assert gs.frequency_markers["f2"] * 700 / 60 == pytest.approx(182.0)
    assert gs.frequency_markers["fs2"] * 700 / 60 == pytest.approx(18.2)
    soft = paper_gearset(0.0, bearing_stiffness_n_per_m=5e7, mesh_damping_s=1e-6)
    assert soft.supports[0].stiffness_n_per_m == 5e7
    assert soft.meshes[0].damping_coefficient_s == 1e-6
    cracked = paper_gearset(0.5)
    assert cracked.meshes[6].period_cycles == 30  # sun-2 table carries the crack
    assert cracked.meshes[6].mean_stiffness_n_per_m < gs.meshes[6].mean_stiffness_n_per_m
    with pytest.raises(TypeError, match="unknown"):
        paper_gearset(0.0, no_such_parameter=1)


def test_crack_on_body_without_teeth_is_rejected():
    with pytest.raises(ValueError, match="no teeth"):
        paper_gearset(0.3, cracked_body="carrier")
    with pytest.raises(ValueError, match="cracked_body"):
        paper_gearset(0.3, cracked_body="ring")


def test_too_deep_crack_names_the_largest_level_that_builds():
    """The crack level whose crack reaches the opposite flank is refused with the largest level the
    design takes (to 0.001), and that level builds while one 0.002 above it does not."""
    import re

    from gearml.physics.presets import check_crack_level

    with pytest.raises(ValueError) as err:
        check_crack_level(0.9)
    message = str(err.value)
    assert message.startswith("crack_level 0.9 is a crack 8.48 mm deep, which leaves no material")
    largest = float(re.search(r"takes crack levels up to ([0-9.]+)", message).group(1))
    assert 0.7 < largest < 0.9  # the paper's levels go to 0.7
    check_crack_level(largest)
    with pytest.raises(ValueError, match="leaves no material"):
        check_crack_level(largest + 0.002)


@pytest.mark.parametrize(
    "field,value", [("mass_kg", 0.0), ("mass_kg", -1.0), ("inertia_over_r2_kg", 0.0), ("radius_m", -0.01)]
)
def test_non_positive_body_values_are_rejected(field, value):
    kw = dict(name="sun", kind="sun", mass_kg=1.0, inertia_over_r2_kg=1.0, radius_m=0.03)
    kw[field] = value
    with pytest.raises(ValueError, match=field):
        Body(**kw)


def test_bad_stiffness_and_topology_are_rejected():
    with pytest.raises(ValueError, match="stiffness"):
        Mesh("m", "sun", "p", "external", 0.35, 0.0)
    with pytest.raises(ValueError, match="stiffness"):
        Mesh("m", "sun", "p", "external", 0.35, -5e8)
    with pytest.raises(ValueError, match="stiffness_n_per_m"):
        Support("sun", "radial", -1.0)
    bodies = (
        Body("sun", "sun", 1, 1, 0.03),
        Body("carrier", "carrier", 1, 1, 0.05),
        Body("p", "planet", 1, 1, 0.02, orbit_radius_m=0.05),
    )
    with pytest.raises(ValueError, match="no teeth"):
        GearSet("bad", bodies, (Mesh("m", "carrier", "p", "external", 0.35, 1e8),), ())
    with pytest.raises(ValueError, match="not a body"):
        GearSet("bad", bodies, (Mesh("m", "sun", "q", "external", 0.35, 1e8),), ())


def test_toml_errors_name_the_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(
        'name = "x"\n[[bodies]]\nname = "sun"\nkind = "sun"\nmass_kg = 1.0\nmass_kgs = 2\n'
        "inertia_over_r2_kg = 1.0\nradius_m = 0.03\n"
    )
    with pytest.raises(ValueError, match="mass_kgs"):
        load_gearset(path)
    with pytest.raises(ValueError, match="does not exist"):
        load_gearset(tmp_path / "missing.toml")
    example = (REPO_ROOT / "experiments/gearsets/lin_parker_1999_3p.toml").read_text()
    body = next(line for line in example.splitlines() if line.startswith("body_b"))
    (tmp_path / "typo.toml").write_text(example.replace(body, 'body_b = "nowhere"', 1))
    with pytest.raises(ValueError, match=r"typo.toml: mesh '.*': body_b='nowhere' is not a body of"):
        load_gearset(tmp_path / "typo.toml")  # a topology error names the file too
    with pytest.raises(ValueError, match="mass_kg"):
        gearset_from_dict(
            {
                "name": "x",
                "bodies": [
                    {"name": "s", "kind": "sun", "mass_kg": -1, "inertia_over_r2_kg": 1, "radius_m": 0.03}
                ],
            }
        )


def test_toml_example_matches_preset_matrices():
    from_file = load_gearset(REPO_ROOT / "experiments/gearsets/lin_parker_1999_3p.toml")
    preset = lin_parker_1999(3)
    np.testing.assert_allclose(from_file.mass_vector(), preset.mass_vector())
    np.testing.assert_allclose(from_file.stiffness_matrix(), preset.stiffness_matrix(), rtol=1e-9, atol=1e-3)
