"""Training experiments: a typed schema read from TOML and the runner ``run_experiment(config)``.

An experiment names a dataset (generated from a dataset config or imported from recordings), the
features, the ranking, the evaluation schemes and the models. :func:`run_experiment` provides the
dataset, evaluates every model as the object it exports (a pipeline from raw records to damage levels,
refitted in every fold), fits it on all records and returns an :class:`ExperimentResult`
(``to_dataframe()``, ``plot()``, ``champion``). MLflow logging lives in :mod:`gearml.tracking.runs`,
the command line in :mod:`gearml.commands.train`.

Config (TOML; relative paths against the repository, the parent of ``experiments/``)::

    [experiment]  name, registered_model, primary (a scheme), seed
    [dataset]     name, generate = "<dataset config>.toml" | [dataset.import] kind = "recordings" |
                  "spectraquest" plus the importer's keywords; channels = [...] (default: all but a
                  tachometer); replace_stale = true (regenerate a generated dataset whose config changed)
    [features]    set = "paper" | "classical" | "all" | [names]; baseline = "none" | "change";
                  condition_inputs = [...]; any other FeatureExtractor keyword
    [ranking]     RankingSelector keywords (method, k, ...); omitted = no selection step
    [evaluation]  schemes = ["grouped_cv", "leave_one_load_out", "leave_one_speed_out", ...]; cv_folds;
                  noise_snr_db = [...] (white noise added to the primary scheme's test records);
                  reference_fraction (baseline mode: share of each healthy recording used as reference)
    [[models]]    name (gearml.learning.make_model), run_name, params = {...}, ranking = {...} (replaces
                  [ranking]; {} = none), features = {...} (overrides [features] keys), tune = true |
                  {<param> = [...]} (chosen by an inner CV inside every fit), inner = "recording" | a
                  condition ("load", ...), members = [{...}, ...] (a soft vote), schemes = [...] (a
                  subset of [evaluation] schemes holding the primary; default all)
"""

from __future__ import annotations

import contextlib
import inspect
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gearml.configfile import check_keys, convert, read_file, read_table
from gearml.errors import InputError

from .evaluation import (
    GROUPED_CV,
    EvaluationResult,
    NoiseCurve,
    accuracy_by_noise,
    evaluate,
    noise_robustness,
    reference_mask,
    scheme_condition,
    scheme_splits,
)

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = REPO_ROOT / "experiments" / "default.toml"
DEFAULT_SCHEMES = (GROUPED_CV, "leave_one_load_out")
BASELINE_MODES = ("none", "change")
#: [features] keys that are not FeatureExtractor keywords.
FEATURE_KEYS = ("set", "baseline", "representation", "condition_inputs")
#: Conditions an ``inner = "auto"`` search may leave out, after the outer scheme's own.
AUTO_INNER_CONDITIONS = ("load", "speed")


# ----------------------------------------------------------------------------------------------------------
# schema


@dataclass(frozen=True)
class ModelSpec:
    """One model of an experiment: ``name`` for ``make_model``, its ``params``, the run name, an optional
    ``ranking`` replacing the experiment's (``{}`` = no ranking step), ``features`` overriding [features]
    keys, and ``tune``: None (fixed parameters), True (``TUNING_GRIDS[name]``) or a grid, searched by an
    inner cross-validation ``inner`` inside every fit: "recording", a condition such as "load", a list of
    conditions (the first with 3 or more values left out), or "auto" (the outer scheme's condition first,
    then load and speed). ``members``: feature overrides, one per member of a soft-vote ensemble of the
    model (each member its own features and, when tuned, its own in-fold choice). ``schemes``: the
    experiment's evaluation schemes this model is scored on (empty = all; the primary is always one)."""

    name: str
    run_name: str | None = None
    params: dict = field(default_factory=dict)
    ranking: dict | None = None
    features: dict = field(default_factory=dict)
    tune: bool | dict | None = None
    inner: str | tuple[str, ...] = "recording"
    members: tuple[dict, ...] = ()
    schemes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        from .baselines import MODEL_NAMES, TUNING_GRIDS, check_step_candidates

        if self.name not in MODEL_NAMES:
            raise ValueError(f"model name must be one of {MODEL_NAMES}, got {self.name!r}")
        tune = self.tune
        if tune is False:
            object.__setattr__(self, "tune", None)
        elif tune is True and self.name not in TUNING_GRIDS:
            raise ValueError(f"model {self.name!r} has no default tuning grid; give tune = {{param = [...]}}")
        elif isinstance(tune, dict) and (
            not tune or not all(isinstance(v, list) and v for v in tune.values())
        ):
            raise ValueError(f"tune must be true or a table of non-empty candidate lists, got {tune!r}")
        if isinstance(self.tune, dict):
            check_step_candidates(self.name, self.tune)
        if self.inner != "recording" and self.tune is None:
            raise ValueError("inner is only used with tune")
        if any(not isinstance(m, dict) for m in self.members) or len(self.members) == 1:
            raise ValueError("members must be two or more tables of feature overrides")

    @property
    def label(self) -> str:
        return self.run_name or self.name


@dataclass(frozen=True)
class DatasetSpec:
    """The experiment's dataset: ``name`` under ``datasets/``, made by ``generate`` (a dataset config
    path) or ``import_`` (importer keywords, TOML table ``[dataset.import]``), or already present."""

    name: str
    generate: str | None = None
    import_: dict | None = None
    channels: tuple[str, ...] | None = None
    replace_stale: bool = True

    def __post_init__(self) -> None:
        from gearml.paths import check_name

        check_name(self.name, "name")  # read_table names the [dataset] table
        if self.generate is not None and self.import_ is not None:
            raise ValueError("give at most one of 'generate' and 'import'")


@dataclass(frozen=True)
class FeatureSpec:
    """Features of every model: ``set`` (paper / classical / all / order_bands / angle / names), the
    baseline mode and representation (``gearml.features.conditioned``), the condition inputs and further
    ``FeatureExtractor`` keywords (``extractor``)."""

    set: str | tuple[str, ...] = "paper"
    baseline: str = "none"
    representation: str = "linear"
    condition_inputs: tuple[str, ...] = ()
    extractor: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        from gearml.features.conditioned import REPRESENTATIONS

        if self.baseline not in BASELINE_MODES:
            raise ValueError(f"baseline must be one of {BASELINE_MODES}, got {self.baseline!r}")
        if self.representation not in REPRESENTATIONS:
            raise ValueError(f"representation must be one of {REPRESENTATIONS}, got {self.representation!r}")
        from gearml.features.transformer import FeatureExtractor, resolve_features

        resolve_features(self.set)
        allowed = set(inspect.signature(FeatureExtractor).parameters) - {
            "fs_hz",
            "n_channels",
            "channel_names",
            "features",
        }
        unknown = sorted(set(self.extractor) - allowed)
        if unknown:
            raise ValueError(f"unknown key(s) {unknown}; allowed: {sorted(allowed | set(FEATURE_KEYS))}")

    def updated(self, overrides: dict, where: str, source: str) -> FeatureSpec:
        """This spec with a model's ``features = {...}`` overrides applied."""
        if not overrides:
            return self
        return _feature_spec({**self.as_table(), **overrides}, where, source)

    def as_table(self) -> dict[str, Any]:
        return {
            "set": self.set,
            "baseline": self.baseline,
            "representation": self.representation,
            "condition_inputs": self.condition_inputs,
            **self.extractor,
        }


@dataclass(frozen=True)
class EvaluationSpec:
    """Schemes (``grouped_cv``, ``leave_one_<condition>_out``), grouped CV folds, the SNRs (dB) of added
    white noise on the primary scheme, and the baseline mode's reference share of healthy recordings."""

    schemes: tuple[str, ...] = DEFAULT_SCHEMES
    cv_folds: int = 5
    noise_snr_db: tuple[float, ...] = ()
    reference_fraction: float = 0.5

    def __post_init__(self) -> None:
        if not self.schemes or len(set(self.schemes)) != len(self.schemes):
            raise ValueError(f"schemes must be distinct and not empty, got {list(self.schemes)}")
        for scheme in self.schemes:
            scheme_condition(scheme)
        if self.cv_folds < 2:
            raise ValueError(f"cv_folds must be >= 2, got {self.cv_folds}")
        if not 0 < self.reference_fraction < 1:
            raise ValueError(f"reference_fraction must be in (0, 1), got {self.reference_fraction}")
        if any(not math.isfinite(s) for s in self.noise_snr_db):
            raise ValueError(f"noise_snr_db must be finite SNRs in dB, got {list(self.noise_snr_db)}")


@dataclass(frozen=True)
class ExperimentConfig:
    """A training experiment (see the module docstring); ``base_dir`` resolves relative paths."""

    name: str
    dataset: DatasetSpec
    models: tuple[ModelSpec, ...]
    registered_model: str = ""
    primary: str = ""
    seed: int = 0
    features: FeatureSpec = field(default_factory=FeatureSpec)
    ranking: dict | None = None
    evaluation: EvaluationSpec = field(default_factory=EvaluationSpec)
    base_dir: Path = REPO_ROOT
    source: str = "<config>"

    def __post_init__(self) -> None:
        from gearml.paths import check_name

        check_name(self.name, "[experiment] name")
        if not self.registered_model:
            object.__setattr__(self, "registered_model", self.name)
        check_name(self.registered_model, "[experiment] registered_model")
        schemes = self.evaluation.schemes
        if not self.primary:
            object.__setattr__(
                self, "primary", "leave_one_load_out" if "leave_one_load_out" in schemes else schemes[0]
            )
        if self.primary not in schemes:
            raise ValueError(f"primary {self.primary!r} must be one of the schemes {list(schemes)}")
        if not self.models:
            raise ValueError("at least one [[models]] entry is required")
        labels = [m.label for m in self.models]
        if len(set(labels)) != len(labels):
            raise ValueError(f"model run names must be unique, got {labels}; set run_name")
        for label in labels:
            check_name(label, "[[models]] run_name")
        for spec in self.models:
            unknown = [s for s in spec.schemes if s not in schemes]
            if (
                unknown
                or len(set(spec.schemes)) != len(spec.schemes)
                or (spec.schemes and self.primary not in spec.schemes)
            ):
                raise ValueError(
                    f"[[models]] {spec.label} schemes {list(spec.schemes)} must be among the [evaluation] "
                    f"schemes {list(schemes)} and hold the primary {self.primary!r}"
                )

    def model_schemes(self, spec: ModelSpec) -> tuple[str, ...]:
        """The schemes ``spec`` is evaluated on, in the [evaluation] order."""
        return tuple(s for s in self.evaluation.schemes if not spec.schemes or s in spec.schemes)

    def resolve(self, path: str | os.PathLike) -> Path:
        """A config path: absolute as given, else relative to the repository (``base_dir``)."""
        p = Path(os.path.expanduser(str(path)))
        return p if p.is_absolute() else self.base_dir / p

    def model_features(self, spec: ModelSpec) -> FeatureSpec:
        return self.features.updated(spec.features, f"[[models]] {spec.label} features", self.source)

    def member_features(self, spec: ModelSpec) -> tuple[FeatureSpec, ...]:
        """The feature spec of every pipeline of ``spec``: its own, or one per soft-vote member."""
        if not spec.members:
            return (self.model_features(spec),)
        return tuple(
            self.features.updated({**spec.features, **overrides}, f"{spec.label} members[{i}]", self.source)
            for i, overrides in enumerate(spec.members)
        )

    def reads_experiment_features(self, spec: ModelSpec) -> bool:
        """Whether a pipeline of ``spec`` extracts the [features] set with the same extractor keywords (the
        features the experiment's change-percentage analysis describes)."""
        return any(
            f.set == self.features.set and f.extractor == self.features.extractor
            for f in self.member_features(spec)
        )

    def ranking_of(self, spec: ModelSpec) -> dict | None:
        ranking = self.ranking if spec.ranking is None else spec.ranking
        return dict(ranking) if ranking else None


_TOP_KEYS = ("experiment", "dataset", "features", "ranking", "evaluation", "models")


def _feature_spec(table: dict, where: str, source: str) -> FeatureSpec:
    table = check_keys(table, set(table), where, source)
    own = {k: table.pop(k) for k in FEATURE_KEYS if k in table}
    return read_table(FeatureSpec, own, where, source, extractor=table)


def config_from_dict(
    raw: dict[str, Any], source: str = "<config>", base_dir: Path | None = None
) -> ExperimentConfig:
    """An :class:`ExperimentConfig` from a parsed TOML mapping; unknown keys and bad values raise
    ``InputError`` naming the table and key."""
    raw = check_keys(raw, _TOP_KEYS, "config", source)
    exp = check_keys(
        raw.get("experiment", {}), ("name", "registered_model", "primary", "seed"), "experiment", source
    )
    ds = dict(
        check_keys(
            raw.get("dataset", {}),
            ("name", "generate", "import", "channels", "replace_stale"),
            "dataset",
            source,
        )
    )
    if "name" not in ds:
        raise InputError(f"{source}: [dataset] name is required")
    if "import" in ds:
        table = ds.pop("import")
        ds["import_"] = check_keys(
            table, set(table) if isinstance(table, dict) else (), "dataset.import", source
        )
    dataset = read_table(DatasetSpec, ds, "dataset", source)
    features = _feature_spec(dict(raw.get("features", {})), "features", source)
    ranking = raw.get("ranking")
    if ranking is not None:
        ranking = check_keys(ranking, set(ranking), "ranking", source)
        _check_ranking(ranking, "ranking", source)
    evaluation = read_table(EvaluationSpec, raw.get("evaluation", {}), "evaluation", source)
    models_raw = raw.get("models", [])
    if not isinstance(models_raw, list):
        raise InputError(f"{source}: models must be an array of tables ([[models]])")
    models = []
    for i, m in enumerate(models_raw):
        where = f"models[{i}]"
        if not isinstance(m, dict) or "name" not in m:
            raise InputError(f"{source}: [[models]] entry {i} has no 'name'")
        spec = read_table(ModelSpec, m, where, source)
        if spec.ranking:
            _check_ranking(spec.ranking, f"{where}.ranking", source)
        features.updated(spec.features, f"{where}.features", source)  # checked now, not mid-run
        for j, member in enumerate(spec.members):
            features.updated({**spec.features, **member}, f"{where}.members[{j}]", source)
        models.append(spec)
    name = exp.get("name", f"gearml-{dataset.name}")
    try:
        return ExperimentConfig(
            name=convert(name, str, "experiment.name", source),
            registered_model=convert(
                exp.get("registered_model", ""), str, "experiment.registered_model", source
            ),
            primary=convert(exp.get("primary", ""), str, "experiment.primary", source),
            seed=convert(exp.get("seed", 0), int, "experiment.seed", source),
            dataset=dataset,
            models=tuple(models),
            features=features,
            ranking=ranking,
            evaluation=evaluation,
            base_dir=base_dir or REPO_ROOT,
            source=source,
        )
    except ValueError as exc:
        raise InputError(f"{source}: {exc}") from exc


def _check_ranking(ranking: dict, where: str, source: str) -> None:
    from .ranking import RankingSelector, check_ranking_values

    parameters = inspect.signature(RankingSelector).parameters
    check_keys(ranking, set(parameters), where, source)
    values = {name: ranking.get(name, parameters[name].default) for name in ("method", "k")}
    try:
        check_ranking_values(**values)
    except ValueError as exc:
        raise InputError(f"{source}: [{where}] {exc}") from exc


def _base_dir(path: Path) -> Path:
    folder = path.resolve().parent
    return folder.parent if folder.name == "experiments" else folder


def load_experiment(path: str | os.PathLike) -> ExperimentConfig:
    """Read and check an experiment TOML (errors name the file and key)."""
    path = Path(path)
    return config_from_dict(read_file(path), source=str(path), base_dir=_base_dir(path))


# ----------------------------------------------------------------------------------------------------------
# dataset


def provide_dataset(
    config: ExperimentConfig,
    *,
    datasets_dir: str | os.PathLike | None = None,
    data_dir: str | os.PathLike | None = None,
    workers: int | None = None,
    progress: bool = True,
):
    """The experiment's dataset: generated (cached by its config), imported on first use, or loaded.

    ``data_dir`` replaces ``[dataset.import] path`` (another folder of recordings in the same layout);
    an existing imported dataset must match the config's rate and record length (else ``InputError``).
    """
    from gearml import datasets

    spec = config.dataset
    if spec.generate is not None:
        if data_dir is not None:
            raise InputError(f"--data: the dataset {spec.name!r} is generated, not imported")
        dataset_config = datasets.load_config(config.resolve(spec.generate))
        if dataset_config.name != spec.name:
            raise InputError(
                f"{config.source}: [dataset] name {spec.name!r} differs from {dataset_config.name!r} "
                f"in {spec.generate}"
            )
        _refuse_replacing(spec.name, datasets_dir, "simulation", "generate")
        return datasets.generate(
            dataset_config,
            datasets_dir=datasets_dir,
            workers=workers,
            overwrite=spec.replace_stale,
            progress=progress,
        )
    if spec.import_ is None:
        if data_dir is not None:
            raise InputError(f"--data: the experiment's dataset {spec.name!r} has no [dataset.import]")
        return datasets.load(spec.name, datasets_dir=datasets_dir)
    options = dict(spec.import_)
    kind = options.pop("kind", "recordings")
    importers = {"recordings": datasets.import_recordings, "spectraquest": datasets.import_spectraquest}
    if kind not in importers:
        raise InputError(
            f"{config.source}: [dataset.import] kind must be one of {sorted(importers)}, got {kind!r}"
        )
    importer = importers[kind]
    source_path = options.pop("path", None)
    exclude = list(options.pop("exclude", []))
    if data_dir is not None:
        source = Path(data_dir)
    elif source_path is not None:
        source = config.resolve(source_path)
    else:
        raise InputError(f"{config.source}: [dataset.import] path is required (or --data DIR)")
    for key in ("manifest_csv",):
        if key in options and options[key] is not None:
            options[key] = (
                str(source / options[key]) if not Path(options[key]).is_absolute() else options[key]
            )
    allowed = set(inspect.signature(importer).parameters) - {"source", "source_dir", "name", "datasets_dir"}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise InputError(
            f"{config.source}: unknown [dataset.import] key(s) {unknown}; allowed: {sorted(allowed)}"
        )
    dataset_name = spec.name
    try:
        dataset = datasets.load(dataset_name, datasets_dir=datasets_dir)
    except FileNotFoundError:
        dataset = None
    if dataset is not None:  # an import reuses or replaces only an import, never another kind
        _refuse_replacing(dataset_name, datasets_dir, "import", "import --data into" if data_dir else "read")
    if dataset is not None and data_dir is None and not source.exists():
        print(
            f"dataset {dataset_name!r}: its source {source} is not here; using it as imported, unchecked",
            file=sys.stderr,
        )
        return dataset
    if not source.exists():
        raise FileNotFoundError(f"[dataset.import] path {source} does not exist (give --data DIR)")
    files: Any = source
    if exclude:  # e.g. hold recordings out for gearml.predict
        from fnmatch import fnmatch

        from gearml.datasets.importing import find_recordings

        found = find_recordings(source)
        files = [p for p in found if not any(fnmatch(p.name, pattern) for pattern in exclude)]
        if len(files) == len(found):
            raise InputError(f"[dataset.import] exclude {exclude} matches no file in {source}")
    replace = dataset is not None and data_dir is not None
    reuse = dataset is not None and data_dir is None  # the same request gives the dataset back, else refused
    if not reuse:
        print(f"dataset {dataset_name!r}: importing {source}", file=sys.stderr)
    return importer(files, dataset_name, datasets_dir=datasets_dir, overwrite=replace, reuse=reuse, **options)


def _refuse_replacing(name: str, datasets_dir, kind: str, action: str) -> None:
    """``InputError`` when dataset ``name`` exists and is not of ``kind`` (``simulation`` / ``import``): a
    training run replaces only what it made the same way (never imported recordings by a simulation)."""
    from gearml.datasets.store import MANIFEST_FILE, dataset_dir

    manifest = dataset_dir(name, datasets_dir) / MANIFEST_FILE
    if not manifest.is_file():
        return
    try:
        found = json.loads(manifest.read_text()).get("kind")
    except (OSError, ValueError, AttributeError):
        found = None
    if found != kind:
        raise InputError(
            f"dataset {name!r} at {manifest.parent} is of kind {found!r}, and this experiment would {action} "
            f"it as kind {kind!r}; rename [dataset] name, or delete the folder yourself if it may go"
        )


# ----------------------------------------------------------------------------------------------------------
# pipelines


def extractor_keywords(config: ExperimentConfig, fspec: FeatureSpec) -> dict[str, Any]:
    """The ``FeatureExtractor`` keywords of a feature spec, a gearbox path resolved like every config path."""
    extra = dict(fspec.extractor)
    if isinstance(extra.get("gearbox"), str):
        extra["gearbox"] = str(config.resolve(extra["gearbox"]))
    return extra


def build_pipeline(
    config: ExperimentConfig,
    spec: ModelSpec,
    fs_hz: float,
    channels: tuple[str, ...],
    tachometer_channel: str | None = None,
):
    """The exported object of a model: ``Pipeline([features, (select), model steps])`` over raw records,
    inside a :class:`~gearml.learning.baselines.GroupedGridSearch` when the model is tuned, and a
    :class:`~gearml.learning.ensemble.SoftVoteClassifier` of such pipelines when it has ``members``."""
    from .ensemble import SoftVoteClassifier

    pipelines = [
        _member_pipeline(config, spec, fspec, fs_hz, channels, tachometer_channel)
        for fspec in config.member_features(spec)
    ]
    if not spec.members:
        return pipelines[0]
    return SoftVoteClassifier([(f"member{i}", p) for i, p in enumerate(pipelines)])


def _member_pipeline(config, spec, fspec, fs_hz, channels, tachometer_channel):
    from gearml.features.conditioned import ConditionAwareFeatures
    from gearml.features.transformer import FeatureExtractor

    from .baselines import make_model, make_tuned_model
    from .ranking import RankingSelector

    extra = extractor_keywords(config, fspec)
    if tachometer_channel is not None:
        extra.setdefault("tachometer_channel", tachometer_channel)
    extractor = FeatureExtractor(
        fs_hz=fs_hz, n_channels=len(channels), channel_names=list(channels), features=fspec.set, **extra
    )
    features = ConditionAwareFeatures(
        extractor,
        baseline=fspec.baseline,
        representation=fspec.representation,
        condition_inputs=fspec.condition_inputs,
    )
    ranking = config.ranking_of(spec)
    selector = None
    if ranking:
        ranking.setdefault("random_state", config.seed)
        selector = RankingSelector(**ranking)
    if spec.tune is None:
        return make_model(
            spec.name, features=features, selector=selector, random_state=config.seed, **spec.params
        )
    return make_tuned_model(
        spec.name,
        features=features,
        selector=selector,
        random_state=config.seed,
        param_grid=None if spec.tune is True else spec.tune,
        inner=inner_scheme(spec, config.primary),
        **spec.params,
    )


def set_inner(pipeline, spec: ModelSpec, scheme: str) -> None:
    """Point a tuned model's inner search (every member's, for an ensemble) at ``scheme``'s condition."""
    if spec.tune is None or spec.inner != "auto":
        return
    members = [m for _, m in pipeline.estimators] if hasattr(pipeline, "estimators") else [pipeline]
    for member in members:
        member.set_params(tune__inner=inner_scheme(spec, scheme))


def inner_scheme(spec: ModelSpec, scheme: str) -> str | tuple[str, ...]:
    """The inner scheme of a tuned model evaluated by ``scheme``: ``inner = "auto"`` puts the scheme's
    own condition first, then :data:`AUTO_INNER_CONDITIONS`."""
    if spec.inner != "auto":
        return spec.inner
    own = scheme_condition(scheme)
    return tuple(dict.fromkeys([c for c in (own, *AUTO_INNER_CONDITIONS) if c is not None]))


# ----------------------------------------------------------------------------------------------------------
# results


@dataclass
class ModelResult:
    """One model of an experiment: its evaluations per scheme, noise curves, the pipeline fitted on all
    records (``exported``) and timings (s)."""

    spec: ModelSpec
    features: FeatureSpec
    evaluations: dict[str, EvaluationResult]
    noise_curves: dict[str, NoiseCurve]
    exported: Any
    fit_seconds: float
    seconds: float
    tuned: dict[str, Any] = field(default_factory=dict)

    @property
    def label(self) -> str:
        return self.spec.label

    @property
    def mode(self) -> str:
        return "baseline" if self.features.baseline != "none" else "no_baseline"

    def metrics(self) -> dict[str, float]:
        """Flat metrics: every scheme's (``<scheme>_accuracy``, ...), the noise curves, timings."""
        out: dict[str, float] = {}
        for result in self.evaluations.values():
            out.update(result.metrics())
        for curve in self.noise_curves.values():
            out.update(curve.metrics())
        out["fit_seconds"] = self.fit_seconds
        out["train_seconds"] = self.seconds
        if "best_score" in self.tuned:
            out["tune_inner_cv_accuracy"] = float(self.tuned["best_score"])
        return out


@dataclass
class ExperimentResult:
    """Outcome of :func:`run_experiment`: the dataset summary and one :class:`ModelResult` per model."""

    config: ExperimentConfig
    dataset_name: str
    dataset_path: Path
    fs_hz: float
    channels: tuple[str, ...]
    record_length: int
    levels: list[int]
    class_names: list[str]
    n_records: int
    n_recordings: int
    tachometer_channel: str | None
    models: list[ModelResult]
    sensitivity: Any = None
    feature_table: pd.DataFrame | None = None
    input_example: np.ndarray | None = None
    envelope: Any = None
    seconds: float = 0.0

    @property
    def primary(self) -> str:
        return self.config.primary

    def ranking_key(self, model: ModelResult) -> tuple:
        m = model.metrics()
        return (
            -m.get(f"{self.primary}_accuracy", -np.inf),
            m.get(f"{self.primary}_mae_levels", np.inf),
            -m.get(f"{GROUPED_CV}_accuracy", -np.inf),
        )

    @property
    def champion(self) -> ModelResult:
        """The best model: highest primary-scheme accuracy, then lowest MAE (levels), then grouped CV."""
        return min(self.models, key=self.ranking_key)

    def to_dataframe(self) -> pd.DataFrame:
        """One row per model: mode, accuracy and MAE (levels) per scheme, seconds, champion flag."""
        champion = self.champion.label
        rows = []
        for model in self.models:
            row = {"model": model.label, "mode": model.mode}
            metrics = model.metrics()
            for scheme in self.config.evaluation.schemes:
                for key in ("accuracy", "mae_levels"):
                    row[f"{scheme}_{key}"] = metrics.get(f"{scheme}_{key}", np.nan)
            row["seconds"] = model.seconds
            row["champion"] = model.label == champion
            rows.append(row)
        return pd.DataFrame(rows)

    def plot(self, ax=None):
        """Accuracy per model and scheme (bars; the champion marked)."""
        import matplotlib.pyplot as plt

        frame = self.to_dataframe()
        schemes = list(self.config.evaluation.schemes)
        fig, ax = plt.subplots(figsize=(max(6, 0.8 * len(frame) + 2), 3.8)) if ax is None else (ax.figure, ax)
        width = 0.8 / len(schemes)
        x = np.arange(len(frame))
        for i, scheme in enumerate(schemes):
            ax.bar(x + (i - (len(schemes) - 1) / 2) * width, frame[f"{scheme}_accuracy"], width, label=scheme)
        labels = [f"{m} *" if c else m for m, c in zip(frame["model"], frame["champion"], strict=True)]
        ax.set_xticks(x, labels, rotation=30, ha="right", fontsize=8)
        ax.set_ylim(0, 1.02)
        ax.set_ylabel("accuracy (fold mean)")
        ax.set_title(f"{self.config.name}: {self.dataset_name} (* champion, by {self.primary})", fontsize=9)
        ax.legend(fontsize=7)
        ax.grid(axis="y", alpha=0.3)
        fig.tight_layout()
        return fig


# ----------------------------------------------------------------------------------------------------------
# runner


def select_models(config: ExperimentConfig, models: list[str] | None) -> list[ModelSpec]:
    """The experiment's models named in ``models`` (all when ``None`` or empty); ``InputError`` naming
    any that the experiment does not hold."""
    specs = list(config.models)
    if not models:
        return specs
    unknown = sorted(set(models) - {m.label for m in specs})
    if unknown:
        raise InputError(f"--models {unknown} not in the experiment; models: {[m.label for m in specs]}")
    return [m for m in specs if m.label in models]


def run_experiment(
    config: ExperimentConfig,
    *,
    datasets_dir: str | os.PathLike | None = None,
    data_dir: str | os.PathLike | None = None,
    models: list[str] | None = None,
    workers: int | None = None,
    progress: bool = True,
    on_model_done: Callable[[ExperimentResult, ModelResult], None] | None = None,
) -> ExperimentResult:
    """Run ``config``: provide the dataset, evaluate, fit and collect every model (see the module docstring).

    ``models``: only these run names; ``on_model_done(result, model)``: called after each model (the
    tracking layer logs it then); ``progress``: one progress bar per model.
    """
    from tqdm.auto import tqdm

    from gearml.features.sensitivity import sensitivity_analysis
    from gearml.features.training_envelope import TrainingEnvelope
    from gearml.features.transformer import feature_frame

    start = time.perf_counter()
    specs = select_models(config, models)
    n_processes = _model_processes(workers, len(specs))
    dataset = provide_dataset(
        config, datasets_dir=datasets_dir, data_dir=data_dir, workers=workers, progress=progress
    )
    tachometer = getattr(dataset, "tachometer_channel", None)
    channels = tuple(config.dataset.channels or [c for c in dataset.channels if c != tachometer])
    missing = [c for c in channels if c not in dataset.channels]
    if missing:
        raise InputError(
            f"[dataset] channels {missing} not in dataset {dataset.name!r} ({list(dataset.channels)})"
        )
    record_channels = channels + ((tachometer,) if tachometer and tachometer not in channels else ())
    metadata = dataset.metadata.reset_index(drop=True)
    X = dataset.records(list(record_channels))
    y = metadata["damage_level"].to_numpy(dtype=np.int64)
    levels = sorted(np.unique(y).tolist())
    if len(levels) < 2:
        raise InputError(f"dataset {dataset.name!r} has one damage level only ({levels}); nothing to learn")
    names = metadata.drop_duplicates("damage_level").set_index("damage_level")["label"].astype(str)
    class_names = [names[v] for v in levels]
    ev = config.evaluation
    splits = {s: scheme_splits(s, metadata, cv_folds=ev.cv_folds, seed=config.seed) for s in ev.schemes}
    result = ExperimentResult(
        config=config,
        dataset_name=dataset.name,
        dataset_path=Path(dataset.path),
        fs_hz=float(dataset.fs_hz),
        channels=record_channels,
        record_length=int(dataset.n_samples),
        levels=levels,
        class_names=class_names,
        n_records=len(y),
        n_recordings=int(metadata["recording_id"].nunique()),
        tachometer_channel=tachometer,
        models=[],
        input_example=X[:1].copy(),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # Eq. 7 is undefined where a healthy mean is 0
        extra = extractor_keywords(config, config.features)
        frame = feature_frame(dataset, channels, config.features.set, **extra)
        result.sensitivity = sensitivity_analysis(frame, level_column="damage_level")
    result.feature_table = frame
    result.envelope = TrainingEnvelope.fit(X, float(dataset.fs_hz), record_channels, tachometer, metadata)
    job = _ModelJob(config, Path(dataset.path), float(dataset.fs_hz), record_channels, tachometer, splits)
    if n_processes <= 1:
        data = (X, metadata)
        for spec in specs:
            with tqdm(
                total=job.n_fits(spec), desc=spec.label, unit="fit", disable=not progress, leave=True
            ) as bar:
                model = job.run(spec, data, bar.update)
            result.models.append(model)
            if on_model_done is not None:
                on_model_done(result, model)
    else:
        del X  # the workers read the records themselves
        finished = _run_in_processes(job, specs, n_processes, progress)
        for model in finished:  # in the order they finish: each is logged as soon as it is there
            result.models.append(model)
            if on_model_done is not None:
                on_model_done(result, model)
        order = {spec.label: i for i, spec in enumerate(specs)}
        result.models.sort(key=lambda m: order[m.label])
    result.seconds = time.perf_counter() - start
    return result


@contextlib.contextmanager
def _naming(where: str):
    """An :class:`InputError` raised inside names ``where`` (the model and scheme) first."""
    try:
        yield
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from exc


def _model_processes(workers: int | None, n_models: int) -> int:
    """Processes evaluating models side by side: ``workers`` (default: the cores, at most 2: the
    records are loaded once per process), never more than the models."""
    if workers is not None and workers < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    wanted = workers if workers is not None else min(2, os.cpu_count() or 1)
    return max(1, min(wanted, n_models))


@dataclass
class _ModelJob:
    """Everything a process needs to evaluate and fit one model of an experiment (picklable)."""

    config: ExperimentConfig
    dataset_path: Path
    fs_hz: float
    channels: tuple[str, ...]
    tachometer: str | None
    splits: dict[str, list]

    def n_fits(self, spec: ModelSpec) -> int:
        return sum(len(self.splits[s]) for s in self.config.model_schemes(spec)) + 1

    def data(self):
        from gearml.datasets import load

        dataset = load(self.dataset_path)
        return dataset.records(list(self.channels)), dataset.metadata.reset_index(drop=True)

    def run(self, spec: ModelSpec, data=None, progress=None) -> ModelResult:
        """Evaluate ``spec`` on every scheme, the noise curves, and fit the exported pipeline."""
        config = self.config
        X, metadata = data if data is not None else self.data()
        y = metadata["damage_level"].to_numpy(dtype=np.int64)
        levels = sorted(np.unique(y).tolist())
        names = metadata.drop_duplicates("damage_level").set_index("damage_level")["label"].astype(str)
        class_names = [names[v] for v in levels]
        ev = config.evaluation
        snr = metadata["snr_db"].to_numpy(dtype=float)
        varied_snr = np.unique(snr[np.isfinite(snr)]).size > 1
        fspec = config.model_features(spec)
        pipeline = build_pipeline(config, spec, self.fs_hz, self.channels, self.tachometer)
        mask = reference_mask(metadata, ev.reference_fraction) if fspec.baseline != "none" else None
        t0 = time.perf_counter()
        evaluations, curves = {}, {}
        for scheme in config.model_schemes(spec):
            scheme_splits_ = self.splits[scheme]
            set_inner(pipeline, spec, scheme)
            with warnings.catch_warnings(), _naming(f"[[models]] {spec.label}, {scheme}"):
                warnings.simplefilter("ignore", UserWarning)  # ranking k > features, small folds
                evaluations[scheme] = evaluate(
                    pipeline,
                    X,
                    y,
                    scheme_splits_,
                    scheme=scheme,
                    conditions=metadata,
                    reference=mask,
                    levels=levels,
                    class_names=class_names,
                    progress=progress,
                )
            if varied_snr:
                curves[f"{scheme}_snr"] = accuracy_by_noise(evaluations[scheme], snr)
        if ev.noise_snr_db:
            curves["added_noise"] = noise_robustness(
                evaluations[config.primary],
                X,
                y,
                ev.noise_snr_db,
                n_channels=len(self.channels),
                conditions=metadata,
                reference=mask,
                seed=config.seed,
            )
        fit_start = time.perf_counter()
        set_inner(pipeline, spec, config.primary)
        exported = _fit_final(pipeline, X, y, metadata, mask)
        if progress is not None:
            progress()
        return ModelResult(
            spec=spec,
            features=fspec,
            evaluations=evaluations,
            noise_curves=curves,
            exported=exported,
            fit_seconds=time.perf_counter() - fit_start,
            seconds=time.perf_counter() - t0,
            tuned=_tuned(exported),
        )


def _run_job(job: _ModelJob, spec: ModelSpec) -> ModelResult:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):  # one BLAS thread per process: the processes share the cores
        return job.run(spec)


def _run_in_processes(job: _ModelJob, specs: list[ModelSpec], n_processes: int, progress: bool):
    """Yield the models' results as the processes finish them (longest-running models first), with one
    progress bar over the models."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    from tqdm.auto import tqdm

    from gearml.workers import exit_with_parent

    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["gearml.learning.experiment", "gearml.features.transformer"])
    ordered = sorted(specs, key=lambda s: (s.tune is None, s.name not in ("mlp", "kfda")))  # long ones first
    with (
        ProcessPoolExecutor(
            max_workers=n_processes,
            mp_context=context,
            initializer=exit_with_parent,
            initargs=(os.getpid(),),
        ) as pool,
        tqdm(
            total=len(specs), desc=f"models ({n_processes} processes)", unit="model", disable=not progress
        ) as bar,
    ):
        pending = {pool.submit(_run_job, job, spec): spec for spec in ordered}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    spec = pending.pop(future)
                    bar.set_postfix_str(spec.label)
                    bar.update(1)
                    yield future.result()
        finally:
            for future in pending:
                future.cancel()


def _fit_final(pipeline, X, y, metadata: pd.DataFrame, mask: np.ndarray | None):
    from sklearn import clone, config_context

    from gearml.features.conditioned import ReferenceRecords

    model = clone(pipeline)
    fit = np.ones(len(y), dtype=bool) if mask is None else ~mask
    kwargs: dict[str, Any] = {"conditions": metadata.iloc[np.flatnonzero(fit)]}
    if mask is not None:
        kwargs["reference"] = ReferenceRecords(X[mask], metadata.iloc[np.flatnonzero(mask)])
    with warnings.catch_warnings(), config_context(enable_metadata_routing=True):
        warnings.simplefilter("ignore", UserWarning)
        return model.fit(X[fit], y[fit], **kwargs)


def _tuned(model) -> dict[str, Any]:
    """What the inner searches chose: grid, inner scheme, best parameters (``member<i>.`` prefixed for an
    ensemble) and the mean inner accuracy."""
    members = model.estimators_ if hasattr(model, "estimators_") else [model]
    searches = [dict(getattr(m, "steps", [])).get("tune") for m in members]
    if not any(s is not None for s in searches):
        return {}
    if len(searches) == 1:
        search = searches[0]
        return {
            "grid": search.param_grid,
            "inner": search.inner,
            "best_params": search.best_params_,
            "best_score": search.best_score_,
        }
    return {
        "grid": searches[0].param_grid,
        "inner": searches[0].inner,
        "best_params": {
            f"member{i}.{k}": v for i, s in enumerate(searches) for k, v in s.best_params_.items()
        },
        "best_score": float(np.mean([s.best_score_ for s in searches])),
    }


def with_gearbox(config: ExperimentConfig, gearbox: str | os.PathLike) -> ExperimentConfig:
    """``config`` with another gearbox file for the features (``--gearbox FILE``)."""
    path = Path(gearbox)
    if not path.is_file():
        raise FileNotFoundError(f"--gearbox {path}: no such file")
    table = {**config.features.as_table(), "gearbox": str(path.resolve())}
    return replace(config, features=_feature_spec(table, "features", f"--gearbox {path}"))


def with_models(config: ExperimentConfig, models: list[ModelSpec]) -> ExperimentConfig:
    """``config`` with another model list (benchmarks and tests build variants this way)."""
    return replace(config, models=tuple(models))


def example_config(
    dataset: str = "example", models=("lda", "kfda"), name: str = "gearml-example", **sections: Any
) -> dict[str, Any]:
    """A small training config (the dict form of an experiment TOML) for the synthetic example dataset
    (:func:`gearml.datasets.examples.example_dataset`), used by tests and docs."""
    raw: dict[str, Any] = {
        "experiment": {"name": name, "registered_model": name, "seed": 0},
        "dataset": {"name": dataset},
        "features": {"set": "paper"},
        "ranking": {"method": "fisher", "k": "all"},
        "evaluation": {
            "schemes": ["grouped_cv", "leave_one_load_out"],
            "cv_folds": 3,
            "noise_snr_db": [10.0],
        },
        "models": [{"name": m} for m in models],
    }
    raw.update(sections)
    return raw
