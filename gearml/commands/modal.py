"""``gearml modal``: natural frequencies and mode kinds of a machine file, a lumped gear-set file or a
preset.

    gearml modal experiments/machines/phm09_spur.toml [--damage input_32t:missing]
    gearml modal experiments/gearsets/lin_parker_1999_3p.toml      # a lumped gear-set file
    gearml modal --preset lin-parker-1999 --planets 4 --json
"""

from __future__ import annotations

import argparse


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "gearset_file",
        nargs="?",
        help="machine TOML file or lumped gear-set TOML file (docs/physics.md section 7)",
    )
    parser.add_argument("--preset", choices=("lin-parker-1999", "paper"), help="built-in gear set")
    parser.add_argument(
        "--planets", type=int, default=None, help="planets of the lin-parker-1999 preset (default 3)"
    )
    parser.add_argument(
        "--crack-level",
        type=float,
        default=None,
        help="paper preset: sun-2 crack level (fraction, default 0)",
    )
    parser.add_argument(
        "--damage",
        default=None,
        metavar="SPEC",
        help="machine file: damage at mean mesh stiffness (GEAR:crack=LEVEL, GEAR:chip=LEVEL, GEAR:missing, "
        "several joined by ',')",
    )
    parser.add_argument(
        "--json", action="store_true", help="print only a JSON list (frequency_hz, multiplicity, kind)"
    )
    parser.add_argument(
        "--rel-tol", type=float, default=1e-5, help="relative tolerance merging repeated roots"
    )


def build_gearset(args: argparse.Namespace):
    from gearml.configfile import read_file
    from gearml.errors import UsageError
    from gearml.physics.damage import parse_damage
    from gearml.physics.gearset import gearset_from_dict
    from gearml.physics.machine import machine_from_dict
    from gearml.physics.presets import lin_parker_1999, paper_gearset

    if (args.preset is None) == (args.gearset_file is None):
        raise UsageError(
            "give exactly one of --preset or a gear-set TOML file (a machine or a lumped gear-set file)"
        )
    applies = {
        "--planets": args.preset == "lin-parker-1999",
        "--crack-level": args.preset == "paper",
        "--damage": args.gearset_file is not None,
    }
    given = {
        "--planets": args.planets is not None,
        "--crack-level": args.crack_level is not None,
        "--damage": args.damage is not None,
    }
    unused = [option for option in applies if given[option] and not applies[option]]
    if unused:
        target = f"--preset {args.preset}" if args.preset else "a gear-set file"
        raise UsageError(f"{', '.join(unused)} does not apply to {target}")
    if args.gearset_file:
        data = read_file(args.gearset_file)
        if "bodies" in data:  # the lumped gear-set format
            if args.damage is not None:
                raise UsageError(
                    "--damage needs a machine file (a lumped gear-set file has no tooth geometry)"
                )
            return gearset_from_dict(data, str(args.gearset_file))
        machine = machine_from_dict(data, str(args.gearset_file))
        return machine.gearset(parse_damage(args.damage) if args.damage else ())
    if args.preset == "lin-parker-1999":
        return lin_parker_1999(3 if args.planets is None else args.planets)
    return paper_gearset(0.0 if args.crack_level is None else args.crack_level)


def run(args: argparse.Namespace) -> int:
    from gearml.errors import InputError
    from gearml.physics.modal import modal_analysis

    if not 0 < args.rel_tol < 1:  # NaN or -1 would merge no repeated root, 2 would merge them all
        raise InputError(f"--rel-tol must be a fraction in (0, 1), got {args.rel_tol:g}")
    gearset = build_gearset(args)
    result = modal_analysis(gearset, rel_tol=args.rel_tol)
    if args.json:
        print(result.to_json())
        return 0
    print(f"{gearset.name}: {gearset.n_dof} DOF, {len(result.groups)} distinct natural frequencies")
    print(f"{'frequency (Hz)':>15}  {'mult.':>5}  kind")
    for g in result.groups:
        print(f"{g.frequency_hz:15.2f}  {g.multiplicity:5d}  {g.kind}")
    return 0
