"""End to end: ``python -m gearml.train`` on a small experiment into a temporary MLflow store.

Runs LDA, KFDA, a tuned KFDA (inner leave-one-load-out) and an LDA in baseline mode on the synthetic
example dataset (gearml.datasets.examples) and checks what the store holds: one run per model with
params, per-fold and mean metrics, the dataset input, the figures, a logged raw-record model with
signature and input example, the champion alias on the best run, and the ``--json`` lines.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from factories import example_dataset

from gearml.learning.schema import DEFAULT_CONFIG, REPO_ROOT, load_experiment

TINY_GRID = {"gamma": [0.01, 0.1], "reg": [1e-3, 1e-1]}

EXPERIMENT = """
[experiment]
name = "gearml-example"
seed = 0

[dataset]
name = "example"

[features]
set = "paper"

[ranking]
method = "fisher"
k = "all"

[evaluation]
schemes = ["grouped_cv", "leave_one_load_out"]
cv_folds = 3
noise_snr_db = [10.0]

[[models]]
name = "lda"

[[models]]
name = "kfda"

[[models]]
name = "kfda"
run_name = "kfda_tuned"
tune = { gamma = [0.01, 0.1], reg = [0.001, 0.1] }
inner = "load"

[[models]]
name = "lda"
run_name = "lda_baseline"
features = { baseline = "change" }

[[models]]
name = "lda"
run_name = "lda_or_forest"
tune = { clf = ["lda", { name = "random_forest", n_estimators = 7 }] }
inner = "load"
schemes = ["leave_one_load_out"]
"""


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from gearml.commands.train import main

    root = tmp_path_factory.mktemp("train")
    dataset = example_dataset(root / "datasets")
    config = root / "experiments" / "example.toml"
    config.parent.mkdir()
    config.write_text(EXPERIMENT)
    uri = f"sqlite:///{root / 'mlruns' / 'mlflow.db'}"
    argv = ["--config", str(config), "--tracking-uri", uri, "--datasets-dir", str(root / "datasets")]
    return dataset, uri, argv + ["--no-progress", "--json"], main


@pytest.fixture(scope="module")
def runs(trained):
    import contextlib
    import io

    dataset, uri, argv, main = trained
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(argv) == 0
    return dataset, uri, [json.loads(line) for line in out.getvalue().splitlines()]


def _store_runs(uri):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    experiment = client.get_experiment_by_name("gearml-example")
    return client, experiment, {r.info.run_name: r for r in client.search_runs([experiment.experiment_id])}


def test_json_prints_one_object_per_run(runs):
    _, _, lines = runs
    assert [line["model"] for line in lines] == ["lda", "kfda", "kfda_tuned", "lda_baseline", "lda_or_forest"]
    assert sum(line["champion"] for line in lines) == 1
    for line in lines:
        own = {"leave_one_load_out"} if line["model"] == "lda_or_forest" else {"grouped_cv"}
        assert set(line["metrics"]) == {"leave_one_load_out"} | own
        lolo = line["metrics"]["leave_one_load_out"]
        assert set(lolo["folds"]) == {"load=0", "load=50", "load=100"}
        assert lolo["accuracy"] == pytest.approx(np.mean([f["accuracy"] for f in lolo["folds"].values()]))
        assert set(lolo["recall"]) == {"healthy", "damage1", "damage2"}
    assert {line["model"]: line["mode"] for line in lines}["lda_baseline"] == "baseline"


def test_one_run_per_model_with_params_and_metrics(runs):
    dataset, uri, lines = runs
    client, experiment, store = _store_runs(uri)
    assert set(store) == {"lda", "kfda", "kfda_tuned", "lda_baseline", "lda_or_forest"}
    assert experiment.tags["mlflow.experimentKind"] == "custom_model_development"  # opens on the runs
    for name, run in store.items():
        p, m = run.data.params, run.data.metrics
        assert run.info.run_id == next(line["run_id"] for line in lines if line["model"] == name)
        assert p["dataset"] == "example" and float(p["fs_hz"]) == dataset.fs_hz
        assert int(p["record_length"]) == dataset.n_samples and p["channels"] == "acc_x,acc_y"
        assert int(p["n_features"]) == 22  # 11 paper indicators x 2 channels
        if name == "lda_or_forest":  # scored by its own schemes only
            assert p["schemes"] == "leave_one_load_out" and not any(k.startswith("grouped_cv") for k in m)
            continue
        folds = [m[f"leave_one_load_out_load_{v}_accuracy"] for v in ("0", "50", "100")]
        assert m["leave_one_load_out_accuracy"] == pytest.approx(np.mean(folds))
        history = client.get_metric_history(run.info.run_id, "grouped_cv_fold_accuracy")
        assert [h.step for h in history] == [0, 1, 2]
        assert m["grouped_cv_accuracy"] == pytest.approx(np.mean([h.value for h in history]))
        # the example's levels are separable at every load: far above chance (1/3)
        assert m["grouped_cv_accuracy"] > 0.8 and m["leave_one_load_out_accuracy"] > 0.8
        assert {"grouped_cv_accuracy_snr_10db", "grouped_cv_accuracy_snr_20db"} <= set(m)
        # added noise on the primary scheme: the clean point is the pooled leave-one-load-out accuracy
        assert m["leave_one_load_out_added_noise_accuracy_snr_clean"] == pytest.approx(
            m["leave_one_load_out_pooled_accuracy"]
        )
    assert store["lda_baseline"].data.params["mode"] == "baseline"
    assert store["lda"].data.params["mode"] == "no_baseline"


def test_tuned_run_logs_its_grid_and_choice(runs):
    _, uri, _ = runs
    _, _, store = _store_runs(uri)
    p, m = store["kfda_tuned"].data.params, store["kfda_tuned"].data.metrics
    assert json.loads(p["tune.grid"]) == {f"clf__{k}": v for k, v in TINY_GRID.items()}
    assert p["tune.inner"] == "load"
    assert float(p["tune.best.clf__gamma"]) in TINY_GRID["gamma"]
    assert float(p["tune.best.clf__reg"]) in TINY_GRID["reg"]
    assert 0.8 < m["tune_inner_cv_accuracy"] <= 1.0
    grid = json.loads(store["lda_or_forest"].data.params["tune.grid"])["clf"]  # the table became a forest
    assert grid == [
        "LinearDiscriminantAnalysis()",
        "RandomForestClassifier(n_estimators=7, n_jobs=1, random_state=0)",
    ]
    assert json.loads(store["lda_or_forest"].data.params["tune.best.clf"]) in grid


def test_dataset_input_and_figures(runs):
    _, uri, _ = runs
    client, _, store = _store_runs(uri)
    run = store["kfda"]
    assert [i.dataset.name for i in run.inputs.dataset_inputs] == ["example"]
    figures = {a.path for a in client.list_artifacts(run.info.run_id, "figures")}
    assert {
        "figures/confusion_grouped_cv.png",
        "figures/confusion_leave_one_load_out.png",
        "figures/ranking_leave_one_load_out.png",
        "figures/change_percentage.png",
        "figures/noise_grouped_cv_snr.png",
        "figures/noise_added_noise.png",
    } <= figures


def test_champion_is_the_best_run_and_predicts(runs):
    import mlflow
    from mlflow.tracking import MlflowClient

    from gearml.tracking.loading import load_model

    dataset, uri, lines = runs
    version = MlflowClient(tracking_uri=uri).get_model_version_by_alias("gearml-example", "champion")
    best = max(
        lines,
        key=lambda r: (
            r["metrics"]["leave_one_load_out"]["accuracy"],
            -r["metrics"]["leave_one_load_out"]["mae_levels"],
            r["metrics"].get("grouped_cv", {}).get("accuracy", -np.inf),  # a model may skip it
        ),
    )
    assert version.run_id == best["run_id"] and best["champion"]
    mlflow.set_tracking_uri(uri)
    model = load_model("models:/gearml-example@champion", tracking_uri=uri)
    assert model.channel_names == dataset.channels and model.record_length == dataset.n_samples
    records = dataset.records()
    conditions = dataset.metadata
    reference = None
    if model.baseline != "none":
        from gearml.features.conditioned import ReferenceRecords

        healthy = conditions["damage_level"].to_numpy() == 0
        reference = ReferenceRecords(records[healthy], conditions[healthy])
    pred = model.predict(records, conditions=conditions, reference=reference)
    assert np.mean(pred["damage_level"].to_numpy() == conditions["damage_level"].to_numpy()) > 0.9
    assert np.allclose(pred.filter(like="proba_").sum(axis=1), 1.0)


def _rank(line):
    lolo = line["metrics"]["leave_one_load_out"]
    return lolo["accuracy"], -lolo["mae_levels"]


def test_partial_rerun_keeps_a_better_champion(runs, trained, capsys):
    """A rerun of fewer models on the same data registers its best but leaves the alias on a better
    champion; a model at least as good takes the alias."""
    from mlflow.tracking import MlflowClient

    _, uri, lines = runs
    _, _, argv, main = trained
    base = [a for a in argv if a != "--json"]
    client = MlflowClient(tracking_uri=uri)
    before = client.get_model_version_by_alias("gearml-example", "champion")
    champion = next(line for line in lines if line["run_id"] == before.run_id)
    weaker = [line["model"] for line in lines if _rank(line) < _rank(champion)]
    assert weaker, "the example experiment must have a model below its champion"
    assert main([*base, "--models", weaker[0]]) == 0
    out = capsys.readouterr().out
    assert f"best of this run: {weaker[0]}" in out
    assert f"the champion stays version {before.version} ({champion['model']}" in out
    after = client.get_model_version_by_alias("gearml-example", "champion")
    assert after.version == before.version
    newest = max(int(v.version) for v in client.search_model_versions("name='gearml-example'"))
    assert newest > int(before.version), "the rerun's best is still registered as a version"
    assert main([*base, "--models", champion["model"]]) == 0  # the same model again: as good, so it moves
    out = capsys.readouterr().out
    assert f"champion: {champion['model']}" in out
    moved = client.get_model_version_by_alias("gearml-example", "champion")
    assert int(moved.version) > int(before.version)
    client.delete_run(moved.run_id)  # a deleted champion gives way even to a weaker model
    assert main([*base, "--models", weaker[0]]) == 0
    assert f"champion: {weaker[0]}" in capsys.readouterr().out
    assert client.get_model_version_by_alias("gearml-example", "champion").run_id != moved.run_id


def test_summary_table_and_exit_codes(trained, capsys, tmp_path):
    _, uri, argv, main = trained
    base = [a for a in argv if a != "--json"]
    fresh_store = tmp_path / "mlruns"
    fresh_uri = ["--tracking-uri", f"sqlite:///{fresh_store / 'mlflow.db'}"]
    assert main([*base, *fresh_uri, "--models", "lda"]) == 0  # an empty store: the best takes the alias
    out = capsys.readouterr().out
    assert "champion: lda" in out and "models:/gearml-example@champion (version 1)" in out
    assert main([*base, "--models", "nope"]) == 1
    assert "gearml.train: error: --models ['nope'] not in the experiment" in capsys.readouterr().err
    assert main(["--config", "/does/not/exist.toml"]) == 1
    for bad, message in (
        (["--models", "nope"], "not in the experiment"),
        (["--workers", "0"], "workers must be >= 1"),
        (["--datasets-dir", str(tmp_path / "no-datasets")], "dataset 'example' not found"),
    ):
        other = tmp_path / "other-mlruns"
        assert main([*base, "--tracking-uri", f"sqlite:///{other / 'mlflow.db'}", *bad]) == 1
        assert message in capsys.readouterr().err
        assert not other.exists(), f"{bad} must fail before a store is created"
    with pytest.raises(SystemExit) as usage:
        main(["--no-such-option"])
    assert usage.value.code == 2


def test_shipped_experiments_load():
    """Every experiment under experiments/ parses against the schema and names files that exist."""
    for path in sorted((REPO_ROOT / "experiments").glob("*.toml")):
        config = load_experiment(path)
        if config.dataset.generate:
            assert config.resolve(config.dataset.generate).is_file(), path
    assert load_experiment(DEFAULT_CONFIG).primary == "leave_one_load_out"


SPECTRAL_KURTOSIS = """
[experiment]
name = "gearml-sk"
seed = 0

[dataset]
name = "example"

[features]
set = "spectral_kurtosis"
family_params = { spectral_kurtosis = { window_samples = 32 } }

[evaluation]
schemes = ["grouped_cv", "leave_one_load_out"]
cv_folds = 3

[[models]]
name = "lda"

[[models]]
name = "lda"
run_name = "lda_paper_and_sk"
features = { set = ["kurtosis", "crest", "spectral_kurtosis"] }
"""


def test_a_new_feature_family_trains_exports_and_predicts(tmp_path, capsys):
    """The spectral kurtosis family, added as one module and one registry line, goes through a training
    config, MLflow export and ``gearml predict``; it reads no operating condition, so predict asks for
    none and refuses one given."""
    import pandas as pd

    from gearml.commands.predict import main as predict
    from gearml.commands.train import main as train
    from gearml.datasets.examples import example_signals

    dataset = example_dataset(tmp_path / "datasets")
    config = tmp_path / "experiments" / "sk.toml"
    config.parent.mkdir()
    config.write_text(SPECTRAL_KURTOSIS)
    uri = f"sqlite:///{tmp_path / 'mlruns' / 'mlflow.db'}"
    argv = ["--config", str(config), "--tracking-uri", uri, "--datasets-dir", str(tmp_path / "datasets")]
    assert train([*argv, "--no-progress", "--json"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert {line["model"] for line in lines} == {"lda", "lda_paper_and_sk"}
    # the example's bursts come every 125 ms: a 31 ms STFT window sees them as impulsive (chance is 1/3)
    accuracy = {line["model"]: line["metrics"]["leave_one_load_out"]["accuracy"] for line in lines}
    assert accuracy["lda"] > 0.7 and accuracy["lda_paper_and_sk"] > 0.9
    signals, meta = example_signals(fs_hz=dataset.fs_hz, seed=11, records_per_recording=2)
    rows = np.flatnonzero((meta["damage_level"] == 2).to_numpy())[:2]
    recording = tmp_path / "damaged.csv"
    pd.DataFrame({c: signals[c][rows].ravel() for c in dataset.channels}).to_csv(recording, index=False)
    base = [
        str(recording),
        "--fs-hz",
        f"{dataset.fs_hz:g}",
        "--model-name",
        "gearml-sk",
        "--tracking-uri",
        uri,
    ]
    assert predict([*base, "--json"]) == 0
    predicted = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(predicted) == 2 and all(p["label"] == "damage2" for p in predicted)
    assert predict([*base, "--speed-rpm", "600"]) == 1
    assert "the model does not read speed_rpm" in capsys.readouterr().err
