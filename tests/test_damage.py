"""Tooth damage on any gear (crack, chipped tip, missing tooth): the damaged mesh stiffness against the
published values of a cracked spur pair and against closed forms of the contact geometry.

Published values: the paper's Fig. 2 / Sect. 2 sequence of the mean sun2-planet stiffness over the cracked
tooth's mesh duration, 1.783e9 N/m healthy and 1.672, 1.564, 1.463, 1.351, 1.234, 1.119, 0.9889e9 N/m at
crack levels 10-70 % (../shared/reference/physics.md section 1), and the ratios to healthy that the
standard effective-section crack model (Tian 2004; Liang et al. 2014) gives for it, about 0.966, 0.918,
0.862, 0.798, 0.728, 0.651, 0.569 (physics.md section 3).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gearml.errors import InputError
from gearml.physics.damage import (
    Damage,
    check_damage,
    damaged_mesh_stiffness,
    full_crack_length_m,
    parse_damage,
    tooth_damage,
)
from gearml.physics.geometry import GearPair, SpurGear
from gearml.physics.paper_design import PAPER_CRACK_LEVELS, PAPER_MEAN_STIFFNESS_N_PER_M, paper_design
from gearml.physics.presets import paper_machine
from gearml.physics.stiffness import (
    ToothDamage,
    cracked_tooth_mean_stiffness,
    mesh_stiffness,
    mesh_stiffness_table,
    pair_stiffness,
)
from gearml.physics.stiffness_fit import build_lookup

STANDARD_MODEL_RATIOS = (0.966, 0.918, 0.862, 0.798, 0.728, 0.651, 0.569)
"""physics.md section 3: the standard effective-section model's mean stiffness over healthy, 10-70 %."""


@pytest.fixture(scope="module")
def paper():
    return paper_machine()


def test_crack_on_the_named_gear_reproduces_the_published_sequence(paper):
    """``stage2_sun:crack=c`` on the paper's machine file is the paper's crack: the mean over the cracked
    tooth's mesh duration within 2 % of the published healthy value and 6 % of every cracked one (the
    effective-section model is 3-5 % stiffer in the middle of the range: docs/physics.md section 3), and
    within 2 % of the standard model's ratios; monotone in the level."""
    pair = paper_design().pairs["sun2_planet"]
    means = []
    for level in PAPER_CRACK_LEVELS:
        damage = tooth_damage(paper, Damage("stage2_sun", "crack", level))
        assert (damage is None) == (level == 0.0)
        means.append(cracked_tooth_mean_stiffness(pair, damage))
    published = np.array([PAPER_MEAN_STIFFNESS_N_PER_M[c] for c in PAPER_CRACK_LEVELS])
    rel = np.array(means) / published - 1.0
    assert abs(rel[0]) < 0.02 and np.all(np.abs(rel[1:]) < 0.06)
    np.testing.assert_allclose(np.array(means[1:]) / means[0], STANDARD_MODEL_RATIOS, rtol=0.02)
    assert np.all(np.diff(means) < 0)
    # the level is a fraction of the paper's 9.42 mm (the file's full_crack_length_m)
    assert full_crack_length_m(paper, "stage2_sun") == 9.42e-3
    # the paper's own table (gearml stiffness, the golden file) is the same computation
    assert means == pytest.approx(list(paper_design().comparison().mean_stiffness), rel=1e-12)


def test_default_full_crack_length_is_the_path_across_the_root_section(paper):
    """2 h_c / sin ν: for the 30-tooth sun 2 r_b sin(α2) / sin 45° = 9.38 mm, the value the paper's
    9.42 mm was matched to; the planet of stage 1 gets its own."""
    sun2 = paper.gear("stage2_sun").spur_gear()
    through = 2 * sun2.base_radius_m * math.sin(sun2.half_tooth_angle_base_rad) / math.sin(math.radians(45))
    assert through == pytest.approx(9.38e-3, abs=0.01e-3)
    planet = paper.gear("stage1_planet").spur_gear()
    expected = (
        2 * planet.base_radius_m * math.sin(planet.half_tooth_angle_base_rad) / math.sin(math.radians(45))
    )
    assert full_crack_length_m(paper, "stage1_planet") == pytest.approx(expected, rel=1e-12)


def test_damage_on_gear2_is_the_mirror_of_damage_on_gear1():
    """An identical pair (19 teeth, module 3.2 mm, 16 mm wide: Wu, Zuo & Parey 2008's pair): a crack,
    chip or missing tooth on gear 2 gives the curve of the same damage on gear 1 run backwards,
    k₂(φ) = k₁(ε − φ) (the contact runs from gear 1's root to its tip, i.e. from gear 2's tip)."""
    g = SpurGear(19, 3.2e-3, 0.016)
    pair = GearPair(g, g)
    eps = pair.contact_ratio
    phase = np.linspace(0.01, eps - 0.01, 301)
    from gearml.physics.stiffness import ToothCrack

    for damage in (ToothDamage("crack", ToothCrack(2e-3)), ToothDamage("chip", tip_loss_m=1.6e-3),
                   ToothDamage("missing")):  # fmt: skip
        k1 = mesh_stiffness(pair, eps - phase, damage, cracked_gear=1)
        k2 = mesh_stiffness(pair, phase, damage, cracked_gear=2)
        np.testing.assert_allclose(k2, k1, rtol=1e-12, err_msg=damage.kind)


def test_chip_removes_the_pair_where_the_contact_lies_on_the_lost_tip():
    """A chip of depth h on gear 1's tip: the damaged pair carries no load once gear 1's contact radius
    passes r_a − h, i.e. from l₁ = √((r_a − h)² − r_b²) along the line of action (closed form) to the end
    of its contact; elsewhere the curve is the healthy one. The stiffness fit cuts its segments at the
    chip's edge and follows the table there."""
    g1, g2 = SpurGear(24, 3e-3, 0.02), SpurGear(40, 3e-3, 0.02)
    pair = GearPair(g1, g2)
    eps, (start, _) = pair.contact_ratio, pair.contact_limits_m
    h = 0.5 * g1.module_m
    chip = ToothDamage("chip", tip_loss_m=h)
    s_lost = (math.sqrt((g1.tip_radius_m - h) ** 2 - g1.base_radius_m**2) - start) / pair.base_pitch_m
    assert 1.0 < s_lost < eps  # the lost tip lies in the double-contact zone of the next cycle
    phase = np.linspace(0.0, 3.0, 3001)[:-1]
    healthy = mesh_stiffness(pair, phase)
    damaged = mesh_stiffness(pair, phase, chip, cracked_gear=1)
    lost = (phase >= s_lost) & (phase < eps)
    own = pair_stiffness(pair, start + phase[lost] * pair.base_pitch_m)
    np.testing.assert_allclose(damaged[lost], healthy[lost] - own, rtol=1e-12)
    np.testing.assert_array_equal(damaged[~lost], healthy[~lost])
    table = mesh_stiffness_table(pair, 400, chip, 1)
    assert table.breakpoints_cycles == pytest.approx((s_lost,), rel=1e-12)
    lookup = build_lookup(table)
    away = np.abs(((phase - s_lost + 0.5) % 1.0) - 0.5) > 0.05  # away from the chip's and the contact edges
    away &= np.abs(((phase + 0.5) % 1.0) - 0.5) > 0.05
    away &= np.abs(((phase - (eps - 1) + 0.5) % 1.0) - 0.5) > 0.05
    rel = np.abs(lookup.at(phase) - table.at(phase)) / table.mean_n_per_m
    assert np.median(rel[away]) < 1e-4 and rel[away].max() < 5e-3


def test_missing_tooth_leaves_the_neighbours_alone():
    """A missing tooth on a pair of contact ratio 1 < ε < 2: during its mesh duration only the
    neighbouring pairs carry the load: one pair in the double-contact zones, none in the single-contact
    zone (0 N/m: the mesh loses contact until the next tooth arrives)."""
    g1, g2 = SpurGear(32, 2e-3, 0.02), SpurGear(96, 2e-3, 0.02)
    pair = GearPair(g1, g2)
    eps = pair.contact_ratio
    assert 1.0 < eps < 2.0
    phase = np.linspace(0.0, 2.0, 2001)[:-1]
    healthy = mesh_stiffness(pair, phase)
    missing = mesh_stiffness(pair, phase, ToothDamage("missing"), cracked_gear=2)
    single = (phase >= eps - 1.0) & (phase < 1.0)
    assert np.all(missing[single] == 0.0) and np.all(healthy[single] > 0)
    start = pair.contact_limits_m[0]
    in_own = phase < eps
    own = pair_stiffness(pair, start + phase[in_own] * pair.base_pitch_m)
    np.testing.assert_allclose(missing[in_own], healthy[in_own] - own, rtol=1e-12, atol=1e-3)
    np.testing.assert_array_equal(missing[phase >= eps], healthy[phase >= eps])


def test_crack_on_a_ring_tooth_weakens_it_monotonically(paper):
    """A root crack on an internal (ring) tooth runs from the outer root circle towards the tip; the
    mesh stiffness over the cracked tooth's mesh duration falls with the crack level, continuously from
    the healthy value, and less than the same level on the (thinner-rooted) external sun."""
    ring = [damaged_mesh_stiffness(paper, Damage("stage1_ring", "crack", c)) for c in (0.1, 0.3, 0.5)]
    change = [r.summary().change[0] for r in ring]
    assert 0 > change[0] > change[1] > change[2] > -0.5
    small = damaged_mesh_stiffness(paper, Damage("stage1_ring", "crack", 1e-4)).summary().change[0]
    assert -1e-3 < small < 0
    sun = damaged_mesh_stiffness(paper, Damage("stage1_sun", "crack", 0.3)).summary().change[0]
    assert sun < change[1]


def test_damaged_mesh_stiffness_result_object(paper, tmp_path):
    """One entry per distinct damaged table (a cracked sun meets all its planets with one table), the
    summary's numbers from the tables, a long data frame and a figure."""
    result = damaged_mesh_stiffness(paper, parse_damage("stage2_sun:crack=0.3"))
    assert [m.name for m in result.meshes] == ["stage2_sun_planet_1"] and result.meshes[0].teeth == 30
    summary = result.summary()
    assert summary.change[0] == pytest.approx(-0.14, abs=0.01)
    frame = result.to_dataframe()
    assert len(frame) == 30 * 200 and set(frame.columns) == {"mesh", "phase_cycles", "healthy_n_per_m",
                                                             "damaged_n_per_m"}  # fmt: skip
    fig = result.plot()
    fig.savefig(tmp_path / "damage.png")
    assert (tmp_path / "damage.png").stat().st_size > 10_000
    planet = damaged_mesh_stiffness(paper, parse_damage("stage1_planet_2:chip=0.4"))
    assert [m.name for m in planet.meshes] == ["stage1_sun_planet_2", "stage1_planet_ring_2"]
    crack = damaged_mesh_stiffness(paper, parse_damage("stage1_planet_2:crack=0.4"))
    assert [m.name for m in crack.meshes] == ["stage1_sun_planet_2"]  # the flank the sun mesh loads


def test_damage_specs_parse_and_bad_ones_name_the_problem(paper):
    assert parse_damage("stage2_sun:crack=0.3") == (Damage("stage2_sun", "crack", 0.3),)
    assert parse_damage("a:chip=0.5, b:missing") == (Damage("a", "chip", 0.5), Damage("b", "missing"))
    assert parse_damage("healthy") == ()
    for bad, message in [
        ("stage2_sun", "expected GEAR:crack"),
        ("stage2_sun:dent=0.3", "kind must be one of"),
        ("stage2_sun:crack", "give its level"),
        ("stage2_sun:missing=1", "takes no level"),
        ("stage2_sun:crack=x", "not a number"),
        ("stage2_sun:crack=1.5", "fraction in"),
        ("stage2_sun:chip=0", "fraction of the addendum"),
        ("a:crack=0.1,a:chip=0.2", "at most one damage per gear"),
    ]:
        with pytest.raises(InputError, match=message):
            parse_damage(bad)
    with pytest.raises(InputError, match="has no gear 'sun9'.*stage1_sun"):
        tooth_damage(paper, Damage("sun9", "crack", 0.3))
    with pytest.raises(InputError, match="planets 1-3"):
        tooth_damage(paper, Damage("stage1_planet_4", "crack", 0.3))


def test_too_deep_crack_on_any_gear_names_the_largest_level(paper):
    with pytest.raises(ValueError, match=r"stage1_planet:crack=1 is a crack .* up to 0\.[0-9]{3}"):
        check_damage(paper, Damage("stage1_planet", "crack", 1.0))
    check_damage(paper, Damage("stage1_planet", "crack", 0.5))
