"""The one vocabulary of operating conditions and assessment modes, from config to command line to JSON.

A record's operating condition travels beside it as one row of ``conditions`` (a DataFrame: the
dataset's metadata columns of the same names, ``docs/datasets.md``). Every quantity has one name, the
same in a dataset's metadata, a training config, a model's ``condition_inputs``, the MLflow parameters,
``gearml predict``'s options (``--speed-rpm`` ...) and its JSON:

| name | unit | meaning | unknown |
| --- | --- | --- | --- |
| ``speed_rpm`` | rev/min | nominal speed of the input (drive) shaft | NaN |
| ``load_nm`` | N·m | load torque | NaN |
| ``load_percent`` | % | load in percent of the machine's rated load | NaN |
| ``load_class`` | | load as a category, e.g. ``"high"`` | ``""`` |

A *condition* in an evaluation scheme or an inner search (``leave_one_load_out``, ``inner = "load"``) is
an alias of :data:`CONDITION_ALIASES` or a metadata column.

*Baseline mode* (``baseline = "change"``, one of :data:`BASELINE_MODES`): every feature is expressed
against the machine's healthy state at the record's condition, given as healthy *reference records*
(``reference=`` in the API, ``--baseline HEALTHY_RECORDINGS`` on the command line). ``"none"``: the
features as they are. Runs and tables name the two modes :func:`mode_name` (``no_baseline`` /
``baseline``).
"""

from __future__ import annotations

#: The operating conditions a recording may state, in this order everywhere (metadata, options, JSON).
OPERATING_CONDITIONS = ("speed_rpm", "load_nm", "load_percent", "load_class")
#: The numeric ones (the training envelope keeps their ranges; a baseline interpolates along them).
NUMERIC_CONDITIONS = ("speed_rpm", "load_nm", "load_percent")
#: The load, in the order a "load" condition is looked up (the first complete one is used).
LOAD_CONDITIONS = ("load_nm", "load_percent", "load_class")
#: The numeric loads (what a per-load representation divides by).
NUMERIC_LOADS = ("load_nm", "load_percent")
#: Condition names an evaluation scheme or an inner search may use, and the columns they stand for.
CONDITION_ALIASES: dict[str, tuple[str, ...]] = {
    "load": LOAD_CONDITIONS,
    "speed": ("speed_rpm",),
    "run": ("run",),
    "recording": ("recording_id",),
}

#: ``baseline``: ``"none"`` (features as they are) or ``"change"`` (against the healthy reference).
BASELINE_MODES = ("none", "change")


def mode_name(baseline: str) -> str:
    """How runs, evaluations and tables name a baseline mode: ``"no_baseline"`` or ``"baseline"``."""
    return "no_baseline" if baseline == "none" else "baseline"


def option(condition: str) -> str:
    """The command-line option giving ``condition`` (``"speed_rpm"`` -> ``"--speed-rpm"``)."""
    return "--" + condition.replace("_", "-")
