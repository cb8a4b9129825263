"""Running a training experiment: ``run_experiment(config) -> ExperimentResult``.

:func:`run_experiment` checks the config against its data
(:func:`gearml.learning.pipelines.check_experiment`), provides the dataset
(:func:`gearml.datasets.provision.provide_dataset`), evaluates every model as the object it exports (a
pipeline from raw records to damage levels, refitted in every fold; models run side by side in worker
processes), fits it on all records and returns an :class:`ExperimentResult`
(``to_dataframe()``, ``plot()``, ``champion``, the :class:`~gearml.learning.assessment.AssessmentModel`
of every model). The schema is :mod:`gearml.learning.schema`, MLflow logging
:mod:`gearml.tracking.runs`, the command line :mod:`gearml.commands.train`.
"""

from __future__ import annotations

import contextlib
import os
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gearml.conditions import mode_name
from gearml.errors import InputError

from .evaluation import EvaluationResult, evaluate
from .noise import NoiseCurve, accuracy_by_noise, noise_robustness
from .pipelines import build_pipeline, check_experiment, extractor_keywords, set_inner
from .schema import ExperimentConfig, FeatureSpec, ModelSpec, select_models
from .splits import GROUPED_CV, reference_mask, scheme_splits


@dataclass
class ModelResult:
    """One model of an experiment: its evaluations per scheme, noise curves, the pipeline fitted on all
    records (``exported``), what its inner searches chose (``tuned``), the features its pipeline
    computes (``n_features``, summed over an ensemble's members) and timings (s)."""

    spec: ModelSpec
    features: FeatureSpec
    evaluations: dict[str, EvaluationResult]
    noise_curves: dict[str, NoiseCurve]
    exported: Any
    fit_seconds: float
    seconds: float
    tuned: dict[str, Any] = field(default_factory=dict)
    n_features: int = 0
    label_free: Any = None
    """The damage index's label-free assessment of the dataset (a model with component signatures against
    the healthy baseline, :mod:`gearml.learning.label_free`), else None."""

    @property
    def label(self) -> str:
        return self.spec.label

    @property
    def mode(self) -> str:
        return mode_name(self.features.baseline)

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
        if self.label_free is not None:
            out.update(self.label_free.metrics())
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

    def assessment_model(self, model: ModelResult):
        """The :class:`~gearml.learning.assessment.AssessmentModel` of one model: its fitted pipeline and
        what it was trained on."""
        from .assessment import AssessmentModel

        return AssessmentModel(
            pipeline=model.exported,
            fs_hz=self.fs_hz,
            channel_names=self.channels,
            record_length=self.record_length,
            levels=self.levels,
            class_names=self.class_names,
            condition_inputs=tuple(model.features.condition_inputs),
            baseline=model.features.baseline,
            tachometer_channel=self.tachometer_channel,
            envelope=self.envelope,
        )

    @property
    def champion(self) -> ModelResult:
        """The best model: highest primary-scheme accuracy, then lowest MAE (levels), then grouped CV,
        among the models that may be the champion (``champion = false`` in a model's table: never)."""
        eligible = [m for m in self.models if m.spec.champion] or self.models
        return min(eligible, key=self.ranking_key)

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

    from gearml.datasets.provision import provide_dataset
    from gearml.features.sensitivity import sensitivity_analysis
    from gearml.features.training_envelope import TrainingEnvelope
    from gearml.features.transformer import feature_frame, record_channels

    start = time.perf_counter()
    specs = select_models(config, models)
    n_processes = _model_processes(workers, len(specs))
    check_experiment(config, datasets_dir=datasets_dir, data_dir=data_dir)  # in seconds, before any work
    dataset = provide_dataset(
        config.dataset,
        base_dir=config.base_dir,
        source=config.source,
        datasets_dir=datasets_dir,
        data_dir=data_dir,
        workers=workers,
        progress=progress,
    )
    tachometer = dataset.tachometer_channel
    try:
        channels = record_channels(dataset.channels, tachometer, config.dataset.channels)
    except InputError as exc:
        raise InputError(f"{config.source}: [dataset] {exc} (dataset {dataset.name!r})") from exc
    metadata = dataset.metadata.reset_index(drop=True)
    y = metadata["damage_level"].to_numpy(dtype=np.int64)
    levels = sorted(np.unique(y).tolist())
    if len(levels) < 2:
        raise InputError(f"dataset {dataset.name!r} has one damage level only ({levels}); nothing to learn")
    names = metadata.drop_duplicates("damage_level").set_index("damage_level")["label"].astype(str)
    class_names = [names[v] for v in levels]
    ev = config.evaluation
    splits = {s: scheme_splits(s, metadata, cv_folds=ev.cv_folds, seed=config.seed) for s in ev.schemes}
    _check_folds(config, dataset.name, splits)
    X = dataset.records(list(channels))
    _check_ranking_k(config, specs, X, metadata, float(dataset.fs_hz), channels, tachometer)
    result = ExperimentResult(
        config=config,
        dataset_name=dataset.name,
        dataset_path=Path(dataset.path),
        fs_hz=float(dataset.fs_hz),
        channels=channels,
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
    result.envelope = TrainingEnvelope.fit(X, float(dataset.fs_hz), channels, tachometer, metadata)
    job = _ModelJob(config, Path(dataset.path), float(dataset.fs_hz), channels, tachometer, splits)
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


def _check_folds(config: ExperimentConfig, dataset_name: str, splits: dict) -> None:
    """``InputError`` naming ``[evaluation] cv_folds`` when grouped CV can run fewer folds than asked (no
    more than the recordings of the rarest damage level): what is logged is what ran, so it is refused."""
    asked = config.evaluation.cv_folds
    if GROUPED_CV in splits and len(splits[GROUPED_CV]) < asked:
        ran = len(splits[GROUPED_CV])
        raise InputError(
            f"{config.source}: [evaluation] cv_folds = {asked}: dataset {dataset_name!r} allows at most "
            f"{ran} grouped-CV folds (the recordings of its rarest damage level); set cv_folds <= {ran}"
        )


def _check_ranking_k(config: ExperimentConfig, specs, X, metadata, fs_hz, channels, tachometer) -> None:
    """``InputError`` naming the ranking's ``k`` when it asks for more features than a model's features
    step gives (counted on two records of each of :data:`_COUNT_RECORDINGS` recordings spread over the
    dataset, in milliseconds); a count that cannot be made on so few records is left to the fit (its
    runs log the ``k`` kept)."""
    from .pipelines import features_step

    metadata = metadata.reset_index(drop=True)
    recordings = metadata["recording_id"].drop_duplicates().to_numpy()
    chosen = np.union1d(recordings[:: max(1, len(recordings) // _COUNT_RECORDINGS)], recordings[-1:])
    rows = metadata[metadata["recording_id"].isin(chosen)].groupby("recording_id").head(2).index.to_numpy()
    part = metadata.iloc[rows].reset_index(drop=True)
    y = part["damage_level"].to_numpy(dtype=np.int64)
    for spec in specs:
        ranking = config.ranking_of(spec)
        k = (ranking or {}).get("k", "all")
        if isinstance(k, str):  # "all", or no k given (the selector's default is not the user's)
            continue
        for fspec in config.member_features(spec):
            step = features_step(config, fspec, fs_hz, channels, tachometer)
            mask = (
                reference_mask(part, config.evaluation.reference_fraction)
                if fspec.baseline != "none"
                else None
            )
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    n = len(step.fit(X[rows], y, conditions=part, reference=mask).get_feature_names_out())
            except Exception:  # noqa: BLE001 (too few records to fit on: the fit itself says what is wrong)
                continue
            if k > n:
                key = f"[[models]] {spec.label} ranking k" if spec.ranking is not None else "[ranking] k"
                raise InputError(
                    f"{config.source}: {key} = {k}: the features of [[models]] {spec.label} give {n} "
                    f"({fspec.set} over {len(channels) - (tachometer is not None)} channel(s)); set k <= {n} "
                    'or k = "all"'
                )


#: Recordings the ranking-k check fits a features step on (two records of each).
_COUNT_RECORDINGS = 32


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
        fit_seconds = time.perf_counter() - fit_start
        label_free = _label_free(exported, X, metadata, mask, class_names)
        if progress is not None:
            progress()
        return ModelResult(
            spec=spec,
            features=fspec,
            evaluations=evaluations,
            noise_curves=curves,
            exported=exported,
            fit_seconds=fit_seconds,
            seconds=time.perf_counter() - t0,
            tuned=_tuned(exported),
            n_features=_n_features(exported),
            label_free=label_free,
        )


def _label_free(model, X, metadata: pd.DataFrame, mask: np.ndarray | None, class_names):
    """The label-free assessment of the dataset by the model's damage index, if it has one."""
    if mask is None:
        return None
    from .label_free import label_free_assessment

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return label_free_assessment(model, X, metadata, mask, class_names)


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
    _start_forkserver_deaf_to_ctrl_c()
    ordered = sorted(specs, key=lambda s: (s.tune is None, s.name not in ("mlp", "kfda")))  # long ones first
    with (
        ProcessPoolExecutor(
            max_workers=n_processes,
            mp_context=context,
            initializer=exit_with_parent,
            initargs=(os.getpid(), True),  # Ctrl-C is this process's to report, in one line
        ) as pool,
        tqdm(
            total=len(specs), desc=f"models ({n_processes} processes)", unit="model", disable=not progress
        ) as bar,
    ):
        pending = {}
        try:
            with _ctrl_c_deferred():  # a worker half started when Ctrl-C comes would print a traceback
                pending.update({pool.submit(_run_job, job, spec): spec for spec in ordered})
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    spec = pending.pop(future)
                    bar.set_postfix_str(spec.label)
                    bar.update(1)
                    yield future.result()
        except BaseException:  # Ctrl-C or a failure: end the workers now, not after their models
            for process in list((getattr(pool, "_processes", None) or {}).values()):
                process.terminate()
            raise
        finally:
            for future in pending:
                future.cancel()


def _start_forkserver_deaf_to_ctrl_c() -> None:
    """Start the forkserver with Ctrl-C ignored (the disposition it inherits): it imports the preloaded
    modules before it ignores SIGINT itself, and a Ctrl-C meanwhile would print its traceback beside
    this process's one line."""
    import signal
    import threading
    from multiprocessing import forkserver

    if threading.current_thread() is not threading.main_thread():
        forkserver.ensure_running()
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        forkserver.ensure_running()
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def _ctrl_c_deferred():
    """A Ctrl-C inside is raised when the block is done (main thread; elsewhere nothing changes)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pressed = []
    previous = signal.signal(signal.SIGINT, lambda *_: pressed.append(True))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if pressed:
        raise KeyboardInterrupt


def _n_features(model) -> int:
    """The features a fitted model's feature steps compute (summed over an ensemble's members)."""
    from gearml.features import FeatureExtractor
    from gearml.features.conditioned import ConditionAwareFeatures

    from .walk import find

    return sum(
        len(step.get_feature_names_out()) for step in find(model, (ConditionAwareFeatures, FeatureExtractor))
    )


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
    from .models import GroupedGridSearch
    from .walk import find

    searches = find(model, GroupedGridSearch)
    if not searches:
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
