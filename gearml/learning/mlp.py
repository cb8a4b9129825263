"""A small torch multi-layer perceptron with the scikit-learn classifier interface.

CPU by default, float64 throughout (feature tables are small; float64 keeps predictions independent
of batch composition, which scikit-learn's invariance checks require). Inputs are standardised
inside (``standardize=True``: mean and standard deviation of the training data), so the model needs
no StandardScaler in front of it.

Persistence holds no torch object: ``__getstate__`` replaces the fitted ``module_`` by its weights as
plain float64 numpy arrays (``module_weights_``: parameter name -> array) and ``__setstate__``
rebuilds the network from the estimator's parameters and loads them, so pickle, ``copy.deepcopy`` and
skops (``gearml.tracking.export``, ``gearml.tracking.loading``) never serialise a ``torch.nn.Module``.
"""

from __future__ import annotations

import contextlib
import numbers

import numpy as np
import torch
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.model_selection import train_test_split
from sklearn.utils import check_random_state
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data
from torch import nn

from gearml.errors import InputError, quoted

_ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "gelu": nn.GELU}
_WEIGHTS_KEY = "module_weights_"  # the persisted form of module_ (see __getstate__)


@contextlib.contextmanager
def _torch_threads(n_threads):
    """Use ``n_threads`` torch threads inside the block (None: leave torch's setting alone)."""
    if n_threads is None:
        yield
        return
    previous = torch.get_num_threads()
    torch.set_num_threads(int(n_threads))
    try:
        yield
    finally:
        torch.set_num_threads(previous)


class TorchMLPClassifier(ClassifierMixin, BaseEstimator):
    """Fully connected network, softmax output, cross-entropy loss, Adam, early stopping.

    Parameters
    ----------
    hidden_layer_sizes : tuple of int > 0
        Widths of the hidden layers.
    activation : {"relu", "tanh", "gelu"}
    dropout : float in [0, 1)
        Dropout after every hidden activation.
    learning_rate : float > 0
        Adam learning rate.
    weight_decay : float >= 0
        L2 penalty (Adam's weight_decay).
    batch_size : int > 0
        Mini-batch size (clipped to the number of training samples).
    max_epochs : int > 0
        Upper bound on passes over the training data.
    early_stopping : bool
        Hold out ``validation_fraction`` of the data (stratified), stop when the validation loss has
        not improved for ``patience`` epochs and restore the best weights. When the set is too small
        for a stratified split (a class with fewer than 2 samples) the network trains on all data for
        ``max_epochs`` epochs.
    validation_fraction : float in (0, 1)
    patience : int > 0
    standardize : bool
        Standardise the inputs with the training mean and standard deviation.
    random_state : int, RandomState or None
        Seeds weight initialisation, dropout, shuffling and the validation split: two fits with the
        same int give identical networks. Torch's global generator is left untouched.
    device : str
        Torch device, "cpu" by default.
    n_threads : int or None
        Torch intra-op threads during fit/predict (restored afterwards); None leaves
        ``torch.get_num_threads()`` as the caller set it.
    verbose : bool
        Print the loss per epoch.

    Attributes
    ----------
    classes_, n_features_in_, feature_names_in_
    module_ : the fitted ``torch.nn.Sequential`` (float64, on ``device``); persisted as its weights
        (numpy arrays) and rebuilt on load, see the module docstring.
    mean_, scale_ : (n_features,) standardisation constants (0 and 1 when ``standardize=False``).
    n_epochs_ : epochs run; best_epoch_ : epoch of the restored weights (1-based).
    loss_curve_ : training loss per epoch; validation_loss_curve_ : validation loss per epoch
        (empty without early stopping).
    """

    def __init__(
        self,
        hidden_layer_sizes=(64, 32),
        activation="relu",
        dropout=0.0,
        learning_rate=1e-3,
        weight_decay=1e-4,
        batch_size=64,
        max_epochs=200,
        early_stopping=True,
        validation_fraction=0.15,
        patience=15,
        standardize=True,
        random_state=None,
        device="cpu",
        n_threads=None,
        verbose=False,
    ):
        self.hidden_layer_sizes = hidden_layer_sizes
        self.activation = activation
        self.dropout = dropout
        self.learning_rate = learning_rate
        self.weight_decay = weight_decay
        self.batch_size = batch_size
        self.max_epochs = max_epochs
        self.early_stopping = early_stopping
        self.validation_fraction = validation_fraction
        self.patience = patience
        self.standardize = standardize
        self.random_state = random_state
        self.device = device
        self.n_threads = n_threads
        self.verbose = verbose

    def _check_params(self):
        sizes = self.hidden_layer_sizes
        if isinstance(sizes, numbers.Integral):
            sizes = (sizes,)
        sizes = tuple(sizes)
        if not all(isinstance(s, numbers.Integral) and s > 0 for s in sizes):
            raise InputError(f"hidden_layer_sizes must be positive integers, got {self.hidden_layer_sizes!r}")
        if self.activation not in _ACTIVATIONS:
            raise InputError(f"activation must be one of {tuple(_ACTIVATIONS)}, got {self.activation!r}")
        if not (isinstance(self.dropout, numbers.Real) and 0 <= self.dropout < 1):
            raise InputError(f"dropout must be in [0, 1), got {self.dropout!r}")
        for name in ("learning_rate",):
            value = getattr(self, name)
            if not (isinstance(value, numbers.Real) and value > 0):
                raise InputError(f"{name} must be a float > 0, got {value!r}")
        if not (isinstance(self.weight_decay, numbers.Real) and self.weight_decay >= 0):
            raise InputError(f"weight_decay must be a float >= 0, got {self.weight_decay!r}")
        for name in ("batch_size", "max_epochs", "patience"):
            value = getattr(self, name)
            if not (isinstance(value, numbers.Integral) and value > 0):
                raise InputError(f"{name} must be an integer > 0, got {value!r}")
        if not (isinstance(self.validation_fraction, numbers.Real) and 0 < self.validation_fraction < 1):
            raise InputError(f"validation_fraction must be in (0, 1), got {self.validation_fraction!r}")
        threads = self.n_threads
        if threads is not None and not (isinstance(threads, numbers.Integral) and threads > 0):
            raise InputError(f"n_threads must be None or an integer > 0, got {self.n_threads!r}")
        return sizes

    def _weight_shapes(self, n_features, n_classes, sizes) -> dict[str, tuple[int, ...]]:
        """The ``state_dict`` shapes of :meth:`_build`'s network, without building it."""
        shapes, index, width = {}, 0, n_features
        per_layer = 3 if self.dropout > 0 else 2  # Linear, activation[, Dropout]
        for size in (*sizes, n_classes):
            shapes[f"{index}.weight"], shapes[f"{index}.bias"] = (int(size), width), (int(size),)
            index, width = index + per_layer, int(size)
        return shapes

    def _build(self, n_features, n_classes, sizes):
        layers, width = [], n_features
        for size in sizes:
            layers += [nn.Linear(width, size), _ACTIVATIONS[self.activation]()]
            if self.dropout > 0:
                layers.append(nn.Dropout(self.dropout))
            width = size
        layers.append(nn.Linear(width, n_classes))
        return nn.Sequential(*layers).to(dtype=torch.float64, device=self.device)

    def __getstate__(self):
        """State without torch objects: ``module_`` becomes ``module_weights_`` (name -> float64 array)."""
        state = dict(super().__getstate__())  # a copy: object.__getstate__ returns __dict__ itself
        module = state.pop("module_", None)
        if module is not None:
            state[_WEIGHTS_KEY] = {
                name: value.detach().cpu().numpy().astype(np.float64, copy=True)
                for name, value in module.state_dict().items()
            }
        return state

    def __setstate__(self, state):
        """Restore the state of :meth:`__getstate__`, rebuilding ``module_`` from the stored weights."""
        state = dict(state)
        weights = state.pop(_WEIGHTS_KEY, None)
        super().__setstate__(state)
        if weights is not None:
            self.module_ = self._module_from_weights(weights)

    def _module_from_weights(self, weights):
        """The network of this estimator's parameters (and fitted ``n_features_in_``, ``classes_``) with
        ``weights``; ``ValueError`` when they do not fit that architecture."""
        if not isinstance(weights, dict) or not all(isinstance(v, np.ndarray) for v in weights.values()):
            raise InputError("TorchMLPClassifier state: module weights must be a dict of numpy arrays")
        sizes = self._check_params()
        n_features, n_classes = int(self.n_features_in_), len(self.classes_)
        # shapes first, from the parameters alone: the network is built only for weights that fit it
        expected = self._weight_shapes(n_features, n_classes, sizes)
        given = {str(name): tuple(np.shape(v)) for name, v in weights.items()}
        if given != expected:
            wrong = [n for n in expected if given.get(n) != expected[n]] + [
                n for n in given if n not in expected
            ]
            name = wrong[0]
            if name not in given:
                detail = f"{quoted(name)} is missing (the network needs {expected[name]})"
            elif name not in expected:
                detail = f"{quoted(name)} is not a weight of that network"
            else:
                detail = f"{quoted(name)} is {quoted(given[name])}, the network needs {expected[name]}"
            raise InputError(
                "TorchMLPClassifier state: weights do not fit the network of its parameters "
                f"(hidden_layer_sizes={quoted(sizes)}, {n_features} features, {n_classes} classes): {detail}"
            )
        module = self._build(n_features, n_classes, sizes)
        tensors = {name: torch.as_tensor(np.array(v, dtype=np.float64)) for name, v in weights.items()}
        module.load_state_dict(tensors, strict=True)
        return module.eval()

    def _tensor(self, X):
        return torch.as_tensor((X - self.mean_) / self.scale_, dtype=torch.float64, device=self.device)

    def fit(self, X, y):
        """Train the network; returns self."""
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        sizes = self._check_params()
        self.classes_, y_index = np.unique(y, return_inverse=True)
        n_classes = len(self.classes_)
        if n_classes < 2:
            raise InputError(f"TorchMLPClassifier needs at least 2 classes in y, got {n_classes} class")
        seed = int(check_random_state(self.random_state).randint(np.iinfo(np.int32).max))
        if self.standardize:
            self.mean_ = X.mean(axis=0)
            scale = X.std(axis=0)
            self.scale_ = np.where(scale > 0, scale, 1.0)
        else:
            self.mean_, self.scale_ = np.zeros(X.shape[1]), np.ones(X.shape[1])

        train_idx, val_idx = np.arange(len(y)), np.array([], dtype=int)
        if self.early_stopping:
            try:
                train_idx, val_idx = train_test_split(
                    train_idx, test_size=self.validation_fraction, stratify=y_index, random_state=seed
                )
            except ValueError:  # too few samples of some class for a stratified split
                train_idx, val_idx = np.arange(len(y)), np.array([], dtype=int)

        with _torch_threads(self.n_threads), torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            generator = torch.Generator().manual_seed(seed)
            self.module_ = self._build(X.shape[1], n_classes, sizes)
            self._train(X, y_index, train_idx, val_idx, generator)
        return self

    def _train(self, X, y_index, train_idx, val_idx, generator):
        inputs = self._tensor(X)
        targets = torch.as_tensor(y_index, dtype=torch.long, device=self.device)
        x_train, y_train = inputs[train_idx], targets[train_idx]
        x_val, y_val = inputs[val_idx], targets[val_idx]
        optimiser = torch.optim.Adam(
            self.module_.parameters(), lr=self.learning_rate, weight_decay=self.weight_decay
        )
        loss_fn = nn.CrossEntropyLoss()
        batch = min(self.batch_size, len(train_idx))
        self.loss_curve_, self.validation_loss_curve_ = [], []
        best_loss, best_state, best_epoch, stale = np.inf, None, 0, 0
        for epoch in range(1, self.max_epochs + 1):
            self.module_.train()
            order = torch.randperm(len(train_idx), generator=generator)
            total = 0.0
            for start in range(0, len(order), batch):
                idx = order[start : start + batch]
                optimiser.zero_grad()
                loss = loss_fn(self.module_(x_train[idx]), y_train[idx])
                loss.backward()
                optimiser.step()
                total += loss.item() * len(idx)
            self.loss_curve_.append(total / len(order))
            if len(val_idx):
                self.module_.eval()
                with torch.no_grad():
                    val_loss = loss_fn(self.module_(x_val), y_val).item()
                self.validation_loss_curve_.append(val_loss)
                if val_loss < best_loss - 1e-6:
                    best_loss, best_epoch, stale = val_loss, epoch, 0
                    best_state = {k: v.detach().clone() for k, v in self.module_.state_dict().items()}
                else:
                    stale += 1
            if self.verbose:
                tail = f", validation {self.validation_loss_curve_[-1]:.4f}" if len(val_idx) else ""
                print(f"epoch {epoch}: loss {self.loss_curve_[-1]:.4f}{tail}")
            if len(val_idx) and stale >= self.patience:
                break
        self.n_epochs_ = epoch
        if best_state is not None:
            self.module_.load_state_dict(best_state)
            self.best_epoch_ = best_epoch
        else:
            self.best_epoch_ = epoch
        self.module_.eval()

    def _logits(self, X):
        check_is_fitted(self)
        X = validate_data(self, X, dtype=np.float64, reset=False)
        with _torch_threads(self.n_threads), torch.no_grad():
            return self.module_(self._tensor(X))

    def predict_proba(self, X):
        """Softmax class probabilities, (n_samples, n_classes); rows sum to 1."""
        return torch.softmax(self._logits(X), dim=1).cpu().numpy()

    def predict_log_proba(self, X):
        """Log of ``predict_proba``."""
        return torch.log_softmax(self._logits(X), dim=1).cpu().numpy()

    def predict(self, X):
        """Class of the largest probability."""
        logits = self._logits(X)
        return self.classes_[logits.argmax(dim=1).cpu().numpy()]
