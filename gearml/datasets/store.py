"""On-disk dataset format and the :class:`Dataset` loaded back from it.

A dataset is a folder ``datasets/<name>/`` holding

- ``signals.h5``: HDF5, one dataset per channel, shape (n_records, n_samples), float64, chunked one
  record per chunk, gzip-compressed and with a Fletcher-32 checksum per chunk (a damaged chunk is a read
  error, never other numbers); attributes ``fs_hz`` on the file and on every channel, ``unit`` on every
  channel. Readable with plain h5py (``h5py.File(p)["sun2_accel"][:]``).
- ``metadata.parquet``: one row per record, in the order of the signal rows.
- ``manifest.json``: name, format and gearml version, config, seed, fs, channels, ``tachometer_channel``
  (a channel name or None), shape, sizes (bytes) and SHA-256 checksums of the two data files; its
  presence with those keys is what makes a folder a gearml dataset (:func:`is_dataset_dir`).

Folders are written under a temporary name next to the target and renamed into place, so a reader
never sees a half-written dataset. The HDF5 file is built in memory and written with plain file writes,
so a full disk is an ``OSError`` of a write (:class:`~gearml.errors.DiskFullError`, the temporary folder
removed), never a failure inside the HDF5 library (which left a file open and crashed at exit).
Only a folder that is a gearml dataset (:func:`is_dataset_dir`) is ever replaced, only when asked,
and only once the new one is complete: on Linux the two folders are swapped in one atomic
``renameat2(RENAME_EXCHANGE)``; elsewhere the old one is renamed aside, the new one into place, and the
old one back if that fails.
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import json
import os
import shutil
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pandas as pd

from gearml.errors import DiskFullError, StoreError, quoted
from gearml.paths import child_path

from .budget import MemoryBudget, array_bytes, budget_of, format_bytes
from .folders import (
    HOST,
    NO_ROOM,
    deferred_interrupts,
    interrupt_checkpoint,
    remove_dead_writers,
    replace_dir,
    signals_image,
    write_bytes,
    writing_prefix,
)
from .metadata import check_metadata, condition_column

SIGNALS_FILE = "signals.h5"
METADATA_FILE = "metadata.parquet"
MANIFEST_FILE = "manifest.json"
FORMAT_VERSION = 1


def datasets_root(datasets_dir: str | os.PathLike | None = None) -> Path:
    """Folder holding the datasets: the argument, else ``$GEARML_DATASETS_DIR``, else ``./datasets``."""
    if datasets_dir is not None:
        return Path(datasets_dir)
    return Path(os.environ.get("GEARML_DATASETS_DIR", "datasets"))


def dataset_dir(name: str, datasets_dir: str | os.PathLike | None = None) -> Path:
    """Folder of the dataset ``name`` under :func:`datasets_root`; ``name`` is checked by
    :func:`gearml.paths.child_path` (one folder name: no separators, no ``.``/``..``, not absolute)."""
    return child_path(datasets_root(datasets_dir), name, "dataset name")


def is_dataset_dir(path: str | os.PathLike) -> bool:
    """True if ``path`` is a real folder (not a link) whose ``manifest.json`` says gearml wrote it."""
    path = Path(path)
    if path.is_symlink() or not path.is_dir() or not (path / MANIFEST_FILE).is_file():
        return False
    try:
        if (path / MANIFEST_FILE).stat().st_size > MAX_MANIFEST_BYTES:
            return False
        manifest = json.loads((path / MANIFEST_FILE).read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(manifest, dict) and all(
        key in manifest for key in ("format_version", "gearml_version", "checksums")
    )


def check_target(path: str | os.PathLike, overwrite: bool = False) -> None:
    """Refuse, before any work, to write a dataset to ``path`` where that would destroy something.

    A free path is fine. An existing gearml dataset raises ``FileExistsError`` unless ``overwrite``;
    anything else there (a folder gearml did not write, a file, a symbolic link) raises
    :class:`~gearml.errors.StoreError` and is left untouched, ``overwrite`` or not.
    """
    path = Path(path)
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise StoreError(
            f"{folder}: a file, not a folder; the datasets folder must be a folder (--datasets-dir)"
        )
    if path.is_symlink():
        raise StoreError(f"{path} is a symbolic link; refusing to write or replace a dataset through it")
    if not path.exists():
        return
    if not is_dataset_dir(path):
        raise StoreError(
            f"{path} exists and is not a gearml dataset (no gearml {MANIFEST_FILE}); refusing to replace "
            "it: move it away or choose another name"
        )
    if not overwrite:
        raise FileExistsError(f"{path} holds a dataset; pass overwrite=True (--overwrite) to replace it")


def resolve_dataset_path(
    name_or_path: str | os.PathLike, datasets_dir: str | os.PathLike | None = None
) -> Path:
    """Path of a dataset folder given its name (under :func:`datasets_root`) or its path."""
    candidate = Path(name_or_path)
    if (candidate / MANIFEST_FILE).is_file():
        return candidate
    under_root = datasets_root(datasets_dir) / str(name_or_path)
    if (under_root / MANIFEST_FILE).is_file():
        return under_root
    root = datasets_root(datasets_dir)
    known = sorted(p.name for p in root.glob("*") if (p / MANIFEST_FILE).is_file()) if root.is_dir() else []
    known = known[:10] + [f"and {len(known) - 10} more"] if len(known) > 10 else known
    aside = root.glob(f".{glob.escape(Path(name_or_path).name)}.old-*")
    kept = sorted(str(p) for p in aside if is_dataset_dir(p))
    where = f"neither {candidate} nor {under_root} holds a"
    if under_root == candidate:  # an absolute path: one place
        where = f"{candidate} holds no"
    raise FileNotFoundError(
        f"dataset {str(name_or_path)!r} not found: {where} {MANIFEST_FILE}; datasets in {root}: "
        f"{known or 'none'}"
        + (f"; an interrupted replacement kept the previous dataset at {kept[0]}" if kept else "")
    )


def sha256_file(path: Path, chunk_bytes: int = 1 << 20) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(chunk_bytes):
            digest.update(chunk)
    return digest.hexdigest()


@dataclass
class Dataset:
    """A labelled dataset on disk: records × samples per channel plus one metadata row per record.

    Signals are read lazily from ``signals.h5`` on each call (the file is not kept open).
    """

    name: str
    path: Path
    fs_hz: float
    channels: tuple[str, ...]
    metadata: pd.DataFrame
    manifest: dict[str, Any] = field(repr=False)

    @property
    def n_records(self) -> int:
        return int(self.manifest["n_records"])

    @property
    def n_samples(self) -> int:
        """Samples per record."""
        return int(self.manifest["n_samples"])

    @property
    def tachometer_channel(self) -> str | None:
        """The channel holding a tachometer (pulse) signal, or None (manifest key ``tachometer_channel``)."""
        return self.manifest.get("tachometer_channel")

    @property
    def units(self) -> dict[str, str]:
        """Physical unit of each channel (``m/s^2`` for simulations, recorder units otherwise)."""
        return dict(self.manifest.get("units", {}))

    def _check_channel(self, channel: str) -> None:
        if channel not in self.channels:
            raise KeyError(
                f"channel {channel!r} not in dataset {self.name!r}; channels: {list(self.channels)}"
            )

    def signals(self, channel: str) -> np.ndarray:
        """Signals of one channel, float64 array (n_records, n_samples)."""
        self._check_channel(channel)
        with _open_signals(self.path) as h5:
            return _read_channel(self.path, h5, channel)

    def records(self, channels: Sequence[str] | None = None) -> np.ndarray:
        """Records as (n_records, n_channels * n_samples), channel-major (all of channel 0, then 1, ...)."""
        names = tuple(
            self.channels if channels is None else ([channels] if isinstance(channels, str) else channels)
        )
        for name in names:
            self._check_channel(name)
        with _open_signals(self.path) as h5:
            return np.concatenate([_read_channel(self.path, h5, n) for n in names], axis=1)

    @property
    def labels(self) -> np.ndarray:
        return self.metadata["label"].to_numpy()

    @property
    def groups(self) -> np.ndarray:
        """Recording id of every record: the groups for grouped cross-validation."""
        return self.metadata["recording_id"].to_numpy()

    def verify(self) -> None:
        """Recompute the checksums of the data files; ``ValueError`` naming the file on mismatch."""
        for file_name, expected in self.manifest["checksums"].items():
            actual = sha256_file(self.path / file_name)
            if actual != expected:
                raise ValueError(
                    f"{self.path / file_name}: checksum {actual} differs from manifest {expected}"
                )

    def check(self) -> tuple[list[str], list[str]]:
        """The cheap checks ``gearml dataset info`` runs without ``--verify`` (:class:`StoreError` naming
        the first problem): every data file's size against the manifest's ``sizes``, the SHA-256 of
        ``metadata.parquet`` (small), and that ``signals.h5`` opens as HDF5 holding exactly the manifest's
        channels with its shape, float64 and its rate (the metadata's row count is checked by
        :func:`load`). Returns what was checked and what could not be checked this way: the bytes inside
        ``signals.h5`` (a flipped bit in a chunk: :meth:`verify`, or reading it, which the per-chunk
        Fletcher-32 checksums turn into an error), and the sizes of a dataset written before the manifest
        recorded them."""
        checked, unchecked = ["the files"], []
        sizes = self.manifest.get("sizes")
        for file_name in (SIGNALS_FILE, METADATA_FILE):
            path = self.path / file_name
            if not path.is_file():
                raise StoreError(f"{path}: missing (the dataset is incomplete)")
            if isinstance(sizes, dict) and file_name in sizes:
                if path.stat().st_size != sizes[file_name]:
                    raise StoreError(
                        f"{path}: {path.stat().st_size} bytes, the manifest says {sizes[file_name]} (the "
                        "file was truncated, extended or replaced): regenerate or re-import the dataset"
                    )
                checked.append(f"the size of {file_name}")
            else:
                unchecked.append(f"the size of {file_name} (written before gearml recorded sizes)")
        expected = self.manifest["checksums"].get(METADATA_FILE)
        if expected is not None:
            if sha256_file(self.path / METADATA_FILE) != expected:
                raise StoreError(
                    f"{self.path / METADATA_FILE}: checksum differs from the manifest's (changed since)"
                )
            checked.append(f"the checksum of {METADATA_FILE}")
        shape = (self.n_records, self.n_samples)
        where = self.path / SIGNALS_FILE
        with _open_signals(self.path) as h5:
            try:
                for channel in self.channels:
                    if channel not in h5 or not isinstance(h5[channel], h5py.Dataset):
                        raise StoreError(f"{where}: channel {channel!r} of the manifest is missing")
                    ds = h5[channel]
                    if ds.shape != shape or ds.dtype != np.float64:
                        raise StoreError(
                            f"{where}: channel {channel!r} is {ds.dtype} {ds.shape}, the manifest says "
                            f"float64 {shape}"
                        )
                    if not np.isclose(float(ds.attrs.get("fs_hz", np.nan)), self.fs_hz):
                        raise StoreError(
                            f"{where}: channel {channel!r} says fs_hz={ds.attrs.get('fs_hz')}, the manifest "
                            f"{self.fs_hz:g}"
                        )
                extra = sorted(set(h5) - set(self.channels))
            except _H5_ERRORS as exc:
                raise _damaged(where, exc) from None
        if extra:
            raise StoreError(f"{where}: holds channels {quoted(extra)} the manifest does not list")
        checked.append(f"the layout of {SIGNALS_FILE} (channels, shapes, rate)")
        unchecked.append(f"the samples inside {SIGNALS_FILE} (--verify recomputes its checksum)")
        return checked, unchecked

    def summary(self) -> pd.DataFrame:
        """Records per label and load (the table ``gearml dataset info`` prints)."""
        try:
            load_col = condition_column(self.metadata, "load")
        except ValueError:
            load_col = "load_nm"
        return (
            self.metadata.groupby(["damage_level", "label", load_col], dropna=False)
            .agg(records=("record_id", "size"), recordings=("recording_id", "nunique"))
            .reset_index()
        )

    def to_dataframe(self) -> pd.DataFrame:
        """The metadata table (one row per record)."""
        return self.metadata.copy()

    def plot(self, channel: str | None = None, per_label: int = 1):
        """First record(s) of every label for one channel, one axis per label (matplotlib Figure)."""
        import matplotlib.pyplot as plt

        channel = channel or self.channels[0]
        data = self.signals(channel)
        order = self.metadata.drop_duplicates("label").sort_values("damage_level")
        fig, axes = plt.subplots(
            len(order), 1, figsize=(8, 1.6 * len(order)), sharex=True, squeeze=False, layout="constrained"
        )  # constrained: the horizontal row labels stay inside the figure
        t = np.arange(self.n_samples) / self.fs_hz
        for ax, (_, row) in zip(axes[:, 0], order.iterrows(), strict=True):
            rows = self.metadata.index[self.metadata["label"] == row["label"]][:per_label]
            for r in rows:
                ax.plot(t, data[r], lw=0.5)
            ax.set_ylabel(str(row["label"]), rotation=0, ha="right")
        axes[-1, 0].set_xlabel("time (s)")
        fig.suptitle(f"{self.name}: {channel} ({self.units.get(channel, '')})")
        return fig


def load(name_or_path: str | os.PathLike, datasets_dir: str | os.PathLike | None = None) -> Dataset:
    """Load a dataset by name (folder under ``datasets/``) or by path. A manifest that is not a gearml
    manifest (bad JSON, keys missing or of the wrong type) or metadata that cannot be read or do not
    match it raise :class:`~gearml.errors.StoreError` naming the file."""
    path = resolve_dataset_path(name_or_path, datasets_dir)
    manifest_path = path / MANIFEST_FILE
    if manifest_path.stat().st_size > MAX_MANIFEST_BYTES:
        raise StoreError(
            f"{manifest_path}: larger than {format_bytes(MAX_MANIFEST_BYTES)}; not a gearml manifest"
        )
    try:
        manifest = json.loads(manifest_path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise StoreError(
            f"{manifest_path}: not valid JSON ({type(exc).__name__}: {str(exc)[:100]})"
        ) from None
    _check_manifest(manifest, manifest_path)
    try:
        metadata = pd.read_parquet(path / METADATA_FILE)
    except FileNotFoundError:
        raise StoreError(f"{path / METADATA_FILE}: missing (the dataset is incomplete)") from None
    except Exception as exc:  # pyarrow: ArrowInvalid (a ValueError), ArrowIOError, OSError
        reason = (str(exc).strip().splitlines() or [""])[0][:120]
        raise StoreError(f"{path / METADATA_FILE}: unreadable ({type(exc).__name__}: {reason})") from None
    if len(metadata) != manifest["n_records"]:
        raise StoreError(
            f"{path / METADATA_FILE}: {len(metadata)} rows, manifest says {manifest['n_records']} records"
        )
    return Dataset(
        name=str(manifest["name"]),
        path=path,
        fs_hz=float(manifest["fs_hz"]),
        channels=tuple(manifest["channels"]),
        metadata=metadata,
        manifest=manifest,
    )


MAX_MANIFEST_BYTES = 64 * 2**20
"""Largest ``manifest.json`` read (a generated one is a few KiB; an import's lists its files)."""


def _check_manifest(manifest: Any, where: Path) -> None:
    """:class:`StoreError` unless ``manifest`` has the keys :func:`load` uses, with usable types."""
    if not isinstance(manifest, dict):
        raise StoreError(f"{where}: holds a {type(manifest).__name__}, not a gearml manifest (an object)")
    for key in ("name", "fs_hz", "channels", "n_records", "n_samples", "checksums"):
        if key not in manifest:
            raise StoreError(f"{where}: key {key!r} missing")

    def count(key: str) -> bool:
        value = manifest[key]
        return isinstance(value, int) and not isinstance(value, bool) and value >= 0

    fs = manifest["fs_hz"]
    channels = manifest["channels"]
    problem = None
    if not isinstance(manifest["name"], str):
        problem = "name is not text"
    elif isinstance(fs, bool) or not isinstance(fs, int | float) or not (0 < fs < float("inf")):
        problem = f"fs_hz {fs!r} is not a positive finite rate"
    elif not isinstance(channels, list) or not channels or not all(isinstance(c, str) for c in channels):
        problem = "channels is not a non-empty list of names"
    elif len(set(channels)) != len(channels):
        problem = "channels repeat"
    elif not count("n_records") or not count("n_samples"):
        problem = "n_records and n_samples must be whole numbers >= 0"
    elif not isinstance(manifest["checksums"], dict) or not all(
        isinstance(v, str) for v in manifest["checksums"].values()
    ):
        problem = "checksums is not a table of file -> SHA-256"
    elif set(manifest["checksums"]) - {SIGNALS_FILE, METADATA_FILE}:
        problem = f"checksums names files other than {SIGNALS_FILE} and {METADATA_FILE}"
    elif not isinstance(manifest.get("sizes", {}), dict):
        problem = "sizes is not a table of file -> bytes"
    if problem:
        raise StoreError(f"{where}: {problem}; not a usable gearml manifest")
    tach = manifest.get("tachometer_channel")
    if tach is not None and tach not in channels:
        raise StoreError(f"{where}: tachometer_channel {tach!r} is not one of its channels")


#: What h5py raises for a damaged file: OSError (a read), RuntimeError (a metadata checksum), KeyError,
#: ValueError (a bad object header).
_H5_ERRORS = (OSError, RuntimeError, KeyError, ValueError)


def _damaged(file: Path, exc: BaseException) -> StoreError:
    reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:120]
    return StoreError(f"{file}: damaged ({reason}); regenerate or re-import the dataset")


@contextlib.contextmanager
def _open_signals(path: Path):
    """``signals.h5`` of the dataset at ``path`` open for reading; :class:`StoreError` when it is missing
    or not a readable HDF5 file (truncated, overwritten)."""
    file = path / SIGNALS_FILE
    try:
        h5 = h5py.File(file, "r")
    except FileNotFoundError:
        raise StoreError(f"{file}: missing (the dataset is incomplete)") from None
    except _H5_ERRORS as exc:
        raise StoreError(
            f"{file}: not a readable HDF5 file ({str(exc).splitlines()[0][:120]}): truncated or damaged; "
            "regenerate or re-import the dataset"
        ) from None
    with h5:
        yield h5


def _read_channel(path: Path, h5, channel: str) -> np.ndarray:
    """One channel of an open ``signals.h5`` as float64; :class:`StoreError` when it is missing or a chunk
    cannot be read (a checksum or decompression failure: damaged bytes)."""
    try:
        if channel not in h5:
            raise StoreError(f"{path / SIGNALS_FILE}: channel {channel!r} of the manifest is missing")
        return np.asarray(h5[channel][...], dtype=np.float64)
    except _H5_ERRORS as exc:
        raise StoreError(
            f"{path / SIGNALS_FILE}: channel {channel!r} cannot be read ({str(exc).splitlines()[0][:100]}): "
            "damaged bytes; regenerate or re-import the dataset"
        ) from None


def _blocks(signals: Mapping[str, Any], n_rows: int) -> tuple[dict[str, list[np.ndarray]], int, int]:
    """``signals`` as channel -> list of 2-D blocks (an array is one block; a list of arrays, e.g. one
    per recording, is written block after block without concatenating them), checked: every channel
    2-D with the same records and samples, finite. Returns the blocks, records and samples."""
    if not signals:
        raise ValueError("signals: at least one channel needed")
    blocks: dict[str, list[np.ndarray]] = {}
    shapes = {}
    for name, value in signals.items():
        parts = [value] if isinstance(value, np.ndarray) or not isinstance(value, list | tuple) else value
        parts = [np.asarray(part) for part in parts]
        if not parts or any(part.ndim != 2 for part in parts) or len({part.shape[1] for part in parts}) != 1:
            raise ValueError(
                f"signals[{name!r}]: shapes {[part.shape for part in parts][:4]}; all channels must be 2-D "
                "and equal"
            )
        blocks[name] = parts
        shapes[name] = (sum(part.shape[0] for part in parts), parts[0].shape[1])
    first = next(iter(shapes.values()))
    for name, shape in shapes.items():
        if shape != first:
            raise ValueError(
                f"signals[{name!r}]: shape {shape}; all channels must be 2-D and equal, got {shapes}"
            )
        row = 0
        for part in blocks[name]:
            finite = np.isfinite(part)
            if not finite.all():
                bad = np.argwhere(~finite)[0]
                raise ValueError(
                    f"signals[{name!r}]: non-finite sample at record {row + bad[0]}, sample {bad[1]}"
                )
            row += part.shape[0]
    if first[0] != n_rows:
        raise ValueError(f"metadata has {n_rows} rows but signals have {first[0]} records")
    return blocks, int(first[0]), int(first[1])


def write_dataset(
    path: str | os.PathLike,
    signals: Mapping[str, np.ndarray | Sequence[np.ndarray]],
    metadata: pd.DataFrame,
    fs_hz: float,
    *,
    units: Mapping[str, str] | None = None,
    config: Mapping[str, Any] | None = None,
    seed: int | None = None,
    extra: Mapping[str, Any] | None = None,
    tachometer_channel: str | None = None,
    overwrite: bool = False,
    budget: MemoryBudget | None = None,
) -> Dataset:
    """Write a dataset folder atomically and return it loaded back.

    ``signals``: channel name -> (n_records, n_samples) array, or a list of such blocks (records in
    order; written one after the other, never concatenated); ``metadata``: one row per record with at
    least the standard columns of :mod:`gearml.datasets.metadata` (``record_id`` is (re)set to 0..n-1);
    ``tachometer_channel``: the channel of ``signals`` that is a tachometer, if any (manifest key).
    ``budget``: the run's memory budget (:mod:`gearml.datasets.budget`), charged with the HDF5 image
    built in memory (at most the samples' size) before it is built.
    An existing folder is replaced only if it is a gearml dataset (:func:`check_target`), only with
    ``overwrite=True`` and only once the new one is complete. A full disk (or quota) while writing
    raises :class:`~gearml.errors.DiskFullError` (an ``OSError``) with the temporary folder removed.
    """
    from gearml import __version__

    path = Path(path)
    if not np.isfinite(fs_hz) or fs_hz <= 0:
        raise ValueError(f"fs_hz must be a positive finite sampling rate in Hz, got {fs_hz}")
    blocks, n_records, n_samples = _blocks(signals, len(metadata))
    check_metadata(metadata)
    if tachometer_channel is not None and tachometer_channel not in signals:
        raise ValueError(
            f"tachometer_channel {tachometer_channel!r} is not one of the channels {list(signals)}"
        )
    check_target(path, overwrite)
    metadata = metadata.reset_index(drop=True).copy()
    metadata["record_id"] = np.arange(n_records, dtype=np.int64)
    metadata = metadata[["record_id"] + [c for c in metadata.columns if c != "record_id"]]
    metadata["damage_level"] = metadata["damage_level"].astype(np.int64)
    units = dict(units or {})
    budget = budget_of(budget)
    manifest_head = {
        "format_version": FORMAT_VERSION,
        "name": path.name,
        "gearml_version": __version__,
        "fs_hz": float(fs_hz),
        "channels": list(blocks),
        "tachometer_channel": tachometer_channel,
        "units": units,
        "n_records": n_records,
        "n_samples": n_samples,
        "seed": seed,
        "config": dict(config) if config is not None else None,
        **dict(extra or {}),
    }

    with deferred_interrupts():
        _write_folder(path, blocks, n_records, n_samples, fs_hz, units, metadata, manifest_head, budget)
    return load(path)


def _write_folder(path, blocks, n_records, n_samples, fs_hz, units, metadata, manifest_head, budget) -> None:
    """The folder of :func:`write_dataset`: written under a temporary name, then renamed into place."""
    image_bytes = budget.charge(
        array_bytes(n_records, n_samples * len(blocks)) + (1 << 20), f"the dataset's {SIGNALS_FILE}"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_dead_writers(path)
    tmp = path.parent / f"{writing_prefix(path)}{HOST}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        image = signals_image(blocks, n_records, n_samples, fs_hz, units, FORMAT_VERSION)
        write_bytes(tmp / SIGNALS_FILE, image)
        signals_sha = hashlib.sha256(image).hexdigest()
        del image
        interrupt_checkpoint()
        metadata.to_parquet(tmp / METADATA_FILE, index=False)
        manifest = {
            **manifest_head,
            "sizes": {f: (tmp / f).stat().st_size for f in (SIGNALS_FILE, METADATA_FILE)},
            "checksums": {SIGNALS_FILE: signals_sha, METADATA_FILE: sha256_file(tmp / METADATA_FILE)},
        }
        write_bytes(tmp / MANIFEST_FILE, json.dumps(manifest, indent=2, default=_json_default).encode())
        interrupt_checkpoint()  # the last moment to stop: after it the dataset is renamed into place
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if isinstance(exc, OSError) and exc.errno in NO_ROOM:
            size = format_bytes(array_bytes(n_records, n_samples * len(blocks)))
            raise DiskFullError(
                f"{path}: {exc.strerror or 'no space left'} while writing the dataset in {path.parent}; its "
                "temporary folder was removed and nothing was replaced: free space (the signals take about "
                f"{size} before compression) and run again"
            ) from None
        raise
    finally:
        budget.release(image_bytes)
    try:
        replace_dir(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"manifest: cannot store {type(value).__name__} {value!r} as JSON")
