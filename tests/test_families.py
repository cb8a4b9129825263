"""The feature families: the registry, what each family reads, the one cache (cache on = cache off for every
family after fits on other folds) and the spectral kurtosis family against analytic signals."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from factories import PAIR_GEARBOX

from gearml.errors import InputError
from gearml.features import FeatureExtractor, FeatureWarning
from gearml.features.classical import GearSpec
from gearml.features.families import FAMILIES, family_class, feature_sets
from gearml.features.families.base import READS, SPEED, FeatureFamily
from gearml.features.memo import MEMO, state_key

FS = 2048.0
#: What each family needs from the union (the others get nothing but the records and their speed).
NEEDS = {
    "classical": {"gear": GearSpec(10.0, 12)},
    "angle": {"gearbox": PAIR_GEARBOX},
    "component_signatures": {"gearbox": PAIR_GEARBOX},
}


def _records(speeds_rpm, level, seed):
    """Gear-like records of 1 s at FS: a mesh tone at 12 orders of the input shaft, a burst per output
    revolution growing with ``level`` and noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(FS)) / FS
    rows = []
    for speed, lv in zip(speeds_rpm, level, strict=True):
        f = speed / 60.0
        since = ((t * f / 2) % 1.0) / (f / 2)
        burst = np.exp(-since / 3e-3) * np.sin(2 * np.pi * 600.0 * since)
        rows.append(np.sin(2 * np.pi * 12 * f * t) + (0.2 + lv) * burst + 0.3 * rng.standard_normal(t.size))
    return np.asarray(rows)


@pytest.fixture(scope="module")
def folds():
    """Two folds that fit to different states: other speeds (band plans), other healthy records; fold A
    the faster, so its band plans also reach fold B's records."""
    speeds_a = np.linspace(700.0, 880.0, 12)
    speeds_b = np.linspace(300.0, 400.0, 12)
    level = np.tile([0, 0, 1, 2], 3)
    X = np.vstack([_records(speeds_a, level, 1), _records(speeds_b, level, 2)])
    conditions = pd.DataFrame({"speed_rpm": np.r_[speeds_a, speeds_b]})
    y = np.r_[level, level]
    return X, y, conditions, np.arange(12), np.arange(12, 24)


def test_the_registry_names_every_family_by_its_class_path():
    for name, path in FAMILIES.items():
        cls = family_class(name)
        assert f"{cls.__module__}.{cls.__qualname__}" == path  # the type name a skops file stores
        assert issubclass(cls, FeatureFamily) and cls.name == name and cls.description
        assert cls.reads() <= set(READS)
        assert len(set(cls.members)) == len(cls.members)
    members = [m for name in FAMILIES for m in family_class(name).members]
    assert len(set(members)) == len(members)  # a feature name belongs to one family
    assert feature_sets()["all"] == ("paper", "classical") and set(FAMILIES) <= set(feature_sets())
    with pytest.raises(InputError, match="no feature family 'nope'"):
        family_class("nope")


@pytest.mark.parametrize("name", list(FAMILIES))
def test_every_family_follows_the_estimator_contract(folds, name):
    """scikit-learn's contract checks that need no data of the estimator's choosing (the others need
    records a family can describe: a speed, a gear, records longer than a window), and on real records:
    fit returns self, learned attributes end in _, names out match the columns, unfitted use refused."""
    from sklearn.base import clone
    from sklearn.exceptions import NotFittedError
    from sklearn.utils.estimator_checks import (
        check_get_params_invariance,
        check_no_attributes_set_in_init,
        check_parameters_default_constructible,
        check_set_params,
    )

    cls = family_class(name)
    params = {"fs_hz": FS, **NEEDS.get(name, {})}
    family = cls(**params)
    for check in (check_no_attributes_set_in_init, check_get_params_invariance, check_set_params):
        check(name, family)
    check_parameters_default_constructible(name, cls())
    X, y, conditions, fold_a, _ = folds
    before = set(vars(family))
    with pytest.raises(NotFittedError):
        family.transform(X[fold_a], speed_hz=np.full(12, 12.0))
    speed = conditions["speed_rpm"].to_numpy()[fold_a] / 60.0
    assert family.fit(X[fold_a], y[fold_a], speed_hz=speed) is family
    learned = set(vars(family)) - before
    assert learned and all(k.endswith("_") for k in learned)
    out = family.transform(X[fold_a], speed_hz=speed)
    assert out.shape == (12, len(family.get_feature_names_out()))
    assert clone(family).get_params() == family.get_params()


def test_feature_sets_and_lists_resolve_through_the_registry():
    ext = FeatureExtractor(fs_hz=FS, features=["kurtosis", "spectral_kurtosis", "rms"])
    names = ext.fit(_records([600.0] * 4, [0] * 4, 0)).get_feature_names_out()
    assert names[0] == "ch0__kurtosis" and names[-1] == "ch0__rms"  # the list's order
    assert all(n.startswith("ch0__sk_hz") for n in names[1:-1])
    for bad in (["rms", "rms"], ["paper", "rms"], ["nope"], []):
        with pytest.raises(InputError, match="unknown, empty or repeated"):
            FeatureExtractor(features=bad).check_params()
    with pytest.raises(InputError, match="features must be one of"):
        FeatureExtractor(features="nope").check_params()


@pytest.mark.parametrize("name", list(FAMILIES))
def test_cache_on_equals_cache_off_after_fits_on_other_folds(folds, name):
    """The memo keys every family's rows on its whole fitted state: a family fitted on another fold never
    gets the rows of the first, so the features with the memo are the features without it."""
    X, y, conditions, fold_a, fold_b = folds
    params = {"fs_hz": FS, "features": name, **NEEDS.get(name, {})}

    def fitted(rows, cache):
        ext = FeatureExtractor(**params, cache=cache)
        return ext.fit(X[rows], y[rows], conditions=conditions.iloc[rows])

    MEMO.clear()
    test = conditions.iloc[fold_b]
    first = fitted(fold_a, True)
    seen_by_first = first.transform(X[fold_b], conditions=test)  # these records' rows remembered
    second = fitted(fold_b, True)
    with_memo = second.transform(X[fold_b], conditions=test)
    without = fitted(fold_b, False).transform(X[fold_b], conditions=test)
    np.testing.assert_array_equal(with_memo, without)
    if state_key(first.families_["ch0"][0]) != state_key(second.families_["ch0"][0]):
        assert (
            first.get_feature_names_out().shape != second.get_feature_names_out().shape
            or not np.array_equal(seen_by_first, with_memo, equal_nan=True)
        ), "the two folds' states differ, and so must their rows (else this test could not fail)"


def test_the_memo_key_holds_every_fitted_attribute_and_no_value_free_parameter(folds):
    X, y, conditions, fold_a, _ = folds
    family = family_class("order_bands")(fs_hz=FS).fit(X[fold_a], y[fold_a], speed_hz=np.full(12, 6.0))
    key = state_key(family, family.value_free_params)
    family.extra_ = 1.0  # a fitted attribute no one listed
    assert state_key(family, family.value_free_params) != key
    del family.extra_
    family.band_edges_ = family.band_edges_.copy()
    edge = family.band_edges_[0, 0]
    family.band_edges_[0, 0] = np.nextafter(edge, 0.0)  # one bit of one edge
    assert state_key(family, family.value_free_params) != key
    family.band_edges_[0, 0] = edge
    assert state_key(family, family.value_free_params) == key
    family.set_params(cache=False)  # changes no value
    assert state_key(family, family.value_free_params) == key
    family.set_params(band_offset=0.5)
    assert state_key(family, family.value_free_params) != key
    with pytest.raises(TypeError, match="cannot key"):
        family.odd_ = object()  # a state the memo cannot tell apart: an error, never a shared key
        state_key(family)


def test_a_family_reads_the_speed_only_where_it_declares_it(folds):
    """Hz bands need the speed to place their lowest band at fit, never at transform: a model on them
    alone asks for no speed at prediction; order bands do."""
    X, y, conditions, fold_a, _ = folds
    hz = FeatureExtractor(fs_hz=FS, features="hz_bands").fit(X[fold_a], conditions=conditions.iloc[fold_a])
    assert hz.conditions_read() == ()
    assert hz.transform(X).shape == (24, len(hz.get_feature_names_out()))  # no conditions needed
    orders = FeatureExtractor(fs_hz=FS, features="order_bands")
    assert orders.conditions_read() == ("speed_rpm",)
    assert FeatureExtractor(fs_hz=FS, features="spectral_kurtosis").conditions_read() == ()
    with pytest.raises(InputError, match="need the shaft speed"):
        orders.fit(X[fold_a])
    for name in FAMILIES:
        cls = family_class(name)
        reads_speed = FeatureExtractor(features=name, **NEEDS.get(name, {})).conditions_read() == (
            "speed_rpm",
        )
        assert reads_speed == (SPEED in cls.transform_reads), name


def test_what_a_family_needs_is_checked_before_any_record(tmp_path):
    with pytest.raises(InputError, match="need gear"):
        FeatureExtractor(features="classical").check_params()
    with pytest.raises(InputError, match="need a gearbox"):
        FeatureExtractor(features="angle").check_params()
    with pytest.raises(FileNotFoundError, match="no such config file"):
        FeatureExtractor(features="angle", gearbox=str(tmp_path / "none.toml")).check_params()
    with pytest.raises(InputError, match=r"family_params\['spectral_kurtosis'\].*window"):
        FeatureExtractor(
            features="spectral_kurtosis", family_params={"spectral_kurtosis": {"window": 3}}
        ).check_params()
    with pytest.raises(InputError, match="window_samples must be an integer >= 16"):
        FeatureExtractor(
            features="spectral_kurtosis", family_params={"spectral_kurtosis": {"window_samples": 4}}
        ).check_params()
    with pytest.raises(InputError, match="keywords of FeatureExtractor itself"):
        FeatureExtractor(features="paper", family_params={"paper": {"fs_hz": 1.0}}).check_params()
    with pytest.raises(InputError, match="needs a gearbox with a \\[tachometer\\]"):
        FeatureExtractor(
            n_channels=2, channel_names=["a", "t"], tachometer_channel="t", features="order_bands"
        ).check_params()


def test_a_new_family_is_one_module_and_one_registry_line(monkeypatch):
    """What adding a family takes: a module with the class and a line in FAMILIES (here this test
    module's :class:`PeakToPeak`); the union, the feature sets and the config's sets follow."""
    from gearml.learning.schema import FeatureSpec

    monkeypatch.setitem(FAMILIES, "peak_to_peak", f"{__name__}.PeakToPeak")
    X = _records([600.0] * 3, [0, 1, 2], 0)
    ext = FeatureExtractor(fs_hz=FS, features=["peak_to_peak", "rms"])
    out = ext.fit_transform(X)
    assert list(ext.get_feature_names_out()) == ["ch0__ptp", "ch0__rms"]
    np.testing.assert_allclose(out[:, 0], np.ptp(X, axis=1))
    assert "peak_to_peak" in feature_sets() and FeatureSpec(set="peak_to_peak").set == "peak_to_peak"


class PeakToPeak(FeatureFamily):
    """A one-feature family for the test above: max − min of every record."""

    name = "peak_to_peak"
    description = "peak-to-peak"

    def __init__(self, fs_hz: float = 5120.0, cache: bool = True):
        self.fs_hz = fs_hz
        self.cache = cache

    def _fit(self, X, healthy, speed_hz):
        self.feature_names_out_ = np.asarray(["ptp"], dtype=object)

    def _compute(self, X, speed_hz):
        return np.ptp(X, axis=1)[:, None]


# ------------------------------------------------------------------------------------------------------
# spectral kurtosis


def _sk(X, fs_hz=5120.0, **params):
    family = family_class("spectral_kurtosis")(fs_hz=fs_hz, cache=False, **params)
    return family, family.fit(X).transform(X)


def test_spectral_kurtosis_of_gaussian_noise_is_near_zero():
    """A circular Gaussian STFT has E|S|⁴ = 2 (E|S|²)²: SK = 0 but for the estimator's scatter (about
    2/√M per bin over M = 77 segments) and its small negative bias (−2/M')."""
    X = np.random.default_rng(0).standard_normal((40, 5120))
    family, sk = _sk(X)
    mean = sk.mean(axis=0)
    assert np.all(np.abs(mean) < 0.1) and abs(mean.mean()) < 0.08
    assert np.all(sk.std(axis=0) < 0.35)


def test_spectral_kurtosis_rises_in_the_band_of_an_impulsive_signal():
    """Bursts of a 1.6 kHz resonance, 4 a second, on Gaussian noise: the band holding the resonance shows
    a large SK, bands far from it stay near 0; a gain changes nothing (SK is dimensionless)."""
    rng = np.random.default_rng(1)
    fs, n = 5120.0, 5120
    t = np.arange(n) / fs
    since = t % 0.25  # time since the last burst, s
    bursts = 20.0 * np.exp(-since / 2e-3) * np.sin(2 * np.pi * 1600.0 * since)
    X = bursts + rng.standard_normal((10, n))
    family, sk = _sk(X, fs)
    centres = np.sqrt(family.band_edges_[:, 0] * family.band_edges_[:, 1])
    at_resonance = int(np.argmin(np.abs(centres - 1600.0)))
    far = np.abs(np.log2(centres / 1600.0)) > 1.0  # more than an octave away
    assert sk[:, at_resonance].mean() > 2.0
    assert np.all(np.abs(sk[:, far].mean(axis=0)) < 0.25)
    np.testing.assert_allclose(_sk(1000.0 * X, fs)[1], sk, rtol=1e-9, atol=1e-12)


def test_spectral_kurtosis_of_a_steady_tone_is_minus_one():
    """A stationary sinusoid has a constant |S| at its bins: SK = 1 − 2 = −1 (on a bin of the window)."""
    fs, n, window = 5120.0, 5120, 256
    t = np.arange(n) / fs
    tone = np.sin(2 * np.pi * 50 * (fs / window) * t)  # on bin 50 (1000 Hz), the band centred on 1 kHz
    X = tone + 1e-4 * np.random.default_rng(2).standard_normal((2, n))
    family, sk = _sk(X, fs, window_samples=window)
    centres = np.sqrt(family.band_edges_[:, 0] * family.band_edges_[:, 1])
    band = int(np.argmin(np.abs(centres - 1000.0)))
    lo, hi = family.bins_[band]
    assert hi - lo >= 2 and lo <= 50 < hi
    # the tone's bin and its two Hann neighbours are at −1; the band's other bins hold noise (0)
    expected = (3 * -1.0) / (hi - lo)
    assert sk[:, band].mean() == pytest.approx(expected, abs=0.1)


def test_spectral_kurtosis_bands_and_bad_records():
    family, sk = _sk(np.random.default_rng(3).standard_normal((3, 5120)))
    edges, bins = family.band_edges_, family.bins_
    assert edges[-1, 1] <= 2560.0 and np.all(bins[:, 1] - bins[:, 0] >= 2) and bins[0, 0] >= 1
    assert list(family.get_feature_names_out())[:2] == ["sk_hz198", "sk_hz250"]
    X = np.random.default_rng(4).standard_normal((3, 5120))
    X[1] = 0.7
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = _sk(X)[1]
    assert np.isnan(out[1]).all() and np.isfinite(out[[0, 2]]).all()
    assert any(
        issubclass(w.category, FeatureWarning) and "[1] are constant" in str(w.message) for w in caught
    )
    with pytest.raises(InputError, match="fewer than 2 STFT segments"):
        _sk(np.ones((2, 300)) + np.arange(300), window_samples=256)
