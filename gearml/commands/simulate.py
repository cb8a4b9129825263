"""``gearml simulate``: time response of the paper preset (or a gear-set file), signals + plots."""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--crack-level",
        type=float,
        nargs="+",
        default=[0.0],
        help="sun-2 crack level(s), fractions (e.g. 0 0.3 0.5 0.7; default 0)",
    )
    parser.add_argument(
        "--speed-rpm", type=float, default=700.0, help="input (sun 1) speed, rpm (default 700)"
    )
    parser.add_argument(
        "--load-nm", type=float, default=500.0, help="load torque on sun 2, N·m (default 500)"
    )
    parser.add_argument("--fs-hz", type=float, default=5120.0, help="output sampling rate, Hz (default 5120)")
    parser.add_argument("--fs", type=float, dest="fs_hz", help=argparse.SUPPRESS)  # hidden alias, one release
    parser.add_argument(
        "--allow-aliasing",
        action="store_true",
        help="allow --fs-hz below twice the mesh frequency (the mesh content then aliases)",
    )
    parser.add_argument("--duration-s", type=float, default=2.0, help="record length, s (default 2)")
    parser.add_argument(
        "--transient-s", type=float, default=0.2, help="discarded start-up transient, s (default 0.2)"
    )
    parser.add_argument("--seed", type=int, default=None, help="random mesh phase (default: none)")
    parser.add_argument(
        "--format", choices=("npz", "csv"), default="npz", help="signal file format (default npz)"
    )
    parser.add_argument("--dofs", action="store_true", help="also write every DOF (csv: wide table)")
    parser.add_argument(
        "--max-frequency-hz", type=float, default=1000.0, help="spectrum plot range, Hz (default 1000)"
    )
    parser.add_argument(
        "--out", type=Path, default=Path("simulation"), help="output folder (default simulation/)"
    )
    parser.add_argument("--overwrite", action="store_true", help="replace output files that exist in --out")


def file_stem(crack_level: float, load_nm: float, speed_rpm: float) -> str:
    """``sim_crack<percent>_<load>nm_<speed>rpm``: the percentage as two digits when whole, else to 10
    significant digits (so do the load and speed; an exponent's ``+`` is left out)."""
    percent = crack_level * 100.0
    shown = f"{round(percent):02d}" if abs(percent - round(percent)) < 1e-9 else f"{percent:.10g}"
    return f"sim_crack{shown}_{load_nm:.10g}nm_{speed_rpm:.10g}rpm".replace("+", "")


def run(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gearml.paths import output_files, written_atomically
    from gearml.physics.presets import check_crack_level, paper_gearset
    from gearml.physics.simulate import (
        OperatingCondition,
        SimulationOptions,
        check_sampling,
        choose_substeps,
        simulate,
    )

    condition = OperatingCondition(speed_rpm=args.speed_rpm, load_nm=args.load_nm)
    options = SimulationOptions(
        fs_hz=args.fs_hz,
        duration_s=args.duration_s,
        transient_s=args.transient_s,
        seed=args.seed,
        allow_aliasing=args.allow_aliasing,
    )
    for level in args.crack_level:  # every level before the first simulation
        check_crack_level(level)
    gearsets = [(c, paper_gearset(c)) for c in args.crack_level]
    for _, gearset in gearsets:  # every input checked before anything is written (simulate warns itself)
        check_sampling(gearset, condition, options)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            choose_substeps(gearset, condition, options)
    stems = [file_stem(c, args.load_nm, args.speed_rpm) for c, _ in gearsets]
    names = [f"{stem}{suffix}" for stem in stems for suffix in (f".{args.format}", ".png")]
    paths = output_files(args.out, [*names, "summary.json"], overwrite=args.overwrite)
    summary = []
    for (crack, gearset), stem in zip(gearsets, stems, strict=True):
        result = simulate(gearset, condition, options)
        signal_path, plot_path = paths[f"{stem}.{args.format}"], paths[f"{stem}.png"]
        with written_atomically(signal_path) as path:
            if args.format == "npz":
                result.save_npz(path)
            else:
                result.to_dataframe(dofs=args.dofs).to_csv(path, index=False)
        fig = result.plot(max_frequency_hz=args.max_frequency_hz)
        with written_atomically(plot_path) as path:
            fig.savefig(path, dpi=120)
        plt.close(fig)
        summary.append(
            {
                "crack_level": crack,
                "signal_file": str(signal_path),
                "plot": str(plot_path),
                "rms_sun2_accel_m_per_s2": float(result.sensors["sun2_accel"].std()),
                "frequencies_hz": result.frequencies_hz,
                "stats": {k: v for k, v in result.stats.items() if isinstance(v, (int, float, str))},
            }
        )
        print(
            f"crack {crack:.0%}: {signal_path} ({result.stats['steps']} steps of "
            f"{result.stats['dt_s'] * 1e6:.2f} µs, {result.stats['wall_time_s']:.2f} s solver wall time)"
        )
    with written_atomically(paths["summary.json"]) as path:
        path.write_text(json.dumps(summary, indent=2))
    return 0
