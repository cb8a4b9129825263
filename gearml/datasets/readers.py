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

Physical values: text tables and float files are read as the numbers they hold; integer samples (WAV
PCM, integer ``.npy``/``.npz``/``.mat`` arrays) are counts, and a count's value is never guessed (WAV
used to be scaled to ±1 of full scale, which a model trained in m/s² took for a faint signal): give
``sample_scale`` (units per count, e.g. the sensor's sensitivity divided by the recorder's gain), or the
``.npz``/``.mat`` file holds it as a scalar ``sample_scale``; without either the file is refused
(:class:`~gearml.errors.IntegerSamplesError`). Complex samples are refused.

Memory: every reader charges the run's budget (:mod:`gearml.datasets.budget`, ``budget=``; a fresh
default budget of 4 GiB when none is given) before it holds the data: text as it is read (and at most
:data:`MAX_TEXT_BYTES` of text after decompression, reading stops there), binary files from their
headers (:mod:`gearml.datasets.binary_readers`). A MATLAB v7.3 (HDF5) file is read only from its own
bytes: a variable that is a soft or external link, a virtual dataset or one with external storage is
refused.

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
import zipfile
import zlib
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import numpy as np
import pandas as pd

from gearml.errors import (
    InputError,
    IntegerSamplesError,
    MissingSamplingRateError,
    SamplingRateError,
    quoted,
)

from . import binary_readers
from .binary_readers import SCALE_KEY, RawSignals
from .binary_readers import echo as _echo
from .budget import MemoryBudget, budget_of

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
#: Most channels a recording may have (columns of a table, arrays of a file).
MAX_CHANNELS = 1024
#: Bytes of float64 samples a text table of N bytes can give at most (a number takes at least 2 bytes,
#: "1,"), charged to the budget beside the text while it is parsed.
TEXT_SAMPLE_FACTOR = 4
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
    sample_scale: float | None = None,
    budget: MemoryBudget | None = None,
) -> Recording:
    """Read one recording, choosing the reader from the file suffix (:data:`SUFFIXES`).

    ``channel_names``: names of the file's columns in order, for files that carry none (headerless
    text, ``.npy``, WAV); a file with its own names must agree with them. ``channels``: names or 0-based
    column indices to keep (default: all), after naming. ``tachometer_channel``: which kept channel is a
    tachometer (it stays a channel; :attr:`Recording.tachometer_channel` records it). ``header``: text
    only, True / False / None = detect (a first line of which no field is a number is a header);
    ``delimiter``: text only, None = detect (comma, semicolon, tab or whitespace). ``sample_scale``: the
    physical value of one count of integer samples (units per count; see the module docstring), refused
    for files of floating-point samples. ``budget``: the run's memory budget, charged while reading and
    released on return (the returned signals are the caller's to count).
    """
    path = Path(path)
    if not path.is_file():
        what = "not a regular file (a folder, a pipe or a device); a recording is a file"
        raise InputError(f"{path}: {what}") if path.exists() else FileNotFoundError(f"{path}: no such file")
    given_fs = check_fs_hz(fs_hz)
    given_scale = check_sample_scale(sample_scale)
    budget = budget_of(budget)
    raw = None
    try:
        raw = _read_any(path, header, delimiter, budget)
        fs = _resolve_fs(path, given_fs, raw.fs_hz)
        signals = _physical(path, raw, given_scale)
    except MemoryError as exc:
        raise InputError(
            f"{path}: not enough memory to read it (MemoryError); split the recording, free memory or lower "
            f"the budget ({budget.option})"
        ) from exc
    finally:
        if raw is not None:
            budget.release(raw.charged_bytes)
    if len(signals) > MAX_CHANNELS:
        raise InputError(
            f"{path}: {len(signals)} channels, more than a recording's {MAX_CHANNELS} "
            "(gearml.datasets.readers.MAX_CHANNELS); is the array samples × channels?"
        )
    if channel_names is not None:
        signals = _name_channels(path, signals, channel_names, raw.named)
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


def _read_any(path: Path, header: bool | None, delimiter: str | None, budget: MemoryBudget) -> RawSignals:
    lower = path.name.lower()
    if lower.endswith(TEXT_SUFFIXES) or lower.endswith(".zip"):
        text_budget = _TextBudget(budget)
        try:
            if lower.endswith(".zip"):
                data, where = _read_zip_member(path, text_budget)
            else:
                data, where = _read_text_file(path, text_budget), str(path)
            signals, fs, named = _parse_text(data, where, header, delimiter)
        except BaseException:
            budget.release(text_budget.charged)
            raise
        return RawSignals(signals, fs, None, named, text_budget.charged)
    readers = {
        ".npy": binary_readers.read_npy,
        ".npz": binary_readers.read_npz,
        ".mat": binary_readers.read_mat,
        ".wav": binary_readers.read_wav,
    }
    for suffix, reader in readers.items():
        if lower.endswith(suffix):
            return reader(path, budget)
    raise InputError(f"{path}: unsupported file type; supported suffixes: {', '.join(SUFFIXES)}")


def check_sample_scale(given: float | None) -> float | None:
    """``given`` as a float (None stays None; text may be a fraction, ``"9.81/32768"``), or ``InputError``
    unless it is a positive finite number."""
    if given is None:
        return None
    try:
        if isinstance(given, str) and given.count("/") == 1:  # "9.81/32768"
            numerator, denominator = given.split("/")
            value = float(numerator) / float(denominator)
        else:
            value = float(given)
    except (TypeError, ValueError, ZeroDivisionError):
        value = math.nan
    if not math.isfinite(value) or value <= 0:
        raise InputError(
            f"sample_scale must be a positive finite number (physical units per count), got {given!r}"
        )
    return value


def _physical(path: Path, raw: RawSignals, given: float | None) -> dict[str, np.ndarray]:
    """The samples of ``raw`` as float64 physical values: integer counts times the sample scale (given,
    or the file's own; both must agree), floating-point samples as they are (a scale is refused)."""
    kinds = {name: values.dtype.kind for name, values in raw.signals.items()}
    integer = sorted(name for name, kind in kinds.items() if kind in "iu")
    if integer and len(integer) < len(kinds):
        floating = sorted(set(kinds) - set(integer))
        raise InputError(
            f"{path}: channels {quoted(integer)} hold integer samples and {quoted(floating)} floating-point "
            "ones; one recording has one kind (save them alike)"
        )
    if not integer:
        if given is not None or raw.sample_scale is not None:
            where = "sample_scale was given" if given is not None else f"the file holds {SCALE_KEY!r}"
            raise InputError(
                f"{path}: holds floating-point samples (values in their unit), but {where}; a sample scale "
                "applies to integer samples (counts) only: leave it out"
            )
        return {name: np.asarray(values, dtype=np.float64) for name, values in raw.signals.items()}
    dtype = str(next(iter(raw.signals.values())).dtype)
    if given is not None and raw.sample_scale is not None and not math.isclose(given, raw.sample_scale):
        raise InputError(
            f"{path}: the file says {SCALE_KEY} = {raw.sample_scale:g} but sample_scale={given:g} was given"
        )
    scale = given if given is not None else raw.sample_scale
    if scale is None:
        raise IntegerSamplesError(
            f"{path}: holds integer samples ({dtype}, counts of the recorder) and nothing says what a count "
            "is; give the physical value of one count (sample_scale=..., on the command line "
            "--sample-scale), e.g. 9.81/32768 when full scale is 1 g in m/s², or 1 to keep the counts",
            dtype,
        )
    out = {}
    for name, values in raw.signals.items():
        converted = np.asarray(values, dtype=np.float64)
        converted *= scale
        out[name] = converted
    return out


class _TextBudget:
    """The budget of one text file: charged chunk by chunk as text is read (the text, plus the float64
    samples it can give at most, :data:`TEXT_SAMPLE_FACTOR`)."""

    def __init__(self, budget: MemoryBudget):
        self.budget, self.charged = budget, 0

    def add(self, n_bytes: int, where: str) -> None:
        self.charged += self.budget.charge(
            n_bytes * (1 + TEXT_SAMPLE_FACTOR), f"{where}: its text (read and parsed)"
        )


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
        if str(channel) in chosen:  # a name and its index count as one channel
            raise InputError(f"{path}: channel {channel!r} is chosen twice; give each channel once")
        chosen[str(channel)] = signals[channel]
    return chosen


# text tables -------------------------------------------------------------------------------------


def _size(n_bytes: int) -> str:
    return f"{n_bytes / 2**30:g} GiB" if n_bytes >= 2**30 else f"{n_bytes / 2**20:g} MiB"


def _read_limited(handle, where: str, decompressed: bool, budget: _TextBudget) -> bytes:
    """All of ``handle``, read in chunks; ``InputError`` once more than :data:`MAX_TEXT_BYTES` came (or
    the run's budget is spent)."""
    chunks, size = [], 0
    while chunk := handle.read(_CHUNK_BYTES):
        budget.add(len(chunk), where)
        chunks.append(chunk)
        size += len(chunk)
        if size > MAX_TEXT_BYTES:
            raise InputError(
                f"{where}: more than {_size(MAX_TEXT_BYTES)} of text{' decompressed' if decompressed else ''}"
                " (the limit for a text table, gearml.datasets.readers.MAX_TEXT_BYTES); refused: split "
                "the recording or save it as .npy"
            )
    return b"".join(chunks)


def _read_text_file(path: Path, budget: _TextBudget) -> bytes:
    try:
        if path.name.lower().endswith(".gz"):
            with gzip.open(path, "rb") as handle:
                return _read_limited(handle, str(path), decompressed=True, budget=budget)
        with open(path, "rb") as handle:
            return _read_limited(handle, str(path), decompressed=False, budget=budget)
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


def _read_zip_member(path: Path, budget: _TextBudget) -> tuple[bytes, str]:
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
            budget.budget.check(  # the member's declared size, then each chunk as it comes
                member.file_size * (1 + TEXT_SAMPLE_FACTOR), f"{where}: its text (read and parsed)"
            )
            with archive.open(member) as handle:  # and the limit again while reading
                return _read_limited(handle, where, decompressed=True, budget=budget), where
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
    if b"\n" not in data and b"\r" in data:  # old Mac line ends: one line per CR
        data = data.replace(b"\r", b"\n")
    first_bytes = next((line for line in io.BytesIO(data) if line.strip()), None)
    if first_bytes is None:
        raise InputError(f"{where}: empty file")
    if (nul := data.find(b"\x00", 0, 1 << 16)) >= 0:
        raise InputError(
            f"{where}: not UTF-8 text (a NUL byte at byte {nul}: binary or UTF-16); a text table?"
        )
    first = _decode(first_bytes, where)
    if delimiter is None:
        delimiter = next((d for d in (",", ";", "\t") if d in first), r"\s+")
    tokens = _split_line(first, delimiter)
    if len(tokens) > MAX_CHANNELS + 1:
        raise InputError(
            f"{where}: {len(tokens)} columns, more than a recording's {MAX_CHANNELS} channels "
            "(gearml.datasets.readers.MAX_CHANNELS, and a time column); is this a table of samples?"
        )
    if header is None:
        header = not any(_is_number(t) for t in tokens if t)
    if header:
        counts = Counter(tokens)
        repeated = [t for t, n in counts.items() if t and n > 1]
        if repeated:
            shown = ", ".join(_echo(t) for t in repeated[:5])
            raise InputError(
                f"{where}: the header repeats the column name(s) {shown}; give every column its own name"
            )
        if "" in counts:
            raise InputError(
                f"{where}: the header leaves column {tokens.index('') + 1} without a name; give every column "
                "its own name"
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
