"""``gearml simulate``: time response of a machine file (default: the paper preset), signals + plots.

    gearml simulate --crack-level 0 0.3 0.5 0.7 --load-nm 500          # the paper preset, sun-2 cracks
    gearml simulate experiments/machines/phm09_spur.toml --damage healthy input_32t:chip=0.5 \
        output_80t:missing
    gearml simulate MACHINE --damage "stage2_sun:crack=0.3,stage1_ring:chip=0.2"   # two damages in one run
    gearml simulate MACHINE --damage healthy GEAR:crack=0.4 --tolerance 0.01 --snr-db 20 --seed 7   # like a
        # dataset's recordings: a build scatter and noise (the tachometer channel stays clean)
"""

from __future__ import annotations

import argparse
import json
import math
import warnings
from pathlib import Path

PAPER_SPEED_RPM, PAPER_LOAD_NM = 700.0, 500.0


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "machine", nargs="?", type=Path, help="machine TOML file (docs/physics.md section 7; default: paper)"
    )
    parser.add_argument(
        "--damage",
        nargs="+",
        default=None,
        metavar="SPEC",
        help="one simulation per SPEC: healthy, GEAR:crack=LEVEL, GEAR:chip=LEVEL, GEAR:missing, or several "
        "joined by ',' (a planet of set i: <planet gear>_<i>); default healthy",
    )
    parser.add_argument(
        "--crack-level",
        type=float,
        nargs="+",
        default=None,
        help="the paper preset's sun-2 crack level(s), fractions (e.g. 0 0.3 0.5 0.7; default 0)",
    )
    parser.add_argument(
        "--speed-rpm", type=float, default=None, help="input speed, rpm (default: the file's nominal, 700)"
    )
    parser.add_argument(
        "--load-nm", type=float, default=None, help="load torque, N·m (default: the file's nominal, 500)"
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
    parser.add_argument(
        "--seed", type=int, default=None, help="random mesh phase, build scatter and noise (default: none)"
    )
    parser.add_argument(
        "--tolerance",
        type=float,
        default=0.0,
        help="build scatter as in a dataset's [scatter] tolerance_fraction: relative std of masses, "
        "supports, couplings and mesh damping (default 0: the nominal machine)",
    )
    parser.add_argument(
        "--snr-db",
        type=float,
        default=math.inf,
        help="white noise added to every vibration channel at this SNR, dB (default inf: none)",
    )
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


def _number(value: float) -> str:
    """A value to 10 significant digits, an exponent's ``+`` left out."""
    return f"{value:.10g}".replace("+", "")


def file_stem(crack_level: float, load_nm: float, speed_rpm: float) -> str:
    """``sim_crack<percent>_<load>nm_<speed>rpm``: the percentage as two digits when whole, else to 10
    significant digits (so do the load and speed; an exponent's ``+`` is left out)."""
    percent = crack_level * 100.0
    shown = f"{round(percent):02d}" if abs(percent - round(percent)) < 1e-9 else _number(percent)
    return f"sim_crack{shown}_{_number(load_nm)}nm_{_number(speed_rpm)}rpm"


def damage_stem(damage, load_nm: float, speed_rpm: float) -> str:
    """``sim_<gear>-<kind><percent>[__...]_<load>nm_<speed>rpm`` (``sim_healthy_...`` without damage;
    :func:`gearml.physics.damage.damage_name`)."""
    from gearml.physics.damage import damage_name

    return f"sim_{damage_name(damage)}_{_number(load_nm)}nm_{_number(speed_rpm)}rpm"


def _runs(args):
    """[(label, the summary's damage or crack level, gear set, file stem)], the machine, speed, load."""
    from gearml.errors import UsageError
    from gearml.physics.damage import check_damage, parse_damage
    from gearml.physics.presets import check_crack_level, paper_gearset, paper_machine

    if args.crack_level is not None and (args.machine is not None or args.damage is not None):
        raise UsageError(
            "--crack-level is the paper preset's sun-2 crack; with a machine file or --damage give "
            "--damage GEAR:crack=LEVEL"
        )
    if args.machine is None and args.damage is None:  # the paper preset, by crack level
        speed = PAPER_SPEED_RPM if args.speed_rpm is None else args.speed_rpm
        load = PAPER_LOAD_NM if args.load_nm is None else args.load_nm
        levels = args.crack_level or [0.0]
        for level in levels:  # every level before the first simulation
            check_crack_level(level)
        runs = []
        for c in levels:
            runs.append((f"crack {c:.0%}", {"crack_level": c}, paper_gearset(c), file_stem(c, load, speed)))
        return runs, paper_machine(), speed, load
    if args.machine is None:
        machine = paper_machine()
        speed = PAPER_SPEED_RPM if args.speed_rpm is None else args.speed_rpm
        load = PAPER_LOAD_NM if args.load_nm is None else args.load_nm
    else:
        from gearml.physics.machine import load_machine

        machine = load_machine(args.machine)
        gb = machine.gearbox
        speed = args.speed_rpm
        if speed is None:
            speed = machine.nominal_speed_rpm or 0.5 * (gb.speed_min_rpm + gb.speed_max_rpm)
        load = args.load_nm if args.load_nm is not None else (machine.nominal_load_nm or 0.0)
        gb.check_speed(speed)
    specs = [parse_damage(text) for text in (args.damage or ["healthy"])]
    for damage in specs:
        for d in damage:
            check_damage(machine, d)
    runs = []
    for damage in specs:
        label = ", ".join(d.label for d in damage) or "healthy"
        gs = machine.gearset(damage)
        runs.append((label, {"damage": label}, gs, damage_stem(damage, load, speed)))
    return runs, machine, speed, load


def _scattered(runs, args):
    """The runs with the build scatter of ``--tolerance`` (:func:`gearml.datasets.generation.perturb_gearset`)
    and each run's generator (scatter, then noise), drawn from ``--seed``."""
    import numpy as np

    from gearml.datasets.config import MIN_SNR_DB
    from gearml.datasets.generation import perturb_gearset
    from gearml.errors import InputError

    if not 0.0 <= args.tolerance < 0.2:
        raise InputError(f"--tolerance must be a fraction in [0, 0.2), got {args.tolerance!r}")
    if math.isnan(args.snr_db) or args.snr_db < MIN_SNR_DB or args.snr_db == -math.inf:
        raise InputError(f"--snr-db must be a number of dB >= {MIN_SNR_DB:g} or inf, got {args.snr_db!r}")
    rngs = [
        np.random.default_rng(np.random.SeedSequence(args.seed, spawn_key=(i,))) for i in range(len(runs))
    ]
    runs = [(label, what, perturb_gearset(gs, rng, args.tolerance), stem)
            for (label, what, gs, stem), rng in zip(runs, rngs, strict=True)]  # fmt: skip
    return runs, rngs


def run(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gearml.errors import InputError
    from gearml.paths import output_files, written_atomically
    from gearml.physics.simulate import (
        OperatingCondition,
        SimulationOptions,
        check_sampling,
        check_speed,
        choose_substeps,
        simulate,
    )
    from gearml.signals.noise import add_noise

    if not (math.isfinite(args.max_frequency_hz) and args.max_frequency_hz > 0):
        raise InputError(
            f"--max-frequency-hz must be a positive frequency in Hz, got {args.max_frequency_hz:g}"
        )
    runs, machine, speed, load = _runs(args)
    runs, rngs = _scattered(runs, args)
    condition = OperatingCondition(speed_rpm=speed, load_nm=load)
    options = SimulationOptions(
        fs_hz=args.fs_hz,
        duration_s=args.duration_s,
        transient_s=args.transient_s,
        seed=args.seed,
        allow_aliasing=args.allow_aliasing,
    )
    for _, _, gearset, _ in runs:  # every input checked before anything is written (simulate warns itself)
        check_sampling(gearset, condition, options)
        check_speed(gearset, condition, options)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            choose_substeps(gearset, condition, options)
    stems = [stem for *_, stem in runs]
    names = [f"{stem}{suffix}" for stem in stems for suffix in (f".{args.format}", ".png")]
    paths = output_files(args.out, [*names, "summary.json"], overwrite=args.overwrite)
    summary = []
    for (label, what, gearset, stem), rng in zip(runs, rngs, strict=True):
        result = simulate(gearset, condition, options)
        tachometer = result.tachometer_channel
        if math.isfinite(args.snr_db):
            for name, x in result.sensors.items():
                if name != tachometer:  # the tachometer's pulses stay clean, as in a dataset
                    result.sensors[name] = add_noise(x, args.snr_db, "white", rng)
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
        entry = {
            "machine": machine.name,
            **what,
            "speed_rpm": speed,
            "load_nm": load,
            "signal_file": str(signal_path),
            "plot": str(plot_path),
            "rms_m_per_s2": {
                name: float(x.std()) for name, x in result.sensors.items() if name != tachometer
            },
            "tachometer_channel": tachometer,
            "frequencies_hz": result.frequencies_hz,
            "stats": {k: v for k, v in result.stats.items() if isinstance(v, (int, float, str))},
        }
        if "sun2_accel" in result.sensors:
            entry["rms_sun2_accel_m_per_s2"] = float(result.sensors["sun2_accel"].std())
        summary.append(entry)
        print(
            f"{label}: {signal_path} ({result.stats['steps']} steps of "
            f"{result.stats['dt_s'] * 1e6:.2f} µs, {result.stats['wall_time_s']:.2f} s solver wall time)"
        )
    with written_atomically(paths["summary.json"]) as path:
        path.write_text(json.dumps(summary, indent=2))
    return 0
