"""The registry stays honest (gearml.tracking.runs): the alias champion moves only to a model of the same
data (the dataset's fingerprint: the content of its files) and evaluation, or with --replace-champion;
every run records the dataset and the config that produced it; what is logged is what ran (grouped-CV
folds, the features a ranking kept); options that would change nothing are refused."""

from __future__ import annotations

import hashlib
import json

import pytest
from factories import example_dataset

from gearml.tracking.runs import dataset_fingerprint

EXPERIMENT = """
[experiment]
name = "gearml-{name}"
registered_model = "gearml-shared"
seed = 0

[dataset]
name = "{dataset}"

[features]
set = "paper"

[ranking]
method = "fisher"
k = {k}

[evaluation]
schemes = ["grouped_cv", "leave_one_load_out"]
cv_folds = {folds}

[[models]]
name = "lda"
"""


def _config(root, name, dataset, k=4, folds=3):
    path = root / "experiments" / f"{name}.toml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(EXPERIMENT.format(name=name, dataset=dataset, k=k, folds=folds))
    return path


def _train(capsys, root, config, *more):
    from gearml.commands.train import main

    argv = ["--config", str(config), "--datasets-dir", str(root / "datasets"), "--workers", "1"]
    rc = main([*argv, "--tracking-uri", f"sqlite:///{root / 'mlruns' / 'mlflow.db'}", "--json", *more])
    captured = capsys.readouterr()
    return rc, [json.loads(line) for line in captured.out.splitlines()], captured.err


def _client(root):
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=f"sqlite:///{root / 'mlruns' / 'mlflow.db'}")


def _champion_run(root) -> str:
    return _client(root).get_model_version_by_alias("gearml-shared", "champion").run_id


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = tmp_path_factory.mktemp("registry")
    example_dataset(root / "datasets", "example", seed=0)
    example_dataset(root / "datasets", "other", seed=5)  # same layout, other recordings
    return root


def test_the_champion_moves_only_to_a_model_of_the_same_data(root, capsys):
    rc, first, err = _train(capsys, root, _config(root, "a", "example"))
    assert rc == 0 and first[0]["champion"], err
    champion = _champion_run(root)
    # a copied config naming another dataset and the same registered model: the alias stays
    rc, other, err = _train(capsys, root, _config(root, "b", "other"))
    assert rc == 0 and not other[0]["champion"] and _champion_run(root) == champion
    # the summary says why (text mode)
    from gearml.commands.train import main

    rc = main(
        [
            "--config",
            str(_config(root, "b", "other")),
            "--datasets-dir",
            str(root / "datasets"),
            "--workers",
            "1",
        ]
        + ["--tracking-uri", f"sqlite:///{root / 'mlruns' / 'mlflow.db'}", "--no-progress"]
    )
    out = capsys.readouterr().out
    assert rc == 0 and "trained on other data or evaluated otherwise (dataset example vs other" in out
    assert "--replace-champion moves it" in out and _champion_run(root) == champion
    rc, moved, _ = _train(capsys, root, _config(root, "b", "other"), "--replace-champion")
    assert rc == 0 and moved[0]["champion"] and _champion_run(root) == moved[0]["run_id"]


def test_the_same_name_with_other_content_is_other_data(tmp_path, capsys):
    example_dataset(tmp_path / "datasets", "example", seed=0)
    rc, first, _ = _train(capsys, tmp_path, _config(tmp_path, "a", "example"))
    champion = _champion_run(tmp_path)
    before = dataset_fingerprint(tmp_path / "datasets" / "example")
    example_dataset(tmp_path / "datasets", "example", seed=9)  # regenerated in place: other recordings
    assert dataset_fingerprint(tmp_path / "datasets" / "example") != before
    rc, again, _ = _train(capsys, tmp_path, _config(tmp_path, "a", "example"))
    assert rc == 0 and not again[0]["champion"] and _champion_run(tmp_path) == champion


def test_every_run_records_its_dataset_and_config(root, capsys):
    config = _config(root, "a", "example")
    rc, runs, _ = _train(capsys, root, config)
    params = _client(root).get_run(runs[0]["run_id"]).data.params
    assert params["dataset"] == "example"
    assert params["dataset_fingerprint"] == dataset_fingerprint(root / "datasets" / "example")
    assert len(params["dataset_fingerprint"]) == 16
    assert params["config_path"] == str(config.resolve())
    assert params["config_sha256"] == hashlib.sha256(config.read_bytes()).hexdigest()


def test_what_cannot_run_as_asked_is_refused_before_work(root, capsys):
    """cv_folds = 500 on 6 recordings per level could run 6 folds, and k = 1000 of 22 indicators could
    keep 22: each refused in one line naming the key, before a model is fitted or a run logged."""
    rc, runs, err = _train(capsys, root, _config(root, "big", "example", folds=500))
    assert rc == 1 and runs == [] and len(err.strip().splitlines()) == 1, err
    assert "[evaluation] cv_folds = 500: dataset 'example' allows at most 6 grouped-CV folds" in err
    assert "set cv_folds <= 6" in err
    rc, runs, err = _train(capsys, root, _config(root, "big", "example", k=1000))
    assert rc == 1 and runs == [] and len(err.strip().splitlines()) == 1, err
    assert "[ranking] k = 1000: the features of [[models]] lda give 22" in err and "set k <= 22" in err
    if (root / "mlruns").exists():  # nothing logged by either
        assert _client(root).get_experiment_by_name("gearml-big") is None
    rc, runs, err = _train(capsys, root, _config(root, "big", "example", k=22, folds=6))  # the limits
    assert rc == 0, err
    params = _client(root).get_run(runs[0]["run_id"]).data.params
    assert params["cv_folds"] == "6" and params["ranking.k"] == "22" and "cv_folds_asked" not in params


def test_options_that_would_change_nothing_are_refused(root, capsys):
    """--gearbox for an experiment whose features read no gearbox."""
    rc, _, err = _train(
        capsys, root, _config(root, "a", "example"), "--gearbox", "experiments/machines/paper.toml"
    )
    assert rc == 1 and "no model of" in err and "reads a gearbox" in err and "leave --gearbox out" in err
