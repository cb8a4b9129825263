"""``gearml sensitivity <dataset> --out DIR``: change-percentage table, ranking and the paper's figures.

Writes into ``--out``: ``change_percentage.csv`` (per condition and damage level, percent),
``mean_change_percentage.csv`` (averaged over conditions, percent), ``ranking.csv`` (the change columns
in percent, ``change_at_max_percent`` and ``change_at_early_percent``; slopes are % per % of level),
``fig7_change_percentage.png`` and, for recordings (no crack level) or with ``--boxes``,
``fig11_boxplots.png``; prints the mean table and the ranking.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", help="dataset name (under $GEARML_DATASETS_DIR or ./datasets) or folder")
    parser.add_argument("--out", required=True, type=Path, help="output folder (created)")
    parser.add_argument(
        "--channels",
        default=None,
        help="channels to read, comma separated (default sun2_accel if present, else all; the dataset's "
        "tachometer is read too, for the speed, and not described)",
    )
    parser.add_argument(
        "--channel", action="append", default=None, dest="channel_list", help=argparse.SUPPRESS
    )
    sets = feature_sets_here()
    parser.add_argument(
        "--features",
        default="paper",
        choices=list(sets),
        help="the feature set: "
        + "; ".join(f"{name!r}: {text}" for name, text in sets.items())
        + " (a set with the classical indicators takes the paper's sun gear s2 at each record's speed_rpm: "
        "simulated paper-preset datasets)",
    )
    parser.add_argument("--spectrum", default="amplitude", choices=("amplitude", "power"))
    parser.add_argument("--window", default="boxcar", help="scipy window name for the spectrum")
    parser.add_argument(
        "--boxes", action="store_true", help="also draw the Fig. 11 box plots for simulations"
    )
    parser.add_argument("--datasets-dir", default=None, help="folder holding the datasets")
    parser.add_argument("--overwrite", action="store_true", help="replace output files that exist in --out")


def feature_sets_here() -> dict[str, str]:
    """The feature sets this command offers (those needing no gearbox file), each with its description."""
    from gearml.features.families import family_class, feature_sets
    from gearml.features.families.base import GEARBOX

    return {
        name: family_class(name).description if families == (name,) else " + ".join(families)
        for name, families in feature_sets().items()
        if not any(GEARBOX in family_class(f).reads() for f in families)
    }


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from gearml.datasets import load
    from gearml.errors import InputError
    from gearml.features import feature_frame
    from gearml.features.families import family_class, feature_sets
    from gearml.features.families.base import GEAR
    from gearml.features.sensitivity import (
        FIG11_FEATURES,
        default_level_column,
        sensitivity_analysis,
        short_names,
    )
    from gearml.paths import output_files, written_atomically

    dataset = load(args.dataset, datasets_dir=args.datasets_dir)
    listed = [c.strip() for c in args.channels.split(",") if c.strip()] if args.channels else []
    channels = listed + list(args.channel_list or []) or (
        ["sun2_accel"] if "sun2_accel" in dataset.channels else list(dataset.channels)
    )
    unknown = [c for c in channels if c not in dataset.channels]
    if unknown:
        raise InputError(f"--channels {unknown} not in dataset {dataset.name!r} ({list(dataset.channels)})")
    gear = None
    if any(GEAR in family_class(f).reads() for f in feature_sets()[args.features]):
        from gearml.features import GearSpec

        if dataset.metadata["speed_rpm"].isna().any():
            raise InputError(
                f"--features {args.features} needs a speed_rpm on every record (TSA of the paper's sun 2)"
            )
        gear = GearSpec.paper_sun2
    simulated = default_level_column(dataset.metadata) == "crack_level"  # the analysis' level column
    written = [
        "change_percentage.csv",
        "mean_change_percentage.csv",
        "ranking.csv",
        "fig7_change_percentage.png",
    ]
    written += ["fig11_boxplots.png"] if not simulated or args.boxes else []
    paths = output_files(args.out, written, overwrite=args.overwrite)  # before the features are computed
    frame = feature_frame(
        dataset,
        channels,
        args.features,
        gear=gear,
        spectrum=args.spectrum,
        window=args.window,
        on_invalid="nan",
    )
    result = sensitivity_analysis(frame)
    mean = 100.0 * result.mean_change()
    ranking = result.ranking.assign(
        change_at_max=100.0 * result.ranking["change_at_max"],
        change_at_early=100.0 * result.ranking["change_at_early"],
    ).rename(columns={"change_at_max": "change_at_max_percent", "change_at_early": "change_at_early_percent"})
    tables = {
        "change_percentage.csv": 100.0 * result.to_dataframe(),
        "mean_change_percentage.csv": mean,
        "ranking.csv": ranking,
    }
    for name, table in tables.items():
        with written_atomically(paths[name]) as path:
            table.to_csv(path)
    figures = {"fig7_change_percentage.png": result.plot}
    if "fig11_boxplots.png" in paths:
        figures["fig11_boxplots.png"] = lambda: result.plot_boxes(FIG11_FEATURES)
    for name, draw in figures.items():
        fig = draw()
        with written_atomically(paths[name]) as path:
            fig.savefig(path, dpi=120)
        plt.close(fig)
    with pd.option_context("display.width", 200, "display.max_columns", 50, "display.precision", 1):
        print(
            f"dataset {dataset.name!r}: {len(frame)} records, channels {channels}, "
            f"level column {result.level_column!r}, conditions {list(result.condition_columns)}"
        )
        print("\nchange percentage (%) against the healthy state, averaged over conditions:")
        print(mean.rename(columns=short_names(mean.columns)).round(2).to_string())
        per = (
            "% change per % of crack" if result.level_column == "crack_level" else "fraction per damage level"
        )
        print(f"\nsensitivity ranking (changes in %; slopes in {per}):")
        print(ranking.to_string(float_format=lambda v: f"{v:.3g}"))
    print(f"\nwrote {', '.join(written)} to {args.out}")
    return 0
