"""What a prediction is told, checked against the signal (gearml.learning.condition_checks): the speed
from the mesh-order lines, the channel names from each channel's level and spectral shape, the load from
the levels at the stated load, the load's unit, a condition beyond the training range.

The model: order bands per load² (it reads the speed and the load) on a small simulated sweep of the
paper's gear set (crack 0 and 50 %, 0, 200 and 600 N·m, 700 rpm); the recordings are new simulations of
the same machine (another seed), written as CSV files with a time column.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gearml import predict
from gearml.datasets.config import config_from_dict
from gearml.datasets.generation import run_generation
from gearml.errors import InputError, MissingConditionError, OutOfRangeError
from gearml.features.training_envelope import SignalSignature, TrainingEnvelope
from gearml.learning.apply import assess_recordings
from gearml.learning.assessment import AssessmentModel
from gearml.learning.condition_checks import outside, resolve_conditions

CHANNELS = ("sun2_accel", "housing_accel", "sun2_torsional_accel")
PAPER_MACHINE = "experiments/machines/paper.toml"


def _sweep(root, name, seed, loads, repeats, speeds=(700.0,)):
    config = config_from_dict(
        {
            "name": name,
            "seed": seed,
            "grid": {
                "crack_levels": [0.0, 0.5],
                "loads_nm": list(loads),
                "speeds_rpm": list(speeds),
                "snr_db": [20],
                "repeats": repeats,
            },
            "recording": {"duration_s": 2.0, "record_duration_s": 1.0, "channels": list(CHANNELS)},
        }
    )
    return run_generation(config, datasets_dir=root, workers=1, progress=False).dataset


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """(model, its folder, the training dataset, the test dataset, a folder of test CSV files)."""
    from sklearn import config_context
    from sklearn.pipeline import Pipeline

    from gearml.features import FeatureExtractor
    from gearml.features.conditioned import ConditionAwareFeatures
    from gearml.learning import make_model
    from gearml.tracking.export import save_model

    root = tmp_path_factory.mktemp("conditions")
    train = _sweep(root, "train", 11, (0, 200, 600), 3)
    test = _sweep(root, "test", 99, (200, 600), 1)
    X, meta = train.records(list(CHANNELS)), train.metadata.reset_index(drop=True)
    extractor = FeatureExtractor(
        fs_hz=train.fs_hz, n_channels=3, channel_names=list(CHANNELS), features="order_bands"
    )
    pipe = Pipeline(
        [
            ("features", ConditionAwareFeatures(extractor, representation="per_torque2")),
            ("model", make_model("lda")),
        ]
    )
    with config_context(enable_metadata_routing=True):
        pipe.fit(X, meta["damage_level"].to_numpy(), conditions=meta)
    envelope = TrainingEnvelope.fit(X, train.fs_hz, CHANNELS, conditions=meta)
    levels = meta.drop_duplicates("damage_level").sort_values("damage_level")
    model = AssessmentModel(
        pipe,
        train.fs_hz,
        CHANNELS,
        5120,
        levels["damage_level"].tolist(),
        levels["label"].tolist(),
        envelope=envelope,
    )
    folder = save_model(model, root / "model")
    files = root / "recordings"
    files.mkdir()
    tm = test.metadata.reset_index(drop=True)
    for load in (200, 600):
        rows = np.flatnonzero(((tm["load_nm"] == load) & (tm["crack_level"] == 0.5)).to_numpy())[:2]
        frame = pd.DataFrame({c: test.signals(c)[rows].ravel() for c in CHANNELS})
        frame.insert(0, "time_s", np.arange(len(frame)) / test.fs_hz)
        frame.to_csv(files / f"crack50_{load}nm.csv", index=False)
        swapped = frame.rename(columns={"sun2_accel": "housing_accel", "housing_accel": "sun2_accel"})
        swapped.to_csv(files / f"crack50_{load}nm_swapped.csv", index=False)
    return model, folder, train, test, files


def _predict(capsys, *argv):
    rc = predict.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def test_the_signature_keeps_the_lines_shapes_and_levels_and_round_trips(trained):
    model, _, train, test, _ = trained
    signature = model.envelope.signature
    assert signature.channels == CHANNELS and signature.speeds_rpm == (700.0, 700.0)
    assert set(signature.levels_by_condition) == {"load_nm"}
    assert signature.levels_by_condition["load_nm"]["values"] == [0.0, 200.0, 600.0]
    assert TrainingEnvelope.from_dict(json.loads(json.dumps(model.envelope.to_dict()))) == model.envelope
    data = signature.to_dict()
    with pytest.raises(InputError, match="not a signal signature"):
        SignalSignature.from_dict({**data, "shape_mean": data["shape_mean"][:1]})
    old = {k: v for k, v in model.envelope.to_dict().items() if k not in ("signature", "condition_factor")}
    legacy = TrainingEnvelope.from_dict(old)  # a model saved before signatures: ranges checked, no more
    assert legacy.signature is None and legacy.condition_factor == legacy.factor


def test_the_lines_say_the_speed_of_records_the_model_never_saw(tmp_path, trained):
    """Recordings at 350, 500 and 900 rpm (the model was trained at 700 only): the speed at which their
    lines match the training lines best is within 3 % of the true one."""
    from gearml.features.training_envelope import measure_spectra

    model, *_ = trained
    sweep = _sweep(tmp_path, "speeds", 5, (600,), 1, speeds=(350.0, 500.0, 900.0))
    signature = model.envelope.signature
    measures = measure_spectra(
        sweep.records(list(CHANNELS)), sweep.fs_hz, CHANNELS, CHANNELS, np.asarray(signature.band_edges_hz)
    )
    best, score = signature.speed_match(measures.lines, signature.speeds_rpm).best()
    true = sweep.metadata["speed_rpm"].to_numpy()
    assert np.all(np.abs(best / true - 1) < 0.03) and np.all(score > 0.3)


def test_a_stated_speed_the_mesh_lines_contradict_is_refused(trained, capsys):
    _, folder, _, _, files = trained
    rec = files / "crack50_600nm.csv"
    rc, out, err = _predict(capsys, rec, "--model", folder, "--speed-rpm", 350, "--load-nm", 600)
    assert rc == 1 and out == ""
    assert "the mesh-order lines say 70" in err and "speed_rpm (--speed-rpm) says 350" in err
    assert "or assess anyway with --allow-out-of-range" in err and len(err.strip().splitlines()) == 1
    rc, out, _ = _predict(capsys, rec, "--model", folder, "--speed-rpm", 700, "--load-nm", 600, "--json")
    assert rc == 0 and [json.loads(line)["label"] for line in out.splitlines()] == ["crack_50", "crack_50"]
    rc, out, _ = _predict(
        capsys, rec, "--model", folder, "--speed-rpm", 350, "--load-nm", 600, "--json", "--allow-out-of-range"
    )
    assert rc == 0 and all(json.loads(line)["in_training_range"] is False for line in out.splitlines())


def test_swapped_channel_names_in_the_header_are_refused(trained, capsys):
    _, folder, _, _, files = trained
    rc, _, err = _predict(
        capsys, files / "crack50_600nm_swapped.csv", "--model", folder, "--speed-rpm", 700, "--load-nm", 600
    )
    assert rc == 1 and "channels sun2_accel, housing_accel look swapped" in err
    assert (
        "the recording's sun2_accel looks like the training housing_accel" in err and "--channel-map" in err
    )
    rc, _, err = _predict(
        capsys, files / "crack50_600nm_swapped.csv", "--model", folder, "--speed-rpm", 700, "--load-nm", 600,
        "--channel-map", "sun2_accel=housing_accel,housing_accel=sun2_accel,"
        "sun2_torsional_accel=sun2_torsional_accel",
    )  # fmt: skip
    assert rc == 0, err  # mapped back by name: assessed


def test_a_stated_load_the_levels_contradict_is_refused(trained, capsys):
    _, folder, _, _, files = trained
    rc, _, err = _predict(
        capsys, files / "crack50_600nm.csv", "--model", folder, "--speed-rpm", 700, "--load-nm", 0
    )
    assert rc == 1 and "the vibration levels fit load_nm 600" in err and "load_nm (--load-nm) says 0" in err
    assert "where the training records at load_nm 0 allow" in err
    for load in (200, 400):  # the truth, and a load between two training loads: either's range
        rc, _, err = _predict(
            capsys, files / "crack50_200nm.csv", "--model", folder, "--speed-rpm", 700, "--load-nm", load
        )
        assert rc == 0, err


def test_a_load_beyond_the_trained_range_is_refused_unless_allowed_then_marked(trained, capsys):
    _, folder, _, _, files = trained
    rec = files / "crack50_600nm.csv"
    rc, _, err = _predict(capsys, rec, "--model", folder, "--speed-rpm", 700, "--load-nm", 3500)
    assert rc == 1 and "load_nm = 3500 where the training data allow [0, 750]" in err
    rc, out, _ = _predict(
        capsys,
        rec,
        "--model",
        folder,
        "--speed-rpm",
        700,
        "--load-nm",
        3500,
        "--json",
        "--allow-out-of-range",
    )
    assert rc == 0 and [json.loads(line)["in_training_range"] for line in out.splitlines()] == [False, False]


def test_a_load_in_another_unit_is_converted_with_a_rated_torque_or_refused(trained, capsys):
    model, folder, _, _, files = trained
    rec = files / "crack50_600nm.csv"
    rc, _, err = _predict(capsys, rec, "--model", folder, "--speed-rpm", 700, "--load-percent", 60)
    assert (
        rc == 1
        and "load_percent (--load-percent) = 60 %: the model was trained with the load as load_nm 0-600 N·m"
        in err
    )
    assert "give the load as load_nm (--load-nm), in N·m" in err
    assert "--load-nm 60" not in err  # never the number in the other unit
    rc, out, err = _predict(
        capsys,
        rec,
        "--model",
        folder,
        "--speed-rpm",
        700,
        "--load-percent",
        60,
        "--gearbox",
        PAPER_MACHINE,
        "--json",
    )  # 60 % of the rated 1000 N·m: 600 N·m
    assert rc == 0 and "--load-percent 60 % taken as load_nm = 600 N·m (rated torque 1000 N·m)" in err
    assert [json.loads(line)["label"] for line in out.splitlines()] == ["crack_50", "crack_50"]
    converted, note = resolve_conditions(model, {"speed_rpm": 700.0, "load_percent": 25.0}, 800.0)
    assert converted == {"speed_rpm": 700.0, "load_nm": 200.0} and "rated torque 800" in note
    with pytest.raises(
        MissingConditionError, match=r"needs the load as load_nm \(it was trained on load_nm 0-600"
    ):
        resolve_conditions(model, {"speed_rpm": 700.0})
    rc, _, err = _predict(capsys, rec, "--model", folder, "--speed-rpm", 700)
    assert rc == 1 and "(on the command line: --load-nm)" in err and "--load-percent" not in err
    rc, out, err = _predict(
        capsys, rec, "--model", folder, "--speed-rpm", 700, "--load-nm", 600, "--gearbox", PAPER_MACHINE
    )  # the load already in N·m: the file would change nothing
    assert rc == 1 and out == "" and len(err.strip().splitlines()) == 1, err
    assert "the load is given in the model's unit (--load-nm), so it would change nothing" in err
    assert "leave --gearbox out" in err


def test_truthful_records_pass_and_the_library_names_the_records(trained):
    model, _, _, test, files = trained
    X, meta = test.records(list(CHANNELS)), test.metadata.reset_index(drop=True)
    assert outside(model.envelope, X, meta[["speed_rpm", "load_nm", "recording_id"]]).empty
    found = outside(model.envelope, X, meta[["speed_rpm", "load_nm"]].assign(speed_rpm=1400.0))
    assert len(found) == len(X) and set(found["what"]) == {"speed_rpm"}
    with pytest.raises(OutOfRangeError, match=r"crack50_200nm.csv record 0; .* the mesh-order lines say"):
        assess_recordings(
            [files / "crack50_200nm.csv"], model, conditions={"speed_rpm": 1400.0, "load_nm": 200.0}
        )


def test_a_model_not_told_the_speed_refuses_lines_far_from_its_training_speeds(trained, tmp_path):
    """The paper indicators do not read the speed; a recording at 350 rpm for a model trained at 700 rpm
    is refused from its lines (700 rpm ones pass)."""
    model, _, train, _, _ = trained
    sweep = _sweep(tmp_path, "slow", 5, (600,), 1, speeds=(350.0, 700.0))
    X, meta = sweep.records(list(CHANNELS)), sweep.metadata.reset_index(drop=True)
    found = outside(model.envelope, X, meta[["recording_id"]])
    slow = np.flatnonzero((meta["speed_rpm"] == 350.0).to_numpy())
    assert found["record"].tolist() == slow.tolist()
    assert (
        found["reason"].str.contains(r"the mesh-order lines say 3[45]\d rpm .* trained at 700-700 rpm").all()
    )


def test_white_noise_at_the_training_level_is_refused_as_no_vibration_of_the_machine(trained, capsys):
    """Every channel of a recording replaced by white noise of its own RMS: its lines match the training
    lines at no speed, so it is refused (it was assessed with p = 1.000); the recording itself passes."""
    _, folder, _, _, files = trained
    frame = pd.read_csv(files / "crack50_600nm.csv")
    rng = np.random.default_rng(3)
    for c in CHANNELS:
        frame[c] = rng.standard_normal(len(frame)) * frame[c].std()
    noise = files.parent / "noise_600nm.csv"
    frame.to_csv(noise, index=False)
    rc, out, err = _predict(capsys, noise, "--model", folder, "--speed-rpm", 700, "--load-nm", 600)
    assert rc == 1 and out == "" and len(err.strip().splitlines()) == 1, err
    assert "shows none of the machine's spectral lines" in err and "--allow-out-of-range" in err
    rc, out, err = _predict(capsys, files / "crack50_600nm.csv", "--model", folder, "--speed-rpm", 700,
                            "--load-nm", 600)  # fmt: skip
    assert rc == 0, err
    model, *_ = trained
    signature = model.envelope.signature
    assert 0.3 < signature.line_match < 1.0  # the training records' own lines: what noise is judged against
