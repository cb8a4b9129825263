"""SoftVoteClassifier (gearml.learning.ensemble): the mean of its members' probabilities, each member's
columns placed by its own ``classes_``, and the routed ``conditions`` / ``reference`` reaching them."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from sklearn.base import BaseEstimator, ClassifierMixin

from gearml.learning.ensemble import SoftVoteClassifier


class ConstantProba(ClassifierMixin, BaseEstimator):
    """A member answering the same probabilities for every record; ``classes`` (None: the classes of
    ``y``) is the order of its columns, so a member may order or restrict them differently."""

    def __init__(self, proba=(0.5, 0.5), classes=None):
        self.proba = proba
        self.classes = classes

    def fit(self, X, y):
        self.classes_ = np.unique(y) if self.classes is None else np.asarray(self.classes)
        return self

    def predict_proba(self, X):
        return np.tile(np.asarray(self.proba, dtype=float), (len(X), 1))

    def predict(self, X):
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]


class Recording(ConstantProba):
    """A member consuming ``conditions`` and ``reference`` (metadata routing) and keeping what it got."""

    __metadata_request__fit = {"conditions": True, "reference": True}
    __metadata_request__predict_proba = {"conditions": True, "reference": True}

    def fit(self, X, y, conditions=None, reference=None):
        self.fit_conditions_, self.fit_reference_ = conditions, reference
        return super().fit(X, y)

    def predict_proba(self, X, conditions=None, reference=None):
        self.proba_calls_ = [*getattr(self, "proba_calls_", []), (conditions, reference)]
        return super().predict_proba(X)


X = np.arange(12.0).reshape(6, 2)
Y = np.array([0, 1, 0, 1, 0, 1])


def test_probabilities_are_the_mean_of_the_members():
    ens = SoftVoteClassifier([("a", ConstantProba((0.2, 0.8))), ("b", ConstantProba((0.6, 0.4)))]).fit(X, Y)
    np.testing.assert_allclose(ens.predict_proba(X[:3]), [[0.4, 0.6]] * 3, rtol=1e-15)
    np.testing.assert_array_equal(ens.predict(X[:3]), [1, 1, 1])
    # the order of the members does not matter, a third member moves the mean
    swapped = SoftVoteClassifier([("b", ConstantProba((0.6, 0.4))), ("a", ConstantProba((0.2, 0.8)))])
    np.testing.assert_allclose(swapped.fit(X, Y).predict_proba(X[:1]), [[0.4, 0.6]], rtol=1e-15)
    three = SoftVoteClassifier(
        [("a", ConstantProba((0.2, 0.8))), ("b", ConstantProba((0.6, 0.4))), ("c", ConstantProba((1.0, 0.0)))]
    ).fit(X, Y)
    np.testing.assert_allclose(three.predict_proba(X[:1]), [[0.6, 0.4]], rtol=1e-15)
    np.testing.assert_array_equal(three.predict(X[:1]), [0])


def test_members_columns_follow_their_own_classes():
    y = np.array(["crack", "healthy", "spall", "crack", "healthy", "spall"])
    members = [
        # columns in the ensemble's (sorted) order
        ("sorted", ConstantProba((0.1, 0.2, 0.7))),
        # the same classes, columns reversed: 0.7 is "crack"
        ("reversed", ConstantProba((0.2, 0.1, 0.7), classes=["spall", "healthy", "crack"])),
        # a member that knows only two of the three classes: nothing for "healthy"
        ("subset", ConstantProba((0.4, 0.6), classes=["crack", "spall"])),
    ]
    ens = SoftVoteClassifier(members).fit(X, y)
    np.testing.assert_array_equal(ens.classes_, ["crack", "healthy", "spall"])
    expected = np.array([0.1 + 0.7 + 0.4, 0.2 + 0.1 + 0.0, 0.7 + 0.2 + 0.6]) / 3
    proba = ens.predict_proba(X[:2])
    np.testing.assert_allclose(proba, [expected, expected], rtol=1e-15)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, rtol=1e-15)
    np.testing.assert_array_equal(ens.predict(X[:2]), ["spall", "spall"])


def test_conditions_and_reference_reach_the_members():
    conditions = pd.DataFrame({"speed_rpm": [700.0] * 6, "load_nm": [0.0, 0.0, 500.0, 500.0, 0.0, 0.0]})
    reference = object()  # passed on whole, never sliced
    ens = SoftVoteClassifier([("plain", ConstantProba((0.9, 0.1))), ("routed", Recording((0.3, 0.7)))]).fit(
        X, Y, conditions=conditions, reference=reference
    )
    plain, routed = ens.estimators_
    assert routed.fit_conditions_ is conditions and routed.fit_reference_ is reference
    assert not hasattr(plain, "fit_conditions_")  # a member that does not ask gets nothing (and no error)
    test_conditions = conditions.iloc[:2]
    proba = ens.predict_proba(X[:2], conditions=test_conditions, reference=reference)
    np.testing.assert_allclose(proba, [[0.6, 0.4]] * 2, rtol=1e-15)
    assert len(routed.proba_calls_) == 1
    got_conditions, got_reference = routed.proba_calls_[0]
    assert got_conditions is test_conditions and got_reference is reference
    # predict goes through predict_proba with the same metadata
    np.testing.assert_array_equal(ens.predict(X[:2], conditions=test_conditions, reference=reference), [0, 0])
    assert routed.proba_calls_[1][0] is test_conditions and routed.proba_calls_[1][1] is reference
    # fitting clones: the given member objects stay unfitted
    assert not hasattr(ens.estimators[1][1], "fit_conditions_")


def test_bad_ensembles_are_refused():
    with pytest.raises(ValueError, match="non-empty list"):
        SoftVoteClassifier([]).fit(X, Y)
    with pytest.raises(ValueError, match="unique"):
        SoftVoteClassifier([("a", ConstantProba()), ("a", ConstantProba())]).fit(X, Y)
    with pytest.raises(ValueError, match="at least 2 classes"):
        SoftVoteClassifier([("a", ConstantProba())]).fit(X, np.zeros(6))
