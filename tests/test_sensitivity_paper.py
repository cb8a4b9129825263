"""The paper's Section 3 conclusions: the rules on constructed tables, the simulated sweep against the
golden Section 3 table.

Sweep: ``gearml.features.section3.paper_section3_sweep()``, the dataset of
``experiments/datasets/section3.toml`` (``paper_gearset(crack_level)`` for crack levels 0-70 % in steps
of 10 %, 700 rpm and 600 N·m, 2 s at 5120 Hz, two runs per level differing in where the cracked tooth
starts, channel ``sun2_torsional_accel``, no added noise). It is simulated afresh into a temporary
folder (16 recordings, about 10 s; bit-identical per seed), so the numbers are today's simulator's,
never those of a ``datasets/section3`` generated before a code change.

Its change table, healthy means and the verdicts of ``section3_conclusions`` are compared with
``tests/golden/section3.json`` (regenerate with ``python tests/golden/regenerate.py --only section3``
after a deliberate change, and review the diff). Which conclusions the simulator reproduces, and why
not the others, is read there (``conclusions[].detail``) and in docs/features.md.

Operationalisation of each conclusion (constants of ``gearml.features.section3``, fixed before looking
at the numbers); ``test_section3_conclusions_*`` check each rule on tables built to pass or fail it:

- "the shape indicator hardly responds": |change| < 10 % at every level;
- "RMS and σ change less than 30 % at 70 %": |change| of both at 70 % < 30 %;
- "crest, clearance and impulse rise steadily with crack level": no step between consecutive levels
  goes down by more than 1 percentage point, and the change at 70 % is positive;
- "kurtosis and skewness rise sharply from 50 %": the mean step per 10 % from 50 to 70 % is at least
  3 times |the mean step per 10 % from 0 to 50 %|, and the change rises by >= 10 percentage points
  from 50 to 70 %;
- "the impulse indicator is the most sensitive for 0-30 %": of the 11 indicators, impulse has the
  largest |mean change| over 10, 20 and 30 %.

``pytest -s tests/test_sensitivity_paper.py`` prints the tables.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gearml.features.section3 import (
    RMS_STD_MAX_CHANGE_AT_70,
    SECTION3_CHANNEL,
    SECTION3_LEVELS,
    SECTION3_LOAD_NM,
    SECTION3_SPEED_RPM,
    SHAPE_MAX_CHANGE,
    SHARP_MIN_RISE,
    STEADY_TOLERANCE,
    paper_section3_sweep,
    section3_conclusions,
)
from tests.golden import regenerate as golden

# The sweep is bit-identical per seed (same machine: regenerating it gives the same bits, and the golden
# file stores each float's shortest round-trip repr). Another CPU or numba/LLVM build may contract
# operations differently (FMA): relative differences ~1e-13 in the signals, so ~1e-11 percentage points
# (pp) in a change. Tolerances: 1e-7 pp + 1e-9 relative on the changes, 1e-9 relative on the healthy
# means and the conclusions' deciding numbers; the smallest change the conclusions look at is 0.1 pp.
CHANGE_ATOL_PP, GOLDEN_RTOL = 1e-7, 1e-9

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    sweep = golden.fresh_section3_sweep(tmp_path_factory.mktemp("datasets"), workers=1)
    means = sweep.result.changes.pivot_table(index="crack_level", columns="feature", values="mean")
    print("\nfeature means:\n", means.rename(columns=lambda c: c.split("__", 1)[1]).to_string())
    print("\nchange (%):\n", (100 * sweep.change).round(2).to_string())
    print("\n", sweep.conclusions().to_string())
    return sweep


@pytest.fixture(scope="module")
def expected():
    return golden.load("section3")


def test_sweep_is_the_documented_one(sweep):
    """The paper condition (700 rpm) at the module's load and channel: 8 levels x 2 runs, noise-free,
    no speed scatter, the runs of a level differing in their mesh phase, 11 indicators."""
    frame = sweep.frame
    assert sweep.channels == (SECTION3_CHANNEL,)
    assert sorted(frame["crack_level"].unique()) == pytest.approx(SECTION3_LEVELS)
    assert frame.groupby("crack_level")["run"].apply(lambda r: sorted(r) == [0, 1]).all()
    assert (frame["load_nm"] == SECTION3_LOAD_NM).all() and (frame["speed_rpm"] == 700.0).all()
    assert SECTION3_SPEED_RPM == 700.0  # the paper's drive speed
    assert (frame["speed_actual_rpm"] == frame["speed_rpm"]).all()  # no speed scatter
    assert np.isinf(frame["snr_db"]).all() and (frame["source"] == "simulation").all()
    x = sweep.dataset.signals(SECTION3_CHANNEL)
    meta = sweep.dataset.metadata
    for level, rows in meta.groupby("crack_level").groups.items():
        a, b = x[rows[0]], x[rows[1]]
        assert not np.array_equal(a, b), f"runs of crack level {level} are the same signal"
        assert abs(a.std() / b.std() - 1) < 0.02  # same condition, other mesh phase: same level
    assert sweep.change.shape == (8, 11) and np.isfinite(sweep.change.to_numpy()).all()


def test_section3_table_matches_the_golden_file(sweep, expected):
    change = sweep.change
    levels = [round(float(v), 6) for v in change.index]
    assert levels == expected["crack_levels"], golden.mismatch(
        "section3", "crack levels", f"{levels} vs golden {expected['crack_levels']}"
    )
    assert list(change.columns) == list(expected["change_percent"]), golden.mismatch(
        "section3", "indicators", f"{list(change.columns)}"
    )
    actual = golden.section3_golden(sweep)
    for key in ("channel", "load_nm", "speed_rpm", "snr_db", "runs_per_level", "n_records"):
        assert actual["sweep"][key] == expected["sweep"][key], golden.mismatch(
            "section3", f"sweep {key}", f"{actual['sweep'][key]!r} vs golden {expected['sweep'][key]!r}"
        )
    features = list(expected["change_percent"])
    golden.assert_close(
        "section3",
        "change (%) per crack level and indicator",
        [actual["change_percent"][f] for f in features],
        [expected["change_percent"][f] for f in features],
        [f"{f} at {100 * c:.0f} %" for f in features for c in levels],
        rtol=GOLDEN_RTOL,
        atol=CHANGE_ATOL_PP,
    )
    golden.assert_close(
        "section3",
        "healthy mean per indicator",
        [actual["healthy_mean"][f] for f in features],
        [expected["healthy_mean"][f] for f in features],
        features,
        rtol=GOLDEN_RTOL,
    )


def test_section3_verdicts_match_the_golden_file(sweep, expected):
    verdicts = sweep.conclusions()
    names = [r["conclusion"] for r in expected["conclusions"]]
    assert list(verdicts.index) == names, golden.mismatch(
        "section3", "conclusions", f"{list(verdicts.index)} vs golden {names}"
    )
    for row in expected["conclusions"]:
        got = verdicts.loc[row["conclusion"]]
        assert bool(got["holds"]) == row["holds"], golden.mismatch(
            "section3",
            f"verdict of {row['conclusion']!r}",
            f"holds={bool(got['holds'])} ({got['detail']}), golden holds={row['holds']} ({row['detail']})",
        )
    values = [float(verdicts.loc[n, "value"]) for n in names]
    golden_values = [np.inf if r["value"] is None else r["value"] for r in expected["conclusions"]]
    golden.assert_close(
        "section3", "conclusions' deciding numbers", values, golden_values, names, rtol=GOLDEN_RTOL
    )


# ------------------------------------------------------------------------ the rules on constructed tables
LV = np.arange(8) / 10
SHARP = np.where(LV > 0.5, 4 * (LV - 0.5), 0.0)  # flat to 50 %, +80 % at 70 %


def _table(**columns) -> pd.DataFrame:
    names = (
        "rms std skewness kurtosis crest clearance shape impulse mean_frequency rms_frequency std_frequency"
    ).split()
    data = {n: columns.get(n, np.zeros(8)) for n in names}
    return pd.DataFrame(data, index=pd.Index(LV, name="crack_level"))


def _good() -> pd.DataFrame:
    """A table made to satisfy every conclusion."""
    return _table(
        rms=0.2 * LV, std=0.2 * LV, crest=LV, clearance=LV, impulse=2 * LV, kurtosis=SHARP, skewness=SHARP
    )


def _verdict(**override) -> pd.Series:
    table = _good()
    for column, values in override.items():
        table[column] = values
    return section3_conclusions(table)["holds"]


def test_section3_conclusions_on_constructed_tables():
    """The good table passes; breaking one conclusion flips exactly that verdict."""
    assert _verdict().all()
    steady_drop = np.where(LV == 0.3, 0.0, LV)  # drops 20 pp at 30 %, then rises again
    cases = {
        "shape": {"shape": 0.3 * LV},  # 21 % at 70 %
        "rms_std": {"std": 0.5 * LV},  # σ 35 % at 70 % (RMS within)
        "crest": {"crest": steady_drop},
        "clearance": {"clearance": steady_drop},
        "impulse": {"impulse": -2 * LV},  # falls steadily: negative at 70 %
        "kurtosis": {"kurtosis": 0.3 * LV},  # linear: no sharp onset
        "skewness": {"skewness": 0.3 * LV},
        "impulse_early": {"mean_frequency": 3 * LV},  # overtakes impulse at 10-30 %
    }
    for name, override in cases.items():
        verdict = _verdict(**override)
        assert not verdict[name], name
        assert verdict.drop(name).all(), (name, verdict.to_dict())
    with pytest.raises(ValueError, match="crack levels"):
        section3_conclusions(_good().drop(index=0.5))


def test_section3_conclusions_limits():
    """Each rule decides at its constant: just inside passes, just outside fails."""
    eps = 1e-6
    shape_peak = np.where(LV == 0.4, 1.0, 0.0)
    assert _verdict(shape=(SHAPE_MAX_CHANGE - eps) * shape_peak)["shape"]
    assert not _verdict(shape=-(SHAPE_MAX_CHANGE + eps) * shape_peak)["shape"]  # |change| counts
    at_70 = np.where(LV == 0.7, 1.0, 0.0)
    assert _verdict(rms=-(RMS_STD_MAX_CHANGE_AT_70 - eps) * at_70)["rms_std"]
    assert not _verdict(rms=(RMS_STD_MAX_CHANGE_AT_70 + eps) * at_70)["rms_std"]
    dip = np.where(LV == 0.4, -1.0, 0.0)  # flat at +10 %, one step down at 40 %, then back up
    assert _verdict(crest=0.1 + (STEADY_TOLERANCE - eps) * dip)["crest"]
    assert not _verdict(crest=0.1 + (STEADY_TOLERANCE + eps) * dip)["crest"]
    assert not _verdict(impulse=np.zeros(8))["impulse"]  # flat: not a rise (change at 70 % must be > 0)
    # sharp rise: 3 x the early step is enough, but the rise 50 -> 70 % must also reach 10 pp
    early = 0.02 * np.minimum(LV, 0.5) / 0.5  # +2 pp over 0-50 %: mean step 0.4 pp per 10 %
    enough = early + np.where(LV > 0.5, (SHARP_MIN_RISE + eps) * (LV - 0.5) / 0.2, 0.0)
    assert _verdict(kurtosis=enough)["kurtosis"]
    small = early + np.where(LV > 0.5, (SHARP_MIN_RISE - 1e-3) * (LV - 0.5) / 0.2, 0.0)
    assert not _verdict(kurtosis=small)["kurtosis"]  # 12 x the early step, but only 9.9 pp
    steep_early = 0.5 * np.minimum(LV, 0.5) / 0.5  # +50 pp over 0-50 %: 10 pp per 10 %
    assert not _verdict(kurtosis=steep_early + enough - early)["kurtosis"]  # late step not 3 x early


def test_paper_section3_sweep_rejects_bad_input():
    with pytest.raises(ValueError, match="healthy level 0.0"):
        paper_section3_sweep(levels=(0.1, 0.2))
    with pytest.raises(ValueError, match="runs"):
        paper_section3_sweep(runs=0)
    with pytest.raises(ValueError, match="snr_db"):
        paper_section3_sweep(snr_db=float("inf"))
