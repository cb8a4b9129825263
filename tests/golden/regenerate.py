"""Regenerate the golden regression files in ``tests/golden/`` (what they hold: README.md there).

    python tests/golden/regenerate.py                     # all three files
    python tests/golden/regenerate.py --only stiffness    # or: modal, section3 (repeatable)

Only after a deliberate change of the physics (or of the indicators / Eq. 7 for section3); then review
``git diff tests/golden/`` line by line and commit the files with the change that moved them. The tests
(``tests/test_stiffness.py``, ``tests/test_modal.py``, ``tests/test_sensitivity_paper.py``) compute the
same numbers with the functions below and compare them with these files.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

GOLDEN_DIR = Path(__file__).resolve().parent
REPO_ROOT = GOLDEN_DIR.parents[1]
AREAS = ("stiffness", "modal", "section3")
COMMAND = "python tests/golden/regenerate.py"
LIN_PARKER_PLANETS = (3, 4, 5)


def command(area: str) -> str:
    """The regeneration command of one golden file (named in every golden test's failure message)."""
    return f"{COMMAND} --only {area}"


def path(area: str) -> Path:
    return GOLDEN_DIR / f"{area}.json"


def load(area: str) -> dict:
    """The committed golden file of ``area``."""
    if area not in AREAS:
        raise ValueError(f"area must be one of {AREAS}, got {area!r}")
    return json.loads(path(area).read_text(encoding="utf-8"))


# --------------------------------------------------------------------------------------- computations
def stiffness_golden() -> dict:
    """The paper table: mean sun2-planet mesh stiffness over the cracked tooth's mesh duration per crack
    level (``paper_design().comparison()``, what ``gearml stiffness --json`` prints), the paper's value
    beside."""
    from gearml.physics.paper_design import PAPER_CRACK_LEVELS, paper_design

    table = paper_design().comparison(PAPER_CRACK_LEVELS)
    rows = [
        {
            "crack_level": float(r.crack_level),
            "mean_stiffness_n_per_m": float(r.mean_stiffness),
            "paper_n_per_m": float(r.paper),
            "relative_error": float(r.relative_error),
        }
        for r in table.itertuples()
    ]
    return {
        "what": "mean sun2-planet mesh stiffness (N/m) per crack level (paper preset), the paper's beside",
        "computed_by": "gearml.physics.paper_design.paper_design().comparison(PAPER_CRACK_LEVELS)",
        "cli": "gearml stiffness --json",
        "regenerate": command("stiffness"),
        "rows": rows,
    }


def modal_tables() -> dict[str, list[dict]]:
    """Natural frequencies (Hz), multiplicities and kinds: ``modal_analysis`` at the CLI's defaults of
    ``lin_parker_1999(N)`` for N = 3, 4, 5 and of ``paper_gearset(0.0)``."""
    from gearml.physics.modal import modal_analysis
    from gearml.physics.presets import lin_parker_1999, paper_gearset

    tables = {
        f"lin-parker-1999/{n}": modal_analysis(lin_parker_1999(n)).to_dicts() for n in LIN_PARKER_PLANETS
    }
    tables["paper"] = modal_analysis(paper_gearset(0.0)).to_dicts()
    return {name: [_plain(row) for row in rows] for name, rows in tables.items()}


def modal_golden() -> dict:
    return {
        "what": "natural frequencies (Hz), multiplicity and kind per distinct root, at mean mesh stiffness",
        "computed_by": "gearml.physics.modal.modal_analysis(lin_parker_1999(N) | paper_gearset(0.0))",
        "cli": {
            **{
                f"lin-parker-1999/{n}": f"gearml modal --preset lin-parker-1999 --planets {n} --json"
                for n in LIN_PARKER_PLANETS
            },
            "paper": "gearml modal --preset paper --json",
        },  # fmt: skip
        "regenerate": command("modal"),
        "tables": modal_tables(),
    }


def section3_golden(sweep) -> dict:
    """The Section 3 table of a sweep (``paper_section3_sweep()``): Eq. 7 change (%) per crack level and
    indicator, the healthy means it is taken against, and the verdicts of ``section3_conclusions``."""
    change = sweep.change
    levels = [round(float(v), 6) for v in change.index]
    healthy = sweep.result.changes
    healthy = healthy[healthy["feature"].str.startswith(f"{sweep.channels[0]}__")]
    healthy_mean = healthy.groupby("feature")["healthy_mean"].first()
    conclusions = sweep.conclusions()
    return {
        "what": "paper Section 3 on the simulator: Eq. 7 change (%) of the 11 indicators' means per crack "
        "level against the healthy mean, and the conclusions' verdicts (section3_conclusions)",
        "computed_by": "gearml.features.section3.paper_section3_sweep() on a freshly generated dataset",
        "regenerate": command("section3"),
        "sweep": {
            "config": "experiments/datasets/section3.toml",
            "config_hash": sweep.dataset.manifest["config_hash"],
            "channel": sweep.channels[0],
            "load_nm": sweep.load_nm,
            "speed_rpm": sweep.speed_rpm,
            "snr_db": sweep.snr_db,  # null: noise-free
            "runs_per_level": sweep.runs,
            "n_records": int(sweep.dataset.n_records),
        },
        "crack_levels": levels,
        "healthy_mean": {f: float(healthy_mean[f"{sweep.channels[0]}__{f}"]) for f in change.columns},
        "change_percent": {f: [float(100 * v) for v in change[f]] for f in change.columns},
        "conclusions": [
            {"conclusion": name, "holds": bool(r.holds), "value": _number(r.value), "detail": str(r.detail)}
            for name, r in conclusions.iterrows()
        ],
    }


def fresh_section3_sweep(datasets_dir, workers: int = 1):
    """``paper_section3_sweep()`` simulated into ``datasets_dir`` (an empty folder: no cached dataset, so
    the numbers are today's simulator's, not those of a dataset generated before a code change)."""
    from gearml.features.section3 import paper_section3_sweep

    sweep = paper_section3_sweep(datasets_dir=datasets_dir, workers=workers)
    if sweep.simulation_stats["cache_hit"]:
        raise RuntimeError(f"{datasets_dir} already held the section3 dataset: give an empty folder")
    return sweep


def _plain(row: dict) -> dict:
    return {k: (float(v) if isinstance(v, float) else v) for k, v in row.items()}


def _number(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None  # JSON has no inf


# ------------------------------------------------------------------------------------------- checking
def mismatch(area: str, what: str, detail: str) -> str:
    """Failure message of a golden test: what differs, and how to accept a deliberate change."""
    return (
        f"{what} differs from tests/golden/{area}.json: {detail}. If a deliberate physics change moved "
        f"it, regenerate with `{command(area)}` and review `git diff tests/golden/`; else find what moved it"
    )


def assert_close(area: str, what: str, actual, expected, labels, *, rtol: float, atol: float = 0.0) -> None:
    """``actual`` within ``atol + rtol·|expected|`` of the golden ``expected``, entry by entry (``labels``
    name the entries in the message: the five worst are listed)."""
    import numpy as np

    a, e = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    labels = list(labels)
    if a.shape != e.shape:
        raise AssertionError(mismatch(area, what, f"{a.size} values, golden {e.size}"))
    a, e = a.ravel(), e.ravel()  # labels name the entries in C order
    excess = np.abs(a - e) - (atol + rtol * np.abs(e))
    bad = np.flatnonzero(excess > 0)
    if bad.size:
        worst = bad[np.argsort(-excess[bad])][:5]
        shown = "; ".join(f"{labels[i]}: {float(a[i])!r} vs golden {float(e[i])!r}" for i in worst)
        raise AssertionError(
            mismatch(area, what, f"{bad.size} of {a.size} outside rtol {rtol:g}, atol {atol:g} ({shown})")
        )


# ---------------------------------------------------------------------------------------- file format
def dumps(obj, indent: int = 0) -> str:
    """JSON with one table row (or one indicator's series) per line, so a diff shows what moved.
    Floats are written as Python's shortest round-trip repr: reading gives back the same bits."""
    pad, inner = " " * indent, " " * (indent + 2)

    def flat(v) -> bool:  # a scalar, or a dict/list of scalars: one line
        values = v.values() if isinstance(v, dict) else v if isinstance(v, list) else ()
        return all(not isinstance(x, dict | list) for x in values)

    if isinstance(obj, dict) and obj and not (flat(obj) and indent > 0):
        items = [f"{inner}{json.dumps(k)}: {dumps(v, indent + 2)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + f"\n{pad}}}"
    if isinstance(obj, list) and obj and not flat(obj):
        return "[\n" + ",\n".join(f"{inner}{dumps(v, indent + 2)}" for v in obj) + f"\n{pad}]"
    return json.dumps(obj, ensure_ascii=False, allow_nan=False)


def write(area: str, content: dict) -> Path:
    target = path(area)
    text = dumps(content) + "\n"
    if json.loads(text) != content:  # the format round-trips exactly
        raise AssertionError(f"{target.name}: JSON round trip changed the content")
    tmp = target.with_suffix(".json.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(target)
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--only", action="append", choices=AREAS, help="regenerate only this file (repeatable)"
    )
    parser.add_argument("--workers", type=int, default=1, help="section3: simulation processes (default 1)")
    args = parser.parse_args(argv)
    for area in args.only or AREAS:
        if area == "stiffness":
            content = stiffness_golden()
        elif area == "modal":
            content = modal_golden()
        else:
            with tempfile.TemporaryDirectory(prefix="gearml-golden-") as tmp:
                content = section3_golden(fresh_section3_sweep(tmp, workers=args.workers))
        print(f"wrote {write(area, content).relative_to(REPO_ROOT)}")
    print("review the change with: git diff tests/golden/", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
