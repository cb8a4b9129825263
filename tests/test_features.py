"""Feature bank: golden values of the paper's indicators, scipy agreement, classical TSA indicators,
bad input, the scikit-learn transformer and feature_frame.

Golden values are analytic (learning.md section 1); no regression files are needed.
"""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import numpy as np
import pandas as pd
import pytest
import scipy.stats
from factories import (
    square_wave,
    synthetic_fault_metadata,
    synthetic_fault_sweep,
    two_tones,
    whole_period_sine,
)
from scipy.special import gamma
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.utils.estimator_checks import parametrize_with_checks

from gearml.features import (
    PAPER_FEATURES,
    FeatureExtractor,
    FeatureWarning,
    GearSpec,
    IndicatorConventions,
    RunHistory,
    classical_indicators,
    feature_frame,
    paper_indicators,
    time_synchronous_average,
    tsa_components,
)
from gearml.features.classical import CLASSICAL_FEATURES, STATELESS_CLASSICAL_FEATURES
from gearml.signals.spectrum import one_sided_spectrum

FS = 5120.0
COL = {f: i for i, f in enumerate(PAPER_FEATURES)}


def indicators(x, **conv):
    return dict(
        zip(PAPER_FEATURES, paper_indicators(x, FS, conventions=IndicatorConventions(**conv))[0], strict=True)
    )


# -- golden values ---------------------------------------------------------------------------------
def test_whole_period_sine_golden_values():
    v = indicators(whole_period_sine(n_periods=4, samples_per_period=1 << 16, amplitude=3.0))
    mean_sqrt_abs_sin = gamma(0.75) / (math.sqrt(math.pi) * gamma(1.25))  # (1/π)∫₀^π sqrt(sin)
    assert 1 / mean_sqrt_abs_sin**2 == pytest.approx(1.718796, abs=1e-6)
    assert v["rms"] == pytest.approx(3 / math.sqrt(2), rel=1e-12)
    assert v["std"] == pytest.approx(3 / math.sqrt(2), rel=1e-12)
    assert v["crest"] == pytest.approx(math.sqrt(2), rel=1e-12)
    assert v["shape"] == pytest.approx(math.pi / (2 * math.sqrt(2)), rel=1e-8)
    assert v["shape"] == pytest.approx(1.110721, abs=1e-6)
    assert v["impulse"] == pytest.approx(math.pi / 2, rel=1e-8)
    assert v["clearance"] == pytest.approx(1.718796, abs=2e-5)  # sqrt|sin| is not smooth at 0
    assert v["kurtosis"] == pytest.approx(1.5, rel=1e-12)
    assert v["skewness"] == pytest.approx(0.0, abs=1e-12)
    assert indicators(whole_period_sine(), kurtosis="excess")["kurtosis"] == pytest.approx(-1.5, rel=1e-12)


def test_square_wave_ratios_are_one():
    v = indicators(square_wave(1024, amplitude=2.5))
    for name in ("crest", "shape", "impulse", "clearance"):
        assert v[name] == pytest.approx(1.0, rel=1e-12), name
    assert v["kurtosis"] == pytest.approx(1.0, rel=1e-12)  # two-point distribution


@pytest.mark.parametrize("spectrum", ["amplitude", "power"])
def test_on_bin_tone_spectrum(spectrum):
    n = 10240
    f0 = 100 * FS / n  # bin 100 = 50 Hz
    x = 2.0 * np.sin(2 * np.pi * f0 * np.arange(n) / FS + 0.3) + 0.7  # offset: removed before the FFT
    v = indicators(x, spectrum=spectrum)
    assert v["mean_frequency"] == pytest.approx(f0, rel=1e-9)
    assert v["rms_frequency"] == pytest.approx(f0, rel=1e-9)
    # STDF = 0 up to the round-off floor of the FFT (~1e-16 relative lines spread over 2.5 kHz)
    assert v["std_frequency"] < 1e-2
    freqs, s = one_sided_spectrum(x[None, :], FS, spectrum=spectrum)
    k = int(np.argmax(s[0]))
    assert freqs[k] == pytest.approx(f0)
    assert s[0, k] == pytest.approx(2.0 if spectrum == "amplitude" else 2.0**2 / 2, rel=1e-12)
    assert s[0, 0] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("spectrum", ["amplitude", "power"])
def test_two_equal_tones(spectrum):
    n = 8192
    f1, f2 = 300 * FS / n, 1100 * FS / n
    v = indicators(two_tones(f1, f2, FS, n), spectrum=spectrum)
    assert v["mean_frequency"] == pytest.approx((f1 + f2) / 2, rel=1e-9)
    assert v["std_frequency"] == pytest.approx(abs(f2 - f1) / 2, rel=1e-9)
    assert v["rms_frequency"] == pytest.approx(math.sqrt((f1**2 + f2**2) / 2), rel=1e-9)


def test_amplitude_and_power_weight_unequal_tones_differently():
    n = 8192
    f1, f2 = 300 * FS / n, 1100 * FS / n
    x = two_tones(f1, f2, FS, n, a1=1.0, a2=3.0)
    # weights a (amplitude) or a²/2 (power) on the two lines
    assert indicators(x)["mean_frequency"] == pytest.approx((f1 + 3 * f2) / 4, rel=1e-9)
    assert indicators(x, spectrum="power")["mean_frequency"] == pytest.approx((f1 + 9 * f2) / 10, rel=1e-9)


@pytest.mark.parametrize("conv", [{}, {"spectrum": "power"}, {"window": "hann"}, {"remove_mean": False}])
def test_rmsf_squared_is_fc_squared_plus_stdf_squared(conv):
    X = np.random.default_rng(1).standard_normal((20, 2000)).cumsum(axis=1)  # coloured, offset
    out = paper_indicators(X, FS, conventions=IndicatorConventions(**conv))
    fc, rmsf, stdf = out[:, COL["mean_frequency"]], out[:, COL["rms_frequency"]], out[:, COL["std_frequency"]]
    np.testing.assert_allclose(rmsf**2, fc**2 + stdf**2, rtol=1e-10)


def test_lei2008_std_frequency_divides_by_the_number_of_lines():
    n = 4096
    x = two_tones(300 * FS / n, 1100 * FS / n, FS, n)
    s = one_sided_spectrum(x[None, :], FS)[1][0]
    w = indicators(x)["std_frequency"]
    lei = indicators(x, std_frequency="lei2008")["std_frequency"]
    assert lei == pytest.approx(w * math.sqrt(s.sum() / s.size), rel=1e-9)


@pytest.mark.parametrize("ddof", [0, 1])
def test_moments_agree_with_scipy(ddof):
    rng = np.random.default_rng(7)
    X = np.vstack(
        [rng.standard_normal((5, 3001)), rng.exponential(size=(5, 3001)), rng.standard_t(3, (5, 3001))]
    )
    out = paper_indicators(X, FS, conventions=IndicatorConventions(ddof=ddof))
    sigma = np.std(X, axis=1, ddof=ddof)
    np.testing.assert_allclose(out[:, COL["std"]], sigma, rtol=1e-12)
    np.testing.assert_allclose(out[:, COL["rms"]], np.sqrt(np.mean(X**2, axis=1)), rtol=1e-12)
    # scipy's moments use the population σ; rescale for ddof=1
    r = np.std(X, axis=1) / sigma
    np.testing.assert_allclose(out[:, COL["skewness"]], scipy.stats.skew(X, axis=1) * r**3, rtol=1e-10)
    np.testing.assert_allclose(
        out[:, COL["kurtosis"]], scipy.stats.kurtosis(X, axis=1, fisher=False) * r**4, rtol=1e-10
    )
    if ddof == 0:
        exc = paper_indicators(
            X, FS, features=["kurtosis"], conventions=IndicatorConventions(kurtosis="excess")
        )
        np.testing.assert_allclose(exc[:, 0], scipy.stats.kurtosis(X, axis=1), rtol=1e-10)


def test_chunking_does_not_change_results():
    X = np.random.default_rng(3).standard_normal((37, 500))
    np.testing.assert_allclose(
        paper_indicators(X, FS, chunk_size=5), paper_indicators(X, FS, chunk_size=1000), rtol=1e-13
    )
    sub = paper_indicators(X, FS, features=["impulse", "rms"])
    np.testing.assert_allclose(sub, paper_indicators(X, FS)[:, [COL["impulse"], COL["rms"]]], rtol=1e-13)


# -- bad input -------------------------------------------------------------------------------------
def test_nan_and_inf_raise_naming_the_record():
    X = np.random.default_rng(0).standard_normal((6, 256))
    X[2, 10] = np.nan
    X[4, 0] = np.inf
    with pytest.raises(ValueError, match=r"record\(s\) \[2, 4\]"):
        paper_indicators(X, FS)
    with pytest.warns(FeatureWarning, match=r"record\(s\) \[2, 4\] contain NaN/inf"):
        out = paper_indicators(X, FS, on_invalid="nan", chunk_size=3)
    assert np.isnan(out[[2, 4]]).all() and np.isfinite(out[[0, 1, 3, 5]]).all()


def test_constant_and_zero_records_give_documented_nan_with_warning():
    X = np.random.default_rng(0).standard_normal((4, 300))
    X[1] = 0.1  # constant (mean-removal leaves ~1e-17 round-off: must not give garbage moments)
    X[3] = 0.0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = paper_indicators(X, FS)
    messages = [str(w.message) for w in caught if issubclass(w.category, FeatureWarning)]
    assert any("record(s) [1] are constant" in m for m in messages)
    assert any("record(s) [3] are all zero" in m for m in messages)
    assert not np.isinf(out).any()
    v1 = dict(zip(PAPER_FEATURES, out[1], strict=True))
    assert v1["rms"] == pytest.approx(0.1) and v1["std"] == 0.0 and v1["crest"] == pytest.approx(1.0)
    assert np.isnan([v1["skewness"], v1["kurtosis"], v1["mean_frequency"]]).all()
    assert np.isnan(out[3, [COL["crest"], COL["impulse"], COL["kurtosis"]]]).all() and out[3, COL["rms"]] == 0
    assert np.isfinite(out[[0, 2]]).all()


def test_bad_arguments_raise_clear_errors():
    x = np.ones((2, 1))
    with pytest.raises(ValueError, match="at least 2 samples"):
        paper_indicators(x, FS)
    with pytest.raises(ValueError, match="spectrum"):
        IndicatorConventions(spectrum="energy")
    with pytest.raises(ValueError, match="window"):
        IndicatorConventions(window="nonsense")
    with pytest.raises(ValueError, match="fs_hz"):
        paper_indicators(np.ones((2, 8)), -1.0)
    with pytest.raises(ValueError, match="unknown feature"):
        paper_indicators(np.ones((2, 8)), FS, features=["rms", "peak2peak"])
    with pytest.raises(TypeError, match="real numeric"):
        paper_indicators(np.array([["a", "b"]]), FS)


# -- classical indicators on the TSA ---------------------------------------------------------------
GEAR = GearSpec(rotation_frequency_hz=10.0, mesh_order=20, sideband_order=2, n_harmonics=1)


def _t(n):
    return np.arange(n) / FS


def test_tsa_keeps_synchronous_content_and_averages_noise_down():
    n = 5120 * 4  # 40 revolutions
    t = _t(n)
    sync = np.sin(2 * np.pi * 200 * t) + 0.5 * np.cos(2 * np.pi * 30 * t)
    noise = np.random.default_rng(0).standard_normal((20, n))
    tsa = time_synchronous_average(sync + noise, FS, GEAR)
    theta = np.arange(tsa.shape[1]) / tsa.shape[1]
    expected = np.sin(2 * np.pi * 20 * theta) + 0.5 * np.cos(2 * np.pi * 3 * theta)
    resid = tsa - expected
    # 40 averages: noise σ 1 -> 1/sqrt(40) (linear interpolation smooths a little more)
    assert 0.6 / math.sqrt(40) < resid.std() < 1.05 / math.sqrt(40)
    clean = time_synchronous_average(sync, FS, GEAR)[0]
    np.testing.assert_allclose(clean, expected, atol=2e-3)  # interpolation error of a 200 Hz tone


def test_fm0_energy_ratio_and_sideband_level_of_an_am_mesh_tone():
    n, m = 5120 * 2, 0.4
    t = _t(n)
    fm, ff = GEAR.mesh_frequency_hz, GEAR.fault_frequency_hz
    am = (1 + m * np.cos(2 * np.pi * ff * t)) * np.sin(2 * np.pi * fm * t)
    feats = ["fm0", "sideband_level", "sideband_level_factor", "energy_ratio", "fm4"]
    v = dict(
        zip(
            feats,
            classical_indicators(np.vstack([am, np.sin(2 * np.pi * fm * t)]), FS, GEAR, features=feats).T,
            strict=True,
        )
    )
    assert v["fm0"][1] == pytest.approx(2.0, rel=2e-3)  # peak-to-peak 2A over A
    assert v["sideband_level"][0] == pytest.approx(m, rel=1e-3)  # two sidebands of m/2 each over 1
    assert v["sideband_level"][1] == pytest.approx(0.0, abs=1e-6)
    assert v["sideband_level_factor"][0] == pytest.approx(m / math.sqrt(0.5 + m**2 / 4), rel=1e-3)
    # the difference signal removes mesh tone and first sidebands: nothing is left
    assert v["energy_ratio"][1] < 1e-3


def test_fm4_m6a_m8a_are_the_gaussian_moments_on_noise():
    rng = np.random.default_rng(5)
    spec = GearSpec(rotation_frequency_hz=FS / 4096, mesh_order=20, samples_per_rev=4096)
    X = rng.standard_normal((8, 4096 * 2 + 1))
    v = classical_indicators(X, FS, spec, features=["fm4", "m6a", "m8a"]).mean(axis=0)
    assert v[0] == pytest.approx(3.0, rel=0.05)
    assert v[1] == pytest.approx(15.0, rel=0.15)
    assert v[2] == pytest.approx(105.0, rel=0.3)


def test_na4_history_is_carried_across_calls_and_na4_star_uses_the_healthy_variances():
    rng = np.random.default_rng(2)
    n = 5120
    X = rng.standard_normal((6, n)) * np.array([1, 1, 1, 2, 2, 2])[:, None]
    one = classical_indicators(X, FS, GEAR, features=["na4", "nb4"])
    hist = RunHistory()
    split = np.vstack(
        [
            classical_indicators(X[:2], FS, GEAR, features=["na4", "nb4"], history=hist),
            classical_indicators(X[2:], FS, GEAR, features=["na4", "nb4"], history=hist),
        ]
    )
    np.testing.assert_allclose(one, split, rtol=1e-12)
    assert hist.n_records == 6
    comps = tsa_components(time_synchronous_average(X, FS, GEAR), GEAR)
    r = comps.residual - comps.residual.mean(axis=1, keepdims=True)
    var = (r**2).mean(axis=1)
    m4 = (r**4).mean(axis=1)
    assert one[0, 0] == pytest.approx(m4[0] / var[0] ** 2)  # first record: its own kurtosis
    assert one[4, 0] == pytest.approx(m4[4] / var[:5].mean() ** 2)
    assert one[3, 0] > 2 * one[2, 0]  # variance doubles: NA4 jumps above the residual kurtosis
    star = classical_indicators(X, FS, GEAR, features=["na4_star"], healthy_variances=(var[:3].mean(), 1.0))
    np.testing.assert_allclose(star[:, 0], m4 / var[:3].mean() ** 2)


def test_nb4_envelope_of_am_tone():
    n, m = 5120 * 2, 0.3
    t = _t(n)
    x = (1 + m * np.cos(2 * np.pi * GEAR.fault_frequency_hz * t)) * np.sin(
        2 * np.pi * GEAR.mesh_frequency_hz * t
    )
    comps = tsa_components(time_synchronous_average(x, FS, GEAR), GEAR)
    theta = np.arange(comps.tsa.shape[1]) / comps.tsa.shape[1]
    np.testing.assert_allclose(comps.envelope[0], 1 + m * np.cos(2 * np.pi * 2 * theta), atol=5e-3)


def test_classical_indicators_of_constant_and_zero_records_are_nan_with_warning():
    all_classical = tuple(dict.fromkeys(CLASSICAL_FEATURES + STATELESS_CLASSICAL_FEATURES))
    X = np.random.default_rng(3).standard_normal((5, 5120))
    good = X[[0, 2, 4]].copy()
    X[1] = 0.1  # constant: the TSA keeps only round-off, every ratio is 0/0
    X[3] = 0.0  # all zero (sensor drop-out)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = classical_indicators(X, FS, GEAR, features=all_classical, healthy_variances=(1.0, 1.0))
    messages = [str(w.message) for w in caught if issubclass(w.category, FeatureWarning)]
    assert len(messages) == 2
    assert "record(s) [1] are constant" in messages[0] and "record(s) [3] are all zero" in messages[1]
    assert all(all(f"'{f}'" in m for f in all_classical) for m in messages)
    assert np.isnan(out[[1, 3]]).all()  # NA4/NB4 (starred or not) too: not a finite 0.0
    assert np.isfinite(out[[0, 2, 4]]).all()
    stateless = [f for f in all_classical if f not in ("na4", "nb4")]  # NA4/NB4 carry the run
    cols = [all_classical.index(f) for f in stateless]
    with warnings.catch_warnings():
        warnings.simplefilter("error", FeatureWarning)  # healthy records alone warn nothing
        ref = classical_indicators(good, FS, GEAR, features=stateless, healthy_variances=(1.0, 1.0))
    np.testing.assert_allclose(out[[0, 2, 4]][:, cols], ref, rtol=1e-12)
    with pytest.warns(FeatureWarning, match=r"record\(s\) \[11\] are constant"):
        classical_indicators(X[:2], FS, GEAR, features=["fm0"], record_offset=10)


@pytest.mark.parametrize("features", ["classical", "all"])
def test_transformer_classical_features_of_degenerate_records_are_nan_with_warning(features):
    X = np.random.default_rng(4).standard_normal((4, 5120))
    X[2] = -0.3
    X[3] = 0.0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # cache=False: the memo remembers a family's rows, not the warnings of their first computation
        ext = FeatureExtractor(features=features, gear=GEAR, cache=False)
        out = pd.DataFrame(ext.fit(X[:2]).transform(X), columns=ext.get_feature_names_out())
    messages = [str(w.message) for w in caught if issubclass(w.category, FeatureWarning)]
    assert any("record(s) [2] are constant" in m and "'fm0'" in m for m in messages)
    assert any("record(s) [3] are all zero" in m and "'na4_star'" in m for m in messages)
    classical = [f"ch0__{f}" for f in STATELESS_CLASSICAL_FEATURES]
    assert out.loc[[2, 3], classical].isna().all().all()
    assert out.loc[[0, 1]].notna().all().all() and not np.isinf(out.to_numpy()).any()


def test_gear_spec_from_kinematics_of_the_paper_stage_two():
    from gearml.physics.kinematics import PlanetaryStage, PlanetaryTrain

    train = PlanetaryTrain(
        (
            PlanetaryStage("stage1", 18, 72, (27,), 3, sun="sun1"),
            PlanetaryStage("stage2", 30, 78, (18, 18), 3, sun="sun2"),
        )
    )
    spec = GearSpec.sun_of_stage(train.solve({"sun1": 700 / 60, "ring": 0.0}).stages["stage2"])
    assert spec.mesh_frequency_hz == pytest.approx(182.0)  # paper: f2 = 182 Hz, fs2 = 18.2 Hz
    assert spec.fault_frequency_hz == pytest.approx(18.2)
    assert GearSpec.from_frequencies(182.0, spec.rotation_frequency_hz, 18.2) == spec
    with pytest.raises(ValueError, match="integer order"):
        GearSpec.from_frequencies(183.0, spec.rotation_frequency_hz)


def test_tsa_rejects_records_shorter_than_a_revolution():
    with pytest.raises(ValueError, match="shorter than one revolution"):
        time_synchronous_average(np.ones((2, 100)), FS, GEAR)


# -- transformer -----------------------------------------------------------------------------------
@parametrize_with_checks([FeatureExtractor(), FeatureExtractor(spectrum="power", window="hann", ddof=1)])
def test_sklearn_estimator_checks(estimator, check):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FeatureWarning)  # integer-valued check data has constant rows
        check(estimator)


def test_transformer_is_channel_major_and_named():
    X, _ = synthetic_fault_sweep(levels=(0.0, 0.5), n_per_level=3, n_samples=2048)
    Y, _ = synthetic_fault_sweep(levels=(0.0, 0.5), n_per_level=3, n_samples=2048, seed=9)
    ext = FeatureExtractor(n_channels=2, channel_names=["sun2_accel", "housing_accel"]).fit(np.hstack([X, Y]))
    out = ext.transform(np.hstack([X, Y]))
    names = ext.get_feature_names_out()
    assert list(names[:2]) == ["sun2_accel__rms", "sun2_accel__std"] and names[11] == "housing_accel__rms"
    np.testing.assert_allclose(out[:, :11], paper_indicators(X, FS))
    np.testing.assert_allclose(out[:, 11:], paper_indicators(Y, FS))
    frame = ext.set_output(transform="pandas").transform(np.hstack([X, Y]))
    assert list(frame.columns) == list(names)
    with pytest.raises(ValueError, match="multiple of n_channels"):
        FeatureExtractor(n_channels=3).fit(np.hstack([X, Y])[:, :-2])


def test_transformer_in_a_pipeline_separates_damage():
    X, lv = synthetic_fault_sweep(levels=(0.0, 0.6), n_per_level=10, n_samples=2048)
    pipe = make_pipeline(FeatureExtractor(), StandardScaler(), LogisticRegression()).fit(X[::2], lv[::2] > 0)
    assert pipe.score(X[1::2], lv[1::2] > 0) == 1.0


def test_transformer_classical_features_and_na4_star_baseline():
    gear = GearSpec(rotation_frequency_hz=6.0, mesh_order=30, sideband_order=3)
    X, lv = synthetic_fault_sweep(levels=(0.0, 0.7), n_per_level=4, n_samples=4096, gear=gear)
    ext = FeatureExtractor(features="all", gear=gear).fit(X[lv == 0])
    out = pd.DataFrame(ext.transform(X), columns=ext.get_feature_names_out())
    assert len(out.columns) == 20 and not out.isna().any().any()
    healthy, damaged = out[lv == 0].mean(), out[lv > 0].mean()
    for f in ("ch0__sideband_level", "ch0__fm4", "ch0__na4_star", "ch0__energy_ratio", "ch0__kurtosis"):
        assert damaged[f] > 1.5 * healthy[f], f
    assert healthy["ch0__sideband_level"] < 0.05 and damaged["ch0__sideband_level"] == pytest.approx(
        0.7, rel=0.1
    )
    with pytest.raises(ValueError, match="need gear"):
        FeatureExtractor(features="classical").fit(X)


def test_the_feature_memo_keys_cannot_be_predicted_from_the_input():
    """The memo keys a record by random projections; were they a function of the record's length alone
    (as they were), anyone could build a record in their null space that collides with another record
    and gets its features. Two interpreters must key the same record differently."""
    code = (
        "import numpy as np; from gearml.features.memo import fingerprints; "
        "print(fingerprints(np.arange(64.0).reshape(1, 64))[0].hex())"
    )
    keys = [
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout.strip()
        for _ in range(2)
    ]
    assert len(keys[0]) == 2 * (8 + 4 * 8) and keys[0] != keys[1]


def test_transformer_nan_mode_passes_bad_rows_through():
    X = np.random.default_rng(0).standard_normal((5, 128))
    X[3, 5] = np.nan
    with pytest.raises(ValueError, match=r"record\(s\) \[3\]"):
        FeatureExtractor().fit_transform(X)
    with pytest.warns(FeatureWarning, match=r"\[3\]"):
        out = FeatureExtractor(on_invalid="nan").fit_transform(X)
    assert np.isnan(out[3]).all() and np.isfinite(out[[0, 1, 2, 4]]).all()


def test_feature_frame_from_a_stored_dataset(tmp_path):
    from gearml.datasets.store import write_dataset

    X, lv = synthetic_fault_sweep(levels=(0.0, 0.3), n_per_level=2, n_samples=1024)
    meta = synthetic_fault_metadata(lv)
    ds = write_dataset(tmp_path / "tiny", {"sun2_accel": X, "housing_accel": 2 * X}, meta, FS)
    frame = feature_frame(ds, features=["rms", "kurtosis"])
    assert list(frame.columns[:4]) == [
        "sun2_accel__rms",
        "sun2_accel__kurtosis",
        "housing_accel__rms",
        "housing_accel__kurtosis",
    ]
    np.testing.assert_allclose(frame["housing_accel__rms"], 2 * frame["sun2_accel__rms"])
    np.testing.assert_allclose(frame["sun2_accel__kurtosis"], scipy.stats.kurtosis(X, axis=1, fisher=False))
    assert (frame["crack_level"].to_numpy() == lv).all() and "label" in frame


def test_feature_frame_with_gear_per_speed(tmp_path):
    from gearml.datasets.store import write_dataset

    gears = {600.0: GearSpec(5.0, 30, 3), 700.0: GearSpec(6.0, 30, 3)}
    parts, metas = [], []
    for speed, gear in gears.items():
        X, lv = synthetic_fault_sweep(levels=(0.0, 0.5), n_per_level=2, n_samples=4096, gear=gear)
        parts.append(X)
        metas.append(synthetic_fault_metadata(lv, speed_rpm=speed))
    meta = pd.concat(metas, ignore_index=True)
    ds = write_dataset(tmp_path / "speeds", {"sun2_accel": np.vstack(parts)}, meta, FS)
    frame = feature_frame(ds, features=["sideband_level", "rms"], gear=lambda rpm: gears[rpm])
    # each speed group is synchronised to its own shaft: the AM depth 0.5 is found at both speeds
    damaged = frame[frame.crack_level == 0.5].groupby("speed_rpm")["sun2_accel__sideband_level"].mean()
    np.testing.assert_allclose(damaged.to_numpy(), [0.5, 0.5], rtol=0.1)
    assert (frame[frame.crack_level == 0.0]["sun2_accel__sideband_level"] < 0.05).all()


def test_paper_sun2_gear_spec_matches_the_paper_frequencies():
    spec = GearSpec.paper_sun2(700.0)
    assert spec.mesh_frequency_hz == pytest.approx(182.0) and spec.fault_frequency_hz == pytest.approx(18.2)
    assert GearSpec.paper_sun2(1400.0).mesh_frequency_hz == pytest.approx(364.0)


def test_transformer_gear_from_config_values():
    gear = GearSpec.paper_sun2()
    X, _ = synthetic_fault_sweep(levels=(0.0, 0.5), n_per_level=2, n_samples=4096, gear=gear)
    ref = FeatureExtractor(features="classical", gear=gear).fit_transform(X)
    as_dict = {"rotation_frequency_hz": gear.rotation_frequency_hz, "mesh_order": 30, "sideband_order": 3}
    np.testing.assert_allclose(FeatureExtractor(features="classical", gear=as_dict).fit_transform(X), ref)
    np.testing.assert_allclose(
        FeatureExtractor(features="classical", gear="paper_sun2").fit_transform(X), ref
    )
    np.testing.assert_allclose(
        FeatureExtractor(features="classical", gear="paper_sun2@700").fit_transform(X), ref
    )
    with pytest.raises(ValueError, match="paper_sun2"):
        FeatureExtractor(features="classical", gear="planet").fit(X)
