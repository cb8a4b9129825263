"""A soft-vote ensemble whose members take raw records and the routed conditions and references.

:class:`SoftVoteClassifier` fits every member on the same records and predicts the class of the highest
mean probability. gearml uses it to average assessment pipelines that differ only in where their band
edges lie (in shaft orders or in Hz, and half a band apart): no single placement of 1/3-octave edges is
privileged, and the average is less sensitive to where a line or resonance falls against an edge.
The members' ``conditions`` / ``reference`` reach them by scikit-learn metadata routing.
"""

from __future__ import annotations

import numpy as np
from sklearn import config_context
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import _num_samples, check_is_fitted, check_X_y

from gearml.errors import InputError

from .models import routed_kwargs


class SoftVoteClassifier(ClassifierMixin, BaseEstimator):
    """Mean of the members' ``predict_proba``; ``predict`` = the class of the highest mean.

    Parameters
    ----------
    estimators : list of (name, classifier) pairs, every classifier with ``predict_proba``.

    Attributes
    ----------
    estimators_ : the fitted members, in order; classes_ ; n_features_in_.
    """

    __metadata_request__fit = {"conditions": True, "reference": True}
    __metadata_request__predict = {"conditions": True, "reference": True}
    __metadata_request__predict_proba = {"conditions": True, "reference": True}

    def __init__(self, estimators):
        self.estimators = estimators

    def _members(self):
        members = list(self.estimators or [])
        if not members or not all(isinstance(m, tuple) and len(m) == 2 for m in members):
            raise InputError(
                f"estimators must be a non-empty list of (name, estimator) pairs, got {self.estimators!r}"
            )
        names = [name for name, _ in members]
        if len(set(names)) != len(names):
            raise InputError(f"estimator names must be unique, got {names}")
        return members

    def fit(self, X, y, conditions=None, reference=None):
        members = self._members()
        X, y = check_X_y(X, y, accept_sparse=False, dtype=None, ensure_all_finite=False)
        check_classification_targets(y)
        self.classes_ = np.unique(y)
        if len(self.classes_) < 2:
            raise InputError(f"SoftVoteClassifier needs at least 2 classes, got 1 class ({self.classes_})")
        with config_context(enable_metadata_routing=True):
            self.estimators_ = []
            for _, estimator in members:
                model = clone(estimator)
                model.fit(X, y, **routed_kwargs(conditions, reference, estimator=model))
                self.estimators_.append(model)
        self.n_features_in_ = int(np.shape(X)[1])
        return self

    def predict_proba(self, X, conditions=None, reference=None):
        check_is_fitted(self, "estimators_")
        total = np.zeros((_num_samples(X), len(self.classes_)))
        with config_context(enable_metadata_routing=True):
            for model in self.estimators_:
                kwargs = routed_kwargs(conditions, reference, estimator=model, method="predict_proba")
                proba = np.asarray(model.predict_proba(X, **kwargs))
                columns = np.searchsorted(self.classes_, np.asarray(model.classes_))
                total[:, columns] += proba
        return total / len(self.estimators_)

    def predict(self, X, conditions=None, reference=None):
        check_is_fitted(self, "estimators_")
        return self.classes_[
            np.argmax(self.predict_proba(X, conditions=conditions, reference=reference), axis=1)
        ]
