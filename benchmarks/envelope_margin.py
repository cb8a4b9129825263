"""Measurement behind ``gearml.features.training_envelope.ENVELOPE_FACTOR``: how far outside the
training envelope recordings at an operating condition the training data did not cover lie, and how
many records of a unit mix-up (x 9.81, g for m/s²; x 1000, mm/s² for m/s²) it catches.

For every dataset and condition column, each value is held out in turn: the envelope is fitted on the
other records (and their conditions) and the held-out records' excess is computed (the least factor
that would admit them: 1 inside the training range). The table lists the largest excess over the
held-out records of each fold and the feature responsible, and the share of the records that the factor
in the product refuses when multiplied by 9.81 or 1000 (the envelope fitted on all of them).

    python benchmarks/envelope_margin.py      # about a minute; needs datasets/ (python -m gearml.train
                                              # with each experiment config imports or generates them)

Writes ``benchmarks/results/envelope_margin.json``.
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

import numpy as np

from gearml.datasets import load
from gearml.features.training_envelope import ENVELOPE_FACTOR, TrainingEnvelope

CASES = (  # dataset, vibration channels (None: all), tachometer, held-out condition columns
    ("default", ("sun2_accel", "housing_accel", "sun2_torsional_accel"), None, ("load_nm",)),
    ("spectraquest_1s", None, None, ("load_percent",)),
    ("phm09", ("input_accel", "output_accel"), "tach", ("speed_rpm", "load_class")),
)
RESULT = Path(__file__).parent / "results" / "envelope_margin.json"


def main() -> int:
    warnings.simplefilter("ignore", RuntimeWarning)
    rows = []
    for name, channels, tach, columns in CASES:
        dataset = load(name)
        vibration = list(channels or [c for c in dataset.channels if c != tach])
        record_channels = vibration + ([tach] if tach else [])
        X = dataset.records(record_channels)
        meta = dataset.metadata.reset_index(drop=True)
        for column in columns:
            for value in sorted(meta[column].unique(), key=str):
                held = (meta[column] == value).to_numpy()
                env = TrainingEnvelope.fit(X[~held], dataset.fs_hz, record_channels, tach, meta[~held])
                excess = env.excess(X[held])
                worst = excess.max(axis=0)
                feature = str(worst.idxmax())
                rows.append(
                    {
                        "dataset": name,
                        "held_out": f"{column}={value}",
                        "records": int(held.sum()),
                        "largest_excess": float(worst.max()),
                        "feature": feature,
                        "refused_at_factor": int((excess.max(axis=1) > ENVELOPE_FACTOR).sum()),
                    }
                )
        env = TrainingEnvelope.fit(X, dataset.fs_hz, record_channels, tach, meta)
        for scale in (9.81, 1000.0):
            scaled = X.copy()
            n = X.shape[1] // len(record_channels)
            scaled[:, : n * len(vibration)] *= scale  # the vibration channels, not the tachometer
            rows.append(
                {
                    "dataset": name,
                    "held_out": f"all records x {scale:g}",
                    "records": len(X),
                    "largest_excess": float(np.nanmin(env.excess(scaled).max(axis=1))),
                    "feature": "(smallest over the records)",
                    "refused_at_factor": len(env.outside(scaled)),
                }
            )
    print(f"ENVELOPE_FACTOR = {ENVELOPE_FACTOR:g}")
    print(f"{'dataset':16} {'held out':28} {'records':>7} {'largest excess':>14}  {'refused':>7}  feature")
    for r in rows:
        print(
            f"{r['dataset']:16} {r['held_out']:28} {r['records']:>7} {r['largest_excess']:>14.2f}  "
            f"{r['refused_at_factor']:>7}  {r['feature']}"
        )
    RESULT.parent.mkdir(exist_ok=True)
    RESULT.write_text(json.dumps({"envelope_factor": ENVELOPE_FACTOR, "rows": rows}, indent=2) + "\n")
    print(f"wrote {RESULT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
