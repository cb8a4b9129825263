"""Fixed-axis and mixed gear trains in the lumped-parameter model: analytic natural frequencies of a
pair and of a two-stage train, the fast solver against LSODA, the spectra (mesh lines at every stage's
mesh order, sidebands at the damaged gear's shaft order), a planetary stage followed by a parallel one,
the housing's sensors, batches bit-identical to single runs."""

from __future__ import annotations

import copy
import math
import tomllib
import warnings

import numpy as np
import pytest

from gearml.physics import kernels
from gearml.physics.damage import parse_damage
from gearml.physics.machine import load_machine, machine_from_dict
from gearml.physics.modal import modal_analysis
from gearml.physics.model import compile_model, pack_batch
from gearml.physics.simulate import (
    OperatingCondition,
    SimulationOptions,
    _sensors,
    kinematic_parameters,
    relative_rms_error,
    simulate,
    simulate_batch,
    simulate_reference,
)
from gearml.signals.spectrum import amplitude_spectrum
from tests.conftest import REPO_ROOT

PHM = REPO_ROOT / "experiments" / "machines" / "phm09_spur.toml"


def pair_machine(bearing_n_per_m: float = 1e8) -> dict:
    """Two identical 19-tooth gears (module 3.2 mm, 16 mm wide: Wu, Zuo & Parey 2008's pair) on
    bearings, their line of centres at 30° (the model's frame must not matter), free in rotation."""
    return {
        "name": "pair", "input_shaft": "a", "speed_min_rpm": 100.0, "speed_max_rpm": 5000.0,
        "defaults": {"module_m": 3.2e-3, "face_width_m": 0.016, "backlash_m": "linear"},
        "shafts": [{"name": "a"}, {"name": "b"}],
        "gears": [dict(name="ga", teeth=19, shaft="a"), dict(name="gb", teeth=19, shaft="b")],
        "meshes": [dict(name="m", gears=["ga", "gb"], angle_deg=30.0)],
        "bearings": [dict(name="ba", shaft="a", radial_stiffness_n_per_m=bearing_n_per_m),
                     dict(name="bb", shaft="b", radial_stiffness_n_per_m=bearing_n_per_m)],
    }  # fmt: skip


def test_pair_natural_frequencies_are_the_closed_form():
    """Identical gears a, b (mass m, J = I/r_b²) on isotropic bearings k_b, mesh stiffness k along the line
    of action n, δ = (d_a − d_b)·n + u_a + u_b. Across n every translation is a bearing mode ω² = k_b/m
    (twice); along n the symmetric motion (y_a = y_b, u_a = −u_b) leaves δ = 0: ω² = k_b/m and the rigid
    rotation ω = 0; the antisymmetric one (y_a = −y_b = y, u_a = u_b = u) has
    [m 0; 0 J] ẍ + [k_b + 2k, 2k; 2k, 2k] x = 0, so m J ω⁴ − (2 k m + (k_b + 2k) J) ω² + 2 k k_b = 0.
    The issue asks for 0.1 %; the model reproduces it to round-off."""
    gs = machine_from_dict(pair_machine(), "pair").gearset()
    a = gs.body("a")
    gear = machine_from_dict(pair_machine(), "pair").gear("ga").spur_gear()
    rho, width, r = 7850.0, 0.016, gear.pitch_radius_m
    m = rho * math.pi * r**2 * width  # a solid steel disc of the pitch diameter
    assert a.mass_kg == pytest.approx(m, rel=1e-12)
    assert a.inertia_over_r2_kg == pytest.approx(0.5 * m * r**2 / gear.base_radius_m**2, rel=1e-12)
    j, k, kb = a.inertia_over_r2_kg, gs.meshes[0].mean_stiffness_n_per_m, 1e8
    b_, c_ = 2 * k * m + (kb + 2 * k) * j, 2 * k * kb
    roots = (b_ + np.array([-1.0, 1.0]) * math.sqrt(b_**2 - 4 * m * j * c_)) / (2 * m * j)
    expected = np.sort(np.r_[0.0, [math.sqrt(kb / m)] * 3, np.sqrt(roots)] / (2 * math.pi))
    got = modal_analysis(gs).frequencies_hz
    assert got[0] == 0.0
    np.testing.assert_allclose(got[1:], expected[1:], rtol=1e-9)


def test_two_stage_train_torsional_frequencies_are_the_closed_form():
    """The PHM 2009 train (32/96, 48/80, the idler's gears on one rigid shaft) on very stiff bearings
    (1e14 N/m: translations frozen to 1e-5 relative): three rotations θ_i, inertias I_i, meshes
    δ₁ = r₁θ₁ + r₂θ₂, δ₂ = r₃θ₂ + r₄θ₃ (base radii). M⁻¹K has rank 2: its non-zero eigenvalues solve
    λ² − (k₁a + k₂d)λ + k₁k₂(ad − b²) = 0 with a = r₁²/I₁ + r₂²/I₂, d = r₃²/I₂ + r₄²/I₃, b = r₂r₃/I₂
    (Cauchy-Binet). Within 0.1 %."""
    data = _phm_data()
    for key in ("motor", "housing", "sensors"):
        data.pop(key)
    for b in data["bearings"]:
        b["radial_stiffness_n_per_m"] = 1e14
    machine = machine_from_dict(data, "phm-stiff")
    gs = machine.gearset()
    inertia = {b.name: b.inertia_over_r2_kg * b.radius_m**2 for b in gs.bodies}
    rb = {
        g: machine.gear(g).spur_gear().base_radius_m
        for g in ("input_32t", "idler_96t", "idler_48t", "output_80t")
    }
    k1, k2 = (m.mean_stiffness_n_per_m for m in gs.meshes)
    a = rb["input_32t"] ** 2 / inertia["input"] + rb["idler_96t"] ** 2 / inertia["idler"]
    d = rb["idler_48t"] ** 2 / inertia["idler"] + rb["output_80t"] ** 2 / inertia["output"]
    b = rb["idler_96t"] * rb["idler_48t"] / inertia["idler"]
    lam = np.roots([1.0, -(k1 * a + k2 * d), k1 * k2 * (a * d - b * b)])
    expected = np.sort(np.sqrt(lam.real)) / (2 * math.pi)
    modal = modal_analysis(gs)
    rotational = [g.frequency_hz for g in modal.groups if g.frequency_hz > 0][:2]
    assert modal.frequencies_hz[0] == 0.0  # free in rotation: no motor
    np.testing.assert_allclose(rotational, expected, rtol=1e-3)
    assert 1000 < expected[0] < expected[1] < 20000


def _phm_data() -> dict:
    from gearml.configfile import read_file

    return copy.deepcopy(read_file(PHM))


@pytest.fixture(scope="module")
def phm():
    return load_machine(PHM)


SHORT = SimulationOptions(fs_hz=10240.0, duration_s=0.2, transient_s=0.05)


@pytest.mark.parametrize("damage", ["healthy", "input_32t:chip=0.5", "idler_48t:crack=0.5"])
def test_fixed_axis_matches_lsoda_within_half_a_percent(phm, damage):
    """The compiled multistep kernel against LSODA at rtol 1e-8 on the same model (as for the planetary
    set): every sensor within 0.5 % relative RMS."""
    gs = phm.gearset(parse_damage(damage))
    condition = OperatingCondition(speed_rpm=1800.0, load_nm=30.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        fast = simulate(gs, condition, SHORT)
        ref = simulate_reference(gs, condition, SHORT, method="LSODA", rtol=1e-8)
    for sensor in ("input_accel", "output_accel"):
        assert relative_rms_error(fast.sensors[sensor], ref.sensors[sensor]) < 5e-3, sensor


def test_missing_tooth_rattle_keeps_its_level_not_its_every_impact(phm):
    """A missing output tooth unloads the stage-2 mesh for 0.21 mesh cycles; the next tooth then strikes
    and the mesh rattles across its backlash (back-flank impacts, 6 % of the time out of contact). The
    fixed-step scheme takes each contact change inside a step, so the impact times drift by a fraction
    of a step from LSODA's: pointwise the records part within each rattle (about 12 % relative RMS over
    0.2 s, at 19 and at 76 substeps alike; 0.9 % at 152), while the record's RMS agrees within 2 % and its
    peak within 0.5 % (LSODA itself moves by 0.2 % for a 1e-6 change of the load: the rattle is
    sensitive)."""
    gs = phm.gearset(parse_damage("output_80t:missing"))
    condition = OperatingCondition(speed_rpm=1800.0, load_nm=30.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        fast = simulate(gs, condition, SHORT)
        ref = simulate_reference(gs, condition, SHORT, method="LSODA", rtol=1e-8)
    assert ref.contact_loss_fraction["stage2"] > 0.03
    for sensor in ("input_accel", "output_accel"):
        a, b = fast.sensors[sensor], ref.sensors[sensor]
        assert np.abs(b).max() > 20 * np.median(np.abs(b)), sensor  # the impacts stand out
        assert np.std(a) == pytest.approx(np.std(b), rel=0.02), sensor
        assert np.abs(a).max() == pytest.approx(np.abs(b).max(), rel=5e-3), sensor


def _lines(result, sensor, centre_hz, spacing_hz, n=3):
    freq, amp = amplitude_spectrum(result.sensors[sensor], result.fs_hz)

    def at(f):
        return amp[np.argmin(np.abs(freq - f))]

    side = sum(at(centre_hz + s * k * spacing_hz) for k in range(1, n + 1) for s in (-1, 1))
    return at(centre_hz), side, np.median(amp)


@pytest.fixture(scope="module")
def spectra(phm):
    options = SimulationOptions(fs_hz=10240.0, duration_s=1.0, transient_s=0.2, store_dofs=False)
    condition = OperatingCondition(speed_rpm=1800.0, load_nm=50.0)
    runs = {d: (phm.gearset(parse_damage(d)), condition, options) for d in
            ("healthy", "input_32t:chip=0.5", "output_80t:missing")}  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return dict(zip(runs, simulate_batch(list(runs.values())), strict=True))


def test_spectrum_has_every_stage_mesh_line(phm, spectra):
    """At 1800 rpm (30 Hz) the mesh orders 32 and 16 put lines at 960 and 480 Hz in both housing
    accelerometers, far above the spectrum's floor."""
    assert phm.gearbox.mesh_orders == {"stage1": 32.0, "stage2": 16.0}
    for sensor in ("input_accel", "output_accel"):
        for mesh_hz in (960.0, 480.0):
            line, _, floor = _lines(spectra["healthy"], sensor, mesh_hz, 30.0)
            assert line > 100 * floor, (sensor, mesh_hz)


def test_damage_puts_sidebands_at_the_damaged_gears_shaft_order(spectra):
    """A chipped input gear (shaft order 1: 30 Hz) modulates the stage-1 mesh line at 960 ± k·30 Hz, a
    missing output tooth (order 0.2: 6 Hz) the stage-2 line at 480 ± k·6 Hz; the healthy train has none
    (its stiffness repeats every mesh cycle)."""
    for damage, centre, spacing in (("input_32t:chip=0.5", 960.0, 30.0), ("output_80t:missing", 480.0, 6.0)):
        _, healthy, _ = _lines(spectra["healthy"], "input_accel", centre, spacing)
        line, damaged, floor = _lines(spectra[damage], "input_accel", centre, spacing)
        assert damaged > 10 * healthy and damaged > 0.01 * line and damaged > 20 * floor, damage


MIXED = """
name = "mixed"
description = "a planetary stage (carrier in, ring held, sun out) followed by a parallel stage"
input_shaft = "carrier"
load_shaft = "output"
speed_min_rpm = 100.0
speed_max_rpm = 600.0
[defaults]
module_m = 3e-3
face_width_m = 0.03
mesh_damping_s = 3e-6
backlash_m = 1e-4
bearing_damping_s = 1e-5
[motor]
stiffness_nm_per_rad = 2e4
damping_ratio = 0.1
[housing]
mass_kg = 60.0
inertia_kg_m2 = 2.0
mount_stiffness_n_per_m = 1e8
mount_torsional_stiffness_nm_per_rad = 1e7
mount_damping_s = 1e-4
[[shafts]]
name = "carrier"
mass_kg = 6.0
inertia_kg_m2 = 0.05
[[shafts]]
name = "ring"
held = true
torsional_stiffness_n_per_m = 1e9
[[shafts]]
name = "sun"
torsional_stiffness_nm_per_rad = 5e4
[[shafts]]
name = "output"
[[planetary]]
name = "ps"
sun_teeth = 24
ring_teeth = 84
planet_teeth = [30]
n_planets = 3
fixed = "ring"
sun_shaft = "sun"
ring_shaft = "ring"
carrier_shaft = "carrier"
planet_bearing_stiffness_n_per_m = 1e8
[[gears]]
name = "wheel"
teeth = 60
shaft = "sun"
[[gears]]
name = "pinion"
teeth = 20
shaft = "output"
[[meshes]]
name = "parallel"
gears = ["wheel", "pinion"]
angle_deg = 90.0
[[bearings]]
name = "sun_bearing"
shaft = "sun"
gear = "ps_sun"
radial_stiffness_n_per_m = 1e8
[[bearings]]
name = "wheel_bearing"
shaft = "sun"
gear = "wheel"
radial_stiffness_n_per_m = 1e8
[[bearings]]
name = "ring_bearing"
shaft = "ring"
radial_stiffness_n_per_m = 1e8
[[bearings]]
name = "carrier_bearing"
shaft = "carrier"
radial_stiffness_n_per_m = 1e8
[[bearings]]
name = "output_bearing"
shaft = "output"
radial_stiffness_n_per_m = 1e8
[[sensors]]
name = "housing_accel"
body = "housing"
position_m = [0.0, 0.2]
[[sensors]]
name = "ring_accel"
body = "ring"
[[sensors]]
name = "sun_torsional_accel"
body = "ps_sun"
kind = "torsional"
"""


@pytest.fixture(scope="module")
def mixed():
    return machine_from_dict(tomllib.loads(MIXED), "mixed.toml")


def test_mixed_planetary_and_parallel_train(mixed):
    """Carrier in, sun out (×(1 + 84/24) = 4.5), then 60/20 (×3): the kinematics, one body per gear on the
    torsionally flexible sun shaft (the sun turns in the carrier frame, the wheel in the fixed frame),
    the planetary bodies in the carrier frame, the wheel and pinion in the housing; positive modes."""
    gb = mixed.gearbox
    assert gb.shaft_orders["sun"] == pytest.approx(4.5) and gb.shaft_orders["output"] == pytest.approx(-13.5)
    assert gb.mesh_orders == pytest.approx({"parallel": 270.0, "ps": 84.0})
    gs = mixed.gearset()
    frames = {b.name: gs.frame_rev_per_input_rev(b.name) for b in gs.bodies}
    assert frames["ps_sun"] == frames["ps_planet_1"] == frames["ring"] == 1.0  # the carrier is the input
    assert frames["wheel"] == frames["output"] == frames["housing"] == 0.0
    assert [(c.body_a, c.body_b, c.kind) for c in gs.couplings if c.kind == "torsional"] == [
        ("ps_sun", "wheel", "torsional")
    ]
    modal = modal_analysis(gs)
    assert modal.frequencies_hz[0] > 0


def test_mixed_train_matches_lsoda_and_shows_both_mesh_lines(mixed):
    """At 300 rpm (5 Hz) the planetary mesh at 84 × 5 = 420 Hz and the parallel one at 270 × 5 =
    1350 Hz; a cracked sun (the planetary part) and a chipped pinion (the parallel part) at once; LSODA
    within 0.5 %."""
    gs = mixed.gearset(parse_damage("ps_sun:crack=0.4,pinion:chip=0.5"))
    condition = OperatingCondition(speed_rpm=300.0, load_nm=200.0)
    options = SimulationOptions(duration_s=0.2, transient_s=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        fast = simulate(gs, condition, options)
        ref = simulate_reference(gs, condition, options, method="LSODA", rtol=1e-8)
    for sensor in fast.sensors:
        assert relative_rms_error(fast.sensors[sensor], ref.sensors[sensor]) < 5e-3, sensor
    with warnings.catch_warnings():  # the 1350 Hz mesh asks for 27 steps per sample (a warning says so)
        warnings.simplefilter("ignore", RuntimeWarning)
        long = simulate(gs, condition, SimulationOptions(duration_s=1.0, store_dofs=False))
    for mesh_hz in (420.0, 1350.0):
        line, _, floor = _lines(long, "housing_accel", mesh_hz, 5.0)
        assert line > 30 * floor, mesh_hz
    assert long.frequencies_hz["mesh_ps"] == pytest.approx(420.0)
    assert long.frequencies_hz["sideband_pinion"] == pytest.approx(67.5)  # the output shaft's 13.5 × 5 Hz


def test_housing_sensor_reads_the_housing_point(phm):
    """A housing point p: a_p = a_h + θ̈_h × p turned along the sensor's direction (the housing is in the
    fixed frame: no rotation to undo), θ̈_h = ü_h / R."""
    gs = phm.gearset()
    options = SimulationOptions()
    sensors = _sensors(gs, options)
    model = compile_model(gs, 10.0, sensors)
    packed = pack_batch([model], [kinematic_parameters(gs, OperatingCondition(1800.0, 10.0))])
    rng = np.random.default_rng(3)
    ys = rng.normal(size=(2 * gs.n_dof, 4))
    times = np.array([0.0, 0.01, 0.1, 0.3])
    out, accs, _ = kernels.sensors_from_states(times, np.ascontiguousarray(ys), packed)
    ix, iy, iu = (gs.dof("housing", c) for c in "xyu")
    for s, (name, (_, direction, position)) in enumerate(sensors.items()):
        px, py = position
        theta = accs[:, iu] / gs.body("housing").radius_m
        ax, ay = accs[:, ix] - theta * py, accs[:, iy] + theta * px
        np.testing.assert_allclose(out[s], ax * math.cos(direction) + ay * math.sin(direction), rtol=1e-12,
                                   err_msg=name)  # fmt: skip


def test_fixed_axis_batch_is_bit_identical_to_single_runs(phm):
    runs = [
        (phm.gearset(parse_damage(d)), OperatingCondition(speed_rpm=s, load_nm=20.0), SimulationOptions(
            fs_hz=10240.0, duration_s=0.05, transient_s=0.02, seed=i, store_dofs=False))
        for i, (d, s) in enumerate([("healthy", 1800.0), ("input_32t:chip=0.5", 2400.0),
                                    ("output_80t:missing", 3000.0), ("healthy", 2000.0),
                                    ("idler_48t:crack=0.3", 1700.0)])
    ]  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        batch = simulate_batch(runs)
        alone = [simulate(*r) for r in runs]
    for b, a in zip(batch, alone, strict=True):
        for name in a.sensors:
            np.testing.assert_array_equal(b.sensors[name], a.sensors[name])
