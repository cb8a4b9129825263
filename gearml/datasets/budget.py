"""One memory budget per run: what a command may hold in memory, checked before anything is allocated.

A run (an import, a generation, later a prediction) makes one :class:`MemoryBudget` and charges it with
every large array before allocating it: the samples a file declares (decompressed, as the float64 they
become), the records cut from them (records × channels × samples × 8 bytes) and the final dataset. What
is freed again is released. A charge that would take the run over its limit raises
:class:`~gearml.errors.MemoryBudgetError` naming what was asked for, what the run already holds, the
limit and the option that raises it, so a 2.5 KB file declaring 1.9 GiB, three such files, or an
overlap that multiplies a recording's records a thousandfold are refused, not met by a ``MemoryError``.

The limit: :data:`DEFAULT_MAX_MEMORY_GB` (4 GiB), else ``$GEARML_MAX_MEMORY_GB``, else the command's
``--max-memory-gb``. A fixed default, not a fraction of the machine's memory, so that a run accepted on
one machine is accepted on every machine (and in the tests); it sits 20 times above the largest real
data here (the PHM 2009 import: 120 records × 66,663 samples × 3 channels = 192 MB, twice that while
concatenated) and below what a shared 2-core machine with 8-16 GiB can spare.

Usage::

    budget = memory_budget(max_memory_gb)          # None: $GEARML_MAX_MEMORY_GB or 4 GiB
    budget.charge(array_bytes(n, m), "rec.npz: its arrays")   # MemoryBudgetError above the limit
    ...
    budget.release(array_bytes(n, m))
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from gearml.errors import InputError, MemoryBudgetError

DEFAULT_MAX_MEMORY_GB = 4.0
"""Default limit of a run's large arrays, GiB (2**30 bytes); see the module docstring for why."""
ENV_VAR = "GEARML_MAX_MEMORY_GB"
OPTION = "--max-memory-gb"
FLOAT64_BYTES = 8


def array_bytes(*shape: int, itemsize: int = FLOAT64_BYTES) -> int:
    """Bytes of an array of ``shape`` with ``itemsize`` (default float64), as an exact integer."""
    return math.prod(int(n) for n in shape) * int(itemsize)


def format_bytes(n_bytes: float) -> str:
    """``n_bytes`` in B, KiB, MiB, GiB, TiB or PiB, three significant digits."""
    value = float(n_bytes)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(value) < 1024:
            return f"{value:.3g} {unit}"
        value /= 1024
    return f"{value:.3g} PiB"


def _limit_gb(max_memory_gb: float | str | None, option: str) -> float:
    source = option
    if max_memory_gb is None:
        max_memory_gb, source = os.environ.get(ENV_VAR), f"${ENV_VAR}"
        if max_memory_gb is None or not str(max_memory_gb).strip():
            return DEFAULT_MAX_MEMORY_GB
    try:
        value = float(max_memory_gb)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{source} must be a positive number of GiB, got {max_memory_gb!r}")
    return value


@dataclass
class MemoryBudget:
    """The memory a run may hold in large arrays (``limit_bytes``) and what it holds (``used_bytes``).

    ``option``: the command-line option that raises the limit, named in every refusal.
    """

    limit_bytes: int
    option: str = OPTION
    used_bytes: int = 0

    @property
    def free_bytes(self) -> int:
        return max(self.limit_bytes - self.used_bytes, 0)

    def check(self, n_bytes: int, what: str) -> None:
        """:class:`MemoryBudgetError` unless ``n_bytes`` more fit (nothing is charged)."""
        n_bytes = int(n_bytes)
        if self.used_bytes + n_bytes <= self.limit_bytes:
            return
        held = f" on top of the {format_bytes(self.used_bytes)} this run holds" if self.used_bytes else ""
        raise MemoryBudgetError(
            f"{what}: {format_bytes(n_bytes)} of memory{held}, more than the run's memory budget of "
            f"{format_bytes(self.limit_bytes)}; refused before reading or allocating it: raise the budget "
            f"with {self.option} (or ${ENV_VAR}) if the machine has the memory, or split the data",
            needed_bytes=n_bytes + self.used_bytes,
            limit_bytes=self.limit_bytes,
            option=self.option,
        )

    def charge(self, n_bytes: int, what: str) -> int:
        """Check, then count ``n_bytes`` as held; returns ``n_bytes`` (to :meth:`release` later)."""
        self.check(n_bytes, what)
        self.used_bytes += int(n_bytes)
        return int(n_bytes)

    def release(self, n_bytes: int) -> None:
        """Count ``n_bytes`` as freed again."""
        self.used_bytes = max(self.used_bytes - int(n_bytes), 0)


def physical_memory_bytes() -> int | None:
    """The machine's memory (bytes), or None where the system does not say."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def memory_budget(max_memory_gb: float | str | None = None, option: str = OPTION) -> MemoryBudget:
    """A fresh budget for one run: ``max_memory_gb`` GiB, else ``$GEARML_MAX_MEMORY_GB``, else
    :data:`DEFAULT_MAX_MEMORY_GB`; ``InputError`` for a limit that is not a positive number, or for a
    limit given (option or variable) above the machine's memory: the run would swap or be killed
    instead of being refused."""
    limit = int(_limit_gb(max_memory_gb, option) * 2**30)
    given = max_memory_gb is not None or bool(os.environ.get(ENV_VAR, "").strip())
    machine = physical_memory_bytes()
    if given and machine is not None and limit > machine:
        source = option if max_memory_gb is not None else f"${ENV_VAR}"
        raise InputError(
            f"{source} {limit / 2**30:g} is more than this machine's {format_bytes(machine)} of memory: a "
            "run that large would swap or be killed, not finish; give at most what the machine has"
        )
    return MemoryBudget(limit, option)


def budget_of(budget: MemoryBudget | None) -> MemoryBudget:
    """``budget``, or a fresh default budget when None (a call that is a run of its own)."""
    return budget if budget is not None else memory_budget()
