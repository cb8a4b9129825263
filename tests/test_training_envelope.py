"""The training envelope (gearml.features.training_envelope): analytic ranges of sinusoid records, the
factor, impulsiveness bounded below only, conditions, undefined indicators and the JSON round trip; on
the real recordings, that a held-out load lies inside and a unit mix-up outside."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from gearml.errors import InputError
from gearml.features.training_envelope import CONDITION_FACTOR, ENVELOPE_FACTOR, TrainingEnvelope

FS = 1024.0
N = 1024


def sines(amplitudes, cycles=37):
    """One record per amplitude: A·sin(2π·37·t) over exactly 37 cycles (RMS A/√2, crest √2)."""
    t = np.arange(N) / FS
    return np.stack([a * np.sin(2 * np.pi * cycles * t) for a in amplitudes])


def test_ranges_and_allowed_bounds_are_analytic():
    env = TrainingEnvelope.fit(
        sines([1.0, 2.0]), FS, ["acc"], conditions=pd.DataFrame({"load_nm": [0.0, 100.0]})
    )
    bounds = env.allowed()
    assert bounds.loc["acc__rms", "low"] == pytest.approx(1 / math.sqrt(2), rel=1e-9)
    assert bounds.loc["acc__rms", "high"] == pytest.approx(2 / math.sqrt(2), rel=1e-9)
    assert bounds.loc["acc__rms", "highest"] == pytest.approx(ENVELOPE_FACTOR * 2 / math.sqrt(2), rel=1e-9)
    assert bounds.loc["acc__crest", "low"] == pytest.approx(math.sqrt(2), rel=1e-6)  # scale-free
    assert bounds.loc["acc__mean_frequency", "low"] == pytest.approx(37.0, rel=1e-6)  # the line at 37 Hz
    assert bounds.loc["acc__crest", "highest"] == np.inf  # impulsiveness: bounded below only
    assert "acc__skewness" not in env.feature_names  # either sign, grows with asymmetric impulses
    assert env.conditions == {"load_nm": (0.0, 100.0)}


def test_records_and_conditions_outside_are_named():
    env = TrainingEnvelope.fit(
        sines([1.0, 2.0]), FS, ["acc"], conditions=pd.DataFrame({"load_nm": [0.0, 100.0]})
    )
    inside = sines([0.3, 7.9])  # RMS 0.21 and 5.59: within 4x of [0.71, 1.41]
    assert env.outside(inside).empty
    out = env.outside(sines([0.2, 8.1, 1.5]))  # RMS 0.14 and 5.73: beyond 4x
    assert out["record"].tolist() == [0, 1] and set(out["what"]) <= {"acc__rms", "acc__std"}  # equal here
    assert out["value"].iloc[1] == pytest.approx(8.1 / math.sqrt(2), rel=1e-9)
    # the 37 Hz line moved to 300 Hz: only the spectral centre (and the RMS frequency) leave the range
    assert env.outside(sines([1.0], cycles=300))["what"].tolist() == ["acc__mean_frequency"]
    # a stated condition: at most CONDITION_FACTOR x 100 N·m = 125 N·m; unknown is not checked
    loads = pd.DataFrame({"load_nm": [120.0, 350.0, np.nan]})
    out = env.outside(sines([1.0, 1.0, 1.0]), loads)
    assert out["record"].tolist() == [1] and out["what"].tolist() == ["load_nm"]
    assert out["highest"][0] == pytest.approx(CONDITION_FACTOR * 100.0)
    constant = np.ones((1, N))  # undefined indicators (a constant channel): outside
    assert env.outside(constant)["record"].tolist() == [0]


def test_round_trip_and_refused_files():
    env = TrainingEnvelope.fit(sines([1.0, 2.0]), FS, ["acc"])
    assert TrainingEnvelope.from_dict(env.to_dict()) == env
    data = env.to_dict()
    with pytest.raises(InputError, match="not a training envelope"):
        TrainingEnvelope.from_dict({**data, "feature_names": [1] * len(data["feature_names"])})
    with pytest.raises(InputError, match="finite"):
        TrainingEnvelope.from_dict({**data, "high": [float("inf")] * len(data["high"])})
    with pytest.raises(InputError, match="one non-zero length"):
        TrainingEnvelope.from_dict({**data, "low": data["low"][:-1]})


def test_a_held_out_load_of_real_recordings_lies_inside_and_a_unit_mix_up_outside(spectraquest_dir, tmp_path):
    """SpectraQuest: fitted without the 40 % load, every record at 40 % lies inside; the same records in
    another unit (x 9.81, g -> m/s²) lie outside."""
    from gearml.datasets import import_spectraquest

    dataset = import_spectraquest(spectraquest_dir, "sq", datasets_dir=tmp_path)
    X, meta = dataset.records(), dataset.metadata.reset_index(drop=True)
    held = (meta["load_percent"] == 40.0).to_numpy()
    env = TrainingEnvelope.fit(X[~held], dataset.fs_hz, dataset.channels, conditions=meta[~held])
    assert env.outside(X[held], meta[held].reset_index(drop=True)).empty
    assert len(env.outside(X[held] * 9.81)) == held.sum()


def test_a_model_takes_only_the_envelope_of_its_own_records():
    """An envelope of other channels, another rate or another tachometer would check the wrong thing."""
    from sklearn.pipeline import Pipeline

    from gearml.features import FeatureExtractor
    from gearml.learning import make_model
    from gearml.learning.assessment import AssessmentModel

    X, y = np.vstack([sines([1.0, 1.2]), sines([2.0, 2.2], cycles=60)]), np.array([0, 0, 1, 1])
    pipe = Pipeline(
        [("features", FeatureExtractor(fs_hz=FS, channel_names=["acc"])), ("m", make_model("lda"))]
    )
    pipe.fit(X, y)
    own = TrainingEnvelope.fit(X, FS, ["acc"])
    assert AssessmentModel(pipe, FS, ("acc",), N, [0, 1], ["a", "b"], envelope=own).envelope is own
    for other in (
        TrainingEnvelope.fit(X, 2 * FS, ["acc"]),
        TrainingEnvelope.fit(X, FS, ["other"]),
        TrainingEnvelope.fit(np.hstack([X, X]), FS, ["acc", "tach"], tachometer_channel="tach"),
    ):
        with pytest.raises(InputError, match="does not describe the model's records"):
            AssessmentModel(pipe, FS, ("acc",), N, [0, 1], ["a", "b"], envelope=other)


def test_a_more_impulsive_record_reaches_the_classifier():
    """Impulsiveness (kurtosis, crest, ...) is bounded below only: a fault more impulsive than any in
    training is assessed, not refused, while the same record 1000 times larger is."""
    rng = np.random.default_rng(0)
    training = rng.standard_normal((20, N))
    env = TrainingEnvelope.fit(training, FS, ["acc"])
    assert np.isinf(env.allowed().loc[["acc__kurtosis", "acc__crest", "acc__impulse"], "highest"]).all()
    spiky = rng.standard_normal((1, N))
    spiky[0, [100, 400, 800]] = 30.0  # kurtosis ~ 180 and crest ~ 16 against ~ 3 and ~ 4 in training
    excess = env.excess(spiky)
    assert excess["acc__kurtosis"].iloc[0] == 1.0 and excess["acc__crest"].iloc[0] == 1.0
    assert env.outside(spiky).empty
    assert env.outside(1000.0 * spiky)["what"].iloc[0] in ("acc__rms", "acc__std")
    assert not env.outside(spiky / 1000.0).empty  # and below: a unit mix-up the other way
