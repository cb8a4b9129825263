"""Spectral acceptance of the paper preset, checked on the simulated signals (not on the inputs):
healthy peaks at f1 = 168 Hz, f2 = 182 Hz and harmonics, impulses every 1/f2; cracked sun 2:
impulses every 1/fs2 (fs2 = 18.2 Hz) and sidebands k·f2 ± m·fs2 growing with the crack level.
Also the result object, warnings and errors, and `gearml simulate`."""

from __future__ import annotations

import json
import os
import warnings

import numpy as np
import pytest
import scipy.signal

from gearml.cli import main
from gearml.physics import kernels
from gearml.physics.presets import paper_gearset
from gearml.physics.simulate import OperatingCondition, SimulationOptions, decimate, simulate
from gearml.signals.spectrum import amplitude_spectrum, one_sided_spectrum
from tests.conftest import REPO_ROOT

FS = 5120.0
F1, F2, FS2, FC = 168.0, 182.0, 18.2, 700 / 60 * 0.2
LEVELS = (0.0, 0.3, 0.5, 0.7)


@pytest.fixture(scope="module")
def runs():
    condition = OperatingCondition(speed_rpm=700.0, load_nm=500.0)
    return {c: simulate(paper_gearset(c), condition, SimulationOptions()) for c in LEVELS}


def _peak_amplitude(freq, amp, f0, tol=0.6):
    return amp[np.abs(freq - f0) <= tol].max()


def _is_spectral_peak(freq, amp, f0, factor=5.0):
    """amplitude at f0 stands ``factor`` times above the median of the band f0 ± 15 Hz."""
    band = (np.abs(freq - f0) <= 15) & (np.abs(freq - f0) > 1.5)
    return _peak_amplitude(freq, amp, f0) > factor * np.median(amp[band])


def _autocorrelation(x):
    x = x - x.mean()
    c = scipy.signal.correlate(x, x, mode="full", method="fft")[len(x) - 1 :]
    return c / c[0]


def _sideband_sum(result, sensor):
    freq, amp = amplitude_spectrum(result.sensors[sensor], result.fs_hz)
    return sum(
        _peak_amplitude(freq, amp, k * F2 + s * m * FS2)
        for k in range(1, 6)
        for m in (1, 2, 3)
        for s in (-1, 1)
    )


def test_amplitude_spectrum_shows_a_sine_at_its_amplitude_and_is_the_feature_bank_spectrum():
    n = 10240  # 2 s at 5120 Hz: 0.5 Hz lines; 182 Hz and 18.2 Hz are not on bins
    t = np.arange(n) / FS
    x = 3.0 + 2.5 * np.sin(2 * np.pi * 200.0 * t) + 0.4 * np.cos(2 * np.pi * 50.0 * t)
    freq, amp = amplitude_spectrum(x, FS)
    assert freq.shape == amp.shape == (n // 2 + 1,)
    np.testing.assert_allclose(freq, np.arange(n // 2 + 1) * FS / n)
    assert amp[400] == pytest.approx(2.5, rel=1e-12) and amp[100] == pytest.approx(0.4, rel=1e-12)
    assert amp[0] < 1e-12  # mean removed
    # Hann leakage: the adjacent lines carry half the amplitude, the rest (almost) nothing
    assert amp[399] == pytest.approx(1.25, rel=1e-12) and amp[401] == pytest.approx(1.25, rel=1e-12)
    assert np.delete(amp, [99, 100, 101, 399, 400, 401]).max() < 1e-10
    ref = one_sided_spectrum(x[None, :], FS, window="hann")[1][0]
    np.testing.assert_array_equal(amp, ref)
    with pytest.raises(ValueError, match="one record"):
        amplitude_spectrum(np.ones((2, 8)), FS)


def test_reported_characteristic_frequencies(runs):
    freqs = runs[0.0].frequencies_hz
    assert freqs["f1"] == pytest.approx(F1) and freqs["f2"] == pytest.approx(F2)
    assert freqs["fs2"] == pytest.approx(FS2)


def test_healthy_spectrum_has_mesh_frequencies_and_harmonics(runs):
    r = runs[0.0]
    freq, amp = r.spectrum("sun2_torsional_accel")
    for f in (F1, F2, 2 * F1, 2 * F2, 3 * F2, 4 * F2, 5 * F2):
        assert _is_spectral_peak(freq, amp, f), f
    # the ten largest spectral peaks are all harmonics of f1 or f2
    peaks, _ = scipy.signal.find_peaks(amp, distance=4)
    top = freq[peaks[np.argsort(amp[peaks])[::-1][:10]]]
    for f in top:
        assert (
            min(abs(f - k * F1) for k in range(1, 16)) < 0.6
            or min(abs(f - k * F2) for k in range(1, 15)) < 0.6
        ), f
    # in the fixed frame the carrier rotation moves each mesh harmonic of the sun's translation to k·f ± fc
    freq, amp = r.spectrum("sun2_accel")
    for k in (3, 4, 5):
        for s in (-1, 1):
            assert _is_spectral_peak(freq, amp, k * F2 + s * FC), (k, s)


def test_healthy_response_repeats_every_mesh_period(runs):
    for sensor in ("sun2_torsional_accel", "sun2_accel"):
        acf = _autocorrelation(runs[0.0].sensors[sensor])
        lag = 10 + int(np.argmax(acf[10:40]))  # strongest repetition between 2 and 8 ms
        assert lag / FS == pytest.approx(1 / F2, abs=1.5 / FS), sensor


def test_cracked_response_has_impulses_every_fault_period(runs):
    for sensor in ("sun2_accel", "sun2_torsional_accel"):
        x = runs[0.7].sensors[sensor]
        envelope = np.abs(scipy.signal.hilbert(x - x.mean()))
        acf = _autocorrelation(envelope)
        lag = 150 + int(np.argmax(acf[150:400]))  # 29 ms .. 78 ms
        assert lag / FS == pytest.approx(1 / FS2, abs=3 / FS), sensor
        assert acf[lag] > 0.4
        freq, amp = amplitude_spectrum(envelope, FS)
        assert _is_spectral_peak(freq, amp, FS2, factor=10.0)
    # healthy: no 1/fs2 periodicity in the envelope
    x = runs[0.0].sensors["sun2_accel"]
    envelope = np.abs(scipy.signal.hilbert(x - x.mean()))
    lag = 150 + int(np.argmax(_autocorrelation(envelope)[150:400]))
    assert abs(lag / FS - 1 / FS2) > 3 / FS


def test_fault_sidebands_grow_with_crack_level(runs):
    for sensor in ("sun2_accel", "sun2_torsional_accel"):
        sums = [_sideband_sum(runs[c], sensor) for c in LEVELS]
        assert all(b > a for a, b in zip(sums, sums[1:], strict=False)), (sensor, sums)
        assert sums[-1] > 3 * sums[0]
    freq, amp = runs[0.7].spectrum("sun2_torsional_accel")
    for k, m in ((3, 1), (4, 1), (5, 2)):
        for s in (-1, 1):
            assert _is_spectral_peak(freq, amp, k * F2 + s * m * FS2, factor=3.0), (k, m, s)


def test_rms_and_housing_signal(runs):
    rms = [runs[c].sensors["sun2_accel"].std() for c in LEVELS]
    assert all(b > a for a, b in zip(rms, rms[1:], strict=False))
    housing = runs[0.0].sensors["housing_accel"]
    assert housing.shape == (10240,) and 0 < housing.std() < runs[0.0].sensors["sun2_accel"].std() * 10


def _fixed_frame(result, body, direction_rad, t):
    """Acceleration of ``body`` in the fixed frame along ``direction_rad``, rebuilt from the result's
    carrier-frame DOFs: R(θ)(a + 2ΩJv − Ω²d), θ = 2π f_c τ(t), Ω = 2π f_c dτ/dt, f_c = 0.2 f_in."""
    c = result.condition
    a_, f_, p_ = c.speed_fluctuation, c.speed_fluctuation_hz, c.speed_fluctuation_phase_rad
    w = 2 * np.pi * f_
    tau = t + a_ / w * (np.sin(w * t + p_) - np.sin(p_))
    dtau = 1 + a_ * np.cos(w * t + p_)
    f_c = 0.2 * c.speed_hz
    theta, omega = 2 * np.pi * f_c * tau, 2 * np.pi * f_c * dtau
    d = [result.dof(f"{body}.{k}") for k in "xy"]
    v = [result.dof(f"{body}.{k}", "velocity") for k in "xy"]
    a = [result.dof(f"{body}.{k}", "acceleration") for k in "xy"]
    ax = a[0] - 2 * omega * v[1] - omega**2 * d[0]
    ay = a[1] + 2 * omega * v[0] - omega**2 * d[1]
    fx = np.cos(theta) * ax - np.sin(theta) * ay
    fy = np.sin(theta) * ax + np.cos(theta) * ay
    return fx * np.cos(direction_rad) + fy * np.sin(direction_rad)


@pytest.mark.parametrize("factor", [1, 2, 17, 20])
def test_decimate_is_resample_poly_at_the_samples_asked_for(factor):
    """The sensors' decimator computes only the kept output samples; they must be scipy's
    ``resample_poly(x, 1, factor)`` bit for bit (same Kaiser filter, alignment, zeros beyond both ends
    and summation order), at the start, in the middle, at the end and for an empty range; and a tone
    well inside the pass band must come through with unit gain."""
    rng = np.random.default_rng(factor)
    x = rng.standard_normal(300 * factor + factor // 2)
    reference = scipy.signal.resample_poly(x, 1, factor)
    for start, count in [(0, len(reference)), (0, 7), (25, 100), (len(reference) - 5, 5), (10, 0)]:
        y = decimate(x, factor, start, count)
        assert y.shape == (count,)
        np.testing.assert_array_equal(y, reference[start : start + count])
    n = 4000 * factor
    tone = np.sin(2 * np.pi * 0.05 / factor * np.arange(n))  # 0.1 of the output Nyquist
    y = decimate(tone, factor, 500, 2000)
    np.testing.assert_allclose(y, np.sin(2 * np.pi * 0.05 * (500 + np.arange(2000))), atol=2e-3)
    with pytest.raises(ValueError, match="factor >= 1"):
        decimate(x, 0, 0, 1)


@pytest.mark.parametrize("direction", [np.pi / 2, 0.3], ids=["y (default)", "0.3 rad"])
def test_housing_signal_is_the_ring_acceleration_in_the_fixed_frame(direction):
    """``housing_accel`` is the ring's acceleration in the fixed frame along the sensor direction. With
    one step per output sample the sensor is not decimated (resample_poly by 1 is the identity) and
    the stored DOFs are the states of the very steps the sensor was computed at, so the two agree to
    rounding (a few float64 operations: 1e-12 of the signal's peak; the Coriolis and centripetal terms
    alone are ~1e-3 of it, another body's motion O(1)). fs = 204.8 kHz keeps ω_max·dt = 0.59 within
    the multistep scheme's limit (√2 on the ζ = 0.18 mesh modes)."""
    fs, transient = 204_800.0, 0.01
    condition = OperatingCondition(
        speed_rpm=700.0, load_nm=500.0, speed_fluctuation=0.05, speed_fluctuation_hz=30.0
    )
    options = SimulationOptions(
        fs_hz=fs, duration_s=0.02, transient_s=transient, substeps=1, sensor_direction_rad=direction
    )
    r = simulate(paper_gearset(0.0), condition, options)
    x = r.sensors["housing_accel"]
    assert np.array_equal(scipy.signal.resample_poly(x, 1, 1), x)
    t = (round(transient * fs) + np.arange(len(x))) * (1.0 / fs)  # kernel time counts the transient
    ring = _fixed_frame(r, "ring", direction, t)
    peak = np.abs(x).max()
    np.testing.assert_allclose(x, ring, rtol=1e-12, atol=1e-12 * peak)
    # the frame terms matter at this tolerance, and other bodies are far off
    plain = r.dof("ring.x", "acceleration") * np.cos(direction) + r.dof("ring.y", "acceleration") * np.sin(
        direction
    )
    assert np.abs(x - plain).max() > 1e-6 * peak
    for other in ("carrier", "sun2", "sun1"):
        assert np.abs(x - _fixed_frame(r, other, direction, t)).max() > 0.1 * peak, other
    # the sun-2 sensor is sun 2's, the torsional one its rotational acceleration
    sun2 = r.sensors["sun2_accel"]
    np.testing.assert_allclose(
        sun2, _fixed_frame(r, "sun2", direction, t), rtol=1e-12, atol=1e-12 * np.abs(sun2).max()
    )
    np.testing.assert_array_equal(r.sensors["sun2_torsional_accel"], r.dof("sun2.u", "acceleration"))


def test_result_object(runs, tmp_path):
    r = runs[0.3]
    df = r.to_dataframe()
    assert list(df.columns[:3]) == ["time_s", "sun2_accel", "housing_accel"]
    assert len(df) == 10240 and np.all(np.diff(df.time_s) == pytest.approx(1 / FS))
    wide = r.to_dataframe(dofs=True)
    assert "sun2.y_disp_m" in wide and "ring.u_acc_m_per_s2" in wide
    assert r.displacement.shape == (10240, 39)
    # vibratory coordinates: no drift of the displacements or velocities over the record
    u = r.dof("sun2.u")
    assert abs(u[:5120].mean() - u[5120:].mean()) < 0.01 * abs(u.mean())
    assert abs(r.dof("sun2.u", "velocity").mean()) < 0.05 * r.dof("sun2.u", "velocity").std()
    assert (
        r.stats["steps"] > 0
        and r.stats["rhs_evaluations"] == r.stats["steps"] + 3 * kernels.START_STEPS
        and r.stats["wall_time_s"] > 0
    )
    fig = r.plot()
    fig.savefig(tmp_path / "fig.png")
    assert (tmp_path / "fig.png").stat().st_size > 10_000


def test_mean_sun2_mesh_force_carries_the_load(runs):
    """Dynamic equilibrium: the time-mean sun-2 mesh forces balance load + drag torque."""
    gs = paper_gearset(0.0)
    r = runs[0.0]
    g = gs.mesh_rows()
    torque = 0.0
    for j, m in enumerate(gs.meshes):
        if m.body_a == "sun2":
            delta = r.displacement @ g[j]
            phase = (
                m.cycles_per_input_rev * 700 / 60 * (r.time_s + r.options.transient_s) + m.phase_offset_cycles
            )
            torque += np.mean(m.stiffness.at(phase) * delta) * gs.body("sun2").radius_m
    assert torque == pytest.approx(500.0 + gs.drag_torque_nm, rel=0.02)


def test_bad_conditions_and_warnings():
    with pytest.raises(ValueError, match="load_nm"):
        OperatingCondition(speed_rpm=700.0, load_nm=-10.0)
    with pytest.raises(ValueError, match="speed_rpm"):
        OperatingCondition(speed_rpm=0.0, load_nm=100.0)
    with pytest.raises(ValueError, match="fs_hz"):
        SimulationOptions(fs_hz=-1)
    short = SimulationOptions(duration_s=0.1, transient_s=0.02)
    with pytest.warns(RuntimeWarning, match="exceeds the rated"):
        simulate(paper_gearset(0.0), OperatingCondition(speed_rpm=700.0, load_nm=1500.0), short)
    # a large transmission error at no load opens the teeth: warned, response still finite
    with pytest.warns(RuntimeWarning, match="tooth separation"):
        r = simulate(
            paper_gearset(0.0, transmission_error_m=5e-6),
            OperatingCondition(speed_rpm=700.0, load_nm=0.0),
            short,
        )
    assert max(r.contact_loss_fraction.values()) > 0.01 and np.all(np.isfinite(r.sensors["sun2_accel"]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        simulate(paper_gearset(0.0), OperatingCondition(speed_rpm=700.0, load_nm=200.0), short)


def test_seed_randomises_mesh_phase_reproducibly():
    short = SimulationOptions(duration_s=0.1, transient_s=0.02, seed=7)
    a = simulate(paper_gearset(0.5), OperatingCondition(speed_rpm=700.0, load_nm=200.0), short)
    b = simulate(paper_gearset(0.5), OperatingCondition(speed_rpm=700.0, load_nm=200.0), short)
    c = simulate(
        paper_gearset(0.5),
        OperatingCondition(speed_rpm=700.0, load_nm=200.0),
        SimulationOptions(duration_s=0.1, transient_s=0.02, seed=8),
    )
    np.testing.assert_array_equal(a.sensors["sun2_accel"], b.sensors["sun2_accel"])
    assert not np.allclose(a.sensors["sun2_accel"], c.sensors["sun2_accel"])


def test_simulate_cli_writes_signals_and_plots(tmp_path, capsys):
    out = tmp_path / "sim"
    assert (
        main(
            [
                "simulate",
                "--crack-level",
                "0",
                "0.5",
                "--duration-s",
                "0.2",
                "--transient-s",
                "0.02",
                "--load-nm",
                "300",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    files = sorted(p.name for p in out.iterdir())
    assert "summary.json" in files and sum(f.endswith(".npz") for f in files) == 2
    assert sum(f.endswith(".png") for f in files) == 2
    data = np.load(out / "sim_crack50_300nm_700rpm.npz")
    assert data["sensor_sun2_accel"].shape == (1024,) and data["displacement"].shape == (1024, 39)
    summary = json.loads((out / "summary.json").read_text())
    assert summary[1]["crack_level"] == 0.5
    assert main(["simulate", "--duration-s", "0.1", "--format", "csv", "--out", str(out), "--overwrite"]) == 0
    assert main(["simulate", "--load-nm", "-5", "--out", str(out)]) == 1
    assert "load_nm must be finite and >= 0" in capsys.readouterr().err


def test_simulate_never_overwrites_without_asking(tmp_path, capsys):
    """An existing output (a user's file, a symbolic link to one outside --out) is refused before anything
    is simulated; --overwrite replaces the link itself, never its target; two crack levels that would
    share a file name are refused (0.3 and 0.304 used to write one file)."""
    out = tmp_path / "sim"
    out.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (out / "summary.json").symlink_to(victim)
    (out / "sim_crack00_500nm_700rpm.csv").write_text("notes")
    short = ["--duration-s", "0.05", "--transient-s", "0", "--format", "csv", "--out", str(out)]
    assert main(["simulate", *short]) == 1
    err = capsys.readouterr().err
    assert "sim_crack00_500nm_700rpm.csv, summary.json already exist(s); give --overwrite" in err
    assert victim.read_text() == "precious" and (out / "sim_crack00_500nm_700rpm.csv").read_text() == "notes"
    assert sorted(p.name for p in out.iterdir()) == ["sim_crack00_500nm_700rpm.csv", "summary.json"]
    assert main(["simulate", *short, "--overwrite"]) == 0
    assert victim.read_text() == "precious"  # the link was replaced, not written through
    assert not (out / "summary.json").is_symlink() and json.loads((out / "summary.json").read_text())
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary file left
    assert main(["simulate", "--crack-level", "0.3", "0.3", *short, "--overwrite"]) == 1
    assert "two outputs would be written to the same file" in capsys.readouterr().err
    assert main(["simulate", "--crack-level", "0.3", "0.304", *short, "--overwrite"]) == 0
    assert {"sim_crack30_500nm_700rpm.csv", "sim_crack30.4_500nm_700rpm.csv"} <= {
        p.name for p in out.iterdir()
    }
    umask = os.umask(0)
    os.umask(umask)
    assert (out / "summary.json").stat().st_mode & 0o777 == 0o666 & ~umask  # as a plain open makes it


def test_file_stems_name_the_values_and_stay_valid_file_names():
    from gearml.commands.simulate import file_stem
    from gearml.paths import check_name

    assert file_stem(0.3, 500.0, 700.0) == "sim_crack30_500nm_700rpm"
    assert file_stem(0.3000001, 500.0, 700.0) == "sim_crack30.00001_500nm_700rpm"  # not merged with 0.3
    assert file_stem(0.0, 1e6, 700.0) == "sim_crack00_1000000nm_700rpm"
    assert file_stem(0.0, 1e20, 700.0) == "sim_crack00_1e20nm_700rpm"
    assert check_name(file_stem(0.123456789, 1e20, 1e-3) + ".npz")


def test_simulate_cli_refuses_unresolvable_inputs_in_one_line(tmp_path, capsys):
    """Issue 12: fs below twice the mesh line, and a speed whose mesh period the step cannot resolve,
    are errors naming the numbers (exit 1, one line, nothing written); aliasing can be allowed."""
    out = tmp_path / "sim"
    short = ["--duration-s", "0.05", "--transient-s", "0", "--out", str(out)]
    assert main(["simulate", "--fs-hz", "200", *short]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gearml simulate: error: fs_hz=200 Hz is below 2 x")
    assert "182.0 Hz" in err[0] and "--allow-aliasing" in err[0]
    assert main(["simulate", "--speed-rpm", "1e6", *short]) == 1  # aliasing first: 260 kHz mesh at 5120 Hz
    assert "fs_hz=5120 Hz is below" in capsys.readouterr().err
    long = ["--duration-s", "2", "--out", str(out)]  # 2.2 s at 5079 steps per sample: 5.7e7 steps
    assert main(["simulate", "--speed-rpm", "1e6", "--allow-aliasing", *long]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the fastest mesh runs at 2.6e+05 Hz" in err[0] and "steps" in err[0]
    assert not out.exists()
    assert main(["simulate", "--fs-hz", "200", "--allow-aliasing", *short]) == 0
    assert (out / "summary.json").is_file()


def test_simulate_cli_takes_a_machine_file_and_damage_specs(tmp_path, capsys):
    """One simulation per --damage spec on any machine file, the channels named by its sensors, the file
    names by the damage; bad specs and options that do not go together are refused in one line."""
    phm = str(REPO_ROOT / "experiments" / "machines" / "phm09_spur.toml")
    out = tmp_path / "sim"
    short = ["--duration-s", "0.05", "--transient-s", "0.02", "--fs-hz", "10240", "--out", str(out)]
    assert main(["simulate", phm, "--damage", "healthy", "input_32t:chip=0.5", *short]) == 0
    capsys.readouterr()
    data = np.load(out / "sim_input_32t-chip50_50nm_1800rpm.npz")  # the file's nominal load and speed
    assert data["sensor_input_accel"].shape == (512,) and "sensor_output_accel" in data
    summary = json.loads((out / "summary.json").read_text())
    assert [s["damage"] for s in summary] == ["healthy", "input_32t:chip=0.5"]
    assert set(summary[0]["rms_m_per_s2"]) == {"input_accel", "output_accel"}
    assert summary[0]["frequencies_hz"]["mesh_stage1"] == pytest.approx(960.0)
    paper = ["--damage", "stage2_sun:crack=0.3", *short[:4], "--out", str(tmp_path / "p")]
    assert main(["simulate", *paper]) == 0
    assert (tmp_path / "p" / "sim_stage2_sun-crack30_500nm_700rpm.npz").is_file()  # the paper preset
    for argv, code, message in (
        ([phm, "--damage", "moon:crack=0.2"], 1, "has no gear 'moon'"),
        ([phm, "--damage", "input_32t:dent=0.2"], 1, "kind must be one of"),
        ([phm, "--crack-level", "0.3"], 2, "--crack-level is the paper preset's sun-2 crack"),
        ([phm, "--speed-rpm", "100"], 1, "outside gearbox 'phm09_spur' range 1620-3300 rpm"),
        ([phm, "--damage", "input_32t:crack=1.0"], 1, "up to 0."),
    ):
        assert main(["simulate", *argv, *short, "--overwrite"]) == code
        err = capsys.readouterr().err.strip().splitlines()
        assert message in err[-1], err
