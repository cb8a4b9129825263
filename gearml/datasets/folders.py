"""Writing dataset folders so that nothing half-written is ever left or taken for a dataset: temporary
folders named for their host and process (removed once their writer is gone), the atomic replacement of
a dataset (:func:`replace_dir`), the HDF5 file built in memory and written with plain writes, whose lack
of room is one error (:func:`signals_image`, :data:`NO_ROOM`), and Ctrl-C deferred to checkpoints
(:func:`deferred_interrupts`). Used by :func:`gearml.datasets.store.write_dataset`
and the importer.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import glob
import os
import re
import shutil
import signal
import socket
import sys
import threading
import uuid
from collections.abc import Iterator, Mapping
from pathlib import Path

import h5py
import numpy as np

from gearml.errors import StoreError

_INTERRUPTED = threading.Event()
_DEFERRING = threading.local()


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[None]:
    """Within this block (in the main thread) Ctrl-C raises ``KeyboardInterrupt`` at the next
    :func:`interrupt_checkpoint` (between files, blocks, steps of the writer) instead of wherever Python
    happens to be: raised inside a weakref callback of h5py's object registry it was lost ("Exception
    ignored in ...") and the import finished as if nothing had been pressed. A second Ctrl-C raises at
    once. Nested blocks share the outer one's handler. Elsewhere than the main thread: no change."""
    if threading.current_thread() is not threading.main_thread() or getattr(_DEFERRING, "on", False):
        yield
        return

    def handler(signum, frame):
        if _INTERRUPTED.is_set():
            raise KeyboardInterrupt
        _INTERRUPTED.set()

    previous = signal.signal(signal.SIGINT, handler)
    _DEFERRING.on = True
    _INTERRUPTED.clear()
    try:
        yield  # a Ctrl-C after the block's last checkpoint lets the finished work stand
    finally:
        _DEFERRING.on = False
        signal.signal(signal.SIGINT, previous)
        _INTERRUPTED.clear()


def interrupt_checkpoint() -> None:
    """``KeyboardInterrupt`` if Ctrl-C was pressed inside :func:`deferred_interrupts`."""
    if _INTERRUPTED.is_set():
        _INTERRUPTED.clear()
        raise KeyboardInterrupt


#: errno values of a write that failed for lack of room: no space, quota, file too large.
NO_ROOM = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def write_bytes(path: Path, data: bytes) -> None:
    """``data`` into a new file ``path`` (never through an existing name)."""
    with open(path, "xb") as handle:
        handle.write(data)


HOST = re.sub(r"[^A-Za-z0-9.]", "_", socket.gethostname()) or "host"


def writing_prefix(path: Path) -> str:
    return f".{path.name}.writing-"


def remove_dead_writers(path: Path) -> None:
    """Remove the temporary folders ``.<name>.writing-<host>-<pid>-<hex>`` of ``path`` that a writer on
    this host left behind when it was killed outright (its process is gone); a live writer's, another
    host's and any other folder are kept."""
    prefix = writing_prefix(path)
    for folder in path.parent.glob(f"{glob.escape(prefix)}*"):
        owner = folder.name[len(prefix) :].rpartition("-")[0]  # <host>-<pid>
        host, _, pid = owner.rpartition("-")
        if host != HOST or not pid.isdigit() or not folder.is_dir() or folder.is_symlink():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(folder, ignore_errors=True)
        except (PermissionError, OverflowError):
            continue


_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths atomically (Linux ``renameat2(RENAME_EXCHANGE)``); False where the
    system or file system cannot, ``OSError`` if it can but the swap failed (then nothing moved)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    renameat2.restype = ctypes.c_int
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def replace_dir(new: Path, target: Path) -> None:
    """Move the finished folder ``new`` to ``target``, replacing a dataset there without ever losing it.

    ``target`` must be free or a gearml dataset (checked again here, just before). With an atomic swap
    the old dataset ends up at ``new`` and is removed; otherwise it is renamed aside first and renamed
    back if moving ``new`` in fails (if even that fails, :class:`StoreError` says where it is kept).
    """
    from .store import check_target

    if not os.path.lexists(target):
        os.rename(new, target)
        return
    check_target(target, overwrite=True)
    if _exchange(new, target):
        shutil.rmtree(new, ignore_errors=True)  # the previous dataset, now at the temporary name
        return
    old = target.parent / f".{target.name}.old-{uuid.uuid4().hex[:8]}"
    os.rename(target, old)
    try:
        os.rename(new, target)
    except BaseException as exc:
        try:
            os.rename(old, target)
        except OSError as again:
            raise StoreError(
                f"replacing {target} failed ({exc}) and moving the previous dataset back failed ({again}); "
                f"it is kept at {old}: rename it to {target}"
            ) from exc
        raise
    shutil.rmtree(old, ignore_errors=True)


def signals_image(
    blocks: Mapping[str, list[np.ndarray]],
    n_records: int,
    n_samples: int,
    fs_hz: float,
    units: Mapping[str, str],
    format_version: int,
) -> bytes:
    """The bytes of ``signals.h5``, built in memory (HDF5 core driver without a backing file): writing
    them is then a plain file write, whose failure (a full disk) the HDF5 library never sees."""
    h5 = h5py.File(
        f"gearml-signals-{uuid.uuid4().hex}.h5", "w", driver="core", backing_store=False, track_order=True
    )
    try:
        h5.attrs["fs_hz"] = float(fs_hz)
        h5.attrs["format_version"] = format_version
        for name, parts in blocks.items():
            ds = h5.create_dataset(
                name,
                shape=(n_records, n_samples),
                dtype=np.float64,
                chunks=(1, n_samples),
                compression="gzip",
                compression_opts=4,
                shuffle=True,
                fletcher32=True,
                track_times=False,
            )
            row = 0
            for part in parts:
                interrupt_checkpoint()
                ds[row : row + part.shape[0]] = np.asarray(part, dtype=np.float64)
                row += part.shape[0]
            ds.attrs["fs_hz"] = float(fs_hz)
            ds.attrs["unit"] = units.get(name, "")
        h5.flush()
        return bytes(h5.id.get_file_image())
    finally:
        h5.close()
