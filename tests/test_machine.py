"""The machine description: the shipped files, one description for kinematics, dynamics and the
classical indicators' gear data, the file format's checks, a hand-written planetary set end to end."""

from __future__ import annotations

import copy
import math
import tomllib
import warnings

import numpy as np
import pytest

from gearml.configfile import read_file
from gearml.errors import InputError
from gearml.physics.damage import parse_damage
from gearml.physics.gearbox import load_gearbox
from gearml.physics.gearset import load_gearset
from gearml.physics.machine import load_machine, machine_from_dict
from gearml.physics.modal import modal_analysis
from gearml.physics.presets import lin_parker_1999, paper_gearset, paper_machine
from gearml.physics.simulate import OperatingCondition, SimulationOptions, simulate
from gearml.signals.spectrum import amplitude_spectrum
from tests.conftest import REPO_ROOT

MACHINES = REPO_ROOT / "experiments" / "machines"


@pytest.mark.parametrize("name", ["paper", "lin_parker_1999", "phm09_spur"])
def test_shipped_machine_files_give_a_model_and_orders(name):
    machine = load_machine(MACHINES / f"{name}.toml")
    gs = machine.gearset()
    assert gs.n_dof == 3 * len(gs.bodies) and gs.meshes
    assert machine.gearbox.mesh_orders and machine.gearbox.gear_lines
    modal = modal_analysis(gs)
    assert np.all(modal.frequencies_hz >= 0) and modal.frequencies_hz.max() < 50_000


def test_phm_gearbox_file_is_the_kinematic_part_of_the_machine_file():
    """experiments/gearboxes/phm09_spur.toml (the orders the PHM 2009 experiment reads) and the machine
    file describe one gearbox: the same Gearbox, orders, tachometer and bearing fault orders."""
    machine = load_machine(MACHINES / "phm09_spur.toml")
    kinematic = load_gearbox(REPO_ROOT / "experiments" / "gearboxes" / "phm09_spur.toml")
    assert machine.gearbox == kinematic
    assert machine.gearbox.bearing_orders == kinematic.bearing_orders


def test_lin_parker_machine_file_is_the_gearset_file():
    """The machine file's lumped values (masses, I/r², base radii, 5e8 N/m meshes at 24.6°) give the model of
    the lumped gear-set file experiments/gearsets/lin_parker_1999_3p.toml: the same matrices."""
    a = lin_parker_1999(3)
    b = load_gearset(REPO_ROOT / "experiments" / "gearsets" / "lin_parker_1999_3p.toml")
    np.testing.assert_allclose(a.mass_vector(), b.mass_vector(), rtol=1e-12)
    np.testing.assert_allclose(a.stiffness_matrix(), b.stiffness_matrix(), rtol=1e-12, atol=1e-3)


def test_every_gear_gives_its_classical_indicator_data():
    """gearbox.gear_spec_fields(gear, speed) is what gearml.features' GearSpec takes, for every gear of
    every shipped machine; for the paper's sun 2 it is GearSpec.paper_sun2 (TSA over the sun's turn
    relative to the carrier, 30 teeth, sidebands at the 3 planets)."""
    from gearml.features.classical import GearSpec

    for name in ("paper", "phm09_spur"):
        gb = load_machine(MACHINES / f"{name}.toml").gearbox
        speed = 0.5 * (gb.speed_min_rpm + gb.speed_max_rpm)
        for gear in gb.gear_lines:
            spec = GearSpec(**gb.gear_spec_fields(gear, speed))
            assert spec == GearSpec.from_gearbox(gb, gear, speed)
    paper = paper_machine().gearbox
    fields = paper.gear_spec_fields("stage2_sun", 700.0)
    assert GearSpec(**fields) == GearSpec.paper_sun2(700.0)
    assert fields["mesh_order"] == 30 and fields["sideband_order"] == 3
    assert fields["rotation_frequency_hz"] * 30 == pytest.approx(182.0)  # f2
    with pytest.raises(InputError, match="range"):
        paper.gear_spec_fields("stage2_sun", 5000.0)


def test_sensors_and_markers_come_from_the_file():
    gs = paper_gearset(0.0)
    assert [s.name for s in gs.sensor_list] == ["sun2_accel", "housing_accel", "sun2_torsional_accel"]
    phm = load_machine(MACHINES / "phm09_spur.toml").gearset(parse_damage("input_32t:chip=0.5"))
    assert [s.name for s in phm.sensor_list] == ["input_accel", "output_accel"]
    assert phm.frequency_markers["mesh_stage1"] == 32.0 and phm.frequency_markers["sideband_input_32t"] == 1.0
    assert phm.sideband_markers == {"sideband_input_32t": "mesh_stage1"}


FOUR_PLANETS = """
name = "four"
input_shaft = "sun"
load_shaft = "carrier"
speed_min_rpm = 300.0
speed_max_rpm = 3000.0
[defaults]
module_m = 2.5e-3
face_width_m = 0.03
mesh_damping_s = 3e-6
backlash_m = 1e-4
bearing_damping_s = 1e-5
[motor]
stiffness_nm_per_rad = 3e3
damping_ratio = 0.1
[[shafts]]
name = "sun"
[[shafts]]
name = "ring"
held = true
torsional_stiffness_nm_per_rad = 1e7
[[shafts]]
name = "carrier"
mass_kg = 5.0
inertia_kg_m2 = 0.04
[[planetary]]
name = "ps"
sun_teeth = 24
ring_teeth = 84
planet_teeth = [30]
n_planets = 4
planet_angles_deg = [0.0, 100.0, 180.0, 280.0]
fixed = "ring"
sun_shaft = "sun"
ring_shaft = "ring"
carrier_shaft = "carrier"
planet_bearing_stiffness_n_per_m = 1e8
[[bearings]]
name = "sun_b"
shaft = "sun"
radial_stiffness_n_per_m = 1e8
[[bearings]]
name = "ring_b"
shaft = "ring"
radial_stiffness_n_per_m = 1e8
[[bearings]]
name = "carrier_b"
shaft = "carrier"
radial_stiffness_n_per_m = 1e8
[[sensors]]
name = "ring_accel"
body = "ring"
[[sensors]]
name = "sun_torsional_accel"
body = "ps_sun"
kind = "torsional"
"""


@pytest.fixture(scope="module")
def four():
    return machine_from_dict(tomllib.loads(FOUR_PLANETS), "four.toml")


def test_hand_written_four_planet_set_with_uneven_spacing(four):
    """A single-stage set with 4 planets at 0°, 100°, 180°, 280° (assembles: (Z_r + Z_s)ψ/360° is
    integer): the sun-mesh phases are the kinematic −Z_s ψ_i / 360° (sequential phasing: −6.67 cycles at
    100°), the ring-mesh phases keep the kinematic +Z_r ψ_i / 360° (the ring turns backwards relative to
    the carrier) to within half a cycle and take their fraction from the teeth."""
    gs = four.gearset()
    sun = [m.phase_offset_cycles for m in gs.meshes if "sun_planet" in m.name]
    ring = [m.phase_offset_cycles for m in gs.meshes if "planet_ring" in m.name]
    np.testing.assert_allclose(sun, [-24 * a / 360 for a in (0.0, 100.0, 180.0, 280.0)], atol=1e-12)
    kin_ring = [84 * a / 360 for a in (0.0, 100.0, 180.0, 280.0)]
    assert all(abs(r - k) < 0.5 for r, k in zip(ring, kin_ring, strict=True))
    assert len({round(r % 1.0, 9) for r in ring}) == 2  # 100° and 280° sit between the others' teeth
    positions = [(b.orbit_radius_m, math.degrees(b.angle_rad)) for b in gs.bodies if b.kind == "planet"]
    assert [round(a) % 360 for _, a in positions] == [0, 100, 180, 280]
    assert positions[0][0] == pytest.approx(0.5 * 2.5e-3 * (24 + 30))


def test_hand_written_set_simulates_and_shows_the_cracked_suns_sidebands(four):
    """At 1500 rpm (25 Hz) the mesh order Z_s |ω_s − ω_c| = 24 × 84/108 = 18.67 puts the mesh at 466.7 Hz;
    a sun crack modulates it at the sun's fault order N |ω_s − ω_c| (4 × 19.44 = 77.8 Hz)."""
    gb = four.gearbox
    assert gb.mesh_orders["ps"] == pytest.approx(24 * 84 / 108)
    fault = gb.gear_lines["ps_sun"].fault_order
    assert fault == pytest.approx(4 * 84 / 108)
    options = SimulationOptions(duration_s=1.0, store_dofs=False)
    condition = OperatingCondition(speed_rpm=1500.0, load_nm=100.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        healthy = simulate(four.gearset(), condition, options)
        cracked = simulate(four.gearset(parse_damage("ps_sun:crack=0.5")), condition, options)
    f_mesh, f_fault = 25.0 * gb.mesh_orders["ps"], 25.0 * fault

    def around(result):
        freq, amp = amplitude_spectrum(result.sensors["sun_torsional_accel"], result.fs_hz)
        at = [amp[np.argmin(np.abs(freq - (f_mesh + s * f_fault)))] for s in (-2, -1, 1, 2)]
        return amp[np.argmin(np.abs(freq - f_mesh))], sum(at), np.median(amp)

    line, side_h, floor = around(healthy)
    assert line > 100 * floor
    _, side_c, _ = around(cracked)
    assert side_c > 10 * side_h


def _paper_data():
    return copy.deepcopy(read_file(MACHINES / "paper.toml"))


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d["defaults"].update(modul_m=1e-3), r"\[defaults\]: unknown key 'modul_m'"),
        (lambda d: d["planetary"][0]["ring"].update(rim_m=1e-3), r"\[ring\]: unknown key 'rim_m'"),
        (lambda d: d["planetary"][0].update(planet1={"mass_kg": 1.0}), "does not apply to a stage with 1"),
        (lambda d: d["sensors"][0].update(body="moon"), "sensor 'sun2_accel' names 'moon'"),
        (lambda d: d["sensors"][0].update(kind="laser"), "kind must be one of"),
        (lambda d: d["shafts"][3].pop("mass_kg"), "carrier shaft 'carrier' needs mass_kg"),
        (lambda d: d["shafts"][2].pop("torsional_stiffness_n_per_m"), "held shaft 'ring' needs"),
        (lambda d: d["planetary"][0].update(pin_errors_m={"p1_1": [0.0, 1e-6]}), "unknown planets"),
        (lambda d: d["planetary"][0].update(planet_teeth=[28]), "does not close"),
        (lambda d: d["planetary"][1].update(planet_teeth=[24, 24]), "overlap|touch|close"),
        (lambda d: d["defaults"].update(module_mm=3.5), "give one of"),
        (lambda d: d["defaults"].update(backlash_m=-1.0), "backlash_m must be >= 0"),
        (lambda d: d.update(materials={"steel": {"poisson_ratio": 0.7}}), "poisson_ratio"),
    ],
)  # fmt: skip
def test_bad_machine_files_name_the_problem(change, message):
    data = _paper_data()
    change(data)
    with pytest.raises(InputError, match=message):
        machine_from_dict(data, "paper.toml").gearset()


def test_a_kinematic_only_file_gives_orders_and_names_what_the_model_needs():
    machine = load_machine(REPO_ROOT / "experiments" / "gearboxes" / "phm09_spur.toml")
    assert machine.gearbox.mesh_orders == {"stage1": 32.0, "stage2": 16.0}
    with pytest.raises(InputError, match="gear 'input_32t' has no module_m"):
        machine.gearset()


def test_a_rigid_shaft_meshing_in_two_frames_is_refused():
    """A sun and a fixed-axis gear on one rigid shaft cannot share one body (the sun's translations
    live in the carrier frame, the gear's in the housing): the file must say how the shaft twists."""
    import tomllib

    from tests.test_fixed_axis import MIXED

    data = tomllib.loads(MIXED)
    sun = next(s for s in data["shafts"] if s["name"] == "sun")
    sun.pop("torsional_stiffness_nm_per_rad")
    with pytest.raises(InputError, match="different frames"):
        machine_from_dict(data, "mixed.toml").gearset()


def test_each_loader_names_the_other_format():
    with pytest.raises(ValueError, match="is a machine description.*load_machine"):
        load_gearset(MACHINES / "paper.toml")
    with pytest.raises(InputError, match="is a lumped gear-set file.*load_gearset"):
        load_machine(REPO_ROOT / "experiments" / "gearsets" / "lin_parker_1999_3p.toml")
