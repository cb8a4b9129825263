"""Feature ranking inside a pipeline, and its stability across cross-validation folds.

- :func:`fisher_score`: between- over within-class sum of squares per feature (a constant multiple of
  scikit-learn's ANOVA ``f_classif``, so both rank alike).
- :func:`change_percentage_score`: mean |paper Eq. 7| of the damaged class means against the healthy one.
- :class:`RankingSelector`: selector transformer over four methods ("fisher", "mutual_info",
  "change_percentage", "wrapper" = sequential forward selection with a CV score).
- :func:`rank_features` / :class:`FeatureRanking`: rank inside every training fold and report mean/std
  rank per feature, Kendall's W and the mean pairwise Spearman correlation of the fold rankings.
"""

from __future__ import annotations

import numbers
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, clone
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.feature_selection import SelectorMixin, mutual_info_classif
from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold, check_cv, cross_val_score
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from gearml.errors import InputError
from gearml.features.sensitivity import change_percentage

METHODS = ("fisher", "mutual_info", "change_percentage", "wrapper")


def check_ranking_values(method, k) -> None:
    """``ValueError`` unless ``method`` is one of :data:`METHODS` and ``k`` a positive integer or
    ``"all"`` (what :class:`RankingSelector` checks in ``fit``; experiment configs check it when read)."""
    if method not in METHODS:
        raise InputError(f"method must be one of {METHODS}, got {method!r}")
    if isinstance(k, str) and k == "all":
        return
    if not (isinstance(k, numbers.Integral) and not isinstance(k, bool) and k >= 1):
        raise InputError(f"k must be a positive integer or 'all', got {k!r}")


def fisher_score(X, y) -> np.ndarray:
    """Fisher score per feature: ``sum_c n_c (mu_c - mu)^2 / sum_c sum_{i in c} (x_i - mu_c)^2``.

    Equals ``F * (C - 1) / (n - C)`` with F the ANOVA statistic of ``sklearn.feature_selection.f_classif``.
    A feature that is constant inside every class but differs between classes scores ``inf``;
    one constant overall scores 0.
    """
    X = np.asarray(X, dtype=float)
    classes, y_index = np.unique(y, return_inverse=True)
    counts = np.bincount(y_index).astype(float)
    means = np.zeros((len(classes), X.shape[1]))
    np.add.at(means, y_index, X)
    means /= counts[:, None]
    between = counts @ (means - X.mean(axis=0)) ** 2
    within = ((X - means[y_index]) ** 2).sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        score = between / within
    score[(within == 0) & (between <= 1e-300)] = 0.0
    return score


def default_healthy_label(classes):
    """The healthy class: the label ``"healthy"`` if present, else the lowest (sorted) class."""
    classes = np.asarray(classes)
    if classes.dtype.kind in "OUS" and "healthy" in set(classes.tolist()):
        return "healthy"
    return np.sort(classes)[0]


def change_percentage_score(X, y, healthy_label=None) -> np.ndarray:
    """Mean over damaged classes of |change_percentage(class mean, healthy mean)| per feature (fractions).

    Use raw (unscaled) features: Eq. 7 divides by the healthy value. ``healthy_label`` defaults to
    :func:`default_healthy_label`. Where the healthy mean is 0 the change is undefined and the score is
    0 (ranked last), with the warning of ``gearml.features.sensitivity.change_percentage``.
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(y)
    classes = np.unique(y)
    healthy = default_healthy_label(classes) if healthy_label is None else healthy_label
    if healthy not in set(classes.tolist()):
        raise InputError(f"healthy_label {healthy!r} is not one of the classes {classes.tolist()}")
    damaged = [c for c in classes if c != healthy]
    healthy_mean = X[y == healthy].mean(axis=0)
    damaged_means = np.array([X[y == c].mean(axis=0) for c in damaged])
    change = np.atleast_2d(change_percentage(damaged_means, healthy_mean))
    return np.nan_to_num(np.abs(change).mean(axis=0), nan=0.0)


def ranks_from_scores(scores) -> np.ndarray:
    """Rank 1 = highest score; ties broken by feature order."""
    order = np.argsort(-np.asarray(scores, dtype=float), kind="stable")
    ranks = np.empty(len(order), dtype=int)
    ranks[order] = np.arange(1, len(order) + 1)
    return ranks


class RankingSelector(SelectorMixin, BaseEstimator):
    """Rank features and keep the ``k`` best, inside a pipeline.

    Parameters
    ----------
    method : {"fisher", "mutual_info", "change_percentage", "wrapper"}
        fisher: :func:`fisher_score`. mutual_info: ``mutual_info_classif`` (k-NN estimate, seeded by
        ``random_state``). change_percentage: :func:`change_percentage_score` (put the selector before
        any scaler). wrapper: sequential forward selection, adding at each step the feature that most
        raises the mean ``cv``-fold ``scoring`` of ``estimator`` on the selected set, until ``k``
        features are selected.
    k : int >= 1 or "all"
        Number of features kept. Larger than the number of features: all are kept, with a warning.
    healthy_label : label or None
        Healthy class for change_percentage (None: "healthy" if present, else the lowest class).
    estimator : classifier or None
        Wrapper model (None: ``LinearDiscriminantAnalysis()``).
    cv : int or CV splitter
        Wrapper folds (an int gives StratifiedKFold, reduced to the smallest class count).
    scoring : str
        Wrapper score, any scikit-learn scorer name.
    n_neighbors : int
        Neighbours of the mutual-information estimate.
    random_state : int
        Seeds mutual_info (fixed by default, so rankings repeat).

    Attributes
    ----------
    scores_ : (n_features,) higher is better. For "wrapper": the CV score of the selected set right
        after the feature joined it (selected features) or of the final set plus the feature (others).
    ranking_ : (n_features,) 1 = best. For "wrapper": the selection order, then the others by score.
    n_features_in_, feature_names_in_, k_ : the number of features kept.
    """

    def __init__(
        self,
        method="fisher",
        k=10,
        healthy_label=None,
        estimator=None,
        cv=3,
        scoring="accuracy",
        n_neighbors=3,
        random_state=0,
    ):
        self.method = method
        self.k = k
        self.healthy_label = healthy_label
        self.estimator = estimator
        self.cv = cv
        self.scoring = scoring
        self.n_neighbors = n_neighbors
        self.random_state = random_state

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.required = True
        return tags

    def _check_k(self, n_features):
        check_ranking_values(self.method, self.k)
        if self.k == "all":
            return n_features
        if self.k > n_features:
            warnings.warn(
                f"k={self.k} is greater than n_features={n_features}; all features are kept",
                UserWarning,
                stacklevel=3,
            )
            return n_features
        return int(self.k)

    def fit(self, X, y):
        """Score and rank the features; returns self."""
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        check_ranking_values(self.method, self.k)
        n_classes = len(np.unique(y))
        if n_classes < 2:
            raise InputError(f"RankingSelector needs at least 2 classes in y, got {n_classes} class")
        self.k_ = self._check_k(X.shape[1])
        if self.method == "fisher":
            self.scores_ = fisher_score(X, y)
        elif self.method == "mutual_info":
            self.scores_ = mutual_info_classif(
                X, y, n_neighbors=self.n_neighbors, random_state=self.random_state
            )
        elif self.method == "change_percentage":
            self.scores_ = change_percentage_score(X, y, self.healthy_label)
        else:
            self.scores_, self.ranking_ = self._forward_selection(X, y)
            return self
        self.ranking_ = ranks_from_scores(self.scores_)
        return self

    def _forward_selection(self, X, y):
        estimator = LinearDiscriminantAnalysis() if self.estimator is None else self.estimator
        cv = self.cv
        if isinstance(cv, numbers.Integral):
            smallest = np.unique(y, return_counts=True)[1].min()
            if smallest < 2:
                raise InputError("method='wrapper' needs at least 2 samples of every class for its CV")
            cv = StratifiedKFold(n_splits=int(min(cv, smallest)))
        cv = check_cv(cv, y, classifier=True)
        n_features = X.shape[1]
        selected, scores = [], np.full(n_features, -np.inf)
        candidate_scores = np.full(n_features, -np.inf)
        while len(selected) < self.k_:
            remaining = [j for j in range(n_features) if j not in selected]
            for j in remaining:
                columns = [*selected, j]
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    candidate_scores[j] = np.mean(
                        cross_val_score(clone(estimator), X[:, columns], y, cv=cv, scoring=self.scoring)
                    )
            best = max(remaining, key=lambda j: (candidate_scores[j], -j))
            selected.append(best)
            scores[best] = candidate_scores[best]
        others = [j for j in range(n_features) if j not in selected]
        scores[others] = candidate_scores[others] if len(selected) < n_features else scores[others]
        ranking = np.empty(n_features, dtype=int)
        ranking[selected] = np.arange(1, len(selected) + 1)
        others.sort(key=lambda j: (-candidate_scores[j], j))
        ranking[others] = np.arange(len(selected) + 1, n_features + 1)
        return scores, ranking

    def _get_support_mask(self):
        check_is_fitted(self)
        return self.ranking_ <= self.k_


# -- stability across folds -------------------------------------------------------------------------
def kendall_w(ranks) -> float:
    """Kendall's coefficient of concordance of ``ranks`` (n_raters, n_items), no ties: 1 = identical."""
    ranks = np.asarray(ranks, dtype=float)
    m, n = ranks.shape
    if n < 2 or m < 1:
        return float("nan")
    totals = ranks.sum(axis=0)
    s = ((totals - m * (n + 1) / 2.0) ** 2).sum()
    return float(12.0 * s / (m**2 * (n**3 - n)))


def mean_pairwise_spearman(ranks) -> float:
    """Mean Spearman correlation over all pairs of rows of ``ranks`` (n_raters, n_items), no ties."""
    ranks = np.asarray(ranks, dtype=float)
    m, n = ranks.shape
    if m < 2 or n < 2:
        return float("nan")
    rho = [
        1.0 - 6.0 * ((ranks[a] - ranks[b]) ** 2).sum() / (n * (n**2 - 1))
        for a in range(m)
        for b in range(a + 1, m)
    ]
    return float(np.mean(rho))


@dataclass
class FeatureRanking:
    """Ranking of features on all data and in every training fold.

    ``scores``/``ranks``: (n_features,) on all data; ``fold_scores``/``fold_ranks``: (n_folds, n_features).
    """

    method: str
    feature_names: list
    scores: np.ndarray
    ranks: np.ndarray
    fold_scores: np.ndarray
    fold_ranks: np.ndarray

    @property
    def mean_rank(self) -> np.ndarray:
        return self.fold_ranks.mean(axis=0)

    @property
    def std_rank(self) -> np.ndarray:
        return self.fold_ranks.std(axis=0)

    @property
    def kendall_w(self) -> float:
        """Concordance of the fold rankings (1 = every fold ranks alike, ~1/n_folds = unrelated)."""
        return kendall_w(self.fold_ranks)

    @property
    def mean_spearman(self) -> float:
        """Mean pairwise Spearman correlation of the fold rankings."""
        return mean_pairwise_spearman(self.fold_ranks)

    def summary(self) -> dict:
        return {
            "method": self.method,
            "n_folds": int(self.fold_ranks.shape[0]),
            "kendall_w": self.kendall_w,
            "mean_spearman": self.mean_spearman,
        }

    def to_dataframe(self) -> pd.DataFrame:
        """One row per feature, best mean fold rank first; the stability numbers are in ``.attrs``."""
        frame = pd.DataFrame(
            {
                "feature": self.feature_names,
                "score": self.scores,
                "rank": self.ranks,
                "mean_rank": self.mean_rank,
                "std_rank": self.std_rank,
                "min_rank": self.fold_ranks.min(axis=0),
                "max_rank": self.fold_ranks.max(axis=0),
            }
        ).sort_values(["mean_rank", "rank"], kind="stable", ignore_index=True)
        frame.attrs.update(self.summary())
        return frame

    def plot(self, ax=None, top=None):
        """Mean fold rank per feature with ±1 std bars (best at the top); returns the figure."""
        import matplotlib.pyplot as plt

        frame = self.to_dataframe()
        if top is not None:
            frame = frame.head(top)
        if ax is None:
            _, ax = plt.subplots(figsize=(6, 0.3 * len(frame) + 1.5))
        y = np.arange(len(frame))
        ax.barh(y, frame["mean_rank"], xerr=frame["std_rank"], color="tab:blue", alpha=0.7, capsize=2)
        ax.set_yticks(y, frame["feature"])
        ax.invert_yaxis()
        ax.set_xlabel("rank across folds (1 = best), mean ± std")
        ax.set_title(
            f"{self.method} ranking: Kendall W = {self.kendall_w:.2f}, "
            f"mean Spearman = {self.mean_spearman:.2f}",
            fontsize=9,
        )
        ax.figure.tight_layout()
        return ax.figure


def rank_features(
    X, y, *, method="fisher", cv=5, groups=None, feature_names=None, random_state=0, **selector_params
) -> FeatureRanking:
    """Rank the features of X on all data and inside each training fold of ``cv``.

    ``cv`` is an int (StratifiedGroupKFold by ``groups`` if given, else StratifiedKFold; shuffled with
    ``random_state``) or a splitter / iterable of (train, test) index pairs. ``feature_names`` defaults
    to the DataFrame columns or ``x0..``. Other keywords go to :class:`RankingSelector`.
    """
    if feature_names is None:
        feature_names = (
            list(X.columns) if isinstance(X, pd.DataFrame) else [f"x{i}" for i in range(np.shape(X)[1])]
        )
    X = np.asarray(X, dtype=float)
    y = np.asarray(y)
    if len(feature_names) != X.shape[1]:
        raise InputError(f"feature_names has {len(feature_names)} names for {X.shape[1]} features")
    if isinstance(cv, numbers.Integral):
        if groups is not None:
            cv = StratifiedGroupKFold(n_splits=int(cv), shuffle=True, random_state=random_state)
        else:
            cv = StratifiedKFold(n_splits=int(cv), shuffle=True, random_state=random_state)
    splits = list(cv.split(X, y, groups)) if hasattr(cv, "split") else list(cv)
    selector = RankingSelector(method=method, k="all", random_state=random_state, **selector_params)
    full = clone(selector).fit(X, y)
    fold_scores, fold_ranks = [], []
    for train, _ in splits:
        fitted = clone(selector).fit(X[train], y[train])
        fold_scores.append(fitted.scores_)
        fold_ranks.append(fitted.ranking_)
    return FeatureRanking(
        method=method,
        feature_names=list(feature_names),
        scores=full.scores_,
        ranks=full.ranking_,
        fold_scores=np.array(fold_scores),
        fold_ranks=np.array(fold_ranks),
    )
