"""ConditionAwareFeatures against closed forms: every representation, the reference matching (same
condition, interpolated, nearest within tolerance, refused), a record never compared with itself."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import sklearn

from gearml.errors import InputError
from gearml.features import FeatureExtractor
from gearml.features.conditioned import ConditionAwareFeatures, ReferenceRecords

FS = 1000.0
N = 1000


def sines(amplitudes, seed=0):
    """Whole-period sines of the given amplitudes: RMS = amplitude / sqrt(2) exactly."""
    t = np.arange(N) / FS
    return np.array([a * np.sin(2 * np.pi * 50.0 * t) for a in amplitudes])


def conditions(loads, recordings=None):
    loads = np.asarray(loads, dtype=float)
    ids = recordings if recordings is not None else [f"r{i}" for i in range(len(loads))]
    return pd.DataFrame({"recording_id": ids, "speed_rpm": 600.0, "load_nm": loads, "load_class": ""})


def rms_features(**kw):
    return ConditionAwareFeatures(FeatureExtractor(fs_hz=FS, features=["rms"]), **kw)


def run(step, X, y, cond, reference=None, X_test=None, cond_test=None):
    with sklearn.config_context(enable_metadata_routing=True):
        kwargs = {"conditions": cond} if reference is None else {"conditions": cond, "reference": reference}
        step.fit(X, y, **kwargs)
        kwargs = {"conditions": cond if cond_test is None else cond_test}
        if reference is not None:
            kwargs["reference"] = reference
        return step.transform(X if X_test is None else X_test, **kwargs)


def test_no_baseline_representations():
    X, cond, y = sines([2.0, 4.0]), conditions([100.0, 400.0]), np.array([0, 1])
    rms = np.array([2.0, 4.0]) / np.sqrt(2)
    np.testing.assert_allclose(run(rms_features(), X, y, cond)[:, 0], rms, rtol=1e-12)
    np.testing.assert_allclose(
        run(rms_features(representation="log"), X, y, cond)[:, 0], np.log(rms), rtol=1e-12
    )
    per_load = run(rms_features(representation="per_torque2"), X, y, cond)
    np.testing.assert_allclose(per_load[:, 0], np.log(rms) - 2 * np.log([100.0, 400.0]), rtol=1e-12)
    np.testing.assert_allclose(per_load[:, 1], np.log([100.0, 400.0]), rtol=1e-12)  # log load as an input
    step = rms_features(representation="per_torque2")
    run(step, X, y, cond)
    assert list(step.get_feature_names_out()) == ["ch0__rms", "condition__log_load"]
    with pytest.raises(InputError, match="positive features"):
        run(
            ConditionAwareFeatures(FeatureExtractor(fs_hz=FS, features=["skewness"]), representation="log"),
            X - 1.0,
            y,
            cond,
        )


def test_baseline_representations_against_the_reference():
    healthy = sines([2.0, 2.0])
    ref = ReferenceRecords(healthy, conditions([100.0, 100.0], ["h", "h"]))
    X, y = sines([2.0, 3.0, 5.0]), np.array([0, 1, 2])
    cond = conditions([100.0, 100.0, 100.0])
    rms, rms_h = np.array([2.0, 3.0, 5.0]) / np.sqrt(2), 2.0 / np.sqrt(2)
    change = run(rms_features(baseline="change"), X, y, cond, ref)
    np.testing.assert_allclose(change[:, 0], (rms - rms_h) / rms_h, rtol=1e-10)  # the paper's Eq. 7
    log_change = run(rms_features(baseline="change", representation="log"), X, y, cond, ref)
    np.testing.assert_allclose(log_change[:, 0], np.log(rms / rms_h), rtol=1e-10, atol=1e-12)
    step = rms_features(baseline="change", representation="per_torque2")
    excess = run(step, X, y, cond, ref)
    x = (rms - rms_h) / 100.0**2
    s = step.slog_scale_[0]
    assert s == pytest.approx(1.0)  # the healthy training record's excess is 0: the scale falls back to 1
    np.testing.assert_allclose(excess[:, 0], np.sign(x) * np.log1p(np.abs(x) / s), rtol=1e-10, atol=1e-15)


def test_reference_matching_same_interpolated_nearest_or_refused():
    ref = ReferenceRecords(sines([1.0, 3.0]), conditions([100.0, 300.0], ["h1", "h3"]))
    X, y = sines([1.0, 3.0]), np.array([0, 0])
    step = rms_features(baseline="change", representation="log")
    run(step, X, y, conditions([100.0, 300.0]), ref)
    with sklearn.config_context(enable_metadata_routing=True):
        # at 200 N·m, half-way: log reference interpolated linearly between log(1/√2) and log(3/√2)
        mid = step.transform(sines([2.0]), conditions=conditions([200.0]), reference=ref)[0, 0]
        assert mid == pytest.approx(np.log(2.0) - 0.5 * (np.log(1.0) + np.log(3.0)), rel=1e-10)
        near = step.transform(sines([3.0]), conditions=conditions([310.0]), reference=ref)[0, 0]  # 3.3 %
        assert near == pytest.approx(0.0, abs=1e-12)
        with pytest.raises(InputError, match="no healthy reference for condition"):
            step.transform(sines([3.0]), conditions=conditions([400.0]), reference=ref)  # 33 % away
        with pytest.raises(InputError, match="needs healthy reference records"):
            step.transform(sines([3.0]), conditions=conditions([300.0]))


def test_a_record_is_never_compared_with_its_own_recording():
    # references of two recordings at one condition: a record of recording "a" is compared with "b" only
    ref = ReferenceRecords(sines([1.0, 4.0]), conditions([100.0, 100.0], ["a", "b"]))
    step = rms_features(baseline="change", representation="log")
    out = run(step, sines([1.0, 1.0]), np.array([0, 0]), conditions([100.0, 100.0], ["a", "c"]), ref)
    np.testing.assert_allclose(out[:, 0], [np.log(1.0 / 4.0), np.log(1.0 / 2.5)], rtol=1e-10)
