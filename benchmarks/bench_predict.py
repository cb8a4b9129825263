"""End-to-end wall time of ``python -m gearml.predict``: one recording, and 100 recordings in one call.

Trains nothing: a paper-indicator LDA model (3 channels, 1 s records at 5120 Hz) is fitted on the
synthetic example generator and saved as a model folder (what ``gearml.train`` exports); then every
case runs as a fresh process, as a user would run it, side by side in one run:

- one 2 s recording, the model from a folder;
- one 2 s recording, the model from the tracking store (``models:/...@champion``: MLflow resolves it);
- 100 recordings of 2 s each in one call (the model loaded once);
- the bare interpreter start-up with gearml's imports (the floor every process pays);
- ``--baseline`` with a damage index model (when the PHM 2009 recordings are in ../shared/data/phm09,
  else these rows are left out and say so): shrinkage LDA on the component signatures and the order and
  Hz band levels as z direction against the healthy baseline (the ``assessment_baseline`` features of
  experiments/phm09.toml, without its inner search), fitted on the low-load recordings; one 4 s
  recording (4 records) and a folder of 3 recordings (40 Hz, low load: healthy, chipped, broken), each
  against a baseline of 10 records (the first halves of the healthy low-load recordings at the five
  speeds), as ``--load-class low --json``.

    python benchmarks/bench_predict.py [--repeats 3]   # table; numbers in benchmarks/results/predict.json

Targets (issue 11): one recording <= 2 s, 100 recordings <= 15 s; (issue 26) ``--baseline`` of one
recording <= 3 s.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

RESULTS = Path(__file__).resolve().parent / "results" / "predict.json"
REPO = Path(__file__).resolve().parents[1]
PHM09 = REPO.parent / "shared" / "data" / "phm09"
FS = 5120.0
CHANNELS = ("sun2_accel", "housing_accel", "sun2_torsional_accel")


def _model(root: Path) -> tuple[Path, str]:
    """A fitted LDA on the paper's indicators with its training envelope (as training exports it), saved
    as a folder and logged as a registered champion."""
    import mlflow
    from sklearn.pipeline import Pipeline

    from gearml.datasets.examples import example_signals
    from gearml.features import FeatureExtractor
    from gearml.features.conditioned import ConditionAwareFeatures
    from gearml.features.training_envelope import TrainingEnvelope
    from gearml.learning import make_model
    from gearml.learning.assessment import AssessmentModel
    from gearml.tracking.export import log_model, save_model
    from gearml.tracking.store import ensure_store, get_or_create_experiment

    signals, meta = example_signals(fs_hz=FS, n_samples=int(FS), channels=CHANNELS, seed=1)
    X = np.concatenate([signals[c] for c in CHANNELS], axis=1)
    y = meta["damage_level"].to_numpy()
    features = ConditionAwareFeatures(FeatureExtractor(fs_hz=FS, n_channels=3, channel_names=list(CHANNELS)))
    pipeline = Pipeline([("features", features), ("model", make_model("lda"))]).fit(X, y)
    names = ["healthy", "damage1", "damage2"]
    envelope = TrainingEnvelope.fit(X, FS, CHANNELS, conditions=meta)
    model = AssessmentModel(pipeline, FS, CHANNELS, int(FS), [0, 1, 2], names, envelope=envelope)
    folder = save_model(model, root / "model", input_example=X[:1])
    store = ensure_store(f"sqlite:///{root / 'mlruns' / 'mlflow.db'}")
    mlflow.set_tracking_uri(store.uri)
    mlflow.set_registry_uri(store.uri)
    with mlflow.start_run(experiment_id=get_or_create_experiment(store, "bench-predict")):
        info = log_model(model, name="model", input_example=X[:1])
    version = mlflow.register_model(info.model_uri, "bench-predict")
    mlflow.tracking.MlflowClient().set_registered_model_alias("bench-predict", "champion", version.version)
    return folder, store.uri


def _recordings(root: Path, n: int) -> list[Path]:
    from gearml.datasets.examples import example_signals

    signals, _ = example_signals(
        fs_hz=FS,
        n_samples=int(FS),
        channels=CHANNELS,
        seed=7,
        records_per_recording=2,
        recordings_per_condition=6,
    )
    files = []
    total = len(next(iter(signals.values())))
    for i in range(n):
        rows = [(2 * i) % total, (2 * i + 1) % total]
        frame = pd.DataFrame({c: signals[c][rows].ravel() for c in CHANNELS})
        path = root / "recordings" / f"rec{i:03d}.csv"
        path.parent.mkdir(exist_ok=True)
        frame.to_csv(path, index=False)
        files.append(path)
    return files


def _index_case(root: Path) -> tuple[list[str], list[str], Path] | None:
    """A damage index model on the PHM 2009 low-load recordings saved as a model folder, the baseline
    folder (10 healthy records) and the recordings to assess: (1 recording, 3 recordings, model
    folder); None without the recordings."""
    import sklearn

    from gearml.datasets import read_recording
    from gearml.features import FeatureExtractor
    from gearml.features.conditioned import ConditionAwareFeatures, ReferenceRecords
    from gearml.features.training_envelope import TrainingEnvelope
    from gearml.learning import make_model
    from gearml.learning.assessment import AssessmentModel
    from gearml.tracking.export import save_model

    manifest = PHM09 / "manifest.csv"
    if not manifest.is_file():
        return None
    fs, n, channels = 66666.67, 66663, ("input_accel", "output_accel", "tach")
    table = pd.read_csv(manifest)
    table = table[table["load"] == "low"].reset_index(drop=True)
    levels = {"healthy": 0, "chipped": 1, "broken": 2}
    blocks, rows, y, ref = [], [], [], []
    (root / "baseline").mkdir()
    for entry in table.itertuples():
        signals = read_recording(PHM09 / entry.file, fs_hz=fs).signals
        cut = [np.asarray(signals[f"ch{i}"][: 4 * n]).reshape(4, n) for i in range(3)]
        blocks.append(np.concatenate(cut, axis=1))
        y += [levels[entry.label]] * 4
        healthy = entry.label == "healthy"
        ref += [healthy, healthy, False, False]  # the first half of a healthy recording: its baseline
        rows += [{"recording_id": entry.file, "speed_rpm": np.nan, "load_nm": np.nan, "load_percent": np.nan,
                  "load_class": "low"}] * 4  # fmt: skip
        if healthy:
            np.savez(root / "baseline" / f"{Path(entry.file).stem}_first_half.npz", fs_hz=fs,
                     **{c: part[:2].ravel() for c, part in zip(channels, cut, strict=True)})  # fmt: skip
    X, y, ref = np.concatenate(blocks), np.asarray(y), np.asarray(ref)
    conditions = pd.DataFrame(rows)
    extractor = FeatureExtractor(
        fs_hz=fs,
        n_channels=3,
        channel_names=list(channels),
        tachometer_channel="tach",
        features=("component_signatures", "order_bands", "hz_bands"),
        gearbox=str(REPO / "experiments" / "gearboxes" / "phm09_spur.toml"),
    )
    features = ConditionAwareFeatures(extractor, baseline="change", representation="z_direction")
    pipeline = make_model("slda", features=features)
    with sklearn.config_context(enable_metadata_routing=True):
        pipeline.fit(
            X[~ref],
            y[~ref],
            conditions=conditions[~ref].reset_index(drop=True),
            reference=ReferenceRecords(X[ref], conditions[ref].reset_index(drop=True)),
        )
    envelope = TrainingEnvelope.fit(X, fs, channels, "tach", conditions=conditions)
    model = AssessmentModel(pipeline, fs, channels, n, [0, 1, 2], list(levels), baseline="change",
                            tachometer_channel="tach", envelope=envelope)  # fmt: skip
    folder = save_model(model, root / "index_model", input_example=X[:1])
    (root / "index_recordings").mkdir()
    for state in ("1", "2", "4"):  # healthy, chipped, broken at 40 Hz, low load
        name = f"spur {state}_40hz_Low_1.zip"
        shutil.copy(PHM09 / name, root / "index_recordings" / name)
    one = [str(PHM09 / "spur 2_40hz_Low_1.zip")]
    return one, [str(root / "index_recordings")], folder


def _time(argv: list[str], env: dict, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        done = subprocess.run(argv, env=env, capture_output=True, text=True)
        elapsed = time.perf_counter() - start
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(argv)} failed: {done.stderr.strip()}")
        best = min(best, elapsed)
    return best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per case; the best is reported")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="gearml-bench-predict-") as tmp:
        root = Path(tmp)
        folder, uri = _model(root)
        files = _recordings(root, 100)
        env = {**os.environ, "MLFLOW_TRACKING_URI": uri}
        predict = [sys.executable, "-m", "gearml.predict", "--fs-hz", f"{FS:g}"]  # CSVs state no rate
        cases = [
            (
                "interpreter + gearml imports (floor)",
                [
                    sys.executable,
                    "-c",
                    "import gearml.learning.apply, gearml.learning.assessment, gearml.tracking.loading, "
                    "gearml.features.transformer",
                ],
                None,
            ),
            ("1 recording, model folder", [*predict, str(files[0]), "--model", str(folder), "--json"], 2.0),
            (
                "1 recording, models:/...@champion",
                [*predict, str(files[0]), "--model-name", "bench-predict", "--json"],
                2.0,
            ),
            (
                "100 recordings, model folder",
                [*predict, *map(str, files), "--model", str(folder), "--json"],
                15.0,
            ),
        ]
        index = _index_case(root)
        if index is None:
            print(f"no PHM 2009 recordings in {PHM09}: the --baseline rows are left out")
        else:
            one, three, index_folder = index
            baseline = [
                "--model", str(index_folder), "--baseline", str(root / "baseline"), "--load-class", "low",
                "--fs-hz", "66666.67", "--channel-map", "input_accel=0,output_accel=1,tach=2", "--json",
            ]  # fmt: skip
            index_predict = [sys.executable, "-m", "gearml.predict"]
            cases += [
                ("--baseline, 1 PHM 2009 recording (4 records)", [*index_predict, *one, *baseline], 3.0),
                ("--baseline, folder of 3 PHM 2009 recordings", [*index_predict, *three, *baseline], None),
            ]  # fmt: skip
        rows = []
        for name, command, target in cases:
            seconds = _time(command, env, args.repeats)
            rows.append(
                {
                    "case": name,
                    "seconds": seconds,
                    "target_s": target,
                    "met": None if target is None else seconds <= target,
                }
            )
    frame = pd.DataFrame(rows)
    print(frame.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(
        json.dumps(
            {
                "benchmark": "python -m gearml.predict wall time, best of repeats",
                "repeats": args.repeats,
                "cpu_count": os.cpu_count(),
                "rows": rows,
            },
            indent=2,
        )
        + "\n"
    )
    print(f"wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
