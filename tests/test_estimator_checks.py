"""scikit-learn's estimator contract (``parametrize_with_checks``) for every gearml estimator, and the
model registry ``make_model`` that training builds every model from.

The MLP runs the checks small (16 hidden units, 20 epochs, one torch thread): enough for the checks'
accuracy bars; ``GroupedGridSearch`` runs them over 1-/3-nearest neighbours with 2 inner folds.
No check is skipped or marked as expected to fail.
"""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.datasets import make_classification
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.model_selection import StratifiedKFold, cross_val_score
from sklearn.neighbors import KNeighborsClassifier
from sklearn.pipeline import Pipeline
from sklearn.utils.estimator_checks import parametrize_with_checks

from gearml.features.conditioned import ConditionAwareFeatures
from gearml.features.families.paper import PaperIndicators
from gearml.learning import (
    MODEL_NAMES,
    GroupedGridSearch,
    KernelFisherDiscriminant,
    RankingSelector,
    TorchMLPClassifier,
    describe_models,
    make_model,
)
from gearml.learning.ensemble import SoftVoteClassifier

ESTIMATORS = [
    KernelFisherDiscriminant(),
    KernelFisherDiscriminant(kernel="linear"),
    KernelFisherDiscriminant(kernel="poly", degree=2),
    KernelFisherDiscriminant(nystroem=20, random_state=0),
    TorchMLPClassifier(hidden_layer_sizes=(16,), max_epochs=20, n_threads=1, random_state=0),
    RankingSelector(method="fisher", k=2),
    RankingSelector(method="mutual_info", k=2),
    RankingSelector(method="change_percentage", k=2),
    RankingSelector(method="wrapper", k=2),
    # the meta-estimator with a tiny estimator and grid; the checks pass no conditions, so every row is its
    # own group (inner="recording"); inner="load" needs routed conditions (tests/test_experiment.py)
    GroupedGridSearch(KNeighborsClassifier(), {"n_neighbors": [1, 3]}, n_splits=2, random_state=0),
    ConditionAwareFeatures(),
    PaperIndicators(),  # the feature families that take any records (tests/test_families.py: the others)
    SoftVoteClassifier([("lda", LinearDiscriminantAnalysis()), ("knn", KNeighborsClassifier(3))]),
]


@parametrize_with_checks(ESTIMATORS)
def test_sklearn_contract(estimator, check):
    check(estimator)


@pytest.fixture(scope="module")
def four_class_table():
    return make_classification(
        n_samples=240,
        n_features=12,
        n_informative=5,
        n_redundant=2,
        n_classes=4,
        n_clusters_per_class=1,
        class_sep=1.5,
        random_state=0,
    )


def test_unknown_model_names_are_refused():
    assert set(describe_models()) == set(MODEL_NAMES)  # every model is described
    with pytest.raises(ValueError, match="model name"):
        make_model("xgboost")


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_every_model_learns_and_gives_probabilities(name, four_class_table):
    X, y = four_class_table
    small_mlp = {"hidden_layer_sizes": (32,), "max_epochs": 60} if name == "mlp" else {}
    model = make_model(name, random_state=0, **small_mlp)
    assert isinstance(model, Pipeline)
    cv = StratifiedKFold(3, shuffle=True, random_state=0)
    accuracy = cross_val_score(model, X, y, cv=cv).mean()
    assert accuracy > 0.6  # chance is 0.25
    proba = model.fit(X, y).predict_proba(X[:20])
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    np.testing.assert_array_equal(model.classes_[proba.argmax(axis=1)], model.predict(X[:20]))


def test_make_model_routes_parameters_and_selector():
    model = make_model("svm", C=3.0, scale__with_mean=False)
    assert model.get_params()["clf__estimator__C"] == 3.0
    assert model.get_params()["scale__with_mean"] is False
    assert make_model("kpca_lda", n_components=7).get_params()["kpca__n_components"] == 7
    kfda = make_model("kfda", reg=0.1, random_state=5, selector=RankingSelector("fisher", k=3))
    assert [name for name, _ in kfda.steps] == ["select", "scale", "clf"]
    assert kfda.get_params()["clf__reg"] == 0.1 and kfda.get_params()["clf__random_state"] == 5
    with pytest.raises(ValueError, match="unknown parameter"):
        make_model("kfda", alpha=1.0)
