"""An experiment's pipelines: the exported object of every model, built unfitted and checked against the data.

:func:`build_pipeline` builds what a model of an experiment evaluates and exports: ``Pipeline([features,
(select), model steps])`` over raw records, inside a :class:`~gearml.learning.models.GroupedGridSearch`
when the model is tuned, a :class:`~gearml.learning.ensemble.SoftVoteClassifier` of such pipelines when it
has ``members``. :func:`check_experiment` builds every one of them from what the dataset will hold
(:func:`gearml.datasets.provision.dataset_facts`: its rate, channels and tachometer, known before it is
generated or imported) and checks every parameter the building does not (the feature families and what
they need: a gear, a gearbox file and its tachometer table), so a bad key fails in seconds, naming the
file and the key, before any work.
"""

from __future__ import annotations

from typing import Any

from gearml.errors import InputError, is_expected

from .schema import ExperimentConfig, FeatureSpec, ModelSpec
from .splits import scheme_condition

#: Conditions an ``inner = "auto"`` search may leave out, after the outer scheme's own.
AUTO_INNER_CONDITIONS = ("load", "speed")


def extractor_keywords(config: ExperimentConfig, fspec: FeatureSpec) -> dict[str, Any]:
    """The ``FeatureExtractor`` keywords of a feature spec, a gearbox path resolved like every config path."""
    extra = dict(fspec.extractor)
    if isinstance(extra.get("gearbox"), str):
        extra["gearbox"] = str(config.resolve(extra["gearbox"]))
    return extra


def features_step(
    config: ExperimentConfig,
    fspec: FeatureSpec,
    fs_hz: float,
    channels: tuple[str, ...],
    tachometer_channel: str | None = None,
):
    """The first step of a pipeline: ``ConditionAwareFeatures(FeatureExtractor(...))`` of a feature spec,
    over records of ``channels`` (the tachometer's among them) at ``fs_hz``."""
    from gearml.features.conditioned import ConditionAwareFeatures
    from gearml.features.transformer import FeatureExtractor

    extra = extractor_keywords(config, fspec)
    if tachometer_channel is not None:
        extra.setdefault("tachometer_channel", tachometer_channel)
    extractor = FeatureExtractor(
        fs_hz=fs_hz, n_channels=len(channels), channel_names=list(channels), features=fspec.set, **extra
    )
    return ConditionAwareFeatures(
        extractor,
        baseline=fspec.baseline,
        representation=fspec.representation,
        condition_inputs=fspec.condition_inputs,
    )


def build_pipeline(
    config: ExperimentConfig,
    spec: ModelSpec,
    fs_hz: float,
    channels: tuple[str, ...],
    tachometer_channel: str | None = None,
):
    """The exported object of a model (see the module docstring), unfitted."""
    from .ensemble import SoftVoteClassifier

    pipelines = [
        _member_pipeline(config, spec, features_step(config, fspec, fs_hz, channels, tachometer_channel))
        for fspec in config.member_features(spec)
    ]
    if not spec.members:
        return pipelines[0]
    return SoftVoteClassifier([(f"member{i}", p) for i, p in enumerate(pipelines)])


def _selector(config: ExperimentConfig, spec: ModelSpec):
    from .ranking import RankingSelector

    ranking = config.ranking_of(spec)
    if not ranking:
        return None
    ranking.setdefault("random_state", config.seed)
    return RankingSelector(**ranking)


def _member_pipeline(config: ExperimentConfig, spec: ModelSpec, features):
    from .models import make_model, make_tuned_model

    if spec.tune is None:
        return make_model(
            spec.name,
            features=features,
            selector=_selector(config, spec),
            random_state=config.seed,
            **spec.params,
        )
    return make_tuned_model(
        spec.name,
        features=features,
        selector=_selector(config, spec),
        random_state=config.seed,
        param_grid=None if spec.tune is True else spec.tune,
        inner=inner_scheme(spec, config.primary),
        **spec.params,
    )


def set_inner(pipeline, spec: ModelSpec, scheme: str) -> None:
    """Point a tuned model's inner searches (every member's, for an ensemble) at ``scheme``'s condition."""
    if spec.tune is None or spec.inner != "auto":
        return
    from .models import GroupedGridSearch
    from .walk import find

    for search in find(pipeline, GroupedGridSearch, fitted=False):
        search.set_params(inner=inner_scheme(spec, scheme))


def inner_scheme(spec: ModelSpec, scheme: str) -> str | tuple[str, ...]:
    """The inner scheme of a tuned model evaluated by ``scheme``: ``inner = "auto"`` puts the scheme's
    own condition first, then :data:`AUTO_INNER_CONDITIONS`."""
    if spec.inner != "auto":
        return spec.inner
    own = scheme_condition(scheme)
    return tuple(dict.fromkeys([c for c in (own, *AUTO_INNER_CONDITIONS) if c is not None]))


def check_experiment(config: ExperimentConfig, *, datasets_dir=None, data_dir=None):
    """Check ``config`` against the data it names, before any work (see the module docstring): the
    dataset request (:func:`~gearml.datasets.provision.dataset_facts`), ``[dataset] channels``, and for
    every model and member its features (``check_params`` of the features step), its ``params`` and its
    ``tune`` grid, by building the unfitted pipeline. ``InputError`` naming the file and the key; returns
    the dataset's :class:`~gearml.datasets.provision.DatasetFacts`. A rate or channel list the data state
    only once read (an import without ``fs_hz`` or ``channel_names``) is not checked here."""
    from gearml.datasets.provision import dataset_facts
    from gearml.features.transformer import record_channels

    from .models import make_model

    source = config.source
    facts = dataset_facts(
        config.dataset, base_dir=config.base_dir, source=source, datasets_dir=datasets_dir, data_dir=data_dir
    )
    listed = config.dataset.channels
    tachometer = facts.tachometer_channel
    if facts.channels is not None:
        try:
            channels = record_channels(facts.channels, tachometer, listed)
        except InputError as exc:
            raise InputError(f"{source}: [dataset] {exc} (the channels of {facts.source})") from exc
    else:
        channels = tuple(listed or ())
        channels += (tachometer,) if tachometer is not None and tachometer not in channels else ()
        channels = channels or ("ch0",)
    fs_hz = facts.fs_hz or 1.0  # a rate known only once the files are read: the families need one > 0
    for i, spec in enumerate(config.models):
        where = f"[[models]] {spec.label} (models[{i}])"
        for j, fspec in enumerate(config.member_features(spec)):
            member = f" members[{j}]" if spec.members else ""
            features = features_step(config, fspec, fs_hz, channels, tachometer)
            try:
                features.check_params()
            except Exception as exc:  # a bad key, a gearbox file missing or refused by its reader
                if not is_expected(exc):
                    raise
                raise InputError(f"{source}: {where}{member} features: {exc}") from exc
            missing = _missing_columns(fspec.condition_inputs, facts)
            if missing:
                raise InputError(
                    f"{source}: {where}{member} features.condition_inputs {missing}: not metadata columns of "
                    f"{facts.source} ({list(facts.metadata_columns)})"
                )
            try:
                make_model(spec.name, features=features, selector=_selector(config, spec), **spec.params)
            except InputError as exc:
                raise InputError(f"{source}: {where} params: {exc}") from exc
        if spec.tune is not None:
            try:
                build_pipeline(config, spec, fs_hz, channels, tachometer)
            except InputError as exc:
                raise InputError(f"{source}: {where} tune: {exc}") from exc
    return facts


def _missing_columns(columns, facts) -> list[str]:
    if facts.metadata_columns is None:
        return []
    return [c for c in columns if c not in facts.metadata_columns]
