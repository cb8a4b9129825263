"""Classical indicators for any gear of a Gearbox: closed forms on AM mesh tones (fixed-axis and
planetary gears), per-record speeds, a tachometer angle through a speed ramp, and the speed range."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gearml.errors import InputError
from gearml.features.classical import GearSpec, classical_indicators, gear_indicators
from gearml.physics.gearbox import load_gearbox, paper_gearbox
from gearml.physics.paper_design import paper_design

PHM = load_gearbox(Path(__file__).resolve().parents[1] / "experiments" / "gearboxes" / "phm09_spur.toml")
FS = 20000.0


def am_mesh(theta_out, m, teeth=80):
    """Mesh tone of the 80-tooth output gear, amplitude-modulated once per output turn (depth m)."""
    return (1 + m * np.cos(2 * np.pi * theta_out)) * np.sin(2 * np.pi * teeth * theta_out)


def test_am_mesh_tone_on_a_fixed_axis_gear_matches_the_closed_forms():
    m = 0.3
    t = np.arange(int(2 * FS)) / FS
    theta_out = 0.2 * (1800 / 60) * t  # output shaft: 0.2 x the input's 30 Hz
    X = np.vstack([am_mesh(theta_out, m), am_mesh(theta_out, 0.0)])
    feats = ["fm0", "sideband_level", "sideband_level_factor", "energy_ratio"]
    out = gear_indicators(X, FS, PHM, ["output_80t"], speed_rpm=1800.0, features=feats, n_harmonics=1)
    assert list(out.columns) == [f"output_80t__{f}" for f in feats]
    v = out.iloc[0]
    assert v["output_80t__sideband_level"] == pytest.approx(m, rel=2e-3)  # two sidebands of m/2 over 1
    assert v["output_80t__sideband_level_factor"] == pytest.approx(m / math.sqrt(0.5 + m**2 / 4), rel=2e-3)
    assert v["output_80t__fm0"] == pytest.approx(2 * (1 + m), rel=2e-3)  # peak-to-peak over A(Z)
    assert v["output_80t__energy_ratio"] < 2e-3  # tone and first sidebands removed: nothing left
    assert out.iloc[1]["output_80t__sideband_level"] == pytest.approx(0.0, abs=1e-4)
    assert out.iloc[1]["output_80t__fm0"] == pytest.approx(2.0, rel=2e-3)


def test_per_record_speeds_and_a_tachometer_angle_through_a_ramp():
    m = 0.3
    t = np.arange(int(2 * FS)) / FS
    speeds = np.array([1800.0, 2400.0])
    X = np.vstack([am_mesh(0.2 * s / 60 * t, m) for s in speeds])
    out = gear_indicators(X, FS, PHM, ["output_80t"], speed_rpm=speeds, features=["sideband_level"])
    np.testing.assert_allclose(out["output_80t__sideband_level"], [m, m], rtol=2e-3)
    # a ramp 1800 -> 2700 rpm: with the angle the sidebands are found, at the mean speed they smear
    theta_in = (30 * t + 0.5 * (45 - 30) / 2 * t**2)[None]
    x = am_mesh(0.2 * theta_in[0], m)[None]
    by_angle = gear_indicators(x, FS, PHM, ["output_80t"], angle_rev=theta_in, features=["sideband_level"])
    assert by_angle.iloc[0, 0] == pytest.approx(m, rel=0.01)
    at_mean = gear_indicators(x, FS, PHM, ["output_80t"], speed_rpm=2250.0, features=["sideband_level"])
    assert abs(at_mean.iloc[0, 0] - m) > 0.1


def test_planetary_sun_from_the_gearbox_is_the_paper_sun2():
    gb = paper_gearbox()
    spec = GearSpec.from_gearbox(gb, "stage2_sun", 700.0)
    kin = paper_design(speed_rpm=700.0).kinematics.stages["stage2"]
    assert spec == GearSpec.sun_of_stage(kin) == GearSpec.paper_sun2(speed_rpm=700.0)
    assert spec.mesh_frequency_hz == pytest.approx(182.0) and spec.fault_frequency_hz == pytest.approx(18.2)
    # AM at the sun-2 fault frequency on the 182 Hz mesh: sideband level = depth, for the sun only
    m, fs = 0.4, 5120.0
    t = np.arange(int(2 * fs)) / fs
    x = (1 + m * np.cos(2 * np.pi * 18.2 * t)) * np.sin(2 * np.pi * 182.0 * t)
    out = gear_indicators(
        x, fs, gb, ["stage2_sun"], speed_rpm=700.0, features=["sideband_level"], n_harmonics=1
    )
    assert out.iloc[0, 0] == pytest.approx(m, rel=2e-3)
    one = GearSpec.from_gearbox(gb, "stage2_sun", 700.0, n_harmonics=1)
    direct = classical_indicators(x, fs, one, features=["sideband_level"])
    assert direct[0, 0] == pytest.approx(out.iloc[0, 0])


def test_speed_outside_the_range_and_unknown_gears_are_errors():
    x = np.zeros((1, 20000))
    with pytest.raises(InputError, match="1620-3300 rpm"):
        gear_indicators(x, FS, PHM, speed_rpm=900.0)
    with pytest.raises(ValueError, match="no gear"):
        gear_indicators(x, FS, PHM, ["planet9"], speed_rpm=1800.0)
    with pytest.raises(ValueError, match="gear 'output_80t'.*shorter than one revolution"):
        gear_indicators(np.ones((1, 2000)), FS, PHM, ["output_80t"], speed_rpm=1800.0)
