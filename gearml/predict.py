"""Apply an exported classifier to a recording: ``python -m gearml.predict <recording> --fs <rate>``.

The recording is read with :func:`gearml.datasets.read_recording`, cut into records of the model's
record length with :func:`gearml.datasets.segment_channels`, and classified by the exported
raw-record model (feature extraction inside). Prints one line per record (predicted damage level,
label, class probabilities) and a summary; ``--json`` prints only a JSON list of objects
``{"record", "label", "probabilities"}``.

``--model``: a model URI (``models:/<name>@champion``, ``runs:/<id>/model``, ``models:/m-...``) or a
model folder; default ``models:/<--model-name>@champion`` in the current tracking store.
``--fs`` defaults to the rate the model was trained at. A recording at another rate or with another
channel count than the model's is an error (exit code 1), never a prediction.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

DEFAULT_MODEL_NAME = "gearml-default"


@dataclass
class PredictionResult:
    """Per-record predictions of one recording: ``table`` has ``record``, ``start_s``, ``label``,
    ``damage_level`` and ``proba_<label>`` columns."""

    recording: str
    fs_hz: float
    class_names: list[str]
    table: pd.DataFrame

    def to_dataframe(self) -> pd.DataFrame:
        return self.table.copy()

    def to_records(self) -> list[dict]:
        """The ``--json`` objects: record index, label, probabilities by label."""
        return [
            {
                "record": int(row["record"]),
                "label": str(row["label"]),
                "probabilities": {c: float(row[f"proba_{c}"]) for c in self.class_names},
            }
            for _, row in self.table.iterrows()
        ]

    def summary(self) -> pd.DataFrame:
        """Records per predicted label and the mean class probabilities."""
        counts = self.table["label"].value_counts().reindex(self.class_names, fill_value=0)
        mean_p = [self.table[f"proba_{c}"].mean() for c in self.class_names]
        return pd.DataFrame(
            {"label": self.class_names, "records": counts.to_numpy(), "mean_probability": mean_p}
        )

    @property
    def majority_label(self) -> str:
        return str(self.table["label"].mode().iloc[0])

    def plot(self, ax=None):
        """Class probabilities along the recording (one line per class)."""
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 3)) if ax is None else (ax.figure, ax)
        for c in self.class_names:
            ax.plot(self.table["start_s"], self.table[f"proba_{c}"], "o-", label=c, ms=3)
        ax.set_xlabel("record start (s)")
        ax.set_ylabel("probability")
        ax.set_ylim(-0.02, 1.02)
        ax.legend(fontsize=7)
        ax.set_title(self.recording)
        fig.tight_layout()
        return fig


def select_channels(
    signals: dict[str, np.ndarray], expected: tuple[str, ...], source: str
) -> list[np.ndarray]:
    """The model's channels from a recording: by name when all are present, else by position when the
    count matches; ``ValueError`` naming both channel lists otherwise."""
    if all(c in signals for c in expected):
        return [signals[c] for c in expected]
    if len(signals) == len(expected):
        return list(signals.values())
    raise ValueError(
        f"{source}: the recording has {len(signals)} channel(s) {list(signals)}, the model expects "
        f"{len(expected)} ({', '.join(expected)})"
    )


def predict_recording(path, model, fs_hz: float | None = None, overlap: float = 0.0) -> PredictionResult:
    """Read, segment and classify one recording with a loaded model
    (:func:`gearml.tracking.export.load_model`)."""
    from gearml.datasets import read_recording, segment_channels

    fs = model.fs_hz if fs_hz is None else float(fs_hz)
    if not np.isfinite(fs) or fs <= 0:
        raise ValueError(f"--fs must be a positive sampling rate in Hz, got {fs_hz}")
    model.check_fs(fs)  # before reading: a wrong rate is an error, not a prediction
    rec = read_recording(path, fs_hz=fs)
    chosen = select_channels(rec.signals, model.channel_names, str(path))
    cut, starts = segment_channels(
        dict(zip(model.channel_names, chosen, strict=True)),
        model.record_length,
        overlap=overlap,
        name=str(path),
    )
    records = np.concatenate([cut[c] for c in model.channel_names], axis=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = model.predict(records, fs_hz=rec.fs_hz)
    out.insert(0, "start_s", starts / rec.fs_hz)
    out.insert(0, "record", np.arange(len(out)))
    return PredictionResult(
        recording=str(path),
        fs_hz=rec.fs_hz,
        class_names=list(model.class_names),
        table=out.reset_index(drop=True),
    )


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="recording file (CSV/.csv.gz, .npy, .npz, .mat, .wav)")
    parser.add_argument(
        "--fs",
        type=float,
        default=None,
        help="sampling rate of the recording in Hz (default: the rate the model was trained at)",
    )
    parser.add_argument(
        "--model",
        default=None,
        help="model URI or MLflow model folder (default: models:/<--model-name>@champion)",
    )
    parser.add_argument(
        "--model-name",
        default=DEFAULT_MODEL_NAME,
        help=f"registered model whose champion is used without --model (default {DEFAULT_MODEL_NAME})",
    )
    parser.add_argument(
        "--tracking-uri",
        default=None,
        help="MLflow tracking URI (default: $MLFLOW_TRACKING_URI, else sqlite:///mlruns/mlflow.db)",
    )
    parser.add_argument("--overlap", type=float, default=0.0, help="fractional overlap of records, in [0, 1)")
    parser.add_argument(
        "--json", action="store_true", help="print only a JSON list of {record, label, probabilities}"
    )


def resolve_model(args) -> str:
    """The model URI: ``--model``, else the champion alias (looked up in the tracking store by
    :func:`gearml.tracking.export.load_model`, which never creates a store)."""
    return str(args.model) if args.model else f"models:/{args.model_name}@champion"


def run(args: argparse.Namespace) -> int:
    from gearml.tracking.export import load_model
    from gearml.tracking.store import LegacyFileStoreError

    try:
        uri = resolve_model(args)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = load_model(uri, tracking_uri=args.tracking_uri)
        result = predict_recording(args.recording, model, fs_hz=args.fs, overlap=args.overlap)
    except LegacyFileStoreError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError, TypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result.to_records()))
        return 0
    table = result.table.drop(columns=["record"]).rename(columns=lambda c: c.replace("proba_", "p_"))
    print(
        f"{result.recording}: {len(table)} records of {model.record_length} samples at {result.fs_hz:g} Hz, "
        f"model {uri}"
    )
    print(table.to_string(float_format=lambda v: f"{v:.3f}"))
    print("\nsummary:")
    print(result.summary().to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print(f"majority label: {result.majority_label}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gearml.predict", description=__doc__.splitlines()[0])
    configure_parser(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
