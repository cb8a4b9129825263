"""Reading an exported model back: the folder checked before anything is read, skops without pickle, URIs.

:func:`load_model` resolves a model folder or URI (``models:/name@alias``, ``runs:/<id>/model``, a
``file:`` folder; any other scheme is refused before MLflow sees it), checks the folder is a gearml model
before reading anything else (:func:`check_model_folder`: an ``MLmodel`` naming
:data:`LOADER_MODULE`, no shipped code, the data files inside their folder, size limits), and loads the
skops file accepting only the types of :data:`TRUSTED_TYPES` besides skops' own defaults, into a
:class:`~gearml.learning.assessment.AssessmentModel`. Writing a model folder is
:mod:`gearml.tracking.export`, whose ``_load_pyfunc`` is MLflow's entry to the same loader.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

from gearml.errors import InputError, quoted
from gearml.features.families import FAMILIES
from gearml.paths import resolved

#: The module MLflow imports to load a gearml model folder (``loader_module`` of its pyfunc flavour).
LOADER_MODULE = "gearml.tracking.export"
METADATA_KEY = "gearml"
DATA_SUBDIR = "gearml"  # the pyfunc data folder: <model folder>/data/gearml
PIPELINE_FILE = "pipeline.skops"
ATTRIBUTES_FILE = "model.json"
#: Version of the model folder's format: 2 since the features are the families' union (a folder of
#: format 1 is refused: train again).
FORMAT_VERSION = 2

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
#: experiment's ensembles / the feature families (``gearml.features.families.FAMILIES``, named there by
#: the path skops stores), and tests/test_export.py asserts that the union of the types the saved models
#: need is exactly this list, so a new class fails that test instead of silently failing to load. Add a
#: type only if constructing it from stored attributes cannot run code.
TRUSTED_TYPES: tuple[str, ...] = (
    # gearml's estimators and their parameter objects (plain attributes; __setstate__ at most rebuilds
    # the MLP's torch network from numpy weights); every feature family of the registry below
    "gearml.features.transformer.FeatureExtractor",
    "gearml.features.conditioned.ConditionAwareFeatures",
    "gearml.features.classical.GearSpec",
    "gearml.learning.ranking.RankingSelector",
    "gearml.learning.kfda.KernelFisherDiscriminant",
    "gearml.learning.mlp.TorchMLPClassifier",
    "gearml.learning.models.GroupedGridSearch",
    "gearml.learning.ensemble.SoftVoteClassifier",
    # the scikit-learn estimators of gearml's pipelines (skops is imported without its list of every
    # scikit-learn estimator, see skops_io, so each one a pipeline holds is listed here)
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
    *FAMILIES.values(),
)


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
        earlier = isinstance(found, int) and not isinstance(found, bool) and 0 < found < FORMAT_VERSION
        why = "saved by an earlier gearml: train it again" if earlier else "not a gearml model file"
        raise InputError(
            f"{source}: {ATTRIBUTES_FILE} is not gearml model format {FORMAT_VERSION} "
            f"({quoted(found)}: {why})"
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
            f"({limit >> 20} MiB, gearml.tracking.loading.{name}); refusing to read it"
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


def skops_io(fast_lookup: bool = True):
    """``skops.io``, imported without building its default list of every scikit-learn estimator (that
    walk imports all of scikit-learn, torch included: about 3.5 s of every prediction's start-up).
    The estimators gearml's pipelines hold are in :data:`TRUSTED_TYPES` instead. ``fast_lookup``: while
    it is imported, skops' search of the module holding each scipy ufunc (one ``getattr`` on every loaded
    module per ufunc, 0.3-1 s) skips by a dictionary look-up the plain modules that cannot hold it
    (:func:`_fast_whichmodule`: the same answers, tests/test_export.py)."""
    import sys

    if "skops.io" in sys.modules:
        return sys.modules["skops.io"]
    import sklearn.utils

    walk = sklearn.utils.all_estimators
    sklearn.utils.all_estimators = lambda *args, **kwargs: []
    finder = _SkopsLookupPatch() if fast_lookup else None
    if finder is not None:
        sys.meta_path.insert(0, finder)
    try:
        import skops.io
    finally:
        sklearn.utils.all_estimators = walk
        if finder is not None:
            sys.meta_path.remove(finder)
            finder.restore()
    return skops.io


class _SkopsLookupPatch:
    """Import hook: ``skops.io._utils.whichmodule`` is :func:`_fast_whichmodule` until :meth:`restore`."""

    NAME = "skops.io._utils"

    def __init__(self):
        self.module = None
        self.original = None

    def find_spec(self, fullname, path, target=None):
        if fullname != self.NAME:
            return None
        from importlib.machinery import PathFinder

        spec = PathFinder.find_spec(fullname, path)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            original = getattr(module, "whichmodule", None)
            if callable(original):
                self.module, self.original = module, original
                module.whichmodule = lambda obj, name: _fast_whichmodule(obj, name, original)

        spec.loader.exec_module = exec_module
        return spec

    def restore(self) -> None:
        if self.module is not None:
            self.module.whichmodule = self.original


def _fast_whichmodule(obj, name: str, original):
    """What skops' ``whichmodule(obj, name)`` answers (its ``__module__``, else the first loaded module, in
    ``sys.modules`` order, whose attribute ``name`` is ``obj``), without a failing ``getattr`` on every
    plain module: a module of type ``ModuleType`` without a module ``__getattr__`` has the attribute
    exactly when its ``__dict__`` holds it (``name`` being no attribute of ``ModuleType`` itself). Any
    other entry (a module ``__getattr__``, a module subclass or object, a dotted name) is asked as skops
    asks it."""
    import sys
    import types
    import warnings

    module_name = getattr(obj, "__module__", None)
    if module_name is not None:
        return module_name
    if not isinstance(name, str) or "." in name or hasattr(types.ModuleType, name):
        return original(obj, name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # as skops: numpy.core's warnings
        for module_name, module in sys.modules.copy().items():
            if module_name in ("__main__", "__mp_main__") or module is None:
                continue
            if type(module) is types.ModuleType:
                namespace = module.__dict__
                if "__getattr__" not in namespace:
                    if namespace.get(name) is obj:
                        return module_name
                    continue
            try:
                found = getattr(module, name, None)
            except (AttributeError, ImportError):
                continue
            if found is obj:
                return module_name
    return "__main__"


def load_data_folder(data_dir: Path, source: str):
    """The model in a checked data folder: attributes from JSON, the pipeline from skops with
    :data:`TRUSTED_TYPES` (a file holding any other type is refused before anything is constructed)."""
    skops = skops_io()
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
        untrusted = sorted(set(skops.get_untrusted_types(file=pipeline_file)) - set(TRUSTED_TYPES))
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
        pipeline = skops.load(pipeline_file, trusted=list(TRUSTED_TYPES))
    except Exception as exc:
        raise InputError(
            f"{source}: cannot load {PIPELINE_FILE} ({type(exc).__name__}: {_first_line(exc)})"
        ) from exc
    from gearml.learning.assessment import AssessmentModel

    try:
        return AssessmentModel(pipeline=pipeline, **attributes)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{source}: {exc}") from exc


def load_model(uri_or_folder: str | os.PathLike, *, tracking_uri: str | None = None):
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
        return load_data_folder(check_model_folder(path), source)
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
            return load_data_folder(check_model_folder(path), source)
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


def _download_and_load(source: str, scheme: str, tracking_uri: str | None):
    if scheme == "models":
        folder = _registered_in_place(source, tracking_uri)
        if folder is not None:
            return load_data_folder(check_model_folder(folder), source)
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
        return load_data_folder(check_model_folder(local), source)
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
