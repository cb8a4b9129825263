"""Readers for recorded vibration signals: text tables (CSV/TXT, plain, gzip or in a zip archive), NumPy
``.npy``/``.npz``, MATLAB ``.mat``, WAV.

Every reader returns a :class:`Recording` (channel name -> 1-D float64 array, sampling rate in Hz, and
which channel, if any, is a tachometer). The sampling rate comes from the file where the format carries
it (WAV header, a ``fs``/``fs_hz`` variable in ``.npz``/``.mat``, a time column in a text table) or from
the ``fs_hz`` argument; if both exist and differ the reader raises. Files without channel names
(headerless text, ``.npy``, WAV) get ``ch0, ch1, ...`` or the caller's ``channel_names``.

A ``.zip`` archive holds one text table (``.txt``/``.csv``/``.dat``/``.tsv``/``.asc`` member), e.g. the
PHM 2009 gearbox files: 3 whitespace-separated columns in scientific notation, no header. The member is
decompressed in memory (nothing is extracted to disk); an archive with a member whose name leaves the
archive (absolute, ``..``, a drive) or is a symbolic link is refused.

Size limits, checked before the data are held in memory: a text table is read up to
:data:`MAX_TEXT_BYTES` of text (after decompression), reading stops there and the file is refused; a binary
recording (``.npy``, ``.npz``, ``.mat``) may declare at most :data:`MAX_SAMPLE_BYTES` of samples, checked
from its header. A MATLAB v7.3 (HDF5) file is read only from its own bytes: a variable that is a soft or
external link, a virtual dataset or one with external storage is refused.

Bad input raises :class:`~gearml.errors.InputError` (a ``ValueError``) naming the file (and the line
for text): unreadable or truncated files, ragged rows, non-numeric tokens, NaN/inf samples, unknown
channels, a missing or conflicting sampling rate.
"""

from __future__ import annotations

import gzip
import io
import math
import os
import re
import stat
import struct
import warnings
import zipfile
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import numpy as np
import pandas as pd

from gearml.errors import InputError, MissingSamplingRateError, SamplingRateError, quoted

#: Names under which ``.npz`` / ``.mat`` files may store the sampling rate (Hz).
FS_KEYS = ("fs_hz", "fs", "Fs", "FS", "sampling_rate", "sample_rate", "sr")
#: Header names taken as a time column (s) in text tables, not as a channel.
TIME_COLUMNS = ("time", "time_s", "t", "Time", "TIME", "t_s")
TEXT_SUFFIXES = (".csv", ".csv.gz", ".txt", ".txt.gz")
SUFFIXES = (*TEXT_SUFFIXES, ".zip", ".npy", ".npz", ".mat", ".wav")
#: Members of a ``.zip`` archive read as its text table (exactly one per archive).
ZIP_TEXT_SUFFIXES = (".txt", ".csv", ".dat", ".tsv", ".asc")
#: Largest text table read (bytes of text after decompression: plain, ``.gz`` or a ``.zip`` member);
#: reading stops there and the file is refused. The largest real recording (a PHM 2009 member, 12.7 MiB
#: of text) is 40 times smaller; pandas needs several times the text size to parse it.
MAX_TEXT_BYTES = 512 * 2**20
#: Largest signal data a binary recording (``.npy``, ``.npz``, ``.mat``) may declare, counted as the
#: float64 samples it becomes (bytes, at least the stored size); checked from the header before reading.
MAX_SAMPLE_BYTES = 2 * 2**30
#: Longest file token echoed in an error message (longer ones are cut, so a wrong file is not dumped).
MAX_ECHO_CHARS = 20
_CHUNK_BYTES = 2**20


@dataclass
class Recording:
    """One recorded run: equal-length channels sampled at ``fs_hz``.

    ``signals``: channel name -> (n_samples,) float64 in recorder units; ``source``: file it came from;
    ``tachometer_channel``: the channel holding a tachometer (pulse) signal, or None.
    """

    signals: dict[str, np.ndarray]
    fs_hz: float
    source: str
    recording_id: str
    tachometer_channel: str | None = None

    @property
    def channels(self) -> tuple[str, ...]:
        return tuple(self.signals)

    @property
    def n_samples(self) -> int:
        return len(next(iter(self.signals.values())))

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.fs_hz

    def to_dataframe(self) -> pd.DataFrame:
        frame = pd.DataFrame(self.signals)
        frame.insert(0, "time_s", np.arange(self.n_samples) / self.fs_hz)
        return frame


def recording_id_from_path(path: str | os.PathLike) -> str:
    name = Path(path).name
    for suffix in sorted(SUFFIXES, key=len, reverse=True):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return Path(name).stem


def read_recording(
    path: str | os.PathLike,
    *,
    fs_hz: float | None = None,
    channels: Sequence[str | int] | None = None,
    channel_names: Sequence[str] | None = None,
    tachometer_channel: str | None = None,
    header: bool | None = None,
    delimiter: str | None = None,
    recording_id: str | None = None,
) -> Recording:
    """Read one recording, choosing the reader from the file suffix (:data:`SUFFIXES`).

    ``channel_names``: names of the file's columns in order, for files that carry none (headerless
    text, ``.npy``, WAV); a file with its own names must agree with them. ``channels``: names or 0-based
    column indices to keep (default: all), after naming. ``tachometer_channel``: which kept channel is a
    tachometer (it stays a channel; :attr:`Recording.tachometer_channel` records it). ``header``: text
    only, True / False / None = detect (a first line of which no field is a number is a header);
    ``delimiter``: text only, None = detect (comma, semicolon, tab or whitespace).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    given_fs = check_fs_hz(fs_hz)
    try:
        signals, file_fs, named = _read_any(path, header, delimiter)
    except MemoryError as exc:
        raise InputError(
            f"{path}: not enough memory to read it (MemoryError); split the recording or free memory"
        ) from exc
    fs = _resolve_fs(path, given_fs, file_fs)
    if channel_names is not None:
        signals = _name_channels(path, signals, channel_names, named)
    signals = select_channels(path, signals, channels)
    if tachometer_channel is not None and tachometer_channel not in signals:
        raise InputError(
            f"{path}: tachometer_channel {tachometer_channel!r} is not among the channels "
            f"{quoted(list(signals))}"
        )
    for name, values in signals.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise InputError(
                f"{path}: channel {name!r} has {bad.size} NaN/inf samples (first at sample {bad[0]})"
            )
    if next(iter(signals.values())).size == 0:
        raise InputError(f"{path}: no samples")
    return Recording(
        signals=signals,
        fs_hz=fs,
        source=str(path),
        recording_id=recording_id or recording_id_from_path(path),
        tachometer_channel=tachometer_channel,
    )


def _read_any(
    path: Path, header: bool | None, delimiter: str | None
) -> tuple[dict[str, np.ndarray], float | None, bool]:
    lower = path.name.lower()
    if lower.endswith(TEXT_SUFFIXES):
        return _parse_text(_read_text_file(path), str(path), header, delimiter)
    if lower.endswith(".zip"):
        data, where = _read_zip_member(path)
        return _parse_text(data, where, header, delimiter)
    if lower.endswith(".npy"):
        return _read_npy(path)
    if lower.endswith(".npz"):
        return _read_npz(path)
    if lower.endswith(".mat"):
        return _read_mat(path)
    if lower.endswith(".wav"):
        return _read_wav(path)
    raise InputError(f"{path}: unsupported file type; supported suffixes: {', '.join(SUFFIXES)}")


def check_fs_hz(given: float | None) -> float | None:
    """``given`` as a float (None stays None), or ``InputError`` unless it is a positive finite rate."""
    if given is None:
        return None
    try:
        value = float(given)
    except (TypeError, ValueError):
        value = math.nan
    if not math.isfinite(value) or value <= 0:
        raise InputError(f"fs_hz must be a positive finite sampling rate in Hz, got {given!r}")
    return value


def _resolve_fs(path: Path, given: float | None, from_file: float | None) -> float:
    if given is not None and from_file is not None and not np.isclose(given, from_file, rtol=1e-6):
        raise SamplingRateError(
            f"{path}: the file says fs = {from_file:g} Hz but fs_hz={given:g} was given", from_file, given
        )
    fs = given if given is not None else from_file
    if fs is None:
        raise MissingSamplingRateError(f"{path}: the file holds no sampling rate; pass fs_hz (Hz)")
    if not math.isfinite(fs) or fs <= 0:
        raise InputError(f"{path}: the file's sampling rate {fs!r} Hz is not a positive rate; pass fs_hz")
    return float(fs)


def _name_channels(
    path: Path, signals: dict[str, np.ndarray], channel_names: Sequence[str], named: bool
) -> dict[str, np.ndarray]:
    if isinstance(channel_names, str):
        channel_names = [channel_names]
    names = [str(n) for n in channel_names]
    if any(not n.strip() for n in names) or len(set(names)) != len(names):
        raise InputError(f"channel_names must be distinct non-empty names, got {names}")
    if len(names) != len(signals):
        raise InputError(
            f"{path}: {len(signals)} column(s) but {len(names)} channel_names {names} were given"
        )
    if named:
        if names != list(signals):
            raise InputError(
                f"{path}: the file names its channels {list(signals)}; channel_names {names} differ "
                "(leave channel_names out for files with their own names)"
            )
        return signals
    return dict(zip(names, signals.values(), strict=True))


def select_channels(path, signals: dict[str, np.ndarray], channels: Sequence[str | int] | None) -> dict:
    """The ``channels`` (names or 0-based indices, in that order) of a recording's ``signals``;
    ``InputError`` naming the file for an unknown name or an index out of range. None: all."""
    if channels is None:
        return signals
    if isinstance(channels, (str, int)):
        channels = [channels]
    names = list(signals)
    chosen: dict[str, np.ndarray] = {}
    for channel in channels:
        if isinstance(channel, (int, np.integer)) and not isinstance(channel, bool):
            if not 0 <= channel < len(names):
                raise InputError(
                    f"{path}: channel index {channel} out of range 0..{len(names) - 1} ({quoted(names)})"
                )
            channel = names[channel]
        if channel not in signals:
            raise InputError(f"{path}: channel {channel!r} not found; channels: {quoted(names)}")
        chosen[str(channel)] = signals[channel]
    return chosen


# text tables -------------------------------------------------------------------------------------


def _size(n_bytes: int) -> str:
    return f"{n_bytes / 2**30:g} GiB" if n_bytes >= 2**30 else f"{n_bytes / 2**20:g} MiB"


def _read_limited(handle, where: str, decompressed: bool) -> bytes:
    """All of ``handle``, read in chunks; ``InputError`` once more than :data:`MAX_TEXT_BYTES` came."""
    chunks, size = [], 0
    while chunk := handle.read(_CHUNK_BYTES):
        chunks.append(chunk)
        size += len(chunk)
        if size > MAX_TEXT_BYTES:
            raise InputError(
                f"{where}: more than {_size(MAX_TEXT_BYTES)} of text{' decompressed' if decompressed else ''}"
                " (the limit for a text table, gearml.datasets.readers.MAX_TEXT_BYTES); refused: split "
                "the recording or save it as .npy"
            )
    return b"".join(chunks)


def _read_text_file(path: Path) -> bytes:
    try:
        if path.name.lower().endswith(".gz"):
            with gzip.open(path, "rb") as handle:
                return _read_limited(handle, str(path), decompressed=True)
        with open(path, "rb") as handle:
            return _read_limited(handle, str(path), decompressed=False)
    except (EOFError, zlib.error, gzip.BadGzipFile) as exc:
        raise InputError(f"{path}: unreadable or truncated file ({type(exc).__name__}: {exc})") from exc


def _unsafe_member(info: zipfile.ZipInfo) -> str | None:
    """Why an archive member's name or type could reach outside the archive, or None."""
    name = info.filename.replace("\\", "/")
    if name.startswith("/") or re.match(r"^[A-Za-z]:", name):
        return "is an absolute path"
    if ".." in PurePosixPath(name).parts:
        return "contains '..'"
    if stat.S_ISLNK(info.external_attr >> 16):
        return "is a symbolic link"
    return None


def _read_zip_member(path: Path) -> tuple[bytes, str]:
    """The bytes of the one text member of a zip archive, and ``'<archive>: member <name>'``."""
    try:
        with zipfile.ZipFile(path) as archive:
            members = [m for m in archive.infolist() if not m.is_dir()]
            for member in members:
                problem = _unsafe_member(member)
                if problem:
                    raise InputError(
                        f"{path}: archive member {member.filename!r} {problem}; refusing the archive "
                        "(members must lie inside it)"
                    )
            texts = [
                m
                for m in members
                if m.filename.lower().endswith(ZIP_TEXT_SUFFIXES)
                and not PurePosixPath(m.filename).name.startswith(".")
                and not m.filename.startswith("__MACOSX/")
            ]
            names = [m.filename for m in members]
            if not texts:
                raise InputError(
                    f"{path}: no text member ({', '.join(ZIP_TEXT_SUFFIXES)}) in the archive; "
                    f"members: {names[:10]}{' ...' if len(names) > 10 else ''}"
                )
            if len(texts) > 1:
                raise InputError(
                    f"{path}: {len(texts)} text members {[m.filename for m in texts][:10]}; "
                    "one recording (one text member) per archive expected"
                )
            member = texts[0]
            where = f"{path}: member {member.filename!r}"
            if member.flag_bits & 0x1:
                raise InputError(f"{where} is encrypted")
            if member.file_size > MAX_TEXT_BYTES:
                raise InputError(
                    f"{where} is {_size(member.file_size)} of text uncompressed, more than "
                    f"{_size(MAX_TEXT_BYTES)} (the limit for a text table, "
                    "gearml.datasets.readers.MAX_TEXT_BYTES); refused: split the recording or save it as .npy"
                )
            with archive.open(member) as handle:  # and the limit again while reading
                return _read_limited(handle, where, decompressed=True), where
    except InputError:
        raise
    except (PermissionError, FileNotFoundError):
        raise
    except (
        zipfile.BadZipFile,
        zipfile.LargeZipFile,
        zlib.error,
        EOFError,
        OSError,
        NotImplementedError,
    ) as exc:
        raise InputError(
            f"{path}: unreadable or truncated zip archive ({type(exc).__name__}: {exc})"
        ) from exc


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _split_line(line: str, delimiter: str) -> list[str]:
    parts = line.split() if delimiter == r"\s+" else line.split(delimiter)
    return [t.strip().strip('"') for t in parts]


def _parse_text(
    data: bytes, where: str, header: bool | None, delimiter: str | None
) -> tuple[dict[str, np.ndarray], float | None, bool]:
    """A numeric text table -> (channel -> samples, fs from a time column or None, named by a header)."""
    first_bytes = next((line for line in io.BytesIO(data) if line.strip()), None)
    if first_bytes is None:
        raise InputError(f"{where}: empty file")
    first = _decode(first_bytes, where)
    if delimiter is None:
        delimiter = next((d for d in (",", ";", "\t") if d in first), r"\s+")
    tokens = _split_line(first, delimiter)
    if header is None:
        header = not any(_is_number(t) for t in tokens if t)
    if header:
        repeated = list(dict.fromkeys(t for t in tokens if t and tokens.count(t) > 1))
        if repeated:
            shown = ", ".join(_echo(t) for t in repeated[:5])
            raise InputError(
                f"{where}: the header repeats the column name(s) {shown}; give every column its own name"
            )
    try:
        frame = pd.read_csv(
            io.BytesIO(data), sep=delimiter, header=0 if header else None, engine="c", encoding="utf-8-sig"
        )
    except UnicodeDecodeError:
        _decode(data, where)  # raises, naming the first byte that is not UTF-8
        raise
    except (pd.errors.ParserError, ValueError) as exc:
        problem = _first_bad_line(_decode(data, where), delimiter, header, len(tokens), None)
        raise InputError(f"{where}: {problem or f'cannot parse as a table ({exc})'}") from exc
    named = bool(header)
    if not header:
        frame.columns = [f"ch{i}" for i in range(frame.shape[1])]
    frame.columns = [str(c).strip() for c in frame.columns]
    if frame.shape[0] == 0:
        raise InputError(f"{where}: no samples (a header line only)")
    numeric = all(pd.api.types.is_numeric_dtype(frame[c]) for c in frame.columns)
    if not numeric or not np.isfinite(frame.to_numpy(dtype=np.float64)).all():
        problem = _first_bad_line(
            _decode(data, where), delimiter, header, frame.shape[1], list(frame.columns) if named else None
        )
        raise InputError(f"{where}: {problem or 'non-numeric or non-finite values'}")
    fs = None
    time_cols = [c for c in frame.columns if named and c in TIME_COLUMNS]
    if time_cols:
        t = frame.pop(time_cols[0]).to_numpy(dtype=np.float64)
        dt = np.diff(t)
        if t.size < 2 or np.any(dt <= 0) or not np.allclose(dt, dt.mean(), rtol=1e-3):
            raise InputError(f"{where}: time column {time_cols[0]!r} is not uniformly increasing")
        fs = 1.0 / float(np.mean(dt))
    if frame.shape[1] == 0:
        raise InputError(f"{where}: no signal columns")
    return {c: frame[c].to_numpy(dtype=np.float64) for c in frame.columns}, fs, named


def _decode(data: bytes, where: str) -> str:
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise InputError(
            f"{where}: line {line}: not UTF-8 text (byte {data[exc.start : exc.start + 1]!r}); "
            "is this a text table?"
        ) from exc


def _echo(token: str) -> str:
    """``repr(token)``, cut to :data:`MAX_ECHO_CHARS` characters with ``...`` (a file's content is
    named in messages, not dumped)."""
    if len(token) <= MAX_ECHO_CHARS:
        return repr(token)
    return repr(token[: MAX_ECHO_CHARS - 3] + "...")


def _first_bad_line(
    text: str, delimiter: str, header: bool, n_fields: int, columns: list[str] | None
) -> str | None:
    """``'line N: ...'`` for the first row of a table with the wrong field count or a value that is not a
    finite number (run only once parsing failed, so its speed does not matter)."""
    lines = text.splitlines()
    last = max((i for i, line in enumerate(lines) if line.strip()), default=-1)
    seen_header = not header
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        if not seen_header:
            seen_header = True
            continue
        fields = _split_line(line, delimiter)
        if len(fields) != n_fields:
            hint = " (the file is truncated?)" if i == last and len(fields) < n_fields else ""
            return f"line {i + 1}: {len(fields)} fields, expected {n_fields}{hint}"
        for j, token in enumerate(fields):
            column = _echo(columns[j]) if columns else str(j + 1)
            try:
                value = float(token)
            except ValueError:
                return f"line {i + 1}, column {column}: {_echo(token)} is not a number"
            if not math.isfinite(value):
                return f"line {i + 1}, column {column}: {_echo(token)} is not a finite number"
    return None


# binary formats ----------------------------------------------------------------------------------


def _columns_of(path: Path, array: np.ndarray, prefix: str = "ch") -> dict[str, np.ndarray]:
    """1-D array -> one channel; 2-D -> columns are channels (the longer axis is taken as time)."""
    array = np.asarray(array)
    if not np.issubdtype(array.dtype, np.number):
        raise InputError(f"{path}: array of dtype {array.dtype} is not numeric")
    if array.ndim == 1:
        return {f"{prefix}0": array.astype(np.float64)}
    if array.ndim != 2:
        raise InputError(f"{path}: expected a 1-D or 2-D array (samples × channels), got shape {array.shape}")
    if array.shape[0] < array.shape[1]:
        array = array.T
    return {f"{prefix}{i}": array[:, i].astype(np.float64) for i in range(array.shape[1])}


def _sample_bytes(shape: Sequence[int], itemsize: int) -> int:
    """Bytes of an array of ``shape`` as the float64 samples it becomes (at least its stored size)."""
    return math.prod(int(n) for n in shape) * max(int(itemsize), 8)


def _check_sample_bytes(where: str, n_bytes: int, what: str) -> None:
    if n_bytes > MAX_SAMPLE_BYTES:
        raise InputError(
            f"{where}: {what} {_size(n_bytes)} of samples, more than {_size(MAX_SAMPLE_BYTES)} (the limit "
            "for a recording, gearml.datasets.readers.MAX_SAMPLE_BYTES); refused unread: split the recording"
        )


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


def _read_npy(path: Path) -> tuple[dict[str, np.ndarray], float | None, bool]:
    try:
        with open(path, "rb") as handle:
            shape, dtype = _npy_header(handle)
        _check_sample_bytes(str(path), _sample_bytes(shape, dtype.itemsize), f"shape {shape} declares")
        array = np.load(path, allow_pickle=False)
    except InputError:
        raise
    except (ValueError, OSError, EOFError) as exc:
        raise InputError(f"{path}: unreadable or truncated .npy file ({exc})") from exc
    return _columns_of(path, array), None, False


def _fs_from_mapping(path: Path, mapping) -> float | None:
    for key in FS_KEYS:
        if key in mapping:
            value = np.asarray(mapping[key], dtype=np.float64).ravel()
            if value.size != 1:
                raise InputError(f"{path}: sampling-rate variable {key!r} is not a scalar")
            return float(value[0])
    return None


def _named_arrays(path: Path, mapping, names: list[str]) -> dict[str, np.ndarray]:
    signals: dict[str, np.ndarray] = {}
    for name in names:
        array = np.asarray(mapping[name])
        if not np.issubdtype(array.dtype, np.number) or array.size <= 1:
            continue
        array = np.squeeze(array)
        if array.ndim == 1:
            signals[name] = array.astype(np.float64)
        else:
            signals.update(_columns_of(path, array, prefix=f"{name}_"))
    if not signals:
        raise InputError(f"{path}: no numeric signal arrays found (variables: {names})")
    lengths = {n: len(v) for n, v in signals.items()}
    if len(set(lengths.values())) > 1:
        raise InputError(f"{path}: signal arrays differ in length {lengths}; choose channels of equal length")
    return signals


def _check_npz_sizes(path: Path) -> None:
    """Refuse an ``.npz`` whose members together declare more than :data:`MAX_SAMPLE_BYTES` (their
    ``.npy`` headers; a member that is not ``.npy`` counts its uncompressed size)."""
    total = 0
    with zipfile.ZipFile(path) as archive:
        for member in archive.infolist():
            with archive.open(member) as handle:
                if handle.read(6) == np.lib.format.MAGIC_PREFIX:
                    handle.seek(0)
                    shape, dtype = _npy_header(handle)
                    total += _sample_bytes(shape, dtype.itemsize)
                else:
                    total += member.file_size
    _check_sample_bytes(str(path), total, "its arrays declare")


def _read_npz(path: Path) -> tuple[dict[str, np.ndarray], float | None, bool]:
    try:
        _check_npz_sizes(path)
        with np.load(path, allow_pickle=False) as npz:
            mapping = {k: npz[k] for k in npz.files}
    except InputError:
        raise
    except (ValueError, OSError, EOFError, zlib.error) as exc:
        raise InputError(f"{path}: unreadable or truncated .npz file ({exc})") from exc
    except Exception as exc:  # zipfile.BadZipFile and friends
        raise InputError(f"{path}: unreadable or truncated .npz file ({type(exc).__name__}: {exc})") from exc
    fs = _fs_from_mapping(path, mapping)
    names = [k for k in mapping if k not in FS_KEYS]
    return _named_arrays(path, mapping, names), fs, True


#: MATLAB classes of numeric (signal) variables in a v4/v5 ``.mat`` file; others are not read.
_MAT_NUMERIC = ("double", "single", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64")


def _read_mat(path: Path) -> tuple[dict[str, np.ndarray], float | None, bool]:
    import scipy.io

    _check_mat5_elements(path)
    try:
        # the sizes first (whosmat reads headers only): compressed variables could inflate without end
        numeric = [(name, shape) for name, shape, cls in scipy.io.whosmat(path) if cls in _MAT_NUMERIC]
        _check_sample_bytes(str(path), sum(_sample_bytes(s, 8) for _, s in numeric), "its variables declare")
        mapping = scipy.io.loadmat(path, variable_names=[name for name, _ in numeric])
    except NotImplementedError:  # MATLAB v7.3 files are HDF5
        mapping = _read_mat_hdf5(path)
    except InputError:
        raise
    except Exception as exc:  # scipy raises ValueError/TypeError/OSError on corrupt files
        raise InputError(f"{path}: unreadable or truncated .mat file ({type(exc).__name__}: {exc})") from exc
    names = [k for k in mapping if not k.startswith("__") and k not in FS_KEYS]
    return _named_arrays(path, mapping, names), _fs_from_mapping(path, mapping), True


def _check_mat5_elements(path: Path) -> None:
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


def _read_mat_hdf5(path: Path) -> dict[str, np.ndarray]:
    """The numeric top-level variables of a MATLAB v7.3 (HDF5) file, read only from the file itself: a
    soft or external link, a virtual dataset or external storage (other files' bytes) is refused, and the
    sizes are checked against :data:`MAX_SAMPLE_BYTES` before anything is read."""
    import h5py

    try:
        with h5py.File(path, "r") as h5:
            datasets = {}
            for name in h5:
                link = h5.get(name, getlink=True)
                if not isinstance(link, h5py.HardLink):
                    kind = "an external link" if isinstance(link, h5py.ExternalLink) else "a soft link"
                    raise InputError(
                        f"{path}: variable {_echo(name)} is {kind}, not data stored in the file; refused "
                        "(a MATLAB file holds its own data)"
                    )
                item = h5[name]
                if not isinstance(item, h5py.Dataset) or item.dtype.kind not in "iufc":
                    continue  # groups (structs, #refs#), references, strings: not signals
                if item.is_virtual or item.external:
                    kind = "a virtual dataset" if item.is_virtual else "stored in external files"
                    raise InputError(
                        f"{path}: variable {_echo(name)} is {kind}, not data stored in the file; refused "
                        "(a MATLAB file holds its own data)"
                    )
                datasets[name] = item
            total = sum(_sample_bytes(d.shape, d.dtype.itemsize) for d in datasets.values())
            _check_sample_bytes(str(path), total, "its variables declare")
            return {name: np.asarray(d[...]).T for name, d in datasets.items()}
    except InputError:
        raise
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"{path}: unreadable MATLAB v7.3 file ({exc})") from exc


def _read_wav(path: Path) -> tuple[dict[str, np.ndarray], float | None, bool]:
    """WAV: integer PCM scaled to [-1, 1) of full scale, float WAV kept as stored."""
    import scipy.io.wavfile

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", scipy.io.wavfile.WavFileWarning)
            rate, data = scipy.io.wavfile.read(path)
    except (ValueError, OSError, EOFError) as exc:
        raise InputError(f"{path}: unreadable or truncated WAV file ({exc})") from exc
    early_end = [str(w.message) for w in caught if "prematurely" in str(w.message)]
    if early_end:  # scipy returns the samples up to the end of a cut file, with only a warning
        raise InputError(f"{path}: unreadable or truncated WAV file ({early_end[0]})")
    if np.issubdtype(data.dtype, np.integer):
        info = np.iinfo(data.dtype)
        if info.min == 0:  # unsigned 8-bit
            data = (data.astype(np.float64) - (info.max + 1) / 2) / ((info.max + 1) / 2)
        else:
            data = data.astype(np.float64) / (info.max + 1)
    signals = _columns_of(path, data) if data.ndim == 2 else {"ch0": data.astype(np.float64)}
    return signals, float(rate), False
