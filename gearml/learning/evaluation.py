"""Evaluation of damage-level classifiers on raw records: grouped splits, ordinal error, confusion matrices.

The estimator evaluated is the exported object itself: a pipeline from raw records (feature extraction
first) to damage levels, refitted in every fold, so nothing a fold learns (NA4*/NB4* baselines,
feature ranking, hyper-parameters) comes from its test records. The records' operating conditions
(a metadata table, one row per record) reach the pipeline by scikit-learn metadata routing
(``conditions=``), and in the baseline mode the fold's healthy reference records (``reference=``).

Records cut from one recording are not independent, so every split here is grouped by the source
recording (``recording_id``): the records of one recording are all in train or all in test, and
:func:`check_disjoint_groups` checks it for every split (``ValueError``). Damage levels are ordered
(0 = healthy .. K-1), so beside accuracy the mean absolute error in levels (:func:`ordinal_mae`) and
the recall of every level are reported.

- :func:`scheme_splits`: the splits of a scheme: ``"grouped_cv"`` (StratifiedGroupKFold by recording)
  or ``"leave_one_<condition>_out"`` over any metadata column (``load``, ``speed``, ``run`` or a column
  name): :func:`leave_one_group_out_splits`.
- :func:`reference_mask`: the healthy records that serve as the baseline (reference) in baseline mode.
- :func:`evaluate`: fit/predict a pipeline on splits -> :class:`EvaluationResult`.
- :func:`accuracy_by_noise`: accuracy of the out-of-fold predictions per SNR -> :class:`NoiseCurve`.
- :func:`noise_robustness`: accuracy when white noise is added to the test records -> :class:`NoiseCurve`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from sklearn import config_context
from sklearn.base import clone
from sklearn.model_selection import StratifiedGroupKFold

from gearml.conditions import OPERATING_CONDITIONS
from gearml.datasets.metadata import condition_column
from gearml.errors import InputError, MissingReferenceError

from .models import routed_kwargs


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
    splits = [Split(f"{name}={_fmt(v)}", index[values != v], index[values == v]) for v in distinct]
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


def _fmt(value) -> str:
    return f"{value:g}" if isinstance(value, float | np.floating) else str(value)


def metric_key(name: str) -> str:
    """``name`` as an MLflow metric-name part (letters, digits, ``_-.``; others become ``_``)."""
    return "".join(c if c.isalnum() or c in "_-." else "_" for c in str(name))


def confusion(y_true, y_pred, levels: Sequence[int]) -> np.ndarray:
    """Confusion counts, rows = true level, columns = predicted level, in the order of ``levels``."""
    levels = list(levels)
    pos = {v: i for i, v in enumerate(levels)}
    out = np.zeros((len(levels), len(levels)), dtype=np.int64)
    for t, p in zip(np.asarray(y_true).tolist(), np.asarray(y_pred).tolist(), strict=True):
        if t not in pos or p not in pos:
            raise InputError(f"level {t if t not in pos else p!r} not in levels {levels}")
        out[pos[t], pos[p]] += 1
    return out


def ordinal_mae(confusion_matrix, levels: Sequence[int] | None = None) -> float:
    """Mean absolute error in damage levels from a confusion matrix (rows true, columns predicted).

    ``levels`` are the ordered level values of the rows/columns (default 0..K-1).
    """
    cm = np.asarray(confusion_matrix, dtype=float)
    if cm.ndim != 2 or cm.shape[0] != cm.shape[1]:
        raise InputError(f"confusion_matrix must be square, got shape {cm.shape}")
    lv = np.arange(cm.shape[0]) if levels is None else np.asarray(levels, dtype=float)
    if lv.shape != (cm.shape[0],):
        raise InputError(f"levels must have {cm.shape[0]} entries, got {lv.shape}")
    total = cm.sum()
    if total == 0:
        return float("nan")
    return float((cm * np.abs(lv[:, None] - lv[None, :])).sum() / total)


@dataclass
class FoldResult:
    """Outcome of one split: scores, confusion (rows true level), test predictions, optional ranking."""

    name: str
    n_train: int
    n_test: int
    accuracy: float
    mae_levels: float
    confusion: np.ndarray
    test_index: np.ndarray
    y_true: np.ndarray
    y_pred: np.ndarray
    proba: np.ndarray | None
    fit_seconds: float
    feature_scores: pd.Series | None = None
    feature_ranks: pd.Series | None = None
    test_reference_index: np.ndarray | None = None
    model: object = field(default=None, repr=False)

    @property
    def n_reference(self) -> int:
        """Healthy reference records of the test side (baseline mode; 0 otherwise)."""
        return 0 if self.test_reference_index is None else len(self.test_reference_index)

    @property
    def recall(self) -> np.ndarray:
        """Recall of every level (rows of the confusion matrix; NaN for a level absent from the fold)."""
        return _recall(self.confusion)


def _recall(cm: np.ndarray) -> np.ndarray:
    totals = cm.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(totals > 0, np.diag(cm) / np.maximum(totals, 1), np.nan)


@dataclass
class EvaluationResult:
    """Per-fold results of one estimator on one split scheme (``grouped_cv``, ``leave_one_load_out``, ...).

    ``mode``: ``"no_baseline"`` or ``"baseline"`` (features against healthy reference records of each
    fold's own conditions; the reference records are not scored). ``model`` of each fold: the fitted
    pipeline (kept for the added-noise evaluation).
    """

    scheme: str
    levels: list[int]
    class_names: list[str]
    folds: list[FoldResult] = field(default_factory=list)
    mode: str = "no_baseline"

    @property
    def recall(self) -> np.ndarray:
        """Recall of every level over all folds' test records (pooled)."""
        return _recall(self.confusion)

    @property
    def accuracies(self) -> np.ndarray:
        return np.array([f.accuracy for f in self.folds])

    @property
    def mean_accuracy(self) -> float:
        return float(self.accuracies.mean())

    @property
    def std_accuracy(self) -> float:
        return float(self.accuracies.std())

    @property
    def mean_mae_levels(self) -> float:
        return float(np.mean([f.mae_levels for f in self.folds]))

    @property
    def pooled_accuracy(self) -> float:
        """Accuracy over all test records of all folds together."""
        cm = self.confusion
        return float(np.trace(cm) / cm.sum())

    @property
    def confusion(self) -> np.ndarray:
        """Sum of the fold confusion matrices."""
        return np.sum([f.confusion for f in self.folds], axis=0)

    def metrics(self) -> dict[str, float]:
        """Flat MLflow metrics: ``<scheme>_accuracy`` (fold mean), ``_std``, ``_mae_levels``, per fold."""
        s = self.scheme
        out = {
            f"{s}_accuracy": self.mean_accuracy,
            f"{s}_accuracy_std": self.std_accuracy,
            f"{s}_pooled_accuracy": self.pooled_accuracy,
            f"{s}_mae_levels": self.mean_mae_levels,
        }
        for name, value in zip(self.class_names, self.recall, strict=True):
            out[f"{s}_recall_{metric_key(name)}"] = float(value)
        for f in self.folds:
            key = metric_key(f.name)
            out[f"{s}_{key}_accuracy"] = f.accuracy
            out[f"{s}_{key}_mae_levels"] = f.mae_levels
        return out

    def predictions(self) -> pd.DataFrame:
        """Out-of-fold predictions: one row per tested record (``record`` = row index into the table)."""
        frames = []
        for f in self.folds:
            part = pd.DataFrame(
                {"record": f.test_index, "fold": f.name, "y_true": f.y_true, "y_pred": f.y_pred}
            )
            if f.proba is not None:
                for j, name in enumerate(self.class_names):
                    part[f"p_{name}"] = f.proba[:, j]
            frames.append(part)
        return (
            pd.concat(frames, ignore_index=True).sort_values("record", kind="stable").reset_index(drop=True)
        )

    def feature_scores(self) -> pd.DataFrame | None:
        """Ranking scores per fold (rows = folds, columns = features), or None without a ranking step."""
        rows = {f.name: f.feature_scores for f in self.folds if f.feature_scores is not None}
        return pd.DataFrame(rows).T if rows else None

    def feature_ranks(self) -> pd.DataFrame | None:
        """Feature ranks per fold (1 = best; rows = folds), or None without a ranking step."""
        rows = {f.name: f.feature_ranks for f in self.folds if f.feature_ranks is not None}
        return pd.DataFrame(rows).T if rows else None

    def ranking_stability(self) -> dict[str, float]:
        """Agreement of the fold rankings: mean pairwise Spearman and Kendall's W (1 = identical)."""
        from .ranking import kendall_w, mean_pairwise_spearman

        ranks = self.feature_ranks()
        if ranks is None or len(ranks) < 2:
            return {"spearman": float("nan"), "kendall_w": float("nan")}
        return {
            "spearman": mean_pairwise_spearman(ranks.to_numpy()),
            "kendall_w": kendall_w(ranks.to_numpy()),
        }

    def to_dataframe(self) -> pd.DataFrame:
        """One row per fold: name, mode, sizes, accuracy, MAE in levels, recall per level, fit time."""
        rows = []
        for f in self.folds:
            row = {
                "scheme": self.scheme,
                "mode": self.mode,
                "fold": f.name,
                "n_train": f.n_train,
                "n_test": f.n_test,
                "n_reference": f.n_reference,
                "accuracy": f.accuracy,
                "mae_levels": f.mae_levels,
            }
            row.update({f"recall_{c}": float(r) for c, r in zip(self.class_names, f.recall, strict=True)})
            row["fit_seconds"] = f.fit_seconds
            rows.append(row)
        return pd.DataFrame(rows)

    def plot_ranking(self, top: int = 25):
        """Mean ± std over folds of the ranking scores (each fold's scores divided by its maximum), best
        first; None without a ranking step."""
        import matplotlib.pyplot as plt

        scores = self.feature_scores()
        if scores is None:
            return None
        norm = scores.div(scores.abs().max(axis=1).replace(0, 1), axis=0)
        order = norm.mean().sort_values(ascending=False).index[:top]
        fig, ax = plt.subplots(figsize=(6, 0.25 * len(order) + 1.2))
        ax.barh(range(len(order)), norm[order].mean(), xerr=norm[order].std(), color="tab:blue")
        ax.set_yticks(range(len(order)), list(order), fontsize=7)
        ax.invert_yaxis()
        ax.set_xlabel("ranking score / fold maximum (mean ± std over folds)")
        stability = self.ranking_stability()
        ax.set_title(
            f"{self.scheme}: ranking (fold agreement: Spearman {stability['spearman']:.2f}, "
            f"Kendall W {stability['kendall_w']:.2f})",
            fontsize=9,
        )
        fig.tight_layout()
        return fig

    def plot(self, ax=None, normalize: bool = True, title: str | None = None):
        """Pooled confusion matrix (rows true, columns predicted); returns the Figure."""
        import matplotlib.pyplot as plt

        cm = self.confusion.astype(float)
        shown = cm / np.maximum(cm.sum(axis=1, keepdims=True), 1) if normalize else cm
        if ax is None:
            size = 2.0 + 0.6 * len(self.levels)
            fig, ax = plt.subplots(figsize=(size + 1.0, size))
        else:
            fig = ax.figure
        im = ax.imshow(shown, cmap="Blues", vmin=0, vmax=1 if normalize else None)
        for i in range(cm.shape[0]):
            for j in range(cm.shape[1]):
                text = f"{shown[i, j]:.2f}\n({int(cm[i, j])})" if normalize else f"{int(cm[i, j])}"
                ax.text(
                    j,
                    i,
                    text,
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white" if shown[i, j] > 0.6 * (shown.max() or 1) else "black",
                )
        ticks = np.arange(len(self.levels))
        ax.set_xticks(ticks, self.class_names, rotation=45, ha="right")
        ax.set_yticks(ticks, self.class_names)
        ax.set_xlabel("predicted")
        ax.set_ylabel("true")
        ax.set_title(
            title
            or f"{self.scheme}: accuracy {self.mean_accuracy:.3f}, MAE {self.mean_mae_levels:.3f} levels"
        )
        bar = fig.colorbar(im, ax=ax, fraction=0.046)
        bar.set_label("fraction of the true class's records" if normalize else "records", fontsize=8)
        fig.tight_layout()
        return fig


def fitted_ranking(estimator) -> tuple[pd.Series | None, pd.Series | None]:
    """(scores, ranks) of the first fitted step exposing ``scores_`` (a ranking selector), indexed by
    feature name (from the step before it); (None, None) without one."""
    steps = [s for _, s in estimator.steps] if hasattr(estimator, "steps") else [estimator]
    names = None
    for step in steps:
        scores = getattr(step, "scores_", None)
        if scores is None:
            if hasattr(step, "get_feature_names_out"):
                try:
                    names = list(step.get_feature_names_out())
                except (AttributeError, ValueError, TypeError):
                    names = None
            continue
        if names is None or len(names) != len(scores):
            names = [f"x{i}" for i in range(len(scores))]
        ranks = getattr(step, "ranking_", None)
        if ranks is None:
            ranks = pd.Series(scores).rank(ascending=False, method="first").to_numpy()
        return (
            pd.Series(np.asarray(scores, dtype=float), index=names),
            pd.Series(np.asarray(ranks, dtype=float), index=names),
        )
    return None, None


def _probabilities(model, X, levels: list[int], kwargs: dict) -> np.ndarray | None:
    if not hasattr(model, "predict_proba"):
        return None
    raw = np.asarray(model.predict_proba(X, **kwargs))
    proba = np.zeros((len(X), len(levels)))
    for j, c in enumerate(np.asarray(model.classes_).tolist()):
        proba[:, levels.index(c)] = raw[:, j]
    return proba


def evaluate(
    estimator,
    X,
    y,
    splits: Sequence[Split],
    *,
    scheme: str,
    conditions: pd.DataFrame | None = None,
    reference: np.ndarray | None = None,
    levels: Sequence[int] | None = None,
    class_names: Sequence[str] | None = None,
    progress=None,
) -> EvaluationResult:
    """Fit a clone of ``estimator`` on every split's train part and score its test part.

    ``X``: raw records (n, n_channels * n_samples) for a gearml pipeline (or any table the estimator
    takes); ``y``: integer damage levels; ``conditions``: the metadata (one row per record, with
    ``recording_id``: the splits are checked to be grouped by it), routed to the estimator as
    ``conditions=``; ``reference``: a boolean mask of the healthy reference records (baseline mode,
    :func:`reference_mask`): in every split the reference records of the train part are the
    ``reference=`` of the fit, and all reference records (the healthy baseline of the machine at every
    condition, the held-out one included) the ``reference=`` of the predictions; none of them is fitted
    or scored, and no damaged record of the test part is ever seen by the fit. ``levels``: the ordered
    levels (default: sorted unique ``y``), ``class_names`` their labels. ``progress``: called with no
    argument after every fold.
    """
    from gearml.features.conditioned import ReferenceRecords

    y = np.asarray(y)
    if len(y) != len(X):
        raise InputError(f"X has {len(X)} rows but y has {len(y)}")
    if not splits:
        raise InputError("splits: at least one split needed")
    if conditions is not None:
        if len(conditions) != len(y):
            raise InputError(f"conditions have {len(conditions)} rows for {len(y)} records")
        conditions = conditions.reset_index(drop=True)
        if "recording_id" in conditions:
            check_disjoint_groups(splits, conditions["recording_id"].to_numpy())
    levels = sorted(np.unique(y).tolist()) if levels is None else list(levels)
    class_names = [str(v) for v in levels] if class_names is None else [str(c) for c in class_names]
    if len(class_names) != len(levels):
        raise InputError(f"class_names has {len(class_names)} entries for {len(levels)} levels")
    ref = None if reference is None else np.asarray(reference, dtype=bool)
    if ref is not None and (ref.shape != y.shape or conditions is None):
        raise InputError("reference must be a boolean mask over the records, with conditions given")
    result = EvaluationResult(
        scheme=scheme,
        levels=levels,
        class_names=class_names,
        mode="no_baseline" if ref is None else "baseline",
    )
    X = np.asarray(X) if not isinstance(X, pd.DataFrame) else X

    def rows(index):
        return X.iloc[index] if isinstance(X, pd.DataFrame) else X[index]

    def metadata(index, ref_index, model, method):
        reference = (
            None if ref_index is None else ReferenceRecords(rows(ref_index), conditions.iloc[ref_index])
        )
        return routed_kwargs(conditions, reference, index, estimator=model, method=method)

    for split in splits:
        train, test = np.asarray(split.train_index), np.asarray(split.test_index)
        train_ref = test_ref = None
        if ref is not None:  # the fit sees the train side's references, the test every reference
            train_ref, test_ref = (
                train[ref[train]],
                np.sort(np.concatenate([train[ref[train]], test[ref[test]]])),
            )
            train, test = train[~ref[train]], test[~ref[test]]
            if not len(train_ref):
                raise InputError(f"split {split.name!r}: no healthy reference records in the train part")
        model = clone(estimator)
        start = time.perf_counter()
        with config_context(enable_metadata_routing=True):
            try:
                model.fit(rows(train), y[train], **metadata(train, train_ref, model, "fit"))
            except InputError as exc:
                hint = ""
                if ref is not None and isinstance(exc, MissingReferenceError):
                    hint = (
                        " (in baseline mode the fit sees only the train part's healthy references, and "
                        "this split leaves training records at a condition without one: evaluate the "
                        "model on schemes that hold out whole conditions, e.g. schemes = "
                        '["leave_one_load_out"])'
                    )
                raise InputError(f"split {split.name!r}, fit: {exc}{hint}") from exc
            fit_seconds = time.perf_counter() - start
            kwargs = metadata(test, test_ref, model, "predict")
            y_pred = np.asarray(model.predict(rows(test), **kwargs))
            proba = _probabilities(model, rows(test), levels, kwargs)
        y_true = y[test]
        cm = confusion(y_true, y_pred, levels)
        scores, ranks = fitted_ranking(model)
        result.folds.append(
            FoldResult(
                name=split.name,
                n_train=len(train),
                n_test=len(test),
                accuracy=float(np.mean(y_true == y_pred)),
                mae_levels=ordinal_mae(cm, levels),
                confusion=cm,
                test_index=test,
                y_true=y_true,
                y_pred=y_pred,
                proba=proba,
                fit_seconds=fit_seconds,
                feature_scores=scores,
                feature_ranks=ranks,
                test_reference_index=test_ref,
                model=model,
            )
        )
        if progress is not None:
            progress()
    return result


@dataclass
class NoiseCurve:
    """Accuracy and MAE (levels) of out-of-fold predictions per signal-to-noise ratio (dB)."""

    scheme: str
    table: pd.DataFrame

    def to_dataframe(self) -> pd.DataFrame:
        return self.table.copy()

    def metrics(self) -> dict[str, float]:
        """``<scheme>_accuracy_snr_<x>db`` per SNR (``_snr_clean`` for no noise / no added noise)."""
        out = {}
        for r in self.table.itertuples():
            tag = (
                f"{_fmt(r.snr_db).replace('.', 'p').replace('-', 'm')}db"
                if np.isfinite(r.snr_db)
                else "clean"
            )
            out[f"{self.scheme}_accuracy_snr_{tag}"] = float(r.accuracy)
        return out

    def plot(self, ax=None):
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3.8)) if ax is None else (ax.figure, ax)
        t = self.table[np.isfinite(self.table["snr_db"])]
        accuracy_color, mae_color = "tab:blue", "tab:red"
        ax.plot(t["snr_db"], t["accuracy"], "o-", color=accuracy_color, label="accuracy")
        clean = self.table[~np.isfinite(self.table["snr_db"])]
        if len(clean):
            ax.axhline(
                float(clean["accuracy"].iloc[0]), color=accuracy_color, ls=":", lw=1,
                label="accuracy, no added noise",
            )  # fmt: skip
        ax.set_xlabel("signal-to-noise ratio of the test records (dB)")
        ax.set_ylabel("accuracy", color=accuracy_color)
        ax.tick_params(axis="y", colors=accuracy_color)
        ax.set_ylim(0, 1.02)
        ax2 = ax.twinx()
        ax2.plot(t["snr_db"], t["mae_levels"], "s--", color=mae_color, label="MAE (damage levels)")
        ax2.set_ylabel("MAE (damage levels)", color=mae_color)
        ax2.tick_params(axis="y", colors=mae_color)
        ax2.set_ylim(bottom=0)
        lines = ax.get_lines() + ax2.get_lines()
        ax.legend(lines, [line.get_label() for line in lines], fontsize=8, loc="center right")
        scheme = self.scheme.removesuffix("_added_noise").replace("_", "-")
        what = "white noise added to the test records" if self.scheme.endswith("_added_noise") else "by SNR"
        ax.set_title(f"{scheme}: accuracy and MAE, {what}", fontsize=10)
        fig.tight_layout()
        return fig


def accuracy_by_noise(result: EvaluationResult, snr_db) -> NoiseCurve:
    """Accuracy and MAE of ``result``'s out-of-fold predictions grouped by the record's SNR (dB).

    ``snr_db``: one value per record of the evaluated table (NaN/inf = noise-free, shown as inf).
    """
    snr = np.asarray(snr_db, dtype=float)
    pred = result.predictions()
    pred["snr_db"] = np.where(np.isfinite(snr[pred["record"]]), snr[pred["record"]], np.inf)
    pred["correct"] = pred["y_true"] == pred["y_pred"]
    pred["abs_error"] = (pred["y_true"] - pred["y_pred"]).abs()
    table = (
        pred.groupby("snr_db")
        .agg(n_records=("record", "size"), accuracy=("correct", "mean"), mae_levels=("abs_error", "mean"))
        .reset_index()
        .sort_values("snr_db")
        .reset_index(drop=True)
    )
    return NoiseCurve(scheme=result.scheme, table=table)


def add_white_noise(records, n_channels: int, snr_db: float, rng: np.random.Generator) -> np.ndarray:
    """``records`` (n, n_channels * n_samples, channel-major) plus white noise at ``snr_db`` (dB) against
    each record's own power per channel: :func:`gearml.signals.noise.add_noise` on the
    (n, n_channels, n_samples) blocks, i.e. ``P_signal = mean(x²)`` of one record of one channel."""
    from gearml.signals.noise import add_noise

    x = np.asarray(records, dtype=float)
    if x.ndim != 2 or n_channels < 1 or x.shape[1] % n_channels:
        raise InputError(
            f"records must be 2-D with a width divisible by n_channels={n_channels}, got shape {x.shape}"
        )
    blocks = x.reshape(x.shape[0], n_channels, -1)
    return add_noise(blocks, snr_db, "white", rng).reshape(x.shape)


def noise_robustness(
    result: EvaluationResult,
    records,
    y,
    snr_db_levels: Sequence[float],
    *,
    n_channels: int,
    conditions: pd.DataFrame | None = None,
    reference: np.ndarray | None = None,
    seed: int = 0,
) -> NoiseCurve:
    """Accuracy against added noise: every fold's fitted pipeline of ``result`` (trained on clean
    records) predicts its test records with white noise added at each SNR (dB) by :func:`add_white_noise`
    (``gearml.signals.noise.add_noise``, as in the generated datasets: per record and channel,
    ``P_signal = mean(x²)``). ``conditions`` and the baseline ``reference`` mask as in :func:`evaluate`
    (reference records stay clean: the baseline taken at commissioning). ``snr_db`` inf = no added noise.
    """
    from gearml.features.conditioned import ReferenceRecords

    rng = np.random.default_rng(seed)
    y = np.asarray(y)
    records = np.asarray(records)
    conditions = None if conditions is None else conditions.reset_index(drop=True)
    ref = None if reference is None else np.asarray(reference, dtype=bool)
    out = []
    for snr in [np.inf, *[float(s) for s in snr_db_levels]]:
        correct, abs_error, n = 0, 0.0, 0
        for fold in result.folds:
            if fold.model is None:
                raise InputError(f"fold {fold.name!r} kept no fitted model")
            test = fold.test_index
            x = (
                records[test]
                if not np.isfinite(snr)
                else add_white_noise(records[test], n_channels, snr, rng)
            )
            kwargs = routed_kwargs(conditions, None, test, estimator=fold.model, method="predict")
            if ref is not None:
                test_ref = fold.test_reference_index
                if test_ref is None:
                    raise InputError(
                        f"fold {fold.name!r} of {result.scheme} was not evaluated in baseline mode"
                    )
                kwargs["reference"] = ReferenceRecords(records[test_ref], conditions.iloc[test_ref])
            with config_context(enable_metadata_routing=True):
                pred = np.asarray(fold.model.predict(x, **kwargs))
            truth = y[test]
            correct += int(np.sum(pred == truth))
            abs_error += float(np.sum(np.abs(pred.astype(float) - truth)))
            n += len(truth)
        out.append({"snr_db": snr, "n_records": n, "accuracy": correct / n, "mae_levels": abs_error / n})
    return NoiseCurve(scheme=f"{result.scheme}_added_noise", table=pd.DataFrame(out))
