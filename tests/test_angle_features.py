"""Angle-domain feature functions: names, invariance to gain and speed, a bearing fault found by the
squared-envelope features in the kurtogram's band, and the errors on bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gearml.errors import InputError
from gearml.features.angle import angle_feature_names, angle_features, choose_band
from gearml.physics.gearbox import load_gearbox

PHM = load_gearbox(Path(__file__).resolve().parents[1] / "experiments" / "gearboxes" / "phm09_spur.toml")
FS = 20000.0
GEARS = ["input_32t", "output_80t"]


def gear_signal(theta_in, seed=0, noise_in_angle=True):
    """Both meshes with harmonics, AM sidebands at the output gear's rotation, noise fixed to the angle."""
    th_out = 0.2 * theta_in
    x = np.sin(2 * np.pi * 32 * theta_in) + 0.4 * np.sin(2 * np.pi * 64 * theta_in + 0.3)
    x += 0.2 * np.sin(2 * np.pi * 96 * theta_in)
    x += (1 + 0.3 * np.cos(2 * np.pi * th_out)) * 0.8 * np.sin(2 * np.pi * 16 * theta_in)
    if noise_in_angle:  # a sum of many random orders: the same in the angle domain at any speed
        rng = np.random.default_rng(seed)
        o = rng.uniform(0.5, 150, 300)
        x += 0.02 * np.sin(2 * np.pi * o[:, None] * theta_in[None] + rng.uniform(0, 6.3, 300)[:, None]).sum(0)
    return x


def test_features_are_named_finite_and_invariant_to_gain_and_speed():
    t = np.arange(int(2 * FS)) / FS
    a = angle_features(gear_signal(30 * t)[None], FS, PHM, speed_rpm=1800.0, gears=GEARS)
    assert list(a.columns) == angle_feature_names(PHM, gears=GEARS) and np.isfinite(a.to_numpy()).all()
    assert "stage1__harmonic_ratio_h2" in a and "bearing_output__ses_bpfo" in a and "output_80t__fm4" in a
    scaled = angle_features(7.0 * gear_signal(30 * t)[None], FS, PHM, speed_rpm=1800.0, gears=GEARS)
    np.testing.assert_allclose(scaled.to_numpy(), a.to_numpy(), rtol=1e-9)  # dimensionless
    # the same angle-domain signal at 50 Hz (1.2 s: the same 60 revolutions)
    t2 = np.arange(int(1.2 * FS)) / FS
    b = angle_features(gear_signal(50 * t2)[None], FS, PHM, speed_rpm=3000.0, gears=GEARS)
    orders_only = [c for c in a.columns if "ses" not in c]
    np.testing.assert_allclose(b[orders_only].to_numpy(), a[orders_only].to_numpy(), rtol=0.03, atol=1e-3)
    assert a["stage1__harmonic_ratio_h2"].iloc[0] == pytest.approx(0.4, rel=1e-2)
    # 0.2-order sidebands fall between bins of 59 revolutions: Hann scalloping (< 15 %, here 3 %)
    assert a["output_80t__os_sideband_h1"].iloc[0] == pytest.approx(0.3, rel=0.05)
    # TSA over the output turn: sidebands 79/81 (0.12 each) over its mesh harmonics 80, 160, 240, which
    # hold the stage-2 mesh (0.8), the stage-1 mesh at input order 32 (1.0) and nothing (input order 48)
    assert a["output_80t__sideband_level"].iloc[0] == pytest.approx(0.24 / 1.8, rel=0.02)


def bearing_fault(theta_in, fs, bpfo, resonance=6000.0, depth=1.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(theta_in.size) / fs
    impacts = np.floor(theta_in * bpfo)  # one impact per outer-race fault period
    start = np.r_[0, np.flatnonzero(np.diff(impacts)) + 1]
    since = t - t[start][np.searchsorted(start, np.arange(t.size), side="right") - 1]
    burst = depth * np.exp(-since / 4e-4) * np.sin(2 * np.pi * resonance * since)
    return gear_signal(theta_in, seed, noise_in_angle=False) + burst + 0.2 * rng.standard_normal(t.size)


def test_outer_race_fault_shows_in_the_kurtogram_band():
    t = np.arange(int(1.5 * FS)) / FS
    theta = 30 * t
    bpfo = PHM.bearing_orders["bearing_input"]["bpfo"]
    faulty = np.vstack([bearing_fault(theta, FS, bpfo, seed=s) for s in range(3)])
    healthy = np.vstack([bearing_fault(theta, FS, bpfo, depth=0.0, seed=s) for s in range(3)])
    lo, hi = choose_band(faulty, FS, min_bandwidth_hz=500.0)
    assert lo <= 6000.0 <= hi and hi - lo >= 500.0
    f = angle_features(faulty, FS, PHM, speed_rpm=1800.0, band_hz=(lo, hi), gears=GEARS, classical=())
    h = angle_features(healthy, FS, PHM, speed_rpm=1800.0, band_hz=(lo, hi), gears=GEARS, classical=())
    assert (f["bearing_input__ses_bpfo"] > 5 * h["bearing_input__ses_bpfo"].max()).all()
    others = [c for c in f.columns if "__ses_" in c and c != "bearing_input__ses_bpfo"]
    assert (f["bearing_input__ses_bpfo"].to_numpy()[:, None] > 2 * f[others].to_numpy()).all()


def test_bad_input_is_named():
    x = np.zeros((1, 4000))
    with pytest.raises(InputError, match="1620-3300 rpm"):
        angle_features(x, FS, PHM, speed_rpm=600.0)
    with pytest.raises(ValueError, match="shorter than one revolution"):
        angle_features(np.random.default_rng(0).standard_normal((1, 400)), FS, PHM, speed_rpm=1800.0)
    with pytest.raises(InputError, match="band_hz"):
        angle_features(x, FS, PHM, speed_rpm=1800.0, band_hz=(5000.0, 20000.0))
    with pytest.raises(ValueError, match="exactly one of"):
        angle_features(x, FS, PHM)
    with pytest.raises(ValueError, match="min_bandwidth_hz"):
        choose_band(np.random.default_rng(0).standard_normal((2, 4096)), FS, min_bandwidth_hz=1e6)
