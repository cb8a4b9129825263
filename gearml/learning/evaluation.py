"""Evaluation of damage-level classifiers on raw records: fits on grouped splits, ordinal error, confusion.

The estimator evaluated is the exported object itself: a pipeline from raw records (feature extraction
first) to damage levels, refitted in every fold, so nothing a fold learns (NA4*/NB4* healthy
variances, feature ranking, hyper-parameters) comes from its test records. The records' operating conditions
(a metadata table, one row per record) reach the pipeline by scikit-learn metadata routing
(``conditions=``), and in the baseline mode the fold's healthy reference records (``reference=``).

The splits are :mod:`gearml.learning.splits` (grouped by recording, checked); damage levels are ordered
(0 = healthy .. K-1), so beside accuracy the mean absolute error in levels (:func:`ordinal_mae`) and
the recall of every level are reported. :func:`evaluate` fits and predicts a pipeline on splits ->
:class:`EvaluationResult`; accuracy against noise is :mod:`gearml.learning.noise`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from sklearn import config_context
from sklearn.base import clone

from gearml.conditions import mode_name
from gearml.errors import InputError, MissingReferenceError

from .models import routed_kwargs
from .splits import Split, check_disjoint_groups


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
    mode: str = mode_name("none")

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
    """(scores, ranks) of the first fitted step of ``estimator`` exposing ``scores_`` (a ranking selector),
    indexed by feature name (from the step before it); (None, None) without one. Its own steps only
    (:func:`gearml.learning.walk.children`), not the inside of a search or an ensemble."""
    from .walk import children

    steps = children(estimator) if hasattr(estimator, "steps") else [estimator]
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
        mode=mode_name("none" if ref is None else "change"),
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
