"""Simulated recordings per second on 1 and on 2 local workers, side by side in one run, and the
generation time of the default dataset (experiments/datasets/default.toml) on 2 workers.

    python benchmarks/bench_dataset.py            # 64 recordings of 2 s (paper records), 1 vs 2 workers
    python benchmarks/bench_dataset.py --quick    # 16 recordings of 1 s, no default dataset

Both generate the same sweep (one seed) into fresh temporary folders, so their signals must be
bit-identical (checked); local workers are threads of one process (the compiled loop releases the
GIL). The two are run alternately ``--repeats`` times and the fastest run of each is kept (the
machine is shared). The numba kernels are compiled (or loaded from their cache) once before timing.
Writes benchmarks/results/dataset.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gearml.datasets.config import config_from_dict, load_config
from gearml.datasets.generation import default_config_path, run_generation, simulate_unit, work_units

RESULTS = Path(__file__).resolve().parent / "results" / "dataset.json"


def bench_config(n_loads: int, duration_s: float, repeats: int = 1) -> dict:
    return {
        "name": "bench",
        "seed": 1,
        "grid": {
            "crack_levels": [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7],
            "loads_nm": [0, 200, 600, 1000][:n_loads],
            "repeats": repeats,
        },
        "recording": {"duration_s": duration_s, "record_duration_s": min(2.0, duration_s)},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="16 recordings of 1 s instead of 64 of 2 s")
    parser.add_argument("--repeats", type=int, default=2, help="runs per worker count, the fastest is kept")
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    config = config_from_dict(bench_config(2, 1.0) if args.quick else bench_config(4, 2.0, repeats=2))
    warm = config_from_dict({**bench_config(1, 0.25), "name": "warm"})
    simulate_unit(warm, work_units(warm)[0])  # compile / load the numba cache outside the timing

    best: dict[int, dict] = {}
    datasets = {}
    for _ in range(args.repeats):  # alternate 1 and 2 workers; keep each one's fastest run
        for workers in (1, 2):
            with tempfile.TemporaryDirectory() as root:
                t0 = time.perf_counter()
                report = run_generation(config, datasets_dir=root, workers=workers, progress=False)
                wall = time.perf_counter() - t0
                datasets[workers] = report.dataset.records()
                manifest = report.dataset.manifest
            row = {
                "workers": workers,
                "recordings": report.n_units,
                "records": report.n_records,
                "samples_per_record": int(datasets[workers].shape[1] // len(config.recording.channels)),
                "wall_time_s": wall,
                "records_per_minute": 60.0 * report.n_records / wall,
                "recordings_per_s": report.n_units / wall,
                "simulation_s_per_recording": manifest["simulation_wall_time_s_total"] / report.n_units,
                "simulation_cpu_s_per_recording": manifest["simulation_cpu_time_s_total"] / report.n_units,
            }
            if workers not in best or wall < best[workers]["wall_time_s"]:
                best[workers] = row
    rows = [best[1], best[2]]
    identical = bool(np.array_equal(datasets[1], datasets[2]))
    ratio = rows[1]["records_per_minute"] / rows[0]["records_per_minute"]
    default = None
    if (
        not args.quick
    ):  # the default dataset on 2 workers, as python -m gearml.train makes it from a fresh clone
        cfg = load_config(default_config_path("default"))
        with tempfile.TemporaryDirectory() as root:
            t0 = time.perf_counter()
            report = run_generation(cfg, datasets_dir=root, workers=2, progress=False)
            default = {
                "recordings": report.n_units,
                "records": report.n_records,
                "wall_time_s": time.perf_counter() - t0,
                "recordings_per_s": report.n_units / (time.perf_counter() - t0),
            }
    columns = [
        ("workers", 7),
        ("recordings", 10),
        ("wall s", 8),
        ("recordings/s", 13),
        ("records/min", 12),
        ("sim s/rec.", 11),
        ("cpu s/rec.", 11),
    ]
    print(" ".join(f"{name:>{width}}" for name, width in columns))
    for r in rows:
        print(
            f"{r['workers']:>7} {r['recordings']:>10} {r['wall_time_s']:>8.2f} "
            f"{r['recordings_per_s']:>13.2f} "
            f"{r['records_per_minute']:>12.1f} {r['simulation_s_per_recording']:>11.3f} "
            f"{r['simulation_cpu_s_per_recording']:>11.3f}"
        )
    print(f"speed-up 2 vs 1 workers: {ratio:.2f}x (ideal 2.00); signals bit-identical: {identical}")
    if default:
        print(
            f"default dataset ({default['recordings']} recordings, {default['records']} records) "
            "on 2 workers: "
            f"{default['wall_time_s']:.1f} s ({default['recordings_per_s']:.1f} recordings/s)"
        )
    result = {
        "benchmark": "dataset generation, records per minute, 1 vs 2 local workers",
        "config": config.to_dict(),
        "rows": rows,
        "repeats": args.repeats,
        "speedup_2_vs_1": ratio,
        "bit_identical": identical,
        "default_dataset_2_workers": default,
        "machine": {
            "cpu_count": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0],
            "python": sys.version.split()[0],
            "platform": platform.platform(),
        },
        "note": "shared 2-core machine: compare the ratio, not absolute speeds; 'sim s/rec.' is the wall "
        "time of one simulation inside its worker (a batch's time shared by its recordings), "
        "'cpu s/rec.' its CPU time (what an idle core would take)",
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2, default=float))
    print(f"wrote {args.output}")
    return 0 if identical else 1


if __name__ == "__main__":
    raise SystemExit(main())
