"""Features that know the operating condition: condition inputs and the healthy-baseline mode.

:class:`ConditionAwareFeatures` wraps a :class:`~gearml.features.FeatureExtractor` as the first step of
every gearml pipeline. Besides the records it takes, by scikit-learn metadata routing,

- ``conditions``: a DataFrame with one row per record (``recording_id``, ``speed_rpm``, ``load_nm``,
  ``load_class``, ...). ``condition_inputs`` names the numeric columns appended to the features as
  model inputs (e.g. ``("speed_rpm", "load_nm")``).
- ``reference``: :class:`ReferenceRecords`, healthy records of the same machine with their conditions.
  With ``baseline="change"`` every feature is expressed against the mean of the reference records at the
  record's condition: the same condition, else interpolated linearly (in the representation's space)
  between the two nearest references along one numeric condition (the others equal), else the nearest
  reference if it lies within ``reference_tolerance`` (relative) along that condition, else refused.
  References from the record's own recording are left out when the condition has others (a record is
  never compared with itself). Without a reference in baseline mode, or without one for a record's
  condition, the transform raises :class:`gearml.errors.InputError`: no silent fallback.

``representation`` (F a feature, F_h its healthy reference, T = max(load, 1) the numeric load of the
record, ``load_nm`` or ``load_percent``):

| representation | baseline "none" | baseline "change" |
| --- | --- | --- |
| ``"linear"`` | F | (F − F_h) / F_h: the paper's change percentage (Eq. 7, a fraction) |
| ``"log"`` | log F | log(F / F_h): the log change (Eq. 7 on a log scale; F > 0) |
| ``"per_torque2"`` | log(F / T²), and log T as an input | slog((F − F_h) / T²): excess per load² |
| ``"z"`` | (baseline mode only) | z = (log F − mean log F_h) / s: in units of the healthy spread |
| ``"z_direction"`` | (baseline mode only) | [z / ‖z‖, log(‖z‖ / √p)]: direction and size of the move |

``slog(x) = sign(x)·log(1 + |x|/s)`` with ``s`` per feature the median |x| of the healthy training
records (fitted). For ``"z"`` and ``"z_direction"`` (:mod:`gearml.features.healthy_distance`) F_h are
the references at the record's *same* condition (within ``reference_tolerance``), never interpolated
unless ``baseline_match = "interpolate"``, and s is the references' pooled robust spread; the
damage index (:mod:`gearml.learning.damage_index`) is built on the same z. ``per_torque2`` suits
powers (e.g. order-band powers): a crack adds power that grows with the mesh force squared, while the
healthy part holds a load-independent floor that the reference removes.

Enable routing to pass them: ``with sklearn.config_context(enable_metadata_routing=True):
pipeline.fit(X, y, conditions=..., reference=...)``; gearml's evaluation and exported model do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, TransformerMixin, clone
from sklearn.utils.validation import check_is_fitted, validate_data

from gearml.conditions import BASELINE_MODES, NUMERIC_LOADS, OPERATING_CONDITIONS
from gearml.datasets.metadata import known
from gearml.errors import InputError, MissingConditionError, MissingReferenceError

from .healthy_distance import HealthyBaseline, leave_one_out_z, log_features, z_direction
from .sensitivity import change_percentage
from .transformer import FeatureExtractor

#: Representations against the healthy baseline at the same condition, in units of its spread.
Z_REPRESENTATIONS = ("z", "z_direction")
REPRESENTATIONS = ("linear", "log", "per_torque2", *Z_REPRESENTATIONS)
BASELINE_MATCHES = ("same", "interpolate")
#: Relative tolerance under which two numeric condition values are the same condition.
SAME_CONDITION_RTOL = 1e-6


@dataclass(frozen=True)
class ReferenceRecords:
    """Healthy records of a machine and their conditions: ``records`` (n, n_channels * n_samples), the
    same layout as the records to assess, and ``conditions`` (n rows)."""

    records: np.ndarray
    conditions: pd.DataFrame

    def __post_init__(self) -> None:
        if np.ndim(self.records) != 2 or len(self.records) != len(self.conditions):
            raise InputError(
                f"reference: records of shape {np.shape(self.records)} and {len(self.conditions)} condition "
                "rows; one row of conditions per 2-D record is needed"
            )
        if len(self.records) == 0:
            raise InputError("reference: no healthy reference records")


class ConditionAwareFeatures(TransformerMixin, BaseEstimator):
    """The extractor's features, optionally against a healthy reference, plus condition inputs.

    Parameters
    ----------
    extractor : FeatureExtractor (None: ``FeatureExtractor()``).
    baseline : ``"none"`` or ``"change"`` (against the healthy reference), see the module docstring.
    representation : ``"linear"``, ``"log"`` or ``"per_torque2"``, see the module docstring.
    condition_inputs : numeric ``conditions`` columns appended as features (names ``condition__<col>``).
    match_on : condition columns a reference must match (numeric ones may be interpolated; only those
        known in either table are used).
    reference_tolerance : how far (relative) the nearest reference may lie along one numeric condition
        when none brackets the record's condition; for ``"z"``/``"z_direction"``: within how far a
        reference is at the same condition.
    baseline_match : ``"same"`` (the z representations: references at the record's own condition only,
        else refused) or ``"interpolate"`` (else interpolated as for the other representations; the damage
        index marks such records).

    Attributes
    ----------
    extractor_ : the fitted extractor; feature_names_out_; slog_scale_ (``per_torque2`` in baseline
        mode); n_reference_records_ : reference records seen in ``fit`` (references are never stored:
        every prediction gets its own).
    """

    __metadata_request__fit = {"conditions": True, "reference": True}
    __metadata_request__transform = {"conditions": True, "reference": True}

    def __init__(
        self,
        extractor=None,
        baseline: str = "none",
        representation: str = "linear",
        condition_inputs=(),
        match_on=OPERATING_CONDITIONS,
        reference_tolerance: float = 0.05,
        baseline_match: str = "same",
    ):
        self.extractor = extractor
        self.baseline = baseline
        self.representation = representation
        self.condition_inputs = condition_inputs
        self.match_on = match_on
        self.reference_tolerance = reference_tolerance
        self.baseline_match = baseline_match

    def conditions_read(self) -> tuple[str, ...]:
        """The ``conditions`` columns ``transform`` reads: the extractor's (the speed for order bands and
        angle features without a tachometer), ``condition_inputs``, the load for ``per_torque2`` and, in
        baseline mode, the ``match_on`` columns a reference is matched on."""
        extractor = self.extractor if self.extractor is not None else FeatureExtractor()
        read = list(extractor.conditions_read()) + list(self.condition_inputs)
        if self.representation == "per_torque2":
            read += list(NUMERIC_LOADS)
        if self.baseline == "change":
            read += list(self.match_on)
        return tuple(dict.fromkeys(read))

    # -- sklearn API --------------------------------------------------------------------------------
    def fit(self, X, y=None, conditions=None, reference=None):
        self._fit(X, y, conditions, reference)
        return self

    def fit_transform(self, X, y=None, conditions=None, reference=None):
        self._fit(X, y, conditions, reference)
        return self.transform(X, conditions=conditions, reference=reference)

    def transform(self, X, conditions=None, reference=None):
        check_is_fitted(self, "extractor_")
        X = validate_data(self, X, reset=False, ensure_all_finite=False, dtype=np.float64)
        return self._represent(self.extractor_.transform(X, conditions=conditions), conditions, reference, X)

    def get_feature_names_out(self, input_features=None):
        check_is_fitted(self, "feature_names_out_")
        return self.feature_names_out_.copy()

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        extractor = self.extractor if self.extractor is not None else FeatureExtractor()
        tags.input_tags.allow_nan = extractor.__sklearn_tags__().input_tags.allow_nan
        return tags

    def check_params(self) -> None:
        """``ValueError`` for a parameter that cannot work, the extractor's included, before a record is
        read (what an experiment's config check calls)."""
        if self.baseline not in BASELINE_MODES:
            raise InputError(f"baseline must be one of {BASELINE_MODES}, got {self.baseline!r}")
        if self.representation not in REPRESENTATIONS:
            raise InputError(f"representation must be one of {REPRESENTATIONS}, got {self.representation!r}")
        if not (np.isfinite(self.reference_tolerance) and self.reference_tolerance >= 0):
            raise InputError(f"reference_tolerance must be >= 0, got {self.reference_tolerance!r}")
        if self.representation in Z_REPRESENTATIONS and self.baseline != "change":
            raise InputError(
                f"representation {self.representation!r} is a distance from the healthy baseline: it needs "
                'baseline = "change"'
            )
        if self._baseline_match() not in BASELINE_MATCHES:
            raise InputError(f"baseline_match must be one of {BASELINE_MATCHES}, got {self.baseline_match!r}")
        (self.extractor if self.extractor is not None else FeatureExtractor()).check_params()

    # -- internals ----------------------------------------------------------------------------------
    def _fit(self, X, y, conditions, reference):
        self.check_params()
        X = validate_data(self, X, ensure_all_finite=False, dtype=np.float64, ensure_min_features=1)
        self.extractor_ = clone(self.extractor if self.extractor is not None else FeatureExtractor())
        self.extractor_.fit(X, y, conditions=conditions)
        names = [str(n) for n in self.extractor_.get_feature_names_out()]
        if self.representation == "z_direction":
            names = [f"direction__{n}" for n in names] + ["distance__log_rms_z"]
        inputs = tuple(self.condition_inputs)
        self._inputs(conditions, len(X))  # the inputs must exist at fit already
        if self.representation == "per_torque2" and self.baseline == "none":
            inputs = ("log_load", *inputs)
        self.feature_names_out_ = np.asarray(names + [f"condition__{c}" for c in inputs], dtype=object)
        self.n_reference_records_ = 0
        self.slog_scale_ = None
        if self.baseline == "change":
            self.n_reference_records_ = len(self._check_reference(reference).records)
            if self.representation == "per_torque2":
                features = self.extractor_.transform(X, conditions=conditions)
                excess = self._excess(features, conditions, reference, X)
                healthy = np.ones(len(X), dtype=bool) if y is None else np.asarray(y) == np.min(y)
                scale = np.median(np.abs(excess[healthy]), axis=0)
                self.slog_scale_ = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)

    def _represent(self, features, conditions, reference, X) -> np.ndarray:
        """The features in the representation (module docstring) plus the condition inputs."""
        inputs = self._inputs(conditions, len(features))
        if self.baseline == "none":
            if self.representation == "log":
                features = _log(features)
            elif self.representation == "per_torque2":
                torque = self._torque(conditions, len(features))
                features = np.hstack(
                    [_log(features) - 2.0 * np.log(torque)[:, None], np.log(torque)[:, None]]
                )
        elif self.representation in Z_REPRESENTATIONS:
            z, _ = self._z(features, conditions, reference, X)
            features = z if self.representation == "z" else z_direction(z)
        elif self.representation == "per_torque2":
            x = self._excess(features, conditions, reference, X) / self.slog_scale_
            features = np.sign(x) * np.log1p(np.abs(x))
        else:
            healthy = self._healthy(features, conditions, reference, X)
            if self.representation == "log":
                features = _log(features) - healthy
            else:
                features = change_percentage(features, healthy)
        return np.hstack([features, inputs]) if inputs.size else features

    def _torque(self, conditions, n: int) -> np.ndarray:
        if conditions is None:
            raise InputError("representation 'per_torque2' needs the records' load (conditions)")
        for column in NUMERIC_LOADS:
            if column in conditions and known(conditions[column]).all():
                torque = conditions[column].to_numpy(dtype=float)
                if len(torque) != n:
                    raise InputError(f"conditions have {len(torque)} rows for {n} records")
                if (torque < 0).any():
                    raise InputError(f"{column} must be >= 0 for representation 'per_torque2'")
                return np.maximum(torque, 1.0)
        raise MissingConditionError(
            "representation 'per_torque2' needs a numeric load (load_nm or load_percent) per record",
            NUMERIC_LOADS,
        )

    def _excess(self, features, conditions, reference, X) -> np.ndarray:
        healthy = self._healthy(features, conditions, reference, X)
        return (features - healthy) / self._torque(conditions, len(features))[:, None] ** 2

    def _inputs(self, conditions, n: int) -> np.ndarray:
        inputs = tuple(self.condition_inputs)
        if not inputs:
            return np.empty((n, 0))
        if conditions is None:
            raise InputError(f"condition inputs {list(inputs)} need conditions (one row per record)")
        missing = [c for c in inputs if c not in conditions]
        if missing:
            raise InputError(f"condition inputs {missing} missing from the conditions ({list(conditions)})")
        values = conditions[list(inputs)].apply(pd.to_numeric, errors="coerce").to_numpy(dtype=float)
        if len(values) != n:
            raise InputError(f"conditions have {len(values)} rows for {n} records")
        bad = ~np.isfinite(values)
        if bad.any():
            column = inputs[int(np.argwhere(bad)[0][1])]
            raise InputError(f"condition input {column!r} is not a finite number for every record")
        return values

    def _check_reference(self, reference) -> ReferenceRecords:
        if reference is None:
            raise InputError(
                "baseline mode ('change') needs healthy reference records of the machine (reference=...)"
            )
        if not isinstance(reference, ReferenceRecords):
            raise InputError(f"reference must be ReferenceRecords, got {type(reference).__name__}")
        if reference.records.shape[1] != self.n_features_in_:
            raise InputError(
                f"reference records have {reference.records.shape[1]} values per record, the records "
                f"{self.n_features_in_} (same channels, rate and record length needed)"
            )
        return reference

    def _with_measured_speed(self, conditions: pd.DataFrame, X) -> pd.DataFrame:
        """``conditions`` with ``speed_rpm`` from the tachometer where it is unknown (so references are
        matched at the speed they really ran)."""
        if "speed_rpm" in conditions and known(conditions["speed_rpm"]).all():
            return conditions
        speeds = self.extractor_.measured_speeds_rpm(X)
        return conditions if speeds is None else conditions.assign(speed_rpm=speeds)

    def _match_columns(self, conditions: pd.DataFrame, ref: pd.DataFrame) -> list[str]:
        cols = []
        for c in self.match_on:
            if c in conditions and c in ref:
                a, b = conditions[c], ref[c]
                if known(a).any() or known(b).any():
                    cols.append(c)
        return cols

    # -- the healthy distance (z) -----------------------------------------------------------------
    def _baseline_match(self) -> str:
        return getattr(self, "baseline_match", "same")  # models saved before the parameter existed

    def healthy_baseline(self, reference) -> HealthyBaseline:
        """The :class:`~gearml.features.healthy_distance.HealthyBaseline` of ``reference`` (the extractor's
        features of the reference records, their condition groups and pooled spread)."""
        check_is_fitted(self, "extractor_")
        ref = self._check_reference(reference)
        ref_features = self.extractor_.transform(ref.records, conditions=ref.conditions)
        ref_conditions = self._with_measured_speed(ref.conditions, ref.records).reset_index(drop=True)
        columns = [c for c in self.match_on if c in ref_conditions and known(ref_conditions[c]).any()]
        return HealthyBaseline.fit(
            log_features(ref_features), ref_conditions, columns, float(self.reference_tolerance)
        )

    def _z(self, features, conditions, reference, X) -> tuple[np.ndarray, np.ndarray]:
        """z of every record against the references at its condition (:mod:`.healthy_distance`) and how
        its baseline was found: ``"same"`` condition or ``"interpolated"``."""
        if conditions is None:
            raise InputError("baseline mode needs the records' conditions to match their references")
        if len(conditions) != len(features):
            raise InputError(f"conditions have {len(conditions)} rows for {len(features)} records")
        baseline = self.healthy_baseline(reference)
        record_conditions = self._with_measured_speed(conditions, X).reset_index(drop=True)
        for c in baseline.columns:
            if c not in record_conditions:
                raise InputError(f"the records' conditions lack {c!r}, which their references are matched on")
        groups = baseline.match(record_conditions)
        recordings = (
            record_conditions["recording_id"].astype(str).to_numpy()
            if "recording_id" in record_conditions
            else None
        )
        logs = log_features(features)
        means = np.empty_like(logs)
        same = groups >= 0
        how = np.where(same, "same", "interpolated").astype(object)
        if same.any():
            means[same] = baseline.means(groups[same], None if recordings is None else recordings[same])
        if (~same).any():
            if self._baseline_match() != "interpolate":
                raise baseline.refuse(record_conditions, ~same)
            ref = self._check_reference(reference)
            ref_conditions = self._with_measured_speed(ref.conditions, ref.records).reset_index(drop=True)
            means[~same] = _reference_means(
                baseline.log_ref,
                ref_conditions,
                record_conditions.iloc[np.flatnonzero(~same)].reset_index(drop=True),
                self._match_columns(record_conditions, ref_conditions),
                tolerance=float(self.reference_tolerance),
            )
        return (logs - means) / baseline.spread, how

    def healthy_z(self, X, conditions=None, reference=None) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """(z (n, p) of every record's features against its healthy baseline at the same condition, how
        the baseline was found per record (``"same"`` / ``"interpolated"``), the features' names): what
        the damage index is built on, whatever this step's representation."""
        check_is_fitted(self, "extractor_")
        X = validate_data(self, X, reset=False, ensure_all_finite=False, dtype=np.float64)
        features = self.extractor_.transform(X, conditions=conditions)
        z, how = self._z(features, conditions, reference, X)
        return z, how, _baseline_names(self)

    def reference_null_z(self, reference) -> np.ndarray:
        """z of every reference record against the other references at its condition, scaled to a new
        record's variance (:func:`~gearml.features.healthy_distance.leave_one_out_z`): the healthy null."""
        return leave_one_out_z(self.healthy_baseline(reference))

    def _healthy(self, features, conditions, reference, X) -> np.ndarray:
        """The healthy reference of every record, in the representation's space (log for ``"log"``)."""
        ref = self._check_reference(reference)
        if conditions is None:
            raise InputError("baseline mode needs the records' conditions to match their references")
        if len(conditions) != len(features):
            raise InputError(f"conditions have {len(conditions)} rows for {len(features)} records")
        ref_features = self.extractor_.transform(ref.records, conditions=ref.conditions)
        record_conditions = self._with_measured_speed(conditions, X)
        ref_conditions = self._with_measured_speed(ref.conditions, ref.records)
        columns = self._match_columns(record_conditions, ref_conditions)
        return _reference_means(
            ref_features,
            ref_conditions.reset_index(drop=True),
            record_conditions.reset_index(drop=True),
            columns,
            space=_log if self.representation == "log" else (lambda v: v),
            tolerance=float(self.reference_tolerance),
        )


def _baseline_names(step) -> list[str]:
    return [str(n) for n in step.extractor_.get_feature_names_out()]


def _log(values: np.ndarray) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if not (values > 0).all():
        raise InputError("representation 'log' needs positive features (e.g. band powers), got values <= 0")
    return np.log(values)


def _numeric(values: pd.Series) -> bool:
    return pd.api.types.is_numeric_dtype(values)


def _key(value):
    """A hashable condition value: floats as floats (NaN as None), anything else as str."""
    if isinstance(value, float | int | np.floating | np.integer) and not isinstance(value, bool):
        return None if math.isnan(float(value)) else float(value)
    return None if value is None else str(value)


def _describe(row: dict, columns: list[str]) -> str:
    return ", ".join(f"{c}={row[c]}" for c in columns)


def _reference_means(
    ref_features: np.ndarray,
    ref_cond: pd.DataFrame,
    cond: pd.DataFrame,
    columns: list[str],
    space=lambda v: v,
    tolerance: float = 0.0,
) -> np.ndarray:
    """Healthy reference feature vector for every record (rows of ``cond``), in ``space``: the mean of
    the reference records (linear) mapped by ``space``, interpolated there (see the module docstring)."""
    numeric = [c for c in columns if _numeric(ref_cond[c]) and _numeric(cond[c])]
    ref_rec = ref_cond["recording_id"].astype(str).to_numpy() if "recording_id" in ref_cond else None
    rec = cond["recording_id"].astype(str).to_numpy() if "recording_id" in cond else None
    keys = [tuple(_key(v) for v in values) for values in ref_cond[columns].itertuples(index=False, name=None)]
    groups: dict[tuple, list[int]] = {}
    for j, key in enumerate(keys):
        groups.setdefault(key, []).append(j)
    groups = {k: np.asarray(v) for k, v in groups.items()}

    def mean_at(idx: np.ndarray, own: str | None) -> np.ndarray:
        if own is not None and ref_rec is not None:
            others = idx[ref_rec[idx] != own]
            if others.size:
                idx = others
        return space(ref_features[idx].mean(axis=0))

    def same(a, b) -> bool:
        a, b = _key(a), _key(b)
        if isinstance(a, float) and isinstance(b, float):
            return math.isclose(a, b, rel_tol=SAME_CONDITION_RTOL, abs_tol=1e-12)
        return a == b

    # one answer per (condition, recording): the records of a recording share it
    conditions = cond[columns]
    codes = (
        conditions.groupby(columns, dropna=False, sort=False).ngroup().to_numpy()
        if columns
        else np.zeros(len(cond), dtype=np.int64)
    )
    recordings = pd.factorize(rec)[0] if rec is not None else np.zeros(len(cond), dtype=np.int64)
    pairs, first, inverse = np.unique(
        codes * (recordings.max(initial=0) + 1) + recordings, return_index=True, return_inverse=True
    )
    exact_of: dict[int, list[tuple]] = {}
    answers = np.empty((len(pairs), ref_features.shape[1]))
    rows = conditions.iloc[first].itertuples(index=False, name=None)
    for n, (i, values) in enumerate(zip(first, rows, strict=True)):
        own = None if rec is None else rec[i]
        row = dict(zip(columns, values, strict=True))
        if codes[i] not in exact_of:
            exact_of[codes[i]] = [
                k for k in groups if all(same(row[c], v) for c, v in zip(columns, k, strict=True))
            ]
        exact = exact_of[codes[i]]
        if exact:
            answers[n] = mean_at(np.concatenate([groups[k] for k in exact]), own)
        else:
            answers[n] = _interpolated(row, groups, columns, numeric, same, mean_at, own, tolerance)
    return answers[inverse.ravel()]


def _interpolated(row, groups, columns, numeric, same, mean_at, own, tolerance) -> np.ndarray:
    """Linear interpolation along the one numeric condition that differs, between the nearest references
    below and above, else the nearest one within ``tolerance`` (relative); ``InputError`` otherwise."""
    for axis in numeric:
        fixed = [c for c in columns if c != axis]
        line = [k for k in groups if all(same(row[c], k[columns.index(c)]) for c in fixed)]
        x = float(row[axis])
        below = [k for k in line if float(k[columns.index(axis)]) < x]
        above = [k for k in line if float(k[columns.index(axis)]) > x]
        if below and above:
            lo = max(below, key=lambda k: float(k[columns.index(axis)]))
            hi = min(above, key=lambda k: float(k[columns.index(axis)]))
            x0, x1 = float(lo[columns.index(axis)]), float(hi[columns.index(axis)])
            w = (x - x0) / (x1 - x0)
            return (1.0 - w) * mean_at(groups[lo], own) + w * mean_at(groups[hi], own)
        if line:
            nearest = min(line, key=lambda k: abs(float(k[columns.index(axis)]) - x))
            value = float(nearest[columns.index(axis)])
            if abs(value - x) <= tolerance * max(abs(value), abs(x)):
                return mean_at(groups[nearest], own)
    known = sorted({tuple(k) for k in groups}, key=str)
    raise MissingReferenceError(
        f"no healthy reference for condition {_describe(row, columns)}: references at "
        f"{[dict(zip(columns, k, strict=True)) for k in known][:6]}; give reference records at this "
        f"condition, on both sides of it along one numeric condition, or within {tolerance:.0%} of it"
    )
