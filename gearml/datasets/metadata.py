"""The one builder of per-record metadata rows, and the operating-condition columns of a dataset.

Every record of a dataset has one metadata row (``docs/datasets.md``). Simulations, imported
recordings and the synthetic examples all describe a recording with a :class:`RecordingInfo` and get
its rows from :func:`record_metadata`, so every dataset has the same columns with the same types:

| column | type | meaning |
| --- | --- | --- |
| ``record_id`` | int | row number (set when the dataset is written) |
| ``recording_id`` | str | the recording the record was cut from (the group of grouped splits) |
| ``label`` / ``damage_level`` | str / int | damage state; level 0 = healthy, ordered |
| ``crack_level`` | float | fraction of the full crack length (simulations; NaN otherwise) |
| ``speed_rpm`` | float | nominal input (drive) shaft speed, rev/min (NaN: unknown) |
| ``load_nm`` / ``load_percent`` | float | load torque N·m / load in % (NaN: unknown) |
| ``load_class`` | str | load as a category, e.g. "high" ("" = none) |
| ``snr_db`` | float | SNR of added noise, dB (inf: none added; NaN: unknown, real recordings) |
| ``run`` | int | repetition of the recording at its condition |
| ``source`` | str | "simulation", "recording", "example", ... |
| ``segment_index`` / ``start_s`` | int / float | position of the record in its recording (s) |

plus any extra columns a source adds (``noise_color``, ``file``, ...).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from gearml.conditions import CONDITION_ALIASES, NUMERIC_CONDITIONS
from gearml.errors import InputError

#: Columns every dataset's metadata has, in this order (then the extra columns).
METADATA_COLUMNS = (
    "record_id",
    "recording_id",
    "label",
    "damage_level",
    "crack_level",
    "speed_rpm",
    "load_nm",
    "load_percent",
    "load_class",
    "snr_db",
    "run",
    "source",
    "segment_index",
    "start_s",
)


@dataclass(frozen=True)
class RecordingInfo:
    """What is known about one recording: identity, damage state and operating condition (units in names).

    ``extra``: further per-recording columns (scalars), e.g. ``{"noise_color": "white"}``.
    """

    recording_id: str
    label: str
    damage_level: int
    source: str
    crack_level: float = math.nan
    speed_rpm: float = math.nan
    load_nm: float = math.nan
    load_percent: float = math.nan
    load_class: str = ""
    snr_db: float = math.nan
    run: int = 0
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.recording_id:
            raise InputError("recording_id must not be empty")
        if int(self.damage_level) != self.damage_level or self.damage_level < 0:
            raise InputError(
                f"{self.recording_id}: damage_level must be an integer >= 0, got {self.damage_level!r}"
            )
        for name in NUMERIC_CONDITIONS:
            value = float(getattr(self, name))
            if not (math.isnan(value) or (math.isfinite(value) and value >= 0)):
                raise InputError(f"{self.recording_id}: {name} must be >= 0 or unknown (NaN), got {value!r}")
        clash = set(self.extra) & set(METADATA_COLUMNS)
        if clash:
            raise InputError(f"{self.recording_id}: extra columns {sorted(clash)} are standard columns")


def record_metadata(
    info: RecordingInfo, start_s: Sequence[float], **per_record: Sequence[Any]
) -> pd.DataFrame:
    """Metadata rows of the records cut from one recording: one row per entry of ``start_s`` (s).

    ``per_record``: further columns with one value per record (e.g. ``snr_db`` when the records of a
    recording carry different noise levels; it then replaces the recording's value).
    """
    start_s = np.asarray(start_s, dtype=np.float64)
    n = start_s.size
    columns: dict[str, Any] = {
        "record_id": np.zeros(n, dtype=np.int64),
        "recording_id": [info.recording_id] * n,
        "label": [str(info.label)] * n,
        "damage_level": np.full(n, int(info.damage_level), dtype=np.int64),
        "crack_level": np.full(n, float(info.crack_level)),
        "speed_rpm": np.full(n, float(info.speed_rpm)),
        "load_nm": np.full(n, float(info.load_nm)),
        "load_percent": np.full(n, float(info.load_percent)),
        "load_class": [str(info.load_class)] * n,
        "snr_db": np.full(n, float(info.snr_db)),
        "run": np.full(n, int(info.run), dtype=np.int64),
        "source": [str(info.source)] * n,
        "segment_index": np.arange(n, dtype=np.int64),
        "start_s": start_s,
    }
    for key, value in info.extra.items():
        columns[key] = [value] * n
    for key, values in per_record.items():
        values = np.asarray(values)
        if values.shape != (n,):
            raise InputError(f"{info.recording_id}: column {key!r} has {values.shape} values for {n} records")
        columns[key] = values
    return pd.DataFrame(columns)


def metadata_table(frames: Sequence[pd.DataFrame]) -> pd.DataFrame:
    """Concatenate per-recording frames of :func:`record_metadata`; ``record_id`` = row number."""
    if not frames:
        raise InputError("no recordings: a dataset needs at least one record")
    table = pd.concat(frames, ignore_index=True)
    table["record_id"] = np.arange(len(table), dtype=np.int64)
    return table


def check_metadata(metadata: pd.DataFrame) -> None:
    """``InputError`` naming the missing standard columns (``record_id`` is set on writing)."""
    missing = [c for c in METADATA_COLUMNS if c not in metadata.columns and c != "record_id"]
    if missing:
        raise InputError(f"metadata: columns {missing} missing (has {list(metadata.columns)})")


def condition_column(metadata: pd.DataFrame, condition: str) -> str:
    """The metadata column holding ``condition``: an alias of :data:`gearml.conditions.CONDITION_ALIASES`
    (``"load"`` -> the first complete load column) or a column name itself; ``InputError`` when there is
    none."""
    candidates = CONDITION_ALIASES.get(condition, (condition,))
    for column in candidates:
        if column in metadata and _complete(metadata[column]):
            return column
    known = [c for c in metadata.columns if _complete(metadata[c])]
    raise InputError(
        f"no complete metadata column for condition {condition!r} (looked for {list(candidates)}); "
        f"complete columns: {known}"
    )


def known(values: pd.Series) -> pd.Series:
    """Which values of a metadata column are known: not NaN and, for text columns, not ``""``."""
    if pd.api.types.is_numeric_dtype(values):
        return values.notna()
    return values.notna() & (values.astype(str) != "")


def _complete(values: pd.Series) -> bool:
    return bool(known(values).all())
