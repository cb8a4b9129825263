"""Band powers (gearml.signals.bands and the order_bands / hz_bands features of FeatureExtractor)
against their definitions: the 1/3-octave plan (centres ref·2^(k/3), edges centre·2^(±1/6)), the power
of a sine (A²/2), Parseval over contiguous bands, and order bands that follow the shaft speed.

Convention of the code (gearml/signals/bands.py): periodic Hann window w, mean removed first,
P(f) = 2|X(f)|² / (fs Σw²) (units²/Hz), a band's power = Σ P(f)·df over the bins with f in
[lo·scale, hi·scale). For a whole-period sine of amplitude A on bin m the Hann window spreads the line
over bins m-1, m, m+1 with |X|² = (A n/4)², 2·(A n/8)², and Σw² = 3n/8, so the three bins sum to
exactly A²/2: the band holding them reads A²/2, every other band 0.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gearml.features import FeatureExtractor
from gearml.signals.bands import (
    band_names,
    band_powers,
    third_octave_bands,
    third_octave_order_bands,
)

SIXTH = 2.0 ** (1.0 / 6.0)


def _assert_contiguous(edges):
    # the upper edge of a band is the lower edge of the next, bit for bit: a spectral line exactly on
    # an edge (a shaft harmonic on a bin, with a half-band offset plan) then lies in exactly one band
    np.testing.assert_array_equal(edges[1:, 0], edges[:-1, 1])


def test_third_octave_plan_centres_and_edges():
    edges = third_octave_bands(20.0, 2000.0, 1000.0)
    centres = np.sqrt(edges[:, 0] * edges[:, 1])
    k = np.round(3 * np.log2(centres / 1000.0))
    # centres exactly on 1000·2^(k/3) Hz, consecutive k, every band inside [20, 2000]
    np.testing.assert_allclose(centres, 1000.0 * 2.0 ** (k / 3.0), rtol=1e-14)
    np.testing.assert_array_equal(np.diff(k), 1.0)
    assert k[0] == -16 and k[-1] == 2  # 22.1-27.8 Hz is the first band above 20 Hz, 1413-1782 the last
    np.testing.assert_allclose(edges[:, 0], centres / SIXTH, rtol=1e-14)
    np.testing.assert_allclose(edges[:, 1], centres * SIXTH, rtol=1e-14)
    assert edges[0, 0] >= 20.0 and edges[-1, 1] <= 2000.0
    assert edges[0, 0] / 2.0 ** (1 / 3) < 20.0 and edges[-1, 1] * 2.0 ** (1 / 3) > 2000.0  # none missing
    # one third of an octave per band: hi/lo = 2^(1/3)
    np.testing.assert_allclose(edges[:, 1] / edges[:, 0], 2.0 ** (1.0 / 3.0), rtol=1e-14)
    np.testing.assert_allclose(edges[1:, 0], edges[:-1, 1], rtol=1e-15)  # contiguous (bits: below)
    assert band_names(edges, "hz")[-3:] == ["band_hz1e+03", "band_hz1.26e+03", "band_hz1.59e+03"]


def test_order_plan_starts_on_order_one_and_offset_plans_sit_between():
    edges = third_octave_order_bands(51.2)
    centres = np.sqrt(edges[:, 0] * edges[:, 1])
    np.testing.assert_allclose(centres, 2.0 ** (np.arange(len(edges)) / 3.0), rtol=1e-14)
    np.testing.assert_allclose(edges[0], [2.0 ** (-1 / 6), 2.0 ** (1 / 6)], rtol=1e-15)
    assert len(edges) == 17 and edges[-1, 1] <= 51.2 < edges[-1, 1] * 2.0 ** (1 / 3)
    assert band_names(edges)[:3] == ["band_o1", "band_o1.26", "band_o1.59"]
    # half a band over: centres 2^((k + 1/2)/3), i.e. on the first plan's edges
    half = third_octave_order_bands(51.2, offset=0.5)
    half_centres = np.sqrt(half[:, 0] * half[:, 1])
    np.testing.assert_allclose(half_centres, 2.0 ** ((np.arange(len(half)) + 0.5) / 3.0), rtol=1e-14)
    np.testing.assert_allclose(half_centres[: len(edges)], edges[: len(half), 1], rtol=1e-14)


@pytest.mark.parametrize(
    "plan",
    [
        (20.0, 2000.0, 1000.0, 0.0),  # the Hz plan
        (2.0 ** (-1 / 6), 51.2, 1.0, 0.0),  # the order plan
        (2.0 ** (-1 / 6), 51.2, 1.0, 0.5),  # half a band over: edges on orders 1, 2, 4, 8, 16, 32
        (0.5, 512.0, 512.0 / SIXTH, 0.0),  # edges on 1, 2, 4, ... 256 Hz
    ],
    ids=["hz", "orders", "orders-offset", "powers-of-two"],
)
def test_neighbouring_bands_share_their_edges_exactly(plan):
    _assert_contiguous(third_octave_bands(*plan))


def test_a_line_on_a_band_edge_is_counted_in_one_band():
    """With ``band_offset=0.5`` the order-band edges fall on orders 2^j: the 8th shaft harmonic of a
    30 Hz, 1 s record (240 Hz, on a bin) sits on the edge between bands o7.13 and o8.98. Its main bin
    (2/3 of A²/2) must go to one of them (the upper one for an edge of exactly 240 Hz, bands being
    [lo, hi)), with the Hann side bin on its side (1/6), the other side bin (1/6) to the other band:
    5/12 and 1/12 of A², together A²/2, not more (counted twice) or less (dropped)."""
    fs, n, amplitude = 5120.0, 5120, 1.0
    t = np.arange(n) / fs
    X = amplitude * np.sin(2 * np.pi * 8 * 30.0 * t)[None]
    conditions = pd.DataFrame({"speed_rpm": [1800.0]})
    ext = FeatureExtractor(fs_hz=fs, features=["order_bands"], band_offset=0.5, cache=False)
    out = ext.fit(X, conditions=conditions).transform(X, conditions=conditions)[0]
    names = list(ext.get_feature_names_out())
    below, above = names.index("ch0__band_o7.13"), names.index("ch0__band_o8.98")
    assert out.sum() == pytest.approx(amplitude**2 / 2, rel=1e-12)
    np.testing.assert_allclose(
        np.sort(out[[below, above]]), [amplitude**2 / 12, 5 * amplitude**2 / 12], rtol=1e-12
    )
    assert np.count_nonzero(np.abs(out) > 1e-12) == 2


@pytest.mark.parametrize("amplitude", [1.0, 3.7])
def test_whole_period_sine_in_a_band_has_power_a_squared_over_two(amplitude):
    fs, n = 1024.0, 1024  # 1 Hz bins
    t = np.arange(n) / fs
    x = amplitude * np.sin(2 * np.pi * 125.0 * t + 0.3) + 2.5  # an offset: the mean is removed first
    edges = third_octave_bands(20.0, 500.0, 1000.0)
    powers = band_powers(x[None], fs, edges)[0]
    centres = np.sqrt(edges[:, 0] * edges[:, 1])
    band = int(np.argmin(np.abs(centres - 125.0)))  # 111.4-140.3 Hz: bins 124-126 inside
    assert edges[band, 0] < 124.0 and 126.0 < edges[band, 1]
    assert powers[band] == pytest.approx(amplitude**2 / 2, rel=1e-12)
    others = np.delete(powers, band)
    assert np.all(np.abs(others) < 1e-12 * amplitude**2)


def _covering_plan(fs, n):
    """Contiguous bands from below bin 1 to half a bin below the Nyquist frequency (n = fs = 1458:
    1 Hz bins, edges 728.5·2^(-j/3) Hz, none on a bin)."""
    top = fs / 2 - 0.5 * fs / n
    edges = third_octave_bands(0.5, top * (1 + 1e-12), top / SIXTH)
    assert 0.5 <= edges[0, 0] < 1.0 and edges[-1, 1] == pytest.approx(top, rel=1e-14)
    bins = np.fft.rfftfreq(n, 1 / fs)
    assert np.min(np.abs(bins[:, None] - edges.ravel()[None])) > 1e-3  # no bin on an edge
    return edges


def test_contiguous_bands_covering_the_spectrum_sum_to_the_variance():
    fs, n = 1458.0, 1458
    t = np.arange(n) / fs
    rng = np.random.default_rng(7)
    # whole-period tones on every third bin from 2 to n/2 - 2 Hz: the Hann leakage (±1 bin) of one never
    # reaches another, so Σ bands = Σ A²/2 = the record's variance exactly
    bins = np.arange(2, n // 2 - 1, 3)
    amps = rng.uniform(0.1, 2.0, len(bins))
    phases = rng.uniform(0, 2 * np.pi, len(bins))
    x = (amps[:, None] * np.sin(2 * np.pi * bins[:, None] * t + phases[:, None])).sum(axis=0) + 0.7
    edges = _covering_plan(fs, n)
    total = band_powers(x[None], fs, edges)[0].sum()
    assert total == pytest.approx(np.var(x), rel=1e-12)
    assert total == pytest.approx(np.sum(amps**2) / 2, rel=1e-12)


def test_parseval_for_broadband_noise():
    """White noise: the bands (bins 1 .. n/2 - 1) hold the Hann-weighted variance Σ((x - x̄)w)²/Σw² less
    the DC and Nyquist bins (outside every band); close to the plain variance."""
    fs, n = 1458.0, 1458
    x = np.random.default_rng(11).normal(0.3, 1.7, n)
    edges = _covering_plan(fs, n)
    total = band_powers(x[None], fs, edges)[0].sum()
    w = np.hanning(n + 1)[:-1]
    y = (x - x.mean()) * w
    spectrum = np.fft.rfft(y)
    outside = (np.abs(spectrum[0]) ** 2 + np.abs(spectrum[-1]) ** 2) / n
    assert total == pytest.approx((np.sum(y**2) - outside) / np.sum(w**2), rel=1e-12)
    assert total == pytest.approx(np.var(x), rel=0.1)  # one 1458-sample estimate: ~4 % scatter


def test_order_band_power_is_the_same_at_two_shaft_speeds():
    """A 3rd-order tone at 30 Hz (90 Hz) and at 50 Hz (150 Hz) shaft speed: both in the order band
    centred on 2^(5/3) = 3.17 (2.83-3.56 orders), with power A²/2 = 0.72, nothing elsewhere."""
    fs, n, amplitude = 5120.0, 5120, 1.2
    t = np.arange(n) / fs
    speeds_hz = np.array([30.0, 50.0])
    X = amplitude * np.sin(2 * np.pi * 3.0 * speeds_hz[:, None] * t + 0.4)
    conditions = pd.DataFrame({"speed_rpm": 60.0 * speeds_hz})
    ext = FeatureExtractor(fs_hz=fs, features=["order_bands"], cache=False)
    out = ext.fit(X, conditions=conditions).transform(X, conditions=conditions)
    names = list(ext.get_feature_names_out())
    assert names[0] == "ch0__band_o1" and len(names) == 17  # up to the Nyquist order at 50 Hz (51.2)
    band = names.index("ch0__band_o3.17")
    np.testing.assert_allclose(out[:, band], amplitude**2 / 2, rtol=1e-12)
    assert np.all(np.abs(np.delete(out, band, axis=1)) < 1e-12)
    # the same records without their speeds routed cannot be placed in orders
    with pytest.raises(ValueError, match="speed_rpm"):
        FeatureExtractor(fs_hz=fs, features=["order_bands"], cache=False).fit(X)
    # in Hz bands the two records fall in different bands (90 Hz: 88-111, 150 Hz: 140-177)
    hz = FeatureExtractor(fs_hz=fs, features=["hz_bands"], cache=False)
    out_hz = hz.fit(X, conditions=conditions).transform(X, conditions=conditions)
    hz_names = list(hz.get_feature_names_out())
    low, high = hz_names.index("ch0__band_hz99.2"), hz_names.index("ch0__band_hz157")
    np.testing.assert_allclose([out_hz[0, low], out_hz[1, high]], amplitude**2 / 2, rtol=1e-12)
    assert abs(out_hz[0, high]) < 1e-12 and abs(out_hz[1, low]) < 1e-12


def test_the_remembered_spectrum_is_the_records_own():
    """band_powers remembers the last records' spectrum (the order and Hz band families of one channel
    share it): the same records give the same powers, records changed in place their own."""
    from gearml.signals.bands import band_powers as powers

    fs = 1000.0
    t = np.arange(2000) / fs
    X = np.vstack([np.sin(2 * np.pi * 50 * t), np.sin(2 * np.pi * 120 * t)])
    edges = np.array([[40.0, 60.0], [110.0, 130.0]])
    first = powers(X, fs, edges)
    assert np.array_equal(powers(X.copy(), fs, edges), first)
    X[0] *= 2.0  # the same array, other samples: four times the power
    again = powers(X, fs, edges)
    assert again[0, 0] == pytest.approx(4 * first[0, 0], rel=1e-12)
    assert again[1, 1] == pytest.approx(first[1, 1], rel=1e-12)
    assert first[0, 0] == pytest.approx(0.5, rel=1e-3) and first[1, 1] == pytest.approx(0.5, rel=1e-3)
