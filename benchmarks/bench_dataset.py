"""Simulated recordings per second on 1 and on 2 local workers, side by side in one run, and the
generation time of the default dataset (experiments/datasets/default.toml) on 2 workers.

    python benchmarks/bench_dataset.py            # 64 recordings of 2 s (paper records), 1 vs 2 workers
    python benchmarks/bench_dataset.py --quick    # 16 recordings of 1 s, no default dataset

Both generate the same sweep (one seed) into fresh temporary folders, so their signals must be
bit-identical (checked); local workers are threads of one process (the compiled loop releases the
GIL). The two are run alternately ``--repeats`` times and the fastest run of each is kept (the
machine is shared). The numba kernels are compiled (or loaded from their cache) once before timing.
Then the two per-recording set-up steps outside the compiled loop, each side by side with the
plain library call a user would write: the sensors' decimation (``simulate.decimate`` against
``scipy.signal.resample_poly`` then slicing) and the stiffness fits of one crack level
(``stiffness_fit.fit_table`` against numpy's ``Chebyshev.fit`` + ``convert`` per contact segment).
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
import timeit
from pathlib import Path

import numpy as np
import scipy.signal
from threadpoolctl import threadpool_limits

from gearml.datasets.config import config_from_dict, load_config
from gearml.datasets.generation import default_config_path, run_generation, simulate_unit, work_units
from gearml.physics.presets import paper_gearset
from gearml.physics.simulate import OperatingCondition, SimulationOptions, choose_substeps, decimate
from gearml.physics.stiffness_fit import POLY_DEGREE, fit_table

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


def fit_per_segment(table, degree: int = POLY_DEGREE) -> np.ndarray:
    """The plain numpy fit ``fit_table`` replaced: one ``Chebyshev.fit`` and ``convert`` per segment."""
    eps = table.contact_ratio
    split, step = eps - np.floor(eps), table.period_cycles / len(table.phase_cycles)
    nodes = np.cos(np.pi * (np.arange(4 * degree) + 0.5) / (4 * degree))
    rows = []
    for c in range(round(table.period_cycles)):
        for lo, hi in [(c, c + split), (c + split, c + 1.0)]:
            margin = min(1.5 * step, 0.1 * (hi - lo))
            x = 0.5 * (lo + hi) + 0.5 * (hi - lo - 2 * margin) * nodes
            cheb = np.polynomial.chebyshev.Chebyshev.fit(2 * (x - lo) / (hi - lo) - 1, table.at(x), degree)
            rows.append(cheb.convert(kind=np.polynomial.Polynomial, domain=[-1, 1], window=[-1, 1]).coef)
    return np.array(rows)


def setup_costs(config) -> dict:
    """Seconds per recording of the decimation (its channels) and per crack level of the stiffness
    fits (the 15 meshes of the paper preset at 70 % crack), ours against the plain library calls,
    on one BLAS thread as in the dataset workers."""
    with threadpool_limits(1):
        return _setup_costs(config)


def _setup_costs(config) -> dict:
    recording = config.recording
    substeps = choose_substeps(paper_gearset(0.0), OperatingCondition(), SimulationOptions())
    n_transient, n_record = round(0.2 * recording.fs_hz), round(recording.duration_s * recording.fs_hz)
    signals = np.random.default_rng(0).standard_normal((3, (n_transient + n_record + 16) * substeps))
    kept = slice(n_transient, n_transient + n_record)
    tables = [m.stiffness for m in paper_gearset(0.7).meshes]
    ours, plain, fit_ours, fit_plain = (  # fastest of several runs each
        min(timeit.repeat(fn, number=1, repeat=repeats))
        for fn, repeats in [
            (lambda: [decimate(x, substeps, n_transient, n_record) for x in signals], 20),
            (lambda: [scipy.signal.resample_poly(x, 1, substeps)[kept] for x in signals], 20),
            (lambda: [fit_table(t) for t in tables], 5),
            (lambda: [fit_per_segment(t) for t in tables], 5),
        ]
    )
    return {
        "decimation_3_sensors_s": {"decimate": ours, "resample_poly": plain, "speedup": plain / ours},
        "stiffness_fits_15_meshes_s": {
            "fit_table": fit_ours,
            "per_segment_numpy": fit_plain,
            "speedup": fit_plain / fit_ours,
        },
        "substeps": substeps,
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
    setup = setup_costs(config)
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
    dec, fit = setup["decimation_3_sensors_s"], setup["stiffness_fits_15_meshes_s"]
    print(f"{'set-up step':<44} {'ours ms':>8} {'library ms':>10} {'ratio':>6}")
    print(f"{'decimation, 3 sensors of one recording':<44} {1e3 * dec['decimate']:>8.2f} "
          f"{1e3 * dec['resample_poly']:>10.2f} {dec['speedup']:>6.1f}")  # fmt: skip
    print(f"{'stiffness fits, 15 meshes of one crack level':<44} {1e3 * fit['fit_table']:>8.2f} "
          f"{1e3 * fit['per_segment_numpy']:>10.2f} {fit['speedup']:>6.1f}")  # fmt: skip
    result = {
        "benchmark": "dataset generation, records per minute, 1 vs 2 local workers",
        "config": config.to_dict(),
        "rows": rows,
        "repeats": args.repeats,
        "speedup_2_vs_1": ratio,
        "bit_identical": identical,
        "default_dataset_2_workers": default,
        "setup_per_recording": setup,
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
