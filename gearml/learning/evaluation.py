"""Evaluation of damage-level classifiers: grouped splits, accuracy, ordinal error, confusion matrices.

Records cut from one recording are not independent, so every split here is grouped by the
source recording (``recording_id``): the records of one recording are all in train or all in test,
and :func:`check_disjoint_groups` checks it for every split (``ValueError``). Damage levels are ordered
(0 = healthy .. K-1), so beside accuracy the mean absolute error in levels is reported
(:func:`ordinal_mae`: predicting level 3 for a level-1 record costs 2).

- :func:`grouped_cv_splits`: StratifiedGroupKFold by recording.
- :func:`leave_one_load_out_splits`: one split per load; test = every record at that load.
- :func:`evaluate`: fit/predict an estimator on splits -> :class:`EvaluationResult`.
- :func:`accuracy_by_noise`: accuracy of the out-of-fold predictions per SNR -> :class:`NoiseCurve`.
- :func:`noise_robustness`: accuracy when white noise is added to the test records -> :class:`NoiseCurve`
  (:func:`add_white_noise` = ``gearml.signals.noise.add_noise`` per record and channel).
- :func:`example_problem`: a small feature table from the example generator of ``gearml.datasets.examples``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from sklearn.base import clone
from sklearn.model_selection import StratifiedGroupKFold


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
            raise ValueError(f"split {split.name!r}: records {both[:5].tolist()} are in train and test")
        shared = np.intersect1d(groups[split.train_index], groups[split.test_index])
        if shared.size:
            more = f" and {shared.size - 5} more" if shared.size > 5 else ""
            raise ValueError(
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
        raise ValueError(f"labels and groups must have equal length, got {labels.shape} and {groups.shape}")
    if n_splits < 2:
        raise ValueError(f"n_splits must be >= 2, got {n_splits}")
    per_label = pd.DataFrame({"y": labels, "g": groups}).groupby("y")["g"].nunique()
    n_splits = int(min(n_splits, max(per_label.min(), 2), len(np.unique(groups))))
    if len(np.unique(groups)) < 2:
        raise ValueError("grouped cross-validation needs at least 2 recordings (distinct recording_id)")
    splitter = StratifiedGroupKFold(n_splits=n_splits, shuffle=True, random_state=seed)
    splits = [
        Split(f"fold{i}", np.sort(train), np.sort(test))
        for i, (train, test) in enumerate(splitter.split(np.zeros(len(labels)), labels, groups))
    ]
    check_disjoint_groups(splits, groups)
    return splits


def leave_one_load_out_splits(loads, groups) -> list[Split]:
    """One split per distinct load: train on the other loads, test on this one (grouped by recording).

    A recording has one load, so the splits are grouped by construction; that is checked (a recording
    recorded at two loads raises ``ValueError``).
    """
    loads = np.asarray(loads)
    groups = np.asarray(groups)
    if loads.shape != groups.shape:
        raise ValueError(f"loads and groups must have equal length, got {loads.shape} and {groups.shape}")
    values = np.unique(loads)
    if values.size < 2:
        raise ValueError(f"leave-one-load-out needs at least 2 distinct loads, got {values.tolist()}")
    index = np.arange(loads.size)
    splits = [Split(f"load={_fmt(v)}", index[loads != v], index[loads == v]) for v in values]
    check_disjoint_groups(splits, groups)
    return splits


def _fmt(value) -> str:
    return f"{value:g}" if isinstance(value, float | np.floating) else str(value)


def confusion(y_true, y_pred, levels: Sequence[int]) -> np.ndarray:
    """Confusion counts, rows = true level, columns = predicted level, in the order of ``levels``."""
    levels = list(levels)
    pos = {v: i for i, v in enumerate(levels)}
    out = np.zeros((len(levels), len(levels)), dtype=np.int64)
    for t, p in zip(np.asarray(y_true).tolist(), np.asarray(y_pred).tolist(), strict=True):
        if t not in pos or p not in pos:
            raise ValueError(f"level {t if t not in pos else p!r} not in levels {levels}")
        out[pos[t], pos[p]] += 1
    return out


def ordinal_mae(confusion_matrix, levels: Sequence[int] | None = None) -> float:
    """Mean absolute error in damage levels from a confusion matrix (rows true, columns predicted).

    ``levels`` are the ordered level values of the rows/columns (default 0..K-1).
    """
    cm = np.asarray(confusion_matrix, dtype=float)
    if cm.ndim != 2 or cm.shape[0] != cm.shape[1]:
        raise ValueError(f"confusion_matrix must be square, got shape {cm.shape}")
    lv = np.arange(cm.shape[0]) if levels is None else np.asarray(levels, dtype=float)
    if lv.shape != (cm.shape[0],):
        raise ValueError(f"levels must have {cm.shape[0]} entries, got {lv.shape}")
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


@dataclass
class EvaluationResult:
    """Per-fold results of one estimator on one split scheme (``grouped_cv`` or ``leave_one_load_out``)."""

    scheme: str
    levels: list[int]
    class_names: list[str]
    folds: list[FoldResult] = field(default_factory=list)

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
        for f in self.folds:
            key = "".join(c if c.isalnum() or c in "_-." else "_" for c in f.name)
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
        """One row per fold: name, sizes, accuracy, MAE in levels, fit time."""
        return pd.DataFrame(
            [
                {
                    "scheme": self.scheme,
                    "fold": f.name,
                    "n_train": f.n_train,
                    "n_test": f.n_test,
                    "accuracy": f.accuracy,
                    "mae_levels": f.mae_levels,
                    "fit_seconds": f.fit_seconds,
                }
                for f in self.folds
            ]
        )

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
        fig.colorbar(im, ax=ax, fraction=0.046)
        fig.tight_layout()
        return fig


def _take(X, index):
    return X.iloc[index] if isinstance(X, pd.DataFrame | pd.Series) else np.asarray(X)[index]


def fitted_ranking(estimator) -> tuple[pd.Series | None, pd.Series | None]:
    """(scores, ranks) of the first fitted step exposing ``scores_`` (a ranking selector), indexed by
    feature name; (None, None) without one."""
    steps = [s for _, s in estimator.steps] if hasattr(estimator, "steps") else [estimator]
    for step in steps:
        scores = getattr(step, "scores_", None)
        if scores is None:
            continue
        names = getattr(step, "feature_names_in_", None)
        names = list(names) if names is not None else [f"x{i}" for i in range(len(scores))]
        ranks = getattr(step, "ranking_", None)
        if ranks is None:
            ranks = pd.Series(scores).rank(ascending=False, method="first").to_numpy()
        return (
            pd.Series(np.asarray(scores, dtype=float), index=names),
            pd.Series(np.asarray(ranks, dtype=float), index=names),
        )
    return None, None


def evaluate(
    estimator,
    X,
    y,
    splits: Sequence[Split],
    *,
    scheme: str,
    levels: Sequence[int] | None = None,
    class_names: Sequence[str] | None = None,
    groups=None,
    progress: bool = False,
) -> EvaluationResult:
    """Fit a clone of ``estimator`` on every split's train part and score its test part.

    ``X``: features (DataFrame or array) or raw records; ``y``: integer damage levels; ``levels``:
    the ordered levels (default: sorted unique ``y``), ``class_names`` their labels. With ``groups``
    (recording ids) the splits are checked to be grouped.
    """
    y = np.asarray(y)
    if len(y) != len(X):
        raise ValueError(f"X has {len(X)} rows but y has {len(y)}")
    if not splits:
        raise ValueError("splits: at least one split needed")
    if groups is not None:
        check_disjoint_groups(splits, groups)
    levels = sorted(np.unique(y).tolist()) if levels is None else list(levels)
    class_names = [str(v) for v in levels] if class_names is None else [str(c) for c in class_names]
    if len(class_names) != len(levels):
        raise ValueError(f"class_names has {len(class_names)} entries for {len(levels)} levels")
    result = EvaluationResult(scheme=scheme, levels=levels, class_names=class_names)
    iterator = splits
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(splits, desc=scheme, leave=False)
    for split in iterator:
        model = clone(estimator)
        start = time.perf_counter()
        model.fit(_take(X, split.train_index), y[split.train_index])
        fit_seconds = time.perf_counter() - start
        X_test = _take(X, split.test_index)
        y_true = y[split.test_index]
        y_pred = np.asarray(model.predict(X_test))
        proba = None
        if hasattr(model, "predict_proba"):
            raw = np.asarray(model.predict_proba(X_test))
            proba = np.zeros((len(y_true), len(levels)))
            for j, c in enumerate(np.asarray(model.classes_).tolist()):
                proba[:, levels.index(c)] = raw[:, j]
        cm = confusion(y_true, y_pred, levels)
        scores, ranks = fitted_ranking(model)
        result.folds.append(
            FoldResult(
                name=split.name,
                n_train=len(split.train_index),
                n_test=len(split.test_index),
                accuracy=float(np.mean(y_true == y_pred)),
                mae_levels=ordinal_mae(cm, levels),
                confusion=cm,
                test_index=np.asarray(split.test_index),
                y_true=y_true,
                y_pred=y_pred,
                proba=proba,
                fit_seconds=fit_seconds,
                feature_scores=scores,
                feature_ranks=ranks,
            )
        )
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

        fig, ax = plt.subplots(figsize=(5, 3.5)) if ax is None else (ax.figure, ax)
        t = self.table[np.isfinite(self.table["snr_db"])]
        ax.plot(t["snr_db"], t["accuracy"], "o-", label="accuracy")
        clean = self.table[~np.isfinite(self.table["snr_db"])]
        if len(clean):
            ax.axhline(
                float(clean["accuracy"].iloc[0]), color="tab:blue", ls=":", lw=1, label="no added noise"
            )
        ax.set_xlabel("SNR (dB)")
        ax.set_ylabel("accuracy")
        ax.set_ylim(0, 1.02)
        ax2 = ax.twinx()
        ax2.plot(t["snr_db"], t["mae_levels"], "s--", color="tab:red", label="MAE (levels)")
        ax2.set_ylabel("MAE (levels)")
        ax.set_title(f"{self.scheme}: accuracy against noise")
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


def example_problem(
    n_recordings_per_level: int = 4,
    records_per_recording: int = 6,
    n_levels: int = 3,
    n_loads: int = 3,
    seed: int = 0,
    snr_db=(10.0, 20.0),
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Small synthetic feature table + metadata for tests and docs, from the one example generator.

    Recording ``r`` of each damage level runs at load ``(0, 20, 40, 60, 80)[r % n_loads]`` % and is made
    by :func:`gearml.datasets.examples.example_recording` (one channel ``ch``: mesh tone + resonance
    bursts growing with the level + white noise at each record's labelled ``snr_db``, records cycling
    through ``snr_db``). Features per record: ``ch__kurtosis`` (m4 / m2², 3 for a Gaussian),
    ``ch__crest`` (peak / RMS) — both rise with the level and fall as the noise grows — and
    ``ch__noise``, a standard normal draw unrelated to the records. Returns ``(features, metadata)``.
    """
    from gearml.datasets.examples import example_recording
    from gearml.datasets.metadata import RecordingInfo, metadata_table, record_metadata

    loads = (0, 20, 40, 60, 80)
    if not 1 <= n_loads <= len(loads):
        raise ValueError(f"n_loads must be in 1..{len(loads)}, got {n_loads}")
    if n_levels < 1 or n_recordings_per_level < 1:
        raise ValueError(
            f"n_levels and n_recordings_per_level must be >= 1, got {n_levels}, {n_recordings_per_level}"
        )
    rng = np.random.default_rng(seed)
    rows, blocks = [], []
    rec = 0
    for level in range(n_levels):
        for r in range(n_recordings_per_level):
            load = loads[r % n_loads]
            rec += 1
            records, record_snr = example_recording(
                level,
                float(load),
                rng,
                snr_db=snr_db,
                records_per_recording=records_per_recording,
                channels=("ch",),
            )
            blocks.append(records["ch"])
            info = RecordingInfo(f"rec{rec:03d}", f"level{level}", level, "example", load_percent=float(load))
            rows.append(record_metadata(info, np.arange(records_per_recording), snr_db=record_snr))
    x = np.concatenate(blocks, axis=0)
    centred = x - x.mean(axis=1, keepdims=True)
    m2 = np.mean(centred**2, axis=1)
    features = pd.DataFrame(
        {
            "ch__kurtosis": np.mean(centred**4, axis=1) / m2**2,
            "ch__crest": np.max(np.abs(x), axis=1) / np.sqrt(np.mean(x**2, axis=1)),
            "ch__noise": rng.standard_normal(len(x)),
        }
    )
    return features, metadata_table(rows)


def add_white_noise(records, n_channels: int, snr_db: float, rng: np.random.Generator) -> np.ndarray:
    """``records`` (n, n_channels * n_samples, channel-major) plus white noise at ``snr_db`` (dB) against
    each record's own power per channel: :func:`gearml.signals.noise.add_noise` on the
    (n, n_channels, n_samples) blocks, i.e. ``P_signal = mean(x²)`` of one record of one channel."""
    from gearml.signals.noise import add_noise

    x = np.asarray(records, dtype=float)
    if x.ndim != 2 or n_channels < 1 or x.shape[1] % n_channels:
        raise ValueError(
            f"records must be 2-D with a width divisible by n_channels={n_channels}, got shape {x.shape}"
        )
    blocks = x.reshape(x.shape[0], n_channels, -1)
    return add_noise(blocks, snr_db, "white", rng).reshape(x.shape)


def noise_robustness(
    estimator,
    records,
    y,
    splits: Sequence[Split],
    extractor,
    snr_db_levels: Sequence[float],
    *,
    scheme: str,
    n_channels: int,
    seed: int = 0,
) -> NoiseCurve:
    """Accuracy against added noise: fit on the clean training features of every split, test on the
    split's raw test records with white noise added at each SNR (dB) by :func:`add_white_noise` (the
    definition of ``gearml.signals.noise.add_noise``, as in the generated datasets: per record and
    channel, ``P_signal = mean(x²)``), features extracted by ``extractor`` (fitted). ``snr_db`` inf in
    the table = no added noise."""
    rng = np.random.default_rng(seed)
    y = np.asarray(y)
    clean = extractor.transform(records)
    rows = []
    fitted = []
    for split in splits:
        model = clone(estimator).fit(_take(clean, split.train_index), y[split.train_index])
        fitted.append(model)
    for snr in [np.inf, *[float(s) for s in snr_db_levels]]:
        correct, abs_error, n = 0, 0.0, 0
        for split, model in zip(splits, fitted, strict=True):
            test = np.asarray(records)[split.test_index]
            if np.isfinite(snr):
                test = add_white_noise(test, n_channels, snr, rng)
            pred = np.asarray(model.predict(extractor.transform(test)))
            truth = y[split.test_index]
            correct += int(np.sum(pred == truth))
            abs_error += float(np.sum(np.abs(pred.astype(float) - truth)))
            n += len(truth)
        rows.append({"snr_db": snr, "n_records": n, "accuracy": correct / n, "mae_levels": abs_error / n})
    return NoiseCurve(scheme=f"{scheme}_added_noise", table=pd.DataFrame(rows))
