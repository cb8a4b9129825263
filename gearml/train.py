"""Training tracked in MLflow: :func:`train` (an experiment run, every model logged, the champion registered)
and ``python -m gearml.train``, the same as ``gearml train`` (:mod:`gearml.commands.train`)."""

from __future__ import annotations

from typing import Any


def train(
    config,
    *,
    tracking_uri: str | None = None,
    datasets_dir=None,
    data_dir=None,
    models: list[str] | None = None,
    workers: int | None = None,
    progress: bool = True,
    on_run: Any = None,
):
    """Run ``config`` (:func:`gearml.learning.experiment.run_experiment`), log every model as it finishes
    (:class:`gearml.tracking.runs.ExperimentTracker`) and register the champion; returns
    ``(ExperimentResult, TrackedExperiment)``. ``on_run(model, run)`` is called after each model is
    logged. A misspelt model, a bad store or a config its data refuse fails before anything is made."""
    from gearml.learning.experiment import run_experiment
    from gearml.learning.pipelines import check_experiment
    from gearml.learning.schema import select_models
    from gearml.tracking.runs import ExperimentTracker
    from gearml.tracking.store import check_store

    select_models(config, models)
    check_experiment(config, datasets_dir=datasets_dir, data_dir=data_dir)
    check_store(tracking_uri)
    trackers: list[ExperimentTracker] = []

    def on_model_done(result, model):
        if not trackers:  # the store and experiment are made when there is a first run to log
            trackers.append(ExperimentTracker(config.name, tracking_uri))
        run = trackers[0].log_model(result, model)
        if on_run is not None:
            on_run(model, run)

    result = run_experiment(
        config,
        datasets_dir=datasets_dir,
        data_dir=data_dir,
        models=models,
        workers=workers,
        progress=progress,
        on_model_done=on_model_done,
    )
    return result, trackers[0].register_champion(result)


if __name__ == "__main__":
    from gearml.cli import exit_process
    from gearml.commands.train import main

    exit_process(main())
