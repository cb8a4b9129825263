"""``gearml.predict`` and the exported model: JSON output, bad input, stores (``mlflow models predict``:
tests/test_export.py).

The model under test is a FeatureExtractor + LDA pipeline fitted on the synthetic example dataset
(gearml.tracking.examples) and saved as an MLflow model folder; the recordings are example
recordings written as CSV. The SpectraQuest test trains the KFDA on nine recordings and predicts
the tenth (skipped where the recordings are absent).
"""

from __future__ import annotations

import json
import re
import subprocess

import numpy as np
import pandas as pd
import pytest
from factories import example_config

from gearml import predict
from gearml.datasets.examples import example_signals
from gearml.errors import OutOfRangeError
from gearml.learning.assessment import AssessmentModel
from gearml.tracking.export import save_model
from gearml.tracking.loading import load_model
from gearml.tracking.store import LegacyFileStoreError, ensure_store

FS = 1024.0


def _lda_model(with_envelope: bool = False) -> tuple[AssessmentModel, np.ndarray]:
    """A FeatureExtractor + LDA pipeline on the example dataset, and its training records; with the
    training envelope of those records and their loads if asked."""
    from sklearn.pipeline import Pipeline

    from gearml.features import FeatureExtractor
    from gearml.features.training_envelope import TrainingEnvelope
    from gearml.learning import make_model

    signals, meta = example_signals(fs_hz=FS, seed=1)
    channels = tuple(signals)
    X = np.concatenate([signals[c] for c in channels], axis=1)
    y = meta["damage_level"].to_numpy()
    fe = FeatureExtractor(fs_hz=FS, n_channels=2, channel_names=list(channels))
    pipe = Pipeline([("features", fe), ("model", make_model("lda"))]).fit(X, y)
    names = meta.drop_duplicates("damage_level").sort_values("damage_level")["label"].tolist()
    envelope = TrainingEnvelope.fit(X, FS, channels, conditions=meta) if with_envelope else None
    model = AssessmentModel(pipe, FS, channels, X.shape[1] // 2, [0, 1, 2], names, envelope=envelope)
    return model, X


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    model, X = _lda_model()
    path = tmp_path_factory.mktemp("model") / "model"
    save_model(model, path, input_example=X[:1])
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


def _run(capsys, *argv, fs_hz=FS):
    """``python -m gearml.predict ARGV`` with ``--fs-hz fs_hz`` unless ARGV gives it or ``fs_hz`` is None
    (the test recordings are CSV files without a time column: they state no rate)."""
    given = "--fs-hz" in map(str, argv) or fs_hz is None
    rc = predict.main([str(a) for a in argv] + ([] if given else ["--fs-hz", str(fs_hz)]))
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def _lines(out):
    return [json.loads(line) for line in out.splitlines()]


def test_json_lines_one_object_per_record(model_dir, recordings, capsys):
    rc, out, _ = _run(capsys, recordings[2], "--fs-hz", FS, "--model", model_dir, "--json")
    assert rc == 0
    items = _lines(out)  # stdout holds only the JSON lines
    assert [i["record"] for i in items] == [0, 1, 2, 3]  # 4 s recording, 1 s records
    assert [i["start_s"] for i in items] == [0.0, 1.0, 2.0, 3.0]
    for item in items:
        assert set(item) == {"file", "record", "start_s", "label", "damage_level", "probabilities"}
        assert item["file"] == str(recordings[2])
        assert set(item["probabilities"]) == {"healthy", "damage1", "damage2"}
        assert sum(item["probabilities"].values()) == pytest.approx(1.0)
        assert item["label"] == max(item["probabilities"], key=item["probabilities"].get)
    assert sum(i["label"] == "damage2" for i in items) >= 3
    rc, out, _ = _run(
        capsys, recordings[0], "--model", model_dir, "--json"
    )  # --fs-hz defaults to the model's
    assert rc == 0 and sum(i["label"] == "healthy" for i in _lines(out)) >= 3


def test_many_recordings_folders_and_globs(model_dir, recordings, capsys):
    folder = recordings[0].parent
    rc, out, _ = _run(capsys, folder / "level?.csv", "--model", model_dir, "--json")  # a glob: level0, level2
    assert rc == 0 and sorted({i["file"] for i in _lines(out)}) == [str(recordings[0]), str(recordings[2])]
    rc, out, err = _run(capsys, folder, "--model", model_dir, "--json")  # a folder: the 3-column files too
    assert rc == 1 and out == "" and "level0_3ch.csv" in err  # one bad file stops the run before printing
    rc, out, _ = _run(capsys, recordings[0], recordings[2], "--model", model_dir, "--json")
    files = [i["file"] for i in _lines(out)]
    assert rc == 0 and files == [str(recordings[0])] * 4 + [str(recordings[2])] * 4
    rc, out, _ = _run(capsys, recordings[0], recordings[2], "--model", model_dir)
    assert rc == 0 and "summary:" in out and out.count("channels matched by name") == 2
    assert "majority_label" in out and "damage2" in out and "p_damage2" in out


def test_channels_by_name_not_by_position(model_dir, recordings, tmp_path, capsys):
    """Issue 12: three columns p, q, r of white noise used to give a confident crack label (channels were
    taken by position); now a recording without the model's channel names is an error."""
    noise = pd.DataFrame(np.random.default_rng(0).standard_normal((4096, 3)), columns=["p", "q", "r"])
    noise.to_csv(tmp_path / "noise.csv", index=False)
    rc, out, err = _run(capsys, tmp_path / "noise.csv", "--model", model_dir, "--json")
    assert rc == 1 and out == ""
    assert (
        "channels ['p', 'q', 'r']" in err
        and "expects ['acc_x', 'acc_y'] by name" in err
        and "--channel-map" in err
    )
    three = recordings[2].with_name("level2_3ch.csv")  # the level-2 recording with renamed columns c1, c2, c3
    rc, out, _ = _run(capsys, three, "--model", model_dir, "--channel-map", "acc_x=c1,acc_y=1")
    assert rc == 0 and "channels mapped by --channel-map (acc_x<-c1, acc_y<-1)" in out
    rc, _, err = _run(capsys, three, "--model", model_dir, "--channel-map", "acc_x=c1")
    assert rc == 1 and "missing ['acc_y']" in err
    rc, _, err = _run(
        capsys, three, "--model", model_dir, "--channel-map", "acc_x=c1,acc_y=0"
    )  # c1: column 0
    assert rc == 1 and "column(s) ['c1'] of" in err and "mapped to two model channels" in err
    rc, _, err = _run(capsys, three, "--model", model_dir, "--channel-map", "acc_x=1,acc_x=0,acc_y=2")
    assert rc == 1 and "--channel-map: 'acc_x' is given twice" in err


def test_wrong_sampling_rate_is_an_error(model_dir, recordings, capsys, tmp_path):
    rc, out, err = _run(capsys, recordings[2], "--fs-hz", 2 * FS, "--model", model_dir, "--json")
    assert rc == 1 and out == ""
    assert "2048 Hz" in err and "trained at 1024 Hz" in err
    timed = pd.read_csv(recordings[2])  # a file that states its own rate, and no --fs-hz
    timed.insert(0, "time_s", np.arange(len(timed)) / (2 * FS))
    timed.to_csv(tmp_path / "timed.csv", index=False)
    rc, out, err = _run(capsys, tmp_path / "timed.csv", "--model", model_dir, fs_hz=None)
    assert rc == 1 and out == ""
    assert "the file says fs = 2048 Hz, and the model takes records at 1024 Hz" in err, err
    assert "was given" not in err
    timed["time_s"] *= 2  # now at the model's rate: its own rate is enough
    timed.to_csv(tmp_path / "timed.csv", index=False)
    rc, out, err = _run(capsys, tmp_path / "timed.csv", "--model", model_dir, "--json", fs_hz=None)
    assert rc == 0, err
    # a file that states no rate is never taken to be at the model's: a decimated healthy recording
    # used to be called damaged with probability 1
    rc, out, err = _run(capsys, recordings[0], "--model", model_dir, fs_hz=None)
    assert rc == 1 and out == ""
    assert "level0.csv: the file states no sampling rate; give it with --fs-hz" in err
    assert "the model takes records at 1024 Hz" in err
    clf = load_model(model_dir)
    with pytest.raises(ValueError, match="fs_hz"):
        clf.predict(np.zeros((1, 2 * clf.record_length)), fs_hz=5000.0)


def test_wrong_record_shapes_are_errors(model_dir):
    clf = load_model(model_dir)
    with pytest.raises(ValueError, match="1 channels, the model expects 2"):
        clf.predict(np.zeros((2, 1, clf.record_length)))
    with pytest.raises(ValueError, match="samples per record"):
        clf.predict(np.zeros((2, 2, 100)))


def test_missing_model_is_a_clear_error(tmp_path, recordings, capsys, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    rc, _, err = _run(capsys, recordings[2], "--model-name", "nothing-here")
    assert rc == 1 and "train first" in err
    assert not (tmp_path / "mlflow.db").exists()  # predict never creates a store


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
    assert rc == 1 and command in err and len(err.strip().splitlines()) == 1
    # the printed command migrates the store; afterwards the default store opens with the old run
    subprocess.run(command.split() + ["--no-progress"], check=True, capture_output=True, cwd=tmp_path)
    store = ensure_store()
    assert store.uri == f"sqlite:///{tmp_path.resolve()}/mlruns/mlflow.db"
    assert MlflowClient(tracking_uri=store.uri).get_run(run_id).data.metrics == {"acc": 0.75}


@pytest.fixture(scope="module")
def condition_models(tmp_path_factory):
    """Two models on the example records: one needing the load as an input, one in baseline mode."""
    from sklearn import config_context
    from sklearn.pipeline import Pipeline

    from gearml.features import FeatureExtractor
    from gearml.features.conditioned import ConditionAwareFeatures, ReferenceRecords
    from gearml.learning import make_model

    signals, meta = example_signals(fs_hz=FS, seed=1)
    channels = tuple(signals)
    X = np.concatenate([signals[c] for c in channels], axis=1)
    y = meta["damage_level"].to_numpy()
    names = ["healthy", "damage1", "damage2"]
    out = {}
    root = tmp_path_factory.mktemp("condition_models")
    for name, kw, inputs, baseline in (
        ("load_input", {"condition_inputs": ("load_percent",)}, ("load_percent",), "none"),
        ("baseline", {"baseline": "change"}, (), "change"),
    ):
        fe = FeatureExtractor(fs_hz=FS, n_channels=2, channel_names=list(channels))
        pipe = Pipeline([("features", ConditionAwareFeatures(fe, **kw)), ("model", make_model("lda"))])
        healthy = y == 0
        fit = {"conditions": meta}
        if baseline != "none":
            fit = {"conditions": meta[~healthy], "reference": ReferenceRecords(X[healthy], meta[healthy])}
        with config_context(enable_metadata_routing=True):
            pipe.fit(
                X if baseline == "none" else X[~healthy], y if baseline == "none" else y[~healthy], **fit
            )
        model = AssessmentModel(
            pipe, FS, channels, X.shape[1] // 2, [0, 1, 2], names, inputs, baseline=baseline
        )
        out[name] = save_model(model, root / name)
    return out


def test_condition_inputs_come_from_the_options(condition_models, recordings, capsys):
    model = condition_models["load_input"]
    rc, _, err = _run(capsys, recordings[2], "--model", model)
    assert rc == 1 and "load_percent" in err  # the model needs the load: no prediction without it
    assert "(on the command line: --load-percent)" in err  # the option of the column the model needs
    rc, _, err = _run(capsys, recordings[2], "--model", model, "--load-nm", 500)
    assert rc == 1  # a load in N·m is not converted, nor silently ignored
    assert "does not read load_nm (it reads load_percent); leave it out" in err
    assert "(on the command line: leave out --load-nm)" in err
    rc, out, _ = _run(capsys, recordings[2], "--model", model, "--load-percent", 50, "--json")
    assert rc == 0 and sum(i["label"] == "damage2" for i in _lines(out)) >= 3
    with pytest.raises(SystemExit) as usage:  # one load option at a time
        predict.main([str(recordings[2]), "--model", str(model), "--load-percent", "50", "--load-nm", "3"])
    assert usage.value.code == 2


def test_baseline_mode_needs_healthy_recordings(condition_models, recordings, capsys):
    model = condition_models["baseline"]
    rc, _, err = _run(capsys, recordings[2], "--model", model, "--load-percent", 50)
    assert rc == 1 and "--baseline HEALTHY_RECORDINGS" in err
    rc, out, _ = _run(
        capsys, recordings[2], "--model", model, "--load-percent", 50, "--baseline", recordings[0], "--json"
    )
    assert rc == 0 and sum(i["label"] == "damage2" for i in _lines(out)) >= 3
    rc, _, err = _run(
        capsys, recordings[2], "--model", model_dir_of(condition_models), "--baseline", recordings[0]
    )
    assert rc == 1 and "does not use a baseline" in err


def test_a_condition_the_model_does_not_read_is_refused(model_dir, condition_models, recordings, capsys):
    """A condition no step reads would not change the answer: refused, naming what the model reads."""
    rc, out, err = _run(
        capsys, recordings[2], "--model", model_dir, "--speed-rpm", 700, "--load-class", "high"
    )
    assert rc == 1 and out == ""
    assert "does not read speed_rpm, load_class (it reads no operating condition); leave them out" in err
    assert "(on the command line: leave out --speed-rpm and --load-class)" in err
    rc, _, err = _run(capsys, recordings[2], "--model", model_dir, "--speed-hz", 11.7)
    assert rc == 1 and "(on the command line: leave out --speed-hz)" in err  # the option given
    # baseline mode matches references on the conditions given: every match_on column is read
    rc, _, err = _run(
        capsys, recordings[2], "--model", condition_models["baseline"], "--load-percent", 50,
        "--speed-rpm", 700, "--baseline", recordings[0], "--json",
    )  # fmt: skip
    assert rc == 0, err


def test_conditions_read_follow_what_predicts():
    """A fitted search reads what its best candidate reads, not its template; a fitted soft vote what its
    fitted members read (the template here reads the load, the refitted best does not)."""
    from sklearn.base import BaseEstimator, ClassifierMixin
    from sklearn.pipeline import Pipeline

    from gearml.features import FeatureExtractor
    from gearml.features.conditioned import ConditionAwareFeatures
    from gearml.learning.ensemble import SoftVoteClassifier
    from gearml.learning.walk import find

    def readers(model):
        return find(model, (ConditionAwareFeatures, FeatureExtractor))

    class FittedSearch(ClassifierMixin, BaseEstimator):  # what a fitted GroupedGridSearch exposes
        def __init__(self, estimator=None):
            self.estimator = estimator

    def features(representation):
        return Pipeline(
            [("features", ConditionAwareFeatures(FeatureExtractor(), representation=representation))]
        )

    search = FittedSearch(estimator=features("per_torque2"))
    search.best_estimator_ = features("log")
    reads = [step.conditions_read() for step in readers(Pipeline([("tune", search)]))]
    assert reads == [()]
    vote = SoftVoteClassifier([("a", features("per_torque2"))])
    vote.estimators_ = [features("log")]
    assert [step.conditions_read() for step in readers(vote)] == [()]


def test_conditions_read_by_each_feature_step():
    from gearml.features import FeatureExtractor
    from gearml.features.conditioned import ConditionAwareFeatures

    paper = FeatureExtractor(fs_hz=FS)
    orders = FeatureExtractor(fs_hz=FS, features=["order_bands"])
    tach = FeatureExtractor(
        fs_hz=FS,
        n_channels=2,
        channel_names=["acc", "tach"],
        features=["order_bands"],
        tachometer_channel="tach",
    )
    assert paper.conditions_read() == ()
    assert orders.conditions_read() == ("speed_rpm",)  # order bands need the speed ...
    assert tach.conditions_read() == ()  # ... unless a tachometer measures it
    assert ConditionAwareFeatures(orders, condition_inputs=("load_nm",)).conditions_read() == (
        "speed_rpm",
        "load_nm",
    )
    assert ConditionAwareFeatures(paper, representation="per_torque2").conditions_read() == (
        "load_nm",
        "load_percent",
    )
    assert ConditionAwareFeatures(paper, baseline="change", match_on=("load_class",)).conditions_read() == (
        "load_class",
    )


@pytest.fixture(scope="module")
def enveloped_model(tmp_path_factory):
    """The LDA model of ``model_dir`` with the training envelope of its records and loads."""
    return save_model(_lda_model(with_envelope=True)[0], tmp_path_factory.mktemp("enveloped") / "model")


def test_records_unlike_the_training_data_are_refused(
    enveloped_model, model_dir, recordings, tmp_path, capsys
):
    """A recording in another unit (x 1000) got a confident damage label; now it is refused naming the
    file, the record and the indicator, unless --allow-out-of-range, which marks it."""
    rc, out, err = _run(capsys, recordings[0], "--model", enveloped_model, "--json")
    assert rc == 0, err
    assert all("in_training_range" not in i for i in _lines(out))  # inside: the usual output
    assert "without a training envelope" not in err
    rc, _, err = _run(capsys, recordings[0], "--model", model_dir, "--json")
    assert rc == 0 and "note: saved without a training envelope" in err  # an older model says so
    scaled = pd.read_csv(recordings[0]) * 1000.0
    scaled.to_csv(tmp_path / "in_mm.csv", index=False)
    rc, out, err = _run(capsys, tmp_path / "in_mm.csv", "--model", enveloped_model, "--json")
    assert rc == 1 and out == ""
    assert "in_mm.csv record 0; " in err and "where the training data allow [" in err
    assert re.search(r"acc_[xy]__(rms|std) = \d", err)  # the level indicators: 1000 x the training ones
    assert "(another unit, machine or a broken sensor, or damage beyond the training data's)" in err
    assert "--allow-out-of-range" in err
    both = [recordings[0], tmp_path / "in_mm.csv"]
    rc, out, err = _run(capsys, *both, "--model", enveloped_model, "--json", "--allow-out-of-range")
    assert rc == 0, err
    marks = {(i["file"].endswith("in_mm.csv"), i["in_training_range"]) for i in _lines(out)}
    assert marks == {(False, True), (True, False)}
    rc, _, err = _run(capsys, recordings[0], "--model", enveloped_model, "--load-percent", 1e9)
    assert rc == 1 and "does not read load_percent" in err  # what the model does not read comes first
    model = load_model(enveloped_model)
    envelope = model.envelope  # kept in the model folder (model.json)
    assert envelope is not None and envelope.conditions["load_percent"] == (0.0, 100.0)


def test_a_condition_far_beyond_the_training_range_is_refused(recordings):
    """A model reading the load, trained on 0-100 %, refuses 1e9 % (an option in the wrong unit) and 350 %
    (beyond the condition factor 1.25: extrapolation), and takes 110 %."""
    from sklearn import config_context
    from sklearn.pipeline import Pipeline

    from gearml.features import FeatureExtractor
    from gearml.features.conditioned import ConditionAwareFeatures
    from gearml.features.training_envelope import TrainingEnvelope
    from gearml.learning import make_model
    from gearml.learning.apply import assess_recordings

    signals, meta = example_signals(fs_hz=FS, seed=1)
    channels = tuple(signals)
    X = np.concatenate([signals[c] for c in channels], axis=1)
    fe = FeatureExtractor(fs_hz=FS, n_channels=2, channel_names=list(channels))
    pipe = Pipeline(
        [
            ("features", ConditionAwareFeatures(fe, condition_inputs=("load_percent",))),
            ("model", make_model("lda")),
        ]
    )
    with config_context(enable_metadata_routing=True):
        pipe.fit(X, meta["damage_level"].to_numpy(), conditions=meta)
    envelope = TrainingEnvelope.fit(X, FS, channels, conditions=meta)
    names = ["healthy", "damage1", "damage2"]
    model = AssessmentModel(pipe, FS, channels, 1024, [0, 1, 2], names, ("load_percent",), envelope=envelope)
    with pytest.raises(OutOfRangeError) as refused:
        assess_recordings([recordings[0]], model, fs_hz=FS, conditions={"load_percent": 1e9})
    assert "level0.csv record 0;" in str(refused.value)
    assert "load_percent = 1e+09 where the training data allow [0, 125]" in str(refused.value)
    assert "an operating condition far outside the training data's (a unit mix-up in the option" in str(
        refused.value
    )
    with pytest.raises(OutOfRangeError, match="load_percent = 350 where the training data allow"):
        assess_recordings([recordings[0]], model, fs_hz=FS, conditions={"load_percent": 350.0})
    assert len(assess_recordings([recordings[0]], model, fs_hz=FS, conditions={"load_percent": 110.0}).table)


def test_baseline_recordings_get_the_same_checks(condition_models, recordings, tmp_path, capsys):
    """A dead channel in a --baseline recording (its healthy reference) is named as such."""
    frame = pd.read_csv(recordings[0])
    frame["acc_y"] = 0.0
    frame.to_csv(tmp_path / "dead.csv", index=False)
    rc, out, err = _run(
        capsys, recordings[2], "--model", condition_models["baseline"], "--load-percent", 50,
        "--baseline", tmp_path / "dead.csv",
    )  # fmt: skip
    assert rc == 1 and out == ""
    assert f"--baseline {tmp_path / 'dead.csv'} record 0; " in err and "channel 'acc_y' is all zero" in err


def model_dir_of(condition_models):
    return condition_models["load_input"]


def test_spectraquest_held_out_recording(spectraquest_dir, tmp_path, capsys, monkeypatch):
    """KFDA trained on nine SpectraQuest recordings (leave-one-load-out >= 0.98 there) predicts most
    records of the held-out broken recording at 40 % load as broken."""
    from gearml.learning.schema import config_from_dict
    from gearml.train import train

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
    rc, out, err = _run(
        capsys, spectraquest_dir / held_out, "--model-name", "sq-holdout", "--json", fs_hz=5120.0
    )  # the rate the import assumed: the files state none
    assert rc == 0, err
    labels = [i["label"] for i in _lines(out)]
    assert len(labels) >= 15 and np.mean(np.array(labels) == "broken") >= 0.8


def test_a_file_with_many_long_column_names_is_named_not_dumped():
    from gearml.errors import InputError
    from gearml.learning.apply import map_channels

    signals = {"secret-" + "x" * 500 + str(i): np.zeros(4) for i in range(200)}
    with pytest.raises(InputError) as refused:
        map_channels(signals, ["acc_x", "acc_y"], "f.csv")
    assert "f.csv: the recording has channels ['secret-" in str(refused.value)
    assert len(str(refused.value)) < 600  # 200 names of 500 characters: at most 4 shown, each cut


def test_a_dead_tachometer_is_named_by_file_and_record(tmp_path):
    """A tachometer that stopped pulsing in one record of the second file: the error names that file and
    record (not its row among every file's records), and no prediction is made."""
    from pathlib import Path

    from sklearn.pipeline import Pipeline

    from gearml.errors import UndefinedRecordsError
    from gearml.features import FeatureExtractor
    from gearml.learning import make_model
    from gearml.learning.apply import assess_recordings

    fs, n = 10000.0, 5000  # 0.5 s records; the PHM gearbox: 10 pulses per input revolution
    gearbox = str(Path(__file__).resolve().parents[1] / "experiments" / "gearboxes" / "phm09_spur.toml")
    t = np.arange(n) / fs
    rng = np.random.default_rng(0)

    def record(speed_hz, damaged):
        mesh = np.sin(2 * np.pi * 32 * speed_hz * t) * (1 + 0.8 * damaged * np.sin(2 * np.pi * speed_hz * t))
        tach = np.where((t * speed_hz * 10) % 1.0 < 0.3, 5.0, 0.0)
        return np.concatenate([mesh + 0.1 * rng.standard_normal(n), tach])

    X = np.array([record(s, d) for d in (0, 1) for s in (30.0, 35.0, 40.0, 45.0)])
    y = np.repeat([0, 1], 4)
    fe = FeatureExtractor(
        fs_hz=fs, n_channels=2, channel_names=["acc", "tach"], features=["order_bands"],
        tachometer_channel="tach", gearbox=gearbox,
    )  # fmt: skip
    pipe = Pipeline([("features", fe), ("model", make_model("lda"))]).fit(X, y)
    names = ["healthy", "damaged"]
    model = AssessmentModel(pipe, fs, ("acc", "tach"), n, [0, 1], names, tachometer_channel="tach")
    files = []
    for k, speed in enumerate((32.0, 38.0)):
        recording = np.array([record(speed, k) for _ in range(3)])
        if k == 1:
            recording[1, n:] = 5.0  # record 1 of the second file: the tachometer stuck high
        path = tmp_path / f"run{k}.csv"
        columns = {"acc": recording[:, :n].ravel(), "tach": recording[:, n:].ravel()}
        pd.DataFrame(columns).to_csv(path, index=False)
        files.append(path)
    assert len(assess_recordings(files[:1], model, fs_hz=fs).table) == 3
    with pytest.raises(UndefinedRecordsError, match=r"run1.csv record 1: tachometer channel 'tach': .*flat"):
        assess_recordings(files, model, fs_hz=fs)
