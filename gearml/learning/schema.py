"""Training experiments: the typed schema read from TOML, every key checked before any work.

An experiment names a dataset (generated from a dataset config or imported from recordings), the
features, the ranking, the evaluation schemes and the models. :func:`load_experiment` reads it into an
:class:`ExperimentConfig` and checks it against the data it names
(:func:`gearml.learning.pipelines.check_experiment`: every pipeline built, unfitted, in seconds, before
a dataset is generated or imported); :func:`gearml.learning.experiment.run_experiment` runs it.

Config (TOML; relative paths against the repository, the parent of ``experiments/``)::

    [experiment]  name, registered_model, primary (a scheme), seed
    [dataset]     name, generate = "<dataset config>.toml" | [dataset.import] kind = "recordings" |
                  "spectraquest" plus the importer's keywords; channels = [...] (the channels to read,
                  default all; a tachometer is always read); replace_stale = true (regenerate a
                  generated dataset whose config changed)
    [features]    set = a feature set (gearml.features.families.feature_sets()) | [families and
                  features]; baseline = "none" | "change"; representation; condition_inputs = [...];
                  any other FeatureExtractor keyword (family_params = {<family> = {...}} for a
                  family's own)
    [ranking]     RankingSelector keywords (method, k, ...); omitted = no selection step
    [evaluation]  schemes = ["grouped_cv", "leave_one_load_out", "leave_one_speed_out", ...]; cv_folds;
                  noise_snr_db = [...] (white noise added to the primary scheme's test records);
                  reference_fraction (baseline mode: share of each healthy recording used as reference)
    [[models]]    name (gearml.learning.make_model), run_name, params = {...}, ranking = {...} (replaces
                  [ranking]; {} = none), features = {...} (overrides [features] keys), tune = true |
                  {<param> = [...]} (chosen by an inner CV inside every fit), inner = "recording" | a
                  condition ("load", ...), members = [{...}, ...] (a soft vote), schemes = [...] (a
                  subset of [evaluation] schemes holding the primary; default all), champion = false
                  (never the champion)
"""

from __future__ import annotations

import inspect
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from gearml.conditions import BASELINE_MODES
from gearml.configfile import check_keys, convert, read_file, read_table
from gearml.datasets.provision import DatasetSpec
from gearml.errors import InputError

from .splits import GROUPED_CV, scheme_condition

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = REPO_ROOT / "experiments" / "default.toml"
DEFAULT_SCHEMES = (GROUPED_CV, "leave_one_load_out")
#: [features] keys that are not FeatureExtractor keywords.
FEATURE_KEYS = ("set", "baseline", "representation", "condition_inputs")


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
    experiment's evaluation schemes this model is scored on (empty = all; the primary is always one).
    ``champion``: whether the model may become the experiment's champion (false: trained, scored and
    logged, never registered as the champion)."""

    name: str
    run_name: str | None = None
    params: dict = field(default_factory=dict)
    ranking: dict | None = None
    features: dict = field(default_factory=dict)
    tune: bool | dict | None = None
    inner: str | tuple[str, ...] = "recording"
    members: tuple[dict, ...] = ()
    schemes: tuple[str, ...] = ()
    champion: bool = True

    def __post_init__(self) -> None:
        from .models import MODEL_NAMES, TUNING_GRIDS, check_step_candidates

        if self.name not in MODEL_NAMES:
            raise InputError(f"model name must be one of {MODEL_NAMES}, got {self.name!r}")
        tune = self.tune
        if tune is False:
            object.__setattr__(self, "tune", None)
        elif tune is True and self.name not in TUNING_GRIDS:
            raise InputError(f"model {self.name!r} has no default tuning grid; give tune = {{param = [...]}}")
        elif isinstance(tune, dict) and (
            not tune or not all(isinstance(v, list) and v for v in tune.values())
        ):
            raise InputError(f"tune must be true or a table of non-empty candidate lists, got {tune!r}")
        if isinstance(self.tune, dict):
            check_step_candidates(self.name, self.tune)
        if self.inner != "recording" and self.tune is None:
            raise InputError("inner is only used with tune")
        if any(not isinstance(m, dict) for m in self.members) or len(self.members) == 1:
            raise InputError("members must be two or more tables of feature overrides")

    @property
    def label(self) -> str:
        return self.run_name or self.name


@dataclass(frozen=True)
class FeatureSpec:
    """Features of every model: ``set`` (a feature set of :func:`gearml.features.families.feature_sets` or
    a list of families and single features), the baseline mode and representation
    (``gearml.features.conditioned``), the condition inputs and further ``FeatureExtractor`` keywords
    (``extractor``)."""

    set: str | tuple[str, ...] = "paper"
    baseline: str = "none"
    representation: str = "linear"
    condition_inputs: tuple[str, ...] = ()
    extractor: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        from gearml.features.conditioned import REPRESENTATIONS

        if self.baseline not in BASELINE_MODES:
            raise InputError(f"baseline must be one of {BASELINE_MODES}, got {self.baseline!r}")
        if self.representation not in REPRESENTATIONS:
            raise InputError(f"representation must be one of {REPRESENTATIONS}, got {self.representation!r}")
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
            raise InputError(f"unknown key(s) {unknown}; allowed: {sorted(allowed | set(FEATURE_KEYS))}")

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
            raise InputError(f"schemes must be distinct and not empty, got {list(self.schemes)}")
        for scheme in self.schemes:
            scheme_condition(scheme)
        if self.cv_folds < 2:
            raise InputError(f"cv_folds must be >= 2, got {self.cv_folds}")
        if not 0 < self.reference_fraction < 1:
            raise InputError(f"reference_fraction must be in (0, 1), got {self.reference_fraction}")
        if any(not math.isfinite(s) for s in self.noise_snr_db):
            raise InputError(f"noise_snr_db must be finite SNRs in dB, got {list(self.noise_snr_db)}")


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
        if not 0 <= self.seed < 2**32:
            raise InputError(f"[experiment] seed must be an integer in [0, 2**32 - 1], got {self.seed}")
        schemes = self.evaluation.schemes
        if not self.primary:
            object.__setattr__(
                self, "primary", "leave_one_load_out" if "leave_one_load_out" in schemes else schemes[0]
            )
        if self.primary not in schemes:
            raise InputError(f"primary {self.primary!r} must be one of the schemes {list(schemes)}")
        if not self.models:
            raise InputError("at least one [[models]] entry is required")
        labels = [m.label for m in self.models]
        if len(set(labels)) != len(labels):
            raise InputError(f"model run names must be unique, got {labels}; set run_name")
        for label in labels:
            check_name(label, "[[models]] run_name")
        for spec in self.models:
            unknown = [s for s in spec.schemes if s not in schemes]
            if (
                unknown
                or len(set(spec.schemes)) != len(spec.schemes)
                or (spec.schemes and self.primary not in spec.schemes)
            ):
                raise InputError(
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
    for key in ("name", "registered_model", "primary"):
        if isinstance(exp.get(key), str) and not exp[key].strip():  # never silently the default
            raise InputError(f"{source}: [experiment] {key} is empty; give one or leave the key out")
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
        raise InputError(exc if str(exc).startswith(f"{source}:") else f"{source}: {exc}") from exc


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


def load_experiment(
    path: str | os.PathLike,
    *,
    gearbox: str | os.PathLike | None = None,
    datasets_dir: str | os.PathLike | None = None,
    data_dir: str | os.PathLike | None = None,
    check_data: bool = True,
) -> ExperimentConfig:
    """Read an experiment TOML, with another gearbox file for the features (``gearbox``, ``--gearbox``),
    and check it against the data it names (:func:`gearml.learning.pipelines.check_experiment`, with the
    datasets folder and the ``--data`` folder it would use; ``check_data=False``: the file alone).
    Errors name the file and key (``InputError``)."""
    path = Path(path)
    config = config_from_dict(read_file(path), source=str(path), base_dir=_base_dir(path))
    if gearbox is not None:
        config = with_gearbox(config, gearbox)
    if check_data:
        from .pipelines import check_experiment

        check_experiment(config, datasets_dir=datasets_dir, data_dir=data_dir)
    return config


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


def _reads_a_gearbox(fspec: FeatureSpec) -> bool:
    """Whether features of ``fspec`` read what a gearbox file gives: a family reading the shaft speed, a
    gear or the gearbox, or a tachometer channel (its pulses per revolution)."""
    from gearml.features.families import family_class
    from gearml.features.transformer import resolve_features

    reads = set()
    for name, _ in resolve_features(fspec.set):
        cls = family_class(name)
        reads |= set(cls.fit_reads) | set(cls.transform_reads)
    return bool(reads & {"speed", "gear", "gearbox"}) or fspec.extractor.get("tachometer_channel") is not None


def with_gearbox(config: ExperimentConfig, gearbox: str | os.PathLike) -> ExperimentConfig:
    """``config`` with another gearbox file for the features (``--gearbox FILE``)."""
    path = Path(gearbox)
    if not path.is_file():
        raise FileNotFoundError(f"--gearbox {path}: no such file")
    if not any(_reads_a_gearbox(f) for spec in config.models for f in config.member_features(spec)):
        raise InputError(
            f"--gearbox {path}: no model of {config.source} reads a gearbox (its features "
            f"{sorted({str(f.set) for spec in config.models for f in config.member_features(spec)})} need no "
            "shaft speed, gear or gearbox), so the file would change nothing; leave --gearbox out"
        )
    table = {**config.features.as_table(), "gearbox": str(path.resolve())}
    return replace(config, features=_feature_spec(table, "features", f"--gearbox {path}"))
