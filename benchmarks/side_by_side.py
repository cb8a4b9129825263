"""One benchmark of this checkout and of another revision, run in alternation on the same machine.

    python benchmarks/side_by_side.py bench_predict --against ddaa7b5 [--rounds 3] [-- --repeats 3]
    python benchmarks/side_by_side.py bench_features --against ddaa7b5 -- --records 2000

The revision is extracted with ``git archive`` into a temporary folder. Each round runs the benchmark
for the revision (``PYTHONPATH`` pointing at its tree, so every process the benchmark starts imports
that revision's gearml), then for this checkout; the revision with its own copy of the benchmark or,
with ``--script this``, this checkout's copy (for a revision whose copy cannot run here). One warm-up round of
each is not counted (compiled kernels, file caches). The numbers of every round are read back from the
benchmark's results file. Reported per timing (every numeric field whose name ends in ``seconds``,
``_s`` or ``per_s``): the median over rounds of each side and the ratio this/revision (for a rate, above
1 is faster; for a time, below 1 is faster). The table is printed and written to
``benchmarks/results/<benchmark>_vs_<revision>.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = {"bench_predict": "predict.json", "bench_features": "features.json"}


def _flatten(value, prefix: str = "") -> dict[str, float]:
    """Numeric leaves of a results file, keyed by path (list items by their ``case`` name)."""
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            out.update(_flatten(item, f"{prefix}{key}/"))
        return out
    if isinstance(value, list):
        out = {}
        for i, item in enumerate(value):
            name = item.get("case", i) if isinstance(item, dict) else i
            out.update(_flatten(item, f"{prefix}{name}/"))
        return out
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return {prefix.rstrip("/"): float(value)}
    return {}


def _is_timing(key: str) -> bool:
    leaf = key.rsplit("/", 1)[-1]
    return leaf == "seconds" or leaf.endswith("_s") or leaf.endswith("per_s")


def _extract(revision: str, into: Path) -> Path:
    archive = into / "tree.tar"
    with archive.open("wb") as out:
        subprocess.run(["git", "-C", str(ROOT), "archive", revision], stdout=out, check=True)
    tree = into / "tree"
    tree.mkdir()
    with tarfile.open(archive) as tar:
        tar.extractall(tree, filter="data")
    archive.unlink()
    return tree


def _run(tree: Path, script_tree: Path, benchmark: str, extra: list[str]) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    script = script_tree / "benchmarks" / f"{benchmark}.py"
    subprocess.run(
        [sys.executable, str(script), *extra], cwd=tree, env=env, check=True, stdout=subprocess.DEVNULL
    )
    results = script_tree / "benchmarks" / "results" / RESULTS[benchmark]
    return {k: v for k, v in _flatten(json.loads(results.read_text())).items() if _is_timing(k)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("benchmark", choices=sorted(RESULTS))
    parser.add_argument("--against", required=True, help="the git revision to compare with")
    parser.add_argument("--rounds", type=int, default=3, help="counted rounds (after one warm-up round)")
    parser.add_argument(
        "--script",
        choices=("own", "this"),
        default="own",
        help="run each revision's own copy of the benchmark, or this checkout's for both (for a revision "
        "whose copy cannot run here)",
    )
    argv = sys.argv[1:] if argv is None else list(argv)
    extra = argv[argv.index("--") + 1 :] if "--" in argv else []
    args = parser.parse_args(argv[: argv.index("--")] if "--" in argv else argv)
    args.extra = extra
    revision = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", args.against],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    here = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], check=True, capture_output=True, text=True
    ).stdout.strip()
    ours: list[dict[str, float]] = []
    theirs: list[dict[str, float]] = []
    with tempfile.TemporaryDirectory(prefix="gearml-side-by-side-") as tmp:
        other = _extract(revision, Path(tmp))
        for round_ in range(args.rounds + 1):
            b = _run(other, ROOT if args.script == "this" else other, args.benchmark, args.extra)
            a = _run(
                ROOT, ROOT, args.benchmark, args.extra
            )  # last: this checkout's results file stays its own
            if round_:
                ours.append(a)
                theirs.append(b)
            print(f"round {round_}{' (warm-up)' if not round_ else ''} done", file=sys.stderr, flush=True)
    rows = []
    for key in ours[0]:
        if key not in theirs[0]:
            continue
        a = float(np.median([r[key] for r in ours]))
        b = float(np.median([r[key] for r in theirs]))
        rows.append({"timing": key, "this": a, "against": b, "ratio": a / b if b else float("nan")})
    width = max(len(r["timing"]) for r in rows)
    print(f"{'timing':<{width}}  {'this ' + here:>14}  {args.against:>14}  ratio")
    for r in rows:
        print(f"{r['timing']:<{width}}  {r['this']:>14.4g}  {r['against']:>14.4g}  {r['ratio']:.3f}")
    out = ROOT / "benchmarks" / "results" / f"{args.benchmark}_vs_{args.against}.json"
    out.write_text(
        json.dumps(
            {
                "benchmark": args.benchmark,
                "this": here,
                "against": revision,
                "rounds": args.rounds,
                "extra": args.extra,
                "script": args.script,
                "cpu_count": os.cpu_count(),
                "rows": rows,
                "per_round": {"this": ours, "against": theirs},
            },
            indent=2,
        )
        + "\n"
    )
    print(f"wrote {out.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
