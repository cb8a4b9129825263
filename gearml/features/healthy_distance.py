"""Distance from the machine's healthy baseline at the same condition, in units of the healthy spread.

The representations ``"z"`` and ``"z_direction"`` of
:class:`~gearml.features.conditioned.ConditionAwareFeatures` and the damage index
(:mod:`gearml.learning.damage_index`) express every positive feature F of a record against the
healthy reference records of the machine **at the record's own condition**:

    z_j = (log F_j − mean_j) / s_j

- *same condition*: a reference is at a record's condition when every categorical condition is equal
  and every numeric one lies within ``tolerance`` (relative) of it; references are grouped into
  conditions the same way (:func:`condition_groups`). A record whose condition has no reference is
  refused (:class:`~gearml.errors.MissingReferenceError`), unless the caller asks for interpolation
  (then it is marked). References from the record's own recording are left out of the mean when its
  condition has others.
- mean_j: the mean of log F_j over those references.
- s_j: the pooled robust spread of the references, one value per feature for every condition:
  1.4826 · median over all reference records of |log F − median of its condition| · √(n_c / (n_c − 1))
  (conditions with a single reference give none; at least one condition needs two). A spread pooled
  over conditions keeps the unit of z the same at every condition even with two references at each;
  a robust one keeps one odd reference from shrinking every distance.
- :func:`leave_one_out_z`: each reference against the other references of its condition, scaled by
  √((1 + 1/n_c)/(1 + 1/(n_c − 1))) to the variance a new record has against all n_c: the healthy null
  of the index (what "inside the healthy band" is measured against).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from gearml.errors import InputError, MissingReferenceError

#: MAD -> standard deviation of a normal distribution.
MAD_TO_SD = 1.4826
#: The smallest spread (log units) a feature is divided by (a feature constant over the references).
SPREAD_FLOOR = 1e-6

__all__ = ["HealthyBaseline", "condition_groups", "leave_one_out_z", "log_features", "z_direction"]


def log_features(values: np.ndarray) -> np.ndarray:
    """log of non-negative features (0 -> log of the smallest normal float); ``InputError`` for negatives."""
    values = np.asarray(values, dtype=float)
    if (values < 0).any():
        raise InputError(
            "the healthy distance needs non-negative features (signatures, band powers), got values < 0"
        )
    return np.log(np.maximum(values, np.finfo(float).tiny))


def z_direction(z: np.ndarray) -> np.ndarray:
    """[z / ‖z‖, log(‖z‖ / √p)] of every row (p features): the direction in which a record left its
    healthy baseline and how far, apart (a load that scales every distance moves only the last column)."""
    z = np.asarray(z, dtype=float)
    norm = np.sqrt(np.nansum(z * z, axis=1, keepdims=True))
    norm = np.maximum(norm, 1e-12)
    return np.hstack([z / norm, np.log(norm / math.sqrt(z.shape[1]))])


def _key(value):
    if isinstance(value, float | int | np.floating | np.integer) and not isinstance(value, bool):
        return None if math.isnan(float(value)) else float(value)
    return None if value is None else str(value)


def _same(a, b, tolerance: float) -> bool:
    a, b = _key(a), _key(b)
    if isinstance(a, float) and isinstance(b, float):
        return abs(a - b) <= max(tolerance * max(abs(a), abs(b)), 1e-12)
    return a == b


def condition_groups(conditions: pd.DataFrame, columns: list[str], tolerance: float) -> np.ndarray:
    """Group label (0, 1, ...) of every row: rows at the same condition (module docstring) share one; a
    row joins the first group whose first row it matches."""
    rows = list(conditions[columns].itertuples(index=False, name=None)) if columns else [()] * len(conditions)
    firsts: list[tuple] = []
    labels = np.empty(len(rows), dtype=np.int64)
    for i, row in enumerate(rows):
        for g, first in enumerate(firsts):
            if all(_same(a, b, tolerance) for a, b in zip(row, first, strict=True)):
                labels[i] = g
                break
        else:
            firsts.append(row)
            labels[i] = len(firsts) - 1
    return labels


@dataclass
class HealthyBaseline:
    """The healthy references of a machine: log features ``log_ref`` (n_ref, p), their condition group
    ``groups`` (n_ref,), their conditions and recordings, and the pooled robust ``spread`` (p,)."""

    log_ref: np.ndarray
    groups: np.ndarray
    conditions: pd.DataFrame
    columns: list[str]
    tolerance: float
    spread: np.ndarray
    recordings: np.ndarray | None

    @classmethod
    def fit(cls, log_ref, conditions: pd.DataFrame, columns: list[str], tolerance: float) -> HealthyBaseline:
        conditions = conditions.reset_index(drop=True)
        log_ref = np.asarray(log_ref, dtype=float)
        groups = condition_groups(conditions, columns, tolerance)
        deviations = []
        for g in np.unique(groups):
            rows = log_ref[groups == g]
            if len(rows) >= 2:
                deviations.append(
                    np.abs(rows - np.nanmedian(rows, axis=0)) * math.sqrt(len(rows) / (len(rows) - 1))
                )
        if not deviations:
            raise InputError(
                "the healthy distance needs at least two healthy reference records at one condition to "
                f"measure the healthy spread; the references hold {len(log_ref)} record(s), one per condition"
            )
        spread = MAD_TO_SD * np.nanmedian(np.vstack(deviations), axis=0)
        recordings = (
            conditions["recording_id"].astype(str).to_numpy() if "recording_id" in conditions else None
        )
        return cls(
            log_ref, groups, conditions, columns, tolerance, np.maximum(spread, SPREAD_FLOOR), recordings
        )

    def match(self, conditions: pd.DataFrame) -> np.ndarray:
        """The reference group of every record's condition (−1: no reference at it)."""
        firsts = {int(g): int(np.flatnonzero(self.groups == g)[0]) for g in np.unique(self.groups)}
        ref_rows = (
            list(self.conditions[self.columns].itertuples(index=False, name=None)) if self.columns else None
        )
        rows = list(conditions[self.columns].itertuples(index=False, name=None)) if self.columns else None
        out = np.full(len(conditions), -1, dtype=np.int64)
        cache: dict[tuple, int] = {}
        for i in range(len(conditions)):
            if rows is None:
                out[i] = 0
                continue
            row = tuple(_key(v) for v in rows[i])
            if row not in cache:
                cache[row] = -1
                for g, j in firsts.items():
                    if all(_same(a, b, self.tolerance) for a, b in zip(rows[i], ref_rows[j], strict=True)):
                        cache[row] = g
                        break
            out[i] = cache[row]
        return out

    def means(self, groups: np.ndarray, recordings: np.ndarray | None) -> np.ndarray:
        """Mean log features of the references of every record's group (its own recording's left out when
        the group has others)."""
        out = np.empty((len(groups), self.log_ref.shape[1]))
        memo: dict[tuple, np.ndarray] = {}
        for i, g in enumerate(groups):
            own = None if recordings is None or self.recordings is None else recordings[i]
            key = (int(g), own)
            if key not in memo:
                idx = np.flatnonzero(self.groups == g)
                if own is not None:
                    others = idx[self.recordings[idx] != own]
                    idx = others if others.size else idx
                memo[key] = self.log_ref[idx].mean(axis=0)
            out[i] = memo[key]
        return out

    def describe(self, conditions: pd.DataFrame, i: int) -> str:
        return ", ".join(f"{c}={conditions[c].iloc[i]}" for c in self.columns) or "(no condition)"

    def known(self) -> list[dict]:
        firsts = [int(np.flatnonzero(self.groups == g)[0]) for g in np.unique(self.groups)]
        return [{c: self.conditions[c].iloc[j] for c in self.columns} for j in firsts]

    def refuse(self, conditions: pd.DataFrame, missing: np.ndarray) -> MissingReferenceError:
        i = int(np.flatnonzero(missing)[0])
        return MissingReferenceError(
            f"no healthy reference at the condition of record {i} ({self.describe(conditions, i)}): the "
            "damage index compares a record only with the machine's healthy records at its own condition "
            f"(references at {self.known()[:6]}); give healthy recordings at this condition, or ask for a "
            "baseline interpolated between neighbouring conditions (assessed and marked)"
        )


def leave_one_out_z(baseline: HealthyBaseline) -> np.ndarray:
    """z of every reference against the other references of its condition, scaled to a new record's
    variance (module docstring): (n_ref, p); NaN rows for references alone at their condition."""
    Z = np.full_like(baseline.log_ref, np.nan)
    for g in np.unique(baseline.groups):
        idx = np.flatnonzero(baseline.groups == g)
        n = len(idx)
        if n < 2:
            continue
        scale = math.sqrt((1 + 1 / n) / (1 + 1 / (n - 1)))
        total = baseline.log_ref[idx].sum(axis=0)
        for i in idx:
            others = (total - baseline.log_ref[i]) / (n - 1)
            Z[i] = (baseline.log_ref[i] - others) / baseline.spread * scale
    return Z
