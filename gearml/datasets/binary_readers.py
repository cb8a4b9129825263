"""The binary recording formats of :func:`gearml.datasets.readers.read_recording`: NumPy ``.npy``/``.npz``,
MATLAB ``.mat`` (v4/v5 through scipy, v7.3 through h5py) and WAV.

Each reader sizes what it will hold from the file's own header before reading a sample (the array
shapes and types a ``.npy`` header, the ``.npy`` members of an ``.npz``, ``scipy.io.whosmat`` or the
HDF5 datasets of a ``.mat`` declare; a WAV's data size and sample width) and charges the run's memory
budget (:mod:`gearml.datasets.budget`) with the stored samples plus the float64 they become: a small
compressed file declaring gigabytes is refused unread, naming the budget's option.

Samples come back in their stored type (integers stay counts; WAV 8-bit is centred on 0, 24-bit
right-aligned), with the file's own sampling rate and sample scale where it holds them:
:func:`gearml.datasets.readers.read_recording` turns them into physical values. Complex samples are
refused (a recording is real-valued; dropping the imaginary part would be a silent change).
"""

from __future__ import annotations

import contextlib
import math
import struct
import warnings
import zipfile
import zlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from gearml.errors import InputError

from .budget import FLOAT64_BYTES, MemoryBudget

#: Names under which ``.npz`` / ``.mat`` files may store the sampling rate (Hz).
FS_KEYS = ("fs_hz", "fs", "Fs", "FS", "sampling_rate", "sample_rate", "sr")
#: Name under which ``.npz`` / ``.mat`` files may store the physical value of one count of their integer
#: samples (the ``sample_scale`` of :func:`gearml.datasets.readers.read_recording`).
SCALE_KEY = "sample_scale"
MAX_ECHO_CHARS = 20


class RawSignals(NamedTuple):
    """What a binary reader found: channel -> samples in their stored type, the file's sampling rate
    (Hz) and sample scale (or None), whether the file names its channels, and the budget charged."""

    signals: dict[str, np.ndarray]
    fs_hz: float | None
    sample_scale: float | None
    named: bool
    charged_bytes: int


def echo(token: str) -> str:
    """``repr(token)`` cut to :data:`MAX_ECHO_CHARS` characters (a file's content is named, not dumped)."""
    if len(token) <= MAX_ECHO_CHARS:
        return repr(token)
    return repr(token[: MAX_ECHO_CHARS - 3] + "...")


def held_bytes(shape: Sequence[int], itemsize: int) -> int:
    """Memory of an array of ``shape`` read and converted: its stored bytes plus the float64 copy."""
    n = math.prod(int(n) for n in shape)
    return n * (int(itemsize) + FLOAT64_BYTES)


@contextlib.contextmanager
def _charged(budget: MemoryBudget, path: Path, n_bytes: int, what: str) -> Iterator[int]:
    """Charge ``n_bytes`` for reading ``path`` (:class:`MemoryBudgetError` beyond the budget), released
    again if the read fails; on success the charge stays until :func:`read_recording` releases it."""
    charged = budget.charge(n_bytes, f"{path}: {what} (read and converted to float64)")
    try:
        yield charged
    except BaseException:
        budget.release(charged)
        raise


def _check_dtype(path: Path, name: str, dtype: np.dtype) -> None:
    if dtype.kind == "c":
        raise InputError(
            f"{path}: {name} holds complex samples ({dtype}); a recording is real-valued: save the real part "
            "(or what the values mean) as real numbers"
        )


def _columns_of(path: Path, array: np.ndarray, prefix: str = "ch") -> dict[str, np.ndarray]:
    """1-D array -> one channel; 2-D -> columns are channels (the longer axis is taken as time)."""
    array = np.asarray(array)
    _check_dtype(path, "the array", array.dtype)
    if not np.issubdtype(array.dtype, np.number):
        raise InputError(f"{path}: array of dtype {array.dtype} is not numeric")
    if array.ndim == 1:
        return {f"{prefix}0": array}
    if array.ndim != 2:
        raise InputError(f"{path}: expected a 1-D or 2-D array (samples × channels), got shape {array.shape}")
    if array.shape[0] < array.shape[1]:
        array = array.T
    return {f"{prefix}{i}": array[:, i] for i in range(array.shape[1])}


def _npy_header(handle) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype from a ``.npy`` header (``ValueError`` for a bad or unsupported one)."""
    version = np.lib.format.read_magic(handle)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(handle)
    elif version == (2, 0):
        shape, _, dtype = np.lib.format.read_array_header_2_0(handle)
    else:
        raise ValueError(f".npy format version {version[0]}.{version[1]} is not supported (1.0, 2.0)")
    return shape, dtype


def read_npy(path: Path, budget: MemoryBudget) -> RawSignals:
    try:
        with open(path, "rb") as handle:
            shape, dtype = _npy_header(handle)
        _check_dtype(path, "the array", dtype)
        with _charged(
            budget, path, held_bytes(shape, dtype.itemsize), f"shape {shape} of {dtype}"
        ) as charged:
            array = np.load(path, allow_pickle=False)
    except InputError:
        raise
    except (ValueError, OSError, EOFError) as exc:
        raise InputError(f"{path}: unreadable or truncated .npy file ({exc})") from exc
    return RawSignals(_columns_of(path, array), None, None, False, charged)


def _scalar(path: Path, mapping, keys: Sequence[str], what: str) -> float | None:
    for key in keys:
        if key in mapping:
            value = np.asarray(mapping[key])
            if value.size != 1 or value.dtype.kind not in "iuf":
                raise InputError(f"{path}: {what} variable {key!r} is not a real scalar")
            number = float(value.ravel()[0])
            if not (math.isfinite(number) and number > 0):
                raise InputError(f"{path}: {what} variable {key!r} = {number!r} is not a positive number")
            return number
    return None


def _named_arrays(path: Path, mapping, names: list[str]) -> dict[str, np.ndarray]:
    signals: dict[str, np.ndarray] = {}
    for name in names:
        array = np.asarray(mapping[name])
        _check_dtype(path, f"variable {echo(name)}", array.dtype)
        if not np.issubdtype(array.dtype, np.number) or array.size <= 1:
            continue
        array = np.squeeze(array)
        if array.ndim == 1:
            signals[name] = array
        else:
            signals.update(_columns_of(path, array, prefix=f"{name}_"))
    if not signals:
        raise InputError(
            f"{path}: no numeric signal arrays found (variables: {[echo(n) for n in names][:10]})"
        )
    lengths = {n: len(v) for n, v in signals.items()}
    if len(set(lengths.values())) > 1:
        raise InputError(f"{path}: signal arrays differ in length {lengths}; choose channels of equal length")
    return signals


def _npz_held_bytes(path: Path) -> int:
    """What an ``.npz``'s members declare (their ``.npy`` headers; a member that is not ``.npy`` counts
    its uncompressed size), read and converted; complex members are refused here, unread."""
    total = 0
    with zipfile.ZipFile(path) as archive:
        for member in archive.infolist():
            with archive.open(member) as handle:
                if handle.read(6) == np.lib.format.MAGIC_PREFIX:
                    handle.seek(0)
                    shape, dtype = _npy_header(handle)
                    _check_dtype(path, f"array {echo(member.filename.removesuffix('.npy'))}", dtype)
                    total += held_bytes(shape, dtype.itemsize)
                else:
                    total += member.file_size
    return total


def read_npz(path: Path, budget: MemoryBudget) -> RawSignals:
    try:
        with (
            _charged(budget, path, _npz_held_bytes(path), "its arrays") as charged,
            np.load(path, allow_pickle=False) as npz,
        ):
            mapping = {k: npz[k] for k in npz.files}
    except InputError:
        raise
    except (ValueError, OSError, EOFError, zlib.error) as exc:
        raise InputError(f"{path}: unreadable or truncated .npz file ({exc})") from exc
    except Exception as exc:  # zipfile.BadZipFile and friends
        raise InputError(f"{path}: unreadable or truncated .npz file ({type(exc).__name__}: {exc})") from exc
    return _mapping_signals(path, mapping, charged)


def _mapping_signals(path: Path, mapping, charged: int) -> RawSignals:
    fs = _scalar(path, mapping, FS_KEYS, "sampling-rate")
    scale = _scalar(path, mapping, (SCALE_KEY,), "sample-scale")
    names = [k for k in mapping if not k.startswith("__") and k not in FS_KEYS and k != SCALE_KEY]
    return RawSignals(_named_arrays(path, mapping, names), fs, scale, True, charged)


#: MATLAB classes of numeric (signal) variables in a v4/v5 ``.mat`` file and their bytes per element.
_MAT_NUMERIC = {
    "double": 8, "single": 4, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2, "int32": 4, "uint32": 4,
    "int64": 8, "uint64": 8,
}  # fmt: skip


def read_mat(path: Path, budget: MemoryBudget) -> RawSignals:
    import scipy.io

    check_mat5_elements(path)
    try:
        # the sizes first (whosmat reads headers only): compressed variables could inflate without end
        variables = scipy.io.whosmat(path)
        numeric = [(name, shape, cls) for name, shape, cls in variables if cls in _MAT_NUMERIC]
        for name, _, cls in variables:  # a rate or scale as text would be skipped as "no rate"
            if (name in FS_KEYS or name == SCALE_KEY) and cls not in _MAT_NUMERIC:
                raise InputError(f"{path}: variable {name!r} is a MATLAB {cls}, not a real scalar")
        held = sum(held_bytes(shape, _MAT_NUMERIC[cls]) for _, shape, cls in numeric)
        with _charged(budget, path, held, "its variables") as charged:
            mapping = scipy.io.loadmat(path, variable_names=[name for name, _, _ in numeric])
    except NotImplementedError:  # MATLAB v7.3 files are HDF5
        mapping, charged = _read_mat_hdf5(path, budget)
    except InputError:
        raise
    except Exception as exc:  # scipy raises ValueError/TypeError/OSError on corrupt files
        raise InputError(f"{path}: unreadable or truncated .mat file ({type(exc).__name__}: {exc})") from exc
    return _mapping_signals(path, mapping, charged)


def check_mat5_elements(path: Path) -> None:
    """:class:`InputError` when a top-level element of a MATLAB v5 file declares more bytes than the file
    holds after it: scipy would skip to that end and silently drop the variables behind it (or allocate
    the stated size, up to 4 GiB). Not a v5 file (v4, v7.3 HDF5, not MATLAB): left to the readers."""
    size = path.stat().st_size
    with open(path, "rb") as handle:
        header = handle.read(128)
        if len(header) < 128 or header[126:128] not in (b"IM", b"MI"):
            return
        order = "<" if header[126:128] == b"IM" else ">"
        if struct.unpack(order + "H", header[124:126])[0] != 0x0100:
            return
        position = 128
        while size - position >= 8:
            handle.seek(position)
            mdtype, n_bytes = struct.unpack(order + "II", handle.read(8))
            if mdtype >> 16:  # a small element: its data sit in the tag
                position += 8
                continue
            if position + 8 + n_bytes > size:
                raise InputError(
                    f"{path}: truncated or corrupt .mat file (the element at byte {position} declares "
                    f"{n_bytes} bytes, and {size - position - 8} follow it)"
                )
            position += 8 + n_bytes


def _read_mat_hdf5(path: Path, budget: MemoryBudget) -> tuple[dict[str, np.ndarray], int]:
    """The numeric top-level variables of a MATLAB v7.3 (HDF5) file, read only from the file itself: a
    soft or external link, a virtual dataset or external storage (other files' bytes) is refused, a
    complex variable (a compound of real and imag) too, and the sizes are charged to the budget before
    anything is read."""
    import h5py

    try:
        with h5py.File(path, "r") as h5:
            datasets = {}
            for name in h5:
                link = h5.get(name, getlink=True)
                if not isinstance(link, h5py.HardLink):
                    kind = "an external link" if isinstance(link, h5py.ExternalLink) else "a soft link"
                    raise InputError(
                        f"{path}: variable {echo(name)} is {kind}, not data stored in the file; refused "
                        "(a MATLAB file holds its own data)"
                    )
                item = h5[name]
                if not isinstance(item, h5py.Dataset):
                    continue  # groups (structs, #refs#): not signals
                fields = item.dtype.names or ()
                if set(fields) == {"real", "imag"}:
                    _check_dtype(path, f"variable {echo(name)}", np.dtype(np.complex128))
                if item.dtype.kind not in "iuf":
                    continue  # references, strings, other compounds: not signals
                if item.is_virtual or item.external:
                    kind = "a virtual dataset" if item.is_virtual else "stored in external files"
                    raise InputError(
                        f"{path}: variable {echo(name)} is {kind}, not data stored in the file; refused "
                        "(a MATLAB file holds its own data)"
                    )
                datasets[name] = item
            held = sum(held_bytes(d.shape, d.dtype.itemsize) for d in datasets.values())
            with _charged(budget, path, held, "its variables") as charged:
                return {name: np.asarray(d[...]).T for name, d in datasets.items()}, charged
    except InputError:
        raise
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"{path}: unreadable MATLAB v7.3 file ({exc})") from exc


def _wav_bits(path: Path) -> int | None:
    """Bits per sample from a WAV's ``fmt`` chunk, checked against its channels and block size and the
    data chunk against the file's length (scipy reads a header with 0 bits, or a data chunk declaring
    4 GiB in a 6 KB file, without a word); None when the header cannot be walked (scipy then names
    the problem)."""
    size = path.stat().st_size
    bits = None
    with open(path, "rb") as handle:
        head = handle.read(12)
        if len(head) < 12 or head[:4] not in (b"RIFF", b"RIFX") or head[8:12] != b"WAVE":
            return None
        order = "<" if head[:4] == b"RIFF" else ">"
        for _ in range(64):  # a WAV has a handful of chunks before its data
            start = handle.tell()
            tag = handle.read(8)
            if len(tag) < 8:
                return bits
            chunk = struct.unpack(order + "I", tag[4:])[0]
            if tag[:4] == b"fmt ":
                fmt = handle.read(min(chunk, 16))
                if len(fmt) < 16:
                    return None
                _, channels, _, _, block, bits = struct.unpack(order + "HHIIHH", fmt)
                if channels < 1 or bits not in (8, 16, 24, 32, 64) or block != channels * bits // 8:
                    raise InputError(
                        f"{path}: unreadable or corrupt WAV file (its header says {channels} channel(s) of "
                        f"{bits} bits in blocks of {block} bytes)"
                    )
            elif tag[:4] == b"data":
                if start + 8 + chunk > size:
                    raise InputError(
                        f"{path}: unreadable or truncated WAV file (the data chunk declares {chunk} bytes, "
                        f"and {size - start - 8} follow it)"
                    )
                return bits
            handle.seek(start + 8 + chunk + (chunk & 1))
    return bits


def read_wav(path: Path, budget: MemoryBudget) -> RawSignals:
    """WAV: the samples as stored (integer PCM as counts: 8-bit unsigned centred on 0, 24-bit right-aligned
    as in the file; float WAV as floats)."""
    import scipy.io.wavfile

    bits = _wav_bits(path)
    stored = path.stat().st_size  # PCM is uncompressed: the data are at most the file
    per_sample = max((bits or 8) // 8, 1)
    with _charged(budget, path, stored + stored // per_sample * FLOAT64_BYTES, "its samples") as charged:
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", scipy.io.wavfile.WavFileWarning)
                rate, data = scipy.io.wavfile.read(path)
        except Exception as exc:  # scipy: ValueError, OSError, EOFError, ZeroDivisionError on bad headers
            raise InputError(
                f"{path}: unreadable or truncated WAV file ({type(exc).__name__}: {exc})"
            ) from exc
        early_end = [str(w.message) for w in caught if "prematurely" in str(w.message)]
        if early_end:  # scipy returns the samples up to the end of a cut file, with only a warning
            raise InputError(f"{path}: unreadable or truncated WAV file ({early_end[0]})")
    if data.dtype == np.uint8:  # 8-bit PCM is offset binary: 128 is zero
        data = data.astype(np.int16) - 128
    elif bits == 24 and data.dtype == np.int32:  # scipy left-aligns 24-bit samples in int32
        data = data >> 8
    signals = _columns_of(path, data) if data.ndim == 2 else {"ch0": data}
    return RawSignals(signals, float(rate), None, False, charged)
