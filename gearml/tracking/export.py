"""Writing an exported model: an MLflow model folder persisted without pickle, and MLflow's entry to load it.

:func:`save_model` / :func:`log_model` write an :class:`~gearml.learning.assessment.AssessmentModel` as an
MLflow model folder whose pyfunc flavour names this module as ``loader_module`` and whose data folder
holds the pipeline as a skops file (``pipeline.skops``) and the model's attributes as JSON
(``model.json``); nothing is pickled, and a pipeline holding a type the loader would not trust is refused
here. MLflow (``mlflow models predict``, ``mlflow.pyfunc.load_model``) enters through :func:`_load_pyfunc`,
which loads the same files the same way as :func:`gearml.tracking.loading.load_model`.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gearml.conditions import NUMERIC_CONDITIONS
from gearml.errors import InputError

from .loading import (
    ATTRIBUTES_FILE,
    DATA_SUBDIR,
    FORMAT_VERSION,
    LOADER_MODULE,
    METADATA_KEY,
    PIPELINE_FILE,
    TRUSTED_TYPES,
    load_data_folder,
    skops_io,
)

#: MLflow parameter type of a condition input (``mlflow models predict`` passes scalar conditions as
#: parameters applying to every record of the request): numbers for the numeric conditions, ``run`` an
#: integer, any other name a string.
CONDITION_PARAM_TYPES: dict[str, str] = {**dict.fromkeys(NUMERIC_CONDITIONS, "double"), "run": "long"}


def model_signature(model):
    """A float64 tensor (n_records, n_channels, n_samples) in, label / level / probabilities out;
    parameter ``fs_hz`` (default: the training rate), ``allow_out_of_range`` (default false: records
    outside the training envelope are refused) and one parameter per condition input (no default: a
    model needing it refuses a request without it). Dimensions are open (-1) so the model's own
    checks give the error messages."""
    from mlflow.models import ModelSignature
    from mlflow.types.schema import ColSpec, ParamSchema, ParamSpec, Schema, TensorSpec

    outputs = [ColSpec("string", "label"), ColSpec("long", "damage_level")]
    outputs += [ColSpec("double", c) for c in model.probability_columns()]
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


def _write_data(model, folder: Path) -> Path:
    """``folder`` (created) with the pipeline as a skops file and the attributes as JSON; refuses a
    pipeline the loader would not accept."""
    skops = skops_io()

    folder.mkdir(parents=True)
    pipeline_file = folder / PIPELINE_FILE
    try:
        skops.dump(model.pipeline, pipeline_file)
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
    untrusted = sorted(set(skops.get_untrusted_types(file=pipeline_file)) - set(TRUSTED_TYPES))
    if untrusted:
        raise InputError(
            f"cannot export the pipeline: it holds types load_model does not trust ({', '.join(untrusted)}); "
            "add them to gearml.tracking.loading.TRUSTED_TYPES only if loading them cannot run code"
        )
    attributes = {"format": FORMAT_VERSION, "pipeline": PIPELINE_FILE, **model.info()}
    attributes["envelope"] = None if model.envelope is None else model.envelope.to_dict()
    (folder / ATTRIBUTES_FILE).write_text(json.dumps(attributes, indent=2) + "\n", encoding="utf-8")
    return folder


def _unpersistable(obj, path: str, depth: int = 0) -> str | None:
    """The first attribute path below ``obj`` that skops cannot store (for the error message)."""
    from sklearn.base import BaseEstimator

    skops = skops_io()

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
        skops.dumps(obj)
    except Exception:
        return f"{path} ({type(obj).__name__})"
    return None


def _mlflow_kwargs(model, data: Path, input_example) -> dict[str, Any]:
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


def save_model(model, folder: str | os.PathLike, input_example=None) -> Path:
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


def log_model(model, name: str = "model", input_example=None):
    """Log ``model`` as the MLflow model ``name`` of the active run; returns MLflow's ``ModelInfo``."""
    import mlflow.pyfunc

    with tempfile.TemporaryDirectory(prefix="gearml-export-") as tmp:
        data = _write_data(model, Path(tmp) / DATA_SUBDIR)
        return mlflow.pyfunc.log_model(name=name, **_mlflow_kwargs(model, data, input_example))


class _PyfuncModel:
    """What MLflow's pyfunc flavour calls: ``predict(model_input, params)``. ``params``: ``fs_hz``,
    ``allow_out_of_range`` and the model's scalar condition inputs, which apply to every record of the
    request."""

    def __init__(self, model):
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
    return _PyfuncModel(load_data_folder(Path(data_path), str(data_path)))
