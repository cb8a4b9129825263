"""Labels and operating conditions of imported recordings: from a regular expression on the file names
(named groups ``label`` and any of :data:`LABEL_FIELDS`) or from a manifest CSV (a ``file`` column relative
to the CSV, ``label`` and the same optional columns), typed and checked row by row, and the ordered damage
level of every label (:func:`damage_levels`). Used by :func:`gearml.datasets.importing.import_recordings`;
the columns are listed in its docstring.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from gearml.errors import InputError, quoted
from gearml.paths import check_inside

#: Label columns a file-name pattern or manifest may provide besides ``label``.
LABEL_FIELDS = (
    "load_percent",
    "load_nm",
    "load",
    "load_class",
    "speed_rpm",
    "speed_hz",
    "run",
    "damage_level",
    "recording_id",
)


def labels_from_pattern(
    files: Sequence[Path], pattern: str, label_map: Mapping[str, str] | None = None
) -> pd.DataFrame:
    """One row of labels per file from a regular expression with named groups, searched in the file name."""
    try:
        regex = re.compile(pattern)
    except re.error as exc:
        raise InputError(f"label_pattern {pattern!r} is not a valid regular expression ({exc})") from exc
    if "label" not in regex.groupindex:
        raise InputError(f"label_pattern {pattern!r} needs a named group (?P<label>...)")
    unknown = sorted(set(regex.groupindex) - {"label", *LABEL_FIELDS})
    if unknown:
        raise InputError(
            f"label_pattern {pattern!r}: unknown groups {unknown}; allowed: label, {', '.join(LABEL_FIELDS)}"
            + (" ('repeat' is now 'run')" if "repeat" in unknown else "")
        )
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
                raise InputError(f"{file}: label code {row['label']!r} not in label_map {dict(label_map)}")
            row["label"] = label_map[row["label"]]
        rows.append(row)
    if unmatched:
        raise InputError(
            f"label_pattern {pattern!r} matches {'no' if not rows else 'not every'} file name; "
            f"unmatched: {unmatched[:10]}{' ...' if len(unmatched) > 10 else ''}"
        )
    frame = pd.DataFrame(rows)
    return _typed_labels(frame, [f"file {Path(f).name!r}" for f in frame["file"]])


MAX_MANIFEST_BYTES = 16 * 2**20
"""Largest label manifest read (bytes): a line of about 100 bytes per recording."""


def labels_from_manifest(manifest: str | os.PathLike) -> pd.DataFrame:
    """Labels from a CSV with columns ``file`` and ``label`` (plus optional :data:`LABEL_FIELDS`);
    ``file`` paths are relative to the CSV's folder."""
    manifest = Path(manifest)
    if not manifest.is_file():
        if manifest.exists():  # a folder, a pipe
            raise InputError(
                f"{manifest}: not a regular file (a folder, a pipe or a device); a manifest is a CSV file"
            )
        raise FileNotFoundError(f"{manifest}: manifest CSV not found")
    if manifest.stat().st_size > MAX_MANIFEST_BYTES:
        raise InputError(
            f"{manifest}: larger than {MAX_MANIFEST_BYTES >> 20} MiB (importing.MAX_MANIFEST_BYTES); a label "
            "manifest has a line per recording: is this the manifest?"
        )
    try:
        frame = pd.read_csv(manifest, dtype=str, keep_default_na=False, skipinitialspace=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(f"{manifest}: unreadable manifest CSV ({exc})") from exc
    frame.columns = [str(c).strip() for c in frame.columns]
    missing = {"file", "label"} - set(frame.columns)
    if missing:
        raise InputError(f"{manifest}: columns {sorted(missing)} missing (has {quoted(list(frame.columns))})")
    unknown = set(frame.columns) - {"file", "label", *LABEL_FIELDS}
    if unknown:
        raise InputError(
            f"{manifest}: unknown columns {quoted(sorted(unknown))}; allowed: file, label, "
            f"{', '.join(LABEL_FIELDS)}"
        )
    if frame.empty:
        raise InputError(f"{manifest}: lists no recordings")
    where = [f"{manifest} line {i + 2}" for i in range(len(frame))]
    frame = frame.apply(lambda col: col.str.strip())
    for column in ("file", "label"):
        empty = np.flatnonzero(frame[column].to_numpy() == "")
        if empty.size:
            raise InputError(f"{where[empty[0]]}: empty {column!r}")
    frame["file"] = [
        Path(p) if Path(p).is_absolute() else manifest.parent / p for p in frame["file"].astype(str)
    ]
    for file, line in zip(frame["file"], where, strict=True):  # absolute, '..' or a link out: refused
        check_inside(file, manifest.parent, line)
    return _typed_labels(frame, where)


def _numbers(frame: pd.DataFrame, column: str, where: Sequence[str]) -> pd.Series:
    raw = frame[column].astype(str).str.strip()
    values = pd.to_numeric(raw.where(raw != "", None), errors="coerce").astype(np.float64)
    bad = np.flatnonzero(values.isna().to_numpy() & (raw != "").to_numpy())
    if bad.size:
        raise InputError(f"{where[bad[0]]}: {column} {raw.iloc[bad[0]]!r} is not a number")
    return values


def _typed_labels(frame: pd.DataFrame, where: Sequence[str]) -> pd.DataFrame:
    """Labels with typed condition columns: speed_hz -> speed_rpm, load -> load_class, runs as ints.
    ``where[i]`` names row ``i`` in messages (a manifest line or a file)."""
    frame = frame.reset_index(drop=True).copy()
    frame["label"] = frame["label"].astype(str)
    if "speed_hz" in frame and "speed_rpm" in frame:
        raise InputError(f"{where[0]}: give speed_hz or speed_rpm, not both")
    if "load" in frame and "load_class" in frame:
        raise InputError(f"{where[0]}: give load or load_class, not both")
    for column in ("load_percent", "load_nm", "speed_rpm", "speed_hz"):
        if column in frame:
            frame[column] = _numbers(frame, column, where)
            bad = np.flatnonzero(
                ~(frame[column].isna() | ((frame[column] >= 0) & np.isfinite(frame[column])))
            )
            if bad.size:
                raise InputError(
                    f"{where[bad[0]]}: {column} {frame[column].iloc[bad[0]]:g} is not a finite number >= 0"
                )
    if "speed_hz" in frame:
        frame["speed_rpm"] = frame.pop("speed_hz") * 60.0
    if "load" in frame:
        classes = frame.pop("load").fillna("").astype(str).str.strip()
        numeric = np.flatnonzero(pd.to_numeric(classes, errors="coerce").notna().to_numpy())
        if numeric.size:
            raise InputError(
                f"{where[numeric[0]]}: load {classes.iloc[numeric[0]]!r} is a number; 'load' holds "
                "categories such as high/low: give numeric loads as load_nm (N·m) or load_percent (%)"
            )
        frame["load_class"] = classes
    if "load_class" in frame:
        frame["load_class"] = frame["load_class"].fillna("").astype(str).str.strip()
    for column in ("run", "damage_level"):
        if column in frame:
            values = _numbers(frame, column, where)
            bad = np.flatnonzero(
                ~np.isfinite(values) | (values != np.round(values)) | (values < 0) | (values > MAX_COUNT)
            )
            if bad.size:
                raise InputError(
                    f"{where[bad[0]]}: {column} {quoted(frame[column].iloc[bad[0]])} is not an integer in "
                    f"[0, {MAX_COUNT}]"
                )
            frame[column] = values.astype(np.int64)
    if "load_percent" in frame:
        bad = np.flatnonzero(frame["load_percent"].gt(1000).to_numpy())
        if bad.size:
            raise InputError(
                f"{where[bad[0]]}: load_percent {frame['load_percent'].iloc[bad[0]]:g} out of range [0, 1000]"
            )
    return frame


MAX_COUNT = 10**9
"""Largest ``run`` or ``damage_level`` a label may give (stored as 64-bit integers)."""


def _check_given_levels(labels: pd.DataFrame, label_order: Sequence[str] | None, where: str) -> None:
    """A ``damage_level`` column must give one level per label, another level to every label, and follow
    ``label_order`` when one is given: otherwise the levels would contradict the labels."""
    if "damage_level" not in labels:
        return
    per_label = labels.groupby("label")["damage_level"].unique()
    split = [lab for lab, levels in per_label.items() if len(levels) > 1]
    if split:
        raise InputError(
            f"{where}: label {quoted(split[0])} has several damage_level values {list(per_label[split[0]])}"
        )
    level_of = {lab: int(levels[0]) for lab, levels in per_label.items()}
    shared = sorted({lv for lv in level_of.values() if list(level_of.values()).count(lv) > 1})
    if shared:
        names = sorted(lab for lab, lv in level_of.items() if lv == shared[0])
        raise InputError(
            f"{where}: labels {quoted(names)} share damage_level {shared[0]}; each label has its own"
        )
    if label_order is not None:
        ordered = [lab for lab in label_order if lab in level_of]
        if [level_of[lab] for lab in ordered] != sorted(level_of[lab] for lab in ordered):
            raise InputError(
                f"{where}: damage_level {', '.join(f'{quoted(lab)}={level_of[lab]}' for lab in ordered[:8])} "
                f"contradicts label_order {quoted(list(label_order))} (least to most damaged)"
            )


def damage_levels(labels: Sequence[str], label_order: Sequence[str] | None = None) -> dict[str, int]:
    """Ordered damage level per label (0 = least damaged), following ``label_order``.

    Without ``label_order`` the order is only taken as known for one label or for 'healthy' and one
    other label; more labels need an explicit order (alphabetical is no damage order).
    """
    unique = list(dict.fromkeys(labels))
    if label_order is None:
        if len(unique) > 2 or (len(unique) == 2 and "healthy" not in unique):
            raise InputError(
                f"labels {unique}: give label_order, the labels from least to most damaged (only one "
                "label, or 'healthy' and one other, are ordered without it)"
            )
        label_order = sorted(unique, key=lambda s: (s != "healthy", s))
    if isinstance(label_order, str):
        label_order = [label_order]
    label_order = [str(lab) for lab in label_order]
    duplicated = sorted({lab for lab in label_order if label_order.count(lab) > 1})
    if duplicated:
        raise InputError(f"label_order {label_order} repeats {duplicated}")
    missing = [lab for lab in unique if lab not in label_order]
    if missing:
        raise InputError(f"label_order {label_order} misses labels {missing}")
    return {lab: i for i, lab in enumerate(lab for lab in label_order if lab in unique)}
