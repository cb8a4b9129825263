"""The assessment model: a fitted pipeline from raw records to damage levels and what it was trained on.

:class:`AssessmentModel` is the product's prediction object: the fitted scikit-learn pipeline (its
feature step gearml's :class:`~gearml.features.FeatureExtractor`, alone, inside
:class:`~gearml.features.conditioned.ConditionAwareFeatures` or inside a tuned search) plus what it was
trained on: sampling rate, channels (the tachometer's among them), record length, levels and class
names, the operating conditions it needs per record (``condition_inputs``), whether it compares with
healthy reference records of the machine (``baseline="change"``) and its training envelope.
``predict`` checks the input (clear :class:`~gearml.errors.InputError` messages, never a prediction on
the wrong input) and hands ``conditions`` / ``reference`` to the pipeline by scikit-learn metadata
routing. Persisting and loading it is :mod:`gearml.tracking.export` / :mod:`gearml.tracking.loading`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from gearml.conditions import BASELINE_MODES
from gearml.errors import InputError, MissingConditionError, OutOfRangeError, UndefinedRecordsError

from .walk import find

#: Relative tolerance under which two sampling rates are the same (Hz).
FS_REL_TOL = 1e-6


def proba_column(label: str) -> str:
    return f"proba_{label}"


@dataclass(eq=False)
class AssessmentModel:
    """A fitted pipeline (raw records (n, n_channels * record_length) -> damage level; its features step is
    gearml's FeatureExtractor, alone or inside ConditionAwareFeatures, possibly inside a tuned search) and
    what it was trained on; see the module docstring.

    ``condition_inputs``: metadata columns the model needs per record at prediction (``("speed_rpm",)``;
    may be empty). ``baseline``: ``"none"`` or ``"change"`` (healthy reference records of the machine
    must be supplied). ``tachometer_channel``: the channel (one of ``channel_names``) carrying the
    tachometer pulses, or None. ``envelope``: the training data's
    :class:`~gearml.features.training_envelope.TrainingEnvelope`; records outside it are refused
    (None: a model saved without one, nothing checked).
    """

    pipeline: Any
    fs_hz: float
    channel_names: tuple[str, ...]
    record_length: int
    levels: tuple[int, ...]
    class_names: tuple[str, ...]
    condition_inputs: tuple[str, ...] = ()
    baseline: str = "none"
    tachometer_channel: str | None = None
    envelope: Any = None

    def __post_init__(self):
        try:
            self.fs_hz = float(self.fs_hz)
            self.channel_names = _names(self.channel_names, "channel_names")
            self.record_length = _integer(self.record_length, "record_length")
            self.levels = tuple(_integer(v, "levels") for v in self.levels)
            self.class_names = _names(self.class_names, "class_names")
            self.condition_inputs = _names(self.condition_inputs, "condition_inputs", allow_empty=True)
        except (TypeError, ValueError) as exc:
            raise InputError(str(exc)) from exc
        if not np.isfinite(self.fs_hz) or self.fs_hz <= 0:
            raise InputError(f"fs_hz must be a positive sampling rate in Hz, got {self.fs_hz}")
        if self.record_length < 2:
            raise InputError(f"record_length must be >= 2 samples, got {self.record_length}")
        if len(self.levels) != len(self.class_names) or len(set(self.levels)) != len(self.levels):
            raise InputError(
                f"levels {list(self.levels)} and class_names {list(self.class_names)} must be distinct and "
                "of equal length"
            )
        if self.baseline not in BASELINE_MODES:
            raise InputError(f"baseline must be one of {BASELINE_MODES}, got {self.baseline!r}")
        if self.tachometer_channel is not None and self.tachometer_channel not in self.channel_names:
            raise InputError(
                f"tachometer_channel {self.tachometer_channel!r} is not one of the channels "
                f"{list(self.channel_names)}"
            )
        if self.envelope is not None:
            from gearml.features.training_envelope import TrainingEnvelope

            if not isinstance(self.envelope, TrainingEnvelope):
                raise InputError(f"envelope must be a TrainingEnvelope, got {type(self.envelope).__name__}")
            if (
                self.envelope.channel_names != self.channel_names
                or self.envelope.tachometer_channel != self.tachometer_channel
                or not np.isclose(self.envelope.fs_hz, self.fs_hz, rtol=FS_REL_TOL, atol=0.0)
            ):
                raise InputError(
                    f"envelope of channels {list(self.envelope.channel_names)} at {self.envelope.fs_hz:g} Hz "
                    f"does not describe the model's records ({list(self.channel_names)} at {self.fs_hz:g} Hz)"
                )
        self._check_pipeline()

    def _check_pipeline(self) -> None:
        p = self.pipeline
        if not hasattr(p, "predict_proba") or not hasattr(p, "get_metadata_routing"):
            raise InputError(
                "pipeline must be a scikit-learn classifier pipeline with predict_proba, got "
                f"{type(p).__name__}"
            )
        from gearml.features import FeatureExtractor

        extractors = find(p, FeatureExtractor)
        if not extractors:
            raise InputError(
                "pipeline must take raw records: it holds no gearml FeatureExtractor (first step, inside "
                "ConditionAwareFeatures or inside a tuned search)"
            )
        for extractor in extractors:
            if not np.isclose(float(extractor.fs_hz), self.fs_hz, rtol=FS_REL_TOL, atol=0.0):
                raise InputError(
                    f"fs_hz {self.fs_hz:g} Hz differs from the pipeline's FeatureExtractor "
                    f"({extractor.fs_hz:g} Hz)"
                )
        needs = {"conditions": bool(self.condition_inputs), "reference": self.baseline == "change"}
        consumed = _consumed(p, [k for k, needed in needs.items() if needed])
        for key, needed in needs.items():
            if needed and key not in consumed:
                why = "condition_inputs" if key == "conditions" else "baseline"
                raise InputError(
                    f"the model needs {key} (its {why}) but no step of its pipeline requests {key!r} in "
                    "predict_proba (metadata routing)"
                )

    @property
    def n_channels(self) -> int:
        return len(self.channel_names)

    def probability_columns(self) -> list[str]:
        """The probability columns of :meth:`predict`'s table, one per class: ``proba_<label>``."""
        return [proba_column(c) for c in self.class_names]

    def conditions_read(self) -> tuple[str, ...]:
        """The ``conditions`` columns some step of the pipeline reads at prediction (``condition_inputs``
        among them); a condition given beyond these has no effect on the answer."""
        from gearml.features import FeatureExtractor
        from gearml.features.conditioned import ConditionAwareFeatures

        read = list(self.condition_inputs)
        for step in find(self.pipeline, (ConditionAwareFeatures, FeatureExtractor)):
            read += step.conditions_read()
        return tuple(dict.fromkeys(read))

    def info(self) -> dict[str, Any]:
        """What the model was trained on and needs (also stored in the MLmodel file)."""
        return {
            "fs_hz": self.fs_hz,
            "channel_names": list(self.channel_names),
            "n_channels": self.n_channels,
            "record_length": self.record_length,
            "levels": list(self.levels),
            "class_names": list(self.class_names),
            "condition_inputs": list(self.condition_inputs),
            "baseline": self.baseline,
            "tachometer_channel": self.tachometer_channel,
        }

    def check_fs(self, fs_hz: float | None) -> None:
        """:class:`InputError` unless ``fs_hz`` (Hz; None = not given) is the training rate."""
        if fs_hz is None:
            return
        fs_hz = float(fs_hz)
        if not (np.isfinite(fs_hz) and fs_hz > 0):
            raise InputError(f"fs_hz must be a positive finite sampling rate in Hz, got {fs_hz:g}")
        if not np.isclose(fs_hz, self.fs_hz, rtol=FS_REL_TOL, atol=0.0):
            raise InputError(
                f"fs_hz: the recording is sampled at {fs_hz:g} Hz but the model was trained at "
                f"{self.fs_hz:g} Hz; resample the recording to {self.fs_hz:g} Hz"
            )

    def check_input(self, records, fs_hz: float | None = None) -> np.ndarray:
        """Check rate, channel count, record length and finiteness; return records
        (n, n_channels * record_length). Accepts (n, n_channels, n_samples), the channel-major
        concatenation (n, n_channels * n_samples), or a DataFrame of either."""
        self.check_fs(fs_hz)
        x = _as_array(records, self.channel_names)
        n_ch, n_s = self.n_channels, self.record_length
        if x.ndim == 3:
            if x.shape[1] != n_ch:
                raise InputError(
                    f"records: {x.shape[1]} channels, the model expects {n_ch} "
                    f"({', '.join(self.channel_names)})"
                )
            if x.shape[2] != n_s:
                raise InputError(f"records: {x.shape[2]} samples per record, the model expects {n_s}")
            x = x.reshape(x.shape[0], n_ch * n_s)
        elif x.ndim == 2:
            if x.shape[1] != n_ch * n_s:
                raise InputError(
                    f"records: {x.shape[1]} values per record, the model expects n_channels * "
                    f"record_length = {n_ch} * {n_s} = {n_ch * n_s} "
                    f"(channels {', '.join(self.channel_names)})"
                )
        else:
            raise InputError(
                f"records must be 2-D or 3-D (n_records, n_channels, n_samples), got shape {x.shape}"
            )
        if len(x) == 0:
            raise InputError("records: no record given")
        if not np.all(np.isfinite(x)):
            bad = np.flatnonzero(~np.isfinite(x).all(axis=1))
            raise InputError(f"records: non-finite values (NaN or inf) in record(s) {bad[:10].tolist()}")
        return x

    def screen(self, x: np.ndarray, conditions=None, allow_out_of_range: bool = False) -> np.ndarray | None:
        """Check checked records ``x`` (and their ``conditions``) before they are assessed:
        :class:`~gearml.errors.UndefinedRecordsError` for a constant or all-zero vibration channel;
        :class:`~gearml.errors.OutOfRangeError` for records with a clipped channel or two channels of one
        signal (:func:`~.condition_checks.faulty_channels`), outside the training ``envelope``, or whose
        stated conditions or channel names the signal contradicts (:mod:`.condition_checks`), unless
        ``allow_out_of_range``. Returns the indices of the records outside (None without an envelope and
        nothing faulty)."""
        self._check_not_constant(x)
        from .condition_checks import faulty_channels
        from .condition_checks import outside as outside_envelope  # also the stated conditions vs signal

        records = x.reshape(len(x), self.n_channels, self.record_length)
        vibration = [c for c in self.channel_names if c != self.tachometer_channel]
        faulty = faulty_channels(records, self.channel_names, vibration)
        if self.envelope is None and not len(faulty):
            return None
        if self.envelope is not None:
            table = conditions if isinstance(conditions, pd.DataFrame) else None
            faulty = pd.concat([faulty, outside_envelope(self.envelope, x, table)], ignore_index=True)
        outside = faulty.drop_duplicates("record").sort_values("record", kind="stable")  # first reason each
        if len(outside) and not allow_out_of_range:
            first = outside.iloc[0]
            reason = str(first["reason"])
            records_out = outside["record"].astype(int).tolist()
            raise OutOfRangeError(
                f"records {records_out[:10]}{' ...' if len(records_out) > 10 else ''} lie outside the "
                f"training envelope (record {records_out[0]}: {reason}); pass allow_out_of_range=True (a "
                "parameter of the MLflow model too) to assess them anyway",
                records_out,
                str(first["what"]),
                reason,
            )
        return outside["record"].to_numpy(dtype=np.int64)

    def _check_not_constant(self, x: np.ndarray) -> None:
        """:class:`InputError` naming the records whose vibration channel is constant or all zero (the
        features' own test, :func:`gearml.features.indicators.degenerate_records`): their indicators are
        undefined (NaN), so no prediction is made on them. The tachometer channel has its own checks."""
        from gearml.features.indicators import degenerate_records

        records = x.reshape(len(x), self.n_channels, self.record_length)
        for i, channel in enumerate(self.channel_names):
            if channel == self.tachometer_channel:
                continue
            signal = records[:, i, :]
            constant, zero = degenerate_records(signal.std(axis=1), np.abs(signal).max(axis=1))
            if constant.any():
                bad = np.flatnonzero(constant)
                what = "all zero" if zero[bad].all() else "constant (σ = 0)"
                more = f" and {len(bad) - 10} more" if len(bad) > 10 else ""
                reason = f"channel {channel!r} is {what}: the vibration indicators are undefined on it"
                raise UndefinedRecordsError(
                    f"records: channel {channel!r} of record(s) {bad[:10].tolist()}{more} is {what}: the "
                    "vibration indicators are undefined on it; check the sensor and the recording (a "
                    "disconnected or saturated channel, a wrong column)",
                    bad.tolist(),
                    channel,
                    reason,
                )

    def _routed(self, n_records: int, conditions, reference) -> dict[str, Any]:
        """The metadata handed to the pipeline; :class:`InputError` naming what the model needs and lacks."""
        if self.condition_inputs:
            if conditions is None:
                raise MissingConditionError(
                    f"conditions: the model needs {list(self.condition_inputs)} per record; pass conditions "
                    "(a DataFrame with these columns, one row per record; with mlflow models predict, the "
                    "parameters of these names)",
                    self.condition_inputs,
                )
            if not isinstance(conditions, pd.DataFrame):
                raise InputError(f"conditions must be a pandas DataFrame, got {type(conditions).__name__}")
            missing = [c for c in self.condition_inputs if c not in conditions.columns]
            if missing:
                raise MissingConditionError(
                    f"conditions: the model needs {missing} per record, conditions has columns "
                    f"{list(conditions.columns)}",
                    tuple(missing),
                )
            if len(conditions) != n_records:
                raise InputError(f"conditions: {len(conditions)} rows for {n_records} records")
            empty = [c for c in self.condition_inputs if conditions[c].isna().any()]
            if empty:
                raise MissingConditionError(
                    f"conditions: missing values in {empty}; the model needs them for every record",
                    tuple(empty),
                )
        if self.baseline == "change" and reference is None:
            raise InputError(
                "reference: the model compares every record with healthy reference records of the same "
                "machine (baseline 'change'); pass reference"
            )
        given = {k: v for k, v in (("conditions", conditions), ("reference", reference)) if v is not None}
        if not given:
            return {}
        consumed = _consumed(self.pipeline, list(given))
        return {k: v for k, v in given.items() if k in consumed}

    def predict(
        self,
        records,
        *,
        conditions=None,
        reference=None,
        fs_hz: float | None = None,
        allow_out_of_range: bool = False,
        interpolate_baseline: bool = False,
        index: bool = True,
    ) -> pd.DataFrame:
        """Label (str), damage level (int) and class probabilities (``proba_<label>``) per record; for a
        model with a damage index (component signatures against the healthy baseline) given ``reference``,
        also its columns (:meth:`damage_index`: ``damage_index``, ``healthy_band``, ``index_state``,
        ``severity``, ``damaged_component``, ``moved_components``, ``baseline``).

        ``conditions``: DataFrame, one row per record (columns such as ``speed_rpm``, ``load_nm``,
        ``load_class``, ``recording_id``), required when the model has ``condition_inputs``;
        ``reference``: healthy reference records of the machine, passed through as given, required for
        ``baseline="change"``. Both reach the pipeline by metadata routing (inputs no step requests are
        not passed). ``fs_hz``: the records' rate, checked against the training rate. Records outside
        the training ``envelope`` raise :class:`~gearml.errors.OutOfRangeError`; with
        ``allow_out_of_range`` they are assessed and the column ``in_training_range`` says which.
        ``interpolate_baseline``: a record whose condition has no reference is compared with references
        interpolated between neighbouring conditions (marked in ``baseline``) instead of being refused
        (the distances from the healthy baseline; other baseline representations interpolate anyway).
        ``index=False``: no damage index columns (the caller computes the index itself).
        """
        import sklearn

        x = self.check_input(records, fs_hz)
        outside = self.screen(x, conditions, allow_out_of_range)
        routed = self._routed(len(x), conditions, reference)
        with (
            sklearn.config_context(enable_metadata_routing=True),
            _baseline_match(self, interpolate_baseline),
        ):
            raw = np.asarray(self.pipeline.predict_proba(x, **routed), dtype=float)
        classes = [int(c) for c in np.asarray(self.pipeline.classes_).tolist()]
        unknown = sorted(set(classes) - set(self.levels))
        if unknown:
            raise InputError(
                f"the pipeline predicts levels {unknown} not among the model's {list(self.levels)}"
            )
        proba = np.zeros((len(x), len(self.levels)))
        for j, c in enumerate(classes):
            proba[:, self.levels.index(c)] = raw[:, j]
        pred = np.asarray(self.levels, dtype=np.int64)[np.argmax(proba, axis=1)]
        names = dict(zip(self.levels, self.class_names, strict=True))
        out = pd.DataFrame({"label": [names[int(v)] for v in pred], "damage_level": pred})
        for j, name in enumerate(self.class_names):
            out[proba_column(name)] = proba[:, j]
        if allow_out_of_range and outside is not None:
            out["in_training_range"] = ~np.isin(np.arange(len(x)), outside)
        if index and reference is not None and self.has_damage_index():
            found = self.damage_index(
                x, conditions=conditions, reference=reference, interpolate_baseline=interpolate_baseline
            )
            out = pd.concat([out, found.to_dataframe()], axis=1)
        return out

    # -- the damage index ------------------------------------------------------------------------------
    def has_damage_index(self) -> bool:
        """Whether the model's features are component signatures against the healthy baseline (so it has a
        damage index: :mod:`gearml.learning.damage_index`)."""
        from .damage_index import index_features_step

        return index_features_step(self.pipeline) is not None

    def damage_index(
        self, records, *, conditions=None, reference=None, thresholds=None, interpolate_baseline=False
    ):
        """The :class:`~gearml.learning.damage_index.DamageIndex` of checked records against ``reference``
        (the machine's healthy records), with the shipped thresholds unless ``thresholds`` is given."""
        from .damage_index import damage_index

        if reference is None:
            raise InputError(
                "the damage index compares records with healthy reference records: pass reference"
            )
        x = self.check_input(records)
        with _baseline_match(self, interpolate_baseline):
            return damage_index(self.pipeline, x, conditions, reference, thresholds)


class _baseline_match:
    """Context: the model's healthy-distance steps interpolate a missing condition's baseline (marked)."""

    def __init__(self, model: AssessmentModel, interpolate: bool):
        from gearml.features.conditioned import ConditionAwareFeatures

        self.steps = find(model.pipeline, ConditionAwareFeatures) if interpolate else []
        self.before = []

    def __enter__(self):
        for step in self.steps:
            self.before.append(getattr(step, "baseline_match", "same"))
            step.baseline_match = "interpolate"
        return self

    def __exit__(self, *exc):
        for step, value in zip(self.steps, self.before, strict=True):
            step.baseline_match = value
        return False


def _names(values, what: str, allow_empty: bool = False) -> tuple[str, ...]:
    if isinstance(values, str) or not isinstance(values, Sequence | np.ndarray):
        raise TypeError(f"{what} must be a list of names, got {values!r}")
    names = tuple(values)
    if not all(isinstance(v, str) and v for v in names):
        raise TypeError(f"{what} must be non-empty strings, got {list(names)}")
    if (not names and not allow_empty) or len(set(names)) != len(names):
        raise TypeError(
            f"{what} must be distinct names{'' if allow_empty else ' (at least one)'}, got {names}"
        )
    return names


def _integer(value, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"{what} must be integers, got {value!r}")
    return int(value)


def _consumed(pipeline, keys: list[str]) -> set[str]:
    """The metadata among ``keys`` that some step of ``pipeline`` requests in ``predict_proba``."""
    import sklearn

    if not keys:
        return set()
    with sklearn.config_context(enable_metadata_routing=True):
        return set(pipeline.get_metadata_routing().consumes("predict_proba", keys))


def _as_array(records, channel_names: Sequence[str]) -> np.ndarray:
    """Records as a float ndarray: arrays as they are; a DataFrame with one column per channel whose
    cells are sample arrays -> (n, n_channels, n_samples); a numeric DataFrame -> its values."""
    if isinstance(records, dict):
        if set(records) >= set(channel_names) and all(np.ndim(records[c]) >= 1 for c in channel_names):
            return np.stack([np.asarray(records[c], dtype=float) for c in channel_names], axis=-2)
        records = pd.DataFrame(records)
    try:
        if isinstance(records, pd.DataFrame):
            if len(records) and records.dtypes.eq(object).any():
                cols = [c for c in channel_names if c in records.columns]
                if len(cols) != len(records.columns) or not cols:
                    raise InputError(
                        f"records: DataFrame columns {list(records.columns)}; expected one column per "
                        f"channel {list(channel_names)} holding sample arrays"
                    )
                return np.stack(
                    [np.stack([np.asarray(v, dtype=float) for v in records[c]]) for c in cols], axis=1
                )
            return records.to_numpy(dtype=float)
        return np.asarray(records, dtype=float)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(f"records: not an array of numbers ({exc})") from exc
