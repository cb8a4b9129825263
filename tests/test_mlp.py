"""Torch MLP: seeding, early stopping, standardisation inside, threads, and that it learns a
non-linear boundary no linear model finds."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch
from sklearn.base import clone
from sklearn.datasets import make_circles
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.model_selection import train_test_split

from gearml.learning import TorchMLPClassifier

SMALL = {
    "hidden_layer_sizes": (16,),
    "max_epochs": 60,
    "learning_rate": 1e-2,
    "batch_size": 32,
    "n_threads": 1,
}


@pytest.fixture(scope="module")
def circles():
    X, y = make_circles(n_samples=400, noise=0.08, factor=0.4, random_state=0)
    return train_test_split(X, y, test_size=0.5, stratify=y, random_state=0)


def test_learns_circles_that_lda_cannot(circles):
    X_train, X_test, y_train, y_test = circles
    mlp = TorchMLPClassifier(**SMALL, random_state=0).fit(X_train, y_train)
    assert mlp.score(X_test, y_test) >= 0.95
    assert LinearDiscriminantAnalysis().fit(X_train, y_train).score(X_test, y_test) < 0.7
    proba = mlp.predict_proba(X_test)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    np.testing.assert_allclose(np.exp(mlp.predict_log_proba(X_test)), proba, rtol=1e-10)
    np.testing.assert_array_equal(mlp.classes_[proba.argmax(axis=1)], mlp.predict(X_test))


def test_same_seed_same_network_and_torch_rng_untouched(circles):
    X_train, X_test, y_train, _ = circles
    torch.manual_seed(123)
    expected_next = torch.rand(3)
    torch.manual_seed(123)
    a = TorchMLPClassifier(**SMALL, random_state=7).fit(X_train, y_train)
    assert torch.equal(torch.rand(3), expected_next)  # fitting did not consume the global generator
    b = clone(a).fit(X_train, y_train)
    np.testing.assert_array_equal(a.predict_proba(X_test), b.predict_proba(X_test))
    assert a.loss_curve_ == b.loss_curve_
    c = TorchMLPClassifier(**SMALL, random_state=8).fit(X_train, y_train)
    assert not np.array_equal(a.predict_proba(X_test), c.predict_proba(X_test))


def test_early_stopping_restores_best_epoch():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(300, 5))
    y = (X[:, 0] + rng.normal(scale=1.5, size=300) > 0).astype(int)  # noisy: overfits quickly
    mlp = TorchMLPClassifier(
        hidden_layer_sizes=(64, 64),
        learning_rate=1e-2,
        max_epochs=400,
        patience=8,
        weight_decay=0.0,
        n_threads=1,
        random_state=0,
    ).fit(X, y)
    curve = np.asarray(mlp.validation_loss_curve_)
    assert mlp.n_epochs_ < 400
    assert len(curve) == mlp.n_epochs_
    assert mlp.best_epoch_ == int(np.argmin(curve)) + 1
    assert mlp.n_epochs_ - mlp.best_epoch_ == 8  # stopped after `patience` epochs without improvement
    # the training loss kept falling after the best validation epoch: the restored weights are earlier ones
    assert mlp.loss_curve_[-1] < mlp.loss_curve_[mlp.best_epoch_ - 1]


def test_no_early_stopping_runs_all_epochs(circles):
    X_train, _, y_train, _ = circles
    mlp = TorchMLPClassifier(**{**SMALL, "max_epochs": 5}, early_stopping=False, random_state=0)
    mlp.fit(X_train, y_train)
    assert mlp.n_epochs_ == 5 and mlp.validation_loss_curve_ == []


def test_standardisation_inside_makes_units_irrelevant(circles):
    X_train, X_test, y_train, _ = circles
    scale = np.array([1e6, 1e-3])  # e.g. one feature in Hz, one in m/s² of a tiny signal
    a = TorchMLPClassifier(**SMALL, random_state=0).fit(X_train, y_train)
    b = TorchMLPClassifier(**SMALL, random_state=0).fit(X_train * scale, y_train)
    np.testing.assert_allclose(a.predict_proba(X_test), b.predict_proba(X_test * scale), atol=1e-6)
    np.testing.assert_allclose(b.mean_, X_train.mean(axis=0) * scale)


def test_threads_setting_restored(circles):
    X_train, _, y_train, _ = circles
    before = torch.get_num_threads()
    other = 1 if before != 1 else 2
    seen = []

    class Probe(torch.nn.Module):  # records the thread count torch runs the forward pass with
        def forward(self, x):
            seen.append(torch.get_num_threads())
            return x

    mlp = TorchMLPClassifier(**{**SMALL, "max_epochs": 2, "n_threads": other}, random_state=0)
    mlp.fit(X_train, y_train)
    mlp.module_.append(Probe())
    assert torch.get_num_threads() == before
    mlp.predict(X_train)
    assert seen == [other] and torch.get_num_threads() == before


def test_pickle_and_clone(circles):
    X_train, X_test, y_train, _ = circles
    mlp = TorchMLPClassifier(**{**SMALL, "max_epochs": 5}, random_state=0).fit(X_train, y_train)
    restored = pickle.loads(pickle.dumps(mlp))
    np.testing.assert_array_equal(restored.predict_proba(X_test), mlp.predict_proba(X_test))
    assert not hasattr(clone(mlp), "module_")  # a clone is unfitted
    assert next(mlp.module_.parameters()).device.type == "cpu"


def _values(obj):
    yield obj
    if isinstance(obj, dict):
        for value in obj.values():
            yield from _values(value)
    elif isinstance(obj, list | tuple):
        for value in obj:
            yield from _values(value)


def test_state_holds_numpy_weights_and_no_torch_object(circles):
    X_train, X_test, y_train, _ = circles
    mlp = TorchMLPClassifier(**{**SMALL, "max_epochs": 5, "dropout": 0.1}, random_state=0)
    mlp.fit(X_train, y_train)
    state = mlp.__getstate__()
    assert hasattr(mlp, "module_") and "module_" not in state  # the fitted estimator keeps its network
    assert not any(isinstance(v, torch.Tensor | torch.nn.Module) for v in _values(state))
    weights = state["module_weights_"]
    assert set(weights) == set(mlp.module_.state_dict())
    assert all(isinstance(w, np.ndarray) and w.dtype == np.float64 for w in weights.values())
    restored = TorchMLPClassifier.__new__(TorchMLPClassifier)
    restored.__setstate__(state)  # what pickle and skops do: rebuild the network from the arrays
    assert not restored.module_.training and "module_weights_" not in vars(restored)
    np.testing.assert_array_equal(restored.predict_proba(X_test), mlp.predict_proba(X_test))
    wrong = dict(state, module_weights_={k: v[..., :1] for k, v in weights.items()})
    with pytest.raises(ValueError, match="do not fit the network of its parameters"):
        TorchMLPClassifier.__new__(TorchMLPClassifier).__setstate__(wrong)


@pytest.mark.parametrize(
    ("params", "name"),
    [
        ({"hidden_layer_sizes": (0,)}, "hidden_layer_sizes"),
        ({"activation": "sigmoid"}, "activation"),
        ({"learning_rate": 0.0}, "learning_rate"),
        ({"max_epochs": 0}, "max_epochs"),
        ({"validation_fraction": 1.0}, "validation_fraction"),
        ({"dropout": 1.0}, "dropout"),
        ({"n_threads": 0}, "n_threads"),
    ],
)
def test_bad_parameters_raise_naming_them(circles, params, name):
    X_train, _, y_train, _ = circles
    with pytest.raises(ValueError, match=name):
        TorchMLPClassifier(**params).fit(X_train, y_train)


@pytest.mark.parametrize(("sizes", "dropout"), [((16,), 0.0), ((8, 4, 3), 0.2), ((5, 7), 0.0)])
def test_weight_shapes_are_those_of_the_built_network(sizes, dropout):
    mlp = TorchMLPClassifier(hidden_layer_sizes=sizes, dropout=dropout)
    built = {name: tuple(v.shape) for name, v in mlp._build(6, 3, sizes).state_dict().items()}
    assert mlp._weight_shapes(6, 3, sizes) == built


def test_stated_sizes_are_checked_before_the_network_is_built(circles, monkeypatch):
    # a file stating hidden_layer_sizes (20000, 20000) with small weights once cost 17 s and 5 GB to build
    # the network before its shapes were compared; now the shapes are compared first
    X_train, _, y_train, _ = circles
    mlp = TorchMLPClassifier(**{**SMALL, "max_epochs": 2}, random_state=0).fit(X_train, y_train)
    state = dict(mlp.__getstate__(), hidden_layer_sizes=(20000, 20000))

    def build(*args):
        raise AssertionError("the network was built before the weights were checked")

    monkeypatch.setattr(TorchMLPClassifier, "_build", build)
    with pytest.raises(
        ValueError,
        match=r"do not fit the network of its parameters \(hidden_layer_sizes=\(20000, 20000\), 2 features, "
        r"2 classes\): '0\.weight' is \(16, 2\), the network needs \(20000, 2\)$",
    ):
        TorchMLPClassifier.__new__(TorchMLPClassifier).__setstate__(state)
    weights = state["module_weights_"]
    missing = dict(state, hidden_layer_sizes=(16,), module_weights_={"0.weight": weights["0.weight"]})
    with pytest.raises(ValueError, match=r"'0\.bias' is missing \(the network needs \(16,\)\)$"):
        TorchMLPClassifier.__new__(TorchMLPClassifier).__setstate__(missing)
    extra = dict(state, hidden_layer_sizes=(16,), module_weights_={**weights, "9.weight": np.zeros((2, 2))})
    with pytest.raises(ValueError, match=r"'9\.weight' is not a weight of that network$"):
        TorchMLPClassifier.__new__(TorchMLPClassifier).__setstate__(extra)
