"""Exceptions for expected failures: what the command line turns into one line on stderr and exit 1.

Library code raises these for bad input (:class:`InputError` and its kinds, a ``ValueError`` too, so
callers and scikit-learn's checks that expect one still get one), :class:`StoreError` for an unusable
store or dataset folder, ``OSError`` for missing and unreadable files. :func:`is_expected` says which
failures are expected; anything else reaching the command line is a bug and keeps its traceback.
"""

from __future__ import annotations

import reprlib
import sqlite3

#: Stages whose own code still reports some bad input with a plain ``ValueError`` or ``KeyError``: such an
#: error raised by their code itself (not by a library they call) is expected too. A stage leaves this
#: list once it raises :class:`InputError` for every bad input.
VALUE_ERROR_STAGES = ("gearml.physics", "gearml.datasets", "gearml.signals", "gearml.configfile")

_QUOTE = reprlib.Repr()
_QUOTE.maxlevel, _QUOTE.maxstring, _QUOTE.maxother = 1, 60, 60
_QUOTE.maxlist = _QUOTE.maxtuple = _QUOTE.maxdict = _QUOTE.maxset = 4


def quoted(value) -> str:
    """``value`` (read from a file) as a message quotes it: its repr, cut to a few dozen characters
    whatever its size or nesting, so a wrong or crafted file is named, not dumped."""
    return _QUOTE.repr(value)


class GearmlError(Exception):
    """An expected failure with a message for the user (bad input, unusable file or store)."""


class InputError(GearmlError, ValueError):
    """A value, name or file given by the user cannot be used; the message names it."""


class MissingConditionError(InputError):
    """The model needs an operating condition of the records that was not given: ``columns`` names the
    condition columns that would give it (any one of them), so a command line can name its options."""

    def __init__(self, message: str, columns: tuple[str, ...]):
        super().__init__(message)
        self.columns = tuple(columns)


class UnreadConditionError(InputError):
    """Operating conditions were given that no step of the model reads (they would not change the answer):
    ``columns`` names them, ``read`` the condition columns the model does read."""

    def __init__(self, message: str, columns: tuple[str, ...], read: tuple[str, ...]):
        super().__init__(message)
        self.columns, self.read = tuple(columns), tuple(read)


class RecordsError(InputError):
    """Some records cannot be assessed: ``records`` (indices of the records given), ``what`` (the feature,
    condition or channel at fault in the first one) and ``reason`` (what is wrong with it), so a caller
    can name the files they came from."""

    def __init__(self, message: str, records: list[int], what: str, reason: str):
        super().__init__(message)
        self.records, self.what, self.reason = list(records), what, reason


class OutOfRangeError(RecordsError):
    """Records lie outside the model's training envelope (``what``: the first one's feature or condition;
    ``reason``: its value and the range it may have)."""


class UndefinedRecordsError(RecordsError):
    """Records whose vibration indicators are undefined (``what``: a constant or all-zero channel)."""


class MissingReferenceError(InputError):
    """Baseline mode: no healthy reference records match a record's operating condition."""


class MissingSamplingRateError(InputError):
    """A recording states no sampling rate and none was given."""


class SamplingRateError(InputError):
    """A file states a sampling rate other than the one asked for: ``file_hz`` and ``asked_hz`` (Hz)."""

    def __init__(self, message: str, file_hz: float, asked_hz: float):
        super().__init__(message)
        self.file_hz, self.asked_hz = float(file_hz), float(asked_hz)


class CrackTooDeepError(InputError):
    """A tooth crack so deep that it leaves no material in a tooth section."""


class UsageError(GearmlError):
    """Options that do not go together (the command line exits 2, as for argparse's usage errors)."""


class StoreError(GearmlError):
    """A tracking store or dataset folder exists but cannot be used (corrupt, unwritable, foreign)."""


class MemoryBudgetError(InputError):
    """A run would hold more memory than its budget (:mod:`gearml.datasets.budget`): ``needed_bytes``
    (what it would hold in all), ``limit_bytes`` and ``option``, the option that raises the limit."""

    def __init__(self, message: str, needed_bytes: int, limit_bytes: int, option: str):
        super().__init__(message)
        self.needed_bytes, self.limit_bytes, self.option = int(needed_bytes), int(limit_bytes), option


class IntegerSamplesError(InputError):
    """A file holds integer samples (counts) and nothing says which physical value a count is: the
    caller must give a scale (units per count); ``dtype`` names the file's sample type."""

    def __init__(self, message: str, dtype: str):
        super().__init__(message)
        self.dtype = dtype


class DiskFullError(StoreError, OSError):
    """No space left on the device (or the quota reached, or the file too large for the file system)
    while writing: the partial output was removed, nothing that looks complete is left."""


def is_expected(exc: BaseException) -> bool:
    """Whether ``exc`` is an expected failure (bad input, an unusable file, store or database) rather than
    a bug: a :class:`GearmlError`, an ``OSError``, an ``sqlite3.Error``, or a ``ValueError`` / ``KeyError``
    raised by the code of a stage of :data:`VALUE_ERROR_STAGES` itself."""
    if isinstance(exc, GearmlError | OSError | sqlite3.Error):
        return True
    if not isinstance(exc, ValueError | KeyError) or exc.__traceback__ is None:
        return False
    last = exc.__traceback__
    while last.tb_next is not None:
        last = last.tb_next
    module = str(last.tb_frame.f_globals.get("__name__", ""))
    return any(module == stage or module.startswith(stage + ".") for stage in VALUE_ERROR_STAGES)
