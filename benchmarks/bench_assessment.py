"""Damage assessment at operating conditions the training data did not hold (issue 9), side by side.

For every data set and scheme of the issue's target table, in one run:

- the method: the ``assessment`` and ``assessment_baseline`` models of the shipped experiments (order-band
  powers, representation and classifier chosen inside every training fold), no-baseline and baseline mode
  (experiments/default.toml holds ``assessment`` only: its baseline mode is the same model with
  ``features.baseline = "change"``);
- the baseline: today's models on the paper's 11 indicators (LDA, RBF-SVM, random forest, k-NN, KFDA;
  the best of them per fold is reported, in the same mode: raw indicators, or their change percentage
  against the same healthy reference);
- beside every held-out fold, the within-condition ceiling: the same model trained and tested at that
  condition only, grouped by recording (simulation only: the real sets hold one recording per class and
  condition, so no grouped split exists inside one condition).

Every choice is made inside the training folds (gearml.learning.evaluation); reference records (the first
half of every healthy recording) are never fitted or scored.

Beside them, the damage index under leave-one-machine-out (``benchmarks/index_lomo.py``): for each of
the simulation, SpectraQuest a4, PHM 2009 run 1 and run 2, the design and thresholds chosen on the other
three, then (a) its label-free assessment and (b) the index classifier across the machine's conditions,
and the PHM within-condition ceiling (run 1 -> run 2).

    python benchmarks/bench_assessment.py [--only simulation|spectraquest_a4|phm09|phm09_run2]
        [--no-train-time] [--fit-thresholds]  # the last also writes gearml/learning/index_thresholds.json
        [--index-only] [--index-cache DIR]

prints the tables and writes benchmarks/results/assessment.json (``{"rows": [...], "index_machines":
{...}}``, one row per data, scheme, mode, model and fold, the aggregate rows the targets are stated on and
the LOMO rows); with ``--only``, the file's rows of the other data (and its train-time row) and the other
machines' index tables are kept (the LOMO rows are recomputed from all four). ``--no-train-time``
skips the last row (``python -m gearml.train`` from scratch in a temporary folder). ``--fit-thresholds``
fits the shipped thresholds on the four machines' index tables (after computing those asked for) and
writes them, with this command, to the file the package reads. ``--index-only`` runs only the damage
index's rows and keeps the file's other rows (the quick mode: about 14 min on 2 shared cores, the
simulated dataset's generation included); ``--index-cache DIR`` keeps each machine's index tables (and PHM's
run 1 -> run 2) as JSON in DIR and reads them back on a rerun, so ``--index-only --index-cache DIR
--fit-thresholds`` refits the thresholds in seconds once the tables exist.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))  # index_lomo beside this file

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results" / "assessment.json"
PAPER_MODELS = ("lda", "svm", "random_forest", "knn", "kfda")
LOADED = ("load=200", "load=600", "load=1000")


def _dataset(config, datasets_dir):
    from gearml.datasets.provision import provide_dataset

    return provide_dataset(
        config.dataset,
        base_dir=config.base_dir,
        source=config.source,
        datasets_dir=datasets_dir,
        progress=False,
    )


def _specs(config, labels):
    """The experiment's models by run name; ``<name>_baseline`` that the experiment does not hold is its
    ``<name>`` in baseline mode (``features.baseline = "change"``, nothing else changed)."""
    found = {m.label: m for m in config.models}
    for label in labels:
        own = label.removesuffix("_baseline")
        if label not in found and label != own and own in found:
            spec = found[own]
            found[label] = replace(spec, run_name=label, features={**spec.features, "baseline": "change"})
    missing = [label for label in labels if label not in found]
    if missing:
        raise SystemExit(f"{config.source}: models {missing} not in the experiment")
    return [found[label] for label in labels]


def _paper_specs(mode: str):
    from gearml.learning.schema import ModelSpec

    features = {
        "set": "paper",
        "representation": "linear",
        "baseline": "change" if mode == "baseline" else "none",
    }
    return [
        ModelSpec(name=name, run_name=f"paper_{name}", ranking={}, features=features) for name in PAPER_MODELS
    ]


def _evaluate(config, spec, dataset, channels, scheme, metadata, rows=None):
    """EvaluationResult of one model on one scheme (rows: a subset of the records, for ceilings)."""
    from gearml.learning.evaluation import evaluate
    from gearml.learning.pipelines import build_pipeline, set_inner
    from gearml.learning.splits import reference_mask, scheme_splits

    meta = metadata if rows is None else metadata.iloc[rows].reset_index(drop=True)
    X = dataset.records(list(channels))
    if rows is not None:
        X = X[rows]
    y = meta["damage_level"].to_numpy()
    pipeline = build_pipeline(
        config, spec, dataset.fs_hz, channels, getattr(dataset, "tachometer_channel", None)
    )
    set_inner(pipeline, spec, scheme)
    fspec = config.model_features(spec)
    mask = reference_mask(meta, config.evaluation.reference_fraction) if fspec.baseline != "none" else None
    splits = scheme_splits(scheme, meta, cv_folds=4, seed=config.seed)
    levels = sorted(np.unique(metadata["damage_level"]).tolist())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return evaluate(pipeline, X, y, splits, scheme=scheme, conditions=meta, reference=mask, levels=levels)


def _recall_10_30(result, class_names) -> float:
    picks = [i for i, c in enumerate(class_names) if c in ("crack_10", "crack_20", "crack_30")]
    if not picks:
        return float("nan")
    cm = result.confusion
    return float(np.trace(cm[np.ix_(picks, picks)]) / cm[picks].sum()) if cm[picks].sum() else float("nan")


def _fold_recall_10_30(fold, class_names) -> float:
    picks = [i for i, c in enumerate(class_names) if c in ("crack_10", "crack_20", "crack_30")]
    cm = fold.confusion
    total = cm[picks].sum() if picks else 0
    return float(np.trace(cm[np.ix_(picks, picks)]) / total) if total else float("nan")


def run_data(name, config_path, labels, scheme_targets, channels=None, ceiling=False, datasets_dir=None):
    """Rows for one data set: every scheme, both modes, the method and the best paper-indicator model."""
    from gearml.conditions import mode_name
    from gearml.features.transformer import record_channels
    from gearml.learning.schema import load_experiment
    from gearml.learning.splits import scheme_condition

    config = load_experiment(config_path, datasets_dir=datasets_dir)
    if channels is not None:
        config = replace(config, dataset=replace(config.dataset, channels=tuple(channels)))
    dataset = _dataset(config, datasets_dir)
    channels_all = record_channels(dataset.channels, dataset.tachometer_channel, config.dataset.channels)
    metadata = dataset.metadata.reset_index(drop=True)
    names = metadata.drop_duplicates("damage_level").sort_values("damage_level")["label"].astype(str).tolist()
    rows = []
    for spec in _specs(config, labels):
        mode = mode_name(config.model_features(spec).baseline)
        for scheme in scheme_targets:
            start = time.perf_counter()
            method = _evaluate(config, spec, dataset, channels_all, scheme, metadata)
            paper = [
                _evaluate(config, p, dataset, channels_all, scheme, metadata) for p in _paper_specs(mode)
            ]
            column = None
            if ceiling:
                from gearml.datasets.metadata import condition_column

                column = condition_column(metadata, scheme_condition(scheme))
            for i, fold in enumerate(method.folds):
                best_paper = max(p.folds[i].accuracy for p in paper)
                ceil = np.nan
                if column is not None:
                    value = fold.name.split("=", 1)[1]
                    inside = np.flatnonzero(
                        metadata[column].map(lambda v: f"{v:g}" if isinstance(v, float) else str(v)) == value
                    )
                    ceil = _evaluate(
                        config, spec, dataset, channels_all, "grouped_cv", metadata, rows=inside
                    ).mean_accuracy
                rows.append(
                    {
                        "data": name,
                        "scheme": scheme,
                        "mode": mode,
                        "model": spec.label,
                        "fold": fold.name,
                        "accuracy": fold.accuracy,
                        "mae_levels": fold.mae_levels,
                        "recall_10_30": _fold_recall_10_30(fold, names),
                        "baseline_accuracy": best_paper,
                        "ceiling": ceil,
                        "target": None,
                        "met": None,
                        "seconds": None,
                    }
                )
            seconds = time.perf_counter() - start
            target = scheme_targets[scheme].get(mode)
            aggregates = [("all folds", [f.name for f in method.folds])]
            if name == "simulation":
                aggregates = [("loaded folds", list(LOADED)), ("0 N·m fold", ["load=0"])]
            for label, folds in aggregates:
                pick = [f for f in method.folds if f.name in folds]
                acc = float(np.mean([f.accuracy for f in pick]))
                mae = float(np.mean([f.mae_levels for f in pick]))
                recalls = [r for r in (_fold_recall_10_30(f, names) for f in pick) if np.isfinite(r)]
                rec = float(np.mean(recalls)) if recalls else float("nan")
                base = float(
                    np.mean(
                        [
                            max(p.folds[i].accuracy for p in paper)
                            for i, f in enumerate(method.folds)
                            if f.name in folds
                        ]
                    )
                )
                ceilings = [
                    r["ceiling"]
                    for r in rows
                    if r["data"] == name
                    and r["scheme"] == scheme
                    and r["mode"] == mode
                    and r["fold"] in folds
                ]
                goal = target if label != "0 N·m fold" else None
                met = None
                if goal is not None:
                    met = (
                        acc >= goal["accuracy"]
                        and mae <= goal.get("mae_levels", np.inf)
                        and ("recall_10_30" not in goal or rec >= goal["recall_10_30"])
                    )
                rows.append(
                    {
                        "data": name,
                        "scheme": scheme,
                        "mode": mode,
                        "model": spec.label,
                        "fold": label,
                        "accuracy": acc,
                        "mae_levels": mae,
                        "recall_10_30": rec,
                        "baseline_accuracy": base,
                        "ceiling": float(np.nanmean(ceilings))
                        if ceilings and np.isfinite(ceilings).any()
                        else np.nan,
                        "target": goal,
                        "met": met,
                        "seconds": seconds,
                    }
                )
            print(
                f"{name} {scheme} {mode} {spec.label}: {[round(f.accuracy, 3) for f in method.folds]} "
                f"({seconds:.0f} s)",
                flush=True,
            )
    return rows


def train_time() -> dict:
    """``python -m gearml.train`` (the README's first command) in an empty folder, generation included."""
    with tempfile.TemporaryDirectory(prefix="gearml-train-") as tmp:
        env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
        start = time.perf_counter()
        done = subprocess.run(
            [
                sys.executable,
                "-m",
                "gearml.train",
                "--no-progress",
                "--datasets-dir",
                str(Path(tmp) / "datasets"),
            ],
            cwd=tmp,
            env=env,
            capture_output=True,
            text=True,
        )
        seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"python -m gearml.train failed: {done.stderr.strip()[-2000:]}")
    return {
        "data": "simulation",
        "scheme": "python -m gearml.train, fresh folder",
        "mode": "both",
        "model": "default experiment",
        "fold": "wall time",
        "accuracy": None,
        "mae_levels": None,
        "recall_10_30": None,
        "baseline_accuracy": None,
        "ceiling": None,
        "target": {"seconds": 180.0},
        "met": seconds <= 180.0,
        "seconds": seconds,
    }


DATA = {
    "simulation": dict(
        config_path=REPO / "experiments" / "default.toml",
        labels=("assessment", "assessment_baseline"),
        scheme_targets={
            "leave_one_load_out": {
                "no_baseline": {"accuracy": 0.90},
                "baseline": {"accuracy": 0.95, "mae_levels": 0.1, "recall_10_30": 0.9},
            }
        },
        ceiling=True,
    ),
    "spectraquest_a4": dict(
        config_path=REPO / "experiments" / "spectraquest.toml",
        labels=("assessment", "assessment_baseline"),
        scheme_targets={
            "leave_one_load_out": {"no_baseline": {"accuracy": 0.95}, "baseline": {"accuracy": 0.95}}
        },
        channels=("a4",),
    ),
    "phm09": dict(
        config_path=REPO / "experiments" / "phm09.toml",
        labels=("assessment", "assessment_baseline"),
        scheme_targets={
            "leave_one_speed_out": {"no_baseline": {"accuracy": 0.98}, "baseline": {"accuracy": 0.98}},
            "leave_one_load_out": {"no_baseline": {"accuracy": 0.90}, "baseline": {"accuracy": 0.90}},
        },
    ),
}


def _print(frame: pd.DataFrame) -> None:
    shown = frame.drop(columns=["target"]).copy()
    with pd.option_context("display.width", 220, "display.max_columns", 20, "display.max_rows", 500):
        print(shown.to_string(index=False, float_format=lambda v: f"{v:.3f}"))


LOMO_MARK = ("LOMO", "(b)", "(c)")


def _cached(cache: Path | None, name: str, compute):
    """``compute()``, or its JSON in ``cache`` (written there the first time)."""
    path = None if cache is None else cache / f"{name}.json"
    if path is not None and path.exists():
        print(f"damage index: {name} from {path}", flush=True)
        return json.loads(path.read_text())
    start = time.perf_counter()
    value = compute()
    print(f"damage index: {name} ({time.perf_counter() - start:.0f} s)", flush=True)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(value) + "\n")
    return value


def _lomo(
    names, datasets_dir, stored: dict, fit: bool, cache: Path | None = None
) -> tuple[list[dict], dict, dict]:
    """The damage index's tables of the machines in ``names`` (the others from ``stored``), the LOMO
    rows when all four are there, and the cross-run rows of PHM 2009. ``cache``: a folder holding each
    machine's tables as JSON (read when there, written when computed)."""
    import index_lomo

    machines = dict(stored.get("index_machines", {}))
    cross = stored.get("index_cross_run")
    for name in names:
        machines[name] = _cached(
            cache, name, lambda name=name: index_lomo.machine_tables(name, REPO, datasets_dir)
        )
    both = {"phm09", "phm09_run2"}
    if both <= set(machines) and (both & set(names) or cross is None):
        cross = _cached(cache, "phm09_cross_run", lambda: index_lomo.phm_cross_run(REPO, datasets_dir))
    missing = [n for n in index_lomo.MACHINES if n not in machines]
    if missing:
        print(f"LOMO rows need every machine: run without --only first (missing {missing})")
        return [], machines, cross
    machines = {n: machines[n] for n in index_lomo.MACHINES}
    rows = index_lomo.lomo_rows(machines) + index_lomo.classifier_rows(machines, cross)
    if fit:
        from gearml.learning.damage_index import THRESHOLDS_FILE

        THRESHOLDS_FILE.write_text(json.dumps(index_lomo.fit_thresholds(machines), indent=1) + "\n")
        print(f"wrote {THRESHOLDS_FILE}")
    return rows, machines, cross


def _print_lomo(rows: list[dict]) -> None:
    if not rows:
        return
    frame = pd.DataFrame(rows)
    cols = [
        c
        for c in (
            "data",
            "scheme",
            "model",
            "fold",
            "threshold",
            "accuracy",
            "balanced_accuracy",
            "pair_order",
            "pair_order_within_condition",
            "accuracy_loaded",
            "monotone_loaded",
            "severity_accuracy",
        )
        if c in frame
    ]
    with pd.option_context("display.width", 250, "display.max_columns", 30, "display.max_colwidth", 60):
        print(frame[cols].to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    for row in rows:
        if row.get("named"):
            for state, named in row["named"].items():
                print(
                    f"  {row['data']} {state}: largest component a damaged one in "
                    f"{named['top_is_damaged']:.2f}, "
                    f"every damaged one outside its band in {named['every_damaged_outside']:.2f}; "
                    f"median C: {', '.join(named['ranking'])}"
                )


def main(argv: list[str] | None = None) -> int:
    import index_lomo

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--only", choices=sorted(set(DATA) | set(index_lomo.MACHINES)), action="append", default=None
    )
    parser.add_argument("--no-train-time", action="store_true")
    parser.add_argument("--fit-thresholds", action="store_true", help="write the shipped index thresholds")
    parser.add_argument("--datasets-dir", default=None, help="folder of the datasets (default ./datasets)")
    parser.add_argument(
        "--index-only",
        action="store_true",
        help="only the damage index's rows (LOMO, classifier, cross-run); the file's other rows are kept",
    )
    parser.add_argument(
        "--index-cache",
        type=Path,
        default=None,
        help="folder of each machine's index tables as JSON: read when there, written when computed",
    )
    args = parser.parse_args(argv)
    stored = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    rows = []
    for name in [] if args.index_only else args.only or list(DATA):
        if name in DATA:
            rows += run_data(name, datasets_dir=args.datasets_dir, **DATA[name])
    index_names = [n for n in (args.only or list(index_lomo.MACHINES)) if n in index_lomo.MACHINES]
    lomo, machines, cross = _lomo(
        index_names,
        args.datasets_dir,
        stored if args.only else {},
        args.fit_thresholds,
        args.index_cache,
    )
    if not args.no_train_time and not args.only and not args.index_only:
        rows.append(train_time())
    frame = pd.DataFrame(rows)
    if len(frame):
        _print(frame)
    _print_lomo(lomo)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    clean = json.loads(frame.to_json(orient="records")) if len(frame) else []
    if (args.only or args.index_only) and stored:  # a partial run replaces only the data it ran
        kept = [r for r in stored["rows"] if not str(r.get("scheme", "")).startswith(LOMO_MARK)]
        ran = set() if args.index_only else set(args.only)
        clean += [r for r in kept if r["data"] not in ran or r["fold"] == "wall time"]
    clean += json.loads(pd.DataFrame(lomo).to_json(orient="records")) if lomo else []
    RESULTS.write_text(
        json.dumps(
            {
                "benchmark": __doc__.splitlines()[0],
                "cpu_count": os.cpu_count(),
                "rows": clean,
                "index_machines": machines,
                "index_cross_run": cross,
            },
            indent=1,
        )
        + "\n"
    )
    print(f"wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
