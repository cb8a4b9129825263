"""``gearml stiffness``: mean sun2-planet mesh stiffness of the paper preset per crack level, beside
the paper's values, and a Fig. 2-style plot (stiffness vs sun-2 angle for every crack level); with
``--damage``, the stiffness of the meshes a damage changes on any machine file.

    gearml stiffness                 # table on stdout, figure in results/stiffness/
    gearml stiffness --json          # only the JSON list on stdout (crack_level, mean_stiffness, paper)
    gearml stiffness --out figs/     # choose the figure folder
    gearml stiffness experiments/machines/phm09_spur.toml --damage output_80t:missing   # damaged meshes
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from gearml.errors import InputError
from gearml.paths import output_files, written_atomically

FIGURE_NAME = "stiffness_vs_sun_angle.png"
DAMAGE_FIGURE_NAME = "damaged_mesh_stiffness.png"


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "machine", nargs="?", type=Path, help="machine TOML file for --damage (default: the paper's set)"
    )
    parser.add_argument(
        "--damage",
        default=None,
        metavar="SPEC",
        help="GEAR:crack=LEVEL, GEAR:chip=LEVEL or GEAR:missing (several: ','): the meshes it changes",
    )
    parser.add_argument("--json", action="store_true", help="print only the table as a JSON list on stdout")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results/stiffness"),
        help="folder for the figure (default: results/stiffness)",
    )
    parser.add_argument("--no-plot", action="store_true", help="do not write the figure")
    parser.add_argument("--overwrite", action="store_true", help="replace the figure if it exists in --out")
    parser.add_argument(
        "--points-per-cycle",
        type=int,
        default=400,
        help="phase samples per mesh cycle of the plotted curves (default 400)",
    )


def stiffness_table() -> list[dict[str, float]]:
    """Rows ``{"crack_level", "mean_stiffness", "paper", "relative_error"}`` for the paper levels."""
    from gearml.physics.paper_design import PAPER_CRACK_LEVELS, paper_design

    frame = paper_design().comparison(PAPER_CRACK_LEVELS)
    return [{k: float(v) for k, v in row.items()} for row in frame.to_dict("records")]


def plot_figure(path: Path, points_per_cycle: int = 400) -> Path:
    """Write the Fig. 2-style plot: sun2-planet stiffness vs sun-2 angle (relative to the carrier)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gearml.physics.paper_design import PAPER_CRACK_LEVELS, paper_design

    design = paper_design()
    z = design.sun2_teeth
    phase = np.linspace(-1.0, 4.0, 5 * points_per_cycle + 1)
    angle_deg = phase * 360.0 / z
    fig, ax = plt.subplots(figsize=(8, 4.5))
    cmap = plt.get_cmap("viridis")
    for i, level in enumerate(PAPER_CRACK_LEVELS):
        table = design.mesh_tables(level, points_per_cycle)["sun2_planet"]
        ax.plot(
            angle_deg,
            table.at(phase) / 1e9,
            color=cmap(i / (len(PAPER_CRACK_LEVELS) - 1)),
            label=f"{level:.0%}",
        )
    eps = design.pairs["sun2_planet"].contact_ratio
    ax.axvspan(0.0, eps * 360.0 / z, color="0.9", zorder=0, label="cracked tooth in mesh")
    ax.set_xlabel("sun-2 angle relative to the carrier (deg)")
    ax.set_ylabel("sun2-planet mesh stiffness (1e9 N/m)")
    ax.set_title("Total mesh stiffness of the stage-2 sun-planet pair vs crack level")
    ax.legend(ncol=3, fontsize=8, title="crack level")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with written_atomically(path) as temporary:
        fig.savefig(temporary, dpi=130)
    plt.close(fig)
    return path


def damage_report(args: argparse.Namespace) -> int:
    """The meshes ``--damage`` changes on the machine: the mean over the damaged tooth's mesh duration
    (healthy, damaged, change) and the curves' figure."""
    from gearml.physics.damage import check_damage, damaged_mesh_stiffness, parse_damage
    from gearml.physics.machine import load_machine
    from gearml.physics.presets import paper_machine

    machine = paper_machine() if args.machine is None else load_machine(args.machine)
    damage = parse_damage(args.damage)
    if not damage:
        raise InputError(
            "--damage healthy changes no mesh: give GEAR:crack=LEVEL, GEAR:chip=LEVEL or GEAR:missing"
        )
    for d in damage:
        check_damage(machine, d)
    figure = None if args.no_plot else output_files(args.out, [DAMAGE_FIGURE_NAME], overwrite=args.overwrite)
    result = damaged_mesh_stiffness(machine, damage)
    rows = result.summary().to_dict("records")
    if args.json:
        print(json.dumps(rows))
    else:
        print(f"{machine.name}, {args.damage}: mean mesh stiffness over the damaged tooth's mesh duration")
        print(f"{'mesh':>24}  {'healthy (N/m)':>13}  {'damaged (N/m)':>13}  {'change':>8}")
        for r in rows:
            print(f"{r['mesh']:>24}  {r['healthy_mean_n_per_m']:>13.4e}  {r['damaged_mean_n_per_m']:>13.4e}  "
                  f"{r['change']:>+8.2%}")  # fmt: skip
    if figure is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig = result.plot()
        with written_atomically(figure[DAMAGE_FIGURE_NAME]) as temporary:
            fig.savefig(temporary, dpi=130)
        plt.close(fig)
        print(f"figure written to {figure[DAMAGE_FIGURE_NAME]}", file=sys.stderr if args.json else sys.stdout)
    return 0


def run(args: argparse.Namespace) -> int:
    if args.points_per_cycle < 8:
        raise InputError(f"--points-per-cycle must be >= 8, got {args.points_per_cycle}")
    if args.damage is not None:
        return damage_report(args)
    if args.machine is not None:
        raise InputError("a machine file goes with --damage GEAR:...; the table without it is the paper's")
    figure = None if args.no_plot else output_files(args.out, [FIGURE_NAME], overwrite=args.overwrite)
    rows = stiffness_table()
    if args.json:
        print(json.dumps([{k: r[k] for k in ("crack_level", "mean_stiffness", "paper")} for r in rows]))
    else:
        print("Mean sun2-planet mesh stiffness over the cracked tooth's mesh duration (paper preset)")
        print(f"{'crack level':>11}  {'model (N/m)':>12}  {'paper (N/m)':>12}  {'rel. error':>10}")
        for r in rows:
            print(
                f"{r['crack_level']:>11.0%}  {r['mean_stiffness']:>12.4e}  {r['paper']:>12.4e}  "
                f"{r['relative_error']:>+10.2%}"
            )
        worst = max(rows, key=lambda r: abs(r["relative_error"]))
        print(
            f"worst relative error: {worst['relative_error']:+.2%} at crack level {worst['crack_level']:.0%}"
        )
    if figure is not None:
        path = plot_figure(figure[FIGURE_NAME], args.points_per_cycle)
        print(f"figure written to {path}", file=sys.stderr if args.json else sys.stdout)
    return 0
