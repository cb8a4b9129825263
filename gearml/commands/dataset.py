"""``gearml dataset generate|import|info``: simulated sweeps, imported recordings, what a dataset holds."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def configure_parser(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="action")
    sub.required = True

    gen = sub.add_parser("generate", help="simulate the sweep of a config (experiments/datasets/*.toml)")
    gen.add_argument("config", help="TOML or YAML config file")
    gen.add_argument(
        "--datasets-dir", default=None, help="folder of datasets (default $GEARML_DATASETS_DIR or ./datasets)"
    )
    gen.add_argument("--workers", type=int, default=None, help="local worker threads (default: all cores)")
    gen.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://127.0.0.1:8786")
    gen.add_argument(
        "--overwrite", action="store_true", help="replace a dataset of the same name and another config"
    )
    gen.add_argument("--no-progress", action="store_true", help="no progress bar (and no estimate line)")
    gen.add_argument(
        "--allow-large",
        action="store_true",
        help="generate although the estimate is above the limits (more than 2 h, more disk than is free)",
    )
    _memory_option(gen)

    imp = sub.add_parser("import", help="read recordings, label them and cut them into records")
    imp.add_argument("source", nargs="?", default=None, help="folder, glob or file of recordings")
    imp.add_argument("--name", required=True, help="dataset name (one folder name under the datasets dir)")
    imp.add_argument(
        "--spectraquest",
        action="store_true",
        help="SpectraQuest {h,b}30hz{L}.csv.gz files: labels and load from the file names",
    )
    imp.add_argument(
        "--pattern",
        default=None,
        help="regex on file names with (?P<label>...), optional (?P<speed_rpm>...) or (?P<speed_hz>...), "
        "(?P<load_nm>...), (?P<load_percent>...) or (?P<load>...) (a category), (?P<run>...)",
    )
    imp.add_argument(
        "--label-map", default=None, help="code=label pairs for the pattern's label, e.g. h=healthy,b=broken"
    )
    imp.add_argument(
        "--manifest",
        default=None,
        help="CSV with columns file,label[,speed_hz|speed_rpm][,load|load_nm|load_percent][,run] "
        "(relative to the working directory; its file column relative to the CSV)",
    )
    imp.add_argument(
        "--label-order",
        default=None,
        help="labels from least to most damaged, comma separated (needed beyond 'healthy' + one label)",
    )
    imp.add_argument(
        "--fs-hz", type=float, default=None, help="sampling rate in Hz (if the files do not carry it)"
    )
    imp.add_argument("--fs", type=float, dest="fs_hz", default=None, help=argparse.SUPPRESS)
    length = imp.add_mutually_exclusive_group()
    length.add_argument("--record-duration-s", type=float, default=2.0, help="record length in s (default 2)")
    length.add_argument("--record-samples", type=int, default=None, help="record length in samples")
    imp.add_argument(
        "--overlap", type=float, default=0.0, help="overlap of consecutive records, fraction in [0, 1)"
    )
    imp.add_argument(
        "--channels", default=None, help="channels to keep: names or 0-based indices, comma separated"
    )
    imp.add_argument("--channel", action="append", default=None, dest="channel_list", help=argparse.SUPPRESS)
    imp.add_argument(
        "--channel-names",
        default=None,
        help="column names for files without names, comma separated (e.g. input_accel,output_accel,tach)",
    )
    imp.add_argument(
        "--tachometer-channel", default=None, help="the channel that is a tachometer (it stays a channel)"
    )
    imp.add_argument(
        "--units", default="recorder units", help="unit of the channels (default 'recorder units')"
    )
    imp.add_argument(
        "--sample-scale",
        default=None,
        help="the physical value of one count of integer samples (WAV PCM, integer .npy/.npz/.mat), in "
        "--units per count, e.g. 9.81/32768; 1 keeps the counts",
    )
    _memory_option(imp)
    imp.add_argument("--datasets-dir", default=None)
    existing = imp.add_mutually_exclusive_group()
    existing.add_argument(
        "--overwrite", action="store_true", help="replace an existing dataset of that name (only a dataset)"
    )
    existing.add_argument(
        "--reuse",
        action="store_true",
        help="keep an existing dataset of that name imported from the same files (sizes and contents, "
        "SHA-256) and settings; any difference is refused, naming it",
    )

    info = sub.add_parser("info", help="summary of a dataset")
    info.add_argument("name", help="dataset name or path")
    info.add_argument("--datasets-dir", default=None)
    info.add_argument("--verify", action="store_true", help="recompute the checksums")
    info.add_argument("--json", action="store_true", help="print the manifest as JSON")


def _memory_option(parser: argparse.ArgumentParser) -> None:
    from gearml.datasets.budget import DEFAULT_MAX_MEMORY_GB, ENV_VAR

    parser.add_argument(
        "--max-memory-gb",
        type=float,
        default=None,
        help=f"memory the run may hold in samples, GiB (default ${ENV_VAR} or {DEFAULT_MAX_MEMORY_GB:g})",
    )


def _budget(args: argparse.Namespace):
    from gearml.datasets.budget import memory_budget

    return memory_budget(args.max_memory_gb)


def _split(text: str | None) -> list[str] | None:
    return None if text is None else [t.strip() for t in text.split(",") if t.strip()]


def _channels(args: argparse.Namespace):
    items = (_split(args.channels) or []) + [t.strip() for t in args.channel_list or [] if t.strip()]
    return [int(t) if t.isdigit() else t for t in items] or None


def run(args: argparse.Namespace) -> int:
    return {"generate": _generate, "import": _import, "info": _info}[args.action](args)


def _generate(args) -> int:
    from gearml.datasets.generation import run_generation

    report = run_generation(
        args.config,
        datasets_dir=args.datasets_dir,
        workers=args.workers,
        scheduler=args.scheduler,
        overwrite=args.overwrite,
        progress=not args.no_progress,
        budget=_budget(args),
        allow_large=args.allow_large,
    )
    ds = report.dataset
    state = (
        "cache hit"
        if report.cache_hit
        else (f"{report.n_computed} recordings simulated, {report.n_resumed} resumed")
    )
    print(
        f"{ds.name}: {ds.n_records} records × {ds.n_samples} samples at {ds.fs_hz:g} Hz, "
        f"channels {', '.join(ds.channels)} -> {ds.path} ({state}, {report.wall_time_s:.1f} s)"
    )
    return 0


def _import(args) -> int:
    from gearml.datasets import import_recordings, import_spectraquest
    from gearml.datasets.store import dataset_dir
    from gearml.errors import InputError

    reused = args.reuse and dataset_dir(args.name, args.datasets_dir).exists()

    record_samples = args.record_samples
    record_duration_s = None if record_samples is not None else args.record_duration_s
    if args.spectraquest:
        given = [
            option
            for option, value in (
                ("--pattern", args.pattern),
                ("--manifest", args.manifest),
                ("--label-order", args.label_order),
                ("--channel-names", args.channel_names),
                ("--tachometer-channel", args.tachometer_channel),
                ("--sample-scale", args.sample_scale),
            )
            if value
        ]
        if given:
            raise InputError(f"--spectraquest sets labels and channels itself; drop {', '.join(given)}")
        kwargs = {} if args.fs_hz is None else {"fs_hz": args.fs_hz}
        ds = import_spectraquest(
            args.source,
            args.name,
            record_duration_s=record_duration_s,
            record_samples=record_samples,
            overlap=args.overlap,
            channels=_channels(args),
            datasets_dir=args.datasets_dir,
            overwrite=args.overwrite,
            reuse=args.reuse,
            budget=_budget(args),
            **kwargs,
        )
    else:
        is_glob = args.source is not None and any(c in str(args.source) for c in "*?[")
        if args.source is not None and not is_glob and not Path(args.source).exists():
            if Path(args.source).is_symlink():
                raise InputError(
                    f"{args.source}: a symbolic link that leads nowhere (a loop or a missing target)"
                )
            raise InputError(f"{args.source}: no such file or folder")
        if (args.pattern is None) == (args.manifest is None):
            raise InputError(
                "give the labels with exactly one of --pattern (a regular expression on the file names "
                "with (?P<label>...), e.g. '(?P<label>healthy|broken)') and --manifest (a CSV with "
                "columns file,label), or use --spectraquest for the SpectraQuest file names"
            )
        label_map = None
        if args.label_map:
            pairs = [p.split("=", 1) for p in _split(args.label_map)]
            if any(len(p) != 2 for p in pairs):
                raise InputError(f"--label-map must be code=label pairs, got {args.label_map!r}")
            label_map = dict(pairs)
        ds = import_recordings(
            args.source,
            args.name,
            label_pattern=args.pattern,
            label_map=label_map,
            manifest=None if args.manifest is None else Path(args.manifest).absolute(),
            label_order=_split(args.label_order),
            fs_hz=args.fs_hz,
            record_duration_s=record_duration_s,
            record_samples=record_samples,
            overlap=args.overlap,
            channels=_channels(args),
            channel_names=_split(args.channel_names),
            tachometer_channel=args.tachometer_channel,
            units=args.units,
            datasets_dir=args.datasets_dir,
            overwrite=args.overwrite,
            reuse=args.reuse,
            sample_scale=args.sample_scale,
            budget=_budget(args),
        )
    tach = f", tachometer {ds.tachometer_channel}" if ds.tachometer_channel else ""
    how = ", reused (same files and settings)" if reused else ""
    print(
        f"{ds.name}: {ds.n_records} records × {ds.n_samples} samples at {ds.fs_hz:g} Hz from "
        f"{ds.metadata.recording_id.nunique()} recordings{tach}{how} -> {ds.path}"
    )
    return 0


def _info(args) -> int:
    from gearml.datasets import load

    ds = load(args.name, datasets_dir=args.datasets_dir)
    checked, unchecked = ds.check()  # sizes, the HDF5 layout, the metadata's checksum: StoreError if wrong
    if args.verify:
        ds.verify()
        checked.append("the checksums of both data files")
        unchecked = [u for u in unchecked if "--verify" not in u]
    if args.json:
        print(json.dumps(ds.manifest, indent=2))
        return 0
    print(f"dataset {ds.name} at {ds.path}")
    print(
        f"  {ds.n_records} records × {ds.n_samples} samples, fs = {ds.fs_hz:g} Hz "
        f"({ds.n_samples / ds.fs_hz:g} s per record), {ds.metadata.recording_id.nunique()} recordings"
    )
    channels = ", ".join(
        f"{c} [{ds.units.get(c, '')}]" + (" (tachometer)" if c == ds.tachometer_channel else "")
        for c in ds.channels
    )
    print(f"  channels: {channels}")
    print(
        f"  kind: {ds.manifest.get('kind', '?')}, seed: {ds.manifest.get('seed')}, "
        f"gearml {ds.manifest.get('gearml_version')}"
    )
    print(
        f"  checked: {', '.join(checked)}: ok"
        + (f"; not checked: {'; '.join(unchecked)}" if unchecked else "")
    )
    print(ds.summary().to_string(index=False))
    return 0
