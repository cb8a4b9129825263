"""Kernel Fisher discriminant analysis (Mika et al. 1999; multi-class as Baudat & Anouar 2000).

The discriminant directions are expansions over a basis of kernel columns, ``w_k = sum_j alpha_jk phi_j``,
with ``phi_j`` the kernel columns of all training points (exact) or the features of a Nyström map
over ``nystroem`` landmark points (approximate, for large sets). With ``Phi`` (n_samples, n_basis) the
basis evaluated at the training points, class means ``mu_c`` and overall mean ``mu``:

    M = sum_c n_c (mu_c - mu)(mu_c - mu)^T                      between-class scatter
    N = sum_c sum_{i in c} (Phi_i - mu_c)(Phi_i - mu_c)^T        within-class scatter

and the directions maximise ``a^T M a / a^T (N + r I) a`` with the ridge ``r = reg * trace(N) / n_basis``
(relative, so ``reg`` does not depend on the kernel's scale): the generalised symmetric eigenproblem
``M a = lambda (N + r I) a`` solved by ``scipy.linalg.eigh``; at most C - 1 eigenvalues are non-zero.
"""

from __future__ import annotations

import numbers

import numpy as np
import scipy.linalg
import scipy.special
from sklearn.base import BaseEstimator, ClassifierMixin, ClassNamePrefixFeaturesOutMixin, TransformerMixin
from sklearn.kernel_approximation import Nystroem
from sklearn.metrics.pairwise import pairwise_kernels
from sklearn.utils.extmath import softmax
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from gearml.errors import InputError

_KERNELS = ("linear", "rbf", "poly")


def class_scatter_matrices(features: np.ndarray, y_index: np.ndarray, n_classes: int):
    """Between- (M) and within-class (N) scatter of the rows of ``features`` (n_samples, n_basis).

    ``y_index`` holds class indices 0..n_classes-1. Returns ``(M, N, class_means)``; M and N are
    (n_basis, n_basis) sums (not averages) over samples, class_means is (n_classes, n_basis).
    """
    counts = np.bincount(y_index, minlength=n_classes).astype(float)
    class_means = np.zeros((n_classes, features.shape[1]))
    np.add.at(class_means, y_index, features)
    class_means /= counts[:, None]
    overall_mean = counts @ class_means / counts.sum()
    between_dev = (class_means - overall_mean) * np.sqrt(counts)[:, None]
    between = between_dev.T @ between_dev
    within_dev = features - class_means[y_index]
    within = within_dev.T @ within_dev
    return between, within, class_means


class KernelFisherDiscriminant(
    ClassNamePrefixFeaturesOutMixin, ClassifierMixin, TransformerMixin, BaseEstimator
):
    """Multi-class, regularised kernel Fisher discriminant: classifier and transformer.

    Parameters
    ----------
    kernel : {"rbf", "linear", "poly"}
        Kernel ``k(x, z)``: rbf ``exp(-gamma |x - z|^2)``, linear ``x.z``,
        poly ``(gamma x.z + coef0)^degree``.
    gamma : "scale" or float > 0
        Kernel coefficient of rbf and poly; "scale" is ``1 / (n_features * X.var())`` as in SVC
        (1.0 when X is constant).
    degree : int >= 1
        Degree of the polynomial kernel.
    coef0 : float
        Independent term of the polynomial kernel.
    reg : float > 0
        Relative ridge on the within-class scatter: ``N + reg * trace(N)/n_basis * I``. Larger values
        smooth the discriminant (fewer training points fitted exactly); it is what keeps an exact RBF
        KFDA from overfitting.
    n_components : int or None
        Number of discriminant components kept, 1..C-1 (None: C-1).
    nystroem : int or None
        None: exact kernel (an (n, n) eigenproblem, fine up to a few thousand records). An int m: a
        Nyström map over m landmarks drawn with ``random_state`` (an (m, m) eigenproblem); if m is not
        smaller than the number of training samples the exact kernel is used.
    priors : array-like of shape (n_classes,) or None
        Class priors of the Gaussian class models; None: training class frequencies.
    random_state : int, RandomState or None
        Seeds the Nyström landmarks (unused otherwise).

    Classification rule: in the discriminant space (``transform``; directions scaled so that
    ``a^T (N + r I) a = n - C``, i.e. the regularised pooled within-class variance is 1 per
    component) every class is a Gaussian with unit covariance around its training mean. So
    ``decision_function`` is ``log prior_c - |z - m_c|^2 / 2`` (binary: class 1 minus class 0),
    ``predict_proba`` its softmax (rows sum to 1) and ``predict`` the nearest class mean, shifted by
    the log priors (plain nearest mean for equal priors).

    Attributes
    ----------
    classes_ : (n_classes,) class labels.
    n_features_in_, feature_names_in_ : input size and names.
    dual_coef_ : (n_basis, n_components) coefficients ``a`` of the directions over the basis.
    eigenvalues_ : (n_components,) Fisher ratios ``a^T M a / a^T (N + r I) a``, descending.
    means_ : (n_classes, n_components) class means in the discriminant space.
    priors_ : (n_classes,) class priors.
    X_fit_ : training data (exact kernel only), the basis of the kernel columns.
    nystroem_ : fitted ``sklearn.kernel_approximation.Nystroem`` (approximate mode only), else None.
    ridge_ : absolute ridge ``r`` added to N.
    gamma_ : kernel coefficient used.
    """

    def __init__(
        self,
        kernel="rbf",
        gamma="scale",
        degree=3,
        coef0=1.0,
        reg=1e-3,
        n_components=None,
        nystroem=None,
        priors=None,
        random_state=None,
    ):
        self.kernel = kernel
        self.gamma = gamma
        self.degree = degree
        self.coef0 = coef0
        self.reg = reg
        self.n_components = n_components
        self.nystroem = nystroem
        self.priors = priors
        self.random_state = random_state

    # -- parameter checks -------------------------------------------------------------------
    def _check_params(self, X):
        if self.kernel not in _KERNELS:
            raise InputError(f"kernel must be one of {_KERNELS}, got {self.kernel!r}")
        if isinstance(self.gamma, str):
            if self.gamma != "scale":
                raise InputError(f"gamma must be 'scale' or a float > 0, got {self.gamma!r}")
            variance = X.var()
            gamma = 1.0 / (X.shape[1] * variance) if variance > 0 else 1.0
        elif isinstance(self.gamma, numbers.Real) and self.gamma > 0:
            gamma = float(self.gamma)
        else:
            raise InputError(f"gamma must be 'scale' or a float > 0, got {self.gamma!r}")
        if not (isinstance(self.degree, numbers.Integral) and self.degree >= 1):
            raise InputError(f"degree must be an integer >= 1, got {self.degree!r}")
        if not isinstance(self.coef0, numbers.Real):
            raise InputError(f"coef0 must be a real number, got {self.coef0!r}")
        if not (isinstance(self.reg, numbers.Real) and self.reg > 0):
            raise InputError(f"reg must be a float > 0, got {self.reg!r}")
        if self.nystroem is not None and not (
            isinstance(self.nystroem, numbers.Integral) and self.nystroem >= 1
        ):
            raise InputError(f"nystroem must be None or an integer >= 1, got {self.nystroem!r}")
        return gamma

    def _kernel_params(self):
        if self.kernel == "linear":
            return {}
        if self.kernel == "rbf":
            return {"gamma": self.gamma_}
        return {"gamma": self.gamma_, "degree": self.degree, "coef0": self.coef0}

    def _basis(self, X):
        """Basis functions evaluated at X: (n_samples, n_basis)."""
        if self.nystroem_ is not None:
            return self.nystroem_.transform(X)
        return pairwise_kernels(X, self.X_fit_, metric=self.kernel, **self._kernel_params())

    # -- fitting ----------------------------------------------------------------------------
    def fit(self, X, y):
        """Fit the discriminant directions and the Gaussian class models; returns self."""
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        self.classes_, y_index = np.unique(y, return_inverse=True)
        n_classes = len(self.classes_)
        if n_classes < 2:
            raise InputError(f"KernelFisherDiscriminant needs at least 2 classes in y, got {n_classes} class")
        max_components = n_classes - 1
        if self.n_components is None:
            n_components = max_components
        elif isinstance(self.n_components, numbers.Integral) and 1 <= self.n_components <= max_components:
            n_components = int(self.n_components)
        else:
            raise InputError(
                f"n_components must be None or an integer in [1, n_classes - 1 = {max_components}], "
                f"got {self.n_components!r}"
            )
        self.gamma_ = self._check_params(X)
        n_samples = X.shape[0]

        if self.nystroem is not None and self.nystroem < n_samples:
            self.nystroem_ = Nystroem(
                kernel=self.kernel,
                n_components=int(self.nystroem),
                random_state=self.random_state,
                **self._kernel_params(),
            ).fit(X)
            self.X_fit_ = None
        else:
            self.nystroem_ = None
            self.X_fit_ = X.copy()  # the basis; a later in-place change of the caller's X must not move it
        basis = self._basis(X)

        between, within, class_means = class_scatter_matrices(basis, y_index, n_classes)
        n_basis = basis.shape[1]
        scale = np.trace(within) / n_basis
        if not np.isfinite(scale) or scale <= 0:
            scale = max(np.trace(between) / n_basis, 1.0)
        self.ridge_ = float(self.reg * scale)
        regularised = within + self.ridge_ * np.eye(n_basis)
        eigenvalues, vectors = scipy.linalg.eigh(
            between, regularised, subset_by_index=[n_basis - n_components, n_basis - 1]
        )
        order = np.argsort(eigenvalues)[::-1]
        eigenvalues, vectors = eigenvalues[order], vectors[:, order]
        # eigh normalises a^T (N + rI) a = 1; rescale so the regularised pooled within-class variance is 1
        vectors = vectors * np.sqrt(max(n_samples - n_classes, 1))
        projected_means = class_means @ vectors
        # deterministic sign: the last class lies on the positive side of the first along every axis
        signs = np.sign(projected_means[-1] - projected_means[0])
        signs[signs == 0] = 1.0
        self.dual_coef_ = vectors * signs
        self.eigenvalues_ = np.clip(eigenvalues, 0.0, None)
        self.means_ = projected_means * signs

        if self.priors is None:
            self.priors_ = np.bincount(y_index, minlength=n_classes) / n_samples
        else:
            priors = np.asarray(self.priors, dtype=float)
            if priors.shape != (n_classes,) or np.any(priors <= 0):
                raise InputError(
                    f"priors must be {n_classes} positive numbers (one per class), got {self.priors!r}"
                )
            self.priors_ = priors / priors.sum()
        self._n_features_out = n_components
        return self

    # -- inference --------------------------------------------------------------------------
    def transform(self, X):
        """Project X onto the discriminant directions: (n_samples, n_components)."""
        check_is_fitted(self)
        X = validate_data(self, X, dtype=np.float64, reset=False)
        return self._basis(X) @ self.dual_coef_

    def _class_scores(self, X):
        Z = self.transform(X)
        sq_dist = ((Z[:, None, :] - self.means_[None, :, :]) ** 2).sum(axis=2)
        return np.log(self.priors_)[None, :] - 0.5 * sq_dist

    def decision_function(self, X):
        """Log-posterior scores up to a constant, (n_samples, n_classes); binary: (n_samples,)."""
        scores = self._class_scores(X)
        if len(self.classes_) == 2:
            return scores[:, 1] - scores[:, 0]
        return scores

    def predict_proba(self, X):
        """Posterior class probabilities of the Gaussian class models; rows sum to 1."""
        return softmax(self._class_scores(X))

    def predict_log_proba(self, X):
        """Log of ``predict_proba``."""
        scores = self._class_scores(X)
        return scores - scipy.special.logsumexp(scores, axis=1, keepdims=True)

    def predict(self, X):
        """Class of the largest posterior (nearest class mean, shifted by the log priors)."""
        check_is_fitted(self)
        return self.classes_[np.argmax(self._class_scores(X), axis=1)]
