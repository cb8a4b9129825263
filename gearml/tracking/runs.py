"""MLflow logging of an experiment: one run per model, the champion registered with an alias.

:class:`ExperimentTracker` opens (or creates) the tracking store and the experiment once, logs each
:class:`~gearml.learning.experiment.ModelResult` as it finishes (``run_experiment(...,
on_model_done=tracker.log_model)``, what :func:`gearml.train.train` does), and
:meth:`ExperimentTracker.register_champion` registers the best run's exported model and gives it the
alias ``champion``. It reads the results it is given and imports no model code (but the ranking step's
type, to log how many features it kept).

Every run holds: parameters (dataset, layout, features, ranking, model, tuning), the dataset as an MLflow
input, per-fold and mean metrics of every scheme (accuracy, MAE in levels, recall per level, the noise
curves), the figures (confusion matrices, ranking, change percentage, noise), their tables, and the
exported raw-record model with its signature and input example. What produced it: ``dataset``,
``dataset_fingerprint`` (:func:`dataset_fingerprint`: the content of its files), ``config_path`` and
``config_sha256``. What is logged is what ran: the experiment refuses ``cv_folds`` or a ranking ``k``
its data cannot honour before any model is fitted; should a fold still run otherwise, ``cv_folds`` is the
number of grouped-CV folds the evaluation ran and ``ranking.k`` the number of features the ranking step
kept (``cv_folds_asked``, ``ranking.k_asked`` beside them), each with a warning.

The alias ``champion`` moves only between models of the same data and evaluation: the same dataset
fingerprint, levels, channels, primary scheme, folds and seed. A better run of other data or schemes is
registered as a new version and the alias stays, unless ``replace_champion`` (``--replace-champion``).
"""

from __future__ import annotations

import hashlib
import json
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

CHAMPION_ALIAS = "champion"
#: The experiment holds model-training runs. (MLflow 3.18's UI still opens on its GenAI view until the
#: user switches to "Model training", or a link carries ``?workflowType=machine_learning``: :func:`ui_link`.)
EXPERIMENT_KIND_TAG = ("mlflow.experimentKind", "custom_model_development")
#: A saved view of the runs table (MLflow UI "Views"): sorted by the primary scheme's accuracy, that
#: accuracy and its MAE in levels as columns. The tag format is the UI's own (MLflow 3.18).
SAVED_VIEW_KEY = "gearml-primary"


@dataclass
class TrackedRun:
    model: str
    run_id: str
    model_uri: str
    metrics: dict[str, float]


@dataclass
class TrackedExperiment:
    """Where an experiment went: store, experiment id, one :class:`TrackedRun` per model, the champion."""

    tracking_uri: str
    experiment_name: str
    experiment_id: str
    runs: list[TrackedRun] = field(default_factory=list)
    champion: TrackedRun | None = None
    """The run of this invocation that holds the alias champion (None when ``kept_champion``)."""
    best: TrackedRun | None = None
    """The best run of this invocation (registered as ``registered_version``)."""
    kept_champion: dict | None = None
    """The earlier champion that kept the alias: same data and better on the primary scheme (``why``
    "better"), or other data or evaluation (``why`` "other data", with ``differs``: what differs)."""
    registered_model: str = ""
    registered_version: str = ""

    def run_of(self, model: str) -> TrackedRun:
        return next(r for r in self.runs if r.model == model)


def flat_params(prefix: str, params: dict[str, Any]) -> dict[str, Any]:
    """Nested dicts flattened to ``prefix.key.sub`` MLflow parameters (non-scalars as JSON)."""
    out = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flat_params(f"{name}.", value))
        else:
            out[name] = (
                value if isinstance(value, int | float | str | bool) else json.dumps(value, default=str)
            )
    return out


class ExperimentTracker:
    """Logs the models of one experiment run into an MLflow store (see the module docstring)."""

    def __init__(self, experiment_name: str, tracking_uri: str | None = None, provenance: dict | None = None):
        import mlflow

        from gearml.tracking.store import ensure_store, get_or_create_experiment

        self.store = ensure_store(tracking_uri)  # once, in this process (model processes: forkserver)
        mlflow.set_tracking_uri(self.store.uri)
        mlflow.set_registry_uri(self.store.uri)
        self.experiment_id = get_or_create_experiment(self.store, experiment_name)
        from mlflow.tracking import MlflowClient

        self.client = MlflowClient(tracking_uri=self.store.uri, registry_uri=self.store.uri)
        self.client.set_experiment_tag(self.experiment_id, *EXPERIMENT_KIND_TAG)
        self.tracked = TrackedExperiment(self.store.uri, experiment_name, self.experiment_id)
        self._view_saved = False
        self._dataset_input = None
        self._provenance = dict(provenance or {})
        self._warned: set[str] = set()
        self._started_ms = int(time.time() * 1000) - 1000  # runs this tracker starts begin after this

    # -- one run per model ---------------------------------------------------------------------------
    def log_model(self, result, model) -> TrackedRun:
        """Log one finished model of ``result`` (an ExperimentResult) as an MLflow run."""
        import matplotlib.pyplot as plt
        import mlflow

        with mlflow.start_run(run_name=model.label, experiment_id=self.experiment_id) as run:
            mlflow.log_params(self._params(result, model))
            mlflow.set_tags(
                {
                    "gearml.model": model.spec.name,
                    "gearml.dataset": result.dataset_name,
                    "gearml.mode": model.mode,
                }
            )
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # MLflow's hints about integer columns and local sources
                mlflow.log_input(self._dataset(result), context="training")
            metrics = model.metrics()
            # the headline metrics first: the UI lists a run's metrics, and preselects the compare plot's,
            # in logging order
            headline = [
                f"{s}_{m}"
                for s in dict.fromkeys((result.primary, *model.evaluations))
                for m in ("accuracy", "mae_levels")
            ]
            first = {k: float(metrics[k]) for k in headline if k in metrics and np.isfinite(metrics[k])}
            mlflow.log_metrics(first)
            for scheme, evaluation in model.evaluations.items():
                for step, fold in enumerate(evaluation.folds):
                    mlflow.log_metric(f"{scheme}_fold_accuracy", fold.accuracy, step=step)
                mlflow.log_figure(
                    evaluation.plot(title=f"{model.label}: {scheme}"), f"figures/confusion_{scheme}.png"
                )
                mlflow.log_text(evaluation.to_dataframe().to_csv(index=False), f"tables/folds_{scheme}.csv")
                mlflow.log_text(
                    pd.DataFrame(
                        evaluation.confusion, index=result.class_names, columns=result.class_names
                    ).to_csv(),
                    f"tables/confusion_{scheme}.csv",
                )
                fig = evaluation.plot_ranking()
                if fig is not None:
                    stability = evaluation.ranking_stability()
                    metrics[f"{scheme}_ranking_spearman"] = stability["spearman"]
                    metrics[f"{scheme}_ranking_kendall_w"] = stability["kendall_w"]
                    mlflow.log_figure(fig, f"figures/ranking_{scheme}.png")
                    mlflow.log_text(
                        evaluation.feature_scores().to_csv(), f"tables/ranking_scores_{scheme}.csv"
                    )
                    mlflow.log_text(evaluation.feature_ranks().to_csv(), f"tables/ranking_ranks_{scheme}.csv")
                plt.close("all")
            for name, curve in model.noise_curves.items():
                mlflow.log_figure(curve.plot(), f"figures/noise_{name}.png")
                mlflow.log_text(curve.to_dataframe().to_csv(index=False), f"tables/noise_{name}.csv")
                plt.close("all")
            if getattr(model, "label_free", None) is not None:
                _log_label_free(model.label_free)
            if result.sensitivity is not None and result.config.reads_experiment_features(model.spec):
                mlflow.log_figure(result.sensitivity.plot(), "figures/change_percentage.png")
                mlflow.log_text(
                    (100.0 * result.sensitivity.mean_change()).to_csv(), "tables/change_percentage.csv"
                )
                plt.close("all")
            if model.tuned:
                mlflow.log_params(flat_params("tune.best.", model.tuned["best_params"]))
            model_uri = self._log_exported(result, model)
            mlflow.log_metrics({k: float(v) for k, v in metrics.items() if k not in first and np.isfinite(v)})
        tracked = TrackedRun(model.label, run.info.run_id, model_uri, metrics)
        if not self._view_saved:
            self._save_view(result.primary)
        self.tracked.runs.append(tracked)
        return tracked

    def _save_view(self, primary: str) -> None:
        """The saved runs-table view of :data:`SAVED_VIEW_KEY` (best effort: an unknown UI format only
        means the view does not show)."""
        import time

        now = int(time.time() * 1000)
        state = {
            "orderByKey": f"metrics.`{primary}_accuracy`",
            "orderByAsc": False,
            "selectedColumns": [
                f"metrics.`{primary}_accuracy`",
                f"metrics.`{primary}_mae_levels`",
                "attributes.`Models`",
            ],
        }
        view = {
            "name": f"gearml: {primary} accuracy",
            "createdAt": now,
            "updatedAt": now,
            "state": json.dumps(state),
        }
        self.client.set_experiment_tag(
            self.experiment_id, f"mlflow.sharedViewState.{SAVED_VIEW_KEY}", json.dumps(view)
        )
        self._view_saved = True

    def _params(self, result, model) -> dict[str, Any]:
        config = result.config
        params = {
            "dataset": result.dataset_name,
            "dataset_fingerprint": dataset_fingerprint(result.dataset_path),
            "dataset_path": str(result.dataset_path),
            "n_records": result.n_records,
            "n_recordings": result.n_recordings,
            "fs_hz": result.fs_hz,
            "channels": ",".join(result.channels),
            "record_length": result.record_length,
            "n_features": model.n_features,
            "levels": ",".join(result.class_names),
            "schemes": ",".join(config.model_schemes(model.spec)),
            "cv_folds": config.evaluation.cv_folds,
            **self._provenance,
            "primary_scheme": config.primary,
            "seed": config.seed,
            "mode": model.mode,
            "model": _model_name(model),
            **flat_params("features.", model.features.as_table()),
            **flat_params("ranking.", config.ranking_of(model.spec) or {"method": "none"}),
            **flat_params("model.", model.spec.params),
        }
        if model.tuned:
            params["tune.grid"] = json.dumps(model.tuned["grid"], default=str)
            params["tune.inner"] = model.tuned["inner"]
        params.update(self._what_ran(result, model, params))
        return params

    def _what_ran(self, result, model, params: dict[str, Any]) -> dict[str, Any]:
        """The parameters that ran where they differ from the config's (grouped-CV folds lowered to the
        recordings of the rarest level, a ranking k above the features), the asked value beside them,
        each with one warning per experiment run."""
        from gearml.learning.splits import GROUPED_CV

        out: dict[str, Any] = {}
        asked = result.config.evaluation.cv_folds
        if GROUPED_CV in model.evaluations:
            ran = len(model.evaluations[GROUPED_CV].folds)
            if ran != asked:
                out.update({"cv_folds": ran, "cv_folds_asked": asked})
                self._warn(
                    "cv_folds",
                    f"[evaluation] cv_folds = {asked}: grouped_cv ran {ran} folds (no more than the "
                    f"recordings of the rarest damage level); the runs log cv_folds = {ran} "
                    f"(cv_folds_asked = {asked})",
                )
        kept = _ranking_kept(model.exported)
        k_asked = params.get("ranking.k")
        if kept and "ranking.k" in params and [str(k_asked)] * len(kept) != [str(k) for k in kept]:
            shown = kept[0] if len(set(kept)) == 1 else ",".join(map(str, kept))
            out.update({"ranking.k": shown, "ranking.k_asked": k_asked})
            if k_asked != "all":
                self._warn(
                    f"k:{model.label}",
                    f"[[models]] {model.label}: ranking k = {k_asked} kept {shown} features (all there are); "
                    f"its run logs ranking.k = {shown} (ranking.k_asked = {k_asked})",
                )
        return out

    def _warn(self, key: str, message: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            warnings.warn(message, UserWarning, stacklevel=3)

    def end_unfinished(self, status: str = "FAILED") -> list[str]:
        """Mark the runs this tracker started that did not finish (still ``RUNNING``, or ``FAILED`` by
        MLflow's run context on the way out) as ``status`` (``KILLED`` for an interrupt); best effort:
        a store that fails again leaves them. Returns the run ids marked."""
        import mlflow

        finished = {run.run_id for run in self.tracked.runs}
        marked = []
        try:
            if mlflow.active_run() is not None:
                mlflow.end_run(status)
            found = self.client.search_runs(
                [self.experiment_id],
                filter_string=f"attributes.start_time >= {self._started_ms}",
                max_results=1000,
            )
            for run in found:
                if run.info.run_id not in finished and run.info.status in ("RUNNING", "FAILED", "SCHEDULED"):
                    if run.info.status != status:
                        self.client.set_terminated(run.info.run_id, status)
                    marked.append(run.info.run_id)
        except Exception:  # noqa: BLE001 (the store failed: the caller reports that failure)
            pass
        return marked

    def _dataset(self, result):
        if self._dataset_input is None:
            import mlflow

            table = getattr(result, "feature_table", None)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self._dataset_input = mlflow.data.from_pandas(
                    table,
                    source=str(result.dataset_path.resolve()),
                    name=result.dataset_name,
                    targets="damage_level",
                )
        return self._dataset_input

    def _log_exported(self, result, model) -> str:
        from gearml.tracking.export import log_model

        exported = result.assessment_model(model)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            example = _self_sufficient_example(exported, result.input_example)
            info = log_model(exported, name="model", input_example=example)
        return info.model_uri

    # -- champion --------------------------------------------------------------------------------
    def register_champion(self, result, replace_champion: bool = False) -> TrackedExperiment:
        """Register the best model of this run under ``[experiment] registered_model`` and give it the
        alias champion, unless the version holding the alias (its run not deleted) was trained on the same
        data and evaluation (:meth:`_comparable`, the dataset's fingerprint among them) and ranks better on
        the primary scheme (higher accuracy, then lower MAE; a tie goes to the new run), or was trained on
        other data or evaluation and ``replace_champion`` is not given: then the alias stays
        (``kept_champion``, with ``why``)."""
        import mlflow

        best = result.champion
        run = self.tracked.run_of(best.label)
        name = result.config.registered_model
        kept = self._kept_champion(name, result, best, replace_champion)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            version = mlflow.register_model(run.model_uri, name)
        if kept is None:
            self.client.set_registered_model_alias(name, CHAMPION_ALIAS, version.version)
            self.client.set_tag(run.run_id, "gearml.champion", "true")
            self.tracked.champion = run
        self.tracked.best = run
        self.tracked.kept_champion = kept
        self.tracked.registered_model = name
        self.tracked.registered_version = str(version.version)
        return self.tracked

    def _comparable(self, result) -> dict[str, str]:
        """What must match for two runs' primary metrics to be compared, and for the alias to move from one
        to the other: the data (its fingerprint: the content of its files) and how it was split (MLflow
        params are strings)."""
        config = result.config
        return {
            "dataset": str(result.dataset_name),
            "dataset_fingerprint": dataset_fingerprint(result.dataset_path),
            "n_records": str(result.n_records),
            "levels": ",".join(result.class_names),
            "channels": ",".join(result.channels),
            "primary_scheme": str(result.primary),
            "cv_folds": str(_folds_ran(result)),
            "seed": str(config.seed),
        }

    def _kept_champion(self, name: str, result, best, replace_champion: bool) -> dict | None:
        """The current champion (version, run id, model, primary accuracy and MAE, ``why``) when the alias
        stays on it (see :meth:`register_champion`); None when it moves (no champion yet, its run deleted,
        ``best`` at least as good on the same data, or other data with ``replace_champion``)."""
        from mlflow.exceptions import MlflowException

        try:
            current = self.client.get_model_version_by_alias(name, CHAMPION_ALIAS)
            old = self.client.get_run(current.run_id)
        except MlflowException:
            return None
        if old.info.lifecycle_stage == "deleted":  # a deleted run gives way
            return None
        primary = result.primary
        old_acc = old.data.metrics.get(f"{primary}_accuracy")
        old_mae = old.data.metrics.get(f"{primary}_mae_levels", np.inf)
        kept = {
            "version": str(current.version),
            "run_id": current.run_id,
            "model": old.data.tags.get("mlflow.runName", ""),
            "accuracy": float(np.nan if old_acc is None else old_acc),
            "mae_levels": float(old_mae),
        }
        comparable = self._comparable(result)
        if "dataset_fingerprint" not in old.data.params:  # logged before fingerprints: name and digest
            comparable.pop("dataset_fingerprint")
        differs = [k for k, v in comparable.items() if old.data.params.get(k) != v]
        digests = {d.dataset.digest for d in old.inputs.dataset_inputs}
        if (
            digests
            and self._dataset(result).digest not in digests
            and "dataset_fingerprint" not in comparable
        ):
            differs.append("dataset digest")
        if differs:
            if replace_champion:
                return None
            shown = ", ".join(
                f"{k} {old.data.params.get(k, '?')!s:.20} vs {comparable.get(k, '?')!s:.20}"
                for k in differs[:3]
            )
            return {**kept, "why": "other data", "differs": shown}
        new = best.metrics()
        new_acc, new_mae = new.get(f"{primary}_accuracy", -np.inf), new.get(f"{primary}_mae_levels", np.inf)
        if old_acc is None or (old_acc, -old_mae) <= (new_acc, -new_mae):
            return None
        return {**kept, "why": "better"}


def _folds_ran(result) -> int:
    """The grouped-CV folds the experiment ran (what its runs log as ``cv_folds``), else the config's."""
    from gearml.learning.splits import GROUPED_CV

    for model in result.models:
        if GROUPED_CV in model.evaluations:
            return len(model.evaluations[GROUPED_CV].folds)
    return result.config.evaluation.cv_folds


def dataset_fingerprint(path) -> str:
    """The content identity of a dataset folder: the SHA-256 of its manifest's file checksums (the
    signals and the metadata), the first 16 hex digits; "" when the folder has no readable manifest."""
    try:
        manifest = json.loads((Path(path) / "manifest.json").read_text())
        checksums = manifest["checksums"]
    except (OSError, ValueError, KeyError, TypeError):
        return ""
    return hashlib.sha256(json.dumps(checksums, sort_keys=True).encode()).hexdigest()[:16]


def _ranking_kept(model) -> list[int]:
    """The features each fitted ranking step of ``model`` kept (one per ensemble member)."""
    from gearml.learning.ranking import RankingSelector
    from gearml.learning.walk import find

    return [int(step.k_) for step in find(model, RankingSelector) if hasattr(step, "k_")]


def _log_label_free(label_free) -> None:
    """The damage index's label-free assessment of the dataset: its figures (the index per state against
    the healthy band, the components per state, the spectrum around the most often named component) and
    tables (one row per record; the components named per state). Its metrics are the model's."""
    import matplotlib.pyplot as plt
    import mlflow

    mlflow.log_figure(label_free.plot(), "figures/index_label_free.png")
    mlflow.log_figure(label_free.plot_components(), "figures/index_components.png")
    if label_free.spectrum is not None:
        mlflow.log_figure(label_free.spectrum.plot(), "figures/index_spectrum.png")
    plt.close("all")
    mlflow.log_text(label_free.to_dataframe().to_csv(index=False), "tables/label_free_records.csv")
    mlflow.log_text(label_free.named().to_csv(index=False), "tables/label_free_components.csv")


def _self_sufficient_example(exported, example):
    """``example`` if the model predicts it from the records alone (MLflow checks an input example by
    predicting it without conditions or references), else None (the signature stays)."""
    from gearml.errors import InputError

    if example is None or exported.baseline != "none" or exported.condition_inputs:
        return None
    try:
        exported.predict(example)
    except (InputError, ValueError):
        return None
    return example


def _model_name(model) -> str:
    """The model's registry name, or ``a|b|...`` when the classifier itself is chosen inside the folds."""
    choices = (model.spec.tune or {}).get("clf") if isinstance(model.spec.tune, dict) else None
    return "|".join(map(str, choices)) if choices else model.spec.name


def ui_link(tracked: TrackedExperiment, port: int = 5000) -> str:
    """The MLflow UI address of the experiment's runs table in the "Model training" view and the saved
    view (sorted by the primary accuracy)."""
    return (
        f"http://127.0.0.1:{port}/#/experiments/{tracked.experiment_id}/runs"
        f"?workflowType=machine_learning&viewStateShareKey={SAVED_VIEW_KEY}"
    )
