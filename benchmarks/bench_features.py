"""Feature-bank throughput: gearml vs tsfresh vs a per-record scipy.stats loop, side by side.

    python benchmarks/bench_features.py                  # 10,000 records x 10,240 samples
    python benchmarks/bench_features.py --records 1000   # quicker

Data: records are generated chunk by chunk from seeded generators (a mesh tone with impacts and
noise), so the 820 MB batch never sits in memory at once; every method sees the same chunks
(generation time is not counted). Compared on the four indicators all three compute (RMS, std,
skewness, kurtosis); gearml is also timed on its full 11-indicator bank. tsfresh is slow, so it runs
on the first ``--tsfresh-records`` records and its rate is reported for that subset (records per
second do not depend on the batch size for a per-record method); where tsfresh is not installed its
row is left out (NaN). Writes benchmarks/results/features.json.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.stats

from gearml.features import paper_indicators

FS = 5120.0
FOUR = ("rms", "std", "skewness", "kurtosis")


def make_chunk(start: int, n: int, n_samples: int) -> np.ndarray:
    rng = np.random.default_rng(start)
    t = np.arange(n_samples) / FS
    base = np.sin(2 * np.pi * 182.0 * t) + 0.3 * np.sin(2 * np.pi * 364.0 * t)
    impacts = np.where((t * 18.2) % 1.0 < 0.01, 2.0, 0.0)
    return base + impacts * rng.uniform(0, 1, (n, 1)) + 0.5 * rng.standard_normal((n, n_samples))


def scipy_loop(X: np.ndarray) -> np.ndarray:
    out = np.empty((len(X), 4))
    for i, x in enumerate(X):
        out[i] = (
            np.sqrt(np.mean(x * x)),
            np.std(x),
            scipy.stats.skew(x),
            scipy.stats.kurtosis(x, fisher=False),
        )
    return out


def tsfresh_features(X: np.ndarray) -> pd.DataFrame:
    from tsfresh import extract_features

    n, m = X.shape
    long = pd.DataFrame(
        {"id": np.repeat(np.arange(n), m), "time": np.tile(np.arange(m), n), "value": X.ravel()}
    )
    params = {"root_mean_square": None, "standard_deviation": None, "skewness": None, "kurtosis": None}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return extract_features(
            long,
            column_id="id",
            column_sort="time",
            default_fc_parameters=params,
            n_jobs=0,
            disable_progressbar=True,
        )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=10_000)
    parser.add_argument("--samples", type=int, default=10_240)
    parser.add_argument("--chunk", type=int, default=500)
    parser.add_argument("--tsfresh-records", type=int, default=300)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "features.json")
    args = parser.parse_args(argv)

    times = {"gearml_11": 0.0, "gearml_4": 0.0, "scipy_loop": 0.0, "tsfresh": 0.0}
    n_tsfresh = min(args.tsfresh_records, args.records)
    if n_tsfresh and importlib.util.find_spec("tsfresh") is None:
        print("tsfresh is not installed: its row is left out")
        n_tsfresh = 0
    max_dev = 0.0
    tsfresh_dev = {}
    for start in range(0, args.records, args.chunk):
        n = min(args.chunk, args.records - start)
        X = make_chunk(start, n, args.samples)
        t0 = time.perf_counter()
        paper_indicators(X, FS)
        t1 = time.perf_counter()
        g4 = paper_indicators(X, FS, features=FOUR)
        t2 = time.perf_counter()
        ref = scipy_loop(X)
        t3 = time.perf_counter()
        times["gearml_11"] += t1 - t0
        times["gearml_4"] += t2 - t1
        times["scipy_loop"] += t3 - t2
        max_dev = max(max_dev, float(np.max(np.abs(g4 - ref) / np.abs(ref))))
        if start < n_tsfresh:
            k = min(n, n_tsfresh - start)
            t4 = time.perf_counter()
            ts = tsfresh_features(X[:k])
            times["tsfresh"] += time.perf_counter() - t4
            rms_col = [c for c in ts.columns if c.endswith("root_mean_square")][0]
            std_col = [c for c in ts.columns if c.endswith("standard_deviation")][0]
            tsfresh_dev["rms"] = max(
                tsfresh_dev.get("rms", 0.0),
                float(np.max(np.abs(ts[rms_col].to_numpy() - g4[:k, 0]) / g4[:k, 0])),
            )
            tsfresh_dev["std"] = max(
                tsfresh_dev.get("std", 0.0),
                float(np.max(np.abs(ts[std_col].to_numpy() - g4[:k, 1]) / g4[:k, 1])),
            )
    rate = {
        "gearml_11": args.records / times["gearml_11"],
        "gearml_4": args.records / times["gearml_4"],
        "scipy_loop": args.records / times["scipy_loop"],
        "tsfresh": n_tsfresh / times["tsfresh"] if n_tsfresh else float("nan"),
    }
    rows = [
        ("gearml, 11 indicators (vectorised, chunked)", args.records, rate["gearml_11"]),
        ("gearml, rms/std/skew/kurtosis", args.records, rate["gearml_4"]),
        ("scipy.stats per-record loop, same 4", args.records, rate["scipy_loop"]),
        (
            f"tsfresh extract_features, same 4 (n_jobs=0, first {n_tsfresh} records)",
            n_tsfresh,
            rate["tsfresh"],
        ),
    ]
    print(f"features for {args.records} records x {args.samples} samples (float64), chunks of {args.chunk}")
    print(f"{'method':<72} {'records':>8} {'records/s':>11} {'gearml_4 / this':>16}")
    for name, n, r in rows:
        print(f"{name:<72} {n:>8d} {r:>11.1f} {rate['gearml_4'] / r:>16.2f}")
    print(f"max relative deviation gearml vs scipy (4 indicators): {max_dev:.2e}")
    print(
        f"max relative deviation gearml vs tsfresh: rms {tsfresh_dev.get('rms', float('nan')):.2e}, "
        f"std {tsfresh_dev.get('std', float('nan')):.2e} (tsfresh skewness/kurtosis are pandas' bias-"
        "corrected excess estimators: not the same definition)"
    )
    result = {
        "n_records": args.records,
        "n_samples": args.samples,
        "gearml_records_per_s": rate["gearml_11"],
        "gearml_4_indicators_records_per_s": rate["gearml_4"],
        "tsfresh_records_per_s": rate["tsfresh"],
        "tsfresh_records_measured": n_tsfresh,
        "scipy_loop_records_per_s": rate["scipy_loop"],
        "ratio_gearml_4_over_tsfresh": rate["gearml_4"] / rate["tsfresh"],
        "ratio_gearml_4_over_scipy_loop": rate["gearml_4"] / rate["scipy_loop"],
        "ratio_gearml_11_over_tsfresh": rate["gearml_11"] / rate["tsfresh"],
        "ratio_gearml_11_over_scipy_loop": rate["gearml_11"] / rate["scipy_loop"],
        "max_rel_dev_vs_scipy": max_dev,
        "max_rel_dev_vs_tsfresh": tsfresh_dev,
        "notes": "gearml_records_per_s is the full 11-indicator bank; tsfresh measured on a subset "
        "(per-record rate); same data for all; machine shared with other jobs, compare ratios",
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
