"""``gearml predict`` / ``python -m gearml.predict``: apply an exported classifier to recordings.

``python -m gearml.predict REC [REC ...]`` takes files, folders and globs (CSV/.gz, text/zip, .npy, .npz,
.mat, .wav), loads the model once, cuts every recording into records of the model's length and prints
one line per record and a summary per recording; ``--json`` prints one JSON object per record
(``file``, ``record``, ``start_s``, ``label``, ``damage_level``, ``probabilities``) per line.
Channels are taken by name (``--channel-map`` to map them explicitly; by position only for models with
unnamed channels), and the output says how. ``--model``: a model URI (``models:/<name>@champion``,
``runs:/<id>/model``, ``models:/m-...``) or a model folder; default ``models:/<--model-name>@champion``
in the tracking store (never created). Conditions of the recordings: ``--speed-rpm``/``--speed-hz``,
``--load-nm``/``--load-percent``/``--load-class``; ``--baseline`` healthy recordings of the same machine
for baseline-mode models. A model with a damage index (component signatures against the healthy
baseline) adds per record the index D, its healthy band, the state from the index alone, the severity and
the components outside their bands, per recording a trend in the order ``--order-by`` gives, and with
``--report DIR`` a report (figures and a page); ``--allow-interpolated-baseline`` assesses a record whose
condition has no healthy reference against an interpolated one (marked) instead of refusing it.
"""

from __future__ import annotations

import argparse
import json
import sys

from gearml.conditions import LOAD_CONDITIONS, OPERATING_CONDITIONS, option

DEFAULT_MODEL_NAME = "gearml-default"


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recordings", nargs="+", help="recording files, folders or globs")
    parser.add_argument(
        "--fs-hz",
        type=float,
        default=None,
        help="sampling rate of the recordings in Hz (needed unless every file states its own: a time "
        "column, WAV, .npz/.mat with fs_hz; never assumed to be the model's)",
    )
    parser.add_argument("--fs", type=float, dest="fs_hz", default=None, help=argparse.SUPPRESS)
    parser.add_argument(
        "--model", default=None, help="model URI or model folder (default: models:/<--model-name>@champion)"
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
    speed = parser.add_mutually_exclusive_group()
    speed.add_argument(
        "--speed-rpm", type=float, default=None, help="input shaft speed of the recordings, rpm"
    )
    speed.add_argument("--speed-hz", type=float, default=None, help="input shaft speed of the recordings, Hz")
    load = parser.add_mutually_exclusive_group()
    load.add_argument("--load-nm", type=float, default=None, help="load torque of the recordings, N·m")
    load.add_argument("--load-percent", type=float, default=None, help="load of the recordings, %%")
    load.add_argument("--load-class", default=None, help="load of the recordings as a category, e.g. high")
    parser.add_argument(
        "--baseline",
        nargs="+",
        default=None,
        metavar="HEALTHY_RECORDINGS",
        help="healthy recordings of the same machine at the same conditions (baseline-mode models)",
    )
    parser.add_argument(
        "--channel-map",
        default=None,
        help="model_channel=column pairs (a column name or 0-based index), comma separated, e.g. "
        "input_accel=0,output_accel=1,tach=2",
    )
    parser.add_argument(
        "--allow-out-of-range",
        action="store_true",
        help="assess records unlike the training data too (marked in_training_range false) instead of "
        "refusing them",
    )
    parser.add_argument(
        "--gearbox",
        default=None,
        metavar="MACHINE_FILE",
        help="machine (or gearbox) file of the recordings' machine: its rated_torque_nm converts a load "
        "given in another unit than the model's (--load-percent for a model trained in N·m, or back)",
    )
    parser.add_argument(
        "--sample-scale",
        default=None,
        help="the physical value of one count of integer samples (WAV PCM, integer .npy/.npz/.mat) in the "
        "model's units, e.g. 9.81/32768 when full scale is 1 g in m/s²",
    )
    parser.add_argument(
        "--max-memory-gb",
        type=float,
        default=None,
        help="memory the run may hold in samples and records, GiB (default $GEARML_MAX_MEMORY_GB or 4)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object per record on stdout")
    _index_options(parser)


def _index_options(parser: argparse.ArgumentParser) -> None:
    """The damage index's options (models with one)."""
    parser.add_argument(
        "--report",
        default=None,
        metavar="DIR",
        help="write the damage index's report to DIR: figures (index against the healthy band, trend, "
        "components, spectrum around the moved orders), report.html and report.md",
    )
    parser.add_argument(
        "--order-by",
        default="name",
        help="order of the recordings in the trend: mtime (file time), name (default), or a column of "
        "--manifest",
    )
    parser.add_argument(
        "--manifest", default=None, help="CSV with a 'file' column and the --order-by column (e.g. a date)"
    )
    parser.add_argument(
        "--allow-interpolated-baseline",
        action="store_true",
        help="assess a record whose condition has no healthy reference against references interpolated "
        "between neighbouring conditions (marked baseline=interpolated) instead of refusing it",
    )


def conditions_of(args: argparse.Namespace) -> dict:
    """The recordings' condition from the options (speed in rpm)."""
    conditions = {}
    if args.speed_rpm is not None or args.speed_hz is not None:
        conditions["speed_rpm"] = args.speed_rpm if args.speed_rpm is not None else 60.0 * args.speed_hz
    for name in LOAD_CONDITIONS:
        if getattr(args, name) is not None:
            conditions[name] = getattr(args, name)
    return conditions


def model_uri(args: argparse.Namespace) -> str:
    from gearml.errors import InputError

    for name, value in (("--model", args.model), ("--model-name", args.model_name)):
        if value is not None and not value.strip():  # never silently the default champion
            raise InputError(f"{name} is empty: give a model folder or URI, or leave {name} out")
    return args.model or f"models:/{args.model_name}@champion"


def run(args: argparse.Namespace) -> int:
    import warnings

    import pandas as pd

    from gearml.datasets.budget import memory_budget
    from gearml.datasets.readers import check_sample_scale
    from gearml.errors import InputError, MissingConditionError, UnreadConditionError
    from gearml.learning.apply import assess_recordings, parse_channel_map
    from gearml.learning.condition_checks import machine_rated_torque_nm, resolve_conditions
    from gearml.tracking.loading import load_model

    uri = model_uri(args)
    channel_map = parse_channel_map(args.channel_map)
    budget, scale = memory_budget(args.max_memory_gb), check_sample_scale(args.sample_scale)  # before loading
    rated = None if args.gearbox is None else machine_rated_torque_nm(args.gearbox)
    model = load_model(uri, tracking_uri=args.tracking_uri)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            conditions, converted = resolve_conditions(model, conditions_of(args), rated)
            if rated is not None and not converted:
                raise InputError(_unused_gearbox(args.gearbox, model, conditions))
            if converted:
                print(f"{uri}: note: {converted}", file=sys.stderr)
            result = assess_recordings(
                args.recordings,
                model,
                fs_hz=args.fs_hz,
                overlap=args.overlap,
                conditions=conditions,
                baseline=args.baseline,
                channel_map=channel_map,
                allow_out_of_range=args.allow_out_of_range,
                sample_scale=scale,
                budget=budget,
                rated_torque_nm=rated,
                interpolate_baseline=args.allow_interpolated_baseline,
                order_by=args.order_by,
                manifest=args.manifest,
                report_dir=args.report,
            )
        except MissingConditionError as exc:
            raise MissingConditionError(f"{exc}{_condition_hint(exc.columns)}", exc.columns) from exc
        except UnreadConditionError as exc:
            given = [_given_option(c, args) for c in exc.columns]
            hint = f" (on the command line: leave out {' and '.join(given)})"
            raise UnreadConditionError(f"{exc}{hint}", exc.columns, exc.read) from exc
    if model.envelope is None:
        print(
            f"{uri}: note: saved without a training envelope: records unlike the training data were not "
            "checked (a model trained by gearml train has one)",
            file=sys.stderr,
        )
    if args.json:
        for item in result.to_records():
            print(json.dumps(item))
        return 0
    table = result.table.rename(columns=lambda c: c.replace("proba_", "p_"))
    print(f"model {uri}: {len(table)} records of {model.record_length} samples at {model.fs_hz:g} Hz")
    for file, note in result.channel_notes.items():
        print(f"  {file}: {note}")
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
        print("\nsummary:")
        print(result.summary().to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    _print_index(result)
    return 0


def _unused_gearbox(path: str, model, conditions: dict) -> str:
    """Why ``--gearbox`` would change nothing: it only converts a load given in another unit."""
    from gearml.conditions import NUMERIC_LOADS

    if not any(c in model.conditions_read() for c in NUMERIC_LOADS):
        why = "the model reads no load"
    else:
        given = [c for c in NUMERIC_LOADS if c in conditions]
        why = f"the load is given in the model's unit ({option(given[0])})" if given else "no load is given"
    return (
        f"--gearbox {path}: the machine file only converts a load given in another unit than the "
        f"model's, and {why}, so it would change nothing; leave --gearbox out"
    )


def _print_index(result) -> None:
    """The damage index's part of the output: the healthy band and the recordings' trend, the report."""
    import pandas as pd

    if result.index is None:
        return
    t = result.index.thresholds
    print(
        f"\ndamage index D against the machine's healthy baseline at the same condition, in healthy widths; "
        f"healthy band D <= {t.healthy_band:.2f} (fitted on {', '.join(t.fitted_on) or 'other machines'})"
    )
    trend = result.trend().drop(columns=["min_index", "max_index"])
    with pd.option_context("display.width", 200, "display.max_columns", 30, "display.max_colwidth", 60):
        print(trend.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    if result.report is not None:
        print(f"report: {result.report}")


def _given_option(column: str, args: argparse.Namespace) -> str:
    """The option that gave the condition ``column``."""
    if column == "speed_rpm" and args.speed_hz is not None:
        return "--speed-hz"
    return option(column) if column in OPERATING_CONDITIONS else column


def _condition_hint(columns: tuple[str, ...]) -> str:
    """The command-line options giving the condition ``columns`` a model asked for (any one of them)."""
    hints = list(
        dict.fromkeys(
            "--speed-rpm or --speed-hz" if c == "speed_rpm" else option(c)
            for c in columns
            if c in OPERATING_CONDITIONS
        )
    )
    return f" (on the command line: {' or '.join(hints)})" if hints else ""


def main(argv: list[str] | None = None) -> int:
    from gearml.cli import run_command

    return run_command(
        "predict", list(sys.argv[1:] if argv is None else argv), prog="python -m gearml.predict"
    )
