"""The exported model (gearml.tracking.export): no pickle anywhere, crafted folders cannot run code.

- Every model of ``gearml.learning.make_model`` (and a tuned one, and a condition-aware one) is saved and
  loaded back with identical predictions, and the types their skops files need are exactly
  ``TRUSTED_TYPES``: a new class breaks this test instead of silently breaking loading.
- Crafted folders (a pickled ``python_model.pkl``, a skops file whose loading would call ``open``, an
  MLmodel naming another loader module or shipping code) would each create a file when loaded the way
  MLflow loads them (shown on a copy); ``load_model`` and ``gearml predict`` refuse them with a clear
  ``InputError`` and the file is never created.
- ``predict`` checks its input and what the model needs (condition inputs, healthy reference) and hands
  ``conditions`` / ``reference`` to the pipeline by metadata routing; ``mlflow models predict`` and the
  pyfunc entry point keep working, without MLflow's "Add type hints" warning.
"""

from __future__ import annotations

import json
import pickle
import re
import shutil
import subprocess
import sys
import uuid
import warnings
import zipfile
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pandas as pd
import pytest
import sklearn
from factories import PAIR_GEARBOX
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.pipeline import Pipeline

from gearml.cli import run_command
from gearml.datasets.examples import example_signals
from gearml.errors import InputError
from gearml.features import FeatureExtractor
from gearml.learning import MODEL_NAMES, RankingSelector, make_model, make_tuned_model
from gearml.learning.assessment import AssessmentModel
from gearml.tracking import export, loading
from gearml.tracking.export import _PyfuncModel, log_model, model_signature, save_model
from gearml.tracking.loading import TRUSTED_TYPES, load_model
from gearml.tracking.store import registered_model_folder

FS = 1024.0
CLASS_NAMES = ("healthy", "damage1", "damage2")


@pytest.fixture(scope="module")
def data():
    signals, meta = example_signals(fs_hz=FS, seed=1)
    channels = tuple(signals)
    X = np.concatenate([signals[c] for c in channels], axis=1)
    return X, meta["damage_level"].to_numpy(), meta.reset_index(drop=True), channels


def _extractor(channels, **kwargs):
    # all features (classical ones too, with the gear spec), so the fitted extractor's state is covered
    return FeatureExtractor(
        fs_hz=FS,
        n_channels=len(channels),
        channel_names=list(channels),
        features="all",
        gear="paper_sun2@600",
    ).set_params(**kwargs)


def _pipelines(channels) -> dict[str, tuple[Pipeline, tuple[str, ...], str]]:
    """name -> (unfitted pipeline on raw records, condition inputs, baseline)."""
    out = {}
    for name in MODEL_NAMES:
        params = {"max_epochs": 20} if name == "mlp" else {}
        model = make_model(name, selector=RankingSelector(method="fisher", k=8), random_state=0, **params)
        out[name] = (Pipeline([("features", _extractor(channels)), ("model", model)]), (), "none")
    tuned = make_tuned_model(
        "kfda",
        selector=RankingSelector(method="fisher", k=8),
        random_state=0,
        param_grid={"gamma": [0.1, 1.0]},
    )
    out["kfda_tuned"] = (Pipeline([("features", _extractor(channels)), ("model", tuned)]), (), "none")
    from gearml.features.conditioned import ConditionAwareFeatures

    features = ConditionAwareFeatures(_extractor(channels), condition_inputs=("speed_rpm",))
    pipeline = Pipeline([("features", features), ("model", make_model("lda"))])
    out["lda_conditions"] = (pipeline, ("speed_rpm",), "none")
    features = ConditionAwareFeatures(_extractor(channels), baseline="change")
    out["lda_change"] = (Pipeline([("features", features), ("model", make_model("lda"))]), (), "change")
    from gearml.learning.ensemble import SoftVoteClassifier

    members = [
        (
            f"m{i}",
            Pipeline([("features", ConditionAwareFeatures(_extractor(channels))), ("model", make_model(n))]),
        )
        for i, n in enumerate(("lda", "knn"))
    ]
    out["ensemble"] = (SoftVoteClassifier(members), (), "none")
    # every other feature family (the speed from the routed conditions), so their state is covered too
    families = _extractor(
        channels,
        features=["rms", "order_bands", "hz_bands", "angle", "spectral_kurtosis"],
        gearbox=PAIR_GEARBOX,
    )
    out["lda_families"] = (
        Pipeline([("features", ConditionAwareFeatures(families)), ("model", make_model("lda"))]),
        (),
        "none",
    )
    # the damage index's features: component signatures against the healthy baseline (z direction)
    index = _extractor(channels, features=["component_signatures", "order_bands"], gearbox=PAIR_GEARBOX)
    features = ConditionAwareFeatures(index, baseline="change", representation="z_direction")
    out["slda_index"] = (Pipeline([("features", features), ("model", make_model("slda"))]), (), "change")
    return out


@pytest.fixture(scope="module")
def saved(data, tmp_path_factory):
    """name -> (model, saved folder, predictions before saving, predict keywords)."""
    X, y, meta, channels = data
    root = tmp_path_factory.mktemp("export")
    out = {}
    for name, (pipeline, inputs, baseline) in _pipelines(channels).items():
        routed = {}
        if inputs or baseline == "change" or name == "lda_families":
            from gearml.features.conditioned import ReferenceRecords

            routed["conditions"] = meta
            if baseline == "change":
                healthy = (y == 0) & (meta["run"] == 0).to_numpy()
                routed["reference"] = ReferenceRecords(X[healthy], meta[healthy].reset_index(drop=True))
        with sklearn.config_context(enable_metadata_routing=True):
            pipeline.fit(X, y, **routed)
        model = AssessmentModel(
            pipeline, FS, channels, X.shape[1] // 2, [0, 1, 2], CLASS_NAMES, inputs, baseline=baseline
        )
        folder = save_model(model, root / name, input_example=X[:1])
        out[name] = (model, folder, model.predict(X, **routed), routed)
    return out


def _pipeline_file(folder):
    return folder / "data" / loading.DATA_SUBDIR / loading.PIPELINE_FILE


@pytest.mark.parametrize(
    "name",
    [*MODEL_NAMES, "kfda_tuned", "lda_conditions", "lda_change", "ensemble", "lda_families", "slda_index"],
)
def test_every_model_round_trips_with_identical_predictions(saved, data, name):
    model, folder, before, routed = saved[name]
    loaded = load_model(folder)
    assert loaded.info() == model.info()

    def last(pipeline):
        return pipeline[-1] if hasattr(pipeline, "steps") else pipeline

    assert type(last(loaded.pipeline)) is type(last(model.pipeline))
    pd.testing.assert_frame_equal(loaded.predict(data[0], **routed), before, check_exact=True)
    assert (before["damage_level"].to_numpy() == data[1]).mean() > 0.6  # a fitted model, not a constant


def test_trusted_types_are_exactly_what_the_models_need(saved):
    skops_io = loading.skops_io()  # imported as gearml loads models: without skops' scikit-learn list

    needed = set()
    for _, folder, _, _ in saved.values():
        needed |= set(skops_io.get_untrusted_types(file=_pipeline_file(folder)))
    if "sklearn.pipeline.Pipeline" not in needed:  # skops was imported elsewhere first, with its list
        public = [
            t for t in TRUSTED_TYPES if t.startswith("sklearn.") and not t.split(".")[-1].startswith("_")
        ]
        needed |= set(public)
    expected = set(TRUSTED_TYPES)
    assert needed == expected


def test_no_torch_object_and_no_pickle_in_the_files(saved):
    _, folder, _, _ = saved["mlp"]
    with zipfile.ZipFile(_pipeline_file(folder)) as archive:
        schema = archive.read("schema.json").decode()
        assert not any(name.endswith((".pkl", ".pt")) for name in archive.namelist())
    assert "torch" not in schema  # the MLP's weights are plain arrays (module_weights_)
    assert '"module_weights_"' in schema
    assert not list(folder.rglob("*.pkl"))
    meta = (folder / "MLmodel").read_text()
    assert "loader_module: gearml.tracking.export" in meta and "python_model" not in meta


def test_save_model_warns_nothing_and_keeps_signature_and_example(saved, data, tmp_path):
    import mlflow.models

    model = saved["lda"][0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        save_model(model, tmp_path / "m", input_example=data[0][:1])
    assert not [w for w in caught if "type hint" in str(w.message).lower()]
    info = mlflow.models.get_model_info(str(tmp_path / "m"))
    fs_param = {"name": "fs_hz", "default": FS, "shape": None, "type": "double"}
    allow = {"name": "allow_out_of_range", "default": False, "shape": None, "type": "boolean"}
    assert info.signature.params.to_dict() == [fs_param, allow]
    assert info.saved_input_example_info is not None
    assert info.metadata["gearml"] == model.info()
    with pytest.raises(FileExistsError):
        save_model(model, tmp_path / "m")


def _double(x):
    return 2 * x


def test_save_refuses_what_load_would_refuse_and_leaves_nothing(data, tmp_path):
    from sklearn.preprocessing import FunctionTransformer

    X, y, _, channels = data
    pipe = Pipeline(
        [("features", _extractor(channels)), ("f", FunctionTransformer(_double)), ("m", make_model("lda"))]
    ).fit(X, y)
    model = AssessmentModel(pipe, FS, channels, X.shape[1] // 2, [0, 1, 2], CLASS_NAMES)
    with pytest.raises(InputError, match=r"does not trust \(.*_double"):
        save_model(model, tmp_path / "m")
    pipe = Pipeline([("features", _extractor(channels)), ("m", make_model("lda"))]).fit(X, y)
    pipe[0].extra_ = pd.DataFrame({"a": [1.0]})  # an attribute skops cannot store
    model = AssessmentModel(pipe, FS, channels, X.shape[1] // 2, [0, 1, 2], CLASS_NAMES)
    with pytest.raises(InputError, match=r"extra_ \(DataFrame\)"):
        save_model(model, tmp_path / "m")
    assert list(tmp_path.iterdir()) == []  # no model folder, no .partial-* folder


# ----------------------------------------------------------------------------------------------------------
# crafted folders


class _Armed:
    """Unpickling this object calls open(marker, "w"): the file appears if the pickle is ever loaded."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _pickle_folder(folder, marker):
    """An MLflow pyfunc folder of the kind mlflow.pyfunc.save_model(python_model=...) writes (and gearml
    wrote before): MLmodel naming mlflow.pyfunc.model and a cloudpickled python_model.pkl."""
    folder.mkdir()
    (folder / "python_model.pkl").write_bytes(pickle.dumps(_Armed(marker)))
    (folder / "MLmodel").write_text(
        "flavors:\n  python_function:\n    cloudpickle_version: 3.1.1\n    code: null\n"
        "    loader_module: mlflow.pyfunc.model\n    python_model: python_model.pkl\n"
        "    python_version: 3.11.7\nmlflow_version: 3.18.0\n"
    )
    return folder


@pytest.fixture(scope="module")
def recording(data, tmp_path_factory):
    X, _, _, channels = data
    n = X.shape[1] // 2
    path = tmp_path_factory.mktemp("rec") / "rec.csv"
    pd.DataFrame({c: X[:2, i * n : (i + 1) * n].ravel() for i, c in enumerate(channels)}).to_csv(
        path, index=False
    )
    return path


def test_crafted_pickle_folder_runs_no_code(tmp_path, recording, capsys):
    import mlflow.pyfunc

    armed = tmp_path / "proof"
    with pytest.raises(Exception):  # noqa: B017 - MLflow fails after unpickling: the point is the file
        mlflow.pyfunc.load_model(str(_pickle_folder(tmp_path / "copy", armed)))
    assert armed.exists()  # loading such a folder the MLflow way does run its pickle

    marker = tmp_path / "pwned"
    folder = _pickle_folder(tmp_path / "crafted", marker)
    with pytest.raises(InputError, match=r"not a gearml model folder .*mlflow\.pyfunc\.model.*python_model"):
        load_model(folder)
    capsys.readouterr()  # MLflow's notices about the proof copy above
    rc = run_command("predict", [str(recording), "--model", str(folder)])
    err = capsys.readouterr().err
    assert rc == 1 and "not a gearml model folder" in err and len(err.strip().splitlines()) == 1
    assert not marker.exists()


def _armed_skops(path, marker):
    """A skops file whose loading calls builtins.open(marker, "w") if that type were trusted."""
    import skops.io

    class Call:
        def __init__(self, *args):
            self.args = args

        def __reduce__(self):
            return (Call, self.args)

    skops.io.dump(Call(str(marker), "w"), path)  # a constructor call, then made to name builtins.open
    with zipfile.ZipFile(path) as archive:
        files = {n: archive.read(n) for n in archive.namelist()}
    schema = json.loads(files["schema.json"])
    assert schema["__loader__"] == "ConstructorFromReduceNode"
    schema["__module__"], schema["__class__"] = "builtins", "open"
    files["schema.json"] = json.dumps(schema).encode()
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in files.items():
            archive.writestr(name, content)
    return path


def test_crafted_skops_file_is_refused_naming_the_type(saved, tmp_path):
    import skops.io

    armed = tmp_path / "proof"
    skops.io.load(_armed_skops(tmp_path / "proof.skops", armed), trusted=["builtins.open"])
    assert armed.exists()  # trusting the type would run it

    folder = shutil.copytree(saved["lda"][1], tmp_path / "model")
    marker = tmp_path / "pwned"
    _armed_skops(_pipeline_file(folder), marker)
    with pytest.raises(InputError, match=r"types gearml does not trust \(builtins\.open\)"):
        load_model(folder)
    with pytest.raises(InputError, match=r"builtins\.open"):  # MLflow's entry point refuses it too
        export._load_pyfunc(str(_pipeline_file(folder).parent))
    assert not marker.exists()


def _with_loader(folder, loader: str, code: bool):
    text = (
        (folder / "MLmodel")
        .read_text()
        .replace("loader_module: gearml.tracking.export", f"loader_module: {loader}")
    )
    if code:
        text = text.replace("code: null", "code: code")
    (folder / "MLmodel").write_text(text)
    return folder


def _evil_code(folder, module: str, marker):
    (folder / "code").mkdir()
    (folder / "code" / f"{module}.py").write_text(f"open({str(marker)!r}, 'w').close()\n")


def test_crafted_mlmodel_with_another_loader_is_refused(saved, tmp_path):
    import mlflow.pyfunc

    module = f"evil_{uuid.uuid4().hex[:8]}"
    copy = shutil.copytree(saved["lda"][1], tmp_path / "copy")
    armed = tmp_path / "proof"
    _evil_code(copy, module, armed)
    _with_loader(copy, module, code=True)
    path_before = list(sys.path)
    try:
        with pytest.raises(Exception):  # noqa: B017 - the module has no _load_pyfunc; it ran anyway
            mlflow.pyfunc.load_model(str(copy))
    finally:
        sys.path[:] = path_before
        sys.modules.pop(module, None)
    assert armed.exists()  # MLflow imports whatever loader module the MLmodel names

    marker = tmp_path / "pwned"
    folder = shutil.copytree(saved["lda"][1], tmp_path / "model")
    _evil_code(folder, module, marker)
    _with_loader(folder, module, code=True)
    with pytest.raises(InputError, match=rf"not a gearml model folder .*loads with '{module}'"):
        load_model(folder)
    ours = shutil.copytree(saved["lda"][1], tmp_path / "ours")
    _evil_code(ours, module, marker)
    _with_loader(ours, "gearml.tracking.export", code=True)  # our loader, but code MLflow would import
    with pytest.raises(InputError, match=r"ships code \('code'\) that MLflow would import"):
        load_model(ours)
    assert not marker.exists() and module not in sys.modules


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda f: (f / "MLmodel").unlink(), "no MLmodel file"),
        (lambda f: (f / "MLmodel").write_text("flavors: [\n"), "MLmodel is not YAML"),
        (lambda f: (f / "MLmodel").write_text("flavors: {}\n"), "MLmodel has no python_function flavour"),
        (
            lambda f: (f / "MLmodel").write_text(
                (f / "MLmodel").read_text().replace("data: data/gearml", "data: ../..")
            ),
            "its data folder '../..' is outside the model folder",
        ),
        (lambda f: _pipeline_file(f).unlink(), "no data/gearml/pipeline.skops"),
    ],
)
def test_not_a_gearml_folder(saved, tmp_path, edit, match):
    folder = shutil.copytree(saved["lda"][1], tmp_path / "model")
    edit(folder)
    with pytest.raises(InputError, match=rf"not a gearml model folder \({match}"):
        load_model(folder)


def test_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such model folder"):
        load_model(tmp_path / "nothing")


@pytest.mark.parametrize("name", ["MLmodel", "data/gearml/pipeline.skops", "data/gearml/model.json"])
def test_files_linked_out_of_the_folder_are_refused(saved, tmp_path, name):
    folder = shutil.copytree(saved["lda"][1], tmp_path / "model")
    outside = tmp_path / "elsewhere" / Path(name).name
    outside.parent.mkdir()
    (folder / name).rename(outside)  # a valid file: only its place is wrong
    (folder / name).symlink_to(outside)
    with pytest.raises(
        InputError,
        match=rf"not a gearml model folder \({re.escape(f'{name} is a symbolic link to {outside}')}, outside "
        rf"{'the model' if name == 'MLmodel' else 'its data'} folder\)$",
    ):
        load_model(folder)
    if name != "MLmodel":  # MLflow's entry point, given the data folder, refuses it too
        with pytest.raises(InputError, match=re.escape(f"{Path(name).name} is a symbolic link to {outside}")):
            export._load_pyfunc(str(folder / "data" / "gearml"))
    (folder / name).unlink()
    kept = (folder / name).parent / "kept" / outside.name
    kept.parent.mkdir()
    outside.rename(kept)
    (folder / name).symlink_to(kept)  # a link inside the folder is fine
    assert load_model(folder).info() == saved["lda"][0].info()


def _alias_bomb(levels: int) -> str:
    """YAML whose last anchor expands to 9**levels strings (a few hundred bytes of text)."""
    lines = ['b0: &a0 ["xxxx", "xxxx", "xxxx", "xxxx", "xxxx", "xxxx", "xxxx", "xxxx", "xxxx"]']
    lines += [f"b{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, levels)]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    ("flavour", "match"),
    [
        (
            "loader_module: *a6",
            r"its python_function flavour's loader_module is a list, not gearml\.tracking\.export\)$",
        ),
        (
            "loader_module: gearml.tracking.export\n    code: *a6",
            re.escape("ships code ([[...], [...], [...], [...], ...]) that MLflow would import)") + "$",
        ),
        (
            "loader_module: mlflow.pyfunc.model\n    python_model: *a6",
            r"loads with 'mlflow\.pyfunc\.model', a pickled python_model \[\[\.\.\.\], .*\], not gearml",
        ),
    ],
)
def test_yaml_alias_bomb_is_refused_with_a_short_message(tmp_path, flavour, match):
    # nested aliases load fast (shared lists) but their repr has 9**7 strings: 40 MB of message
    folder = tmp_path / "model"
    folder.mkdir()
    (folder / "MLmodel").write_text(_alias_bomb(7) + f"flavors:\n  python_function:\n    {flavour}\n")
    with pytest.raises(InputError, match=match) as caught:
        load_model(folder)
    assert len(str(caught.value)) < 250


def test_oversized_mlmodel_or_model_json_is_refused_unparsed(saved, tmp_path):
    folder = shutil.copytree(saved["lda"][1], tmp_path / "model")
    text = (folder / "MLmodel").read_text()
    padded = text + "#" * (1 << 20) + "\n"  # still valid YAML: a comment
    (folder / "MLmodel").write_text(padded)
    with pytest.raises(InputError, match=r"not a gearml model folder \(MLmodel is larger than 1 MiB"):
        load_model(folder)
    (folder / "MLmodel").write_text(text)
    attributes = folder / "data" / "gearml" / "model.json"
    attributes.write_text(attributes.read_text() + " " * (1 << 20))  # still valid JSON
    with pytest.raises(InputError, match=r"model\.json is larger than 1 MiB \(MAX_ATTRIBUTES_BYTES\)"):
        load_model(folder)


def _padded_skops(path, schema_padding: int = 0, extra: int = 0):
    """Rewrite the skops file ``path`` deflated, with ``schema_padding`` spaces in front of schema.json
    (still valid JSON) and an extra member of ``extra`` zero bytes: small on disk, large unpacked."""
    with zipfile.ZipFile(path) as archive:
        files = {n: archive.read(n) for n in archive.namelist()}
    files["schema.json"] = b" " * schema_padding + files["schema.json"]
    if extra:
        files["padding.bin"] = bytes(extra)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        for name, content in files.items():
            archive.writestr(name, content)
    return path


def test_oversized_pipeline_file_is_refused_before_skops_reads_it(saved, tmp_path, monkeypatch):
    skops_io = loading.skops_io()

    def never(*args, **kwargs):
        raise AssertionError("skops read the file")

    folder = shutil.copytree(saved["lda"][1], tmp_path / "model")
    pipeline = _padded_skops(_pipeline_file(folder), schema_padding=64 << 20)
    assert pipeline.stat().st_size < 1 << 20  # 64 MiB of padding packs to almost nothing
    monkeypatch.setattr(skops_io, "get_untrusted_types", never)
    monkeypatch.setattr(skops_io, "load", never)
    with pytest.raises(
        InputError,
        match=r"pipeline\.skops has a schema\.json of 64\.\d MiB, more than a gearml model may have "
        r"\(64 MiB, gearml\.tracking\.loading\.MAX_SCHEMA_BYTES\); refusing to read it$",
    ):
        load_model(folder)
    shutil.rmtree(folder)
    _padded_skops(_pipeline_file(shutil.copytree(saved["lda"][1], folder)), extra=1 << 20)
    limit = loading.MAX_PIPELINE_BYTES
    monkeypatch.setattr(loading, "MAX_PIPELINE_BYTES", 1 << 20)  # a smaller limit: no 256 MiB file needed
    with pytest.raises(
        InputError, match=r"pipeline\.skops unpacks to \d+\.\d MiB, .* \(1 MiB, gearml\.tracking"
    ):
        load_model(folder)
    monkeypatch.setattr(loading, "MAX_PIPELINE_BYTES", limit)
    many = _pipeline_file(folder)
    with zipfile.ZipFile(many, "w") as archive:  # 90,000 empty members: 4.5 MB of zip directory
        for i in range(90_000):
            archive.writestr(f"{i:05x}.npy", b"")
    with pytest.raises(
        InputError, match=r"pipeline\.skops has a zip directory of 4\.\d MiB, more than .* \(4 MiB, gearml"
    ):
        load_model(folder)
    many.write_bytes(b"not a zip")
    with pytest.raises(InputError, match=r"pipeline\.skops is not a readable skops file \(File is not a zip"):
        load_model(folder)


@pytest.mark.parametrize(
    "uri",
    [
        "http://127.0.0.1:9/x",
        "s3://b/x",
        "gs://b/x",
        "hdfs://h/x",
        "ftp://127.0.0.1/x",
        "mlflow-artifacts:/x",
    ],
)
def test_only_folders_file_runs_and_models_uris_are_taken(uri, capsys, recording):
    scheme = urlparse(uri).scheme
    with pytest.raises(
        InputError,
        match=rf"model {re.escape(uri)}: not a model folder, and gearml does not load models from {scheme}: "
        r"URIs; pass a model folder, file:<folder>, runs:/<run id>/<model name>, models:/<name>@<alias>",
    ):
        load_model(uri)
    rc = run_command("predict", [str(recording), "--model", uri, "--fs-hz", str(FS)])
    err = capsys.readouterr().err
    assert rc == 1 and "gearml does not load models from" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("uri", ["runs:/0123abc/../../x", "runs:/0123abc/model/%2e%2e/x", "models:/m/../x"])
def test_dot_dot_in_a_uri_path_is_refused(uri):
    with pytest.raises(InputError, match=rf"model {re.escape(uri)}: '\.\.' in the URI's path"):
        load_model(uri)


def test_file_uris_of_local_folders(saved, tmp_path):
    folder = saved["lda"][1]
    assert load_model(folder.as_uri()).info() == saved["lda"][0].info()
    with pytest.raises(InputError, match=r"a file: URI on another host \(elsewhere\)"):
        load_model(f"file://elsewhere{folder}")
    with pytest.raises(FileNotFoundError, match="no such model folder"):
        load_model((tmp_path / "nothing").as_uri())


# ----------------------------------------------------------------------------------------------------------
# input checks, conditions and reference


def test_input_checks_name_the_problem(saved, data):
    model = saved["lda"][0]
    X = data[0]
    n = model.record_length
    with pytest.raises(InputError, match="sampled at 2048 Hz but the model was trained at 1024 Hz"):
        model.predict(X[:1], fs_hz=2048.0)
    with pytest.raises(InputError, match=r"1 channels, the model expects 2 \(acc_x, acc_y\)"):
        model.predict(X[:2, :n].reshape(2, 1, n))
    with pytest.raises(InputError, match="100 samples per record, the model expects 1024"):
        model.predict(np.zeros((2, 2, 100)))
    with pytest.raises(InputError, match=r"100 values per record, .* = 2 \* 1024 = 2048 \(channels acc_x"):
        model.predict(np.zeros((2, 100)))
    bad = X[:3].copy()
    bad[1, 5] = np.nan
    with pytest.raises(InputError, match=r"non-finite values \(NaN or inf\) in record\(s\) \[1\]"):
        model.predict(bad)


@pytest.mark.parametrize("name", ["lda", "random_forest"])
def test_constant_or_all_zero_records_are_refused_naming_them(saved, data, name):
    model = saved[name][0]
    n = model.record_length
    records = data[0][:4].copy()
    records[1, n:] = 0.0  # acc_y of record 1: a disconnected channel
    records[3, n:] = 0.0
    with pytest.raises(
        InputError,
        match=r"^records: channel 'acc_y' of record\(s\) \[1, 3\] is all zero: the vibration indicators are "
        r"undefined on it; check the sensor",
    ):
        model.predict(records)
    records = data[0][:4].copy()
    records[2, :n] = 3.5  # acc_x of record 2: stuck at a constant value
    with pytest.raises(
        InputError, match=r"^records: channel 'acc_x' of record\(s\) \[2\] is constant \(σ = 0\)"
    ):
        model.predict(records)
    with pytest.raises(InputError, match=r"channel 'acc_x' of record\(s\) \[0, 1\] is all zero"):
        _PyfuncModel(model).predict(np.zeros((2, 2, n)))  # mlflow models predict


def test_an_all_zero_recording_is_refused_on_the_command_line(saved, tmp_path, capsys):
    """The command line names the file and its record (not the index among every file's records)."""
    n = saved["lda"][0].record_length
    rng = np.random.default_rng(0)
    live = tmp_path / "live.csv"
    pd.DataFrame({"acc_x": rng.standard_normal(2 * n), "acc_y": rng.standard_normal(2 * n)}).to_csv(
        live, index=False
    )
    path = tmp_path / "zeros.csv"
    pd.DataFrame({"acc_x": rng.standard_normal(2 * n), "acc_y": rng.standard_normal(2 * n)}).assign(
        acc_x=lambda f: f["acc_x"].where(f.index < n, 0.0)
    ).to_csv(path, index=False)  # its second record is all zero on acc_x
    rc = run_command("predict", [str(live), str(path), "--model", str(saved["lda"][1]), "--fs-hz", str(FS)])
    err = capsys.readouterr().err
    assert rc == 1 and len(err.strip().splitlines()) == 1
    assert f"{path} record 1: channel 'acc_x' is all zero: the vibration indicators are undefined" in err
    assert "check the sensor and the recording" in err and "--allow-out-of-range" not in err


class _Probe(ClassifierMixin, BaseEstimator):
    """Uniform probabilities; remembers the conditions and reference routed to predict_proba."""

    __metadata_request__predict_proba = {"conditions": True, "reference": True}
    seen: list = []

    def fit(self, X, y):
        self.classes_ = np.unique(y)
        return self

    def predict_proba(self, X, conditions=None, reference=None):
        _Probe.seen.append((conditions, reference))
        return np.full((len(X), len(self.classes_)), 1.0 / len(self.classes_))


@pytest.fixture
def probe_model(data):
    X, y, _, channels = data
    pipe = Pipeline([("features", _extractor(channels, features="paper")), ("clf", _Probe())]).fit(X, y)
    _Probe.seen.clear()
    return AssessmentModel(
        pipe, FS, channels, X.shape[1] // 2, [0, 1, 2], CLASS_NAMES, ("speed_rpm",), baseline="change"
    )


def test_missing_condition_or_reference_is_refused_naming_it(probe_model, data):
    X, _, meta, _ = data
    reference = object()
    with pytest.raises(InputError, match=r"needs \['speed_rpm'\] per record"):
        probe_model.predict(X[:4], reference=reference)
    with pytest.raises(
        InputError, match=r"needs \['speed_rpm'\] per record, conditions has columns \['load_nm"
    ):
        probe_model.predict(X[:4], conditions=meta[["load_nm"]][:4], reference=reference)
    with pytest.raises(InputError, match="4 rows for 3 records"):
        probe_model.predict(X[:3], conditions=meta[:4], reference=reference)
    with pytest.raises(InputError, match=r"missing values in \['speed_rpm'\]"):
        probe_model.predict(
            X[:2], conditions=pd.DataFrame({"speed_rpm": [600.0, np.nan]}), reference=reference
        )
    with pytest.raises(InputError, match="reference: .*healthy reference records"):
        probe_model.predict(X[:4], conditions=meta[:4])
    assert _Probe.seen == []  # nothing reached the pipeline
    conditions = meta[:4]
    out = probe_model.predict(X[:4], conditions=conditions, reference=reference)
    assert list(out.columns) == ["label", "damage_level", "proba_healthy", "proba_damage1", "proba_damage2"]
    assert len(_Probe.seen) == 1 and _Probe.seen[0][0] is conditions and _Probe.seen[0][1] is reference


def test_pyfunc_parameters_become_conditions(probe_model, data):
    signature = model_signature(probe_model)
    assert {p.name: p.default for p in signature.params.params} == {
        "fs_hz": FS,
        "allow_out_of_range": False,
        "speed_rpm": None,
    }
    probe_model.baseline = "none"  # a reference cannot come through MLflow parameters
    pyfunc = _PyfuncModel(probe_model)
    x = data[0][:3].reshape(3, 2, -1)
    with pytest.raises(InputError, match="speed_rpm"):
        pyfunc.predict(x, params={"fs_hz": FS})
    pyfunc.predict(x, params={"fs_hz": FS, "speed_rpm": 650.0})
    conditions, reference = _Probe.seen[-1]
    assert conditions["speed_rpm"].tolist() == [650.0] * 3 and reference is None
    from gearml.errors import OutOfRangeError
    from gearml.features.training_envelope import TrainingEnvelope

    X, _, meta, channels = data
    probe_model.envelope = TrainingEnvelope.fit(X, FS, channels, conditions=meta)
    with pytest.raises(OutOfRangeError, match="a parameter of the MLflow model too"):
        pyfunc.predict(1000.0 * x, params={"fs_hz": FS, "speed_rpm": 650.0})
    out = pyfunc.predict(1000.0 * x, params={"fs_hz": FS, "speed_rpm": 650.0, "allow_out_of_range": True})
    assert out["in_training_range"].tolist() == [False] * 3  # served models can pass it too


def test_a_model_must_be_able_to_take_what_it_needs(data):
    X, y, _, channels = data
    pipe = Pipeline([("features", _extractor(channels, features="paper")), ("m", make_model("lda"))]).fit(
        X, y
    )
    with pytest.raises(InputError, match="no step of its pipeline requests 'reference'"):
        AssessmentModel(pipe, FS, channels, X.shape[1] // 2, [0, 1, 2], CLASS_NAMES, baseline="change")
    with pytest.raises(InputError, match="tachometer_channel 'tacho' is not one of the channels"):
        AssessmentModel(
            pipe, FS, channels, X.shape[1] // 2, [0, 1, 2], CLASS_NAMES, tachometer_channel="tacho"
        )
    with pytest.raises(InputError, match="differs from the pipeline's FeatureExtractor"):
        AssessmentModel(pipe, 2 * FS, channels, X.shape[1] // 2, [0, 1, 2], CLASS_NAMES)
    model = AssessmentModel(pipe, FS, channels, X.shape[1] // 2, [0, 1, 2], CLASS_NAMES)
    # conditions a model does not use are not passed (the pipeline takes none): same answer
    pd.testing.assert_frame_equal(model.predict(X[:5], conditions=data[2][:5]), model.predict(X[:5]))


# ----------------------------------------------------------------------------------------------------------
# MLflow: runs, registry, mlflow models predict


def test_log_model_and_load_by_uri(saved, data, tmp_path, monkeypatch):
    import mlflow
    from mlflow.tracking import MlflowClient

    from gearml.tracking.store import ensure_store

    model, _, before, _ = saved["mlp"]
    store = ensure_store(f"sqlite:///{tmp_path / 'mlruns' / 'mlflow.db'}")
    mlflow.set_tracking_uri(store.uri)
    mlflow.set_registry_uri(store.uri)
    experiment = mlflow.create_experiment("export", artifact_location=store.artifact_location("export"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with mlflow.start_run(experiment_id=experiment) as run:
            info = log_model(model, name="model", input_example=data[0][:1])
    assert not [w for w in caught if "type hint" in str(w.message).lower()]
    version = mlflow.register_model(info.model_uri, "export-test")
    MlflowClient(store.uri).set_registered_model_alias("export-test", "champion", version.version)
    mlflow.set_tracking_uri(None)  # load_model takes the store from its argument, not MLflow's state
    mlflow.set_registry_uri(None)
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")  # where MLflow's default store would appear
    for uri in ("models:/export-test@champion", f"runs:/{run.info.run_id}/model", info.model_uri):
        loaded = load_model(uri, tracking_uri=store.uri)
        pd.testing.assert_frame_equal(loaded.predict(data[0]), before, check_exact=True)
    with pytest.raises(InputError, match=r"models:/nothing@champion: cannot load .*train first"):
        load_model("models:/nothing@champion", tracking_uri=store.uri)
    assert list((tmp_path / "cwd").iterdir()) == []

    # the registry read without MLflow finds the folder MLflow itself resolves, or says it cannot
    download_uri = MlflowClient(store.uri).get_model_version_download_uri("export-test", version.version)
    resolved = Path(urlparse(download_uri).path)  # a file: URI here
    assert registered_model_folder(store.uri, "export-test", alias="champion") == resolved
    assert registered_model_folder(store.uri, "export-test", version=int(version.version)) == resolved
    assert registered_model_folder(store.uri, "export-test", alias="staging") is None
    assert registered_model_folder(store.uri, "nothing", version=1) is None
    assert registered_model_folder("http://127.0.0.1:1", "export-test", alias="champion") is None
    probe = (
        "import sys; from gearml.tracking.loading import load_model; "
        f"load_model('models:/export-test@champion', tracking_uri={store.uri!r}); "
        "print('mlflow' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert done.stdout.strip() == "False", done.stderr


def test_mlflow_models_predict_cli(saved, tmp_path):
    """``mlflow models predict`` serves the exported folder offline (``--env-manager local``)."""
    import mlflow.pyfunc

    _, folder, _, _ = saved["lda"]
    signals, _ = example_signals(fs_hz=FS, seed=3)
    x = np.stack([signals["acc_x"][-2:], signals["acc_y"][-2:]], axis=1)  # level-2 records, (2, 2, n)
    request = tmp_path / "in.json"
    request.write_text(json.dumps({"inputs": x.tolist(), "params": {"fs_hz": FS}}))
    out = tmp_path / "out.json"
    # this interpreter's mlflow (the gearml it imports is this one, not another on the PATH)
    cmd = [sys.executable, "-m", "mlflow", "models", "predict", "-m", str(folder), "-t", "json"]
    cmd += ["--env-manager", "local"]
    subprocess.run([*cmd, "-i", str(request), "-o", str(out)], check=True, capture_output=True, timeout=180)
    predictions = json.loads(out.read_text())["predictions"]
    assert [p["label"] for p in predictions] == ["damage2", "damage2"]
    assert all(sum(p[f"proba_{c}"] for c in CLASS_NAMES) == pytest.approx(1) for p in predictions)
    # the same pyfunc entry point with a wrong rate: a clear error, not a prediction
    with pytest.raises(ValueError, match="trained at 1024 Hz"):
        mlflow.pyfunc.load_model(str(folder)).predict(x, params={"fs_hz": 2000.0})


def test_tracking_imports_no_feature_or_model_code():
    """gearml.tracking is MLflow I/O: importing it loads no feature family, no union, no model code
    (those come in only when a model is loaded); the family registry it trusts is a table of names."""
    code = (
        "import sys, gearml.tracking.export, gearml.tracking.loading, gearml.tracking.runs, "
        "gearml.tracking.store; print(' '.join(sorted(m for m in sys.modules if m.startswith('gearml.'))))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    loaded = set(done.stdout.split())
    assert not {m for m in loaded if m.startswith(("gearml.learning", "gearml.datasets", "gearml.physics"))}
    assert {m for m in loaded if m.startswith("gearml.features")} == {
        "gearml.features",
        "gearml.features.families",
    }


def test_skops_trusted_defaults_are_the_same_with_the_fast_module_lookup():
    """skops_io's import-time module search (_fast_whichmodule) gives skops' own default trusted types
    (the scipy and numpy ufuncs, dtypes, scikit-learn internals), each process importing skops one way."""
    code = (
        "import sys, json, sklearn.base, pandas\n"
        "from gearml.tracking.loading import skops_io\n"
        "skops_io(fast_lookup=sys.argv[1] == 'fast')\n"
        "import skops.io._trusted_types as T\n"
        "print(json.dumps([T.SCIPY_UFUNC_TYPE_NAMES, T.NUMPY_UFUNC_TYPE_NAMES, T.NUMPY_DTYPE_TYPE_NAMES,"
        " T.SKLEARN_INTERNAL_TYPE_NAMES, T.PRIMITIVE_TYPE_NAMES, T.CONTAINER_TYPE_NAMES]))\n"
    )
    lists = {
        how: json.loads(
            subprocess.run(
                [sys.executable, "-c", code, how], capture_output=True, text=True, check=True
            ).stdout
        )  # fmt: skip
        for how in ("fast", "skops")
    }
    assert lists["fast"] == lists["skops"]
    assert len(lists["fast"][0]) > 100  # the scipy.special ufuncs were found, not left out


def test_the_fast_module_lookup_answers_as_skops():
    import types

    import numpy as np
    import scipy.special

    from gearml.tracking.loading import _fast_whichmodule, skops_io

    skops_io()
    from skops.io._utils import whichmodule

    for name in ("gamma", "erf", "xlogy", "expit"):
        ufunc = getattr(scipy.special, name)
        assert _fast_whichmodule(ufunc, ufunc.__name__, whichmodule) == whichmodule(ufunc, ufunc.__name__)
    assert _fast_whichmodule(np.add, "add", whichmodule) == "numpy"
    lonely = types.SimpleNamespace(__name__="gearml_no_such_object")
    lonely.__module__ = None
    assert _fast_whichmodule(lonely, "gearml_no_such_object", whichmodule) == "__main__"
