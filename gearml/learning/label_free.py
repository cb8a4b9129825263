"""Label-free assessment of a dataset with reference records: the damage index alone, the shipped thresholds.

What a machine with no damaged recording gets: every scored record (not a reference) is called healthy
(D ≤ T) or damaged from the damage index (:mod:`gearml.learning.damage_index`) against the healthy
references at its condition, with a severity and the components outside their bands. On a labelled
dataset this is scored against the labels without having used them: :func:`label_free_assessment`
returns a :class:`LabelFreeResult` (``metrics()``: ``label_free_accuracy`` healthy vs damaged, its
balanced accuracy, the recall of every state, ``label_free_pair_order`` = the share of record pairs of
different states that the index orders; ``named()``: per damaged state, which components left their band
and how often each is the largest; ``to_dataframe()``; ``plot()`` and ``plot_components()``).
``gearml train`` runs it for every model whose features are component signatures against the healthy
baseline, prints it and logs it to the model's run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .damage_index import IndexThresholds, damage_index, index_features_step, shipped_thresholds
from .evaluation import metric_key

__all__ = [
    "LabelFreeResult",
    "balanced_accuracy",
    "best_threshold",
    "fit_thresholds",
    "label_free_assessment",
    "pair_order",
]


def pair_order(score, level, within=None) -> float:
    """Share of record pairs of different ``level`` that ``score`` orders (ties count half): a
    multi-level AUC; ``within``: only pairs sharing this key (e.g. the condition)."""
    score, level = np.asarray(score, float), np.asarray(level, float)
    groups = (
        [np.arange(len(score))]
        if within is None
        else [np.flatnonzero(np.asarray(within) == g) for g in np.unique(within)]
    )
    good = total = 0.0
    for idx in groups:
        d_l = level[idx][:, None] - level[idx][None, :]
        d_s = score[idx][:, None] - score[idx][None, :]
        m = d_l > 0
        good += np.sum(d_s[m] > 0) + 0.5 * np.sum(d_s[m] == 0)
        total += m.sum()
    return float(good / total) if total else float("nan")


def balanced_accuracy(damaged, called) -> float:
    """Mean of the recall of the damaged and of the healthy records (``called``: said damaged)."""
    damaged, called = np.asarray(damaged, bool), np.asarray(called, bool)
    return float(0.5 * (called[damaged].mean() + (~called[~damaged]).mean()))


def best_threshold(scores, labels) -> float:
    """The threshold maximising the mean balanced accuracy over machines (each machine weighs the same):
    the geometric centre of the best plateau over a grid of every score's quantiles."""
    every = np.concatenate([np.asarray(s, float) for s in scores])
    grid = np.unique(np.quantile(every, np.linspace(0, 1, 801)))
    value = np.array(
        [
            np.mean([balanced_accuracy(lb, np.asarray(s) > t) for s, lb in zip(scores, labels, strict=True)])
            for t in grid
        ]
    )
    best = grid[np.abs(value - value.max()) < 1e-12]
    return float(np.exp(np.mean(np.log(np.clip(best, 1e-12, None)))))


def healthy_band_threshold(indices, levels) -> float:
    """T of the healthy band fitted on machines: per machine the damage index D of its scored records
    and their damage levels (0 = healthy); :func:`best_threshold` of healthy vs damaged."""
    return best_threshold([np.asarray(d, float) for d in indices], [np.asarray(lv) > 0 for lv in levels])


def advanced_threshold(indices, levels, early) -> float | None:
    """The severity threshold (early vs advanced damage) fitted on the damaged records of the machines
    whose ``early`` (the damage levels counted as early; None: the machine has no severity split) is
    given: :func:`best_threshold` of advanced vs early; None without such a machine."""
    scores, labels = [], []
    for d, lv, e in zip(indices, levels, early, strict=True):
        if e is None:
            continue
        d, lv = np.asarray(d, float), np.asarray(lv)
        dmg = lv > 0
        scores.append(d[dmg])
        labels.append(~np.isin(lv[dmg], list(e)))
    return best_threshold(scores, labels) if scores else None


def fit_thresholds(indices, levels, early, fitted_on=(), command: str = "") -> IndexThresholds:
    """The label-free thresholds fitted on machines (the procedure of the shipped ones): the healthy band
    :func:`healthy_band_threshold` and the severity threshold :func:`advanced_threshold`, from each
    machine's D of its scored records, their levels and its early levels (or None)."""
    return IndexThresholds(
        healthy_band_threshold(indices, levels),
        advanced_threshold(indices, levels, early),
        tuple(fitted_on),
        command,
    )


@dataclass
class LabelFreeResult:
    """The damage index of a labelled dataset's scored records (module docstring): ``table`` (one row per
    record: ``record``, ``recording_id``, ``label``, ``damage_level``, the conditions, ``damage_index``,
    ``index_state``, ``severity``, ``damaged_component``, ``moved_components``, ``top_component``: the
    largest gear (group), bearing or shaft, inside its band or not), the component indices
    ``components``, the class names, thresholds and the healthy ``null``."""

    table: pd.DataFrame
    components: pd.DataFrame
    class_names: list[str]
    thresholds: IndexThresholds
    null: np.ndarray
    spectrum: object = None

    def to_dataframe(self) -> pd.DataFrame:
        return self.table.copy()

    def metrics(self) -> dict[str, float]:
        damaged = self.table["damage_level"].to_numpy() > 0
        called = self.table["index_state"].to_numpy() == "damaged"
        out = {
            "label_free_accuracy": float(np.mean(damaged == called)),
            "label_free_healthy_band": float(self.thresholds.healthy_band),
            "label_free_pair_order": pair_order(self.table["damage_index"], self.table["damage_level"]),
        }
        if damaged.any() and (~damaged).any():
            out["label_free_balanced_accuracy"] = float(
                0.5 * (called[damaged].mean() + (~called[~damaged]).mean())
            )
        for level, name in enumerate(self.class_names):
            sel = self.table["damage_level"].to_numpy() == level
            if sel.any():
                out[f"label_free_recall_{metric_key(name)}"] = float(np.mean(called[sel] == (level > 0)))
        return out

    def named(self) -> pd.DataFrame:
        """Per damaged state and component (gear groups merged): the share of its records in which the
        component is outside its band (``outside``) and in which it is the largest gear, bearing or shaft
        (``top``; 0 for the machine's broadband signatures), sorted."""
        rows = []
        for level, name in enumerate(self.class_names):
            sel = self.table["damage_level"].to_numpy() == level
            if level == 0 or not sel.any():
                continue
            C = self.components[sel]
            top = C.drop(columns=["machine"], errors="ignore").idxmax(axis=1)
            for component in C.columns:
                rows.append(
                    {
                        "state": name,
                        "component": component,
                        "outside": float(np.mean(C[component] > self.thresholds.healthy_band)),
                        "top": float(np.mean(top == component)),
                        "median_index": float(C[component].median()),
                    }
                )
        frame = pd.DataFrame(rows)
        if frame.empty:
            return frame
        return frame.sort_values(
            ["state", "top", "median_index"], ascending=[True, False, False]
        ).reset_index(drop=True)

    def summary_lines(self) -> list[str]:
        """What ``gearml train`` prints: accuracy, recall per state, the components named per state."""
        m = self.metrics()
        recall = ", ".join(
            f"{name} {m[f'label_free_recall_{metric_key(name)}']:.2f}"
            for name in self.class_names
            if f"label_free_recall_{metric_key(name)}" in m
        )
        lines = [
            f"label-free (damage index alone, healthy band T = {self.thresholds.healthy_band:.2f}): "
            f"healthy vs damaged accuracy {m['label_free_accuracy']:.3f} (recall {recall}); states "
            f"ordered in {m['label_free_pair_order']:.3f} of record pairs"
        ]
        named = self.named()
        for state, part in named.groupby("state", sort=False) if not named.empty else []:
            outside = part[part["outside"] >= 0.5].sort_values("median_index", ascending=False)
            shown = [
                f"{r.component} (median C {r.median_index:.1f}, the largest in {r.top:.0%} of its records)"
                for r in outside.itertuples()
                if r.component != "machine"
            ]
            broadband = outside[outside["component"] == "machine"]
            if len(broadband):
                shown.append(f"broadband level (machine, median C {broadband['median_index'].iloc[0]:.1f})")
            lines.append(f"  {state}: outside their band in most records: {', '.join(shown) or 'none'}")
        return lines

    def plot(self):
        from .index_figures import plot_index_by_state

        return plot_index_by_state(
            self.table["damage_index"],
            self.table["damage_level"],
            self.class_names,
            self.thresholds,
            self.null,
        )

    def plot_components(self):
        from .index_figures import plot_component_states

        return plot_component_states(
            self.components, self.table["damage_level"], self.class_names, self.thresholds
        )


def label_free_assessment(
    model, X, metadata: pd.DataFrame, reference: np.ndarray, class_names, thresholds=None
):
    """The :class:`LabelFreeResult` of a fitted model with a damage index (:func:`index_features_step`;
    None without one) on records X with their ``metadata`` (one row per record), ``reference`` = the
    boolean mask of the healthy reference records (never scored); ``thresholds`` default the shipped."""
    from gearml.features.conditioned import ReferenceRecords

    step = index_features_step(model)
    if step is None or reference is None or not np.any(reference):
        return None
    metadata = metadata.reset_index(drop=True)
    ref = np.asarray(reference, dtype=bool)
    scored = np.flatnonzero(~ref)
    refs = ReferenceRecords(X[ref], metadata.iloc[np.flatnonzero(ref)].reset_index(drop=True))
    result = damage_index(
        step,
        X[scored],
        metadata.iloc[scored].reset_index(drop=True),
        refs,
        thresholds or shipped_thresholds(),
    )
    frame = result.to_dataframe()
    grouped = result.grouped_components()
    keep = [
        c
        for c in (
            "recording_id",
            "label",
            "damage_level",
            "speed_rpm",
            "load_nm",
            "load_percent",
            "load_class",
        )
        if c in metadata
    ]
    table = pd.concat(
        [metadata.iloc[scored][keep].reset_index(drop=True).assign(record=scored), frame], axis=1
    )
    from gearml.features.components import MACHINE

    table["top_component"] = grouped.drop(columns=[MACHINE], errors="ignore").idxmax(axis=1).to_numpy()
    out = LabelFreeResult(table, grouped, list(class_names), result.thresholds, result.null)
    out.spectrum = _worst_state_spectrum(step, X, metadata, ref, scored, out)
    return out


def _worst_state_spectrum(step, X, metadata, ref, scored, result):
    """The spectrum around the most often named component of the state with the largest median index, for
    that state's records at one condition against the references there (None if it cannot be drawn)."""
    from gearml.errors import InputError

    from .index_spectrum import component_spectrum

    table = result.table
    damaged = table[table["damage_level"] > 0]
    if damaged.empty:
        return None
    level = int(damaged.groupby("damage_level")["damage_index"].median().idxmax())
    part = table[table["damage_level"] == level]
    component = str(part["top_component"].mode().iloc[0]).split("/")[0]
    cols = [c for c in ("speed_rpm", "load_nm", "load_percent", "load_class") if c in metadata]
    first = metadata.iloc[int(part["record"].iloc[0])]
    same = np.ones(len(metadata), dtype=bool)
    for c in cols:
        column = metadata[c]
        same &= (column.isna() if pd.isna(first[c]) else (column == first[c]).fillna(False)).to_numpy(
            dtype=bool
        )
    rows = np.intersect1d(np.flatnonzero(same), part["record"].to_numpy())
    refs = np.flatnonzero(same & ref)
    if not len(rows) or not len(refs):
        return None
    channel = _channel_of(step, X[rows], metadata.iloc[rows], X[refs], metadata.iloc[refs], component)
    try:
        spectrum = component_spectrum(
            step, X[rows], metadata.iloc[rows], X[refs], metadata.iloc[refs], component, channel
        )
    except InputError:
        return None
    condition = ", ".join(
        f"{c} {first[c]:g}" if isinstance(first[c], float | int) else f"{c} {first[c]}"
        for c in cols
        if not pd.isna(first[c]) and str(first[c]) != ""
    )
    spectrum.title = f"{result.class_names[level]} ({condition}): {spectrum.title}"
    return spectrum


def _channel_of(step, X, conditions, Xr, conditions_r, component) -> str | None:
    """The vibration channel on which ``component``'s signatures moved most (RMS z)."""
    from gearml.features.conditioned import ReferenceRecords

    from .damage_index import feature_table

    table = feature_table(step)
    Z, _, _ = step.healthy_z(
        X, conditions.reset_index(drop=True), ReferenceRecords(Xr, conditions_r.reset_index(drop=True))
    )
    sel = (table["component"] == component).to_numpy()
    if not sel.any():
        return None
    rms = (
        pd.Series(np.sqrt(np.nanmean(Z[:, sel] ** 2, axis=0)), index=table["channel"][sel])
        .groupby(level=0)
        .mean()
    )
    return str(rms.idxmax())
