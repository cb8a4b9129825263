"""Angle-domain signal processing against analytic signals: order tracking of a speed ramp, the TSA of an
AM mesh tone, envelope and kurtogram of resonance bursts, speed from a spectral line, tachometer
pulses (synthetic and the PHM 2009 recordings), and the errors on bad input."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pandas as pd
import pytest

from gearml.errors import InputError
from gearml.signals import (
    ShaftAngle,
    angle_resample,
    kurtogram,
    line_levels,
    one_sided_spectrum,
    order_spectrum,
    pulse_times,
    shaft_angle_from_tachometer,
    speed_from_spectrum,
    squared_envelope_order_spectrum,
    time_synchronous_average,
    tsa_components,
)

FS = 5120.0


def ramp(f0=10.0, f1=20.0, duration=4.0, fs=FS):
    """Time axis and shaft angle (rev) of a linear speed ramp f0 -> f1 Hz."""
    t = np.arange(int(duration * fs)) / fs
    return t, f0 * t + 0.5 * (f1 - f0) / duration * t**2


def tach_for(theta, ppr, duty=0.3, low=0.1, high=4.9, noise=0.02, seed=0):
    """Square-ish tachometer (PHM-like levels) for a shaft angle; pulses start at k / ppr rev."""
    rng = np.random.default_rng(seed)
    return np.where((theta * ppr) % 1.0 < duty, high, low) + noise * rng.standard_normal(theta.size)


# -- order tracking --------------------------------------------------------------------------------
def test_order_tracking_of_a_speed_ramp_recovers_orders_and_amplitudes():
    t, theta = ramp()  # 10 -> 20 Hz over 4 s: 60 revolutions
    x = 1.0 * np.sin(2 * np.pi * 12 * theta) + 0.5 * np.cos(2 * np.pi * 30 * theta)
    xa, spr = angle_resample(x, FS, angle_rev=theta)
    assert xa.shape[1] // spr == 59  # whole revolutions after the first sample's angle
    orders, amp = order_spectrum(xa[:, : 59 * spr], spr)
    lv = line_levels(orders, amp, [12.0, 30.0], 0.05)[0]
    np.testing.assert_allclose(lv, [1.0, 0.5], rtol=2e-3)
    assert orders[np.argmax(amp[0])] == pytest.approx(12.0, abs=1e-9)
    # the plain spectrum smears each line over 120-240 Hz (or 300-600 Hz): no line above 0.15
    _, plain = one_sided_spectrum(x[None], FS, window="hann")
    assert plain.max() < 0.15
    # the same from a 10-pulse tachometer instead of the true angle
    angle = ShaftAngle(pulse_times(tach_for(theta, 10), FS), 10).at_samples(t.size, FS)
    xa, spr = angle_resample(x, FS, angle_rev=angle, n_revolutions=58)
    orders, amp = order_spectrum(xa, spr)
    np.testing.assert_allclose(line_levels(orders, amp, [12.0, 30.0], 0.05)[0], [1.0, 0.5], rtol=0.01)


def test_records_at_30_and_50_hz_give_the_same_order_content_with_anti_aliasing():
    t = np.arange(int(FS)) / FS
    spr = 64  # orders up to 32: the order-50 tone must be filtered out, not folded onto order 14
    out = []
    for speed in (30.0, 50.0):
        x = np.sin(2 * np.pi * 5 * speed * t) + 0.3 * np.sin(2 * np.pi * 20 * speed * t)
        x += 0.5 * np.sin(2 * np.pi * 50 * speed * t) if 50 * speed < FS / 2 else 0.0
        xa, _ = angle_resample(x, FS, speed_hz=speed, samples_per_rev=spr, n_revolutions=29)
        orders, amp = order_spectrum(xa, spr)
        out.append(line_levels(orders, amp, [5.0, 14.0, 20.0], 0.02)[0])
    np.testing.assert_allclose(out[0], out[1], atol=2e-3)
    np.testing.assert_allclose(out[0], [1.0, 0.0, 0.3], atol=3e-3)
    x = np.sin(2 * np.pi * 5 * 30 * t) + 0.5 * np.sin(2 * np.pi * 50 * 30 * t)
    xa, _ = angle_resample(x, FS, speed_hz=30.0, samples_per_rev=spr, n_revolutions=29, anti_alias=False)
    orders, amp = order_spectrum(xa, spr)
    assert line_levels(orders, amp, [14.0], 0.02)[0, 0] > 0.4  # without the filter the alias shows


def test_cubic_interpolation_keeps_a_high_tone_amplitude():
    t = np.arange(8192) / FS
    x = np.sin(2 * np.pi * 512.0 * t)  # 0.1 fs, 32 cycles per revolution at 16 Hz
    xa, spr = angle_resample(x, FS, speed_hz=16.0, samples_per_rev=512)
    orders, amp = order_spectrum(xa, spr, window="boxcar")
    assert line_levels(orders, amp, [32.0], 0.01)[0, 0] == pytest.approx(1.0, abs=2e-3)


# -- TSA and its components --------------------------------------------------------------------------
def test_tsa_components_of_an_am_mesh_tone_match_the_closed_forms():
    speed, z, m = 10.0, 20, 0.4  # sidebands at 20 ± 2 orders (sideband order 2)
    t = np.arange(int(3 * FS)) / FS
    x = (1 + m * np.cos(2 * np.pi * 2 * speed * t)) * np.sin(2 * np.pi * z * speed * t)
    tsa = time_synchronous_average(x, FS, speed_hz=speed)
    c = tsa_components(tsa, z, sideband_order=2, n_harmonics=1)
    assert c.mesh_amplitudes[0, 0] == pytest.approx(1.0, rel=1e-3)
    np.testing.assert_allclose(c.sideband_amplitudes[0, 0], [m / 2, m / 2], rtol=1e-3)
    theta = np.arange(tsa.shape[1]) / tsa.shape[1]
    np.testing.assert_allclose(c.regular[0], np.sin(2 * np.pi * z * theta), atol=2e-3)
    assert np.abs(c.difference).max() < 2e-3  # mesh tone and first sidebands removed: nothing left
    np.testing.assert_allclose(c.envelope[0], 1 + m * np.cos(2 * np.pi * 2 * theta), atol=5e-3)


def test_tsa_with_per_record_speeds_and_with_an_angle():
    t = np.arange(int(2 * FS)) / FS
    speeds = np.array([8.0, 12.0])
    X = np.sin(2 * np.pi * 15 * speeds[:, None] * t)
    tsa = time_synchronous_average(X, FS, speed_hz=speeds, samples_per_rev=512)
    theta = np.arange(512) / 512
    np.testing.assert_allclose(tsa, np.sin(2 * np.pi * 15 * theta)[None].repeat(2, 0), atol=2e-3)
    by_angle = time_synchronous_average(X, FS, angle_rev=speeds[:, None] * t, samples_per_rev=512)
    np.testing.assert_allclose(by_angle, tsa, atol=1e-9)


# -- envelope and kurtogram --------------------------------------------------------------------------
def bursts(fault_order=3.7, speed=10.0, resonance=1800.0, n=int(4 * FS), seed=1):
    """Decaying resonance bursts once per fault period (a local fault), under a strong mesh tone
    and noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    since = ((t * speed * fault_order) % 1.0) / (speed * fault_order)
    burst = np.exp(-since / 3e-3) * np.sin(2 * np.pi * resonance * since)
    return 2.0 * np.sin(2 * np.pi * 25 * speed * t) + 1.0 * burst + 0.3 * rng.standard_normal(n)


def test_squared_envelope_order_spectrum_peaks_at_the_fault_order_and_kurtogram_finds_the_band():
    x = np.vstack([bursts(seed=s) for s in range(3)])
    k = kurtogram(x, FS)
    lo, hi = k.best_band_hz
    assert lo <= 1800.0 <= hi and hi - lo <= 1300.0 and k.best_kurtosis > 1.0
    table = k.to_dataframe()
    assert table["kurtosis"].max() == pytest.approx(k.best_kurtosis) and len(table) == sum(k.n_bands)
    orders, S = squared_envelope_order_spectrum(x, FS, (lo, hi), speed_hz=10.0, max_order=12)
    band = (orders > 0.5) & (orders < 12)
    assert orders[band][np.argmax(S[:, band], axis=1)] == pytest.approx([3.7] * 3, abs=0.05)
    # the whole band is dominated by the mesh tone: the fault line is much weaker relative to the rest
    o2, S2 = squared_envelope_order_spectrum(x, FS, None, speed_hz=10.0, max_order=12)
    ratio = line_levels(orders, S, [3.7], 0.05)[:, 0] / np.median(S[:, band], axis=1)
    ratio2 = line_levels(o2, S2, [3.7], 0.05)[:, 0] / np.median(S2[:, band], axis=1)
    assert (ratio > 3 * ratio2).all()


def test_kurtogram_of_gaussian_noise_is_flat_and_near_zero():
    k = kurtogram(np.random.default_rng(0).standard_normal((20, 8192)), FS)
    assert all(np.abs(v).max() < 0.25 for v in k.kurtosis)
    assert k.levels[:4] == (0.0, 1.0, 1.6, 2.0) and k.n_bands[:4] == (1, 2, 3, 4)
    with pytest.raises(InputError, match="max_level"):
        kurtogram(np.ones((1, 512)), FS, max_level=5)


# -- speed from a spectral line ----------------------------------------------------------------------
def test_speed_from_the_mesh_line_within_its_resolution():
    speeds_rpm = np.array([1234.5, 1400.0, 1633.3])
    t = np.arange(int(FS)) / FS
    rng = np.random.default_rng(3)
    X = np.vstack(
        [
            np.sin(2 * np.pi * 16 * s / 60 * t + 0.3) + 0.3 * np.sin(2 * np.pi * 7.4 * s / 60 * t)
            for s in speeds_rpm
        ]
    ) + 0.2 * rng.standard_normal((3, t.size))
    est = speed_from_spectrum(X, FS, 16.0, 1200.0, 1700.0)
    assert est.resolution_rpm == pytest.approx(60 * FS / (t.size * 16))  # 3.75 rpm for 1 s records
    np.testing.assert_allclose(est.speed_rpm, speeds_rpm, atol=0.1 * est.resolution_rpm)
    assert not est.at_range_edge.any() and list(est.to_dataframe().columns)[0] == "speed_rpm"
    below = np.sin(2 * np.pi * 16 * 1290 / 60 * t)[None]
    edge = speed_from_spectrum(below, FS, 16.0, 1300.0, 1700.0)  # true speed below the range
    assert edge.at_range_edge[0]
    with pytest.raises(InputError, match="Nyquist"):
        speed_from_spectrum(X, FS, 200.0, 1200.0, 1700.0)


# -- tachometer --------------------------------------------------------------------------------------
def test_pulse_times_are_sub_sample_accurate_on_a_sloped_edge():
    fs, period = 10000.0, 0.01037  # non-integer period in samples
    t = np.arange(20000) / fs
    phase = (t / period) % 1.0
    tach = np.clip(phase * 40.0, 0.0, 1.0) * 5.0 * (phase < 0.5)  # ramps up over 1/40 period
    times = pulse_times(tach, fs)
    mid_cross = (np.arange(times.size) + 0.5 / 40.0) * period  # halfway up each ramp
    np.testing.assert_allclose(times, mid_cross[: times.size], atol=0.02 / fs)


def test_shaft_angle_and_speed_of_a_ramp_from_its_tachometer():
    t, theta = ramp()
    angle = ShaftAngle(pulse_times(tach_for(theta, 10, noise=0.2), FS), 10)
    sp = angle.speed_hz(np.array([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(sp, [12.5, 15.0, 17.5], rtol=2e-3)
    err = angle.at_samples(t.size, FS) - theta
    assert np.ptp(err[(t > 0.2) & (t < 3.8)]) < 2e-3  # rev, offset aside
    assert set(angle.to_dataframe().columns) == {"time_s", "angle_rev", "speed_hz"}


def test_unequal_pulse_wheel_marks_are_corrected():
    t = np.arange(int(3 * FS)) / FS
    theta = 12.0 * t
    marks = np.arange(10) / 10 + 0.004 * np.sin(2 * np.pi * np.arange(10) / 10)
    tach = sum(np.where((theta - mk) % 1.0 < 0.04, 5.0, 0.0) for mk in marks)
    for correct, limit in ((True, 6e-4), (False, 1e-2)):
        angle = ShaftAngle(pulse_times(tach, FS), 10, correct_marks=correct)
        err = angle.at_samples(t.size, FS) - theta
        inner = err[(t > 0.3) & (t < 2.7)]
        assert np.ptp(inner) < limit
    assert (
        np.ptp(ShaftAngle(pulse_times(tach, FS), 10, correct_marks=False).at_samples(t.size, FS) - theta)
        > 3e-3
    )


PULSES = np.where(np.arange(5000) % 100 < 30, 5.0, 0.0)


@pytest.mark.parametrize(
    "tach, message",
    [
        (np.full(5000, 2.5), "flat"),
        (np.r_[np.zeros(2500), 5.0 * np.ones(2500)], r"has 1 pulse\(s\); at least 11 needed"),
        (PULSES * (np.arange(5000) // 100 != 20), "irregular.*missing pulse"),
        (np.maximum(PULSES, 5.0 * ((np.arange(5000) > 2050) & (np.arange(5000) < 2060))),
         "irregular.*extra pulse"),
    ],
)  # fmt: skip
def test_bad_tachometers_are_errors_naming_the_problem(tach, message):
    with pytest.raises(InputError, match=message):
        shaft_angle_from_tachometer(tach[None], FS, 10)


def test_no_pulses_and_too_few():
    with pytest.raises(InputError, match="no pulses"):
        pulse_times(np.r_[5.0 * np.ones(100), np.zeros(100)], FS)  # one falling edge, no rising one
    with pytest.raises(InputError, match="ShaftAngle needs at least 2"):
        ShaftAngle(np.array([0.1]), 10)


def test_records_shorter_than_one_revolution_are_errors():
    with pytest.raises(InputError, match="shorter than one revolution"):
        angle_resample(np.zeros((2, 400)), FS, speed_hz=10.0)
    with pytest.raises(InputError, match="shorter than one revolution"):
        time_synchronous_average(np.zeros((1, 1000)), FS, angle_rev=np.linspace(0, 0.9, 1000))
    with pytest.raises(InputError, match="exactly one of speed_hz"):
        angle_resample(np.zeros((1, 1000)), FS)
    with pytest.raises(InputError, match="strictly increasing"):
        angle_resample(np.zeros((1, 1000)), FS, angle_rev=np.r_[np.linspace(0, 3, 999), 2.0])


def test_line_levels_peak_and_power():
    t = np.arange(4096) / FS
    x = 0.8 * np.sin(2 * np.pi * 1000.3 * t)[None]  # between bins
    f, amp = one_sided_spectrum(x, FS, window="hann")
    # 1.25 Hz bins: the line is 0.24 bin above bin 800. The amplitude spectrum (periodic Hann, |X|·2/Σw)
    # of a sine δ bins off a bin reads A·W(δ)/W(0) = A·sinc(δ)/(1 − δ²) there (the Hann kernel
    # ½D(δ) − ¼D(δ−1) − ¼D(δ+1) of Dirichlet kernels D; exact to ~1e-12 at n = 4096, the rest is the
    # negative-frequency image), the peak of the band
    delta = 1000.3 / (FS / 4096) - 800
    assert delta == pytest.approx(0.24, abs=1e-12)
    hann_peak = 0.8 * np.sinc(delta) / (1 - delta**2)
    assert hann_peak == pytest.approx(0.77072054, abs=1e-8)
    assert line_levels(f, amp, [1000.3], 3.0)[0, 0] == pytest.approx(hann_peak, rel=1e-9)
    # a Hann window loses at most 15 % between bins (δ = 1/2: sinc(1/2)/(3/4) = 0.849)
    half = 0.8 * np.sin(2 * np.pi * (800.5 * FS / 4096) * t)[None]
    _, amp_half = one_sided_spectrum(half, FS, window="hann")
    assert line_levels(f, amp_half, [800.5 * FS / 4096], 3.0)[0, 0] == pytest.approx(
        0.8 * np.sinc(0.5) / 0.75, rel=1e-9
    )
    _, power = one_sided_spectrum(x, FS, window="hann", spectrum="power")
    assert line_levels(f, power, [1000.3], 6.0, how="sum", enbw_bins=1.5)[0, 0] == pytest.approx(
        0.32, rel=0.02
    )
    assert np.isnan(line_levels(f, amp, [5000.0], 1.0)[0, 0])


# -- PHM 2009 tachometer -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "file", ["spur 1_30hz_High_1.zip", "spur 2_40hz_Low_1.zip", "spur 4_50hz_High_1.zip"]
)
def test_phm_tachometer_speed_matches_the_manifest(phm09_dir, file):
    manifest = pd.read_csv(phm09_dir / "manifest.csv").set_index("file")
    with zipfile.ZipFile(phm09_dir / file) as z:
        data = np.loadtxt(io.BytesIO(z.read(z.namelist()[0])), max_rows=2 * 66667)
    fs = 66666.67
    tach = data[:, 2].reshape(2, -1)  # two 1 s records
    angle = shaft_angle_from_tachometer(tach, fs, 10)
    speed_hz = (angle[:, -1] - angle[:, 0]) / ((tach.shape[1] - 1) / fs)
    np.testing.assert_allclose(speed_hz, manifest.loc[file, "speed_hz"], rtol=0.02)
    times = pulse_times(tach[0], fs)
    assert np.diff(times).std() / np.diff(times).mean() < 0.02  # steady speed, ±1 % mark spacing
