"""Import recorded signals into the dataset format: read, label, cut into records, write.

Labels come from a regular expression on the file name (named groups ``label`` and optionally
``load_percent``, ``load_nm``, ``load_class``, ``speed_rpm``, ``speed_hz``, ``run``) or from a manifest
CSV with a ``file`` column (path relative to the CSV) and a ``label`` column plus any of the same
optional columns.
"""

from __future__ import annotations

import glob
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from .metadata import RecordingInfo, metadata_table, record_metadata
from .readers import SUFFIXES, read_recording, recording_id_from_path
from .segment import record_length, segment_channels
from .store import Dataset, dataset_dir, write_dataset

#: Label columns a file-name pattern or manifest may provide besides ``label``.
LABEL_FIELDS = ("load_percent", "load_nm", "load_class", "speed_rpm", "speed_hz", "run", "damage_level")

#: SpectraQuest file names: ``{h,b}30hz{load %}.csv.gz``.
SPECTRAQUEST_PATTERN = (
    r"^(?P<label>[hb])(?P<speed_hz>\d+(?:\.\d+)?)hz(?P<load_percent>\d+(?:\.\d+)?)\.csv(?:\.gz)?$"
)
SPECTRAQUEST_LABELS = {"h": "healthy", "b": "broken"}
#: ASSUMPTION: the publisher does not document the SpectraQuest sampling rate. The default equals the
#: paper's 5120 Hz so a 2 s record has the paper's 10240 samples; pass the true rate when known
#: (time-domain and order/bin features do not depend on it, features in Hz scale with it).
SPECTRAQUEST_ASSUMED_FS_HZ = 5120.0


def find_recordings(source: str | os.PathLike | Sequence[str | os.PathLike]) -> list[Path]:
    """Files to import: a folder (every supported file in it, sorted), a glob, or a list of files."""
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if path.is_dir():
            files = sorted(p for p in path.iterdir() if p.is_file() and p.name.lower().endswith(SUFFIXES))
        elif any(ch in str(source) for ch in "*?["):
            files = sorted(Path(p) for p in glob.glob(str(source)) if Path(p).is_file())
        else:
            files = [path]
    else:
        files = [Path(p) for p in source]
    if not files:
        raise FileNotFoundError(f"{source}: no recordings found (supported: {', '.join(SUFFIXES)})")
    return files


def labels_from_pattern(
    files: Sequence[Path], pattern: str, label_map: Mapping[str, str] | None = None
) -> pd.DataFrame:
    """One row of labels per file from a regular expression with named groups, searched in the file name."""
    try:
        regex = re.compile(pattern)
    except re.error as exc:
        raise ValueError(f"label_pattern {pattern!r} is not a valid regular expression ({exc})") from exc
    if "label" not in regex.groupindex:
        raise ValueError(f"label_pattern {pattern!r} needs a named group (?P<label>...)")
    rows = []
    unmatched = []
    for file in files:
        match = regex.search(file.name)
        if match is None:
            unmatched.append(file.name)
            continue
        row = {"file": file, **{k: v for k, v in match.groupdict().items() if v is not None}}
        if label_map is not None:
            if row["label"] not in label_map:
                raise ValueError(f"{file}: label code {row['label']!r} not in label_map {dict(label_map)}")
            row["label"] = label_map[row["label"]]
        rows.append(row)
    if unmatched:
        raise ValueError(
            f"label_pattern {pattern!r} matches {'no' if not rows else 'not every'} file name; "
            f"unmatched: {unmatched[:10]}{' ...' if len(unmatched) > 10 else ''}"
        )
    return _typed_labels(pd.DataFrame(rows), source=f"label_pattern {pattern!r}")


def labels_from_manifest(manifest_csv: str | os.PathLike) -> pd.DataFrame:
    """Labels from a CSV with columns ``file`` and ``label`` (plus optional :data:`LABEL_FIELDS`)."""
    manifest_csv = Path(manifest_csv)
    try:
        frame = pd.read_csv(manifest_csv)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ValueError(f"{manifest_csv}: unreadable manifest CSV ({exc})") from exc
    missing = {"file", "label"} - set(frame.columns)
    if missing:
        raise ValueError(f"{manifest_csv}: columns {sorted(missing)} missing (has {list(frame.columns)})")
    unknown = set(frame.columns) - {"file", "label", "recording_id", *LABEL_FIELDS}
    if unknown:
        raise ValueError(
            f"{manifest_csv}: unknown columns {sorted(unknown)}; allowed: file, label, {LABEL_FIELDS}"
        )
    frame["file"] = [
        p if Path(p).is_absolute() else manifest_csv.parent / p for p in frame["file"].astype(str)
    ]
    frame["file"] = frame["file"].map(Path)
    return _typed_labels(frame, source=str(manifest_csv))


def _typed_labels(frame: pd.DataFrame, source: str) -> pd.DataFrame:
    frame = frame.copy()
    frame["label"] = frame["label"].astype(str)
    for column in ("load_percent", "load_nm", "speed_rpm", "speed_hz"):
        if column in frame:
            frame[column] = pd.to_numeric(frame[column], errors="raise").astype(np.float64)
    if "speed_hz" in frame:
        frame["speed_rpm"] = frame.pop("speed_hz") * 60.0
    for column in ("run", "damage_level"):
        if column in frame:
            frame[column] = pd.to_numeric(frame[column], errors="raise").astype(np.int64)
    if "load_percent" in frame and (
        frame["load_percent"].lt(0).any() or frame["load_percent"].gt(100 * 10).any()
    ):
        raise ValueError(f"{source}: load_percent out of range [0, 1000]")
    return frame


def damage_levels(labels: Sequence[str], label_order: Sequence[str] | None = None) -> dict[str, int]:
    """Ordered damage level per label: ``label_order`` if given, else 'healthy' first then sorted."""
    unique = list(dict.fromkeys(labels))
    if label_order is None:
        label_order = sorted(unique, key=lambda s: (s != "healthy", s))
    missing = [lab for lab in unique if lab not in label_order]
    if missing:
        raise ValueError(f"label_order {list(label_order)} misses labels {missing}")
    return {lab: i for i, lab in enumerate(lab for lab in label_order if lab in unique)}


def import_recordings(
    source: str | os.PathLike | Sequence[str | os.PathLike] | None,
    name: str,
    *,
    label_pattern: str | None = None,
    label_map: Mapping[str, str] | None = None,
    manifest_csv: str | os.PathLike | None = None,
    label_order: Sequence[str] | None = None,
    fs_hz: float | None = None,
    record_duration_s: float | None = 2.0,
    record_samples: int | None = None,
    overlap: float = 0.0,
    max_records_per_recording: int | None = None,
    channels: Sequence[str | int] | None = None,
    header: bool | None = None,
    units: str = "recorder units",
    source_tag: str = "recording",
    datasets_dir: str | os.PathLike | None = None,
    overwrite: bool = False,
) -> Dataset:
    """Read, label and segment recordings and write them as dataset ``name`` under ``datasets/``.

    Labels: ``label_pattern`` (regex on file names, optional ``label_map`` code -> label) or
    ``manifest_csv`` (then ``source`` may be None: the manifest lists the files). Records are
    ``record_samples`` long or ``record_duration_s`` (s) at the recordings' rate, with fractional
    ``overlap``; every record keeps its ``recording_id`` (the file name without suffix).
    All files are read and checked before anything is written.
    """
    if (label_pattern is None) == (manifest_csv is None):
        raise ValueError("give exactly one of label_pattern and manifest_csv")
    if record_samples is not None:
        record_duration_s = None
    if manifest_csv is not None:
        labels = labels_from_manifest(manifest_csv)
        if source is not None:
            wanted = {p.resolve() for p in find_recordings(source)}
            labels = labels[[Path(f).resolve() in wanted for f in labels["file"]]]
            if labels.empty:
                raise ValueError(f"{manifest_csv}: lists none of the files in {source}")
    else:
        labels = labels_from_pattern(find_recordings(source), label_pattern, label_map)
    levels = damage_levels(labels["label"].tolist(), label_order)

    signals: dict[str, list[np.ndarray]] = {}
    rows: list[pd.DataFrame] = []
    fs_seen: tuple[float, Path] | None = None
    channel_names: tuple[str, ...] | None = None
    for _, label_row in labels.iterrows():
        file = Path(label_row["file"])
        rec = read_recording(file, fs_hz=fs_hz, channels=channels, header=header)
        if fs_seen is None:
            fs_seen = (rec.fs_hz, file)
        elif not np.isclose(rec.fs_hz, fs_seen[0], rtol=1e-9):
            raise ValueError(
                f"{file}: sampling rate {rec.fs_hz} Hz differs from {fs_seen[0]} Hz of {fs_seen[1]}; "
                "one dataset has one rate"
            )
        if channel_names is None:
            channel_names = rec.channels
        elif rec.channels != channel_names:
            raise ValueError(
                f"{file}: channels {rec.channels} differ from {channel_names} of {labels['file'].iloc[0]}"
            )
        n = record_length(rec.fs_hz, record_duration_s, record_samples)
        cut, starts = segment_channels(rec.signals, n, overlap, max_records_per_recording, name=str(file))
        for channel, records in cut.items():
            signals.setdefault(channel, []).append(records)
        recording_id = str(label_row.get("recording_id", "") or recording_id_from_path(file))
        level = (
            int(label_row["damage_level"])
            if "damage_level" in label_row and pd.notna(label_row["damage_level"])
            else levels[label_row["label"]]
        )
        info = RecordingInfo(
            recording_id=recording_id,
            label=label_row["label"],
            damage_level=level,
            source=source_tag,
            speed_rpm=float(label_row.get("speed_rpm", np.nan)),
            load_nm=float(label_row.get("load_nm", np.nan)),
            load_percent=float(label_row.get("load_percent", np.nan)),
            load_class=str(label_row.get("load_class", "") or ""),
            run=int(label_row["run"]) if pd.notna(label_row.get("run", np.nan)) else 0,
            extra={"file": file.name},
        )
        rows.append(record_metadata(info, starts / rec.fs_hz))
    metadata = metadata_table(rows)
    fs = fs_seen[0]
    config = {
        "kind": "import",
        "files": [str(Path(f)) for f in labels["file"]],
        "label_pattern": label_pattern,
        "label_map": dict(label_map) if label_map else None,
        "manifest_csv": str(manifest_csv) if manifest_csv else None,
        "fs_hz": fs,
        "record_samples": int(next(iter(signals.values()))[0].shape[1]),
        "overlap": overlap,
        "channels": list(channel_names),
        "label_order": list(levels),
    }
    return write_dataset(
        dataset_dir(name, datasets_dir),
        {c: np.concatenate(v, axis=0) for c, v in signals.items()},
        metadata,
        fs,
        units={c: units for c in channel_names},
        config=config,
        extra={"kind": "import", "source": source_tag},
        overwrite=overwrite,
    )


def import_spectraquest(
    source_dir: str | os.PathLike,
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
    )
