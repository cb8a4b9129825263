"""Training tracked in MLflow: :func:`train` (an experiment run, every model logged, the champion registered)
and ``python -m gearml.train``, the same as ``gearml train`` (:mod:`gearml.commands.train`).

A run that cannot finish (Ctrl-C, a full disk, a store that fails while a model is logged) leaves no run
``RUNNING``: the runs this training started and did not finish are marked ``KILLED`` (interrupted) or
``FAILED``, and a failing store is one :class:`~gearml.errors.StoreError` line naming it (a full disk a
:class:`~gearml.errors.DiskFullError`), not MLflow's chained traceback.
"""

from __future__ import annotations

import errno
from typing import Any

#: errno values of a full device (no space, quota, file too large).
DISK_FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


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
    replace_champion: bool = False,
):
    """Run ``config`` (:func:`gearml.learning.experiment.run_experiment`), log every model as it finishes
    (:class:`gearml.tracking.runs.ExperimentTracker`) and register the champion; returns
    ``(ExperimentResult, TrackedExperiment)``. ``on_run(model, run)`` is called after each model is
    logged. A misspelt model, a bad store or a config its data refuse fails before anything is made;
    a failure or Ctrl-C later marks the unfinished runs (see the module docstring). ``replace_champion``:
    move the alias champion even from a model of other data or evaluation
    (:meth:`~gearml.tracking.runs.ExperimentTracker.register_champion`)."""
    from gearml.learning.experiment import run_experiment
    from gearml.learning.pipelines import check_experiment
    from gearml.learning.schema import select_models
    from gearml.tracking.runs import ExperimentTracker
    from gearml.tracking.store import check_store

    select_models(config, models)
    check_experiment(config, datasets_dir=datasets_dir, data_dir=data_dir)
    uri = check_store(tracking_uri, experiment_name=config.name)
    trackers: list[ExperimentTracker] = []

    def on_model_done(result, model):
        if not trackers:  # the store and experiment are made when there is a first run to log
            trackers.append(
                ExperimentTracker(config.name, tracking_uri, provenance=config_provenance(config))
            )
        run = trackers[0].log_model(result, model)
        if on_run is not None:
            on_run(model, run)

    try:
        result = run_experiment(
            config,
            datasets_dir=datasets_dir,
            data_dir=data_dir,
            models=models,
            workers=workers,
            progress=progress,
            on_model_done=on_model_done,
        )
        return result, trackers[0].register_champion(result, replace_champion)
    except BaseException as exc:
        marked = _end_unfinished(trackers, exc)
        failure = store_failure(exc, uri, marked)
        if failure is None:
            raise
        raise failure from exc


def config_provenance(config) -> dict[str, str]:
    """What produced a run, besides the dataset: the experiment config's path and SHA-256 (empty when
    the config was not read from a file)."""
    import hashlib
    from pathlib import Path

    path = Path(str(config.source))
    if not path.is_file():
        return {"config_path": str(config.source), "config_sha256": ""}
    return {
        "config_path": str(path.resolve()),
        "config_sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
    }


def _end_unfinished(trackers, exc: BaseException) -> list[str]:
    """Mark the runs the tracker started and did not finish ``KILLED`` (Ctrl-C) or ``FAILED``; a second
    Ctrl-C meanwhile is held back until they are marked. Returns their run ids."""
    import signal
    import threading

    if not trackers:
        return []
    status = "KILLED" if isinstance(exc, KeyboardInterrupt) else "FAILED"
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        return trackers[0].end_unfinished(status)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)


def store_failure(exc: BaseException, uri: str, marked: list[str]):
    """The one-line error a store failure while logging becomes (a full disk:
    :class:`~gearml.errors.DiskFullError`, a locked or failing store: :class:`~gearml.errors.StoreError`),
    None for every other exception (a bug keeps its traceback, Ctrl-C its one line)."""
    from gearml.errors import DiskFullError, GearmlError, StoreError

    if isinstance(exc, GearmlError) or not isinstance(exc, Exception):
        return None
    cause, text = exc, ""
    while cause is not None and not text:
        if isinstance(cause, OSError) and cause.errno in DISK_FULL_ERRNOS:
            text = f"no space left on the device ({cause.strerror or cause})"
        elif "database or disk is full" in str(cause) or "No space left" in str(cause):
            text = "no space left on the device (the database could not grow)"
        elif "database is locked" in str(cause):
            text = "the database stayed locked by another process"
        cause = cause.__cause__ or cause.__context__
    if not text and _is_store_error(exc):
        text = (str(getattr(exc, "message", "") or exc).strip().splitlines() or [type(exc).__name__])[0]
    if not text:
        return None
    runs = f"; run(s) {', '.join(marked)} marked FAILED" if marked else ""
    message = f"tracking store {uri}: {text} while logging{runs}; fix the store and train again"
    return DiskFullError(message) if text.startswith("no space") else StoreError(message)


def _is_store_error(exc: BaseException) -> bool:
    """MLflow's or SQLAlchemy's error about the store itself (not a bad parameter: a bug)."""
    import sqlite3

    try:
        import sqlalchemy.exc
        from mlflow.exceptions import MlflowException
    except ImportError:  # pragma: no cover (both are dependencies)
        return False
    if isinstance(exc, sqlite3.OperationalError | sqlalchemy.exc.OperationalError):
        return True
    return isinstance(exc, MlflowException) and isinstance(
        exc.__cause__ or exc.__context__, sqlite3.OperationalError | sqlalchemy.exc.OperationalError | OSError
    )


if __name__ == "__main__":
    from gearml.cli import exit_process
    from gearml.commands.train import main

    exit_process(main())
