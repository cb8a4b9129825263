"""``gearml predict --baseline`` with a damage-index model, end to end: per record the classifier's state, the
index, its healthy band and the components outside their bands; a folder of recordings as a trend in the
order asked (name, file time, a manifest column); ``--report DIR`` (figures and a page, never half
written); a condition without a baseline refused or, when asked, assessed and marked; a model without an
index refuses ``--report``. The model: shrinkage LDA on the component signatures' z direction, trained on
synthetic spur-train recordings (tests/factories.py)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import sklearn
from factories import gear_train_conditions, gear_train_records

from gearml import predict
from gearml.features import FeatureExtractor
from gearml.features.conditioned import ConditionAwareFeatures, ReferenceRecords
from gearml.learning import make_model
from gearml.learning.assessment import AssessmentModel
from gearml.learning.damage_index import MIN_REFERENCES, shipped_thresholds
from gearml.learning.schema import REPO_ROOT
from gearml.physics.gearbox import load_gearbox
from gearml.tracking.export import save_model

FS = 8192.0
SPUR = str(REPO_ROOT / "experiments/gearboxes/phm09_spur.toml")
NAMES = ["healthy", "pinion", "wheel"]
FAULTS = (None, "input_32t", "output_80t")


@pytest.fixture(scope="module")
def index_model(tmp_path_factory):
    gearbox = load_gearbox(SPUR)
    blocks, conditions, y = [], [], []
    for level, fault in enumerate(FAULTS):
        n = 16 if fault is None else 8
        blocks.append(gear_train_records(gearbox, n, seed=10 + level, fault=fault))
        conditions.append(gear_train_conditions(n, 30.0, "high", f"train{level}"))
        y += [level] * n
    X = np.vstack(blocks)
    import pandas as pd

    cond = pd.concat(conditions, ignore_index=True)
    y = np.asarray(y)
    ref = np.zeros(len(y), bool)
    ref[:8] = True
    extractor = FeatureExtractor(
        fs_hz=FS,
        n_channels=2,
        channel_names=["vib", "tach"],
        tachometer_channel="tach",
        features="component_signatures",
        gearbox=SPUR,
    )
    pipeline = make_model(
        "slda", features=ConditionAwareFeatures(extractor, baseline="change", representation="z_direction")
    )
    with sklearn.config_context(enable_metadata_routing=True):
        pipeline.fit(
            X[~ref],
            y[~ref],
            conditions=cond[~ref].reset_index(drop=True),
            reference=ReferenceRecords(X[ref], cond[ref].reset_index(drop=True)),
        )
    model = AssessmentModel(
        pipeline,
        FS,
        ("vib", "tach"),
        X.shape[1] // 2,
        [0, 1, 2],
        NAMES,
        baseline="change",
        tachometer_channel="tach",
    )
    return save_model(model, tmp_path_factory.mktemp("index_model") / "model")


def _recording(path, fault=None, seed=0, speed_hz=30.0, n=3):
    X = gear_train_records(load_gearbox(SPUR), n, seed=seed, fault=fault, speed_hz=speed_hz)
    half = X.shape[1] // 2
    np.savez(path, vib=X[:, :half].ravel(), tach=X[:, half:].ravel(), fs_hz=FS)
    return path


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    folder = tmp_path_factory.mktemp("index_recordings")
    baseline = _recording(folder / "baseline.npz", seed=30, n=6)
    trend = folder / "trend"
    trend.mkdir()
    _recording(trend / "week_10.npz", fault="output_80t", seed=33)
    _recording(trend / "week_2.npz", fault=None, seed=31)
    _recording(trend / "week_3.npz", fault="output_80t", seed=32)
    os.utime(trend / "week_10.npz", (1_000_000, 1_000_000))  # the oldest file: first by file time
    return baseline, trend


def _run(capsys, *argv):
    rc = predict.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def test_each_record_gets_its_state_index_band_and_moved_components(index_model, recordings, capsys):
    baseline, trend = recordings
    rc, out, err = _run(capsys, trend / "week_3.npz", trend / "week_2.npz", "--model", index_model,
                        "--baseline", baseline, "--load-class", "high", "--json")  # fmt: skip
    assert rc == 0, err
    lines = [json.loads(line) for line in out.splitlines()]
    band = shipped_thresholds().healthy_band
    faulty = [r for r in lines if r["file"].endswith("week_3.npz")]
    healthy = [r for r in lines if r["file"].endswith("week_2.npz")]
    assert all(r["label"] == "wheel" and r["index_state"] == "damaged" for r in faulty)
    assert all(r["damage_index"] > band and r["healthy_band"] == band for r in faulty)
    assert all(r["damaged_component"] == "output_80t" for r in faulty)
    assert all(r["moved_components"].split(" (")[0] in ("output_80t", "machine") for r in faulty)
    assert all(r["label"] == "healthy" and r["index_state"] == "healthy" for r in healthy)
    assert all(r["damaged_component"] == "" and r["baseline"] == "same" for r in healthy)


def test_a_folder_is_a_trend_in_the_order_asked(index_model, recordings, capsys, tmp_path):
    baseline, trend = recordings
    common = ["--model", index_model, "--baseline", baseline, "--load-class", "high"]
    rc, out, err = _run(capsys, trend, *common)
    assert rc == 0, err
    table = out[out.index("damage index D against") :]
    order = [line.split()[0].rsplit("/", 1)[-1] for line in table.splitlines()[2:5]]
    assert order == ["week_2.npz", "week_3.npz", "week_10.npz"]  # names with numbers: as numbers
    assert "healthy band D <= " in table
    rc, out, _ = _run(capsys, trend, *common, "--order-by", "mtime")
    first = out[out.index("damage index D against") :].splitlines()[2]
    assert rc == 0 and first.split()[0].endswith("week_10.npz")
    manifest = tmp_path / "manifest.csv"
    manifest.write_text("file,day\nweek_2.npz,20\nweek_3.npz,5\nweek_10.npz,11\n")
    rc, out, _ = _run(capsys, trend, *common, "--order-by", "day", "--manifest", manifest)
    rows = out[out.index("damage index D against") :].splitlines()[2:5]
    assert rc == 0 and [r.split()[0].rsplit("/", 1)[-1] for r in rows] == [
        "week_3.npz",
        "week_10.npz",
        "week_2.npz",
    ]
    rc, _, err = _run(capsys, trend, *common, "--order-by", "hour", "--manifest", manifest)
    assert rc == 1 and "needs the columns 'file' and 'hour'" in err


def test_the_report_holds_the_figures_and_a_page(index_model, recordings, capsys, tmp_path):
    baseline, trend = recordings
    report = tmp_path / "report"
    rc, out, err = _run(capsys, trend, "--model", index_model, "--baseline", baseline, "--load-class", "high",
                        "--report", report)  # fmt: skip
    assert rc == 0, err
    assert f"report: {report / 'report.html'}" in out
    names = {p.name for p in report.iterdir()}
    assert names == {"index.png", "trend.png", "components.png", "spectrum.png", "report.html", "report.md"}
    page = (report / "report.html").read_text()
    assert "<table>" in page and "week_10.npz" in page and "output_80t" in page
    assert all(f"src='{n}'" in page for n in ("index.png", "trend.png", "components.png", "spectrum.png"))
    assert (
        "Outside the band: week_3.npz (output_80t), week_10.npz (output_80t)"
        in (report / "report.md").read_text()
    )
    for png in report.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (tmp_path / "file").write_text("x")
    rc, _, err = _run(capsys, trend, "--model", index_model, "--baseline", baseline, "--load-class", "high",
                      "--report", tmp_path / "file")  # fmt: skip
    assert rc == 1 and "not a folder" in err


def test_a_condition_without_a_baseline_is_refused_or_assessed_and_marked(
    index_model, recordings, capsys, tmp_path
):
    baseline, _ = recordings
    other = _recording(tmp_path / "fast.npz", seed=40, speed_hz=33.0)  # 10 % from the 30 Hz baseline
    common = ["--model", index_model, "--baseline", baseline, "--load-class", "high"]
    rc, out, err = _run(capsys, other, *common)
    assert rc == 1 and out == ""
    assert "no healthy reference" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    # interpolation needs references on both sides: one baseline speed is still refused
    rc, out, err = _run(capsys, other, *common, "--allow-interpolated-baseline")
    assert rc == 1 and "no healthy reference" in err
    faster = _recording(tmp_path / "faster.npz", seed=41, speed_hz=36.0, n=6)
    rc, out, err = _run(capsys, other, "--model", index_model, "--baseline", baseline, faster,
                        "--load-class", "high", "--allow-interpolated-baseline", "--json")  # fmt: skip
    assert rc == 0, err
    rows = [json.loads(line) for line in out.splitlines()]
    assert {r["baseline"] for r in rows} == {"interpolated"}
    assert all(r["damage_index"] < 3 * r["healthy_band"] for r in rows)  # a healthy record, between two


def test_report_needs_a_model_with_a_damage_index(recordings, capsys, tmp_path):
    from sklearn.pipeline import Pipeline

    baseline, trend = recordings
    X = gear_train_records(load_gearbox(SPUR), 6, seed=50)
    extractor = FeatureExtractor(
        fs_hz=FS, n_channels=2, channel_names=["vib", "tach"], tachometer_channel="tach"
    )
    pipe = Pipeline([("features", extractor), ("model", make_model("lda"))]).fit(X, np.r_[0, 0, 0, 1, 1, 1])
    folder = save_model(AssessmentModel(pipe, FS, ("vib", "tach"), X.shape[1] // 2, [0, 1], ["a", "b"],
                                        tachometer_channel="tach"), tmp_path / "plain")  # fmt: skip
    rc, _, err = _run(capsys, trend / "week_2.npz", "--model", folder, "--report", tmp_path / "r")
    assert rc == 1 and "the report is the damage index's" in err


def test_no_baseline_or_a_baseline_of_other_channels_is_one_line(index_model, recordings, capsys, tmp_path):
    baseline, trend = recordings
    rc, out, err = _run(capsys, trend / "week_2.npz", "--model", index_model, "--load-class", "high")
    assert rc == 1 and out == "" and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "baseline" in err
    X = gear_train_records(load_gearbox(SPUR), 4, seed=60)
    np.savez(tmp_path / "vib_only.npz", vib=X[:, : X.shape[1] // 2].ravel(), fs_hz=FS)
    rc, out, err = _run(capsys, trend / "week_2.npz", "--model", index_model, "--baseline",
                        tmp_path / "vib_only.npz", "--load-class", "high")  # fmt: skip
    assert rc == 1 and out == "" and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "tach" in err


def test_a_baseline_too_small_or_all_zero_is_refused_in_one_line(index_model, recordings, capsys, tmp_path):
    """One or two healthy records give no healthy spread (the index needs MIN_REFERENCES references at
    conditions with two or more); an all-zero baseline recording is not a healthy machine."""
    _, trend = recordings
    one = _recording(tmp_path / "one.npz", seed=40, n=1)
    rc, out, err = _run(capsys, trend / "week_2.npz", "--model", index_model, "--baseline", one,
                        "--load-class", "high")  # fmt: skip
    assert rc == 1 and out == "" and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "two" in err and "reference" in err
    two = _recording(tmp_path / "two.npz", seed=42, n=2)
    rc, out, err = _run(capsys, trend / "week_2.npz", "--model", index_model, "--baseline", two,
                        "--load-class", "high")  # fmt: skip
    assert rc == 1 and out == "" and len(err.strip().splitlines()) == 1
    assert f"at least {MIN_REFERENCES} healthy reference records" in err and "gives 2" in err
    n = gear_train_records(load_gearbox(SPUR), 3, seed=41).shape[1] // 2
    np.savez(tmp_path / "zero.npz", vib=np.zeros(3 * n), tach=np.zeros(3 * n), fs_hz=FS)
    rc, out, err = _run(capsys, trend / "week_2.npz", "--model", index_model, "--baseline",
                        tmp_path / "zero.npz", "--load-class", "high")  # fmt: skip
    assert rc == 1 and out == "" and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "zero.npz" in err
