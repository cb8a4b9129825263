"""``gearml train`` / ``python -m gearml.train``: run an experiment and log every model to MLflow.

With no arguments runs ``experiments/default.toml`` on the default simulated dataset (generated into
``datasets/default/`` on first use, reused afterwards), one MLflow run per model in
``mlruns/mlflow.db`` (``--tracking-uri`` or ``MLFLOW_TRACKING_URI`` to change it); the best run's model
is registered and given the alias ``champion``, unless the current champion was trained on the same
data and is better on the primary scheme (a partial rerun with ``--models`` keeps it), or was trained on
other data or evaluation (another dataset, its content changed, other schemes: ``--replace-champion``
moves it anyway). Prints one line
per model and the champion, or with ``--json`` one JSON object per run (model, run id, mode, metrics
by scheme, champion flag).
"""

from __future__ import annotations

import argparse
import json
import sys

from gearml.learning.schema import DEFAULT_CONFIG


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config", default=str(DEFAULT_CONFIG), help="experiment TOML (default: experiments/default.toml)"
    )
    parser.add_argument(
        "--tracking-uri",
        default=None,
        help="MLflow tracking URI (default: $MLFLOW_TRACKING_URI, else sqlite:///mlruns/mlflow.db)",
    )
    parser.add_argument("--datasets-dir", default=None, help="folder of the datasets (default: ./datasets)")
    parser.add_argument(
        "--data",
        default=None,
        help="recordings folder for an importing experiment (replaces [dataset.import] path)",
    )
    parser.add_argument("--gearbox", default=None, help="gearbox file (replaces [features] gearbox)")
    parser.add_argument("--models", nargs="+", default=None, help="train only these models (run names)")
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="threads generating the dataset (default: all cores) and processes training models (default: 2)",
    )
    parser.add_argument(
        "--replace-champion",
        action="store_true",
        help="give the alias champion to this run's best model even when the current champion was trained "
        "on other data or evaluated otherwise (by default it stays)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--json", action="store_true", help="print one JSON object per run on stdout")


def run(args: argparse.Namespace) -> int:
    from gearml.learning.schema import load_experiment
    from gearml.train import train

    config = load_experiment(  # checked against its data before any work
        args.config, gearbox=args.gearbox, datasets_dir=args.datasets_dir, data_dir=args.data
    )

    def on_run(model, run):
        if not args.json and args.no_progress:
            print(f"{model.label}: {_scores(config, model)} (run {run.run_id})", file=sys.stderr)

    result, tracked = train(
        config,
        tracking_uri=args.tracking_uri,
        datasets_dir=args.datasets_dir,
        data_dir=args.data,
        models=args.models,
        workers=args.workers,
        progress=not args.no_progress,
        on_run=on_run,
        replace_champion=args.replace_champion,
    )
    if args.json:
        for model in result.models:
            print(json.dumps(run_record(result, model, tracked)))
    else:
        print_summary(result, tracked)
    return 0


def _scores(config, model) -> str:
    m = model.metrics()
    return ", ".join(f"{s} {m[f'{s}_accuracy']:.3f}" for s in config.model_schemes(model.spec))


def run_record(result, model, tracked) -> dict:
    """The ``--json`` object of one run."""
    run = tracked.run_of(model.label)
    metrics = {}
    for scheme, evaluation in model.evaluations.items():
        metrics[scheme] = {
            "accuracy": evaluation.mean_accuracy,
            "mae_levels": evaluation.mean_mae_levels,
            "recall": dict(zip(evaluation.class_names, map(float, evaluation.recall), strict=True)),
            "folds": {f.name: {"accuracy": f.accuracy, "mae_levels": f.mae_levels} for f in evaluation.folds},
        }
    return {
        "experiment": result.config.name,
        "model": model.label,
        "run_id": run.run_id,
        "model_uri": run.model_uri,
        "mode": model.mode,
        "metrics": metrics,
        "seconds": model.seconds,
        "champion": tracked.champion is not None and tracked.champion.run_id == run.run_id,
    }


def print_summary(result, tracked, file=None) -> None:
    import pandas as pd

    from gearml.tracking.runs import ui_link

    file = file or sys.stdout
    frame = result.to_dataframe()
    frame.insert(1, "run_id", [tracked.run_of(m).run_id for m in frame["model"]])
    if tracked.kept_champion is not None:  # the alias stayed on an earlier run
        frame = frame.rename(columns={"champion": "best"})
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        print(frame.to_string(index=False, float_format=lambda v: f"{v:.3f}"), file=file)
    for model in result.models:  # the damage index's label-free assessment, for the models with one
        if getattr(model, "label_free", None) is not None:
            print(f"\n{model.label}: " + "\n".join(model.label_free.summary_lines()), file=file)
    best = result.champion
    accuracy = best.metrics().get(f"{result.primary}_accuracy", float("nan"))
    kept = tracked.kept_champion
    if kept is None:
        verdict = (
            f"\nchampion: {best.label} (run {tracked.champion.run_id}), {result.primary} accuracy "
            f"{accuracy:.3f}; registered as models:/{tracked.registered_model}@champion "
            f"(version {tracked.registered_version})"
        )
    elif kept.get("why") == "other data":
        verdict = (
            f"\nbest of this run: {best.label} (run {tracked.best.run_id}), {result.primary} accuracy "
            f"{accuracy:.3f}, registered as version {tracked.registered_version}; the champion stays "
            f"version {kept['version']} ({kept['model']}, run {kept['run_id']}), trained on other data or "
            f"evaluated otherwise ({kept['differs']}): models:/{tracked.registered_model}@champion; "
            "--replace-champion moves it"
        )
    else:
        verdict = (
            f"\nbest of this run: {best.label} (run {tracked.best.run_id}), {result.primary} accuracy "
            f"{accuracy:.3f}, registered as version {tracked.registered_version}; the champion stays "
            f"version {kept['version']} ({kept['model']}, run {kept['run_id']}, accuracy "
            f"{kept['accuracy']:.3f} on the same data): models:/{tracked.registered_model}@champion"
        )
    print(
        f"{verdict}\n"
        f"dataset {result.dataset_name!r} ({result.dataset_path}): {result.n_records} records of "
        f"{result.n_recordings} recordings\n"
        f"experiment {result.config.name!r} in {tracked.tracking_uri}; {result.seconds:.0f} s\n"
        f"compare the runs: mlflow ui --backend-store-uri {tracked.tracking_uri}\n"
        f"  then open {ui_link(tracked)}",
        file=file,
    )


def main(argv: list[str] | None = None) -> int:
    from gearml.cli import run_command

    return run_command("train", list(sys.argv[1:] if argv is None else argv), prog="python -m gearml.train")
