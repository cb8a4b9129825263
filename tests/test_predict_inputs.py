"""``gearml predict``'s readers and options against careless or hostile input: integer samples need
``--sample-scale``, one memory budget per run (``--max-memory-gb``; ``--overlap 0.9999999`` refused
before a record is cut), a recording given directly that links out of its folder, empty options."""

from __future__ import annotations

import json
import os
import time

import numpy as np
import pandas as pd
import pytest
import scipy.io.wavfile

from gearml import predict
from gearml.datasets.examples import example_signals
from gearml.learning.assessment import AssessmentModel
from gearml.tracking.export import save_model

FS = 1024.0


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    from sklearn.pipeline import Pipeline

    from gearml.features import FeatureExtractor
    from gearml.features.training_envelope import TrainingEnvelope
    from gearml.learning import make_model

    signals, meta = example_signals(fs_hz=FS, seed=1)
    channels = tuple(signals)
    X = np.concatenate([signals[c] for c in channels], axis=1)
    fe = FeatureExtractor(fs_hz=FS, n_channels=2, channel_names=list(channels))
    pipe = Pipeline([("features", fe), ("model", make_model("lda"))]).fit(X, meta["damage_level"].to_numpy())
    envelope = TrainingEnvelope.fit(X, FS, channels)
    model = AssessmentModel(
        pipe, FS, channels, 1024, [0, 1, 2], ["healthy", "damage1", "damage2"], envelope=envelope
    )
    return save_model(model, tmp_path_factory.mktemp("model") / "model")


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A 4 s two-channel recording of damage level 2 (CSV, no time column) and its samples."""
    signals, meta = example_signals(fs_hz=FS, seed=7, records_per_recording=4)
    rows = np.flatnonzero(((meta["damage_level"] == 2) & (meta["load_percent"] == 50.0)).to_numpy())[:4]
    frame = pd.DataFrame({c: signals[c][rows].ravel() for c in signals})
    path = tmp_path_factory.mktemp("recordings") / "level2.csv"
    frame.to_csv(path, index=False)
    return path, frame


def _run(capsys, *argv):
    rc = predict.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def _labels(out):
    return [json.loads(line)["label"] for line in out.splitlines()]


def test_integer_wav_needs_a_sample_scale_and_is_read_as_counts_times_it(
    model_dir, recording, tmp_path, capsys
):
    path, frame = recording
    scale = 2.0**-12  # the CSV's values, in counts of 1/4096
    counts = np.round(frame.to_numpy() / scale).astype(np.int16)
    wav = tmp_path / "level2.wav"
    scipy.io.wavfile.write(wav, int(FS), counts)
    mapping = ["--channel-map", "acc_x=0,acc_y=1", "--model", model_dir, "--json"]
    rc, out, err = _run(capsys, wav, *mapping)
    assert rc == 1 and out == "" and "holds integer samples (int16" in err and "--sample-scale" in err
    rc, out, err = _run(capsys, wav, *mapping, "--sample-scale", "1/4096")
    assert rc == 0, err
    _, reference, _ = _run(capsys, path, "--fs-hz", FS, "--model", model_dir, "--json")
    assert _labels(out) == _labels(reference)  # counts x scale: the physical values, not full scale
    rc, _, err = _run(capsys, wav, *mapping, "--sample-scale", "-1")
    assert rc == 1 and "sample_scale must be a positive finite number" in err
    rc, _, err = _run(capsys, path, "--fs-hz", FS, "--model", model_dir, "--sample-scale", "2")
    assert rc == 1 and "sample scale" in err.lower() or "sample_scale" in err  # float samples take none


def test_one_memory_budget_per_run_refuses_an_overlap_before_cutting(model_dir, tmp_path, capsys):
    """20 s at 1024 Hz with --overlap 0.9999999: 19457 records of 1024 samples x 2 channels (and their copy)
    refused under a 0.25 GiB budget from the count, before a record is cut; three files each within the
    budget are refused together."""
    rng = np.random.default_rng(0)
    long = tmp_path / "long.csv"
    pd.DataFrame(rng.standard_normal((20 * 1024, 2)), columns=["acc_x", "acc_y"]).to_csv(long, index=False)
    start = time.perf_counter()
    rc, out, err = _run(
        capsys, long, "--fs-hz", FS, "--model", model_dir, "--overlap", "0.9999999", "--max-memory-gb", "0.25"
    )
    assert rc == 1 and out == "" and time.perf_counter() - start < 20
    assert "long.csv: 19457 records of 1024 samples × 2 channel(s) (overlap 0.9999999)" in err
    assert "more than the run's memory budget of 256 MiB" in err and "--max-memory-gb" in err
    rc, _, err = _run(capsys, long, "--fs-hz", FS, "--model", model_dir, "--max-memory-gb", "0")
    assert rc == 1 and "--max-memory-gb must be a positive number of GiB, got 0.0" in err
    copies = []
    for i in range(3):  # each file's text takes 3.83 MiB while parsed, its records 0.63 MiB until assessed
        copies.append(tmp_path / f"copy{i}.csv")
        copies[-1].write_bytes(long.read_bytes())
    rc, _, err = _run(
        capsys, *copies, "--fs-hz", FS, "--model", model_dir, "--max-memory-gb", str(4.4 / 1024)
    )
    assert rc == 1 and "copy0.csv" not in err and "on top of the" in err and "this run holds" in err


def test_a_recording_given_directly_that_links_out_of_its_folder_is_refused_unread(
    model_dir, tmp_path, capsys
):
    secret = tmp_path / "private" / "secret.csv"
    secret.parent.mkdir()
    secret.write_text("daemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n")
    recs = tmp_path / "recs"
    recs.mkdir()
    (recs / "h_1.csv").symlink_to(secret)
    rc, out, err = _run(capsys, recs / "h_1.csv", "--fs-hz", FS, "--model", model_dir)
    assert rc == 1 and out == "" and f"resolves to {secret}, outside {recs}" in err
    assert "daemon" not in err  # nothing of the target is read or echoed


def test_empty_options_are_refused_not_replaced_by_a_default(recording, capsys):
    path, _ = recording
    for option in ("--model", "--model-name"):
        for value in ("", " "):
            rc, out, err = _run(capsys, path, "--fs-hz", FS, option, value)
            assert rc == 1 and out == "" and len(err.strip().splitlines()) == 1, err
            assert f"{option} is empty" in err
    rc, _, err = _run(capsys, path, "--fs-hz", FS, "--tracking-uri", "")
    assert rc == 1 and "--tracking-uri is empty" in err


def test_a_gearbox_for_a_model_that_reads_no_load_is_refused(model_dir, recording, tmp_path, capsys):
    """The paper indicators read no condition: a machine file, which only converts a load's unit, would
    change nothing and is refused rather than ignored."""
    path, _ = recording
    rc, out, err = _run(
        capsys, path, "--fs-hz", FS, "--model", model_dir, "--gearbox", "experiments/machines/paper.toml"
    )
    assert rc == 1 and out == "" and len(err.strip().splitlines()) == 1, err
    assert "the model reads no load, so it would change nothing; leave --gearbox out" in err
    rc, _, err = _run(capsys, path, "--fs-hz", FS, "--model", model_dir, "--gearbox", "/no/such.toml")
    assert rc == 1 and "/no/such.toml" in err and "Traceback" not in err
    pipe = tmp_path / "machine.toml"
    os.mkfifo(pipe)  # reading it would wait for a writer
    rc, _, err = _run(capsys, path, "--fs-hz", FS, "--model", model_dir, "--gearbox", pipe)
    assert rc == 1 and "machine.toml: not a file (a machine file is a TOML file)" in err


def test_a_rate_that_is_no_rate_a_device_or_a_binary_file_is_refused_for_what_it_is(
    model_dir, recording, tmp_path, capsys
):
    """--fs-hz 0, -1024, nan or inf is not "another rate to resample to"; /dev/null exists but is no
    file; a binary file named .csv is not a table with a nameless column."""
    path, _ = recording
    for rate in ("0", "-1024", "nan", "inf"):
        rc, out, err = _run(capsys, path, "--fs-hz", rate, "--model", model_dir)
        assert rc == 1 and out == "" and "fs_hz must be a positive finite sampling rate in Hz" in err, err
        assert "resample" not in err
    rc, _, err = _run(capsys, "/dev/null", "--fs-hz", FS, "--model", model_dir)
    assert rc == 1 and "/dev/null: not a regular file (a folder, a pipe or a device)" in err
    binary = tmp_path / "garbage.csv"
    binary.write_bytes(bytes(range(256)) * 20)
    rc, _, err = _run(capsys, binary, "--fs-hz", FS, "--model", model_dir)
    assert rc == 1 and "garbage.csv: not UTF-8 text (a NUL byte at byte 0: binary or UTF-16)" in err


def test_recording_paths_are_taken_as_named(model_dir, recording, tmp_path, capsys, monkeypatch):
    """'' is not the current folder (it read every recording there); a file named with [ ] is that file,
    not a glob matching nothing; a folder holding only subfolders says they are not searched."""
    path, _ = recording
    monkeypatch.chdir(path.parent)
    rc, out, err = _run(capsys, "", "--fs-hz", FS, "--model", model_dir)
    assert rc == 1 and out == "" and "a recording path is empty ('')" in err
    bracket = tmp_path / "run[a]"
    bracket.mkdir()
    (bracket / "r[1].csv").write_bytes(path.read_bytes())
    rc, out, err = _run(capsys, bracket / "r[1].csv", "--fs-hz", FS, "--model", model_dir, "--json")
    assert rc == 0 and len(out.splitlines()) == 4, err
    nest = tmp_path / "nest"
    (nest / "a").mkdir(parents=True)
    (nest / "a" / "r.csv").write_bytes(path.read_bytes())
    rc, _, err = _run(capsys, nest, "--fs-hz", FS, "--model", model_dir)
    assert rc == 1 and "nest: no recordings found" in err and "its subfolders are not searched" in err


def test_a_clipped_channel_or_one_signal_on_two_channels_is_refused_unless_allowed_then_marked(
    model_dir, recording, tmp_path, capsys
):
    """A damage-2 recording clipped at ±0.2 was called healthy with p = 1.000, and acc_y a copy of acc_x
    damage1 with p = 1.000: both refused naming what was seen; --allow-out-of-range assesses and marks.
    The real recordings here (PHM 2009, SpectraQuest) hold their extreme value on at most 0.02 % of a
    record's samples, against the 1 % that counts as clipped."""
    from gearml.learning.condition_checks import CLIP_FRACTION, faulty_channels

    path, frame = recording
    clipped, copied = tmp_path / "clipped.csv", tmp_path / "copied.csv"
    frame.clip(-0.2, 0.2).to_csv(clipped, index=False)
    frame.assign(acc_y=2.0 * frame["acc_x"]).to_csv(copied, index=False)  # a copy at another gain
    rc, out, err = _run(capsys, clipped, "--fs-hz", FS, "--model", model_dir)
    assert rc == 1 and out == "" and "clipped.csv record 0" in err and "channel 'acc_x' is clipped: " in err
    assert "of its samples sit at its extreme value" in err and "--allow-out-of-range" in err
    rc, out, err = _run(capsys, copied, "--fs-hz", FS, "--model", model_dir)
    assert rc == 1 and "channels 'acc_x' and 'acc_y' carry the same signal (|r| = 1.000000)" in err
    rc, out, _ = _run(capsys, clipped, "--fs-hz", FS, "--model", model_dir, "--json", "--allow-out-of-range")
    assert rc == 0 and [json.loads(line)["in_training_range"] for line in out.splitlines()] == [False] * 4
    rc, out, err = _run(capsys, path, "--fs-hz", FS, "--model", model_dir, "--json")
    assert rc == 0 and _labels(out) == ["damage2"] * 4, err  # the unclipped recording
    n = 1024  # the threshold: more than 1 % of the samples (and more than 3) at one extreme
    x = np.sin(np.linspace(0.0, 40.0, n))[None, None, :].repeat(2, axis=1) * [[[1.0], [0.5]]]
    x[0, 1] += np.random.default_rng(0).standard_normal(n)  # not one signal
    held = int(CLIP_FRACTION * n)
    x[0, 0, :held] = 1.5  # above the sine's peak: held exactly `held` times
    assert faulty_channels(x, ["a", "b"], ["a", "b"]).empty
    x[0, 0, : held + 1] = 1.5
    assert faulty_channels(x, ["a", "b"], ["a", "b"])["what"].tolist() == ["a"]
