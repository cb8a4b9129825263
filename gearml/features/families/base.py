"""What every feature family is: a small scikit-learn transformer over one channel's records.

A family (:class:`FeatureFamily`) takes the records of one channel, X (n_records, n_samples) at
``fs_hz``, and gives its features, named by ``get_feature_names_out()`` (the union,
:class:`~gearml.features.FeatureExtractor`, prefixes the channel). It declares what it reads beyond the
samples, in the words of :data:`READS`, separately for ``fit`` and ``transform`` (what an exported model
needs at prediction is what ``transform`` reads):

- ``"speed"``: the input shaft's speed of every record (``speed_hz``, Hz), which the union takes from a
  tachometer channel, the routed ``conditions["speed_rpm"]`` or the spectrum;
- ``"healthy"``: which training records are healthy (``fit``'s ``y == min(y)``; all without ``y``);
- ``"gear"`` / ``"gearbox"``: the union's ``gear`` / ``gearbox`` parameter, which must then be given.

Its parameters are keywords of the union of the same name (``fs_hz``, ``band_offset``, the paper's
conventions, ...) or its own (the union's ``family_params[<name>]``); ``members`` lists the features a
feature list may name one by one (``"rms"``, ``"fm0"``). Its fitted state is every attribute ending in
``_``; :meth:`FeatureFamily.transform` remembers rows keyed by all of it (:mod:`gearml.features.memo`).
A subclass implements ``_fit(X, healthy, speed_hz)`` (sets the fitted attributes, ``feature_names_out_``
among them) and ``_compute(X, speed_hz)`` (the rows).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from gearml.errors import InputError

from ..memo import fingerprints, memoised_rows, state_key

SPEED, HEALTHY, GEAR, GEARBOX = "speed", "healthy", "gear", "gearbox"
#: What a family may read beyond a channel's samples (see the module docstring).
READS = (SPEED, HEALTHY, GEAR, GEARBOX)


class FeatureFamily(TransformerMixin, BaseEstimator):
    """Base class of the feature families (see the module docstring)."""

    #: The family's name in the registry and in feature sets (``gearml.features.families.FAMILIES``).
    name: ClassVar[str] = ""
    #: One line: what the features are (``gearml sensitivity --help``, docs).
    description: ClassVar[str] = ""
    #: Features a feature list may name one by one (empty: the family is taken whole).
    members: ClassVar[tuple[str, ...]] = ()
    #: What ``fit`` and ``transform`` read beyond the samples (of :data:`READS`).
    fit_reads: ClassVar[frozenset[str]] = frozenset()
    transform_reads: ClassVar[frozenset[str]] = frozenset()
    #: Parameters that change no feature value (left out of the memo's key).
    value_free_params: ClassVar[tuple[str, ...]] = ("cache", "chunk_size")

    @classmethod
    def reads(cls) -> frozenset[str]:
        """Everything the family reads, at fit or transform."""
        return cls.fit_reads | cls.transform_reads

    # -- sklearn API ---------------------------------------------------------------------------------
    def fit(self, X, y=None, speed_hz=None):
        """Check the parameters and learn the family's state from the records (one channel)."""
        X = validate_data(self, X, ensure_all_finite=False, dtype=np.float64, ensure_min_features=2)
        self.check_params()
        if getattr(self, "on_invalid", "nan") == "raise":  # families without the choice give NaN rows
            bad = ~np.isfinite(X).all(axis=1)
            if bad.any():
                raise InputError(f"X contains NaN or inf in record(s) {np.flatnonzero(bad)[:10].tolist()}")
        healthy = np.ones(len(X), dtype=bool)
        if y is not None:
            y = np.asarray(y)
            if len(y) != len(X):
                raise InputError(f"X has {len(X)} records but y has {len(y)}")
            healthy = y == np.min(y)
        self._fit(X, healthy, self._speed(speed_hz, len(X), self.fit_reads))
        return self

    def transform(self, X, speed_hz=None):
        """The family's features of every record: (n_records, n_features) float64."""
        check_is_fitted(self, "feature_names_out_")
        X = validate_data(self, X, reset=False, ensure_all_finite=False, dtype=np.float64)
        speed = self._speed(speed_hz, len(X), self.transform_reads)
        return self.transform_records(X, speed, fingerprints(X) if self.cache else None)

    def transform_records(self, X: np.ndarray, speed_hz, keys) -> np.ndarray:
        """:meth:`transform` of checked float64 records, with their :func:`~gearml.features.memo.fingerprints`
        (``keys``; computed once per channel by the union for all its families)."""
        width = len(self.feature_names_out_)
        if len(X) == 0:
            return np.empty((0, width))
        speed = speed_hz if SPEED in self.transform_reads else None
        if not self.cache:
            return self._compute(X, speed)
        owner = state_key(self, self.value_free_params)
        per_record = [None] * len(X) if speed is None else [float(s) for s in speed]
        rows = [(owner, fp, s) for fp, s in zip(keys, per_record, strict=True)]
        return memoised_rows(rows, width, lambda i: self._compute(X[i], None if speed is None else speed[i]))

    def get_feature_names_out(self, input_features=None):
        check_is_fitted(self, "feature_names_out_")
        return self.feature_names_out_.copy()

    # -- for subclasses ------------------------------------------------------------------------------
    def check_params(self) -> None:
        """``ValueError`` for a parameter that cannot work, before any record is read (subclasses extend)."""
        if not (np.isfinite(self.fs_hz) and self.fs_hz > 0):
            raise InputError(f"fs_hz must be a positive finite sampling rate in Hz, got {self.fs_hz!r}")

    def _fit(self, X: np.ndarray, healthy: np.ndarray, speed_hz) -> None:
        raise NotImplementedError

    def _compute(self, X: np.ndarray, speed_hz) -> np.ndarray:
        raise NotImplementedError

    def _speed(self, speed_hz, n: int, reads: frozenset[str]):
        if SPEED not in reads:
            return None
        if speed_hz is None:
            raise InputError(f"{type(self).__name__} needs speed_hz, the input shaft's speed of every record")
        speed = np.broadcast_to(np.asarray(speed_hz, dtype=np.float64), (n,))
        if not np.all(np.isfinite(speed) & (speed > 0)):
            raise InputError("speed_hz must be positive and finite for every record")
        return speed


def names(values) -> np.ndarray:
    """Feature names as the object array ``feature_names_out_`` holds."""
    return np.asarray(list(values), dtype=object)
