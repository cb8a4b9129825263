"""Grouped splits, ordinal error, the reference records of the baseline mode and the evaluation of raw-record
pipelines (gearml.learning.evaluation)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from factories import example_problem
from scipy.stats import rankdata, spearmanr
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.dummy import DummyClassifier
from sklearn.feature_selection import f_classif
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from gearml.errors import InputError
from gearml.features import FeatureExtractor
from gearml.features.conditioned import ConditionAwareFeatures
from gearml.learning.evaluation import confusion, evaluate, ordinal_mae
from gearml.learning.noise import accuracy_by_noise
from gearml.learning.splits import (
    Split,
    check_disjoint_groups,
    grouped_cv_splits,
    leave_one_group_out_splits,
    reference_mask,
    scheme_condition,
    scheme_splits,
)

FS = 1024.0


@pytest.fixture(scope="module")
def problem():
    return example_problem(n_recordings_per_level=6, records_per_recording=5, n_levels=3, n_loads=3)


def features(names=("kurtosis", "crest"), baseline="none", **kw):
    """The feature step of a raw-record pipeline on the example's one channel."""
    return ConditionAwareFeatures(FeatureExtractor(fs_hz=FS, features=list(names)), baseline=baseline, **kw)


def lda(**kw):
    return make_pipeline(features(**kw), StandardScaler(), LinearDiscriminantAnalysis())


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
    splits = scheme_splits("leave_one_load_out", meta)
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
        conditions = pd.DataFrame({"recording_id": groups})
        evaluate(DummyClassifier(), np.zeros((4, 1)), [0, 0, 1, 1], bad, scheme="x", conditions=conditions)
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
        leave_one_group_out_splits(np.array([0, 50, 50, 50]), groups, name="load")


def test_leave_one_out_needs_two_values_and_a_known_scheme(problem):
    with pytest.raises(ValueError, match="2 distinct values"):
        leave_one_group_out_splits(np.zeros(4), np.arange(4), name="load")
    assert scheme_condition("leave_one_speed_out") == "speed"
    assert scheme_condition("leave_one_load_class_out") == "load_class"
    assert scheme_condition("grouped_cv") is None
    with pytest.raises(ValueError, match="leave_one_<condition>_out"):
        scheme_condition("kfold")
    _, meta = problem
    with pytest.raises(ValueError, match="condition 'speed'"):  # the example has no speed column values
        scheme_splits("leave_one_speed_out", meta.assign(speed_rpm=np.nan))
    by_run = scheme_splits("leave_one_run_out", meta)  # any metadata column: one split per run
    assert [s.name for s in by_run] == [f"run={r}" for r in range(6)]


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
    splits = grouped_cv_splits(y, meta["recording_id"], n_splits=3)
    res = evaluate(lda(), X, y, splits, scheme="grouped_cv", conditions=meta, class_names=["h", "d1", "d2"])
    # kurtosis and crest of the bursts separate the levels: LDA is nearly perfect; a constant guess is 1/3
    assert res.mean_accuracy > 0.9 and res.mode == "no_baseline"
    dummy = evaluate(DummyClassifier(strategy="most_frequent"), X, y, splits, scheme="grouped_cv")
    assert dummy.pooled_accuracy == pytest.approx(1 / 3)
    # balanced folds: the tie goes to level 0 for every record, MAE = (0 + 1 + 2) / 3 = 1 level
    assert dummy.mean_mae_levels == pytest.approx(1.0)
    assert dummy.confusion[:, 0].tolist() == [30, 30, 30]
    assert dummy.recall.tolist() == [1.0, 0.0, 0.0]  # level 0 always right, the others never
    frame = res.to_dataframe()
    assert list(frame["fold"]) == ["fold0", "fold1", "fold2"]
    assert frame["n_test"].sum() == len(y)
    cm = res.confusion
    assert cm.sum() == len(y) and res.pooled_accuracy == pytest.approx(np.trace(cm) / len(y))
    np.testing.assert_allclose(res.recall, np.diag(cm) / cm.sum(axis=1))
    m = res.metrics()
    assert m["grouped_cv_accuracy"] == pytest.approx(frame["accuracy"].mean())
    assert m["grouped_cv_fold1_accuracy"] == pytest.approx(frame["accuracy"].iloc[1])
    assert m["grouped_cv_recall_d2"] == pytest.approx(res.recall[2])
    pred = res.predictions()
    assert pred["record"].tolist() == list(range(len(y)))
    assert np.allclose(pred[["p_h", "p_d1", "p_d2"]].sum(axis=1), 1.0)
    fig = res.plot()
    assert fig.axes[0].get_xlabel() == "predicted"


class _Spy(FeatureExtractor):
    """A FeatureExtractor that records which records each fit saw (by their first sample)."""

    seen: list = []

    def fit(self, X, y=None, conditions=None):
        _Spy.seen.append(set(np.round(np.asarray(X)[:, 0], 12)))
        return super().fit(X, y, conditions=conditions)


def test_every_fold_refits_the_features_on_its_own_training_records(problem):
    X, meta = problem
    y = meta["damage_level"].to_numpy()
    splits = scheme_splits("leave_one_load_out", meta)
    _Spy.seen = []
    spy = _Spy(fs_hz=FS, features=["kurtosis", "crest"])
    pipe = make_pipeline(ConditionAwareFeatures(spy), StandardScaler(), LinearDiscriminantAnalysis())
    evaluate(pipe, X, y, splits, scheme="leave_one_load_out", conditions=meta)
    assert len(_Spy.seen) == len(splits)
    for seen, split in zip(_Spy.seen, splits, strict=True):
        assert seen == set(np.round(X[split.train_index, 0], 12))  # never a record of the held-out load


def test_reference_mask_takes_the_first_half_of_every_healthy_recording(problem):
    _, meta = problem
    mask = reference_mask(meta)
    healthy = meta["damage_level"] == 0
    assert not mask[~healthy.to_numpy()].any()  # only healthy records are references
    for _, rows in meta[healthy].groupby("recording_id"):
        assert mask[rows.index].tolist() == [True, True, True, False, False]  # 3 of 5 in time, 2 scored
    with pytest.raises(ValueError, match="fraction"):
        reference_mask(meta, fraction=1.0)


def test_baseline_mode_references_are_never_scored_and_damaged_test_records_never_fitted(problem):
    X, meta = problem
    y = meta["damage_level"].to_numpy()
    mask = reference_mask(meta)
    splits = scheme_splits("leave_one_load_out", meta)
    res = evaluate(
        lda(baseline="change"), X, y, splits, scheme="leave_one_load_out", conditions=meta, reference=mask
    )
    assert res.mode == "baseline" and res.to_dataframe()["mode"].eq("baseline").all()
    scored = np.concatenate([f.test_index for f in res.folds])
    assert not mask[scored].any() and len(scored) == (~mask).sum()
    for fold, split in zip(res.folds, splits, strict=True):
        fitted = fold.model.named_steps["conditionawarefeatures"]
        assert fitted.n_reference_records_ == mask[split.train_index].sum()  # the train side's references
    # against each load's own healthy reference the change features carry over across loads
    assert res.mean_accuracy > 0.9
    with pytest.raises(ValueError, match="boolean mask"):
        evaluate(lda(baseline="change"), X, y, splits, scheme="x", reference=mask)


def test_baseline_split_without_a_train_reference_names_the_split_and_the_way_out(problem):
    """A split that holds out every healthy recording at the lowest load while damaged records at that
    load stay in training cannot be fitted in baseline mode: the error names the split and the cause."""
    X, meta = problem
    y = meta["damage_level"].to_numpy()
    lowest = meta["load_percent"].to_numpy() == meta["load_percent"].min()
    held = np.flatnonzero(lowest & (y == 0))
    split = Split("healthy-at-lowest-load-out", np.setdiff1d(np.arange(len(y)), held), held)
    with pytest.raises(InputError) as err:
        evaluate(
            lda(baseline="change"), X, y, [split], scheme="x", conditions=meta, reference=reference_mask(meta)
        )
    message = str(err.value)
    assert message.startswith("split 'healthy-at-lowest-load-out', fit: no healthy reference for condition")
    assert "load_percent=0.0" in message and 'schemes = ["leave_one_load_out"]' in message


def test_accuracy_by_noise():
    # records at 0 and 20 dB carry exactly that noise (example_problem): the 0 dB ones bury the bursts
    X, meta = example_problem(n_recordings_per_level=6, records_per_recording=4, snr_db=(0.0, 20.0))
    y = meta["damage_level"].to_numpy()
    splits = grouped_cv_splits(y, meta["recording_id"], n_splits=3)
    res = evaluate(lda(), X, y, splits, scheme="cv", conditions=meta)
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
    assert X.shape == (18, 1024)
    # kurtosis of a healthy record (tone + 10-20 dB Gaussian noise) lies between a sine's 1.5 and 3
    kurtosis = FeatureExtractor(fs_hz=FS, features=["kurtosis"]).fit_transform(X)[:, 0]
    assert ((kurtosis[meta["damage_level"] == 0] > 1.5) & (kurtosis[meta["damage_level"] == 0] < 3.0)).all()
    assert meta.groupby("recording_id")["load_percent"].nunique().eq(1).all()
    assert sorted(meta["load_percent"].unique()) == [0.0, 20.0]


def test_ranking_scores_and_stability(problem):
    from gearml.learning import RankingSelector

    X, meta = problem
    y = meta["damage_level"].to_numpy()
    splits = grouped_cv_splits(y, meta["recording_id"], n_splits=3)
    model = make_pipeline(
        features(("kurtosis", "crest", "mean_frequency")),
        RankingSelector(method="fisher", k=2),
        LinearDiscriminantAnalysis(),
    )
    res = evaluate(model, X, y, splits, scheme="cv", conditions=meta)
    ranks = res.feature_ranks()
    assert isinstance(ranks, pd.DataFrame)
    assert list(ranks.columns) == [
        "ch0__kurtosis",
        "ch0__crest",
        "ch0__mean_frequency",
    ]  # named by the step before
    # each fold's ranks: the Fisher score on that fold's training records, 1 = highest; the Fisher score
    # is F·(C − 1)/(n − C) with F the one-way ANOVA statistic (f_classif), so it ranks alike
    extractor = FeatureExtractor(fs_hz=FS, features=["kurtosis", "crest", "mean_frequency"])
    assert list(ranks.index) == [s.name for s in splits]
    for split in splits:
        train = np.asarray(split.train_index)
        F, _ = f_classif(extractor.fit_transform(X[train]), y[train])
        expected = rankdata(-F)
        np.testing.assert_array_equal(ranks.loc[split.name].to_numpy(), expected, err_msg=split.name)
        c, n = len(np.unique(y[train])), len(train)
        np.testing.assert_allclose(res.feature_scores().loc[split.name], F * (c - 1) / (n - c), rtol=1e-9)
    stability = res.ranking_stability()
    assert 0.0 < stability["kendall_w"] <= 1.0
    # Kendall's W of m untied rankings of n items, from its definition 12 S / (m² (n³ − n)), and the mean
    # pairwise Spearman correlation it fixes: (m W − 1) / (m − 1)
    r = ranks.to_numpy(dtype=float)
    m, n_items = r.shape
    s_dev = ((r.sum(axis=0) - m * (n_items + 1) / 2) ** 2).sum()
    w = 12 * s_dev / (m**2 * (n_items**3 - n_items))
    assert stability["kendall_w"] == pytest.approx(w, rel=1e-12)
    pairs = [spearmanr(r[a], r[b]).statistic for a in range(m) for b in range(a + 1, m)]
    assert stability["spearman"] == pytest.approx(np.mean(pairs), rel=1e-12)
    assert stability["spearman"] == pytest.approx((m * w - 1) / (m - 1), rel=1e-12)
    assert res.plot_ranking() is not None


def test_noise_robustness_accuracy_falls_with_added_noise():
    from gearml.datasets.examples import example_signals
    from gearml.features import FeatureExtractor
    from gearml.learning.noise import add_white_noise, noise_robustness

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
    pipe = make_pipeline(
        ConditionAwareFeatures(FeatureExtractor(fs_hz=1024.0, n_channels=2, channel_names=list(signals))),
        StandardScaler(),
        LinearDiscriminantAnalysis(),
    )
    splits = scheme_splits("leave_one_load_out", meta)
    clean = evaluate(pipe, X, y, splits, scheme="lolo", conditions=meta)
    curve = noise_robustness(clean, X, y, [20.0, 0.0], n_channels=2, conditions=meta)
    table = curve.to_dataframe()
    assert np.isinf(table["snr_db"].iloc[0]) and table["n_records"].tolist() == [len(y)] * 3
    assert table["accuracy"].iloc[0] == pytest.approx(
        clean.pooled_accuracy
    )  # no added noise = the evaluation
    assert table["accuracy"].iloc[2] < table["accuracy"].iloc[0] - 0.2  # 0 dB buries the bursts
    assert set(curve.metrics()) == {
        "lolo_added_noise_accuracy_snr_clean",
        "lolo_added_noise_accuracy_snr_20db",
        "lolo_added_noise_accuracy_snr_0db",
    }
