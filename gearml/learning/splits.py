"""The splits of an evaluation scheme, grouped by recording, and the healthy reference records.

Records cut from one recording are not independent, so every split here is grouped by the source
recording (``recording_id``): the records of one recording are all in train or all in test, and
:func:`check_disjoint_groups` checks it for every split (``InputError``).

- :func:`scheme_splits`: the splits of a scheme: ``"grouped_cv"`` (StratifiedGroupKFold by recording)
  or ``"leave_one_<condition>_out"`` over any metadata column (``load``, ``speed``, ``run`` or a column
  name; :data:`gearml.conditions.CONDITION_ALIASES`): :func:`leave_one_group_out_splits`.
- :func:`reference_mask`: the healthy records that are the reference in baseline mode.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from sklearn.model_selection import StratifiedGroupKFold

from gearml.conditions import OPERATING_CONDITIONS
from gearml.datasets.metadata import condition_column
from gearml.errors import InputError


@dataclass(frozen=True)
class Split:
    """Indices (into the record table) of one train/test split; ``name`` e.g. ``fold0`` or ``load=20``."""

    name: str
    train_index: np.ndarray
    test_index: np.ndarray


def check_disjoint_groups(splits: Sequence[Split], groups) -> None:
    """Raise ``ValueError`` naming the split and the recordings (groups) that have records on both sides
    of it, or the records that are in both its train and test part."""
    groups = np.asarray(groups)
    for split in splits:
        both = np.intersect1d(split.train_index, split.test_index)
        if both.size:
            raise InputError(f"split {split.name!r}: records {both[:5].tolist()} are in train and test")
        shared = np.intersect1d(groups[split.train_index], groups[split.test_index])
        if shared.size:
            more = f" and {shared.size - 5} more" if shared.size > 5 else ""
            raise InputError(
                f"split {split.name!r}: recordings {shared[:5].tolist()}{more} have records in train and "
                "test (records of one recording must all be on one side)"
            )


def grouped_cv_splits(labels, groups, n_splits: int = 5, seed: int = 0) -> list[Split]:
    """Stratified K-fold over recordings (``groups``); each recording's records stay on one side.

    ``n_splits`` is lowered to the number of recordings of the rarest label when that is smaller
    (StratifiedGroupKFold needs a recording of every label in every fold to stratify); at least 2.
    """
    labels = np.asarray(labels)
    groups = np.asarray(groups)
    if labels.shape != groups.shape:
        raise InputError(f"labels and groups must have equal length, got {labels.shape} and {groups.shape}")
    if n_splits < 2:
        raise InputError(f"n_splits must be >= 2, got {n_splits}")
    per_label = pd.DataFrame({"y": labels, "g": groups}).groupby("y")["g"].nunique()
    n_splits = int(min(n_splits, max(per_label.min(), 2), len(np.unique(groups))))
    if len(np.unique(groups)) < 2:
        raise InputError("grouped cross-validation needs at least 2 recordings (distinct recording_id)")
    splitter = StratifiedGroupKFold(n_splits=n_splits, shuffle=True, random_state=seed)
    splits = [
        Split(f"fold{i}", np.sort(train), np.sort(test))
        for i, (train, test) in enumerate(splitter.split(np.zeros(len(labels)), labels, groups))
    ]
    check_disjoint_groups(splits, groups)
    return splits


def leave_one_group_out_splits(values, groups, name: str = "group") -> list[Split]:
    """One split per distinct value of a condition (``values``, one per record): train on the other
    values, test on this one; split names ``<name>=<value>``.

    A recording has one condition, so the splits are grouped by construction; that is checked (a
    recording at two values raises ``ValueError``).
    """
    values = np.asarray(values)
    groups = np.asarray(groups)
    if values.shape != groups.shape:
        raise InputError(f"values and groups must have equal length, got {values.shape} and {groups.shape}")
    distinct = pd.unique(values)
    if len(distinct) < 2:
        raise InputError(f"leave-one-{name}-out needs at least 2 distinct values, got {list(distinct)}")
    distinct = sorted(distinct, key=lambda v: (isinstance(v, str), v))
    index = np.arange(values.size)
    splits = [Split(f"{name}={format_value(v)}", index[values != v], index[values == v]) for v in distinct]
    check_disjoint_groups(splits, groups)
    return splits


GROUPED_CV = "grouped_cv"


def scheme_condition(scheme: str) -> str | None:
    """The condition a scheme leaves out (``"leave_one_load_out"`` -> ``"load"``), None for grouped CV;
    ``ValueError`` for a name of neither form."""
    if scheme == GROUPED_CV:
        return None
    if scheme.startswith("leave_one_") and scheme.endswith("_out") and len(scheme) > len("leave_one__out"):
        return scheme[len("leave_one_") : -len("_out")]
    raise InputError(
        f"scheme {scheme!r}: use 'grouped_cv' or 'leave_one_<condition>_out' (load, speed, run, a column)"
    )


def scheme_splits(scheme: str, metadata: pd.DataFrame, *, cv_folds: int = 5, seed: int = 0) -> list[Split]:
    """The splits of ``scheme`` over a dataset's ``metadata`` (one row per record, in record order)."""
    groups = metadata["recording_id"].astype(str).to_numpy()
    condition = scheme_condition(scheme)
    if condition is None:
        return grouped_cv_splits(metadata["damage_level"].to_numpy(), groups, n_splits=cv_folds, seed=seed)
    column = condition_column(metadata, condition)
    return leave_one_group_out_splits(metadata[column].to_numpy(), groups, name=condition)


def reference_mask(metadata: pd.DataFrame, fraction: float = 0.5, healthy_level: int = 0) -> np.ndarray:
    """Which records are the healthy baseline (reference) records in baseline mode (True = reference).

    Per healthy recording, its first ``fraction`` of records in time (at least one, and at least one left
    to score); a healthy recording of a single record is a reference when another healthy recording at
    the same condition (speed and load) exists with a lower ``run`` (the first one is scored). Reference
    records are never scored: they stand for the baseline taken at commissioning.
    """
    if not 0.0 < fraction < 1.0:
        raise InputError(f"fraction must be in (0, 1), got {fraction!r}")
    meta = metadata.reset_index(drop=True)
    mask = np.zeros(len(meta), dtype=bool)
    healthy = meta.index[meta["damage_level"].to_numpy() == healthy_level]
    condition = [c for c in OPERATING_CONDITIONS if c in meta]
    for _, rows in meta.loc[healthy].groupby("recording_id", sort=False):
        order = rows.sort_values([c for c in ("start_s", "segment_index") if c in rows]).index
        if len(order) >= 2:
            mask[order[: min(len(order) - 1, max(1, int(math.ceil(fraction * len(order)))))]] = True
    singles = meta.loc[healthy].groupby("recording_id").filter(lambda g: len(g) == 1)
    for _, rows in singles.groupby(condition, dropna=False) if condition else [((), singles)]:
        ordered = rows.sort_values("run").index if "run" in rows else rows.index
        mask[ordered[1:]] = True
    return mask


def format_value(value) -> str:
    """A condition value as a split or metric name shows it (floats with ``%g``)."""
    return f"{value:g}" if isinstance(value, float | np.floating) else str(value)
