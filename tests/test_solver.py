"""Fast fixed-step multistep kernel against scipy solve_ivp (LSODA, rtol 1e-8) on the same model, the
plain-Python right-hand side, the analytic Jacobian, the stiffness lookup, batches, step bounds,
divergence."""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import numba
import numpy as np
import pytest
import scipy.integrate

from gearml.errors import InputError
from gearml.physics import integrators, kernels, simd
from gearml.physics.model import compile_model, initial_state, pack_batch
from gearml.physics.presets import paper_gearset
from gearml.physics.simulate import (
    MIN_STEPS_PER_MESH_CYCLE,
    UNDAMPED_STABILITY_LIMIT,
    OperatingCondition,
    SimulationDivergedError,
    SimulationOptions,
    _sensors,
    choose_substeps,
    kinematic_parameters,
    modal_frequencies_and_damping,
    relative_rms_error,
    simulate,
    simulate_batch,
    simulate_reference,
    stable_substeps,
    substep_bounds,
)
from gearml.physics.stiffness_fit import fit_table, ramp_widths, smooth_stiffness

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from reference_rhs import python_rhs  # noqa: E402

SENSORS = ("sun2_accel", "housing_accel", "sun2_torsional_accel")
# the four corner cases of the acceptance (healthy / 70 % crack, 0 / 1000 N·m); a 0.3 s record keeps the
# LSODA reference short here, benchmarks/bench_simulate.py checks the full 2 s records
CORNERS = [(0.0, 0.0), (0.0, 1000.0), (0.7, 0.0), (0.7, 1000.0)]
SHORT = SimulationOptions(duration_s=0.3, transient_s=0.02)


@pytest.mark.slow
@pytest.mark.parametrize(
    "crack,load", CORNERS, ids=["healthy-0Nm", "healthy-1000Nm", "crack70-0Nm", "crack70-1000Nm"]
)
def test_fast_solver_matches_solve_ivp_within_half_a_percent(crack, load):
    gs = paper_gearset(crack)
    condition = OperatingCondition(speed_rpm=700.0, load_nm=load)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # tooth separation at 0 N·m
        fast = simulate(gs, condition, SHORT)
        ref = simulate_reference(gs, condition, SHORT, method="LSODA", rtol=1e-8)
    assert len(fast.time_s) == 1536 and fast.time_s[-1] == pytest.approx(0.3 - 1 / 5120)
    for sensor in SENSORS:
        err = relative_rms_error(fast.sensors[sensor], ref.sensors[sensor])
        assert err < 0.005, (sensor, err)
    for dof in ("sun2.x", "sun2.y", "sun2.u"):
        assert relative_rms_error(fast.dof(dof), ref.dof(dof)) < 0.005, dof
    # the same contact states, and really a different integration (not the reference replayed)
    for mesh, loss in ref.contact_loss_fraction.items():
        assert fast.contact_loss_fraction[mesh] == pytest.approx(loss, abs=0.01), mesh
    assert fast.stats["method"] == "stormer4-fixed" and ref.stats["method"] == "solve_ivp-LSODA"
    assert fast.stats["rhs_evaluations"] == fast.stats["steps"] + 3 * kernels.START_STEPS  # RK4 start-up
    assert fast.stats["steps"] == (1536 + 102 + 16) * fast.stats["substeps"]


def _model(crack=0.7, load=500.0, fluctuation=None, **overrides):
    gs = paper_gearset(crack, **overrides)
    model = compile_model(gs, load, _sensors(gs, SimulationOptions()))
    condition = OperatingCondition(speed_rpm=700.0, load_nm=load, **(fluctuation or {}))
    return gs, model, kinematic_parameters(gs, condition)


FLUCTUATION = {"speed_fluctuation": 0.002, "speed_fluctuation_hz": 0.5, "speed_fluctuation_phase_rad": 0.7}


@pytest.mark.parametrize(
    "fluctuation,overrides",
    [(None, {}), (FLUCTUATION, {"transmission_error_m": 2e-6})],
    ids=["steady", "speed-fluctuation"],
)
def test_python_rhs_is_the_same_model_as_the_compiled_one(fluctuation, overrides):
    gs, model, kin = _model(fluctuation=fluctuation, **overrides)
    python = python_rhs(model, kin)
    packed = pack_batch([model], [kin])
    q0, _ = initial_state(model, kin)
    rng = np.random.default_rng(3)
    times = rng.uniform(0, 2, 5)
    if fluctuation:  # the fluctuation really moves the mesh phases at these times (> 0.05 mesh cycles)
        tau, _ = kin.kinematic_time(times)
        assert np.max(np.abs(tau - times)) * np.max(kin.mesh_rate_hz) > 0.05
    for t in times:
        y = np.concatenate([q0 * (1 + 0.3 * rng.normal(size=q0.size)), rng.normal(scale=1e-3, size=q0.size)])
        np.testing.assert_allclose(python(t, y), kernels.rhs_state(t, y, packed), rtol=1e-9, atol=1e-6)


def _speed_ratio(s, a, w, phase):
    return 1 + a * np.cos(w * s + phase)


WIDE_LANES = (0,) * simd.WIDE


@numba.njit
def _kinematic_times(t, time_params, lanes):
    """τ and dτ/dt of every recording of a batch, through the kernels' wide vectors and tail."""
    n = np.uint64(len(lanes))
    out = np.empty((2, len(lanes)))
    n_wide = n - n % np.uint64(simd.WIDE)
    for b in range(np.uint64(0), n_wide, np.uint64(simd.WIDE)):
        tau, dtau = kernels.kinematic_lanes(t, time_params, b, n, WIDE_LANES)
        for lane in range(simd.WIDE):
            out[0, b + np.uint64(lane)] = simd.lane(tau, lane)
            out[1, b + np.uint64(lane)] = simd.lane(dtau, lane)
    for b in range(n_wide, n):
        tau, dtau = kernels.kinematic_lanes(t, time_params, b, n, (0,))
        out[0, b], out[1, b] = simd.lane(tau, 0), simd.lane(dtau, 0)
    return out


def test_kinematic_time_of_the_kernel_is_the_integral_of_the_speed():
    """speed / nominal = 1 + a·cos(ωt + φ) (OperatingCondition), so the kinematic time is
    τ(t) = ∫₀ᵗ (1 + a cos(ωs + φ)) ds = t + a/ω·(sin(ωt + φ) − sin φ) and dτ/dt = 1 + a cos(ωt + φ),
    per recording of a batch (time_params: amplitude, frequency, phase, batch index last):
    lanes 0-3 in a vector, lane 4 (lane 1 again) alone, with the same bits."""
    gs, model, _ = _model(crack=0.0)
    lanes = [(0.0, 0.0, 0.0), (0.002, 0.5, 0.7), (0.3, 7.0, -1.1), (0.0, 3.0, 0.4), (0.002, 0.5, 0.7)]
    kins = [
        kinematic_parameters(
            gs,
            OperatingCondition(
                speed_rpm=700.0, speed_fluctuation=a, speed_fluctuation_hz=f, speed_fluctuation_phase_rad=p
            ),
        )
        for a, f, p in lanes
    ]
    time_params = pack_batch([model] * len(kins), kins)[18]
    n = len(lanes)
    for b, (a, f, phase) in enumerate(lanes):
        w = 2 * np.pi * f
        for t in (0.0, 0.013, 0.37, 1.0, 1.9, 7.3):
            times = _kinematic_times(t, time_params, (0,) * n)
            tau, dtau = times[:, b]
            assert times[0, 4] == times[0, 1] and times[1, 4] == times[1, 1]
            integral, _ = scipy.integrate.quad(_speed_ratio, 0.0, t, args=(a, w, phase), epsabs=1e-14)
            assert tau == pytest.approx(integral, rel=1e-12, abs=1e-14), (b, t)
            assert dtau == pytest.approx(1 + a * np.cos(w * t + phase), rel=1e-14), (b, t)
            if a:
                closed = t + a / w * (np.sin(w * t + phase) - np.sin(phase))
                assert tau == pytest.approx(closed, rel=1e-14, abs=1e-16), (b, t)
            else:
                assert (tau, dtau) == (t, 1.0)
            # the plain-Python model's kinematic time is the same function
            py_tau, py_dtau = kins[b].kinematic_time(np.array([t]))
            assert (py_tau[0], py_dtau[0]) == pytest.approx((tau, dtau), rel=1e-14, abs=1e-16)
    # a 30 % fluctuation at 7 Hz: τ − t is as large as a/ω·2 ≈ 13.6 ms
    assert abs(_kinematic_times(0.05, time_params, (0,) * n)[0, 2] - 0.05) > 5e-3
    # a batch where no recording fluctuates takes the kinematic time as it is
    steady = pack_batch([model] * 2, [kins[0], kins[3]])[18]
    np.testing.assert_array_equal(_kinematic_times(0.37, steady, (0, 0)), [[0.37, 0.37], [1.0, 1.0]])


def test_analytic_jacobian_matches_finite_differences():
    gs, model, kin = _model()
    packed = pack_batch([model], [kin])
    q0, _ = initial_state(model, kin)
    y = np.concatenate([q0, np.zeros_like(q0)])
    t = 0.0123
    jac = kernels.jac_state(t, y, packed)
    f0 = kernels.rhs_state(t, y, packed)
    for i in (0, 5, 20, 45, 70):
        h = 1e-10 if i < q0.size else 1e-6
        e = np.zeros_like(y)
        e[i] = h
        fd = (kernels.rhs_state(t, y + e, packed) - f0) / h
        np.testing.assert_allclose(jac[:, i], fd, rtol=1e-4, atol=1e-3 * np.abs(fd).max() + 1e-9)


def test_stiffness_lookup_follows_the_tables_and_the_smooth_definition():
    gs, model, kin = _model(crack=0.7)
    rng = np.random.default_rng(0)
    for j, mesh in enumerate(gs.meshes[:9]):
        table, lookup = mesh.stiffness, model.stiffness[j]
        phase = rng.uniform(0, table.period_cycles, 4000)
        k = lookup.at(phase)
        rel = np.abs(k - table.at(phase)) / table.mean_n_per_m
        assert np.median(rel) < 1e-4  # the table itself away from the contact changes
        fit = fit_table(table)
        smooth = smooth_stiffness(fit.coef, fit.bounds, ramp_widths(fit, 0.04), fit.period, phase)
        dev = np.abs(k - smooth) / table.mean_n_per_m  # the lookup of the smooth curve: C² spline of a C²
        assert dev.max() < 1e-4 and np.median(dev) < 1e-7  # curve, largest at the contact ramps' edges
        grid = (np.arange(200 * round(table.period_cycles)) + 0.5) / 200
        k_grid = lookup.at(grid)
        assert np.mean(k_grid) == pytest.approx(table.mean_n_per_m, rel=3e-3)  # ramps keep the mean
        assert k_grid.min() > 0


def test_stiffness_fit_is_numpys_least_squares_fit_of_each_contact_segment():
    """fit_table fits every cycle's double- and single-contact segment in one matrix product; each
    segment's power-basis polynomial must be numpy's own Chebyshev least-squares fit of the table at
    that segment's interior Chebyshev nodes, converted to the power basis."""
    gs = paper_gearset(0.7)
    for mesh in (gs.meshes[0], max(gs.meshes, key=lambda m: m.stiffness.period_cycles)):
        table = mesh.stiffness
        fit = fit_table(table)
        coef, period = fit.coef, fit.period
        split = fit.bounds[1]
        assert 0 < split < 1 and coef.shape == (2 * round(period), 9)
        np.testing.assert_array_equal(fit.bounds[::2], np.arange(round(period) + 1))
        nodes = np.cos(np.pi * (np.arange(32) + 0.5) / 32)
        step = period / len(table.phase_cycles)
        for row in (0, 1, len(coef) - 2, len(coef) - 1):
            c = row // 2
            lo, hi = (c, c + split) if row % 2 == 0 else (c + split, c + 1.0)
            margin = min(1.5 * step, 0.1 * (hi - lo))
            x = 0.5 * (lo + hi) + 0.5 * (hi - lo - 2 * margin) * nodes
            s = 2.0 * (x - lo) / (hi - lo) - 1.0
            fit = np.polynomial.chebyshev.Chebyshev.fit(s, table.at(x), 8, domain=[-1, 1])
            expected = fit.convert(kind=np.polynomial.Polynomial, domain=[-1, 1], window=[-1, 1]).coef
            s_check = np.linspace(-1, 1, 101)
            ours = np.polynomial.polynomial.polyval(s_check, coef[row])
            np.testing.assert_allclose(ours, np.polynomial.polynomial.polyval(s_check, expected), rtol=1e-11)
            table_values = table.at(lo + 0.5 * (s_check + 1) * (hi - lo))
            assert np.median(np.abs(ours - table_values)) < 1e-3 * table.mean_n_per_m


def test_dead_zone_force_vanishes_out_of_contact():
    gs, model, kin = _model(crack=0.0)
    python = python_rhs(model, kin)
    packed = pack_batch([model], [kin])
    n = model.n_dof
    y = np.zeros(2 * n)
    y[gs.dof("sun2", "u")] = -1e-6 * gs.load_direction  # separate the sun-2 meshes only
    # with every other DOF at rest only the load force and the sun-2 meshes can act on sun 2
    free = model.force[gs.dof("sun2", "u")] * model.inv_mass[gs.dof("sun2", "u")]
    g = gs.mesh_rows()
    sun2_meshes = [j for j, m in enumerate(gs.meshes) if m.body_a == "sun2"]
    assert all(g[j] @ y[:n] < 0 for j in sun2_meshes)
    assert python(0.0, y)[n + gs.dof("sun2", "u")] == pytest.approx(free, rel=1e-12)
    assert kernels.rhs_state(0.0, y, packed)[n + gs.dof("sun2", "u")] == pytest.approx(free, rel=1e-12)


def test_a_recording_is_bit_identical_alone_and_in_any_batch():
    short = SimulationOptions(duration_s=0.02, transient_s=0.0, seed=4, store_dofs=False)
    runs = [
        (paper_gearset(0.3), OperatingCondition(speed_rpm=700.0, load_nm=600.0), short),
        (
            paper_gearset(0.0),
            OperatingCondition(
                speed_rpm=712.0, load_nm=0.0, speed_fluctuation=0.002, speed_fluctuation_hz=0.5
            ),
            SimulationOptions(duration_s=0.02, transient_s=0.0, seed=5, store_dofs=False),
        ),
        (  # more mesh damping (ζ 0.20): pinned to the others' 19 substeps, whatever its bounds give
            paper_gearset(0.7, mesh_damping_s=3.3e-6),
            OperatingCondition(speed_rpm=690.0, load_nm=1000.0),
            SimulationOptions(duration_s=0.02, transient_s=0.0, seed=4, store_dofs=False, substeps=19),
        ),
        (paper_gearset(0.5), OperatingCondition(speed_rpm=705.0, load_nm=0.0), short),  # teeth separate
        (paper_gearset(0.1), OperatingCondition(speed_rpm=700.0, load_nm=300.0), short),
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        alone = [simulate(*run) for run in runs]
        together = simulate_batch(runs)  # lanes 0-3 in one vector, lane 4 alone (simd.WIDE = 4)
        reordered = simulate_batch(runs[::-1])[::-1]
    assert simd.WIDE < len(runs) < 2 * simd.WIDE
    for a, b, c in zip(alone, together, reordered, strict=True):
        assert b.stats["batch_size"] == 5
        assert a.contact_loss_fraction == b.contact_loss_fraction == c.contact_loss_fraction
        for sensor in SENSORS:
            np.testing.assert_array_equal(a.sensors[sensor], b.sensors[sensor])
            np.testing.assert_array_equal(a.sensors[sensor], c.sensors[sensor])
    assert together[0].displacement.shape == (0, 39)  # store_dofs=False


def test_the_schemes_stability_radius_is_its_analytic_root_locus():
    """Undamped, the velocity drops out and the fourth-order Störmer formula's characteristic
    polynomial has the root −1 at ω·dt = √2 (its stability limit). On a slow damped mode the largest
    root is the physical one, exp(−ζω·dt) in modulus to the scheme's order: the velocity is tied to
    the displacements, so no neutral root (an undamped velocity offset) is left. The velocity's
    second difference of the accelerations keeps the limit at √2 up to ζ = 0.18 (the paper set's top
    mesh modes); more damping lowers it."""
    assert UNDAMPED_STABILITY_LIMIT == np.sqrt(2.0)
    r = integrators.stability_radius(np.sqrt(2.0) * np.array([0.999, 1.0, 1.001]), 0.0)
    assert r[0] < 1.0 and r[1] == pytest.approx(1.0, abs=1e-9) and r[2] > 1.0 + 1e-3
    x, zeta = 0.01, np.array([0.05, 0.2, 0.5])
    radius = integrators.stability_radius(x, zeta)
    np.testing.assert_allclose(radius, np.exp(-zeta * x), rtol=0, atol=1e-6)
    assert np.all(radius < 1.0 - 1e-4)
    x = np.sqrt(2.0) * np.array([0.999, 1.001])
    for zeta in (0.05, 0.1, 0.18):
        r = integrators.stability_radius(x, zeta)
        assert r[0] <= 1.0 + 1e-9 < 1.0 + 1e-3 < r[1], zeta
    # more damping lowers it: about 1.09 at ζ = 0.3
    assert integrators.stability_radius(1.08, 0.3) <= 1.0 + 1e-9 < integrators.stability_radius(1.10, 0.3)
    # without the second difference (δ = (0.5,) on a_{n-1} alone) ζ = 0.18 would stop it near 0.97


def test_step_is_bounded_by_the_modes_the_band_and_the_mesh_period():
    gs = paper_gearset(0.0)
    options = SimulationOptions()
    paper = choose_substeps(gs, OperatingCondition(speed_rpm=700.0), options)
    # stability on the 19.1 kHz top mode with margin 0.88: ceil(2π·19.1e3 / (0.88·5120·√2)) = 19
    assert paper == 19
    omega, zeta = modal_frequencies_and_damping(gs)
    assert omega.max() == pytest.approx(120.1e3, rel=1e-3) and zeta.max() == pytest.approx(0.18, abs=0.01)
    assert paper == math.ceil(omega.max() / (0.88 * 5120 * UNDAMPED_STABILITY_LIMIT))
    radius = {s: integrators.stability_radius(omega / (0.88 * 5120 * s), zeta).max() for s in (18, 19)}
    assert radius[18] > 1.0 + 1e-6 and radius[19] <= 1.0 + 1e-9  # the fewest stable steps
    assert stable_substeps(gs, 5120.0, 1.0) == 17 < paper  # no margin
    assert substep_bounds(gs, OperatingCondition(speed_rpm=700.0), options)["accuracy"] == 19  # ceil(π/0.17)
    # far above the paper's speed the mesh period binds: shortened with a warning naming the numbers
    fast = OperatingCondition(speed_rpm=30_000.0)
    with pytest.warns(RuntimeWarning, match=r"speed_rpm=30000: .* exceeds 1/100 of the mesh period"):
        sub = choose_substeps(gs, fast, SimulationOptions(allow_aliasing=True))
    f_mesh = 78 * 0.2 * 30_000 / 60  # ring-2 teeth x carrier speed
    assert 1 / (5120 * sub) <= 1 / (MIN_STEPS_PER_MESH_CYCLE * f_mesh) < 1 / (5120 * (sub - 1))
    # 1e6 rpm: refused before any work, naming the mesh frequency and the steps it would need
    with pytest.raises(InputError, match=r"speed_rpm=1e\+06: the fastest mesh runs at 2\.6e\+05 Hz.*steps"):
        choose_substeps(gs, OperatingCondition(speed_rpm=1e6), SimulationOptions(allow_aliasing=True))


def test_given_substeps_below_the_stable_bound_warn():
    """Below 17 substeps (no margin) the scheme is unstable on the paper set's top mode, yet a run there
    need not diverge (contact loss bounds the growth: 5-21 % off LSODA at 16), so asking for it warns;
    from the bound on it does not."""
    gs, condition = paper_gearset(0.0), OperatingCondition(speed_rpm=700.0, load_nm=500.0)
    with pytest.warns(RuntimeWarning, match=rf"substeps=16 is below 17, .* gear set '{gs.name}'"):
        assert choose_substeps(gs, condition, SimulationOptions(substeps=16)) == 16
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert choose_substeps(gs, condition, SimulationOptions(substeps=17)) == 17


def test_sampling_below_twice_the_mesh_frequency_is_refused_unless_allowed():
    gs = paper_gearset(0.0)
    short = {"duration_s": 0.05, "transient_s": 0.0}
    with pytest.raises(
        InputError, match=r"fs_hz=200 Hz is below 2 x the highest mesh harmonic.*182\.0 Hz.*364\.0 Hz"
    ):
        simulate(
            gs, OperatingCondition(speed_rpm=700.0, load_nm=500.0), SimulationOptions(fs_hz=200, **short)
        )
    with pytest.raises(InputError, match=r"5 x 182\.0 Hz"):
        simulate(
            gs, OperatingCondition(speed_rpm=700.0), SimulationOptions(fs_hz=1000, mesh_harmonics=5, **short)
        )
    r = simulate(
        gs,
        OperatingCondition(speed_rpm=700.0, load_nm=500.0),
        SimulationOptions(fs_hz=200, allow_aliasing=True, **short),
    )
    assert r.sensors["sun2_accel"].shape == (10,) and np.all(np.isfinite(r.sensors["sun2_accel"]))


@pytest.mark.filterwarnings("ignore:substeps=1 is below:RuntimeWarning")
def test_divergence_is_detected_and_names_the_parameter_set():
    gs = paper_gearset(0.0)
    with pytest.raises(SimulationDivergedError, match="load_nm=500"):
        simulate(
            gs,
            OperatingCondition(speed_rpm=700.0, load_nm=500.0),
            SimulationOptions(duration_s=0.05, transient_s=0.0, substeps=1),
        )
    runs = [
        (
            gs,
            OperatingCondition(speed_rpm=700.0, load_nm=500.0),
            SimulationOptions(duration_s=0.02, transient_s=0.0, substeps=1),
        ),
        (
            gs,
            OperatingCondition(speed_rpm=700.0, load_nm=500.0),
            SimulationOptions(duration_s=0.02, transient_s=0.0, substeps=1, seed=1),
        ),
    ]
    out = simulate_batch(runs, return_exceptions=True)
    assert all(isinstance(r, SimulationDivergedError) for r in out)


def _frame_model(fluctuation=None):
    """The paper set with sensors on the ring along x, y and 0.4 rad, and its rotational one."""
    gs = paper_gearset(0.0)
    sensors = {"x": ("ring", 0.0), "y": ("ring", np.pi / 2), "d": ("ring", 0.4), "u": ("ring", "u")}
    model = compile_model(gs, 0.0, sensors)
    kin = kinematic_parameters(gs, OperatingCondition(speed_rpm=700.0, **(fluctuation or {})))
    return gs, pack_batch([model], [kin]), kin


def _sensor_values(packed, t, q, v, a):
    out = np.full((1, 4, 1), np.nan)
    kernels.sensor_values(t, q, v, a, packed, out, 0, (0,))
    return out[0, :, 0]


def _rotation(theta):
    return np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])


def test_sensor_is_the_fixed_frame_acceleration_of_a_point_of_the_carrier_frame():
    """The DOFs are in the carrier frame turning at Ω = 2π f_c: a body at rest there at offset d moves on
    a circle in the fixed frame (centripetal acceleration Ω²|d| towards the axis), one moving at constant
    velocity v there has the Coriolis acceleration 2Ω|v| perpendicular to it."""
    gs, packed, kin = _frame_model()
    omega = 2 * np.pi * kin.frame_rate_hz[0]
    assert omega == pytest.approx(2 * np.pi * 700 / 60 * 0.2, rel=1e-12)  # carrier at 0.2 x input speed
    ix, iy = gs.dof("ring", "x"), gs.dof("ring", "y")
    n = gs.n_dof
    zero = np.zeros(n)
    t = 0.123
    rot = _rotation(omega * t)
    d = np.array([3e-6, -4e-6])  # |d| = 5 µm
    q = zero.copy()
    q[[ix, iy]] = d
    x, y, along, u = _sensor_values(packed, t, q, zero, zero)
    assert np.hypot(x, y) == pytest.approx(omega**2 * 5e-6, rel=1e-12)
    np.testing.assert_allclose([x, y], -(omega**2) * rot @ d, rtol=1e-12)  # towards the axis
    assert along == pytest.approx(x * np.cos(0.4) + y * np.sin(0.4), rel=1e-12) and u == 0.0
    v = zero.copy()
    v[[ix, iy]] = [6e-4, 8e-4]  # |v| = 1 mm/s
    x, y, along, u = _sensor_values(packed, t, zero, v, zero)
    assert np.hypot(x, y) == pytest.approx(2 * omega * 1e-3, rel=1e-12)
    np.testing.assert_allclose([x, y], 2 * omega * rot @ np.array([-8e-4, 6e-4]), rtol=1e-12)
    assert np.dot([x, y], rot @ [6e-4, 8e-4]) == pytest.approx(0.0, abs=1e-15)  # perpendicular to v
    # a body accelerating in the carrier frame: that acceleration, turned into the fixed frame
    a = zero.copy()
    a[[ix, iy, gs.dof("ring", "u")]] = [2.0, -1.0, 0.5]
    x, y, along, u = _sensor_values(packed, t, zero, zero, a)
    np.testing.assert_allclose([x, y], rot @ [2.0, -1.0], rtol=1e-14)
    assert u == 0.5


def test_sensor_matches_the_second_derivative_of_the_fixed_frame_position():
    """Independent of the formula: r(t) = R(Ω t)(d + v s + a s²/2) (s = t − t0) differentiated twice by
    central differences (h = 0.1 ms: truncation (Ωh)²/12 ~ 2e-8, rounding ~1e-10 relative)."""
    gs, packed, kin = _frame_model()
    omega = 2 * np.pi * kin.frame_rate_hz[0]
    ix, iy = gs.dof("ring", "x"), gs.dof("ring", "y")
    d, v, a = np.array([3e-6, -4e-6]), np.array([2e-4, 5e-4]), np.array([1e-3, 3e-3])
    t0, h = 0.37, 1e-4

    def position(t):
        s = t - t0
        return _rotation(omega * t) @ (d + v * s + 0.5 * a * s**2)

    second = (position(t0 + h) - 2 * position(t0) + position(t0 - h)) / h**2
    q, qd, qdd = (np.zeros(gs.n_dof) for _ in range(3))
    q[[ix, iy]], qd[[ix, iy]], qdd[[ix, iy]] = d, v, a
    x, y, _, _ = _sensor_values(packed, t0, q, qd, qdd)
    np.testing.assert_allclose([x, y], second, rtol=1e-6)


def test_sensors_from_states_turn_the_model_accelerations_into_the_fixed_frame():
    """kernels.sensors_from_states: the accelerations of the model at each state, seen from the fixed
    frame (carrier angle θ = 2π f_c τ(t), rate Ω = 2π f_c dτ/dt, the fluctuation's own angular
    acceleration neglected by design)."""
    gs, packed, kin = _frame_model(FLUCTUATION)
    ix, iy, iu = gs.dof("ring", "x"), gs.dof("ring", "y"), gs.dof("ring", "u")
    rng = np.random.default_rng(5)
    times = np.array([0.0, 0.4, 1.3])
    ys = rng.normal(scale=[1e-6] * gs.n_dof + [1e-3] * gs.n_dof, size=(3, 2 * gs.n_dof)).T
    sensors, accs, _ = kernels.sensors_from_states(times, np.ascontiguousarray(ys), packed)
    python = python_rhs(compile_model(gs, 0.0, {"x": ("ring", 0.0)}), kin)
    for c, t in enumerate(times):
        np.testing.assert_allclose(accs[c], python(t, ys[:, c])[gs.n_dof :], rtol=1e-9, atol=1e-6)
        tau, dtau = kin.kinematic_time(t)
        theta, omega = 2 * np.pi * kin.frame_rate_hz[0] * tau, 2 * np.pi * kin.frame_rate_hz[0] * dtau
        q, v, a = ys[[ix, iy], c], ys[gs.n_dof + np.array([ix, iy]), c], accs[c, [ix, iy]]
        fixed = _rotation(theta) @ (a + 2 * omega * np.array([-v[1], v[0]]) - omega**2 * q)
        expected = [fixed[0], fixed[1], fixed @ [np.cos(0.4), np.sin(0.4)], accs[c, iu]]
        np.testing.assert_allclose(sensors[:, c], expected, rtol=1e-12, atol=1e-12 * np.abs(fixed).max())
