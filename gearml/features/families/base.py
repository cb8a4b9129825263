"""What every feature family is: a small scikit-learn transformer over one channel's records.

A family (:class:`FeatureFamily`) takes the records of one channel, X (n_records, n_samples) at
``fs_hz``, and gives its features, named by ``get_feature_names_out()`` (the union,
:class:`~gearml.features.FeatureExtractor`, prefixes the channel). It declares what it reads beyond the
samples, in the words of :data:`READS`, separately for ``fit`` and ``transform`` (what an exported model
needs at prediction is what ``transform`` reads):

- ``"speed"``: the input shaft's speed of every record (``speed_hz``, Hz), which the union takes from a
  tachometer channel, the routed ``conditions["speed_rpm"]`` or the spectrum;
- ``"healthy"``: which training records are healthy (``fit``'s ``y == min(y)``; all without ``y``);
- ``"gear"`` / ``"gearbox"``: the union's ``gear`` / ``gearbox`` parameter, which must then be given;
- ``"angle"``: the input shaft's angle at every sample (revolutions, (n_records, n_samples)), which the
  union takes from its tachometer channel (``angle_rev``; None without a tachometer: the family then
  finds it in the records themselves). At ``transform`` it comes as :class:`RecordAngles` (computed for
  the records whose rows are not remembered; its per-record keys join the memo's).

Its parameters are keywords of the union of the same name (``fs_hz``, ``band_offset``, the paper's
conventions, ...) or its own (the union's ``family_params[<name>]``); ``members`` lists the features a
feature list may name one by one (``"rms"``, ``"fm0"``). Its fitted state is every attribute ending in
``_``; :meth:`FeatureFamily.transform` remembers rows keyed by all of it (:mod:`gearml.features.memo`).
A subclass implements ``_fit(X, healthy, speed_hz)`` (sets the fitted attributes, ``feature_names_out_``
among them) and ``_compute(X, speed_hz)`` (the rows); a family that reads the angle gets it as the
keyword ``angle_rev`` of both (an array, or None).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from gearml.errors import InputError

from ..memo import fingerprints, memoised_rows, state_key

SPEED, HEALTHY, GEAR, GEARBOX, ANGLE = "speed", "healthy", "gear", "gearbox", "angle"
#: What a family may read beyond a channel's samples (see the module docstring).
READS = (SPEED, HEALTHY, GEAR, GEARBOX, ANGLE)


class RecordAngles:
    """The input shaft's angle of records (revolutions), computed when first needed: ``keys`` (one memo
    key per record, or None) and ``rows(indices) -> (len(indices), n_samples)``."""

    def __init__(self, keys, compute):
        self.keys = keys
        self._compute = compute

    @classmethod
    def of(cls, angle_rev, n: int) -> RecordAngles | None:
        """The angles of ``n`` records given as an array (n, n_samples) (None stays None)."""
        if angle_rev is None or isinstance(angle_rev, RecordAngles):
            return angle_rev
        angle = np.asarray(angle_rev, dtype=np.float64)
        if angle.ndim != 2 or len(angle) != n:
            raise InputError(f"angle_rev must be (n_records, n_samples) for {n} records, got {angle.shape}")
        return cls(fingerprints(np.ascontiguousarray(angle)), lambda index: angle[index])

    def rows(self, index) -> np.ndarray:
        return self._compute(np.asarray(index, dtype=np.int64))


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
    def fit(self, X, y=None, speed_hz=None, angle_rev=None):
        """Check the parameters and learn the family's state from the records (one channel); ``angle_rev``:
        the input shaft's angle of every sample (families that read it)."""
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
        speed = self._speed(speed_hz, len(X), self.fit_reads)
        if ANGLE in self.fit_reads:
            angles = RecordAngles.of(angle_rev, len(X))
            self._fit(X, healthy, speed, angle_rev=None if angles is None else angles.rows(np.arange(len(X))))
        else:
            self._fit(X, healthy, speed)
        return self

    def transform(self, X, speed_hz=None, angle_rev=None):
        """The family's features of every record: (n_records, n_features) float64."""
        check_is_fitted(self, "feature_names_out_")
        X = validate_data(self, X, reset=False, ensure_all_finite=False, dtype=np.float64)
        speed = self._speed(speed_hz, len(X), self.transform_reads)
        angles = RecordAngles.of(angle_rev, len(X)) if ANGLE in self.transform_reads else None
        return self.transform_records(X, speed, fingerprints(X) if self.cache else None, angles)

    def transform_records(
        self, X: np.ndarray, speed_hz, keys, angles: RecordAngles | None = None
    ) -> np.ndarray:
        """:meth:`transform` of checked float64 records, with their :func:`~gearml.features.memo.fingerprints`
        (``keys``; computed once per channel by the union for all its families) and, for a family that
        reads it, the input shaft's angle (:class:`RecordAngles`, None: none measured)."""
        width = len(self.feature_names_out_)
        if len(X) == 0:
            return np.empty((0, width))
        speed = speed_hz if SPEED in self.transform_reads else None
        angles = angles if ANGLE in self.transform_reads else None

        def compute(index):
            index = np.asarray(index, dtype=np.int64)
            kwargs = {}
            if ANGLE in self.transform_reads:
                kwargs["angle_rev"] = None if angles is None else angles.rows(index)
            return self._compute(X[index], None if speed is None else speed[index], **kwargs)

        if not self.cache:
            return compute(np.arange(len(X)))
        owner = state_key(self, self.value_free_params)
        per_record = [None] * len(X) if speed is None else [float(s) for s in speed]
        if angles is not None:
            per_record = list(zip(per_record, angles.keys, strict=True))
        rows = [(owner, fp, s) for fp, s in zip(keys, per_record, strict=True)]
        return memoised_rows(rows, width, compute)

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
