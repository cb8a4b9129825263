"""Grouped splits, ordinal error and the evaluation result objects (gearml.learning.evaluation)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.dummy import DummyClassifier
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from gearml.learning.evaluation import (
    Split,
    accuracy_by_noise,
    check_disjoint_groups,
    confusion,
    evaluate,
    example_problem,
    grouped_cv_splits,
    leave_one_load_out_splits,
    ordinal_mae,
)


@pytest.fixture(scope="module")
def problem():
    return example_problem(n_recordings_per_level=6, records_per_recording=5, n_levels=3, n_loads=3)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_grouped_cv_never_straddles(problem, seed):
    _, meta = problem
    groups = meta["recording_id"].to_numpy()
    splits = grouped_cv_splits(meta["damage_level"], groups, n_splits=3, seed=seed)
    assert len(splits) == 3
    tested = np.concatenate([s.test_index for s in splits])
    assert np.array_equal(np.sort(tested), np.arange(len(meta)))  # every record tested exactly once
    for s in splits:
        assert not set(groups[s.train_index]) & set(groups[s.test_index])
        # stratified: every level in every test fold
        assert set(meta["damage_level"].iloc[s.test_index]) == {0, 1, 2}


def test_grouped_cv_lowers_folds_to_recordings_per_label():
    labels = np.repeat([0, 0, 1, 1], 3)
    groups = np.repeat(["a", "b", "c", "d"], 3)
    splits = grouped_cv_splits(labels, groups, n_splits=5)
    assert len(splits) == 2  # two recordings per label


def test_leave_one_load_out(problem):
    _, meta = problem
    loads = meta["load_percent"].to_numpy()
    splits = leave_one_load_out_splits(loads, meta["recording_id"])
    assert [s.name for s in splits] == ["load=0", "load=20", "load=40"]
    for s in splits:
        assert np.unique(loads[s.test_index]).size == 1
        assert loads[s.test_index][0] not in loads[s.train_index]
        assert len(s.train_index) + len(s.test_index) == len(meta)


def test_straddling_split_is_refused():
    groups = np.array(["a", "a", "b", "b"])
    bad = [Split("bad", np.array([0, 2]), np.array([1, 3]))]
    with pytest.raises(
        ValueError, match=r"split 'bad': recordings \['a', 'b'\] have records in train and test"
    ):
        check_disjoint_groups(bad, groups)
    with pytest.raises(ValueError, match=r"split 'bad': recordings \['a', 'b'\]"):
        evaluate(DummyClassifier(), np.zeros((4, 1)), [0, 0, 1, 1], bad, scheme="x", groups=groups)
    # one straddling recording among good ones is named alone; a record on both sides is named too
    mixed = [
        Split("ok", np.array([0, 1]), np.array([2, 3])),
        Split("fold1", np.array([0, 1, 2]), np.array([3])),
    ]
    with pytest.raises(ValueError, match=r"split 'fold1': recordings \['b'\]"):
        check_disjoint_groups(mixed, groups)
    with pytest.raises(ValueError, match=r"split 'dup': records \[1\] are in train and test"):
        check_disjoint_groups([Split("dup", np.array([0, 1]), np.array([1]))], np.array(["a", "a", "b", "b"]))
    check_disjoint_groups([Split("ok", np.array([0, 1]), np.array([2, 3]))], groups)  # no error
    # leave-one-load-out refuses a recording recorded at two loads (it would straddle)
    with pytest.raises(ValueError, match=r"split 'load=0': recordings \['a'\]"):
        leave_one_load_out_splits(np.array([0, 50, 50, 50]), groups)


def test_load_out_needs_two_loads():
    with pytest.raises(ValueError, match="2 distinct loads"):
        leave_one_load_out_splits(np.zeros(4), np.arange(4))


def test_ordinal_mae_on_known_confusion():
    # rows true 0..2, columns predicted: errors |0-1|*2 + |0-2|*1 + |2-1|*3 = 7 over 20 records
    cm = np.array([[5, 2, 1], [0, 4, 0], [0, 3, 5]])
    assert ordinal_mae(cm) == pytest.approx(7 / 20)
    # with level values 0, 1, 3 (non-uniform): 2*1 + 1*3 + 3*2 = 11
    assert ordinal_mae(cm, levels=[0, 1, 3]) == pytest.approx(11 / 20)
    assert ordinal_mae(np.diag([3, 4, 5])) == 0.0
    with pytest.raises(ValueError, match="square"):
        ordinal_mae(np.ones((2, 3)))


def test_confusion_counts():
    cm = confusion([0, 0, 1, 2, 2, 2], [0, 1, 1, 2, 0, 2], levels=[0, 1, 2])
    assert cm.tolist() == [[1, 1, 0], [0, 1, 0], [1, 0, 2]]
    with pytest.raises(ValueError, match="not in levels"):
        confusion([0, 3], [0, 0], levels=[0, 1])


def test_evaluate_metrics_and_result_objects(problem):
    X, meta = problem
    y = meta["damage_level"].to_numpy()
    groups = meta["recording_id"].to_numpy()
    splits = grouped_cv_splits(y, groups, n_splits=3)
    model = make_pipeline(StandardScaler(), LinearDiscriminantAnalysis())
    res = evaluate(model, X, y, splits, scheme="grouped_cv", class_names=["h", "d1", "d2"], groups=groups)
    # features separate levels by ~1 std of noise 0.3: LDA is nearly perfect; a constant guess is 1/3
    assert res.mean_accuracy > 0.9
    dummy = evaluate(DummyClassifier(strategy="most_frequent"), X, y, splits, scheme="grouped_cv")
    assert dummy.pooled_accuracy == pytest.approx(1 / 3)
    # balanced folds: the tie goes to level 0 for every record, MAE = (0 + 1 + 2) / 3 = 1 level
    assert dummy.mean_mae_levels == pytest.approx(1.0)
    assert dummy.confusion[:, 0].tolist() == [30, 30, 30]
    frame = res.to_dataframe()
    assert list(frame["fold"]) == ["fold0", "fold1", "fold2"]
    assert frame["n_test"].sum() == len(y)
    cm = res.confusion
    assert cm.sum() == len(y) and res.pooled_accuracy == pytest.approx(np.trace(cm) / len(y))
    m = res.metrics()
    assert m["grouped_cv_accuracy"] == pytest.approx(frame["accuracy"].mean())
    assert m["grouped_cv_fold1_accuracy"] == pytest.approx(frame["accuracy"].iloc[1])
    pred = res.predictions()
    assert pred["record"].tolist() == list(range(len(y)))
    assert np.allclose(pred[["p_h", "p_d1", "p_d2"]].sum(axis=1), 1.0)
    fig = res.plot()
    assert fig.axes[0].get_xlabel() == "predicted"


def test_accuracy_by_noise():
    # records at 0 and 20 dB carry exactly that noise (example_problem): the 0 dB ones bury the bursts
    X, meta = example_problem(n_recordings_per_level=6, records_per_recording=4, snr_db=(0.0, 20.0))
    y = meta["damage_level"].to_numpy()
    splits = grouped_cv_splits(y, meta["recording_id"], n_splits=3)
    res = evaluate(make_pipeline(StandardScaler(), LinearDiscriminantAnalysis()), X, y, splits, scheme="cv")
    curve = accuracy_by_noise(res, meta["snr_db"])
    table = curve.to_dataframe()
    assert table["snr_db"].tolist() == [0.0, 20.0]
    assert table["n_records"].tolist() == [36, 36]
    # the curve's accuracies are the fraction of correct out-of-fold predictions among each SNR's records
    pred = res.predictions()
    low = meta["snr_db"].to_numpy()[pred["record"]] == 0.0
    correct = (pred["y_true"] == pred["y_pred"]).to_numpy()
    assert table["accuracy"].tolist() == pytest.approx([correct[low].mean(), correct[~low].mean()])
    assert table["accuracy"].iloc[1] > table["accuracy"].iloc[0] + 0.2
    assert set(curve.metrics()) == {"cv_accuracy_snr_0db", "cv_accuracy_snr_20db"}
    assert curve.plot() is not None


def test_example_problem_records_carry_their_labelled_snr():
    from gearml.datasets.examples import example_recording

    # the same recording without and with noise (same seed: the same burst start), per record
    clean, _ = example_recording(2, 40.0, np.random.default_rng(5), snr_db=np.inf, records_per_recording=6)
    noisy, snr = example_recording(
        2, 40.0, np.random.default_rng(5), snr_db=(10.0, 20.0, 0.0), records_per_recording=6
    )
    assert snr.tolist() == [10.0, 20.0, 0.0] * 2
    for c in ("acc_x", "acc_y"):
        noise = noisy[c] - clean[c]
        measured = 10 * np.log10(np.mean(clean[c] ** 2, axis=1) / np.var(noise, axis=1))
        # 1024 samples: the noise variance estimate scatters by sqrt(2/1024) = 4.4 % = 0.19 dB
        np.testing.assert_allclose(measured, snr, atol=0.6)
    X, meta = example_problem(n_recordings_per_level=2, records_per_recording=3, n_loads=2)
    assert meta["snr_db"].tolist() == [10.0, 20.0, 10.0] * 6
    assert list(X.columns) == ["ch__kurtosis", "ch__crest", "ch__noise"]
    # kurtosis of a healthy record (tone + 10-20 dB Gaussian noise) lies between a sine's 1.5 and 3
    healthy = X["ch__kurtosis"][meta["damage_level"] == 0]
    assert healthy.between(1.5, 3.0).all()
    assert meta.groupby("recording_id")["load_percent"].nunique().eq(1).all()
    assert sorted(meta["load_percent"].unique()) == [0.0, 20.0]


def test_ranking_scores_and_stability(problem):
    from gearml.learning import RankingSelector

    X, meta = problem
    y = meta["damage_level"].to_numpy()
    splits = grouped_cv_splits(y, meta["recording_id"], n_splits=3)
    model = make_pipeline(RankingSelector(method="fisher", k=2), LinearDiscriminantAnalysis())
    res = evaluate(model, X, y, splits, scheme="cv")
    ranks = res.feature_ranks()
    assert isinstance(ranks, pd.DataFrame) and list(ranks.columns) == list(X.columns)
    assert (ranks["ch__noise"] == 3).all()  # the pure-noise feature is last in every fold
    stability = res.ranking_stability()
    assert 0.0 < stability["kendall_w"] <= 1.0
    assert stability["spearman"] >= 0.5


def test_noise_robustness_accuracy_falls_with_added_noise():
    from gearml.datasets.examples import example_signals
    from gearml.features import FeatureExtractor
    from gearml.learning.evaluation import add_white_noise, noise_robustness

    signals, meta = example_signals(seed=2)
    X = np.concatenate([signals[c] for c in signals], axis=1)
    y = meta["damage_level"].to_numpy()
    # the added noise has the requested SNR against each record's own mean square, per channel
    for snr in (10.0, -3.0):
        noisy = add_white_noise(X, 2, snr, np.random.default_rng(0))
        for block in (slice(0, 1024), slice(1024, 2048)):
            signal_power = np.mean(X[:, block] ** 2, axis=1)
            noise_power = np.var((noisy - X)[:, block], axis=1)
            measured = 10 * np.log10(signal_power / noise_power)
            assert np.median(measured) == pytest.approx(snr, abs=0.1)
            np.testing.assert_allclose(measured, snr, atol=0.8)  # 1024 samples: 0.19 dB scatter
    with pytest.raises(ValueError, match="n_channels=3"):
        add_white_noise(X, 3, 10.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="snr_db"):
        add_white_noise(X, 2, float("nan"), np.random.default_rng(0))
    fe = FeatureExtractor(fs_hz=1024.0, n_channels=2, channel_names=list(signals)).fit(X)
    splits = leave_one_load_out_splits(meta["load_percent"], meta["recording_id"])
    model = make_pipeline(StandardScaler(), LinearDiscriminantAnalysis())
    curve = noise_robustness(model, X, y, splits, fe, [20.0, 0.0], scheme="lolo", n_channels=2)
    table = curve.to_dataframe()
    assert np.isinf(table["snr_db"].iloc[0]) and table["n_records"].tolist() == [len(y)] * 3
    clean = evaluate(model, pd.DataFrame(fe.transform(X)), y, splits, scheme="lolo").pooled_accuracy
    assert table["accuracy"].iloc[0] == pytest.approx(clean)  # no added noise = the plain evaluation
    assert table["accuracy"].iloc[2] < table["accuracy"].iloc[0] - 0.2  # 0 dB buries the bursts
    assert set(curve.metrics()) == {
        "lolo_added_noise_accuracy_snr_clean",
        "lolo_added_noise_accuracy_snr_20db",
        "lolo_added_noise_accuracy_snr_0db",
    }
