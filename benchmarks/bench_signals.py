"""Cost per record of the angle-domain toolbox (gearml.signals) and the angle features, side by side.

    nice python benchmarks/bench_signals.py                 # 1000 records of 1 s at 5120 Hz, 20 at 66,667 Hz
    nice python benchmarks/bench_signals.py --records 200   # quicker

Each operation runs on one batch (vectorised over records); the table gives milliseconds per record
(best of 3 runs, wall clock on one core). Writes benchmarks/results/signals.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
import pandas as pd

from gearml.features.angle import angle_features
from gearml.physics.gearbox import load_gearbox, paper_gearbox
from gearml.signals import (
    angle_resample,
    kurtogram,
    pulse_times,
    shaft_angle_from_tachometer,
    speed_from_spectrum,
    squared_envelope_order_spectrum,
    time_synchronous_average,
    tsa_components,
)

ROOT = Path(__file__).resolve().parents[1]


def best_of(fn, repeats=3):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", type=int, default=1000)
    ap.add_argument("--phm-records", type=int, default=20)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    fs = 5120.0
    n = args.records
    t = np.arange(int(fs)) / fs
    X = np.sin(2 * np.pi * 182.0 * t) + 0.5 * rng.standard_normal((n, t.size))
    f_sun = 0.52 * 700 / 60  # paper sun 2 relative to the carrier at 700 rpm
    theta = np.broadcast_to(700 / 60 * t * (1 + 0.01 * np.sin(2 * np.pi * t)), X.shape)
    tsa = time_synchronous_average(X, fs, speed_hz=f_sun)
    paper = paper_gearbox()
    rows = [
        ("TSA, constant speed (sun 2, 6 rev x 1024)", fs,
         lambda: time_synchronous_average(X, fs, speed_hz=f_sun)),
        ("TSA components (1024 points)", fs, lambda: tsa_components(tsa, 30, sideband_order=3)),
        ("angle_resample, sampled angle", fs, lambda: angle_resample(X, fs, angle_rev=theta)),
        ("kurtogram (levels 0-5)", fs, lambda: kurtogram(X, fs)),
        ("squared-envelope order spectrum", fs,
         lambda: squared_envelope_order_spectrum(X, fs, (1000, 2000), speed_hz=700 / 60, max_order=20)),
        ("speed_from_spectrum", fs, lambda: speed_from_spectrum(X, fs, 15.6, 600, 800)),
        ("angle_features, paper gearbox (7 gears)", fs,
         lambda: angle_features(X, fs, paper, speed_rpm=700.0)),
    ]  # fmt: skip
    fs2 = 66666.67
    m = args.phm_records
    t2 = np.arange(int(fs2)) / fs2
    theta2 = 30.0 * t2
    tach = np.where((theta2 * 10) % 1.0 < 0.5, 4.9, 0.05) + 0.02 * rng.standard_normal((m, t2.size))
    Y = np.sin(2 * np.pi * 32 * theta2) + 0.5 * rng.standard_normal((m, t2.size))
    ang = shaft_angle_from_tachometer(tach, fs2, 10)
    phm = load_gearbox(ROOT / "experiments" / "gearboxes" / "phm09_spur.toml")
    rows += [
        ("pulse_times (300 pulses)", fs2, lambda: [pulse_times(r, fs2) for r in tach]),
        ("shaft_angle_from_tachometer", fs2, lambda: shaft_angle_from_tachometer(tach, fs2, 10)),
        ("TSA, sampled angle (input shaft)", fs2, lambda: time_synchronous_average(Y, fs2, angle_rev=ang)),
        ("kurtogram (levels 0-9)", fs2, lambda: kurtogram(Y, fs2)),
        ("angle_features, PHM gearbox (4 gears, 3 bearings)", fs2,
         lambda: angle_features(Y, fs2, phm, angle_rev=ang, band_hz=(5000, 10000))),
    ]  # fmt: skip
    out = []
    for name, rate, fn in rows:
        count = n if rate == fs else m
        out.append(
            {"operation": name, "fs_hz": rate, "records": count, "ms_per_record": 1e3 * best_of(fn) / count}
        )
    table = pd.DataFrame(out)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    res = ROOT / "benchmarks" / "results"
    res.mkdir(parents=True, exist_ok=True)
    (res / "signals.json").write_text(
        json.dumps({"machine": platform.platform(), "record_s": 1.0, "rows": out}, indent=2) + "\n"
    )


if __name__ == "__main__":
    main()
