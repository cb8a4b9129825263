"""The MLflow tracking store of a gearml checkout: URI, creation, checks before MLflow opens it.

Default store: ``sqlite:///<cwd>/mlruns/mlflow.db`` with the artifacts in ``<cwd>/mlruns/artifacts/``.
``MLFLOW_TRACKING_URI`` (or an explicit ``uri``) overrides it.

- :func:`ensure_store` (training): creates a missing or empty SQLite store (schema included). Call it
  once in the parent process before any parallel work: SQLite schema migrations race when several
  processes open a fresh database at once.
- :func:`open_store` (prediction): opens an existing store and never creates one; a missing store is an
  :class:`~gearml.errors.InputError` ("no tracking store at ..., train first").

Both look at an SQLite store before MLflow does (read-only, with :mod:`sqlite3`) and raise a one-line
:class:`~gearml.errors.StoreError` naming the file and what to do when it cannot be used: a file that is
not an SQLite database, an SQLite database of something else, an unreadable file, a store another
process holds locked for longer than :data:`LOCK_TIMEOUT_S`, or (training) a store or folder that is not
writable, and an experiment whose artifacts lie outside the store's folder (a store copied with
``cp -r`` keeps the original's absolute artifact paths: training into the copy would write into the
original). A tracking server (``http://...``) is reached first with a plain connection and then asked
once without retries, each within :data:`SERVER_TIMEOUT_S`, so an unreachable one is named in seconds.
A legacy MLflow file store (``mlruns/`` holding ``meta.yaml`` experiment folders and no database) is
refused with :class:`LegacyFileStoreError`, whose message ends with the migration command.
"""

from __future__ import annotations

import contextlib
import os
import socket
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote, urlparse

from gearml.errors import InputError, StoreError

DEFAULT_DB_NAME = "mlflow.db"
DEFAULT_STORE_DIR = "mlruns"
ARTIFACTS_DIR = "artifacts"
_ELSEWHERE = "set --tracking-uri or MLFLOW_TRACKING_URI to another store"
#: How long a store locked by another process (a training writing to it) is waited for, s.
LOCK_TIMEOUT_S = 5.0
#: How long a tracking server may take to accept a connection and to answer the first request, s.
SERVER_TIMEOUT_S = 5.0


class LegacyFileStoreError(StoreError):
    """The tracking location is an MLflow file store (yaml folders), which MLflow 3 no longer opens.

    The message is one line ending with the migration command (also in ``command``)."""

    def __init__(self, store_dir: Path, target_uri: str):
        self.store_dir = Path(store_dir)
        self.target_uri = target_uri
        self.command = migration_command(self.store_dir, target_uri)
        super().__init__(
            f"{self.store_dir} is a legacy MLflow file store (experiment folders with meta.yaml, no "
            f"database), which MLflow 3 does not open; migrate it with: {self.command}"
        )


@dataclass(frozen=True)
class TrackingStore:
    """A resolved tracking store: ``uri`` for MLflow, ``artifact_root`` (local folder or None)."""

    uri: str
    artifact_root: Path | None
    created: bool = False

    def artifact_location(self, experiment_name: str) -> str | None:
        """Artifact URI of a new experiment: ``<artifact_root>/<experiment_name>``, None if remote."""
        if self.artifact_root is None:
            return None
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in experiment_name)
        return (self.artifact_root / safe).resolve().as_uri()


def default_tracking_uri(cwd: str | os.PathLike | None = None) -> str:
    """``sqlite:///<cwd>/mlruns/mlflow.db`` (absolute, so it does not depend on where MLflow runs)."""
    base = Path(cwd if cwd is not None else os.getcwd()).resolve()
    return f"sqlite:///{base / DEFAULT_STORE_DIR / DEFAULT_DB_NAME}"


def resolve_tracking_uri(uri: str | None = None, cwd: str | os.PathLike | None = None) -> str:
    """The explicit ``uri``, else ``$MLFLOW_TRACKING_URI``, else :func:`default_tracking_uri`; an explicit
    ``uri`` that is empty is an ``InputError`` (never silently the default store)."""
    if uri is not None and not str(uri).strip():
        raise InputError(
            "--tracking-uri is empty: give a tracking URI, or leave it out for the default store"
        )
    uri = str(uri) if uri else os.environ.get("MLFLOW_TRACKING_URI", "").strip() or default_tracking_uri(cwd)
    _check_driver(uri)
    return uri


def _check_driver(uri: str) -> None:
    """:class:`StoreError` when a database URI's driver (``postgresql://``: psycopg2, ...) is not
    installed (MLflow's ``ModuleNotFoundError`` would be a traceback)."""
    if uri.split(":", 1)[0].split("+")[0] not in ("postgresql", "mysql", "mssql"):
        return
    import sqlalchemy.engine

    try:
        dialect = sqlalchemy.engine.make_url(uri).get_dialect()
        dialect.import_dbapi()
    except ImportError as exc:
        raise StoreError(
            f"tracking store {uri.split(':', 1)[0]}://...: its database driver "
            f"({getattr(exc, 'name', None) or exc}) is not installed; install it, or {_ELSEWHERE}"
        ) from exc
    except Exception as exc:  # noqa: BLE001 -- sqlalchemy's ArgumentError for a malformed URL
        raise StoreError(f"tracking URI {uri.split(':', 1)[0]}://...: not a database URL ({exc})") from exc


def sqlite_path(uri: str) -> Path | None:
    """Database file of a ``sqlite:///`` URI (None for other schemes)."""
    if not uri.startswith("sqlite:"):
        return None
    path = uri[len("sqlite:") :]
    if path.startswith("///"):  # sqlite:///relative or sqlite:////absolute
        path = path[3:]
    if not path or path == ":memory:":
        return None
    return Path(unquote(path))


def _file_store_dir(uri: str) -> Path | None:
    """Folder of a file-store URI (``file:///...`` or a plain path), None for other schemes."""
    parsed = urlparse(uri)
    if parsed.scheme == "file":
        return Path(unquote(parsed.path))
    if parsed.scheme == "" or (len(parsed.scheme) == 1 and os.name == "nt"):
        return Path(uri)
    return None


def is_legacy_file_store(folder: str | os.PathLike) -> bool:
    """True when ``folder`` holds MLflow file-store experiments (``<id>/meta.yaml``)."""
    folder = Path(folder)
    if not folder.is_dir():
        return False
    if (folder / "meta.yaml").is_file():  # pointed at one experiment folder
        return True
    return any((child / "meta.yaml").is_file() for child in folder.iterdir() if child.is_dir())


def migration_command(store_dir: str | os.PathLike, target_uri: str) -> str:
    """Shell command migrating the file store in ``store_dir`` into the SQLite database ``target_uri``."""
    return f"mlflow migrate-filestore --source {Path(store_dir).resolve()} --target {target_uri}"


def check_not_legacy(uri: str) -> None:
    """Raise :class:`LegacyFileStoreError` if ``uri`` is, or shadows, a legacy file store."""
    file_dir = _file_store_dir(uri)
    if file_dir is not None:
        target = f"sqlite:///{file_dir.resolve() / DEFAULT_DB_NAME}"
        if is_legacy_file_store(file_dir):
            raise LegacyFileStoreError(file_dir, target)
        raise InputError(
            f"tracking URI {uri!r} is a file store, which MLflow 3 no longer opens; use a database URI "
            f"such as {target!r}"
        )
    db = sqlite_path(uri)
    if db is not None and (not db.exists() or db.stat().st_size == 0) and is_legacy_file_store(db.parent):
        raise LegacyFileStoreError(db.parent, uri)


def _sqlite_kind(db: Path) -> str:
    """What the file ``db`` is, read-only and without MLflow: ``"missing"``, ``"empty"`` (no file content
    or no table) or ``"mlflow"`` (has MLflow's ``experiments`` table); :class:`StoreError` otherwise."""
    if not db.exists():
        return "missing"
    if db.is_dir():
        raise StoreError(f"tracking store {db} is a folder, not an SQLite database file; {_ELSEWHERE}")
    if db.stat().st_size == 0:
        return "empty"
    try:
        connection = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True, timeout=LOCK_TIMEOUT_S)
        try:
            rows = connection.execute("SELECT name FROM sqlite_master WHERE type='table'").fetchall()
            tables = {row[0] for row in rows}
        finally:
            connection.close()
    except sqlite3.DatabaseError as exc:  # includes "file is not a database", "unable to open"
        if _locked(exc):
            raise _locked_error(db) from exc
        if not os.access(db, os.R_OK):
            raise StoreError(
                f"tracking store {db} is not readable ({exc}); fix its permissions or {_ELSEWHERE}"
            ) from exc
        raise StoreError(
            f"tracking store {db} is not an SQLite database ({exc}); move the file away (training then "
            f"creates a new store there) or {_ELSEWHERE}"
        ) from exc
    if not tables:
        return "empty"
    if "experiments" not in tables:
        raise StoreError(
            f"{db} is an SQLite database but not an MLflow tracking store (no experiments table; tables "
            f"{sorted(tables)[:5]}); {_ELSEWHERE}"
        )
    return "mlflow"


def _locked(exc: BaseException) -> bool:
    """Whether ``exc`` (SQLite's, or SQLAlchemy's or MLflow's wrapping it) says the database is locked."""
    return "database is locked" in str(exc) or "database table is locked" in str(exc)


def _locked_error(db) -> StoreError:
    return StoreError(
        f"tracking store {db} is locked by another process writing to it (a training, the MLflow UI or a "
        f"copy tool) and stayed locked for {LOCK_TIMEOUT_S:g} s; run again when it is done, or {_ELSEWHERE}"
    )


def check_server(uri: str) -> None:
    """:class:`StoreError` unless the tracking server of an ``http(s)://`` ``uri`` accepts a connection
    within :data:`SERVER_TIMEOUT_S` (other URIs: nothing to do)."""
    parsed = urlparse(uri)
    if parsed.scheme not in ("http", "https"):
        return
    try:
        port = parsed.port or (443 if parsed.scheme == "https" else 80)
        host = parsed.hostname or ""
    except ValueError as exc:
        raise StoreError(f"tracking URI {uri!r} is not a valid address ({exc})") from exc
    if not host:
        raise StoreError(f"tracking URI {uri!r} names no host")
    try:
        with socket.create_connection((host, port), timeout=SERVER_TIMEOUT_S):
            pass
    except OSError as exc:
        why = "no answer" if isinstance(exc, TimeoutError | socket.timeout) else (exc.strerror or str(exc))
        raise StoreError(
            f"cannot reach the tracking server {uri} within {SERVER_TIMEOUT_S:g} s ({why}); check the "
            f"address (http://host:port) and that the server runs (mlflow server ...), or {_ELSEWHERE}"
        ) from exc


@contextlib.contextmanager
def _one_quick_request():
    """MLflow's HTTP requests inside: no retries, :data:`SERVER_TIMEOUT_S` each (MLflow reads these at
    every request; its defaults retry for minutes)."""
    names = {"MLFLOW_HTTP_REQUEST_MAX_RETRIES": "0", "MLFLOW_HTTP_REQUEST_TIMEOUT": f"{SERVER_TIMEOUT_S:.0f}"}
    saved = {name: os.environ.get(name) for name in names}
    os.environ.update(names)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def check_artifacts_inside(db: Path, experiment_name: str) -> None:
    """:class:`StoreError` when the experiment ``experiment_name`` of the SQLite store ``db`` keeps its
    artifacts in a local folder outside the store's folder (read-only, without MLflow): a store copied
    with ``cp -r`` still names the original's folder, and training into the copy would write there."""
    try:
        connection = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True, timeout=LOCK_TIMEOUT_S)
        try:
            rows = connection.execute(
                "SELECT artifact_location FROM experiments WHERE name = ?", (experiment_name,)
            ).fetchall()
        finally:
            connection.close()
    except sqlite3.DatabaseError as exc:
        if _locked(exc):
            raise _locked_error(db) from exc
        return  # another schema: MLflow itself says what is wrong when it opens the store
    if len(rows) != 1 or not isinstance(rows[0][0], str):
        return
    folder = _local_folder(rows[0][0])
    if folder is None:
        return  # remote artifacts (s3:, a server's): not a copied folder
    store_dir = db.resolve().parent
    if not folder.resolve().is_relative_to(store_dir):
        raise StoreError(
            f"tracking store {db}: experiment {experiment_name!r} keeps its artifacts in {folder}, outside "
            f"the store's folder {store_dir} (a store copied with cp -r still names the original's folders); "
            f"training would write this run's artifacts there. Train into the original store, or start a "
            f"new one (--tracking-uri sqlite:///<new folder>/{DEFAULT_DB_NAME}), or give the experiment "
            "another name ([experiment] name)"
        )


def registered_model_folder(uri: str, name: str, *, alias: str | None = None, version: int | None = None):
    """Local folder of the registered model version ``name@alias`` (or ``name`` version ``version``) in
    the SQLite store ``uri``, read-only and without importing MLflow (its import and store set-up are
    most of a prediction's start-up). ``None`` whenever the case is not that simple (another backend,
    workspaces in use, a schema or a row that differs from what MLflow 3 writes, a version not READY,
    artifacts that are not a local folder): the caller then asks MLflow, which answers or explains."""
    db = sqlite_path(uri)
    workspaces = os.environ.get("MLFLOW_ENABLE_WORKSPACES", "").lower() in ("1", "true")
    if db is None or not db.is_file() or workspaces:
        return None
    try:
        connection = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True)
        try:
            if alias is not None:
                rows = connection.execute(
                    "SELECT version FROM registered_model_aliases WHERE name = ? AND alias = ?", (name, alias)
                ).fetchall()
                if len(rows) != 1:
                    return None
                version = rows[0][0]
            rows = connection.execute(
                "SELECT storage_location, status FROM model_versions WHERE name = ? AND version = ?",
                (name, int(version)),
            ).fetchall()
        finally:
            connection.close()
    except (sqlite3.Error, TypeError, ValueError):
        return None
    if len(rows) != 1 or rows[0][1] != "READY" or not isinstance(rows[0][0], str):
        return None
    folder = _local_folder(rows[0][0])
    return folder if folder is not None and folder.is_dir() else None


def _local_folder(location: str) -> Path | None:
    """The local folder an artifact location names (``file:`` URI or absolute path); None for a remote one."""
    parsed = urlparse(location)
    if parsed.scheme == "file" and parsed.netloc in ("", "localhost"):
        return Path(unquote(parsed.path))
    if parsed.scheme == "" and Path(location).is_absolute():
        return Path(location)
    return None


def _nearest_existing(path: Path) -> Path:
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _check_writable(db: Path, artifact_root: Path) -> None:
    """:class:`StoreError` unless training can write the database (and its journal next to it) and the
    artifact folder, creating what is missing."""
    targets = [db] if db.exists() else []
    targets += [_nearest_existing(db.parent), _nearest_existing(artifact_root)]
    for target in dict.fromkeys(targets):
        mode = os.W_OK | (os.X_OK if target.is_dir() else 0)
        if not os.access(target, mode):
            what = "folder" if target.is_dir() else "file"
            raise StoreError(
                f"tracking store {db}: the {what} {target} is not writable and training writes runs and "
                f"artifacts there; make it writable or {_ELSEWHERE}"
            )


def _open_with_mlflow(uri: str, where: str) -> None:
    """Open the store once through MLflow (creates the schema of an empty SQLite database); failures
    become one-line :class:`StoreError` messages."""
    import sqlalchemy.exc
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    try:
        with _one_quick_request() if sqlite_path(uri) is None else contextlib.nullcontext():
            MlflowClient(tracking_uri=uri).search_experiments(max_results=1)
    except (MlflowException, sqlalchemy.exc.SQLAlchemyError, sqlite3.Error, OSError) as exc:
        if _locked(exc):
            raise _locked_error(where) from exc
        text = getattr(exc, "message", None) or str(exc)
        first = text.strip().splitlines()[0] if text.strip() else type(exc).__name__
        raise StoreError(f"tracking store {where} cannot be opened: {first}; {_ELSEWHERE}") from exc


def check_store(
    uri: str | None = None, cwd: str | os.PathLike | None = None, experiment_name: str | None = None
) -> str:
    """The checks of :func:`ensure_store` that need no change on disk (legacy file store, a file that is
    not an MLflow store, a lock, an existing store's schema, permissions, an unreachable server, and with
    ``experiment_name`` its artifacts outside the store's folder); returns the resolved URI. Training
    calls it before the dataset is made and creates the store when its first model is done (the model
    processes are started by a forkserver, so they never inherit the store's connections)."""
    uri = resolve_tracking_uri(uri, cwd)
    check_not_legacy(uri)
    db = sqlite_path(uri)
    if db is None:
        check_server(uri)
        _open_with_mlflow(uri, uri)  # a server or another database: reachable, right schema
        return uri
    if _sqlite_kind(db) == "mlflow":
        _open_with_mlflow(uri, str(db))  # an existing store: its schema (opening it changes nothing)
        if experiment_name is not None:
            check_artifacts_inside(db, experiment_name)
    _check_writable(db, db.parent / ARTIFACTS_DIR)
    return uri


def ensure_store(uri: str | None = None, cwd: str | os.PathLike | None = None) -> TrackingStore:
    """The store training writes to: resolve the URI, refuse legacy file stores and unusable files, create
    a missing or empty SQLite store (folders, schema, artifact folder).

    Opens the store once, which creates the schema; call it in the parent process before starting
    worker processes. Raises :class:`StoreError` (one line, naming the file and what to do) for a file
    that is not an MLflow SQLite store or a store/folder that is not writable.
    """
    uri = check_store(uri, cwd)  # opens an existing store or server once
    db = sqlite_path(uri)
    if db is None:
        return TrackingStore(uri=uri, artifact_root=None, created=False)
    kind = _sqlite_kind(db)
    artifact_root = db.parent / ARTIFACTS_DIR
    try:
        db.parent.mkdir(parents=True, exist_ok=True)
        artifact_root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        where = exc.filename or db.parent
        raise StoreError(
            f"tracking store {db}: cannot create {where} ({exc.strerror or exc}); {_ELSEWHERE}"
        ) from exc
    if kind != "mlflow":
        _open_with_mlflow(uri, str(db))  # creates the schema
    return TrackingStore(uri=uri, artifact_root=artifact_root, created=kind != "mlflow")


def open_store(uri: str | None = None, cwd: str | os.PathLike | None = None) -> TrackingStore:
    """An existing store for reading (prediction); never creates or changes one.

    A missing (or empty) SQLite store is an :class:`~gearml.errors.InputError` "no tracking store at ...,
    train first"; a file that is not an MLflow store a :class:`StoreError`. A read-only store is fine.
    Non-SQLite URIs (a tracking server, another database) are returned as they are.
    """
    uri = resolve_tracking_uri(uri, cwd)
    check_not_legacy(uri)
    db = sqlite_path(uri)
    if db is None:
        check_server(uri)
        return TrackingStore(uri=uri, artifact_root=None, created=False)
    if _sqlite_kind(db) != "mlflow":
        raise InputError(
            f"no tracking store at {db}, train first (python -m gearml.train), or set --tracking-uri / "
            f"MLFLOW_TRACKING_URI to an existing store"
        )
    _open_with_mlflow(uri, str(db))
    return TrackingStore(uri=uri, artifact_root=db.parent / ARTIFACTS_DIR, created=False)


def get_or_create_experiment(store: TrackingStore, name: str) -> str:
    """Id of the experiment ``name`` in ``store``, created (artifacts under the store) if missing."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=store.uri)
    experiment = client.get_experiment_by_name(name)
    db = sqlite_path(store.uri)
    if experiment is not None and db is not None:
        check_artifacts_inside(db, name)
    if experiment is not None:
        if experiment.lifecycle_stage == "deleted":
            client.restore_experiment(experiment.experiment_id)
        return experiment.experiment_id
    return client.create_experiment(name, artifact_location=store.artifact_location(name))
