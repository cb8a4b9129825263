"""``gearml.predict`` and the exported model: JSON output, bad input, stores (``mlflow models predict``:
tests/test_export.py).

The model under test is a FeatureExtractor + LDA pipeline fitted on the synthetic example dataset
(gearml.tracking.examples) and saved as an MLflow model folder; the recordings are example
recordings written as CSV. The SpectraQuest test trains the KFDA on nine recordings and predicts
the tenth (skipped where the recordings are absent).
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pandas as pd
import pytest

from gearml import predict
from gearml.datasets.examples import example_signals
from gearml.learning.experiment import example_config
from gearml.tracking.export import AssessmentModel, load_model, save_model
from gearml.tracking.store import LegacyFileStoreError, ensure_store

FS = 1024.0


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    from sklearn.pipeline import Pipeline

    from gearml.features import FeatureExtractor
    from gearml.learning import make_model

    signals, meta = example_signals(fs_hz=FS, seed=1)
    channels = tuple(signals)
    X = np.concatenate([signals[c] for c in channels], axis=1)
    y = meta["damage_level"].to_numpy()
    fe = FeatureExtractor(fs_hz=FS, n_channels=2, channel_names=list(channels)).set_output(transform="pandas")
    pipe = Pipeline([("features", fe), ("model", make_model("lda"))]).fit(X, y)
    names = meta.drop_duplicates("damage_level").sort_values("damage_level")["label"].tolist()
    wrapper = AssessmentModel(pipe, FS, channels, signals[channels[0]].shape[1], [0, 1, 2], names)
    path = tmp_path_factory.mktemp("model") / "model"
    save_model(wrapper, path, input_example=X[:1])
    return path


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """One continuous CSV recording per level (a new seed: not the training recordings)."""
    folder = tmp_path_factory.mktemp("recordings")
    signals, meta = example_signals(fs_hz=FS, seed=7, records_per_recording=4)
    out = {}
    for level in (0, 2):
        rows = np.flatnonzero(((meta["damage_level"] == level) & (meta["load_percent"] == 50.0)).to_numpy())[
            :4
        ]
        frame = pd.DataFrame({c: signals[c][rows].ravel() for c in signals})
        out[level] = folder / f"level{level}.csv"
        frame.to_csv(out[level], index=False)
        three = frame.assign(extra=frame["acc_x"])
        three.columns = ["c1", "c2", "c3"]
        three.to_csv(folder / f"level{level}_3ch.csv", index=False)
    return out


def _run(capsys, *argv):
    rc = predict.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def test_json_output(model_dir, recordings, capsys):
    rc, out, _ = _run(capsys, recordings[2], "--fs", FS, "--model", model_dir, "--json")
    assert rc == 0
    items = json.loads(out)  # stdout holds only the JSON list
    assert [i["record"] for i in items] == [0, 1, 2, 3]  # 4 s recording, 1 s records
    for item in items:
        assert set(item) == {"record", "label", "probabilities"}
        assert set(item["probabilities"]) == {"healthy", "damage1", "damage2"}
        assert sum(item["probabilities"].values()) == pytest.approx(1.0)
        assert item["label"] == max(item["probabilities"], key=item["probabilities"].get)
    assert sum(i["label"] == "damage2" for i in items) >= 3
    rc, out, _ = _run(capsys, recordings[0], "--model", model_dir, "--json")  # --fs defaults to the model's
    assert rc == 0 and sum(i["label"] == "healthy" for i in json.loads(out)) >= 3


def test_table_output_has_summary(model_dir, recordings, capsys):
    rc, out, _ = _run(capsys, recordings[2], "--model", model_dir)
    assert rc == 0
    assert "summary:" in out and "majority label: damage2" in out
    assert "p_damage2" in out


def test_wrong_sampling_rate_is_an_error(model_dir, recordings, capsys):
    rc, out, err = _run(capsys, recordings[2], "--fs", 2 * FS, "--model", model_dir, "--json")
    assert rc == 1 and out == ""
    assert "2048 Hz" in err and "trained at 1024 Hz" in err
    clf = load_model(model_dir)
    with pytest.raises(ValueError, match="fs_hz"):
        clf.predict(np.zeros((1, 2 * clf.record_length)), fs_hz=5000.0)


def test_wrong_channel_count_is_an_error(model_dir, recordings, capsys):
    rc, out, err = _run(capsys, recordings[2].with_name("level2_3ch.csv"), "--model", model_dir)
    assert rc == 1 and out == ""
    assert "3 channel(s)" in err and "expects 2 (acc_x, acc_y)" in err
    clf = load_model(model_dir)
    with pytest.raises(ValueError, match="1 channels, the model expects 2"):
        clf.predict(np.zeros((2, 1, clf.record_length)))
    with pytest.raises(ValueError, match="samples per record"):
        clf.predict(np.zeros((2, 2, 100)))


def test_missing_model_is_a_clear_error(tmp_path, recordings, capsys, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    rc, _, err = _run(capsys, recordings[2], "--model-name", "nothing-here")
    assert rc == 1 and "models:/nothing-here@champion" in err and "train first" in err


def _legacy_file_store(folder, monkeypatch):
    """A real MLflow file store with one run (what MLflow 2 wrote by default into ./mlruns)."""
    from mlflow.tracking import MlflowClient

    monkeypatch.setenv("MLFLOW_ALLOW_FILE_STORE", "true")
    client = MlflowClient(tracking_uri=folder.as_uri())
    run = client.create_run(client.create_experiment("old"))
    client.log_metric(run.info.run_id, "acc", 0.75)
    client.set_terminated(run.info.run_id)
    monkeypatch.delenv("MLFLOW_ALLOW_FILE_STORE")
    return run.info.run_id


def test_legacy_file_store_detected_and_migration_command_works(tmp_path, recordings, capsys, monkeypatch):
    from mlflow.tracking import MlflowClient

    run_id = _legacy_file_store(tmp_path / "mlruns", monkeypatch)
    assert (tmp_path / "mlruns" / "0" / "meta.yaml").is_file()
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    with pytest.raises(LegacyFileStoreError) as info:
        ensure_store()
    command = info.value.command
    assert command.startswith("mlflow migrate-filestore --source ")
    rc, _, err = _run(capsys, recordings[2])  # default model: looks into the store
    assert rc == 2 and command in err
    # the printed command migrates the store; afterwards the default store opens with the old run
    subprocess.run(command.split() + ["--no-progress"], check=True, capture_output=True, cwd=tmp_path)
    store = ensure_store()
    assert store.uri == f"sqlite:///{tmp_path.resolve()}/mlruns/mlflow.db"
    assert MlflowClient(tracking_uri=store.uri).get_run(run_id).data.metrics == {"acc": 0.75}


def test_spectraquest_held_out_recording(spectraquest_dir, tmp_path, capsys, monkeypatch):
    """KFDA trained on nine SpectraQuest recordings (leave-one-load-out >= 0.98 there) predicts most
    records of the held-out broken recording at 40 % load as broken."""
    from gearml.learning.experiment import config_from_dict
    from gearml.tracking.runs import train

    held_out = "b30hz40.csv.gz"
    raw = example_config(models=("kfda",), name="sq-holdout")
    raw["dataset"] = {
        "name": "sq_holdout",
        "channels": ["a1", "a2", "a3", "a4"],
        "import": {
            "kind": "spectraquest",
            "path": str(spectraquest_dir),
            "exclude": [held_out],
            "fs_hz": 5120.0,
            "record_duration_s": 1.0,
        },
    }
    raw["evaluation"] = {"schemes": ["leave_one_load_out"]}
    uri = f"sqlite:///{tmp_path / 'mlruns' / 'mlflow.db'}"
    _, result = train(
        config_from_dict(raw), tracking_uri=uri, datasets_dir=tmp_path / "datasets", progress=False
    )
    assert result.champion.metrics["leave_one_load_out_accuracy"] >= 0.98
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    rc, out, _ = _run(capsys, spectraquest_dir / held_out, "--model-name", "sq-holdout", "--json")
    assert rc == 0
    labels = [i["label"] for i in json.loads(out)]
    assert len(labels) >= 15 and np.mean(np.array(labels) == "broken") >= 0.8
