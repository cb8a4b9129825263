"""Kernel Fisher discriminant against analytic and known cases.

- linear kernel: LDA's discriminant directions and Fisher-ratio shares on Iris (Fisher's data set);
- RBF: concentric circles, which no linear discriminant separates;
- the generalised eigenproblem's optimality condition with scatter matrices built here from the
  definitions (Mika et al. 1999: N = K K^T - sum_c n_c m_c m_c^T), independently of the module;
- binary Gaussians with identity covariance: predict_proba is the Bayes posterior.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import expit
from sklearn.base import clone
from sklearn.datasets import load_iris, make_circles
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.metrics.pairwise import rbf_kernel
from sklearn.model_selection import StratifiedKFold, cross_val_score

from gearml.learning import KernelFisherDiscriminant


@pytest.fixture(scope="module")
def iris():
    return load_iris(return_X_y=True)


@pytest.fixture(scope="module")
def circles():
    return make_circles(n_samples=300, noise=0.06, factor=0.45, random_state=0)


def _unit_columns(a):
    return a / np.linalg.norm(a, axis=0)


def test_linear_kernel_reproduces_lda_directions(iris):
    X, y = iris
    kfda = KernelFisherDiscriminant(kernel="linear", reg=1e-9).fit(X, y)
    directions = kfda.X_fit_.T @ kfda.dual_coef_  # w = sum_i a_i x_i
    lda = LinearDiscriminantAnalysis(solver="eigen").fit(X, y)
    cosine = np.abs(np.sum(_unit_columns(directions) * _unit_columns(lda.scalings_[:, :2]), axis=0))
    np.testing.assert_allclose(cosine, 1.0, atol=1e-5)
    # Fisher ratios share the between-class variance like LDA's explained_variance_ratio_
    np.testing.assert_allclose(
        kfda.eigenvalues_ / kfda.eigenvalues_.sum(), lda.explained_variance_ratio_, rtol=1e-4
    )
    # and the projections of the two agree up to scale and sign, point by point
    z_kfda, z_lda = kfda.transform(X), lda.transform(X)
    for k in range(2):
        assert abs(np.corrcoef(z_kfda[:, k], z_lda[:, k])[0, 1]) > 1 - 1e-8


def test_linear_kernel_matches_lda_accuracy(iris):
    X, y = iris
    cv = StratifiedKFold(5, shuffle=True, random_state=0)
    acc_kfda = cross_val_score(KernelFisherDiscriminant(kernel="linear", reg=1e-6), X, y, cv=cv).mean()
    acc_lda = cross_val_score(LinearDiscriminantAnalysis(), X, y, cv=cv).mean()
    assert acc_lda > 0.95  # Fisher's iris: LDA's known ~98 %
    assert abs(acc_kfda - acc_lda) <= 0.0134  # at most two of 150 records differ


def test_rbf_kfda_separates_circles_where_lda_cannot(circles):
    X, y = circles
    cv = StratifiedKFold(5, shuffle=True, random_state=0)
    acc_kfda = cross_val_score(KernelFisherDiscriminant(kernel="rbf", gamma=2.0), X, y, cv=cv).mean()
    acc_lda = cross_val_score(LinearDiscriminantAnalysis(), X, y, cv=cv).mean()
    assert acc_kfda >= 0.98
    assert acc_lda < 0.7  # the class means coincide: no linear direction separates the rings


def test_poly_kernel_learns_quadratic_boundary():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, size=(300, 2))
    y = (X[:, 0] * X[:, 1] > 0).astype(int)  # XOR quadrants: quadratic boundary x1*x2 = 0
    cv = StratifiedKFold(5, shuffle=True, random_state=0)
    acc_poly = cross_val_score(
        KernelFisherDiscriminant(kernel="poly", degree=2, gamma=1.0, coef0=1.0), X, y, cv=cv
    ).mean()
    acc_linear = cross_val_score(KernelFisherDiscriminant(kernel="linear"), X, y, cv=cv).mean()
    assert acc_poly > 0.9
    assert acc_linear < 0.7


def test_generalised_eigenproblem_optimality(iris):
    X, y = iris
    X = X[::2]
    y = y[::2]
    gamma, reg = 0.3, 1e-2
    kfda = KernelFisherDiscriminant(kernel="rbf", gamma=gamma, reg=reg).fit(X, y)
    K = rbf_kernel(X, X, gamma=gamma)
    n = len(y)
    m_all = K.mean(axis=1)
    M = np.zeros((n, n))
    N = K @ K.T
    for c in np.unique(y):
        m_c = K[:, y == c].mean(axis=1)
        n_c = np.sum(y == c)
        M += n_c * np.outer(m_c - m_all, m_c - m_all)
        N -= n_c * np.outer(m_c, m_c)
    ridge = reg * np.trace(N) / n
    assert kfda.ridge_ == pytest.approx(ridge, rel=1e-10)
    N_reg = N + ridge * np.eye(n)
    A = kfda.dual_coef_
    for k, lam in enumerate(kfda.eigenvalues_):
        a = A[:, k]
        # stationarity: M a = lambda (N + rI) a, with lambda the Rayleigh quotient
        residual = M @ a - lam * (N_reg @ a)
        assert np.linalg.norm(residual) <= 1e-8 * np.linalg.norm(M @ a)
        assert a @ M @ a / (a @ N_reg @ a) == pytest.approx(lam, rel=1e-8)
    # directions are (N + rI)-orthogonal and scaled so the regularised within variance is 1
    np.testing.assert_allclose(A.T @ N_reg @ A, (n - 3) * np.eye(2), atol=1e-6 * n)
    # maximality: no random direction beats the leading Fisher ratio
    rng = np.random.default_rng(0)
    trial = rng.normal(size=(n, 500))
    ratios = np.einsum("ij,ij->j", trial, M @ trial) / np.einsum("ij,ij->j", trial, N_reg @ trial)
    assert ratios.max() < kfda.eigenvalues_[0]
    assert kfda.eigenvalues_[0] > kfda.eigenvalues_[1] > 0


def test_predict_proba_is_bayes_posterior_for_gaussians():
    rng = np.random.default_rng(3)
    d = 2.0  # Mahalanobis distance between the class means (identity covariance)
    n = 1200
    y = rng.integers(0, 2, n)
    X = rng.normal(size=(n, 2))
    X[:, 0] += (y - 0.5) * d
    kfda = KernelFisherDiscriminant(kernel="linear", reg=1e-8).fit(X, y)
    X_test = np.column_stack([np.linspace(-3, 3, 61), np.zeros(61)])
    prior_log_odds = np.log(np.mean(y == 1) / np.mean(y == 0))
    posterior = expit(d * X_test[:, 0] + prior_log_odds)  # P(y=1 | x) for N(±d/2, I)
    np.testing.assert_allclose(kfda.predict_proba(X_test)[:, 1], posterior, atol=0.05)
    assert kfda.means_[1, 0] - kfda.means_[0, 0] == pytest.approx(d, rel=0.1)


def test_proba_decision_predict_consistent(iris, circles):
    X, y = iris
    kfda = KernelFisherDiscriminant().fit(X, y)
    proba = kfda.predict_proba(X)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    np.testing.assert_array_equal(kfda.classes_[proba.argmax(axis=1)], kfda.predict(X))
    np.testing.assert_array_equal(kfda.decision_function(X).argmax(axis=1), proba.argmax(axis=1))
    np.testing.assert_allclose(np.exp(kfda.predict_log_proba(X)), proba, rtol=1e-10)
    assert kfda.transform(X).shape == (150, 2)
    assert list(kfda.get_feature_names_out()) == ["kernelfisherdiscriminant0", "kernelfisherdiscriminant1"]
    Xc, yc = circles
    binary = KernelFisherDiscriminant(gamma=2.0).fit(Xc, yc)
    np.testing.assert_array_equal(binary.decision_function(Xc) > 0, binary.predict(Xc) == 1)
    assert binary.transform(Xc).shape == (300, 1)
    # sign convention: class 1 lies on the positive side of class 0
    assert binary.means_[1, 0] > binary.means_[0, 0]


def test_nystroem_approximation(circles):
    X, y = circles
    cv = StratifiedKFold(5, shuffle=True, random_state=0)
    approx = KernelFisherDiscriminant(gamma=2.0, nystroem=40, random_state=0)
    assert cross_val_score(approx, X, y, cv=cv).mean() >= 0.97
    fitted = clone(approx).fit(X, y)
    assert fitted.nystroem_ is not None and fitted.dual_coef_.shape == (40, 1)
    # landmarks >= samples: the exact kernel is used
    exact = KernelFisherDiscriminant(gamma=2.0).fit(X, y)
    full = KernelFisherDiscriminant(gamma=2.0, nystroem=len(y)).fit(X, y)
    assert full.nystroem_ is None
    np.testing.assert_allclose(full.transform(X), exact.transform(X))


def test_regularisation_smooths(circles):
    X, y = circles
    weak = KernelFisherDiscriminant(gamma=2.0, reg=1e-6).fit(X, y)
    strong = KernelFisherDiscriminant(gamma=2.0, reg=1.0).fit(X, y)
    # the ridge lowers the training Fisher ratio (the ratio is maximal without it)
    assert strong.eigenvalues_[0] < weak.eigenvalues_[0]


@pytest.mark.parametrize(
    ("params", "name"),
    [
        ({"kernel": "sigmoid"}, "kernel"),
        ({"gamma": -1.0}, "gamma"),
        ({"gamma": "auto"}, "gamma"),
        ({"degree": 0}, "degree"),
        ({"reg": 0.0}, "reg"),
        ({"n_components": 3}, "n_components"),
        ({"nystroem": 0}, "nystroem"),
        ({"priors": [0.5, 0.5]}, "priors"),
    ],
)
def test_bad_parameters_raise_naming_them(iris, params, name):
    X, y = iris
    with pytest.raises(ValueError, match=name):
        KernelFisherDiscriminant(**params).fit(X, y)


def test_one_class_is_an_error(iris):
    X, _ = iris
    with pytest.raises(ValueError, match="2 classes"):
        KernelFisherDiscriminant().fit(X, np.zeros(len(X)))


@pytest.fixture(scope="module")
def spectraquest_features(spectraquest_dir, tmp_path_factory):
    import warnings

    from gearml.datasets import import_spectraquest
    from gearml.features import feature_frame

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dataset = import_spectraquest(
            spectraquest_dir,
            name="sq_kfda",
            record_duration_s=1.0,
            datasets_dir=tmp_path_factory.mktemp("datasets"),
        )
        return feature_frame(dataset)  # the paper's 11 indicators per channel


def test_spectraquest_leave_one_load_out(spectraquest_features):
    """Issue 6 acceptance: leave-one-load-out accuracy >= 0.98 with the KFDA on the 11 indicators."""
    from sklearn.model_selection import LeaveOneGroupOut

    from gearml.learning import make_model

    frame = spectraquest_features
    columns = [c for c in frame.columns if "__" in c]
    assert len(columns) == 44
    y = frame["label"].astype(str).to_numpy()
    loads = frame["load_percent"].to_numpy()
    assert len(np.unique(loads)) == 5
    for subset in (columns, [c for c in columns if c.startswith("a1__")]):
        scores = cross_val_score(
            make_model("kfda"), frame[subset].to_numpy(), y, groups=loads, cv=LeaveOneGroupOut()
        )
        assert scores.min() >= 0.98, scores
