"""Named model pipelines used by training: one registry, ``make_model(name, **params)``.

Every model is a ``sklearn.pipeline.Pipeline`` over a feature table, with steps

    [("select", RankingSelector)]   optional, first (before scaling: change percentage needs raw values)
    ("scale", StandardScaler)       where the model needs it (not the random forest, not the MLP,
                                    which standardises inside)
    [("kpca", KernelPCA)]           kpca_lda only
    ("clf", classifier)

Every classifier has ``predict_proba``.

``make_tuned_model(name, ...)`` wraps such a pipeline (selector included) in :class:`GroupedGridSearch`:
its hyper-parameters (``TUNING_GRIDS[name]``) are chosen inside every ``fit`` by an inner cross-validation
grouped by recording (``inner="recording"``) or leaving one condition out (e.g. ``inner="load"``, mirroring
an outer leave-one-load-out), so an outer evaluation never sees its own test folds during the choice.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pandas as pd
from sklearn import config_context
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.calibration import CalibratedClassifierCV
from sklearn.decomposition import KernelPCA
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.ensemble import RandomForestClassifier
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import LeaveOneGroupOut, ParameterGrid, StratifiedGroupKFold
from sklearn.neighbors import KNeighborsClassifier
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC
from sklearn.utils.metadata_routing import get_routing_for_object
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, check_X_y

from gearml.datasets.metadata import condition_column
from gearml.errors import InputError

from .kfda import KernelFisherDiscriminant


def _lda(random_state):
    return [("scale", StandardScaler()), ("clf", LinearDiscriminantAnalysis())]


def _slda(random_state):
    return [("scale", StandardScaler()), ("clf", LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto"))]


def _logreg(random_state):
    return [("scale", StandardScaler()), ("clf", LogisticRegression(C=1.0, max_iter=3000))]


def _svm(random_state):
    # SVC(probability=True) is deprecated in scikit-learn 1.9: Platt scaling through the calibrator
    svc = SVC(kernel="rbf", C=10.0, gamma="scale", random_state=random_state)
    return [("scale", StandardScaler()), ("clf", CalibratedClassifierCV(svc, ensemble=False, cv=3))]


def _random_forest(random_state):
    return [("clf", RandomForestClassifier(n_estimators=100, n_jobs=1, random_state=random_state))]


def _knn(random_state):
    return [("scale", StandardScaler()), ("clf", KNeighborsClassifier(n_neighbors=5))]


def _kpca_lda(random_state):
    kpca = KernelPCA(n_components=30, kernel="rbf", gamma=None, random_state=random_state)
    return [("scale", StandardScaler()), ("kpca", kpca), ("clf", LinearDiscriminantAnalysis())]


def _kfda(random_state):
    # exact kernel up to 1500 training records, a 1500-landmark Nyström map above
    kfda = KernelFisherDiscriminant(
        kernel="rbf", gamma="scale", reg=1e-3, nystroem=1500, random_state=random_state
    )
    return [("scale", StandardScaler()), ("clf", kfda)]


def _mlp(random_state):
    from .mlp import TorchMLPClassifier  # torch loads only when an MLP is built

    # one torch thread: networks this small gain nothing from intra-op threads, and two threads
    # contending with other work on 2 cores ran ~25x slower (CPU time, side by side on the same fit)
    return [("clf", TorchMLPClassifier(n_threads=1, random_state=random_state))]


# name -> (step factory, prefix that plain keyword parameters of make_model are routed to, description)
_REGISTRY: dict[str, tuple[Callable, str, str]] = {
    "lda": (_lda, "clf", "StandardScaler + linear discriminant analysis"),
    "slda": (_slda, "clf", "StandardScaler + LDA with Ledoit-Wolf shrinkage"),
    "logreg": (_logreg, "clf", "StandardScaler + logistic regression (C=1)"),
    "svm": (_svm, "clf__estimator", "StandardScaler + RBF SVC (C=10), Platt-calibrated probabilities"),
    "random_forest": (_random_forest, "clf", "random forest, 100 trees"),
    "knn": (_knn, "clf", "StandardScaler + 5-nearest neighbours"),
    "kpca_lda": (_kpca_lda, "kpca", "StandardScaler + RBF KernelPCA (30 components) + LDA"),
    "kfda": (_kfda, "clf", "StandardScaler + RBF kernel Fisher discriminant (Nyström above 1500 records)"),
    "mlp": (_mlp, "clf", "torch MLP (64, 32), standardises inside, one torch thread"),
}

MODEL_NAMES: tuple[str, ...] = tuple(_REGISTRY)


def classifier(name: str, random_state=None, **params):
    """The classifier step (``"clf"``) of the named model, e.g. for a grid over classifiers; ``params``
    are routed like ``make_model``'s plain keywords (``n_estimators=50`` for random_forest)."""
    if any(key.split("__")[0] != "clf" for key in params if "__" in key):
        raise InputError(f"classifier {name!r}: parameters must be its own, got {sorted(params)}")
    return dict(make_model(name, random_state=random_state, **params).steps)["clf"]


def describe_models() -> dict[str, str]:
    """One-line description per model name."""
    return {name: entry[2] for name, entry in _REGISTRY.items()}


def make_model(name: str, *, features=None, selector=None, random_state=None, **params) -> Pipeline:
    """Build the named pipeline (one of ``MODEL_NAMES``).

    Parameters
    ----------
    name : model name, see ``MODEL_NAMES`` / ``describe_models()``.
    features : optional first step ``"features"`` turning raw records into features (a
        ``gearml.features.ConditionAwareFeatures`` or ``FeatureExtractor``): the pipeline then takes raw
        records, which is what gearml evaluates and exports.
    selector : optional transformer (e.g. ``RankingSelector(method="fisher", k=6)``) put before the
        model's steps as step ``"select"``.
    random_state : seeds every step that takes one (SVC, forest, KernelPCA, KFDA's Nyström, MLP).
    **params : plain names go to the model's main step (``C=3`` for svm goes to the SVC,
        ``n_components=10`` for kpca_lda to the KernelPCA, ``reg=1e-2`` for kfda to the KFDA);
        names with ``__`` are pipeline parameters (``scale__with_mean=False``, ``clf__n_components=1``).
    """
    if name not in _REGISTRY:
        raise InputError(f"model name must be one of {MODEL_NAMES}, got {name!r}")
    factory, prefix, _ = _REGISTRY[name]
    steps = factory(random_state)
    if selector is not None:
        steps = [("select", selector), *steps]
    if features is not None:
        steps = [("features", features), *steps]
    pipeline = Pipeline(steps)
    routed = {(key if "__" in key else f"{prefix}__{key}"): value for key, value in params.items()}
    valid = pipeline.get_params(deep=True)
    unknown = sorted(key for key in routed if key not in valid)
    if unknown:
        raise InputError(
            f"unknown parameter(s) {unknown} for model {name!r}; plain names go to step {prefix!r}, "
            f"valid pipeline parameters are {sorted(k for k in valid if '__' in k)}"
        )
    pipeline.set_params(**routed)
    _check_values(pipeline, name)
    return pipeline


def _check_values(pipeline: Pipeline, name: str) -> None:
    """``InputError`` for a parameter value a step's own constraints refuse (scikit-learn's, checked at
    fit otherwise: a traceback after the dataset is made)."""
    from sklearn.utils._param_validation import InvalidParameterError

    for _, step in pipeline.steps:
        if getattr(step, "_parameter_constraints", None) and hasattr(step, "_validate_params"):
            try:
                step._validate_params()
            except InvalidParameterError as exc:
                raise InputError(f"model {name!r}: {exc}") from exc


# ----------------------------------------------------------------------------------------------------------
# tuned variants: the same kernel grid (RBF gamma, standardised features) and one capacity control each,
# 5 x 4 = 20 candidates for both models of the KFDA vs KernelPCA + LDA comparison
_GAMMAS = [0.01, 0.03, 0.1, 0.3, 1.0]
TUNING_GRIDS: dict[str, dict[str, list]] = {
    "kfda": {"clf__gamma": _GAMMAS, "clf__reg": [1e-3, 1e-2, 1e-1, 1.0]},
    "kpca_lda": {"kpca__gamma": _GAMMAS, "kpca__n_components": [10, 20, 40, 80]},
}


INNER_SCHEMES_HELP = (
    "'recording' (grouped k-fold by recording) or a condition to leave out one value at a time "
    "('load', 'speed', 'run' or a metadata column)"
)


def routed_kwargs(
    conditions=None, reference=None, index=None, *, estimator=None, method: str = "fit"
) -> dict:
    """Metadata for a routed ``method`` call: ``conditions`` (rows ``index`` of it, if given) and the
    ``reference`` (never sliced: it is the machine's healthy records), each only when given and, with
    ``estimator``, only when the estimator consumes it (scikit-learn metadata routing)."""
    out = {}
    if conditions is not None:
        out["conditions"] = conditions if index is None else conditions.iloc[index]
    if reference is not None:
        out["reference"] = reference
    if estimator is not None and out:
        consumed = get_routing_for_object(estimator).consumes(method, list(out))
        out = {k: v for k, v in out.items() if k in consumed}
    return out


class GroupedGridSearch(ClassifierMixin, BaseEstimator):
    """Exhaustive grid search by an inner grouped cross-validation inside ``fit`` (nested CV when the
    search itself is evaluated), refit on all of ``X`` with the best candidate (highest mean inner
    accuracy, the first in grid order on ties).

    Groups come from ``conditions`` (scikit-learn metadata routing; a DataFrame with one row per record),
    so an outer evaluation's recordings and conditions decide the inner folds too:

    - ``inner="recording"``: ``StratifiedGroupKFold`` grouped by ``conditions["recording_id"]``, so the
      records of one recording are never split between inner train and validation folds; without
      ``conditions`` every row is its own group (``grouped_ = False``).
    - any other ``inner`` (``"load"``, ``"speed"``, ``"run"`` or a metadata column): leave one value of
      that condition out at a time, which mirrors an outer leave-one-condition-out evaluation; a
      recording never spans two values (checked). Needs ``conditions`` with at least 2 values.
    - a tuple of conditions: leave one value out of the first of them with at least 3 values in ``X``
      (so every inner fold trains on 2 or more), else grouped by recording.

    ``conditions`` rows and the ``reference`` (healthy records for the baseline mode) are passed on to
    the candidates' ``fit`` and ``predict`` (the reference whole: it holds every condition's references).

    Parameters
    ----------
    estimator : classifier (e.g. a gearml pipeline, features and selector included).
    param_grid : dict of parameter name -> candidate list.
    n_splits : inner folds for ``inner="recording"``, reduced to the smallest number of groups of a class.
    random_state : shuffling of the inner folds (``inner="recording"``).
    inner : see above.

    Attributes
    ----------
    best_params_, best_score_ (mean inner accuracy; ties go to the lower mean absolute error in levels
    when the classes are integers, then to grid order), best_estimator_, cv_results_ (``params``,
    ``mean_test_score``, ``std_test_score``, ``mean_test_mae``, ``split_test_scores``), classes_,
    n_splits_, grouped_, inner_ (the inner scheme used: "recording" or a condition column).
    """

    __metadata_request__fit = {"conditions": True, "reference": True}
    __metadata_request__predict = {"conditions": True, "reference": True}
    __metadata_request__predict_proba = {"conditions": True, "reference": True}

    def __init__(self, estimator, param_grid, n_splits: int = 3, random_state=None, inner: str = "recording"):
        self.estimator = estimator
        self.param_grid = param_grid
        self.n_splits = n_splits
        self.random_state = random_state
        self.inner = inner

    def _splits(self, X, y, conditions) -> tuple[list, bool]:
        inner = self.inner
        if isinstance(inner, list | tuple):
            chosen = "recording"
            for candidate in inner:
                if conditions is None or candidate == "recording":
                    continue
                try:
                    column = condition_column(conditions, candidate)
                except ValueError:
                    continue
                if conditions[column].astype(str).nunique() >= 3:
                    chosen = candidate
                    break
            inner = chosen
        if not isinstance(inner, str) or not inner:
            raise InputError(f"inner must be {INNER_SCHEMES_HELP}, got {self.inner!r}")
        self.inner_ = inner
        if inner != "recording":
            if conditions is None:
                raise InputError(f"inner={inner!r} needs conditions (metadata routing) to leave one out")
            column = condition_column(conditions, inner)
            self.inner_ = column
            values = conditions[column].astype(str).to_numpy()
            if "recording_id" in conditions:
                per_recording = pd.Series(values).groupby(conditions["recording_id"].to_numpy()).nunique()
                spanning = per_recording.index[per_recording > 1].tolist()
                if spanning:
                    raise InputError(f"inner={inner!r}: recordings {spanning[:5]} span several {column}")
            if len(np.unique(values)) < 2:
                raise InputError(f"inner={inner!r} needs at least 2 values of {column}, got 1")
            return list(LeaveOneGroupOut().split(X, y, values)), True
        grouped = conditions is not None and "recording_id" in conditions
        groups = conditions["recording_id"].astype(str).to_numpy() if grouped else np.arange(len(y))
        groups_per_class = pd.Series(groups).groupby(y).nunique().min()
        n_splits = int(min(self.n_splits, groups_per_class))
        if n_splits < 2:
            raise InputError("GroupedGridSearch needs at least 2 groups (recordings) of every class")
        splitter = StratifiedGroupKFold(n_splits=n_splits, shuffle=True, random_state=self.random_state)
        return list(splitter.split(X, y, groups)), grouped

    def fit(self, X, y, conditions=None, reference=None):
        if not isinstance(self.n_splits, int | np.integer) or self.n_splits < 2:
            raise InputError(f"n_splits must be an int >= 2, got {self.n_splits!r}")
        grids = self.param_grid if isinstance(self.param_grid, list | tuple) else [self.param_grid]
        if not grids or not all(isinstance(g, Mapping) and g for g in grids):
            raise TypeError(
                f"param_grid must be a non-empty dict (or list of dicts) of candidates, got {self.param_grid}"
            )
        # validation only (sparse refused, y raveled, lengths equal); finiteness and dtypes are left to
        # the estimator, which may take raw records
        X, y = check_X_y(X, y, accept_sparse=False, dtype=None, ensure_all_finite=False)
        check_classification_targets(y)  # "Unknown label type" for continuous / object-number targets
        if len(np.unique(y)) < 2:
            raise InputError(f"GroupedGridSearch needs at least 2 classes, got 1 class ({np.unique(y)})")
        if conditions is not None and len(conditions) != len(y):
            raise InputError(f"conditions have {len(conditions)} rows for {len(y)} records")
        splits, grouped = self._splits(X, y, conditions)
        candidates = list(ParameterGrid(self.param_grid))
        scores = np.zeros((len(candidates), len(splits)))
        errors = np.zeros((len(candidates), len(splits)))
        ordinal = np.issubdtype(np.asarray(y).dtype, np.integer)
        with config_context(enable_metadata_routing=True):
            for s, (train, test) in enumerate(splits):  # each split's rows copied once, for every candidate
                X_train, X_test, y_train, y_test = X[train], X[test], y[train], y[test]
                for c, params in enumerate(candidates):
                    model = clone(self.estimator).set_params(**clone(params, safe=False))
                    model.fit(
                        X_train, y_train, **routed_kwargs(conditions, reference, train, estimator=model)
                    )
                    kwargs = routed_kwargs(conditions, reference, test, estimator=model, method="predict")
                    pred = model.predict(X_test, **kwargs)
                    scores[c, s] = float(np.mean(pred == y_test))
                    if ordinal:
                        errors[c, s] = float(np.mean(np.abs(np.asarray(pred, dtype=float) - y_test)))
            mean_score, mean_error = scores.mean(axis=1), errors.mean(axis=1)
            best = min(range(len(candidates)), key=lambda c: (-mean_score[c], mean_error[c], c))
            self.best_params_ = candidates[best]
            self.best_estimator_ = clone(self.estimator).set_params(**clone(self.best_params_, safe=False))
            self.best_estimator_.fit(X, y, **routed_kwargs(conditions, reference, estimator=self.estimator))
        self.best_score_ = float(scores[best].mean())
        self.cv_results_ = {
            "params": candidates,
            "mean_test_score": scores.mean(axis=1),
            "std_test_score": scores.std(axis=1),
            "mean_test_mae": mean_error,
            "split_test_scores": scores,
        }
        self.classes_ = np.asarray(self.best_estimator_.classes_)
        self.n_features_in_ = int(np.shape(X)[1])
        self.n_splits_ = len(splits)
        self.grouped_ = bool(grouped)
        return self

    def predict(self, X, conditions=None, reference=None):
        check_is_fitted(self, "best_estimator_")
        with config_context(enable_metadata_routing=True):
            kwargs = routed_kwargs(conditions, reference, estimator=self.best_estimator_, method="predict")
            return self.best_estimator_.predict(X, **kwargs)

    def predict_proba(self, X, conditions=None, reference=None):
        check_is_fitted(self, "best_estimator_")
        with config_context(enable_metadata_routing=True):
            kwargs = routed_kwargs(
                conditions, reference, estimator=self.best_estimator_, method="predict_proba"
            )
            return self.best_estimator_.predict_proba(X, **kwargs)


def check_step_candidates(name: str, param_grid: Mapping[str, Any]) -> None:
    """``ValueError`` when a whole-step candidate of ``param_grid`` for model ``name`` (a classifier
    name, or a table with its parameters) cannot be built: checked when a config is read, before any
    dataset is generated."""
    try:
        _step_candidates(dict(make_model(name).steps), param_grid, None)
    except ValueError as exc:
        raise InputError(f"tune.{exc}") from None


def _step_candidates(steps: dict, param_grid: Mapping[str, Any], random_state) -> dict[str, list]:
    """The candidates of the grid keys that name a whole step of the pipeline (``steps``), built;
    ``ValueError`` naming the key and candidate that cannot be."""
    grid = {}
    for key, values in param_grid.items():
        if key in steps:
            grid[key] = []
            for value in values:
                try:
                    grid[key].append(_step_candidate(value, random_state))
                except ValueError as exc:
                    raise InputError(f"{key} candidate {value!r}: {exc}") from None
    return grid


def _step_candidate(value, random_state):
    if isinstance(value, str):
        return classifier(value, random_state)
    if isinstance(value, Mapping):
        params = dict(value)
        name = params.pop("name", None)
        if not isinstance(name, str):
            raise InputError(f"a classifier table needs a registry 'name', got {dict(value)!r}")
        return classifier(name, random_state, **params)
    return value


def make_tuned_model(
    name: str,
    *,
    features=None,
    selector=None,
    random_state=None,
    param_grid: Mapping[str, Any] | None = None,
    n_splits: int = 3,
    inner: str | tuple[str, ...] = "recording",
    **params,
) -> Pipeline:
    """``make_model(name, features=..., selector=..., random_state=..., **params)`` inside a
    :class:`GroupedGridSearch` over ``param_grid`` (default ``TUNING_GRIDS[name]``; plain names are routed
    like ``make_model``'s keywords), returned as ``Pipeline([("tune", search)])``: the search refits the
    whole pipeline, feature step included, in every inner fold. ``inner`` is the inner scheme,
    ``"recording"`` (grouped k-fold) or a condition to leave out (``"load"``, ...), see
    :class:`GroupedGridSearch`."""
    if param_grid is None:
        if name not in TUNING_GRIDS:
            raise InputError(f"model {name!r} has no default tuning grid; tuned: {sorted(TUNING_GRIDS)}")
        param_grid = TUNING_GRIDS[name]
    model = make_model(name, features=features, selector=selector, random_state=random_state, **params)
    prefix = _REGISTRY[name][1]
    # a whole step: classifiers by registry name, e.g. clf = ["lda", "random_forest"], or a table
    # with its parameters, {name = "random_forest", n_estimators = 50}
    whole_steps = _step_candidates(dict(model.steps), param_grid, random_state)
    grid = {}
    for key, values in param_grid.items():
        if key in whole_steps:
            grid[key] = whole_steps[key]
        else:
            grid[key if "__" in key else f"{prefix}__{key}"] = list(values)
    valid = model.get_params(deep=True)
    unknown = sorted(key for key in grid if key not in valid)
    if unknown:
        raise InputError(f"param_grid: unknown parameter(s) {unknown} for model {name!r}")
    inner = tuple(inner) if isinstance(inner, list | tuple) else inner
    search = GroupedGridSearch(model, grid, n_splits=n_splits, random_state=random_state, inner=inner)
    return Pipeline([("tune", search)])
