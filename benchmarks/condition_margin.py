"""Measurement behind the thresholds of ``gearml.learning.condition_checks``: how often the checks of the
stated conditions against the signal refuse a record that was stated truthfully, and how often they
catch a wrong statement.

For every dataset and condition column, each value is held out in turn: the envelope is fitted on the
other records and the held-out records are checked (:func:`gearml.learning.condition_checks.outside`)
four times: as they are, with their true conditions (``truthful``: a refusal other than the condition
range's is a false refusal); with half the true speed stated (``speed x 0.5``); with the training load
farthest from the true one stated (``load far``); and with the first two vibration channels' names
swapped (``swapped``); and with every vibration channel replaced by white noise at its level (``white
noise``). Refusals are counted per kind (``range``: the condition outside the training
range, expected for a value beyond the others; ``speed``, ``level``, ``channels``, ``lines`` (none of
the machine's lines); ``features``: the
envelope's indicators).

    python benchmarks/condition_margin.py      # a few minutes; needs datasets/ (python -m gearml.train
                                               # with each experiment config imports or generates them)

Writes ``benchmarks/results/condition_margin.json``.
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from gearml.conditions import NUMERIC_CONDITIONS
from gearml.datasets import load
from gearml.features.training_envelope import TrainingEnvelope
from gearml.learning.condition_checks import outside

CASES = (  # dataset, vibration channels (None: all), tachometer, held-out condition columns
    ("default", ("sun2_accel", "housing_accel", "sun2_torsional_accel"), None, ("load_nm",)),
    ("spectraquest_1s", None, None, ("load_percent",)),
    ("phm09", ("input_accel", "output_accel"), "tach", ("speed_rpm", "load_class")),
)
RESULT = Path(__file__).parent / "results" / "condition_margin.json"
STATED = ("speed_rpm", "load_nm", "load_percent", "recording_id")


def _kind(what: str, reason: str) -> str:
    if what in ("channels", "lines"):
        return what
    if what not in NUMERIC_CONDITIONS:
        return "features"
    if "where the training data allow" in reason or "it assesses" in reason:
        return "range"
    return "speed" if "lines" in reason else "level"


def _counts(found: pd.DataFrame) -> dict[str, int]:
    kinds = [_kind(w, r) for w, r in zip(found["what"], found["reason"], strict=True)]
    return {
        k: kinds.count(k) for k in ("features", "channels", "lines", "speed", "level", "range") if k in kinds
    }


def main(argv: list[str] | None = None) -> int:
    warnings.simplefilter("ignore", RuntimeWarning)
    rows = []
    rng = np.random.default_rng(0)
    for name, channels, tach, columns in CASES:
        dataset = load(name)
        vibration = list(channels or [c for c in dataset.channels if c != tach])
        record_channels = vibration + ([tach] if tach else [])
        X = dataset.records(record_channels)
        meta = dataset.metadata.reset_index(drop=True)
        stated = meta[[c for c in STATED if c in meta]].copy()
        if tach is not None:  # the tachometer measures the speed: nobody states it
            stated["speed_rpm"] = np.nan
        n = X.shape[1] // len(record_channels)
        swapped = X.copy()
        swapped[:, :n], swapped[:, n : 2 * n] = X[:, n : 2 * n], X[:, :n]
        for column in columns:
            for value in sorted(meta[column].unique(), key=str):
                held = (meta[column] == value).to_numpy()
                env = TrainingEnvelope.fit(X[~held], dataset.fs_hz, record_channels, tach, meta[~held])
                truth = stated[held].reset_index(drop=True)
                noise = X[held].copy()  # every vibration channel white noise at its own level
                for i in range(len(vibration)):
                    part = noise[:, i * n : (i + 1) * n]
                    part[:] = rng.standard_normal(part.shape) * part.std(axis=1, keepdims=True)
                cases = {
                    "truthful": (X[held], truth),
                    "swapped": (swapped[held], truth),
                    "white noise": (noise, truth),
                }
                if truth["speed_rpm"].notna().any():
                    cases["speed x 0.5"] = (X[held], truth.assign(speed_rpm=truth["speed_rpm"] / 2))
                for column_load in ("load_nm", "load_percent"):
                    known = meta.loc[~held, column_load].dropna()
                    if column_load in truth and truth[column_load].notna().all() and known.nunique() >= 2:
                        far = np.where(truth[column_load] > known.median(), known.min(), known.max())
                        cases["load far"] = (X[held], truth.assign(**{column_load: far}))
                for case, (records, conditions) in cases.items():
                    found = outside(env, records, conditions)
                    rows.append(
                        {
                            "dataset": name,
                            "held_out": f"{column}={value}",
                            "case": case,
                            "records": int(held.sum()),
                            "refused": len(found),
                            **_counts(found),
                        }
                    )
                    print(json.dumps(rows[-1]), flush=True)
    frame = pd.DataFrame(rows).fillna(0)
    print(frame.to_string(index=False))
    RESULT.parent.mkdir(parents=True, exist_ok=True)
    RESULT.write_text(json.dumps({"rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
