"""End-to-end wall time of ``python -m gearml.predict``: one recording, and 100 recordings in one call.

Trains nothing: a paper-indicator LDA model (3 channels, 1 s records at 5120 Hz) is fitted on the
synthetic example generator and saved as a model folder (what ``gearml.train`` exports); then every
case runs as a fresh process, as a user would run it, side by side in one run:

- one 2 s recording, the model from a folder;
- one 2 s recording, the model from the tracking store (``models:/...@champion``: MLflow resolves it);
- 100 recordings of 2 s each in one call (the model loaded once);
- the bare interpreter start-up with gearml's imports (the floor every process pays).

    python benchmarks/bench_predict.py [--repeats 3]   # table; numbers in benchmarks/results/predict.json

Targets (issue 11): one recording <= 2 s, 100 recordings <= 15 s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

RESULTS = Path(__file__).resolve().parent / "results" / "predict.json"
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
