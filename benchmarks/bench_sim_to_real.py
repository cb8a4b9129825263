"""Simulation meets the real recordings: train on the simulated PHM 2009 spur gearbox, assess the real one.

Every model of experiments/sim_to_real.toml is fitted on the simulated dataset (experiments/datasets/
phm09_sim.toml: healthy, 32T chipped, 80T missing tooth over the 5 speeds and 2 loads) and its champion is
chosen there (leave-one-speed-out on the simulation); each one then assesses the real recordings of
../shared/data/phm09 (the [dataset] of experiments/phm09.toml) against the real machine's own healthy
references (the first half of every healthy recording, never scored). Nothing of the real recordings is
fitted or chosen on (gearml.learning.transfer).

    python benchmarks/bench_sim_to_real.py [--datasets-dir DIR] [--data DIR] [--models NAME ...]

prints one row per model (3-state accuracy, healthy-vs-damaged accuracy, recall per state on the real
recordings; the model's accuracy on the simulation beside), for every model with a damage index a row of its
index alone (label-free: the healthy band and the severity split, healthy < chipped < broken, fitted on the
simulation's index against the simulation's own healthy references, then applied to the real index against
the real machine's; pair order and the components named per state printed beside), and which signatures
carry from the simulation to the real gearbox (same sign of the damage effect against healthy, both at least
one healthy standard deviation), and writes benchmarks/results/sim_to_real.json. The simulated dataset is
generated on the first run (90 s on 2 cores) and reused from ``datasets/`` (or ``--datasets-dir``) after
that, as long as its config is unchanged; the real recordings are imported once the same way.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results" / "sim_to_real.json"
CONFIG = REPO / "experiments" / "sim_to_real.toml"
REAL = REPO / "experiments" / "phm09.toml"
#: Signatures listed per verdict in the printed summary (the file holds all of them).
SHOWN = 12
#: Where every choice of the index rows was made (written to the results file).
INDEX_CHOICES = (
    "Every choice on the simulation alone, none on the real recordings: the index model and its design are "
    "experiments/phm09.toml's assessment_baseline and the shipped index design, unchanged; its healthy band "
    "and severity threshold (healthy < chipped < broken: chipped early, broken advanced) are fitted on the "
    "simulation's damage index against the simulation's own healthy references (the procedure of the shipped "
    "thresholds, gearml.learning.label_free.fit_thresholds); the real recordings are scored once with them "
    "against the real machine's healthy references (the first half of every healthy recording, never scored)."
)


def _signature_summary(table) -> dict:
    """Counts per state and verdict, and the features of each verdict ordered by the real effect."""
    out = {}
    for state, rows in table.groupby("state", sort=False):
        rows = rows.assign(size=rows["effect_test"].abs()).sort_values("size", ascending=False)
        out[state] = {
            verdict: rows.loc[rows["verdict"] == verdict, "feature"].tolist()
            for verdict in ("carries", "opposite", "train_only", "test_only", "neither")
        }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--datasets-dir", help="folder of datasets (default $GEARML_DATASETS_DIR or ./datasets)"
    )
    parser.add_argument("--data", help="the real recordings' folder (default ../shared/data/phm09)")
    parser.add_argument("--models", nargs="+", help="only these run names of experiments/sim_to_real.toml")
    parser.add_argument("--workers", type=int, default=None, help="model processes (default: all cores)")
    parser.add_argument("--out", default=str(RESULTS), help=f"results file (default {RESULTS})")
    args = parser.parse_args(argv)

    import pandas as pd

    from gearml.datasets import load
    from gearml.datasets.provision import provide_dataset
    from gearml.errors import InputError
    from gearml.learning.schema import load_experiment
    from gearml.learning.transfer import SHOWN_EFFECT, run_transfer, signatures

    start = time.perf_counter()
    try:
        config = load_experiment(CONFIG)
        real = load_experiment(REAL).dataset
        result = run_transfer(
            config, real, datasets_dir=args.datasets_dir, data_dir=args.data, models=args.models,
            workers=args.workers, progress=True,
        )  # fmt: skip
        champion = next(m for m in config.models if m.label == result.champion)
        fspec = config.model_features(champion)
        sim = load(result.experiment.dataset_path)
        test = provide_dataset(
            real, base_dir=config.base_dir, source=str(REAL), datasets_dir=args.datasets_dir,
            data_dir=args.data, progress=False,
        )  # fmt: skip
        table = signatures(config, sim, test, fspec)
    except InputError as exc:
        print(f"bench_sim_to_real: {exc}", file=sys.stderr)
        return 1
    seconds = time.perf_counter() - start

    frame = result.to_dataframe()
    with pd.option_context("display.width", 160, "display.max_columns", 20, "display.precision", 3):
        print(frame.to_string(index=False))
    summary = _signature_summary(table)
    print(f"\nsignatures of the champion {result.champion!r} ({len(table) // max(len(summary), 1)} features; "
          f"shown = |effect| >= {SHOWN_EFFECT:g} healthy std):")  # fmt: skip
    for state, verdicts in summary.items():
        counts = ", ".join(f"{k} {len(v)}" for k, v in verdicts.items())
        print(f"  {state}: {counts}")
        print(f"    carries: {', '.join(verdicts['carries'][:SHOWN]) or '-'}")
        print(f"    opposite: {', '.join(verdicts['opposite'][:SHOWN]) or '-'}")
    for index in result.indices:
        m = index.metrics()
        print(
            f"\ndamage index of {index.label} (label-free; thresholds fitted on the simulation alone: "
            f"healthy band T = {m['healthy_band']:.3f}, advanced > {m['advanced']:.3f}): healthy vs damaged "
            f"{m['damage_accuracy']:.3f}, 3 states {m['accuracy']:.3f}, pair order {m['pair_order']:.3f} "
            f"(on the simulation: {m['train_damage_accuracy']:.3f}, {m['train_accuracy']:.3f})"
        )
        for where, key in (("real", "named"), ("simulation", "named_train")):
            for state, named in m[key].items():
                outside = ", ".join(named["outside_in_most"]) or "-"
                print(
                    f"  {where} {state}: largest component {named['largest']} in "
                    f"{named['largest_share']:.0%} of its records; outside their band in most: {outside}"
                )
    best = max(result.models, key=lambda m: m.damage_accuracy)
    champ = next(m for m in result.models if m.label == result.champion)
    print(f"\nchampion (chosen on the simulation) {champ.label}: healthy vs damaged "
          f"{champ.damage_accuracy:.3f}, 3 states {champ.accuracy:.3f}; best model on the real recordings "
          f"{best.label}: {best.damage_accuracy:.3f} (reported, not a choice)")  # fmt: skip

    payload = {
        "command": "python benchmarks/bench_sim_to_real.py",
        "config": str(CONFIG.relative_to(REPO)),
        "real_dataset": str(REAL.relative_to(REPO)),
        **result.to_dict(),
        "index_choices": INDEX_CHOICES,
        "shown_effect_std": SHOWN_EFFECT,
        "signatures_of": result.champion,
        "signatures": summary,
        "signature_effects": table.to_dict(orient="records"),
        "seconds": seconds,
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(payload, indent=1, default=float) + "\n")
    tmp.replace(out)
    print(f"-> {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
