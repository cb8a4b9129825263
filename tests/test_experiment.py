"""The experiment schema (unknown keys and bad values name the key) and the grouped inner search.

GroupedGridSearch takes its groups from the routed ``conditions``: grouped by recording, or leaving one
condition out, so a tuned model's choice never uses a record of its validation group.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import sklearn
from factories import example_config

from gearml.errors import InputError
from gearml.learning.pipelines import build_pipeline
from gearml.learning.schema import config_from_dict

REPO = Path(__file__).resolve().parents[1]


def _provide(config, **kwargs):
    """The experiment's dataset, provided as a training run provides it."""
    from gearml.datasets.provision import provide_dataset

    return provide_dataset(config.dataset, base_dir=config.base_dir, source=config.source, **kwargs)


def _twin_problem(n_groups=40, seed=0):
    """Random labels per recording, two near-identical records per recording: only memorising the twin
    predicts anything, so an ungrouped inner CV rewards 1-NN while a grouped one sees chance."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(size=(n_groups, 5))
    labels = np.tile([0, 1], n_groups // 2)
    X = np.repeat(centres, 2, axis=0) + 1e-3 * rng.normal(size=(2 * n_groups, 5))
    y = np.repeat(labels, 2)
    conditions = pd.DataFrame({"recording_id": np.repeat([f"rec{i}" for i in range(n_groups)], 2)})
    return X, y, conditions


def test_grouped_grid_search_groups_by_recording():
    from gearml.learning.models import make_tuned_model

    X, y, conditions = _twin_problem()
    grid = {"n_neighbors": [1, 15]}
    leaky = make_tuned_model("knn", param_grid=grid, random_state=0).fit(X, y).named_steps["tune"]
    with sklearn.config_context(enable_metadata_routing=True):
        grouped = (
            make_tuned_model("knn", param_grid=grid, random_state=0)
            .fit(X, y, conditions=conditions)
            .named_steps["tune"]
        )
    assert not leaky.grouped_ and grouped.grouped_
    assert leaky.best_params_ == {"clf__n_neighbors": 1} and leaky.best_score_ > 0.7  # the twin leaks
    assert grouped.best_score_ < 0.6  # chance is 0.5: no twin across inner folds
    assert grouped.n_splits_ == 3 and list(grouped.classes_) == [0, 1]
    best = grouped.best_estimator_
    assert best.named_steps["clf"].n_neighbors == grouped.best_params_["clf__n_neighbors"]
    assert np.array_equal(grouped.predict(X), best.predict(X))


def _load_flip_problem(n_loads=4, recordings=2, records=2):
    """x0 = 10 x load, x1 = +-1 coding the class with a sign that flips from one load to the next: a
    held-out load's 1-nearest neighbour is at the adjacent load with the same x1, i.e. the other class
    (accuracy 0), while any other recording of the same load and class sits on the same point (accuracy 1)."""
    rows, y, recs, loads = [], [], [], []
    for load in range(n_loads):
        for c in (0, 1):
            for r in range(recordings):
                for k in range(records):
                    x1 = (1.0 if c == 0 else -1.0) * (1.0 if load % 2 == 0 else -1.0)
                    rows.append([10.0 * load, x1 + 1e-3 * (r + 0.1 * k)])
                    y.append(c)
                    recs.append(f"L{load}c{c}r{r}")
                    loads.append(100.0 * load)
    conditions = pd.DataFrame({"recording_id": recs, "load_nm": loads})
    return np.array(rows), np.array(y), conditions


def test_grouped_grid_search_inner_leave_one_load_out():
    from sklearn.model_selection import StratifiedGroupKFold

    from gearml.learning import GroupedGridSearch, make_model, make_tuned_model

    X, y, conditions = _load_flip_problem()
    grid = {"n_neighbors": [1]}
    with sklearn.config_context(enable_metadata_routing=True):
        by_recording = (
            make_tuned_model("knn", param_grid=grid, random_state=0)
            .fit(X, y, conditions=conditions)
            .named_steps["tune"]
        )
        by_load = make_tuned_model("knn", param_grid=grid, inner="load").fit(X, y, conditions=conditions)
        by_load = by_load.named_steps["tune"]
    # grouped 3-fold: a validation record is right iff its (load, class) twin recording is in training
    recs = conditions["recording_id"].to_numpy()
    cv = StratifiedGroupKFold(n_splits=3, shuffle=True, random_state=0)
    cells = np.array([r[:-2] for r in recs])  # "L{load}c{class}"
    expected = np.mean(
        [np.isin(cells[test], cells[train]).mean() for train, test in cv.split(X, y, groups=recs)]
    )
    assert by_recording.grouped_ and by_recording.n_splits_ == 3
    assert by_recording.best_score_ == pytest.approx(expected) and expected > 0.0
    assert by_load.grouped_ and by_load.n_splits_ == 4  # one inner fold per load
    assert by_load.best_score_ == 0.0
    assert by_load.cv_results_["split_test_scores"][0].tolist() == [0.0] * 4  # every held-out load wrong
    assert np.array_equal(by_load.predict(X), y)  # refit on every load: the twins are there

    knn = make_model("knn")
    with pytest.raises(ValueError, match="needs conditions"):
        GroupedGridSearch(knn, {"clf__n_neighbors": [1]}, inner="load").fit(X, y)
    with pytest.raises(ValueError, match="condition 'speed'"):
        GroupedGridSearch(knn, {"clf__n_neighbors": [1]}, inner="speed").fit(X, y, conditions=conditions)
    one_load = (conditions["load_nm"] == 0).to_numpy()
    with pytest.raises(ValueError, match="at least 2 values"):
        GroupedGridSearch(knn, {"clf__n_neighbors": [1]}, inner="load").fit(
            X[one_load], y[one_load], conditions=conditions[one_load]
        )
    mixed = conditions.assign(recording_id="r0")
    with pytest.raises(ValueError, match="span several load_nm"):
        GroupedGridSearch(knn, {"clf__n_neighbors": [1]}, inner="load").fit(X, y, conditions=mixed)


def test_tuning_grids_are_equally_sized_for_the_kernel_pair():
    from itertools import product

    from gearml.learning.models import TUNING_GRIDS, make_tuned_model

    sizes = {name: len(list(product(*grid.values()))) for name, grid in TUNING_GRIDS.items()}
    assert sizes["kfda"] == sizes["kpca_lda"] == 20
    assert TUNING_GRIDS["kfda"]["clf__gamma"] == TUNING_GRIDS["kpca_lda"]["kpca__gamma"]
    with pytest.raises(ValueError, match="no default tuning grid"):
        make_tuned_model("lda")
    with pytest.raises(ValueError, match="unknown parameter"):
        make_tuned_model("kfda", param_grid={"gama": [1.0]})


def test_per_model_ranking_and_feature_overrides():
    raw = example_config(models=("kfda",))
    raw["models"] += [
        {"name": "kfda", "run_name": "kfda_all", "ranking": {}},
        {"name": "lda", "ranking": {"method": "mutual_info", "k": 3}, "features": {"baseline": "change"}},
    ]
    config = config_from_dict(raw)
    default, none, own = config.models
    assert config.ranking_of(default) == {"method": "fisher", "k": "all"}
    assert config.ranking_of(none) is None
    pipeline = build_pipeline(config, own, 1024.0, ("acc_x", "acc_y"))
    assert pipeline.named_steps["select"].method == "mutual_info"
    assert pipeline.named_steps["features"].baseline == "change"
    assert config.model_features(default).baseline == "none"
    assert [name for name, _ in build_pipeline(config, none, 1024.0, ("acc_x",)).steps] == [
        "features",
        "scale",
        "clf",
    ]


def test_which_models_the_change_percentage_analysis_describes():
    """The experiment's change-percentage figure is of the [features] set: it belongs to the runs of models
    extracting that set with the same extractor keywords (a soft vote: any member), not to the others."""
    raw = example_config(models=("lda",))
    raw["models"] += [
        {"name": "lda", "run_name": "baseline", "features": {"baseline": "change"}},
        {"name": "lda", "run_name": "bands", "features": {"set": "order_bands"}},
        {"name": "lda", "run_name": "shifted", "features": {"set": "paper", "band_offset": 0.5}},
        {"name": "lda", "run_name": "vote", "members": [{"set": "order_bands"}, {"set": "paper"}]},
        {"name": "lda", "run_name": "bands_vote", "members": [{"set": "order_bands"}, {"set": "hz_bands"}]},
    ]
    config = config_from_dict(raw)
    reads = {m.label: config.reads_experiment_features(m) for m in config.models}
    assert reads == {
        "lda": True,
        "baseline": True,  # the same features, against the healthy reference
        "bands": False,
        "shifted": False,
        "vote": True,
        "bands_vote": False,
    }
    assert [f.set for f in config.member_features(config.models[-1])] == ["order_bands", "hz_bands"]


@pytest.mark.parametrize(
    ("raw", "match"),
    [
        ({"dataset": {"name": "x"}}, "models"),
        ({"dataset": {"name": "x"}, "models": [{"nam": "lda"}]}, "no 'name'"),
        ({"dataset": {}, "models": [{"name": "lda"}]}, r"\[dataset\] name"),
        (
            {"dataset": {"name": "x"}, "models": [{"name": "lda"}], "evaluation": {"schemes": ["kfold"]}},
            "kfold",
        ),
        ({"dataset": {"name": "x"}, "models": [{"name": "lda"}], "extra": {}}, "config.extra"),
        # issue 12: an unknown key in [experiment] used to be ignored (and a new version registered)
        (
            {"experiment": {"nmae": "x"}, "dataset": {"name": "x"}, "models": [{"name": "lda"}]},
            "experiment.nmae",
        ),
        ({"dataset": {"name": "x", "chanels": ["a"]}, "models": [{"name": "lda"}]}, "dataset.chanels"),
        ({"dataset": {"name": "x"}, "models": [{"name": "lda", "tune": {"gamma": []}}]}, "tune must be"),
        ({"dataset": {"name": "x"}, "models": [{"name": "kfda", "inner": "load"}]}, "only used with tune"),
        ({"dataset": {"name": "x"}, "models": [{"name": "xgboost"}]}, "model name must be one of"),
        (
            {"dataset": {"name": "x"}, "models": [{"name": "lda"}, {"name": "lda"}]},
            "run names must be unique",
        ),
        ({"dataset": {"name": "../x"}, "models": [{"name": "lda"}]}, "starts with '.'"),
        ({"dataset": {"name": "x"}, "models": [{"name": "lda", "run_name": "a/b"}]}, "path separator"),
        (
            {"dataset": {"name": "x"}, "features": {"set": "papr"}, "models": [{"name": "lda"}]},
            "features must",
        ),
        (
            {"dataset": {"name": "x"}, "features": {"spectrm": "power"}, "models": [{"name": "lda"}]},
            "spectrm",
        ),
        (
            {"dataset": {"name": "x"}, "features": {"baseline": "yes"}, "models": [{"name": "lda"}]},
            "baseline",
        ),
        ({"dataset": {"name": "x"}, "ranking": {"methd": "fisher"}, "models": [{"name": "lda"}]}, "methd"),
        # ranking values are checked when the config is read, not when the first fold is fitted
        (
            {"dataset": {"name": "x"}, "ranking": {"k": "eight"}, "models": [{"name": "lda"}]},
            r"\[ranking\] k must be a positive integer or 'all', got 'eight'",
        ),
        (
            {"dataset": {"name": "x"}, "ranking": {"method": "fishr"}, "models": [{"name": "lda"}]},
            r"\[ranking\] method must be one of",
        ),
        (
            {"dataset": {"name": "x"}, "models": [{"name": "lda", "ranking": {"k": 0}}]},
            r"\[models\[0\].ranking\] k must be a positive integer or 'all', got 0",
        ),
        ({"dataset": {"name": "x"}, "evaluation": {"cv_folds": 1}, "models": [{"name": "lda"}]}, "cv_folds"),
        ({"experiment": {"seed": "0"}, "dataset": {"name": "x"}, "models": [{"name": "lda"}]}, "integer"),
        (
            {
                "experiment": {"primary": "grouped_cv"},
                "dataset": {"name": "x"},
                "models": [{"name": "lda"}],
                "evaluation": {"schemes": ["leave_one_load_out"]},
            },
            "primary",
        ),
        (
            {"dataset": {"name": "x"}, "models": [{"name": "lda", "schemes": ["grouped_cv"]}]},
            "hold the primary 'leave_one_load_out'",
        ),
        (
            {"dataset": {"name": "x"}, "models": [{"name": "lda", "schemes": ["leave_one_speed_out"]}]},
            "must be among the \\[evaluation\\] schemes",
        ),
        # a classifier candidate of a grid is checked when the config is read, not after the dataset
        (
            {"dataset": {"name": "x"}, "models": [{"name": "lda", "tune": {"clf": ["lda", "random_frest"]}}]},
            "tune.clf candidate 'random_frest': model name must be one of",
        ),
        (
            {
                "dataset": {"name": "x"},
                "models": [{"name": "lda", "tune": {"clf": [{"name": "random_forest", "n_trees": 5}]}}],
            },
            r"tune.clf candidate .*unknown parameter\(s\) \['clf__n_trees'\]",
        ),
        (
            {"dataset": {"name": "x"}, "models": [{"name": "lda", "tune": {"clf": [{"n_estimators": 5}]}}]},
            "needs a registry 'name'",
        ),
        (
            {"experiment": {"seed": -1}, "dataset": {"name": "x"}, "models": [{"name": "lda"}]},
            r"\[experiment\] seed must be an integer in \[0, 2\*\*32 - 1\], got -1",
        ),
        (
            {"experiment": {"seed": 2**32}, "dataset": {"name": "x"}, "models": [{"name": "lda"}]},
            r"seed must be an integer in \[0, 2\*\*32 - 1\], got 4294967296",
        ),
        # an empty name is refused, never replaced by the default
        (
            {"experiment": {"registered_model": " "}, "dataset": {"name": "x"}, "models": [{"name": "lda"}]},
            r"\[experiment\] registered_model is empty; give one or leave the key out",
        ),
        (
            {"experiment": {"name": ""}, "dataset": {"name": "x"}, "models": [{"name": "lda"}]},
            r"\[experiment\] name is empty",
        ),
    ],
)
def test_bad_config_names_the_key(raw, match):
    with pytest.raises(InputError, match=match):
        config_from_dict(raw)


#: Bad keys only the data can refuse: every model's pipeline is built against what the dataset will hold.
DATA_CHECKED = [
    (
        {"models": [{"name": "lda", "params": {"alpha": 1.0}}]},
        r"\[\[models\]\] lda \(models\[0\]\) params: unknown",
    ),
    ({"features": {"set": "classical"}}, r"\[\[models\]\] lda \(models\[0\]\) features: .*need gear"),
    (
        {"features": {"set": "angle", "gearbox": "experiments/gearboxes/none.toml"}},
        "none.toml: no such config",
    ),
    ({"features": {"set": "angle"}}, "need a gearbox"),
    ({"features": {"spectrum": "loud"}}, "spectrum must be 'amplitude' or 'power'"),
    (
        {"features": {"set": "hz_bands", "family_params": {"hz_bands": {"width": 2}}}},
        r"family_params\['hz_bands'\]",
    ),
    ({"dataset": {"channels": ["sun2_accel", "nope"]}}, r"\[dataset\] channels \['nope'\] not among"),
    (
        {"models": [{"name": "kfda", "tune": {"gammma": [1.0]}}]},
        r"kfda \(models\[0\]\) tune: .*\['clf__gammma'\]",
    ),
    ({"features": {"tachometer_channel": "x"}}, "tachometer_channel 'x' is not one of the channels"),
    # a value scikit-learn would refuse at fit (a traceback after the dataset is made)
    (
        {"models": [{"name": "lda", "params": {"solver": "nope"}}]},
        r"\(models\[0\]\) params: model 'lda': The 'solver' parameter of LinearDiscriminantAnalysis must",
    ),
]


@pytest.mark.parametrize(("change", "match"), DATA_CHECKED)
def test_keys_are_checked_against_the_data_before_any_work(tmp_path, change, match):
    """The default experiment with one bad key: refused in seconds by the config check, naming the file and
    the key, with no dataset generated (the data facts come from the dataset config alone)."""
    import time

    from gearml.configfile import read_file
    from gearml.learning.pipelines import check_experiment
    from gearml.learning.schema import DEFAULT_CONFIG, REPO_ROOT

    raw = read_file(DEFAULT_CONFIG)
    raw["models"] = [{"name": "lda"}]
    for table, values in change.items():
        raw[table] = values if table == "models" else {**raw[table], **values}
    start = time.perf_counter()
    with pytest.raises(InputError, match=match) as refused:
        check_experiment(config_from_dict(raw, "bad.toml", REPO_ROOT), datasets_dir=tmp_path / "datasets")
    assert time.perf_counter() - start < 5.0
    assert str(refused.value).startswith("bad.toml: ")
    assert not (tmp_path / "datasets").exists()


def test_train_refuses_a_bad_config_before_the_dataset_and_the_store(tmp_path, capsys):
    """``gearml train`` with a classifier parameter its data cannot take: exit 1 in under 5 s, one line
    naming the file and key, neither the dataset nor the tracking store made."""
    import time

    from gearml.cli import main

    config = tmp_path / "bad.toml"
    text = (REPO / "experiments" / "default.toml").read_text()
    text = text.replace('name = "kfda"\n', 'name = "kfda"\nparams = { regg = 1.0 }\n', 1)
    config.write_text(text.replace('"experiments/datasets/', f'"{REPO}/experiments/datasets/'))
    start = time.perf_counter()
    code = main(
        [
            "train",
            "--config",
            str(config),
            "--datasets-dir",
            str(tmp_path / "datasets"),
            "--tracking-uri",
            f"sqlite:///{tmp_path / 'mlruns' / 'mlflow.db'}",
        ]
    )
    assert time.perf_counter() - start < 5.0 and code == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith(
        f"gearml train: error: {config}: [[models]] kfda (models[0]) params: unknown parameter"
    )
    assert len(err.splitlines()) == 1
    assert not (tmp_path / "datasets").exists() and not (tmp_path / "mlruns").exists()


def _recordings(folder, seed=0):
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    for cls in "hb":
        np.savez(folder / f"{cls}_1.npz", fs_hz=1000.0, x=rng.standard_normal(4000))
    return folder


def _import_config(path, **import_options):
    raw = example_config(dataset="rig")
    raw["dataset"]["import"] = {
        "kind": "recordings",
        "path": str(path),
        "label_pattern": r"(?P<label>[hb])_",
        "label_map": {"h": "healthy", "b": "broken"},
        "record_duration_s": 1.0,
        **import_options,
    }
    return config_from_dict(raw)


def test_an_imported_dataset_is_reused_only_with_the_settings_it_was_imported_with(tmp_path, capsys):
    """A changed import setting, source folder, exclusion or source file is refused, not answered with the
    stale dataset (the audit swapped label_map and got the old labels back)."""
    root = tmp_path / "datasets"
    src = _recordings(tmp_path / "rig")
    first = _provide(_import_config(src), datasets_dir=root, progress=False)
    assert sorted(first.metadata["label"].unique()) == ["broken", "healthy"]
    written = (first.path / "manifest.json").stat()
    again = _provide(_import_config(src), datasets_dir=root, progress=False)
    assert again.n_records == first.n_records == 8  # the same settings: reused, not imported again
    now = (again.path / "manifest.json").stat()
    assert (now.st_ino, now.st_mtime_ns) == (written.st_ino, written.st_mtime_ns)
    refused = {
        "was imported with label_map=.*, this import asks for .*delete the folder to re-import": {
            "label_map": {"h": "broken", "b": "healthy"}
        },
        "was imported with overlap=0.0, this import asks for 0.5": {"overlap": 0.5},
        "was imported with record_duration_s=1.0, this import asks for 0.5": {"record_duration_s": 0.5},
        "was imported with fs_hz=None, this import asks for 2000": {"fs_hz": 2000.0},
        "was imported with units=": {"units": "m/s^2"},
        r"holds files this import leaves out \(b_1.npz in .*rig\)": {"exclude": ["b_*"]},
    }
    for message, change in refused.items():
        with pytest.raises(InputError, match=message):
            _provide(_import_config(src, **change), datasets_dir=root, progress=False)
    other = _recordings(tmp_path / "other_rig", seed=1)
    with pytest.raises(InputError, match=r"holds files this import leaves out \(b_1.npz, h_1.npz in .*rig\)"):
        _provide(_import_config(other), datasets_dir=root, progress=False)
    (src / "h_2.npz").write_bytes((src / "h_1.npz").read_bytes())
    with pytest.raises(InputError, match=r"lacks files this import reads \(h_2.npz in "):
        _provide(_import_config(src), datasets_dir=root, progress=False)
    (src / "h_2.npz").unlink()
    original = (src / "b_1.npz").read_bytes()
    (src / "b_1.npz").write_bytes((src / "h_1.npz").read_bytes())  # the file was replaced
    with pytest.raises(InputError, match=r"was imported from files changed since \(b_1.npz in "):
        _provide(_import_config(src), datasets_dir=root, progress=False)
    (src / "b_1.npz").write_bytes(original)  # its content back (a new modification time): the same file
    assert _provide(_import_config(src), datasets_dir=root, progress=False).n_records == 8
    assert (first.path / "manifest.json").stat().st_mtime_ns == written.st_mtime_ns  # refusals wrote nothing
    # the source gone (recordings archived, the import kept): used as imported, and said so
    capsys.readouterr()
    moved = src.rename(tmp_path / "archived")
    assert _provide(_import_config(src), datasets_dir=root, progress=False).n_records == 8
    assert "is not here; using it as imported, unchecked" in capsys.readouterr().err
    moved.rename(src)


def test_an_import_with_a_manifest_is_reused_only_while_the_manifest_is_unchanged(tmp_path):
    from gearml.datasets.importing import import_recordings

    src = _recordings(tmp_path / "rig")
    manifest = src / "labels.csv"
    manifest.write_text("file,label\nh_1.npz,healthy\nb_1.npz,broken\n")
    options = dict(manifest=manifest, record_duration_s=1.0, datasets_dir=tmp_path / "datasets")
    first = import_recordings(src, "rig", **options)
    assert import_recordings(src, "rig", reuse=True, **options).n_records == first.n_records
    manifest.write_text("file,label\nh_1.npz,broken\nb_1.npz,healthy\n")
    with pytest.raises(InputError, match="was imported from another manifest or its content changed"):
        import_recordings(src, "rig", reuse=True, **options)
    with pytest.raises(InputError, match="give overwrite or reuse, not both"):
        import_recordings(src, "rig", reuse=True, overwrite=True, **options)


def test_a_dataset_imported_before_requests_were_recorded_is_not_reused(tmp_path):
    import json

    root = tmp_path / "datasets"
    src = _recordings(tmp_path / "rig")
    first = _provide(_import_config(src), datasets_dir=root, progress=False)
    manifest = json.loads((first.path / "manifest.json").read_text())
    del manifest["config"]["request"]
    (first.path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(InputError, match="was imported before gearml recorded its imports' settings"):
        _provide(_import_config(src), datasets_dir=root, progress=False)


def test_a_training_run_never_replaces_a_dataset_of_another_kind(tmp_path):
    """A generated dataset of the same name would replace imported recordings (and --data an import would
    replace a simulation): refused, the folder untouched."""
    from gearml.datasets import write_dataset
    from gearml.datasets.metadata import RecordingInfo, metadata_table, record_metadata

    root = tmp_path / "datasets"
    src = _recordings(tmp_path / "rig")
    imported = _provide(_import_config(src), datasets_dir=root, progress=False)
    before = (imported.path / "manifest.json").read_bytes()
    generation = tmp_path / "rig_generation.toml"
    generation.write_text('name = "rig"\n[grid]\ncrack_levels = [0.0, 0.5]\n')
    raw = example_config(dataset="rig")
    raw["dataset"]["generate"] = str(generation)
    with pytest.raises(
        InputError, match="is of kind 'import', and this experiment would generate it as kind 'simulation'"
    ):
        _provide(config_from_dict(raw), datasets_dir=root, progress=False)
    assert (imported.path / "manifest.json").read_bytes() == before
    meta = metadata_table([record_metadata(RecordingInfo("r0", "healthy", 0, "simulation"), [0.0, 1.0])])
    write_dataset(root / "sim", {"x": np.zeros((2, 8))}, meta, 1000.0, extra={"kind": "simulation"})
    raw = example_config(dataset="sim")
    raw["dataset"]["import"] = {"kind": "recordings", "path": str(src), "label_pattern": r"(?P<label>[hb])_"}
    with pytest.raises(
        InputError,
        match="is of kind 'simulation', and this experiment would import --data into it as kind 'import'",
    ):
        _provide(config_from_dict(raw), datasets_dir=root, data_dir=src, progress=False)
