"""Gearbox descriptions: orders against hand calculations (PHM 2009 spur box, the paper's planetary
set, bearing formulas), the TOML format's checks and the speed range."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from gearml.errors import InputError
from gearml.physics.gearbox import Gearbox, gearbox_from_dict, load_gearbox, paper_gearbox
from gearml.physics.paper_design import paper_design

GEARBOXES = Path(__file__).resolve().parents[1] / "experiments" / "gearboxes"
MACHINES = Path(__file__).resolve().parents[1] / "experiments" / "machines"


@pytest.fixture(scope="module")
def phm():
    return load_gearbox(GEARBOXES / "phm09_spur.toml")


def test_phm_spur_orders_by_hand(phm):
    # 32/96 then 48/80: idler turns at -32/96 of the input, the output at +32/96 * 48/80 = 0.2
    assert phm.shaft_orders["input"] == 1.0
    assert phm.shaft_orders["idler"] == pytest.approx(-1 / 3, rel=1e-12)
    assert phm.shaft_orders["output"] == pytest.approx(0.2, rel=1e-12)
    assert phm.mesh_orders == pytest.approx({"stage1": 32.0, "stage2": 16.0}, rel=1e-12)
    g = phm.gear_lines
    assert g["output_80t"].sync_order == pytest.approx(0.2) and g["output_80t"].mesh_order == pytest.approx(
        16
    )
    assert g["idler_48t"].fault_order == pytest.approx(1 / 3) and g["idler_48t"].sideband_order == 1
    assert phm.tachometer.pulses_per_rev == 10 and phm.tachometer.shaft == "input"
    hz = phm.orders(1800.0).set_index(["component", "quantity"])["frequency_hz"]
    assert hz["stage1", "mesh"] == pytest.approx(960.0) and hz["stage2", "mesh"] == pytest.approx(480.0)


def test_bearing_fault_orders_follow_the_standard_formulas(phm):
    d, D, n = 0.3125, 1.319, 8  # MB ER-10K, inches, contact angle 0
    ftf = 0.5 * (1 - d / D)
    expected = {
        "ftf": ftf,
        "bpfo": n * ftf,
        "bpfi": n / 2 * (1 + d / D),
        "bsf": D / (2 * d) * (1 - (d / D) ** 2),
    }
    assert phm.bearing_orders["bearing_input"] == pytest.approx(expected, rel=1e-12)
    assert expected["bpfo"] == pytest.approx(3.0523, abs=1e-4) and expected["bpfi"] == pytest.approx(
        4.9477, abs=1e-4
    )
    # a bearing on the output shaft: the same per-turn orders times the shaft's 0.2
    assert phm.bearing_orders["bearing_output"] == pytest.approx({k: 0.2 * v for k, v in expected.items()})
    # a contact angle shortens the effective ratio: d/D cos(phi)
    data = _minimal()
    data["bearings"] = [dict(name="brg", shaft="a", n_elements=9, element_diameter_mm=10.0,
                             pitch_diameter_mm=50.0, contact_angle_deg=40.0)]  # fmt: skip
    r = 0.2 * math.cos(math.radians(40))
    assert gearbox_from_dict(data).bearing_orders["brg"]["bpfi"] == pytest.approx(4.5 * (1 + r))


def test_paper_gearbox_reproduces_the_paper_and_paper_design():
    gb = paper_gearbox()
    assert load_gearbox(MACHINES / "paper.toml") == gb
    hz = gb.orders(700.0).set_index(["component", "quantity"])["frequency_hz"]
    assert hz["stage1", "mesh"] == pytest.approx(168.0)  # paper: f1
    assert hz["stage2", "mesh"] == pytest.approx(182.0)  # paper: f2
    assert hz["stage2_sun", "fault"] == pytest.approx(18.2)  # paper: fs2
    kin = paper_design(speed_rpm=700.0).kinematics
    f_in = 700.0 / 60.0
    for name in ("stage1", "stage2"):
        st = kin.stages[name]
        assert gb.mesh_orders[name] * f_in == pytest.approx(st.mesh_frequency_hz)
        lines = gb.gear_lines
        assert lines[f"{name}_sun"].fault_order * f_in == pytest.approx(st.sun_fault_frequency_hz)
        assert lines[f"{name}_sun"].sync_order * f_in == pytest.approx(abs(st.sun_relative_speed_hz))
        assert lines[f"{name}_ring"].fault_order * f_in == pytest.approx(st.ring_fault_frequency_hz)
        planets = [g for g in lines.values() if g.kind == "planet" and g.mesh == name]
        assert [p.fault_order * f_in for p in planets] == pytest.approx(list(st.planet_fault_frequencies_hz))
    assert gb.shaft_orders["carrier"] * f_in == pytest.approx(kin.member_speeds_hz["carrier"])
    assert gb.shaft_orders["sun2"] * f_in == pytest.approx(kin.member_speeds_hz["sun2"])
    assert gb.shaft_orders["ring"] == 0.0 and gb.held_shafts == ("ring",)


def test_planetary_with_the_sun_held_and_an_internal_fixed_axis_mesh():
    # ring driven, sun held: carrier / ring = Zr / (Zr + Zs) (Willis with w_s = 0)
    data = {
        "name": "box", "input_shaft": "ring_in", "speed_min_rpm": 100.0, "speed_max_rpm": 2000.0,
        "shafts": [{"name": "ring_in"}, {"name": "arm"}, {"name": "out"}],
        "planetary": [dict(name="ps", sun_teeth=20, ring_teeth=70, planet_teeth=[25], n_planets=3,
                           fixed="sun", ring_shaft="ring_in", carrier_shaft="arm")],
        "gears": [dict(name="pinion", teeth=15, shaft="arm"), dict(name="annulus", teeth=45, shaft="out")],
        "meshes": [dict(name="m", gears=["pinion", "annulus"], internal=True)],
    }  # fmt: skip
    gb = gearbox_from_dict(data)
    assert gb.shaft_orders["arm"] == pytest.approx(70 / 90)
    assert gb.shaft_orders["out"] == pytest.approx(70 / 90 * 15 / 45)  # internal mesh: same direction
    # sun held: the sun's rotation relative to the carrier is -w_c; mesh order Zs |w_s - w_c|
    assert gb.mesh_orders["ps"] == pytest.approx(20 * 70 / 90)
    assert gb.gear_lines["ps_sun"].fault_order == pytest.approx(3 * 70 / 90)


def test_check_speed_names_the_range(phm):
    assert phm.check_speed(1800.0) == 1800.0
    with pytest.raises(InputError, match=r"1620-3300 rpm"):
        phm.check_speed(1200.0)
    with pytest.raises(InputError, match="speed_min_rpm/speed_max_rpm"):
        phm.orders(speed_rpm=5000.0)


def _minimal():
    return {
        "name": "two", "input_shaft": "a", "speed_min_rpm": 100.0, "speed_max_rpm": 1000.0,
        "shafts": [{"name": "a"}, {"name": "b"}],
        "gears": [dict(name="g1", teeth=20, shaft="a"), dict(name="g2", teeth=40, shaft="b")],
        "meshes": [dict(name="m1", gears=["g1", "g2"])],
    }  # fmt: skip


@pytest.mark.parametrize(
    "where, key",
    [(None, "speed_max"), ("gears", "tooth"), ("meshes", "ratio"), ("shafts", "rpm"), ("tachometer", "ppr"),
     ("bearings", "balls")],
)  # fmt: skip
def test_unknown_keys_are_errors_naming_the_key(where, key):
    data = _minimal()
    data["tachometer"] = {"shaft": "a", "pulses_per_rev": 1}
    data["bearings"] = [
        dict(name="b1", shaft="a", n_elements=8, element_diameter_mm=5.0, pitch_diameter_mm=30.0)
    ]
    target = data if where is None else data[where]
    (target[0] if isinstance(target, list) else target)[key] = 1
    with pytest.raises(InputError, match=f"unknown key '{key}'"):
        gearbox_from_dict(data, "box.toml")


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d["shafts"].append({"name": "c"}), r"shaft\(s\) \['c'\] are not determined"),
        (lambda d: d["gears"].append(dict(name="g3", teeth=30, shaft="b")),
         r"gear\(s\) \['g3'\] are in no mesh"),
        (lambda d: (d["gears"].append(dict(name="g3", teeth=30, shaft="a")),
                    d["meshes"].append(dict(name="m2", gears=["g3", "g2"]))), "contradict"),
        (lambda d: d["gears"][0].update(shaft="nowhere"), "shaft 'nowhere' is not declared"),
        (lambda d: d["gears"][1].update(name="m1"), "already used"),
        (lambda d: d["gears"][0].update(teeth=20.5), "teeth must be an integer"),
        (lambda d: d.update(speed_min_rpm=2000.0), "must be below speed_max_rpm"),
        (lambda d: d.pop("input_shaft"), "missing key 'input_shaft'"),
        (lambda d: d["gears"][0].update(name="bad__name"), "not a valid name"),
    ],
)  # fmt: skip
def test_inconsistent_gearboxes_are_errors_naming_the_problem(change, message):
    data = _minimal()
    change(data)
    with pytest.raises(InputError, match=message):
        gearbox_from_dict(data, "box.toml")


def test_planetary_checks():
    base = {
        "name": "p", "input_shaft": "s", "speed_min_rpm": 1.0, "speed_max_rpm": 10.0,
        "shafts": [{"name": "s"}, {"name": "c"}],
        "planetary": [dict(name="st", sun_teeth=18, ring_teeth=72, planet_teeth=[27], n_planets=3,
                           sun_shaft="s", carrier_shaft="c", fixed="ring")],
    }  # fmt: skip
    assert gearbox_from_dict(base).shaft_orders["c"] == pytest.approx(0.2)
    bad = {**base, "planetary": [{**base["planetary"][0], "ring_shaft": "c"}]}
    with pytest.raises(InputError, match="the ring is fixed, so it has no shaft"):
        gearbox_from_dict(bad)
    bad = {**base, "planetary": [{**base["planetary"][0], "n_planets": 4, "sun_teeth": 19}]}
    with pytest.raises(InputError, match="assembly condition"):
        gearbox_from_dict(bad)
    bad = {**base, "planetary": [{**base["planetary"][0], "fixed": "planet"}]}
    with pytest.raises(InputError, match="fixed must be one of"):
        gearbox_from_dict(bad)


def test_files_missing_or_invalid(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_gearbox(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n[[shafts]\n")
    with pytest.raises(InputError, match="invalid TOML"):
        load_gearbox(bad)
    typo = tmp_path / "typo.toml"
    typo.write_text((GEARBOXES / "phm09_spur.toml").read_text().replace("pulses_per_rev", "pulses_per_turn"))
    with pytest.raises(InputError, match=r"typo.toml: \[tachometer\]: unknown key 'pulses_per_turn'"):
        load_gearbox(typo)


def test_tables(phm):
    table = phm.orders()
    assert set(table.kind) == {"shaft", "mesh", "gear", "bearing"} and "frequency_hz" not in table
    frame = phm.to_dataframe()
    assert list(frame.component[:4]) == ["input_32t", "idler_96t", "idler_48t", "output_80t"]
    assert isinstance(phm, Gearbox) and hash(phm) == hash(load_gearbox(GEARBOXES / "phm09_spur.toml"))
