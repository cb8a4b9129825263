"""Reading PHM 2009 zip archives and importing the folder, side by side with plain numpy/pandas reads.

    python benchmarks/bench_import.py [--data ../shared/data/phm09] [--repeats 3]

One archive (13 MB of text, 266,656 rows x 3 columns) is read ``--repeats`` times, alternately, by
``gearml.datasets.read_recording`` (streamed from the zip, checked: field counts, finite values),
``pandas.read_csv`` straight from the zip member (no checks) and ``numpy.loadtxt`` on it; the fastest
run of each is kept (the machine is shared). Then the whole folder is imported once with the keywords
docs/datasets.md gives (read + segment + write HDF5/Parquet), with the read and write parts timed.
Writes benchmarks/results/import.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd

from gearml.datasets import import_recordings, read_recording

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "import.json"
CHANNELS = ["input_accel", "output_accel", "tach"]
PHM_IMPORT = dict(
    manifest="manifest.csv",
    channel_names=CHANNELS,
    tachometer_channel="tach",
    fs_hz=66666.67,
    record_samples=66663,
    label_order=["healthy", "chipped", "broken"],
    units="V",
)


def _member(path: Path):
    archive = zipfile.ZipFile(path)
    return archive, archive.infolist()[0]


def read_gearml(path: Path) -> np.ndarray:
    rec = read_recording(path, fs_hz=PHM_IMPORT["fs_hz"], channel_names=CHANNELS, tachometer_channel="tach")
    return np.column_stack(list(rec.signals.values()))


def read_pandas(path: Path) -> np.ndarray:
    archive, member = _member(path)
    with archive, archive.open(member) as handle:
        return pd.read_csv(handle, sep=r"\s+", header=None, engine="c").to_numpy(dtype=np.float64)


def read_loadtxt(path: Path) -> np.ndarray:
    archive, member = _member(path)
    with archive, archive.open(member) as handle:
        return np.loadtxt(handle)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "phm09")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    archives = sorted(args.data.glob("*.zip"))
    if not archives:
        print(f"no PHM 2009 archives in {args.data}", file=sys.stderr)
        return 1
    one = archives[0]
    readers = {
        "gearml read_recording": read_gearml,
        "pandas read_csv": read_pandas,
        "numpy loadtxt": read_loadtxt,
    }
    best = {name: np.inf for name in readers}
    results = {}
    for _ in range(args.repeats):
        for name, reader in readers.items():
            t0 = time.perf_counter()
            results[name] = reader(one)
            best[name] = min(best[name], time.perf_counter() - t0)
    reference = results["numpy loadtxt"]
    same = {name: bool(np.array_equal(values, reference)) for name, values in results.items()}

    t0 = time.perf_counter()
    for path in archives:
        read_gearml(path)
    read_all = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as root:
        t0 = time.perf_counter()
        ds = import_recordings(args.data, "phm09", datasets_dir=root, **PHM_IMPORT)
        import_all = time.perf_counter() - t0
        shape = [ds.n_records, ds.n_samples, len(ds.channels)]

    size_mb = one.stat().st_size / 1e6
    text_mb = zipfile.ZipFile(one).infolist()[0].file_size / 1e6
    print(f"one archive: {one.name} ({size_mb:.1f} MB zip, {text_mb:.1f} MB text), best of {args.repeats}")
    print(f"{'reader':<24} {'s':>7} {'same values':>12}")
    for name in readers:
        print(f"{name:<24} {best[name]:7.3f} {str(same[name]):>12}")
    print(
        f"folder: {len(archives)} archives read in {read_all:.1f} s ({read_all / len(archives):.3f} s each); "
        f"import (read + segment + write) {import_all:.1f} s -> {shape[0]} records x {shape[1]} samples x "
        f"{shape[2]} channels"
    )
    out = {
        "machine": {"python": platform.python_version(), "platform": platform.platform()},
        "archive": {"file": one.name, "zip_mb": size_mb, "text_mb": text_mb, "rows": int(reference.shape[0])},
        "read_s": {name: best[name] for name in readers},
        "same_values": same,
        "folder": {
            "archives": len(archives),
            "read_all_s": read_all,
            "import_s": import_all,
            "records": shape[0],
            "samples_per_record": shape[1],
            "channels": shape[2],
        },
        "import_keywords": {k: v for k, v in PHM_IMPORT.items()},
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(out, indent=2) + "\n")
    print(f"-> {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
