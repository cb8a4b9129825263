"""The exported damage assessment model: persisted without pickle, loaded without running its files.

:class:`AssessmentModel` is the fitted scikit-learn pipeline from raw records to damage levels (its
features step is gearml's :class:`~gearml.features.FeatureExtractor`) plus what it was trained on: sampling
rate, channels, record length, levels and class names, the operating conditions it needs per record
(``condition_inputs``) and whether it compares with healthy reference records of the machine
(``baseline="change"``). ``predict`` checks the input (clear :class:`~gearml.errors.InputError`
messages, never a prediction on the wrong input) and hands ``conditions`` / ``reference`` to the pipeline
by scikit-learn metadata routing.

Persistence (:func:`save_model`, :func:`log_model`) writes an MLflow model folder whose pyfunc flavour
names this module as ``loader_module`` and whose data folder holds the pipeline as a skops file
(``pipeline.skops``) and the model's attributes as JSON (``model.json``); nothing is pickled.
:func:`load_model` resolves a model URI or folder, checks the folder is a gearml model before reading
anything else (:func:`check_model_folder`), and loads the skops file accepting only the types of
:data:`TRUSTED_TYPES` besides skops' own defaults. MLflow (``mlflow models predict``,
``mlflow.pyfunc.load_model``) enters through :func:`_load_pyfunc`, which loads the same files the same way.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

import numpy as np
import pandas as pd

from gearml.errors import InputError, MissingConditionError, OutOfRangeError, UndefinedRecordsError, quoted
from gearml.paths import resolved

LOADER_MODULE = "gearml.tracking.export"
METADATA_KEY = "gearml"
DATA_SUBDIR = "gearml"  # the pyfunc data folder: <model folder>/data/gearml
PIPELINE_FILE = "pipeline.skops"
ATTRIBUTES_FILE = "model.json"
FORMAT_VERSION = 1
BASELINE_MODES = ("none", "change")
FS_REL_TOL = 1e-6

#: Size limits of a model folder's files, checked before they are parsed (bytes). The largest model
#: exported so far (an ensemble of tuned random forests, 2046 zip members) has an MLmodel of 2.1 kB, a
#: model.json of 0.5 kB and a pipeline.skops of 23 MB (22.8 MB unpacked, schema.json 16.3 MB): the limits
#: leave 500x, 2000x, 11x and 4x of room.
MAX_MLMODEL_BYTES = 1 << 20  # 1 MiB
MAX_ATTRIBUTES_BYTES = 1 << 20  # 1 MiB
MAX_PIPELINE_BYTES = 256 << 20  # 256 MiB: pipeline.skops on disk and the sum of its unpacked members
MAX_SCHEMA_BYTES = 64 << 20  # 64 MiB: its schema.json (parsed as JSON twice: types check, then load)
#: 4 MiB: its zip directory (zipfile builds an object per member: 300,000 empty members, 15 MB of
#: directory, cost 3.8 s and 160 MB to open; the largest model's directory is 133 kB for 2046 members)
MAX_ZIP_DIRECTORY_BYTES = 4 << 20

#: The model sources load_model takes besides a folder (anything else is refused before MLflow sees it).
MODEL_URI_SCHEMES = ("file", "runs", "models")

#: Types a gearml pipeline file may hold beyond skops' defaults (builtins, numpy arrays and dtypes).
#: Every entry is used by some model of ``gearml.learning.make_model`` / ``make_tuned_model`` / the
#: experiment's ensembles, and tests/test_export.py asserts that the union of the types the saved models
#: need is exactly this list, so a new class fails that test instead of silently failing to load. Add a
#: type only if constructing it from stored attributes cannot run code.
TRUSTED_TYPES: tuple[str, ...] = (
    # gearml's estimators and their parameter objects (plain attributes; __setstate__ at most rebuilds
    # the MLP's torch network from numpy weights)
    "gearml.features.transformer.FeatureExtractor",
    "gearml.features.conditioned.ConditionAwareFeatures",
    "gearml.features.classical.GearSpec",
    "gearml.learning.ranking.RankingSelector",
    "gearml.learning.kfda.KernelFisherDiscriminant",
    "gearml.learning.mlp.TorchMLPClassifier",
    "gearml.learning.baselines.GroupedGridSearch",
    "gearml.learning.ensemble.SoftVoteClassifier",
    # the scikit-learn estimators of gearml's pipelines (skops is imported without its list of every
    # scikit-learn estimator, see _skops_io, so each one a pipeline holds is listed here)
    "sklearn.pipeline.Pipeline",
    "sklearn.preprocessing._data.StandardScaler",
    "sklearn.discriminant_analysis.LinearDiscriminantAnalysis",
    "sklearn.linear_model._logistic.LogisticRegression",
    "sklearn.ensemble._forest.RandomForestClassifier",
    "sklearn.tree._classes.DecisionTreeClassifier",
    "sklearn.neighbors._classification.KNeighborsClassifier",
    "sklearn.svm._classes.SVC",
    "sklearn.calibration.CalibratedClassifierCV",
    "sklearn.decomposition._kernel_pca.KernelPCA",
    "sklearn.preprocessing._data.KernelCenterer",  # kpca_lda: KernelPCA's fitted centerer
    # scikit-learn internals of fitted models
    "sklearn.calibration._CalibratedClassifier",  # svm: CalibratedClassifierCV's fitted calibrators
    "sklearn.calibration._SigmoidCalibration",
    "sklearn.tree._tree.Tree",  # random_forest: the trees' node arrays
    "sklearn.neighbors._kd_tree.KDTree",  # knn: the neighbour index and its metric
    "sklearn.metrics._dist_metrics.EuclideanDistance64",
)

#: MLflow parameter type of a condition input (``mlflow models predict`` passes scalar conditions as
#: parameters applying to every record of the request); names not listed are strings.
CONDITION_PARAM_TYPES: dict[str, str] = {
    "speed_rpm": "double",
    "speed_hz": "double",
    "load_nm": "double",
    "load_percent": "double",
    "load_class": "string",
    "recording_id": "string",
    "run": "long",
}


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
        extractors = _feature_extractors(p)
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

    def conditions_read(self) -> tuple[str, ...]:
        """The ``conditions`` columns some step of the pipeline reads at prediction (``condition_inputs``
        among them); a condition given beyond these has no effect on the answer."""
        read = list(self.condition_inputs)
        for step in _condition_readers(self.pipeline):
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
        :class:`~gearml.errors.OutOfRangeError` for records outside the training ``envelope`` unless
        ``allow_out_of_range``. Returns the indices of the records outside (None without an envelope)."""
        self._check_not_constant(x)
        if self.envelope is None:
            return None
        outside = self.envelope.outside(x, conditions if isinstance(conditions, pd.DataFrame) else None)
        if len(outside) and not allow_out_of_range:
            first = outside.iloc[0]
            reason = (
                f"{first['what']} = {first['value']:.4g} where the training data allow "
                f"[{first['lowest']:.4g}, {first['highest']:.4g}]"
            )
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
    ) -> pd.DataFrame:
        """Label (str), damage level (int) and class probabilities (``proba_<label>``) per record.

        ``conditions``: DataFrame, one row per record (columns such as ``speed_rpm``, ``load_nm``,
        ``load_class``, ``recording_id``), required when the model has ``condition_inputs``;
        ``reference``: healthy reference records of the machine, passed through as given, required for
        ``baseline="change"``. Both reach the pipeline by metadata routing (inputs no step requests are
        not passed). ``fs_hz``: the records' rate, checked against the training rate. Records outside
        the training ``envelope`` raise :class:`~gearml.errors.OutOfRangeError`; with
        ``allow_out_of_range`` they are assessed and the column ``in_training_range`` says which.
        """
        import sklearn

        x = self.check_input(records, fs_hz)
        outside = self.screen(x, conditions, allow_out_of_range)
        routed = self._routed(len(x), conditions, reference)
        with sklearn.config_context(enable_metadata_routing=True):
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
        return out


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


def _feature_extractors(estimator) -> list:
    """The gearml FeatureExtractors in ``estimator`` (itself, its nested parameters, a fitted search's
    best estimator)."""
    from gearml.features import FeatureExtractor

    return _steps_of(estimator, (FeatureExtractor,))


def _condition_readers(estimator) -> list:
    """The outermost gearml feature steps in ``estimator`` that read ``conditions`` (ConditionAwareFeatures,
    a FeatureExtractor outside one)."""
    from gearml.features import FeatureExtractor
    from gearml.features.conditioned import ConditionAwareFeatures

    return _steps_of(estimator, (ConditionAwareFeatures, FeatureExtractor))


def _steps_of(estimator, types: tuple[type, ...]) -> list:
    """The estimators of ``types`` in ``estimator`` (itself, its parameters level by level, a fitted
    search's best estimator in place of its candidates, a fitted ensemble's members in place of their
    templates), not looking inside those found."""
    found, stack = [], [estimator]
    while stack:
        est = stack.pop()
        if isinstance(est, types):
            found.append(est)
            continue
        if hasattr(est, "best_estimator_"):  # fitted search: what predicts is the refitted best candidate
            stack.append(est.best_estimator_)
            continue
        if hasattr(est, "estimators_"):  # fitted ensemble: its fitted members, not their templates
            nested = list(est.estimators_)
        else:  # one level at a time: deep parameters would list a search's unfitted template too
            nested = list(est.get_params(deep=False).values()) if hasattr(est, "get_params") else []
            nested += [est.extractor_] if hasattr(est, "extractor_") else []
        for value in list(nested):  # a pipeline's steps, an ensemble's (name, estimator) pairs
            if isinstance(value, list):
                nested += [v[1] if isinstance(v, tuple) and len(v) == 2 else v for v in value]
        stack += [v for v in nested if hasattr(v, "get_params")]
    return found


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


# ----------------------------------------------------------------------------------------------------------
# MLflow model folder


def model_signature(model: AssessmentModel):
    """A float64 tensor (n_records, n_channels, n_samples) in, label / level / probabilities out;
    parameter ``fs_hz`` (default: the training rate), ``allow_out_of_range`` (default false: records
    outside the training envelope are refused) and one parameter per condition input (no default: a
    model needing it refuses a request without it). Dimensions are open (-1) so the model's own
    checks give the error messages."""
    from mlflow.models import ModelSignature
    from mlflow.types.schema import ColSpec, ParamSchema, ParamSpec, Schema, TensorSpec

    outputs = [ColSpec("string", "label"), ColSpec("long", "damage_level")]
    outputs += [ColSpec("double", proba_column(c)) for c in model.class_names]
    params = [ParamSpec("fs_hz", "double", model.fs_hz), ParamSpec("allow_out_of_range", "boolean", False)]
    params += [ParamSpec(c, CONDITION_PARAM_TYPES.get(c, "string"), None) for c in model.condition_inputs]
    return ModelSignature(
        inputs=Schema([TensorSpec(np.dtype("float64"), (-1, -1, -1))]),
        outputs=Schema(outputs),
        params=ParamSchema(params),
    )


def _pip_requirements() -> list[str]:
    """Explicit requirements (skips MLflow's requirement inference, which loads the model)."""
    from importlib.metadata import PackageNotFoundError, version

    reqs = []
    for pkg in ("mlflow", "numpy", "pandas", "scikit-learn", "scipy", "skops", "torch", "gearml"):
        try:
            reqs.append(f"{pkg}=={version(pkg)}")
        except PackageNotFoundError:
            continue
    return reqs


def _write_data(model: AssessmentModel, folder: Path) -> Path:
    """``folder`` (created) with the pipeline as a skops file and the attributes as JSON; refuses a
    pipeline the loader would not accept."""
    skops_io = _skops_io()

    folder.mkdir(parents=True)
    pipeline_file = folder / PIPELINE_FILE
    try:
        skops_io.dump(model.pipeline, pipeline_file)
    except RecursionError as exc:
        raise InputError(
            "cannot export the pipeline with skops: an estimator refers back to itself, typically a metadata "
            "request set on the instance (set_*_request); declare requests on the class instead "
            "(__metadata_request__<method> = {...})"
        ) from exc
    except Exception as exc:  # skops refuses a type it cannot store: name the attribute holding it
        where = _unpersistable(model.pipeline, type(model.pipeline).__name__)
        raise InputError(
            f"cannot export the pipeline with skops: {where or 'an attribute'} cannot be stored ({exc}); "
            "fitted attributes must be numbers, strings, numpy arrays, lists/dicts of them or estimators"
        ) from exc
    untrusted = sorted(set(skops_io.get_untrusted_types(file=pipeline_file)) - set(TRUSTED_TYPES))
    if untrusted:
        raise InputError(
            f"cannot export the pipeline: it holds types load_model does not trust ({', '.join(untrusted)}); "
            "add them to gearml.tracking.export.TRUSTED_TYPES only if loading them cannot run code"
        )
    attributes = {"format": FORMAT_VERSION, "pipeline": PIPELINE_FILE, **model.info()}
    attributes["envelope"] = None if model.envelope is None else model.envelope.to_dict()
    (folder / ATTRIBUTES_FILE).write_text(json.dumps(attributes, indent=2) + "\n", encoding="utf-8")
    return folder


def _unpersistable(obj, path: str, depth: int = 0) -> str | None:
    """The first attribute path below ``obj`` that skops cannot store (for the error message)."""
    from sklearn.base import BaseEstimator

    skops_io = _skops_io()

    if depth > 12:
        return None
    children: list[tuple[str, Any]] = []
    if isinstance(obj, BaseEstimator):
        children = [(f"{path}.{k}", v) for k, v in vars(obj).items()]
    elif isinstance(obj, list | tuple):
        children = [(f"{path}[{i}]", v) for i, v in enumerate(obj)]
    elif isinstance(obj, dict):
        children = [(f"{path}[{k!r}]", v) for k, v in obj.items()]
    for child_path, child in children:
        found = _unpersistable(child, child_path, depth + 1)
        if found:
            return found
    if children:
        return None
    try:
        skops_io.dumps(obj)
    except Exception:
        return f"{path} ({type(obj).__name__})"
    return None


def _mlflow_kwargs(model: AssessmentModel, data: Path, input_example) -> dict[str, Any]:
    example = input_example
    if example is not None:
        example = model.check_input(example).reshape(-1, model.n_channels, model.record_length)
    return {
        "loader_module": LOADER_MODULE,
        "data_path": str(data),
        "signature": model_signature(model),
        "input_example": example,
        "pip_requirements": _pip_requirements(),
        "metadata": {METADATA_KEY: model.info()},
    }


def save_model(model: AssessmentModel, folder: str | os.PathLike, input_example=None) -> Path:
    """Write ``model`` as an MLflow model folder (servable with ``mlflow models predict``); the folder
    must not exist (or be empty). Written next to it and renamed: nothing is left on failure."""
    import mlflow.pyfunc

    folder = Path(folder)
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise FileExistsError(f"{folder}: exists; save_model writes a new model folder")
    folder.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".partial-{folder.name}-", dir=folder.parent) as tmp:
        data = _write_data(model, Path(tmp) / "staging" / DATA_SUBDIR)
        staged = Path(tmp) / "model"
        mlflow.pyfunc.save_model(path=str(staged), **_mlflow_kwargs(model, data, input_example))
        if folder.exists():
            folder.rmdir()
        os.replace(staged, folder)
    return folder


def log_model(model: AssessmentModel, name: str = "model", input_example=None):
    """Log ``model`` as the MLflow model ``name`` of the active run; returns MLflow's ``ModelInfo``."""
    import mlflow.pyfunc

    with tempfile.TemporaryDirectory(prefix="gearml-export-") as tmp:
        data = _write_data(model, Path(tmp) / DATA_SUBDIR)
        return mlflow.pyfunc.log_model(name=name, **_mlflow_kwargs(model, data, input_example))


# ----------------------------------------------------------------------------------------------------------
# loading


def check_model_folder(folder: str | os.PathLike) -> Path:
    """The data folder of the gearml model folder ``folder``, checked without reading anything executable:
    an ``MLmodel`` file (YAML of at most :data:`MAX_MLMODEL_BYTES`, read with ``yaml.safe_load``) whose
    python_function flavour loads with ``gearml.tracking.export``, ships no code and whose data folder
    holds the pipeline and attribute files. MLmodel and the data folder must lie inside ``folder``, the
    data files inside the data folder (a symbolic link pointing out is refused). Otherwise
    :class:`InputError` "not a gearml model folder (...)"."""
    import yaml

    folder = Path(folder)

    def refuse(reason: str):
        raise InputError(f"{folder}: not a gearml model folder ({reason})")

    root = resolved(folder)
    if root is None:
        refuse("its path cannot be resolved (a symbolic link loop?)")
    mlmodel = folder / "MLmodel"
    if not mlmodel.is_file():
        refuse("no MLmodel file")
    outside = _outside(mlmodel, root)
    if outside:
        refuse(f"MLmodel {outside} the model folder")
    text = _read_capped(mlmodel, MAX_MLMODEL_BYTES)
    if text is None:
        refuse(f"MLmodel is larger than {MAX_MLMODEL_BYTES >> 20} MiB (MAX_MLMODEL_BYTES)")
    try:
        meta = yaml.safe_load(text.decode("utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        refuse(f"MLmodel is not YAML: {_first_line(exc)}")
    flavors = meta.get("flavors") if isinstance(meta, dict) else None
    conf = flavors.get("python_function") if isinstance(flavors, dict) else None
    if not isinstance(conf, dict):
        refuse("MLmodel has no python_function flavour")
    loader = conf.get("loader_module")
    if not isinstance(loader, str):  # never format a YAML structure: aliases can make it huge
        refuse(
            f"its python_function flavour's loader_module is a {type(loader).__name__}, not {LOADER_MODULE}"
        )
    if loader != LOADER_MODULE:
        pickled = f", a pickled python_model {quoted(conf['python_model'])}" if "python_model" in conf else ""
        refuse(f"its python_function flavour loads with {quoted(loader)}{pickled}, not {LOADER_MODULE}")
    if conf.get("code"):
        refuse(f"its python_function flavour ships code ({quoted(conf['code'])}) that MLflow would import")
    data = conf.get("data")
    if not isinstance(data, str) or not data:
        refuse("its python_function flavour names no data folder")
    data_dir = resolved(folder / data)
    if data_dir is None or root not in data_dir.parents:
        where = "it cannot be resolved" if data_dir is None else f"it resolves to {_clip(str(data_dir))}"
        refuse(f"its data folder {quoted(data)} is outside the model folder ({where})")
    for name in (PIPELINE_FILE, ATTRIBUTES_FILE):
        if not (data_dir / name).is_file():
            refuse(f"no {_clip(data)}/{name}")
        outside = _outside(data_dir / name, data_dir)
        if outside:
            refuse(f"{_clip(data)}/{name} {outside} its data folder")
    return data_dir


def _clip(text: str, limit: int = 120) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _first_line(exc: BaseException, limit: int = 300) -> str:
    """The first line of an exception's message, at most ``limit`` characters (it may quote a file)."""
    lines = str(exc).strip().splitlines()
    return _clip(lines[0] if lines else type(exc).__name__, limit)


def _outside(path: Path, root: Path) -> str | None:
    """Why ``path`` is not a file inside the resolved folder ``root`` (completed by "... the <root>
    folder"), None if it is one."""
    target = resolved(path)
    if target is None:
        return "is a symbolic link that cannot be resolved, not a file in"
    if root not in target.parents:
        return f"is a symbolic link to {target}, outside"
    return None


def _read_capped(path: Path, limit: int) -> bytes | None:
    """The bytes of ``path``, or None if it holds more than ``limit`` (never reads further)."""
    with path.open("rb") as f:
        content = f.read(limit + 1)
    return None if len(content) > limit else content


def _read_attributes(path: Path, source: str) -> dict[str, Any]:
    fields = (
        "fs_hz",
        "channel_names",
        "record_length",
        "levels",
        "class_names",
        "condition_inputs",
        "baseline",
        "tachometer_channel",
    )
    content = _read_capped(path, MAX_ATTRIBUTES_BYTES)
    if content is None:
        raise InputError(
            f"{source}: {ATTRIBUTES_FILE} is larger than {MAX_ATTRIBUTES_BYTES >> 20} MiB "
            "(MAX_ATTRIBUTES_BYTES); not a gearml model file"
        )
    try:
        attributes = json.loads(content.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{source}: {ATTRIBUTES_FILE} is not JSON ({_first_line(exc)})") from exc
    if not isinstance(attributes, dict) or attributes.get("format") != FORMAT_VERSION:
        found = attributes.get("format") if isinstance(attributes, dict) else None
        raise InputError(
            f"{source}: {ATTRIBUTES_FILE} is not gearml model format {FORMAT_VERSION} ({quoted(found)})"
        )
    missing = [f for f in fields if f not in attributes]
    if missing:
        raise InputError(f"{source}: {ATTRIBUTES_FILE} lacks {missing}")
    envelope = attributes.get("envelope")  # None in a folder saved without one
    if envelope is not None:
        from gearml.features.training_envelope import TrainingEnvelope

        if not isinstance(envelope, dict):
            raise InputError(f"{source}: {ATTRIBUTES_FILE} envelope is not a table")
        try:
            envelope = TrainingEnvelope.from_dict(envelope)
        except InputError as exc:
            raise InputError(f"{source}: {ATTRIBUTES_FILE} {exc}") from exc
    return {**{f: attributes[f] for f in fields}, "envelope": envelope}


def _check_pipeline_file(path: Path, source: str) -> None:
    """:class:`InputError` unless ``path`` is a zip file of at most :data:`MAX_PIPELINE_BYTES` (on disk
    and unpacked) with a directory of at most :data:`MAX_ZIP_DIRECTORY_BYTES` and a ``schema.json`` of at
    most :data:`MAX_SCHEMA_BYTES`, read from the zip's directory before skops unpacks anything (Python's
    zipfile never returns more than a member's stated size)."""

    def too_large(what: str, size: int, limit: int, name: str):
        raise InputError(
            f"{source}: {PIPELINE_FILE} {what} {size / 2**20:.1f} MiB, more than a gearml model may have "
            f"({limit >> 20} MiB, gearml.tracking.export.{name}); refusing to read it"
        )

    size = path.stat().st_size
    if size > MAX_PIPELINE_BYTES:
        too_large("is", size, MAX_PIPELINE_BYTES, "MAX_PIPELINE_BYTES")
    end_record = getattr(zipfile, "_EndRecData", None)  # zipfile's own (private) end-record reader
    end = None
    if end_record is not None:  # another Python without it: the on-disk limit above still holds
        with path.open("rb") as f:
            end = end_record(f)  # None: not a zip file (ZipFile says so below)
    directory = 0 if end is None else end[zipfile._ECD_SIZE]
    if directory > MAX_ZIP_DIRECTORY_BYTES:
        too_large("has a zip directory of", directory, MAX_ZIP_DIRECTORY_BYTES, "MAX_ZIP_DIRECTORY_BYTES")
    try:
        with zipfile.ZipFile(path) as archive:
            members = archive.infolist()
            schema = archive.getinfo("schema.json")
    except (zipfile.BadZipFile, KeyError, OSError, ValueError) as exc:
        raise InputError(
            f"{source}: {PIPELINE_FILE} is not a readable skops file ({_first_line(exc)})"
        ) from exc
    unpacked = sum(m.file_size for m in members)
    if unpacked > MAX_PIPELINE_BYTES:
        too_large("unpacks to", unpacked, MAX_PIPELINE_BYTES, "MAX_PIPELINE_BYTES")
    if schema.file_size > MAX_SCHEMA_BYTES:
        too_large("has a schema.json of", schema.file_size, MAX_SCHEMA_BYTES, "MAX_SCHEMA_BYTES")


def _skops_io():
    """``skops.io``, imported without building its default list of every scikit-learn estimator (that
    walk imports all of scikit-learn, torch included: about 3.5 s of every prediction's start-up).
    The estimators gearml's pipelines hold are in :data:`TRUSTED_TYPES` instead."""
    import sys

    if "skops.io" in sys.modules:
        return sys.modules["skops.io"]
    import sklearn.utils

    walk = sklearn.utils.all_estimators
    sklearn.utils.all_estimators = lambda *args, **kwargs: []
    try:
        import skops.io
    finally:
        sklearn.utils.all_estimators = walk
    return skops.io


def _load_data(data_dir: Path, source: str) -> AssessmentModel:
    """The model in a checked data folder: attributes from JSON, the pipeline from skops with
    :data:`TRUSTED_TYPES` (a file holding any other type is refused before anything is constructed)."""
    skops_io = _skops_io()
    root = resolved(data_dir)
    for name in (ATTRIBUTES_FILE, PIPELINE_FILE):  # again here: MLflow's entry point comes without a check
        path = data_dir / name
        if not path.is_file():
            raise InputError(f"{source}: no {name} in the model's data folder {data_dir}")
        outside = None if root is None else _outside(path, root)
        if root is None or outside:
            raise InputError(f"{source}: {name} {outside or 'cannot be resolved in'} its data folder")
    attributes = _read_attributes(data_dir / ATTRIBUTES_FILE, source)
    pipeline_file = data_dir / PIPELINE_FILE
    _check_pipeline_file(pipeline_file, source)
    try:  # reads the file's schema only; constructs nothing
        untrusted = sorted(set(skops_io.get_untrusted_types(file=pipeline_file)) - set(TRUSTED_TYPES))
    except Exception as exc:  # a damaged or crafted file: whatever it raises is a refusal
        raise InputError(
            f"{source}: {PIPELINE_FILE} is not a readable skops file ({_first_line(exc)})"
        ) from exc
    if untrusted:
        raise InputError(
            f"{source}: {PIPELINE_FILE} holds types gearml does not trust ({', '.join(untrusted)}); refusing "
            "to load it"
        )
    try:
        pipeline = skops_io.load(pipeline_file, trusted=list(TRUSTED_TYPES))
    except Exception as exc:
        raise InputError(
            f"{source}: cannot load {PIPELINE_FILE} ({type(exc).__name__}: {_first_line(exc)})"
        ) from exc
    try:
        return AssessmentModel(pipeline=pipeline, **attributes)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{source}: {exc}") from exc


def load_model(uri_or_folder: str | os.PathLike, *, tracking_uri: str | None = None) -> AssessmentModel:
    """Load an exported model from a folder, a ``file:`` URI of a local folder or an MLflow URI
    (``models:/name@alias``, ``models:/name/<version>``, ``models:/m-...``, ``runs:/<id>/model``); any other
    scheme (``http:``, ``s3:``, ...) is refused before MLflow sees it, as is a ``..`` in a URI's path.

    URIs are downloaded to a temporary folder (artifact download: no code runs); ``models:`` and ``runs:``
    URIs need an existing tracking store (``tracking_uri``, else ``$MLFLOW_TRACKING_URI``, else the
    default; never created: :func:`gearml.tracking.store.open_store`). The folder is checked with
    :func:`check_model_folder` before anything else is read, then loaded without pickle.
    """
    source = str(uri_or_folder)
    path = Path(source)
    if path.is_dir():
        return _load_data(check_model_folder(path), source)
    parsed = urlparse(source)
    scheme = parsed.scheme
    if len(scheme) == 1:  # a drive letter: a local path
        scheme = ""
    if scheme and scheme not in MODEL_URI_SCHEMES:
        raise InputError(
            f"model {source}: not a model folder, and gearml does not load models from {scheme}: URIs; "
            f"pass {_ACCEPTED}"
        )
    if scheme == "file":
        if parsed.netloc not in ("", "localhost"):
            raise InputError(
                f"model {source}: a file: URI on another host ({parsed.netloc}); pass a local folder "
                "(file:/path or file:///path)"
            )
        path = Path(unquote(parsed.path))
        if path.is_dir():
            return _load_data(check_model_folder(path), source)
    if scheme in ("", "file"):
        if path.exists():
            raise InputError(f"model {source}: a file, not a model folder (pass the folder holding MLmodel)")
        raise FileNotFoundError(f"model {source}: no such model folder")
    if ".." in (unquote(segment) for segment in parsed.path.split("/")):
        raise InputError(f"model {source}: '..' in the URI's path; name the model itself ({_ACCEPTED})")
    return _download_and_load(source, scheme, tracking_uri)


_ACCEPTED = (
    "a model folder, file:<folder>, runs:/<run id>/<model name>, models:/<name>@<alias>, "
    "models:/<name>/<version> or models:/<model id>"
)


def _registered_in_place(source: str, tracking_uri: str | None) -> Path | None:
    """Folder of ``models:/<name>@<alias>`` or ``models:/<name>/<version>`` in a local SQLite store, read
    without MLflow (:func:`gearml.tracking.store.registered_model_folder`); None for anything else."""
    from gearml.tracking.store import check_not_legacy, registered_model_folder, resolve_tracking_uri

    rest = source[len("models:/") :]
    name, alias, version = rest, None, None
    if "@" in rest:
        name, _, alias = rest.rpartition("@")
    elif rest.count("/") == 1 and rest.split("/")[1].isdigit():
        name, version = rest.split("/")[0], int(rest.split("/")[1])
    if not name or "/" in name or (alias is None and version is None) or (alias is not None and "/" in alias):
        return None
    uri = resolve_tracking_uri(tracking_uri)
    check_not_legacy(uri)
    return registered_model_folder(uri, name, alias=alias, version=version)


def _download_and_load(source: str, scheme: str, tracking_uri: str | None) -> AssessmentModel:
    if scheme == "models":
        folder = _registered_in_place(source, tracking_uri)
        if folder is not None:
            return _load_data(check_model_folder(folder), source)
    import mlflow.artifacts
    from mlflow.exceptions import MlflowException

    from gearml.tracking.store import open_store

    uri = None
    if scheme in ("models", "runs"):
        try:
            uri = open_store(tracking_uri).uri
        except InputError as exc:
            raise InputError(f"{source}: {exc}") from exc
    tmp = Path(tempfile.mkdtemp(prefix="gearml-model-"))
    try:
        try:
            artifact_uri = source
            if scheme == "models":
                artifact_uri = _model_artifact_uri(source, uri)
            elif scheme == "runs":
                artifact_uri = _run_artifact_uri(source, uri)
            local = mlflow.artifacts.download_artifacts(
                artifact_uri=artifact_uri, dst_path=str(tmp), tracking_uri=uri, registry_uri=uri
            )
        except MlflowException as exc:
            first = (exc.message or str(exc)).strip().splitlines()[0]
            raise InputError(
                f"{source}: cannot load ({first}); train first with python -m gearml.train or pass a "
                "model folder"
            ) from exc
        return _load_data(check_model_folder(local), source)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _run_artifact_uri(source: str, uri: str) -> str:
    """Where ``runs:/<run id>/<name>[/<sub path>]`` is: the run's logged model ``name`` (MLflow 3 keeps
    models outside the run's artifacts), else the run's artifact ``<name>/...``; looked up in ``uri``
    (MLflow's own resolution of a run's model reads the process-wide registry URI)."""
    from mlflow.store.artifact.runs_artifact_repo import RunsArtifactRepository
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri, registry_uri=uri)
    run_id, rel_path = RunsArtifactRepository.parse_runs_uri(source)
    run = client.get_run(run_id)
    name, _, sub_path = (rel_path or "").partition("/")
    if name:
        models = client.search_logged_models(
            experiment_ids=[run.info.experiment_id], filter_string=f"name = '{name}'"
        )
        matched = next((m for m in models if m.source_run_id == run_id), None)
        if matched is not None:
            location = matched.artifact_location.rstrip("/")
            return f"{location}/{sub_path}" if sub_path else location
    return f"{run.info.artifact_uri.rstrip('/')}/{rel_path}" if rel_path else run.info.artifact_uri


def _model_artifact_uri(source: str, uri: str) -> str:
    """Where the artifacts of ``models:/<name>@<alias>``, ``models:/<name>/<version>`` or
    ``models:/<model id>`` (optionally ``/<sub path>``) are, looked up in the store ``uri`` (MLflow's own
    models: resolution reads the process-wide registry URI instead)."""
    from mlflow.store.artifact.models_artifact_repo import ModelsArtifactRepository
    from mlflow.store.artifact.utils.models import get_model_name_and_version
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri, registry_uri=uri)
    base, sub_path = ModelsArtifactRepository.split_models_uri(source)
    found = get_model_name_and_version(client, base)
    if len(found) == 1:
        location = client.get_logged_model(found[0]).artifact_location
    else:
        location = client.get_model_version_download_uri(*found)
    return f"{location.rstrip('/')}/{sub_path}" if sub_path else location


class _PyfuncModel:
    """What MLflow's pyfunc flavour calls: ``predict(model_input, params)``. ``params``: ``fs_hz``,
    ``allow_out_of_range`` and the model's scalar condition inputs, which apply to every record of the
    request."""

    def __init__(self, model: AssessmentModel):
        self.model = model

    def predict(self, model_input, params: dict[str, Any] | None = None) -> pd.DataFrame:
        params = dict(params or {})
        fs_hz = params.get("fs_hz")
        x = self.model.check_input(model_input, fs_hz)
        given = {c: params[c] for c in self.model.condition_inputs if params.get(c) is not None}
        conditions = pd.DataFrame({c: [v] * len(x) for c, v in given.items()}, index=range(len(x)))
        return self.model.predict(
            x,
            conditions=conditions if given else None,
            fs_hz=fs_hz,
            allow_out_of_range=bool(params.get("allow_out_of_range", False)),
        )


def _load_pyfunc(data_path: str) -> _PyfuncModel:
    """MLflow's loader-module entry point (``mlflow.pyfunc.load_model``, ``mlflow models predict``):
    the model in ``data_path`` (the flavour's data folder), loaded like :func:`load_model` loads it."""
    return _PyfuncModel(_load_data(Path(data_path), str(data_path)))
