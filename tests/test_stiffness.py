"""Potential-energy mesh stiffness against closed forms, the paper's published values and the golden file.

Closed forms: Hertz k_h = pi E L / (4 (1 - nu^2)); Tian's (2004) alpha-integrals of the bending,
shear and axial energies of an involute tooth clamped on its base circle; the root-to-base-circle
segment's polynomial integrals (written with every r_b factor explicit). Published: the paper's
healthy and cracked mean sun2-planet stiffness (acceptance: 2 % healthy, 6 % cracked, decreasing).
Regression: tests/golden/stiffness.json (``python tests/golden/regenerate.py --only stiffness``).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import quad

from gearml.physics.geometry import GearPair, SpurGear
from gearml.physics.paper_design import PAPER_CRACK_LEVELS, paper_design, paper_mesh_tables
from gearml.physics.stiffness import (
    MeshStiffnessTable,
    StiffnessOptions,
    ToothCrack,
    hertz_stiffness,
    mesh_stiffness,
    mesh_stiffness_table,
    pair_stiffness,
    tooth_compliance,
)
from tests.golden import regenerate as golden

GEAR = SpurGear(30, 3e-3, 0.02)
# quadrature of fixed nodes and tolerances: the same bits run to run; 1e-9 leaves room for another
# libm/BLAS, and is far below any change of the model (the crack levels differ by >= 0.8 %)
GOLDEN_RTOL = 1e-9


@pytest.fixture(scope="module")
def design():
    return paper_design()


def _tian(gear: SpurGear, a1: float) -> tuple[float, float, float]:
    """Tian's closed-form alpha-integrals (base-circle clamp) for force angle a1."""
    e, nu, width = gear.material.youngs_modulus_pa, gear.material.poisson_ratio, gear.face_width_m
    a2 = gear.half_tooth_angle_base_rad

    def den(a):
        return math.sin(a) + (a2 - a) * math.cos(a)

    fb = lambda a: (  # noqa: E731
        3
        * (1 + math.cos(a1) * ((a2 - a) * math.sin(a) - math.cos(a))) ** 2
        * (a2 - a)
        * math.cos(a)
        / (2 * e * width * den(a) ** 3)
    )
    fs = lambda a: 1.2 * (1 + nu) * (a2 - a) * math.cos(a) * math.cos(a1) ** 2 / (e * width * den(a))  # noqa: E731
    fa = lambda a: (a2 - a) * math.cos(a) * math.sin(a1) ** 2 / (2 * e * width * den(a))  # noqa: E731
    return tuple(quad(f, -a1, a2, epsabs=0.0, epsrel=1e-13, limit=200)[0] for f in (fb, fs, fa))


@pytest.mark.parametrize("pressure_deg", [21.0, 25.0, 30.0])
def test_centre_line_integrals_match_tian_closed_form(pressure_deg):
    rb = GEAR.base_radius_m
    l = rb * math.tan(math.radians(pressure_deg))
    a1 = l / rb - GEAR.half_tooth_angle_base_rad
    c = tooth_compliance(GEAR, l, options=StiffnessOptions(improved=False))
    for got, ref in zip((c.bending_m_per_n, c.shear_m_per_n, c.axial_m_per_n), _tian(GEAR, a1), strict=True):
        assert abs(got[0] / ref - 1) < 1e-6


def test_root_segment_matches_closed_form():
    """improved - original = the straight root-to-base segment (constant half thickness r_b sin a2)."""
    g = GEAR
    e, gm, width = g.material.youngs_modulus_pa, g.material.shear_modulus_pa, g.face_width_m
    rb, a2, rf = g.base_radius_m, g.half_tooth_angle_base_rad, g.root_radius_m
    l = rb * math.tan(math.radians(26.0))
    a1 = l / rb - a2
    # contact point relative to the base section, in units of r_b (Tian's expressions)
    d = rb * ((a1 + a2) * math.sin(a1) + math.cos(a1) - math.cos(a2))
    h = rb * ((a1 + a2) * math.cos(a1) - math.sin(a1))
    hb = rb * math.sin(a2)
    d1 = rb * math.cos(a2) - math.sqrt(rf**2 - hb**2)
    arm = d * math.cos(a1) - h * math.sin(a1)
    inertia, area = 2 * hb**3 * width / 3, 2 * hb * width
    bend = d1 * (arm**2 + arm * math.cos(a1) * d1 + math.cos(a1) ** 2 * d1**2 / 3) / (e * inertia)
    shear = 1.2 * math.cos(a1) ** 2 * d1 / (gm * area)
    axial = math.sin(a1) ** 2 * d1 / (e * area)
    new = tooth_compliance(g, l, options=StiffnessOptions(improved=True))
    old = tooth_compliance(g, l, options=StiffnessOptions(improved=False))
    for got, ref in (
        (new.bending_m_per_n - old.bending_m_per_n, bend),
        (new.shear_m_per_n - old.shear_m_per_n, shear),
        (new.axial_m_per_n - old.axial_m_per_n, axial),
    ):
        assert abs(got[0] / ref - 1) < 1e-6


def test_hertz_stiffness_exact():
    e, nu, width = GEAR.material.youngs_modulus_pa, GEAR.material.poisson_ratio, GEAR.face_width_m
    assert hertz_stiffness(GEAR, GEAR) == pytest.approx(math.pi * e * width / (4 * (1 - nu**2)), rel=1e-14)


def test_ring_tooth_tends_to_rack_tooth():
    """Very large internal and external gears both tend to the rack tooth (pitch-point compliance)."""
    m = 1e-3
    z = 4000
    ext = SpurGear(z, m, 0.01)
    ring = SpurGear(z, m, 0.01, internal=True)
    c_ext = tooth_compliance(ext, ext.base_radius_m * math.tan(ext.pressure_angle_rad)).total_m_per_n[0]
    c_int = tooth_compliance(ring, ring.base_radius_m * math.tan(ring.pressure_angle_rad)).total_m_per_n[0]
    assert abs(c_int / c_ext - 1) < 0.01
    # and a 78-tooth ring tooth is stiffer than a 30-tooth external one (it thickens towards its root)
    assert (
        tooth_compliance(SpurGear(78, m, 0.01, internal=True), 36.0e-3).total_m_per_n[0]
        < tooth_compliance(SpurGear(30, m, 0.01), 5.0e-3).total_m_per_n[0]
    )


def _flank_contacts(pair: GearPair, rotation_rad: np.ndarray) -> np.ndarray:
    """Contact distance from T1 (m) of every tooth of gear1 turned by ``rotation_rad`` (NaN: no contact).

    Pure geometry, no mesh phase: gear1's centre at the origin, the line of action tangent to
    its base circle at T1 = (r_b, 0) and running along -y, so its point at distance l has radius
    sqrt(r_b² + l²) and polar angle -atan(l / r_b). Tooth i's centre line is at polar angle
    2 pi i / Z - rotation (the driver turns clockwise), its loaded flank at radius r at that
    angle minus the half tooth angle (``SpurGear.half_tooth_angle_rad``). The flank cuts the line
    where both polar angles agree (found by bisection); the tooth is in contact when that point
    lies on the active path between the tip circles (``contact_limits_m``). Shape (n, Z).
    """
    g = pair.gear1
    rb = g.base_radius_m
    l_tip = math.sqrt(g.tip_radius_m**2 - rb**2)
    centre = 2 * math.pi * np.arange(g.teeth)[None, :] / g.teeth - np.asarray(rotation_rad)[:, None]
    centre = np.mod(centre + math.pi, 2 * math.pi) - math.pi  # teeth near T1 in (-pi, pi]

    def mismatch(l):  # flank polar angle - line polar angle at distance l; increasing in l
        return centre - g.half_tooth_angle_rad(np.hypot(rb, l)) + np.arctan(l / rb)

    lo, hi = np.zeros_like(centre), np.full_like(centre, l_tip)
    crosses = (mismatch(lo) <= 0) & (mismatch(hi) >= 0)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        below = mismatch(mid) < 0
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    l = 0.5 * (lo + hi)
    start, end = pair.contact_limits_m
    return np.where(crosses & (l >= start) & (l < end), l, np.nan)


def _stiffness_from_geometry(pair, rotation_rad, crack=None, cracked_tooth=0):
    """Mesh stiffness (N/m) vs gear1's rotation: ``pair_stiffness`` summed over the teeth in contact."""
    l = _flank_contacts(pair, rotation_rad)
    total = np.zeros(len(l))
    for i in range(l.shape[1]):
        on = np.isfinite(l[:, i])
        if on.any():
            c = crack if i == cracked_tooth else None
            total[on] += pair_stiffness(pair, l[on, i], crack1=c)
    return total, l


def test_healthy_stiffness_from_tooth_geometry_repeats_every_tooth_and_matches_mesh_stiffness(design):
    pair = design.pairs["sun2_planet"]
    g = pair.gear1
    pitch_angle = 2 * math.pi / g.teeth
    assert g.base_radius_m * pitch_angle == pytest.approx(pair.base_pitch_m, rel=1e-14)  # one base pitch
    rotation = np.linspace(0.0, 3 * pitch_angle, 601, endpoint=False) + 1.234e-3
    k, l = _stiffness_from_geometry(pair, rotation)
    k_next, _ = _stiffness_from_geometry(pair, rotation + pitch_angle)
    k_far, _ = _stiffness_from_geometry(pair, rotation + 11 * pitch_angle)
    np.testing.assert_allclose(k_next, k, rtol=1e-10)
    np.testing.assert_allclose(k_far, k, rtol=1e-10)
    # ... and not with a shorter period: single/double contact alternate within the pitch
    k_half, _ = _stiffness_from_geometry(pair, rotation + 0.5 * pitch_angle)
    assert np.max(np.abs(k_half / k - 1)) > 0.2
    # contact counts: two pairs for a fraction eps - 1 of the pitch, one otherwise
    n_contacts = np.isfinite(l).sum(axis=1)
    assert set(n_contacts) == {1, 2}
    eps = pair.contact_ratio
    assert np.mean(n_contacts == 2) == pytest.approx(eps - 1.0, abs=0.01)
    assert k[n_contacts == 2].min() > 1.3 * k[n_contacts == 1].max()
    # the same curve from mesh_stiffness: tooth 0's contact point gives the phase
    start, _ = pair.contact_limits_m
    a2 = g.half_tooth_angle_base_rad
    phase = (g.base_radius_m * (a2 + rotation) - start) / pair.base_pitch_m
    np.testing.assert_allclose(mesh_stiffness(pair, phase), k, rtol=1e-9)


def test_cracked_stiffness_from_tooth_geometry_differs_only_while_the_cracked_tooth_meshes(design):
    pair = design.pairs["sun2_planet"]
    g = pair.gear1
    crack = design.crack(0.4)
    rotation = np.linspace(0.0, 2 * math.pi, 30 * 40, endpoint=False) + 0.7e-3  # one turn of the sun
    healthy, _ = _stiffness_from_geometry(pair, rotation)
    cracked, l = _stiffness_from_geometry(pair, rotation, crack, cracked_tooth=0)
    meshing = np.isfinite(l[:, 0])
    assert 0 < meshing.sum() < 0.06 * len(rotation)  # eps / Z of the turn
    np.testing.assert_array_equal(cracked[~meshing], healthy[~meshing])
    assert np.all(cracked[meshing] < healthy[meshing] * (1 - 1e-3))
    # mesh_stiffness: phase 0 is the cracked tooth's first contact, period Z cycles
    start, _ = pair.contact_limits_m
    phase = (g.base_radius_m * (g.half_tooth_angle_base_rad + rotation) - start) / pair.base_pitch_m
    phase = np.mod(phase, g.teeth)
    np.testing.assert_allclose(mesh_stiffness(pair, phase, crack), cracked, rtol=1e-9)
    np.testing.assert_array_equal(meshing, phase < pair.contact_ratio)


def test_crack_changes_only_the_cracked_tooth_engagements(design):
    healthy = paper_mesh_tables(0.0, 64)["sun2_planet"]
    cracked = paper_mesh_tables(0.3, 64)["sun2_planet"]
    assert cracked.period_cycles == 30 and healthy.period_cycles == 1
    eps = design.pairs["sun2_planet"].contact_ratio
    phase = cracked.phase_cycles
    outside = phase >= eps
    np.testing.assert_allclose(cracked.stiffness_n_per_m[outside], healthy.at(phase[outside]), rtol=1e-12)
    inside = (phase > 0) & (phase < eps)  # contact interval ends are a matter of convention
    assert np.all(cracked.stiffness_n_per_m[inside] < healthy.at(phase[inside]))
    # the other meshes are untouched
    for name in ("sun1_planet", "planet_ring1", "planet_planet", "planet_ring2"):
        assert paper_mesh_tables(0.3, 64)[name] is paper_mesh_tables(0.0, 64)[name]


def test_crack_monotone_and_continuous_across_centre_line(design):
    pair = design.pairs["sun2_planet"]
    phase = np.linspace(0.0, pair.contact_ratio, 200, endpoint=False)
    previous = mesh_stiffness(pair, phase)
    for level in np.linspace(0.05, 0.8, 16):
        k = mesh_stiffness(pair, phase, design.crack(level))
        assert np.all(k <= previous * (1 + 1e-12))
        previous = k
    sun2 = design.gears["sun2"]
    q_c = sun2.base_radius_m * math.sin(sun2.half_tooth_angle_base_rad) / math.sin(design.crack_angle_rad)
    below = mesh_stiffness(pair, phase, ToothCrack(q_c * (1 - 1e-6)))
    above = mesh_stiffness(pair, phase, ToothCrack(q_c * (1 + 1e-6)))
    np.testing.assert_allclose(below, above, rtol=1e-3)


def test_paper_stiffness_within_2_percent_healthy_6_percent_cracked_and_decreasing(design):
    table = design.comparison(PAPER_CRACK_LEVELS)
    model, paper = table["mean_stiffness"].to_numpy(), table["paper"].to_numpy()
    errors = model / paper - 1
    assert abs(errors[0]) < 0.02, f"healthy: {model[0]:.4e} N/m vs the paper's {paper[0]:.4e}"
    assert np.all(np.abs(errors[1:]) < 0.06), f"relative errors {np.round(100 * errors, 2)} %"
    assert np.all(np.diff(model) < 0)  # a longer crack always softens the mesh
    np.testing.assert_allclose(table["relative_error"], errors, rtol=1e-12)


def test_paper_table_matches_the_golden_file(design):
    expected = golden.load("stiffness")["rows"]
    actual = golden.stiffness_golden()["rows"]
    levels = [r["crack_level"] for r in expected]
    assert [r["crack_level"] for r in actual] == levels, golden.mismatch(
        "stiffness", "crack levels", f"{[r['crack_level'] for r in actual]} vs golden {levels}"
    )
    labels = [f"{100 * c:.0f} %" for c in levels]
    for column, rtol in (("mean_stiffness_n_per_m", GOLDEN_RTOL), ("paper_n_per_m", 0.0)):
        golden.assert_close(
            "stiffness",
            column,
            [r[column] for r in actual],
            [r[column] for r in expected],
            labels,
            rtol=rtol,
        )


def test_driver_reverses_the_contact_path(design):
    pair = design.pairs["sun2_planet"]
    eps = pair.contact_ratio
    phase = np.linspace(0.01, 0.99, 57)
    crack = design.crack(0.4)
    np.testing.assert_allclose(
        mesh_stiffness(pair, phase, crack, driver=2), mesh_stiffness(pair, eps - phase, crack), rtol=1e-12
    )
    window = (np.arange(2000) + 0.5) * eps / 2000  # the cracked tooth's mesh duration
    assert np.mean(mesh_stiffness(pair, window, crack, driver=2)) == pytest.approx(
        np.mean(mesh_stiffness(pair, window, crack)), rel=1e-9
    )
    t2 = mesh_stiffness_table(pair, 64, crack, driver=2)
    # stage 2 runs ring -> planets -> sun 2: the paper preset tables use gear2 as the driver there
    assert paper_mesh_tables(0.4, 64)["sun2_planet"].at(0.3) == pytest.approx(t2.at(0.3), rel=1e-12)


def test_table_interpolation_and_means():
    pair = GearPair(SpurGear(25, 2e-3, 0.02), SpurGear(40, 2e-3, 0.02))
    table = mesh_stiffness_table(pair, 256)
    x = np.array([0.1, 0.37, 0.8])
    # phase -> gear1 rotation (tooth 0 enters contact at phase 0); the geometric curve is periodic
    # by the tooth spacing, so the table must agree with it cycles away from its one tabulated period
    g = pair.gear1
    start, _ = pair.contact_limits_m
    for cycles in (0.0, 3.0, 17.0):
        phase = x + cycles
        rotation = (start + phase * pair.base_pitch_m) / g.base_radius_m - g.half_tooth_angle_base_rad
        k_geom, _ = _stiffness_from_geometry(pair, rotation)
        np.testing.assert_allclose(table.at(phase), k_geom, rtol=2e-2)
    np.testing.assert_allclose(table.at(x), mesh_stiffness(pair, x), rtol=2e-2)
    assert table.mean_n_per_m == pytest.approx(
        np.mean(mesh_stiffness(pair, (np.arange(4096) + 0.5) / 4096)), rel=5e-3
    )
    assert table.to_dataframe().shape == (256, 2)
    with pytest.raises(ValueError, match="equal length"):
        MeshStiffnessTable(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="points_per_cycle"):
        mesh_stiffness_table(pair, 2)


def test_foundation_term_softens_the_mesh():
    pair = GearPair(SpurGear(30, 3e-3, 0.02), SpurGear(40, 3e-3, 0.02))
    phase = np.linspace(0, 1, 50, endpoint=False)
    base = mesh_stiffness(pair, phase)
    soft = mesh_stiffness(pair, phase, options=StiffnessOptions(include_foundation=True, bore_radius_m=0.02))
    ratio = soft / base
    # the foundation roughly doubles the tooth compliance (physics.md: 42 mm -> over 100 mm face width)
    assert np.all(ratio > 0.3) and np.all(ratio < 0.5)
    with pytest.raises(ValueError, match="bore_radius_m"):
        StiffnessOptions(include_foundation=True)


def test_bad_crack_input(design):
    for bad in (-0.1, 1.5):
        with pytest.raises(ValueError, match="crack_level"):
            design.crack(bad)
    with pytest.raises(ValueError, match="depth_m"):
        ToothCrack(-1e-3)
    with pytest.raises(ValueError, match="angle_rad"):
        ToothCrack(1e-3, angle_rad=math.radians(95))
    with pytest.raises(ValueError, match="depth_m"):  # a crack through the tooth leaves nothing
        design.cracked_tooth_mean_stiffness(1.0)
    with pytest.raises(ValueError, match="section_rule"):
        ToothCrack(1e-3, section_rule="made_up")
    pair = design.pairs["sun2_planet"]
    with pytest.raises(ValueError, match="tip_line"):  # case 1 rule past the centre line
        mesh_stiffness(pair, [0.5], ToothCrack(6e-3, section_rule="tip_line"))


def test_cli_json_and_figure(design, tmp_path, capsys):
    from gearml.cli import main

    assert main(["stiffness", "--json", "--out", str(tmp_path), "--points-per-cycle", "32"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert set(rows[0]) == {"crack_level", "mean_stiffness", "paper"}
    # the command prints the library's table, every number as it is (JSON keeps the float's bits)
    table = design.comparison(PAPER_CRACK_LEVELS)
    assert rows == table[["crack_level", "mean_stiffness", "paper"]].to_dict("records")
    assert (tmp_path / "stiffness_vs_sun_angle.png").stat().st_size > 10_000


def test_cli_damage_on_a_machine_file(tmp_path, capsys):
    """``gearml stiffness MACHINE --damage SPEC``: the meshes the damage changes, their means over the
    damaged tooth's mesh duration (a missing 80-tooth gear tooth: the neighbours alone, -54 %) and the
    curves' figure."""
    from gearml.cli import main
    from tests.conftest import REPO_ROOT

    phm = str(REPO_ROOT / "experiments" / "machines" / "phm09_spur.toml")
    assert main(["stiffness", phm, "--damage", "output_80t:missing", "--json", "--out", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    rows = json.loads(captured.out)
    assert [r["mesh"] for r in rows] == ["stage2"] and rows[0]["change"] == pytest.approx(-0.54, abs=0.01)
    assert (tmp_path / "damaged_mesh_stiffness.png").stat().st_size > 10_000
    assert main(["stiffness", phm]) == 1
    assert "goes with --damage" in capsys.readouterr().err
