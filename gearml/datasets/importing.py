"""Import recorded signals into the dataset format: read, label, cut into records, write.

Labels come from a regular expression on the file name (named groups ``label`` and optionally the
:data:`gearml.datasets.labels.LABEL_FIELDS`) or from a manifest CSV with a ``file`` column (path relative
to the CSV), a ``label`` column and any of the same optional columns:

| column | metadata | meaning |
| --- | --- | --- |
| ``speed_rpm`` / ``speed_hz`` | ``speed_rpm`` | input shaft speed (``speed_hz`` is converted, × 60) |
| ``load_nm`` / ``load_percent`` | same | numeric load with its unit |
| ``load`` / ``load_class`` | ``load_class`` | load as a category ("high", "low"); numbers here are refused |
| ``run`` | ``run`` | repetition at one condition (integer) |
| ``damage_level``, ``recording_id`` | same | override the level from ``label_order`` / the file-name id |

The recordings of a folder (or glob) must lie inside that folder, a file given alone inside its own
folder, and a manifest's inside the manifest's folder, once symbolic links and ``..`` are resolved (the
folder itself may be anywhere, or a link); pipes, devices and folders are not recordings.

Everything that can be checked without reading a recording (the dataset name, an existing folder,
parameters, labels, that every file exists) is checked first; then every file is read and checked, and
only then is anything written.
"""

from __future__ import annotations

import glob
import json
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from gearml.errors import InputError, quoted
from gearml.paths import check_inside

from .budget import MemoryBudget, array_bytes, budget_of
from .folders import deferred_interrupts, interrupt_checkpoint
from .labels import (
    _check_given_levels,
    damage_levels,
    labels_from_manifest,
    labels_from_pattern,
)
from .metadata import RecordingInfo, metadata_table, record_metadata
from .readers import SUFFIXES, check_fs_hz, check_sample_scale, read_recording, recording_id_from_path
from .segment import record_length, segment_channels, segment_starts
from .store import (
    Dataset,
    check_target,
    dataset_dir,
    load,
    sha256_file,
    write_dataset,
)

#: SpectraQuest file names: ``{h,b}30hz{load %}.csv.gz``.
SPECTRAQUEST_PATTERN = (
    r"^(?P<label>[hb])(?P<speed_hz>\d+(?:\.\d+)?)hz(?P<load_percent>\d+(?:\.\d+)?)\.csv(?:\.gz)?$"
)
SPECTRAQUEST_LABELS = {"h": "healthy", "b": "broken"}
#: ASSUMPTION: the publisher does not document the SpectraQuest sampling rate. The default equals the
#: paper's 5120 Hz so a 2 s record has the paper's 10240 samples; pass the true rate when known
#: (time-domain and order/bin features do not depend on it, features in Hz scale with it).
SPECTRAQUEST_ASSUMED_FS_HZ = 5120.0


def _is_glob(text: str) -> bool:
    return any(ch in text for ch in "*?[")


def _glob_root(pattern: str) -> Path:
    """The folder a glob searches: its leading components without wildcards."""
    parts = Path(pattern).parts
    fixed = parts[: next(i for i, part in enumerate(parts) if _is_glob(part))]
    return Path(*fixed) if fixed else Path(".")


def find_recordings(source: str | os.PathLike | Sequence[str | os.PathLike]) -> list[Path]:
    """Files to import: a folder (every supported file in it, sorted), a glob, or a list of files.

    A folder's or glob's files must lie inside its folder, and a file given alone inside its own folder
    (:func:`_check_inside`): a symbolic link to a file elsewhere is refused."""
    more = ""
    if isinstance(source, (str, os.PathLike)):
        if not str(source).strip():  # Path("") is the current folder: never read what was not named
            raise InputError("a recording path is empty (''): give a file, folder or glob")
        path = Path(source)
        if path.is_dir():
            files = sorted(p for p in path.iterdir() if p.is_file() and p.name.lower().endswith(SUFFIXES))
            for file in files:
                check_inside(file, path)
            if not files and any(p.is_dir() for p in path.iterdir()):
                more = "; its subfolders are not searched: give them"
        elif _is_glob(str(source)) and not path.exists():  # a file named 'a[1].csv' is taken as named
            files = sorted(Path(p) for p in glob.glob(str(source)) if Path(p).is_file())
            for file in files:
                check_inside(file, _glob_root(str(source)))
        else:
            files = [path]
            check_inside(path, path.parent)  # a link to a file elsewhere: refused like in a folder
    else:
        files = [Path(p) for p in source]
    if not files:
        raise FileNotFoundError(f"{source}: no recordings found (supported: {', '.join(SUFFIXES)}){more}")
    return files


def _check_pulses(file, name: str, tach: np.ndarray, fs_hz: float) -> None:
    """:class:`InputError` unless the tachometer channel ``name`` of ``file`` is a regular pulse train
    (:func:`gearml.signals.tachometer.pulse_times`): a vibration channel named as the tachometer would
    give every order feature a wrong shaft speed."""
    from gearml.signals.tachometer import pulse_times

    try:
        pulse_times(tach, fs_hz)
    except InputError as exc:
        raise InputError(
            f"{file}: tachometer_channel {name!r}: {exc}; is it the tachometer (--tachometer-channel)?"
        ) from exc


def _check_exist(files: Sequence[str | os.PathLike], what: str) -> None:
    special = [str(f) for f in files if Path(f).exists() and not Path(f).is_file()]
    if special:
        more = f" ({what} {len(special)} such paths)" if len(special) > 1 else ""
        raise InputError(
            f"{special[0]}: not a regular file (a folder, a pipe or a device){more}; a recording is a file"
        )
    absent = [str(f) for f in files if not Path(f).is_file()]
    if absent:
        raise FileNotFoundError(
            f"{what} {len(absent)} recording(s) that do not exist: {absent[:5]}"
            + (" ..." if len(absent) > 5 else "")
        )


def _manifest_path(manifest: str | os.PathLike, source) -> Path:
    """A relative manifest path is looked up in the recordings' folder: ``source`` when it is a folder,
    else the one folder every listed file is in; with neither it is relative to the working directory."""
    path = Path(manifest)
    if path.is_absolute() or source is None:
        return path
    if isinstance(source, (str, os.PathLike)):
        return Path(source) / path if Path(source).is_dir() else path
    parents = {Path(p).parent for p in source}
    return next(iter(parents)) / path if len(parents) == 1 else path


def import_recordings(
    source: str | os.PathLike | Sequence[str | os.PathLike] | None,
    name: str,
    *,
    label_pattern: str | None = None,
    label_map: Mapping[str, str] | None = None,
    manifest: str | os.PathLike | None = None,
    label_order: Sequence[str] | None = None,
    fs_hz: float | None = None,
    record_duration_s: float | None = 2.0,
    record_samples: int | None = None,
    overlap: float = 0.0,
    max_records_per_recording: int | None = None,
    channels: Sequence[str | int] | None = None,
    channel_names: Sequence[str] | None = None,
    tachometer_channel: str | None = None,
    header: bool | None = None,
    units: str | Mapping[str, str] = "recorder units",
    source_tag: str = "recording",
    datasets_dir: str | os.PathLike | None = None,
    overwrite: bool = False,
    reuse: bool = False,
    manifest_csv: str | os.PathLike | None = None,
    sample_scale: float | str | None = None,
    budget: MemoryBudget | None = None,
) -> Dataset:
    """Read, label and segment recordings and write them as dataset ``name`` under ``datasets/``.

    ``source``: a folder (its supported files), a glob or a list of files; None with a ``manifest``
    (the manifest lists the files). Labels: ``label_pattern`` (regex on file names, optional
    ``label_map`` code -> label) or ``manifest`` (CSV ``file,label[,speed_hz|speed_rpm][,load|load_nm|
    load_percent][,run]``; a relative path is looked up in the recordings' folder, see
    :func:`_manifest_path`; with a ``source`` only the listed files found there are imported).
    ``label_order``: labels from least to most damaged (needed for more than 'healthy' + one label).
    Records are ``record_samples`` long or ``record_duration_s`` (s) at the recordings' rate, with
    fractional ``overlap``; every record keeps its ``recording_id`` (the file name without suffix).
    ``channel_names`` names the columns of files without names (e.g. ``["input_accel",
    "output_accel", "tach"]``), ``channels`` keeps a subset, ``tachometer_channel`` marks the one that is
    a tachometer (it stays a channel; the manifest records it as ``tachometer_channel``). ``units``: one
    unit for every channel or channel -> unit (the unit of the values after ``sample_scale``, the physical
    value of one count of integer samples: :func:`gearml.datasets.readers.read_recording`).
    ``manifest_csv``: deprecated spelling of ``manifest``. ``budget``: the run's memory budget
    (:mod:`gearml.datasets.budget`; default 4 GiB or ``$GEARML_MAX_MEMORY_GB``), charged with every
    file while it is read, the records kept (before they are cut: an overlap that multiplies them is
    refused unread) and the HDF5 file built at the end; a refusal names the option that raises it.

    An existing dataset ``name`` is replaced with ``overwrite``; with ``reuse`` it is returned as it is
    when it was imported from this same request (:func:`import_request`: the files with their sizes and
    contents (SHA-256), the manifest's content, every setting), and any difference is refused
    (``InputError`` naming it), so a changed setting never gets the stale dataset back.
    """
    if overwrite and reuse:
        raise InputError("give overwrite or reuse, not both")
    if manifest_csv is not None:
        warnings.warn("manifest_csv is deprecated; use manifest", DeprecationWarning, stacklevel=2)
        if manifest is not None:
            raise InputError("give manifest or manifest_csv (deprecated), not both")
        manifest = manifest_csv
    # 1. everything that needs no recording: the target folder first, then the parameters
    target = dataset_dir(name, datasets_dir)
    try:
        check_target(target, overwrite or reuse)
    except FileExistsError as error:
        raise FileExistsError(
            f"{error}, or reuse=True (--reuse) to keep it if it was imported from the same files and settings"
        ) from None
    if (label_pattern is None) == (manifest is None):
        raise InputError("give exactly one of label_pattern and manifest")
    if record_samples is not None:
        record_duration_s = None
    fs_hz = check_fs_hz(fs_hz)
    if fs_hz is not None or record_samples is not None:
        record_length(fs_hz or 1.0, record_duration_s, record_samples)  # a bad length (or none)
    elif not (record_duration_s is not None and 0 < record_duration_s < math.inf):
        raise InputError(f"record_duration_s must be a positive duration in s, got {record_duration_s!r}")
    segment_starts(1, 1, overlap, max_records_per_recording, name="import")  # checks both parameters
    sample_scale = check_sample_scale(sample_scale)
    budget = budget_of(budget)
    if tachometer_channel is not None:
        names = list(channel_names) if channel_names is not None else None
        if names is not None and tachometer_channel not in names:
            raise InputError(f"tachometer_channel {tachometer_channel!r} is not one of channel_names {names}")
    if manifest is not None:
        manifest_file = _manifest_path(manifest, source)
        labels = labels_from_manifest(manifest_file)
        _check_exist(labels["file"], f"{manifest_file} lists")
        if source is not None:
            wanted = {p.resolve() for p in find_recordings(source)}
            labels = labels[[Path(f).resolve() in wanted for f in labels["file"]]].reset_index(drop=True)
            if labels.empty:
                raise InputError(f"{manifest_file}: lists none of the files in {source}")
    else:
        manifest_file = None
        found = find_recordings(source)
        _check_exist(found, f"{source} holds" if isinstance(source, (str, os.PathLike)) else "source lists")
        labels = labels_from_pattern(found, label_pattern, label_map)
    files = [Path(f) for f in labels["file"]]
    resolved = [f.resolve() for f in files]
    repeated = sorted({f.name for f, r in zip(files, resolved, strict=True) if resolved.count(r) > 1})
    if repeated:
        raise InputError(f"{manifest_file or 'label_pattern'}: files listed more than once: {repeated}")
    ids = [
        str(row.get("recording_id") or recording_id_from_path(f))
        for row, f in zip(labels.to_dict("records"), files, strict=True)
    ]
    clashing = sorted({i for i in ids if ids.count(i) > 1})
    if clashing:
        raise InputError(
            f"recording ids {clashing} repeat (same file name in two folders?); give a recording_id column"
        )
    levels = damage_levels(labels["label"].tolist(), label_order)
    _check_given_levels(labels, label_order, str(manifest_file or "label_pattern"))
    settings = {
        "label_pattern": label_pattern,
        "label_map": label_map,
        "label_order": label_order,
        "fs_hz": fs_hz,
        "record_duration_s": record_duration_s,
        "record_samples": record_samples,
        "overlap": overlap,
        "max_records_per_recording": max_records_per_recording,
        "channels": channels,
        "channel_names": channel_names,
        "tachometer_channel": tachometer_channel,
        "header": header,
        "units": units,
        "source_tag": source_tag,
        "sample_scale": sample_scale,
    }
    request = import_request(files, manifest_file, settings)
    if reuse and target.exists():
        return _reused(target, request)

    # 2. read and check every file; 3. write (Ctrl-C stops at the next file or block, never half-way)
    with deferred_interrupts():
        signals: dict[str, list[np.ndarray]] = {}
        rows: list[pd.DataFrame] = []
        fs_seen: tuple[float, Path] | None = None
        reserved = 0  # bytes charged for the HDF5 file, handed to write_dataset (which charges it itself)
        channel_seen: tuple[tuple[str, ...], Path] | None = None
        for label_row, file, recording_id in zip(labels.to_dict("records"), files, ids, strict=True):
            interrupt_checkpoint()
            rec = read_recording(
                file,
                fs_hz=fs_hz,
                channels=channels,
                channel_names=channel_names,
                tachometer_channel=tachometer_channel,
                header=header,
                sample_scale=sample_scale,
                budget=budget,
            )
            held = budget.charge(array_bytes(rec.n_samples, len(rec.channels)), f"{file}: its samples")
            if tachometer_channel is not None:
                _check_pulses(file, rec.tachometer_channel, rec.signals[rec.tachometer_channel], rec.fs_hz)
            if fs_seen is None:
                fs_seen = (rec.fs_hz, file)
            elif not np.isclose(rec.fs_hz, fs_seen[0], rtol=1e-9):
                raise InputError(
                    f"{file}: sampling rate {rec.fs_hz:g} Hz differs from {fs_seen[0]:g} Hz of {fs_seen[1]}; "
                    "one dataset has one rate"
                )
            if channel_seen is None:
                channel_seen = (rec.channels, file)
            elif rec.channels != channel_seen[0]:
                raise InputError(
                    f"{file}: channels {list(rec.channels)} differ from {list(channel_seen[0])} "
                    f"of {channel_seen[1]}"
                )
            n = record_length(rec.fs_hz, record_duration_s, record_samples)
            starts = segment_starts(
                rec.n_samples, n, overlap, max_records_per_recording, name=f"{file}[{rec.channels[0]}]"
            )
            kept = array_bytes(len(starts), n, len(rec.channels))
            budget.charge(  # the records, kept until written, and their share of the HDF5 file built then
                2 * kept,
                f"{file}: {len(starts)} records of {n} samples × {len(rec.channels)} channel(s) "
                f"(overlap {overlap:.10g}), and the dataset file written from them",
            )
            reserved += kept
            cut, starts = segment_channels(rec.signals, n, overlap, max_records_per_recording, name=str(file))
            budget.release(held)
            rec_fs = rec.fs_hz
            del rec
            for channel, records in cut.items():
                signals.setdefault(channel, []).append(records)
            info = RecordingInfo(
                recording_id=recording_id,
                label=label_row["label"],
                damage_level=int(label_row.get("damage_level", levels[label_row["label"]])),
                source=source_tag,
                speed_rpm=float(label_row.get("speed_rpm", math.nan)),
                load_nm=float(label_row.get("load_nm", math.nan)),
                load_percent=float(label_row.get("load_percent", math.nan)),
                load_class=str(label_row.get("load_class", "") or ""),
                run=int(label_row.get("run", 0)),
                extra={"file": file.name},
            )
            rows.append(record_metadata(info, starts / rec_fs))
        metadata = metadata_table(rows)
        fs = fs_seen[0]
        channel_list = list(channel_seen[0])
        unit_of = dict(units) if isinstance(units, Mapping) else {c: str(units) for c in channel_list}
        unknown_units = sorted(set(unit_of) - set(channel_list))
        if unknown_units:
            raise InputError(f"units for unknown channels {unknown_units}; channels: {channel_list}")
        config = {
            "kind": "import",
            "files": [str(f) for f in files],
            "label_pattern": label_pattern,
            "label_map": dict(label_map) if label_map else None,
            "manifest": str(manifest_file) if manifest_file else None,
            "fs_hz": fs,
            "record_samples": int(next(iter(signals.values()))[0].shape[1]),
            "overlap": overlap,
            "channel_names": list(channel_names) if channel_names is not None else None,
            "channels": channel_list,
            "tachometer_channel": tachometer_channel,
            "label_order": list(levels),
            "request": request,
        }
        # 3. write (atomically; an existing dataset is replaced only once the new one is complete)
        budget.release(reserved)
        return write_dataset(
            target,
            signals,  # a list of blocks per channel: written one after the other, never concatenated
            metadata,
            fs,
            units={c: unit_of.get(c, "") for c in channel_list},
            config=config,
            extra={"kind": "import", "source": source_tag},
            tachometer_channel=tachometer_channel,
            overwrite=overwrite,
            budget=budget,
        )


FILE_IDENTITY = "sha256"
"""How an import request identifies its files: by content (a file touched or copied keeps its
identity, one rewritten with the same size and time does not)."""


def import_request(files: Sequence[Path], manifest_file: Path | None, settings: Mapping) -> dict:
    """What an import is made from, as stored in its manifest and compared on reuse: each file's
    resolved path, size (bytes) and SHA-256 of its content, the manifest's path and SHA-256, and the
    settings as given (JSON values)."""

    def described(path: Path) -> list:
        return [str(path.resolve()), int(path.stat().st_size), sha256_file(path)]

    manifest = None
    if manifest_file is not None:
        manifest = [str(Path(manifest_file).resolve()), sha256_file(Path(manifest_file))]
    as_json = json.loads(json.dumps(dict(settings), default=list))
    return {
        "file_identity": FILE_IDENTITY,
        "files": sorted(described(Path(f)) for f in files),
        "manifest": manifest,
        "settings": as_json,
    }


def _reused(target: Path, request: dict) -> Dataset:
    """The dataset at ``target`` when it was imported from ``request``; ``InputError`` naming the first
    difference otherwise."""
    dataset = load(target)
    stored = (dataset.manifest.get("config") or {}).get("request")
    again = "delete the folder to re-import, or rename the dataset"
    if stored is None:
        raise InputError(
            f"dataset at {target} was imported before gearml recorded its imports' settings; {again}"
        )
    if stored.get("file_identity") != request["file_identity"]:
        raise InputError(
            f"dataset at {target} was imported by a gearml that knew its files by size and modification "
            f"time only, not by content; {again}"
        )
    keys = sorted(set(stored["settings"]) | set(request["settings"]))  # a setting added since: None
    differing = [k for k in keys if stored["settings"].get(k) != request["settings"].get(k)]
    if differing:
        key = differing[0]
        raise InputError(
            f"dataset at {target} was imported with {key}={quoted(stored['settings'].get(key))}, this import "
            f"asks for {quoted(request['settings'].get(key))}; {again}"
        )
    if stored["manifest"] != request["manifest"]:
        raise InputError(
            f"dataset at {target} was imported from another manifest or its content changed; {again}"
        )
    old = {f[0]: f for f in stored["files"]}
    new = {f[0]: f for f in request["files"]}
    for what, names in (
        ("holds files this import leaves out", sorted(set(old) - set(new))),
        ("lacks files this import reads", sorted(set(new) - set(old))),
        ("was imported from files changed since", sorted(f for f in set(old) & set(new) if old[f] != new[f])),
    ):
        if names:
            shown = [Path(f).name for f in names[:3]] + (["..."] if len(names) > 3 else [])
            where = Path(names[0]).parent
            raise InputError(f"dataset at {target} {what} ({', '.join(shown)} in {where}); {again}")
    return dataset


def import_spectraquest(
    source_dir: str | os.PathLike | Sequence[str | os.PathLike],
    name: str = "spectraquest",
    *,
    fs_hz: float = SPECTRAQUEST_ASSUMED_FS_HZ,
    record_duration_s: float | None = 2.0,
    record_samples: int | None = None,
    overlap: float = 0.0,
    channels: Sequence[str | int] | None = None,
    max_records_per_recording: int | None = None,
    datasets_dir: str | os.PathLike | None = None,
    overwrite: bool = False,
    reuse: bool = False,
    budget: MemoryBudget | None = None,
) -> Dataset:
    """Import the SpectraQuest recordings ``{h,b}30hz{L}.csv.gz``: labels healthy/broken (levels 0/1),
    ``load_percent`` and ``speed_rpm`` from the file name, channels a1..a4 (recorder units).

    ``fs_hz`` defaults to :data:`SPECTRAQUEST_ASSUMED_FS_HZ`, an assumption (the rate is undocumented).
    """
    return import_recordings(
        source_dir,
        name,
        label_pattern=SPECTRAQUEST_PATTERN,
        label_map=SPECTRAQUEST_LABELS,
        label_order=("healthy", "broken"),
        fs_hz=fs_hz,
        record_duration_s=record_duration_s,
        record_samples=record_samples,
        overlap=overlap,
        channels=channels,
        header=True,
        max_records_per_recording=max_records_per_recording,
        source_tag="spectraquest",
        datasets_dir=datasets_dir,
        overwrite=overwrite,
        reuse=reuse,
        budget=budget,
    )
