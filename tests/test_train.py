"""End to end: a small experiment into a temporary MLflow store (gearml.train, gearml.tracking).

Runs two models (and a tuned KFDA) on the synthetic example dataset (gearml.tracking.examples) and
checks what the store holds: one run per model with params, per-fold and mean metrics, the dataset
input, the figures, a logged raw-record model with signature and input example, and the champion alias
on the best run. The tuned variants' inner cross-validation is checked to group by recording, or to leave
one load out (``inner="load"``, groups from the (recording_id, load) index training puts on the features).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gearml.datasets.examples import example_dataset
from gearml.tracking.examples import example_config
from gearml.tracking.store import ensure_store
from gearml.train import (
    DEFAULT_CONFIG,
    REPO_ROOT,
    change_percentage_table,
    config_from_dict,
    load_config,
    train,
)

TINY_GRID = {"gamma": [0.01, 0.1], "reg": [1e-3, 1e-1]}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("train")
    dataset = example_dataset(root / "datasets")
    uri = f"sqlite:///{root / 'mlruns' / 'mlflow.db'}"
    raw = example_config(models=("lda", "kfda"))
    raw["models"].append({"name": "kfda", "run_name": "kfda_tuned", "tune": TINY_GRID, "inner": "load"})
    config = config_from_dict(raw)
    result = train(config, tracking_uri=uri, datasets_dir=root / "datasets", progress=False)
    return result, dataset, uri


def _runs(uri, experiment_id):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    return client, {r.info.run_name: r for r in client.search_runs([experiment_id])}


def test_one_run_per_model_with_params_and_metrics(trained):
    result, dataset, uri = trained
    client, runs = _runs(uri, result.experiment_id)
    assert set(runs) == {"lda", "kfda", "kfda_tuned"}
    for name, run in runs.items():
        p, m = run.data.params, run.data.metrics
        assert p["model"] == name.removesuffix("_tuned") and p["dataset"] == "example"
        assert float(p["fs_hz"]) == dataset.fs_hz and int(p["record_length"]) == dataset.n_samples
        assert p["channels"] == "acc_x,acc_y" and int(p["n_features"]) == 22  # 11 paper indicators x 2
        # mean metric = mean of the logged per-fold metrics (3 loads; 3 grouped folds)
        folds = [m[f"leave_one_load_out_load_{v}_accuracy"] for v in ("0", "50", "100")]
        assert m["leave_one_load_out_accuracy"] == pytest.approx(np.mean(folds))
        history = client.get_metric_history(run.info.run_id, "grouped_cv_fold_accuracy")
        assert [h.step for h in history] == [0, 1, 2]
        assert m["grouped_cv_accuracy"] == pytest.approx(np.mean([h.value for h in history]))
        assert 0 <= m["leave_one_load_out_mae_levels"] <= 2
        # the example's levels are separable: both models far above chance (1/3)
        assert m["grouped_cv_accuracy"] > 0.8 and m["leave_one_load_out_accuracy"] > 0.8
        # noise curve: the example has records at 10 and 20 dB
        assert {"grouped_cv_accuracy_snr_10db", "grouped_cv_accuracy_snr_20db"} <= set(m)
        # added-noise curve on the primary scheme: clean = the pooled leave-one-load-out accuracy
        assert m["leave_one_load_out_added_noise_accuracy_snr_clean"] == pytest.approx(
            m["leave_one_load_out_pooled_accuracy"]
        )
        assert "leave_one_load_out_added_noise_accuracy_snr_10db" in m
        if name != "kfda_tuned":  # the tuned run's selector sits inside the search: no ranking figure
            assert 0 < m["grouped_cv_ranking_kendall_w"] <= 1


def test_tuned_run_logs_its_grid_and_choice(trained):
    import json

    result, _, uri = trained
    _, runs = _runs(uri, result.experiment_id)
    p, m = runs["kfda_tuned"].data.params, runs["kfda_tuned"].data.metrics
    assert json.loads(p["tune.grid"]) == {f"clf__{k}": v for k, v in TINY_GRID.items()}
    assert p["tune.inner"] == "load"  # the example's 3 loads: inner leave-one-load-out ran end to end
    assert float(p["tune.best.clf__gamma"]) in TINY_GRID["gamma"]
    assert float(p["tune.best.clf__reg"]) in TINY_GRID["reg"]
    assert 0.8 < m["tune_inner_cv_accuracy"] <= 1.0  # the example is separable


def test_dataset_input_and_figures(trained):
    result, _, uri = trained
    client, runs = _runs(uri, result.experiment_id)
    run = runs["kfda"]
    inputs = run.inputs.dataset_inputs
    assert [i.dataset.name for i in inputs] == ["example"]
    figures = {a.path for a in client.list_artifacts(run.info.run_id, "figures")}
    assert {
        "figures/confusion_grouped_cv.png",
        "figures/confusion_leave_one_load_out.png",
        "figures/ranking_leave_one_load_out.png",
        "figures/change_percentage.png",
        "figures/noise_grouped_cv.png",
        "figures/noise_added_leave_one_load_out.png",
    } <= figures


def test_champion_is_best_run_and_predicts(trained):
    import mlflow
    from mlflow.tracking import MlflowClient

    from gearml.tracking.pyfunc import load_classifier

    result, dataset, uri = trained
    client = MlflowClient(tracking_uri=uri)
    version = client.get_model_version_by_alias("gearml-example", "champion")
    best = max(
        result.runs,
        key=lambda r: (r.metrics["leave_one_load_out_accuracy"], -r.metrics["leave_one_load_out_mae_levels"]),
    )
    assert version.run_id == result.champion.run_id == best.run_id
    mlflow.set_tracking_uri(uri)
    model_uri = "models:/gearml-example@champion"
    info = mlflow.models.get_model_info(model_uri)
    assert info.signature is not None and info.signature.params.to_dict()[0]["default"] == dataset.fs_hz
    assert info.saved_input_example_info is not None
    clf = load_classifier(model_uri)
    assert clf.channel_names == dataset.channels and clf.record_length == dataset.n_samples
    pred = clf.predict(dataset.records(), fs_hz=dataset.fs_hz)
    # trained on these records: close to perfect; probabilities are a distribution
    assert np.mean(pred["damage_level"].to_numpy() == dataset.metadata["damage_level"].to_numpy()) > 0.9
    assert np.allclose(pred.filter(like="proba_").sum(axis=1), 1.0)


def test_change_percentage_table_matches_eq7(trained):
    _, dataset, _ = trained
    from gearml.features import FeatureExtractor

    fe = FeatureExtractor(fs_hz=dataset.fs_hz, n_channels=2, channel_names=list(dataset.channels))
    feats = pd.DataFrame(fe.fit_transform(dataset.records()), columns=fe.get_feature_names_out())
    table = change_percentage_table(feats, dataset.metadata)
    meta = dataset.metadata
    col = "acc_x__crest"
    by = feats[col].groupby([meta["damage_level"], meta["load_percent"]]).mean()
    expected = np.mean([(by[2, load] - by[0, load]) / by[0, load] for load in (0.0, 50.0, 100.0)])
    assert table.loc[2, col] == pytest.approx(expected)
    # the example's bursts grow with the level: crest rises, level 2 above level 1
    assert 0 < table.loc[1, col] < table.loc[2, col]


def test_shipped_configs_parse_and_name_real_models():
    from gearml.learning import MODEL_NAMES

    for path in (DEFAULT_CONFIG, REPO_ROOT / "experiments" / "spectraquest.toml"):
        config = load_config(path)
        assert config.models and all(m.name in MODEL_NAMES for m in config.models)
        assert {"kfda", "kpca_lda"} <= {m.name for m in config.models}
        assert config.primary == "leave_one_load_out"
        # the tuned kernel pair: inner selection mirrors the outer leave-one-load-out, the same grids
        tuned = {m.label: m for m in config.models if m.tune}
        assert set(tuned) == {"kfda_tuned", "kpca_lda_tuned"}
        assert all(m.tune is True and m.inner == "load" for m in tuned.values())
        assert all(m.inner == "recording" for m in config.models if not m.tune)  # the default
    sq = load_config(REPO_ROOT / "experiments" / "spectraquest.toml")
    assert sq.resolve(sq.dataset["import"]["path"]) == REPO_ROOT / "../shared/data/spectraquest"


def _twin_problem(n_groups=40, seed=0):
    """Random labels per recording, two near-identical records per recording: only memorising the twin
    predicts anything, so an ungrouped inner CV rewards 1-NN while a grouped one sees chance."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(size=(n_groups, 5))
    labels = np.tile([0, 1], n_groups // 2)
    X = np.repeat(centres, 2, axis=0) + 1e-3 * rng.normal(size=(2 * n_groups, 5))
    y = np.repeat(labels, 2)
    groups = np.repeat([f"rec{i}" for i in range(n_groups)], 2)
    return pd.DataFrame(X, columns=[f"f{i}" for i in range(5)]), y, groups


def test_grouped_grid_search_groups_by_the_index():
    from gearml.learning.baselines import make_tuned_model

    X, y, groups = _twin_problem()
    grid = {"n_neighbors": [1, 15]}
    leaky = make_tuned_model("knn", param_grid=grid, random_state=0).fit(X, y).named_steps["tune"]
    grouped = (
        make_tuned_model("knn", param_grid=grid, random_state=0)
        .fit(X.set_axis(pd.Index(groups)), y)
        .named_steps["tune"]
    )
    assert not leaky.grouped_ and grouped.grouped_
    assert leaky.best_params_ == {"clf__n_neighbors": 1} and leaky.best_score_ > 0.7  # the twin leaks
    assert grouped.best_score_ < 0.6  # chance is 0.5: no twin across inner folds
    assert grouped.n_splits_ == 3 and list(grouped.classes_) == [0, 1]
    # refit on everything with the chosen candidate; predictions come from it
    best = grouped.best_estimator_
    assert best.named_steps["clf"].n_neighbors == grouped.best_params_["clf__n_neighbors"]
    assert np.array_equal(grouped.predict(X), best.predict(X))


def _load_flip_problem(n_loads=4, recordings=2, records=2):
    """x0 = 10 x load, x1 = +-1 coding the class with a sign that flips from one load to the next: a
    held-out load's 1-nearest neighbour is at the adjacent load with the same x1, i.e. the other class
    (accuracy 0), while any other recording of the same load and class sits on the same point (accuracy 1)."""
    rows, y, recs, loads = [], [], [], []
    for load in range(n_loads):
        for c in (0, 1):
            for r in range(recordings):
                for k in range(records):
                    x1 = (1.0 if c == 0 else -1.0) * (1.0 if load % 2 == 0 else -1.0)
                    rows.append([10.0 * load, x1 + 1e-3 * (r + 0.1 * k)])
                    y.append(c)
                    recs.append(f"L{load}c{c}r{r}")
                    loads.append(100.0 * load)
    index = pd.MultiIndex.from_arrays([recs, loads], names=["recording_id", "load"])
    return pd.DataFrame(rows, columns=["x0", "x1"], index=index), np.array(y)


def test_grouped_grid_search_inner_leave_one_load_out():
    from sklearn.model_selection import StratifiedGroupKFold

    from gearml.learning import GroupedGridSearch, make_model, make_tuned_model

    X, y = _load_flip_problem()
    grid = {"n_neighbors": [1]}
    by_recording = make_tuned_model("knn", param_grid=grid, random_state=0).fit(X, y).named_steps["tune"]
    by_load = make_tuned_model("knn", param_grid=grid, inner="load").fit(X, y).named_steps["tune"]
    # grouped 3-fold: a validation record is right iff its (load, class) twin recording is in training,
    # wrong otherwise (the adjacent load's neighbour): the expected accuracy follows from the folds alone
    recs = X.index.get_level_values("recording_id").to_numpy()
    cv = StratifiedGroupKFold(n_splits=3, shuffle=True, random_state=0)
    cells = np.array([r[:-2] for r in recs])  # "L{load}c{class}"
    expected = np.mean(
        [np.isin(cells[test], cells[train]).mean() for train, test in cv.split(X, y, groups=recs)]
    )
    assert by_recording.grouped_ and by_recording.n_splits_ == 3
    assert by_recording.best_score_ == pytest.approx(expected) and expected > 0.0
    assert by_load.grouped_ and by_load.n_splits_ == 4  # one inner fold per load
    assert by_load.best_score_ == 0.0
    for fold in range(4):  # each held-out load is misclassified entirely (see _load_flip_problem)
        assert by_load.cv_results_[f"split{fold}_test_score"][0] == 0.0
    assert np.array_equal(by_load.predict(X), y)  # refit on every load: the twins are there

    knn = make_model("knn")
    with pytest.raises(ValueError, match="inner must be one of"):
        GroupedGridSearch(knn, {"clf__n_neighbors": [1]}, inner="fold").fit(X, y)
    with pytest.raises(ValueError, match="inner must be one of"):
        make_tuned_model("knn", param_grid=grid, inner="fold")
    with pytest.raises(ValueError, match="indexed by load"):  # no load level to group by
        GroupedGridSearch(knn, {"clf__n_neighbors": [1]}, inner="load").fit(X.droplevel("load"), y)
    with pytest.raises(ValueError, match="at least 2 loads"):
        one_load = X.xs(0.0, level="load", drop_level=False)
        GroupedGridSearch(knn, {"clf__n_neighbors": [1]}, inner="load").fit(one_load, y[: len(one_load)])
    mixed = X.set_axis(
        pd.MultiIndex.from_arrays(
            [["r0"] * len(X), X.index.get_level_values("load")], names=["recording_id", "load"]
        )
    )
    with pytest.raises(ValueError, match="more than one load"):
        GroupedGridSearch(knn, {"clf__n_neighbors": [1]}, inner="load").fit(mixed, y)
    with pytest.raises(ValueError, match="only used with tune"):
        config_from_dict({"dataset": {"name": "x"}, "models": [{"name": "kfda", "inner": "load"}]})
    with pytest.raises(ValueError, match="inner must be one of"):
        config_from_dict({"dataset": {"name": "x"}, "models": [{"name": "kfda", "tune": True, "inner": "x"}]})


def test_tuning_grids_are_equally_sized_for_the_kernel_pair():
    from itertools import product

    from gearml.learning.baselines import TUNING_GRIDS, make_tuned_model

    sizes = {name: len(list(product(*grid.values()))) for name, grid in TUNING_GRIDS.items()}
    assert sizes["kfda"] == sizes["kpca_lda"] == 20
    assert TUNING_GRIDS["kfda"]["clf__gamma"] == TUNING_GRIDS["kpca_lda"]["kpca__gamma"]
    config = load_config(DEFAULT_CONFIG)
    tuned = {m.label: m for m in config.models if m.tune}
    assert {tuned["kfda_tuned"].name, tuned["kpca_lda_tuned"].name} == {"kfda", "kpca_lda"}
    with pytest.raises(ValueError, match="no default tuning grid"):
        make_tuned_model("lda")
    with pytest.raises(ValueError, match="unknown parameter"):
        make_tuned_model("kfda", param_grid={"gama": [1.0]})
    with pytest.raises(ValueError, match="tune must be true or a table"):
        config_from_dict({"dataset": {"name": "x"}, "models": [{"name": "kfda", "tune": {"gamma": []}}]})


def test_per_model_ranking_override():
    from gearml.train import make_selector, ranking_of

    raw = example_config(models=("kfda",))
    raw["models"] += [
        {"name": "kfda", "run_name": "kfda_all", "ranking": {}},
        {"name": "lda", "ranking": {"method": "mutual_info", "k": 3}},
    ]
    config = config_from_dict(raw)
    default, none, own = config.models
    assert ranking_of(config, default) == {"method": "fisher", "k": "all"}
    assert ranking_of(config, none) is None and make_selector(config, none) is None
    assert make_selector(config, own).get_params()["method"] == "mutual_info"
    with pytest.raises(ValueError, match="run names must be unique"):
        config_from_dict({**raw, "models": [{"name": "kfda"}, {"name": "kfda"}]})


@pytest.mark.parametrize(
    ("raw", "match"),
    [
        ({"dataset": {"name": "x"}}, "models"),
        ({"dataset": {"name": "x"}, "models": [{"nam": "lda"}]}, "no 'name'"),
        ({"dataset": {}, "models": [{"name": "lda"}]}, r"\[dataset\] name"),
        (
            {"dataset": {"name": "x"}, "models": [{"name": "lda"}], "evaluation": {"schemes": ["kfold"]}},
            "schemes",
        ),
        ({"dataset": {"name": "x"}, "models": [{"name": "lda"}], "extra": {}}, "unknown section"),
    ],
)
def test_bad_config_names_the_key(raw, match):
    with pytest.raises(ValueError, match=match):
        config_from_dict(raw)


def test_missing_and_empty_store_are_created(tmp_path):
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{tmp_path / 'new' / 'mlruns' / 'mlflow.db'}"
    store = ensure_store(uri)
    assert store.created and (tmp_path / "new" / "mlruns" / "mlflow.db").stat().st_size > 0
    assert store.artifact_root == tmp_path / "new" / "mlruns" / "artifacts"
    empty = tmp_path / "empty" / "mlflow.db"
    empty.parent.mkdir()
    empty.touch()
    store = ensure_store(f"sqlite:///{empty}")
    assert store.created
    assert [e.name for e in MlflowClient(tracking_uri=store.uri).search_experiments()] == ["Default"]
    assert not ensure_store(uri).created  # second time: exists


def test_tracking_uri_default_and_env(tmp_path, monkeypatch):
    from gearml.tracking.store import resolve_tracking_uri

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    assert resolve_tracking_uri(cwd=tmp_path) == f"sqlite:///{tmp_path.resolve()}/mlruns/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "sqlite:////elsewhere/x.db")
    assert resolve_tracking_uri(cwd=tmp_path) == "sqlite:////elsewhere/x.db"
    assert resolve_tracking_uri("sqlite:////given.db") == "sqlite:////given.db"
