"""The paper's Section 3 conclusions, checked from computed numbers on a simulated crack sweep.

Sweep: ``gearml.features.section3.paper_section3_sweep()``, the dataset of
``experiments/datasets/section3.toml`` (generated and cached by ``gearml.datasets.generation``):
``paper_gearset(crack_level)`` for crack levels 0-70 % in steps of 10 %, 700 rpm and 600 N·m (middle of
the paper's load range), 2 s at 5120 Hz, two runs per level (differing in where the cracked tooth
starts), channel ``sun2_torsional_accel`` (the sun-2 rotational acceleration: in our model the in-phase
planets cancel the fixed-frame sun translations of a healthy set, and only the rotational channel shows
the paper's healthy mesh impulses every 1/182 s), no added noise (the paper's simulated responses are
noise-free). Change fractions (Eq. 7) of the feature means per level against the healthy level.

Operationalisation of each conclusion (fixed before looking at the numbers; the constants live in
``gearml.features.sensitivity`` so that ``section3_conclusions`` applies the same rules elsewhere):

- "the shape indicator hardly responds": |change| < 10 % at every level;
- "RMS and σ change less than 30 % at 70 %": |change| of both at 70 % < 30 %;
- "crest, clearance and impulse rise steadily with crack level": no step between consecutive levels
  goes down by more than 1 percentage point, and the change at 70 % is positive;
- "kurtosis and skewness rise sharply from 50 %": the mean step per 10 % from 50 to 70 % is at least
  3 times |the mean step per 10 % from 0 to 50 %|, and the change rises by >= 10 percentage points
  from 50 to 70 %;
- "the impulse indicator is the most sensitive for 0-30 %": of the 11 indicators, impulse has the
  largest |mean change| over 10, 20 and 30 %.

A conclusion the simulator does not reproduce is ``xfail(strict=True)`` with the measured numbers.
``pytest -s tests/test_sensitivity_paper.py`` prints the tables (16 simulations on first use, then cached).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gearml.features.section3 import (
    EARLY_LEVELS,
    RMS_STD_MAX_CHANGE_AT_70,
    SHAPE_MAX_CHANGE,
    SHARP_MIN_RISE,
    SHARP_RATIO,
    STEADY_TOLERANCE,
    paper_section3_sweep,
    section3_conclusions,
)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def sweep():
    sweep = paper_section3_sweep()
    means = sweep.result.changes.pivot_table(index="crack_level", columns="feature", values="mean")
    print("\nfeature means:\n", means.rename(columns=lambda c: c.split("__", 1)[1]).to_string())
    print("\nchange (%):\n", (100 * sweep.change).round(2).to_string())
    print("\n", sweep.conclusions().to_string())
    return sweep


@pytest.fixture(scope="module")
def change(sweep):
    c = sweep.change
    return c.set_axis(np.round(c.index.to_numpy(dtype=float), 6))


# Measured on the sweep of experiments/datasets/section3.toml (seed 0; docs/features.md).
XFAIL_SKEWNESS = (
    "simulator: skewness change -5.4 % at 50 %, -19.7 % at 60 %, -134.8 % at 70 %: the skewness itself "
    "rises sharply from 50 % (-0.284 healthy, -0.269 at 50 %, +0.099 at 70 %), but the healthy value is "
    "negative, so Eq. 7 turns the rise into a falling change percentage"
)
XFAIL_IMPULSE_EARLY = (
    "simulator: at 10-30 % crack every indicator changes < 3.6 %; |mean change| impulse 1.61 % "
    "(rank 5/11), largest mean_frequency 1.88 % (the spectral centroid responds first)"
)
XFAIL_STEADY = (
    "simulator: crest/clearance/impulse change +0.0, +1.4, -0.1, +3.6, +7.6, +6.4, +14.7, +132 % (impulse "
    "+0.0, +1.4, -0.1, +3.5, +7.5, +6.2, +15.1, +154 %): they rise overall but step down by 1.4-1.7 pp at 20 "
    "and 50 %; below 50 % the two runs' mesh phases move them by about as much as the crack does (with the "
    "phases of seeds 1 and 2 the same solver gives steps >= -0.2 pp)"
)


def test_sweep_is_the_documented_one(sweep):
    """The sweep is the paper condition: 8 levels x 2 runs, 600 N·m, 700 rpm, noise-free, 11 indicators,
    with the generator's metadata."""
    frame = sweep.frame
    assert sorted(frame["crack_level"].unique()) == pytest.approx(np.arange(8) / 10)
    assert frame.groupby("crack_level").size().eq(2).all()
    assert (frame["load_nm"] == 600.0).all() and (frame["speed_rpm"] == 700.0).all()
    assert np.isinf(frame["snr_db"]).all() and (frame["source"] == "simulation").all()
    assert frame.groupby("crack_level")["run"].apply(lambda r: sorted(r) == [0, 1]).all()
    assert sweep.dataset.manifest["config"]["scatter"]["tolerance_fraction"] == 0.0
    assert sweep.change.shape == (8, 11)
    assert np.isfinite(sweep.change.to_numpy()).all()


def test_shape_indicator_hardly_responds(change):
    shape = change["shape"].abs()
    assert shape.max() < SHAPE_MAX_CHANGE, f"shape changes {np.round(100 * shape.to_numpy(), 1)} %"


def test_rms_and_std_change_less_than_30_percent_at_70(change):
    for f in ("rms", "std"):
        assert abs(change.loc[0.7, f]) < RMS_STD_MAX_CHANGE_AT_70, (
            f"{f} changes {100 * change.loc[0.7, f]:.1f} % at 70 %"
        )


@pytest.mark.parametrize(
    "feature",
    [
        pytest.param(f, marks=pytest.mark.xfail(strict=True, reason=XFAIL_STEADY))
        for f in ("crest", "clearance", "impulse")
    ],
)
def test_crest_clearance_impulse_rise_steadily(change, feature):
    y = change[feature].to_numpy()
    assert (np.diff(y) >= -STEADY_TOLERANCE).all(), f"{feature} steps down: {np.round(100 * y, 2)} %"
    assert y[-1] > 0, f"{feature} changes {100 * y[-1]:.1f} % at 70 %"


@pytest.mark.parametrize(
    "feature",
    ["kurtosis", pytest.param("skewness", marks=pytest.mark.xfail(strict=True, reason=XFAIL_SKEWNESS))],
)
def test_kurtosis_and_skewness_rise_sharply_from_50_percent(change, feature):
    y = change[feature]
    early_step = (y[0.5] - y[0.0]) / 5
    late_step = (y[0.7] - y[0.5]) / 2
    assert late_step >= SHARP_RATIO * abs(early_step), (
        f"{feature}: mean step 0-50 % {100 * early_step:+.1f} pp, 50-70 % {100 * late_step:+.1f} pp"
    )
    assert y[0.7] - y[0.5] >= SHARP_MIN_RISE, f"{feature}: {100 * y[0.5]:.1f} % -> {100 * y[0.7]:.1f} %"


@pytest.mark.xfail(strict=True, reason=XFAIL_IMPULSE_EARLY)
def test_impulse_is_the_most_sensitive_for_0_to_30_percent(change):
    early = change.loc[list(EARLY_LEVELS)].mean().abs()
    assert early.idxmax() == "impulse", (
        f"largest |mean change| at 10-30 %: {early.idxmax()} ({100 * early.max():.2f} %), "
        f"impulse {100 * early['impulse']:.2f} %"
    )


def test_section3_conclusions_gives_the_verdicts_of_these_tests(change):
    """The helper behind the condition matrix in docs/features.md applies the same rules."""
    verdict = section3_conclusions(change)["holds"]
    expected = {
        "shape": True,
        "rms_std": True,
        "crest": False,
        "clearance": False,
        "impulse": False,
        "kurtosis": True,
        "skewness": False,
        "impulse_early": False,
    }
    assert verdict.to_dict() == expected


def _table(**columns) -> pd.DataFrame:
    levels = np.arange(8) / 10
    names = (
        "rms std skewness kurtosis crest clearance shape impulse mean_frequency rms_frequency std_frequency"
    ).split()
    data = {n: columns.get(n, np.zeros(8)) for n in names}
    return pd.DataFrame(data, index=pd.Index(levels, name="crack_level"))


def test_section3_conclusions_on_constructed_tables():
    """A table made to satisfy every conclusion passes; breaking one flips exactly that verdict."""
    lv = np.arange(8) / 10
    sharp = np.where(lv > 0.5, 4 * (lv - 0.5), 0.0)  # flat to 50 %, +80 % at 70 %
    good = _table(
        rms=0.2 * lv, std=0.2 * lv, crest=lv, clearance=lv, impulse=2 * lv, kurtosis=sharp, skewness=sharp
    )
    assert section3_conclusions(good)["holds"].all()
    cases = {
        "shape": {"shape": 0.3 * lv},  # 21 % at 70 %
        "rms_std": {"rms": 0.5 * lv},  # 35 % at 70 %
        "crest": {"crest": np.where(lv == 0.3, 0.0, lv)},  # drops 30 pp at 40 %
        "skewness": {"skewness": 0.3 * lv},  # linear: no sharp onset
        "impulse_early": {"mean_frequency": 3 * lv},  # overtakes impulse at 10-30 %
    }
    for name, override in cases.items():
        bad = good.copy()
        for col, values in override.items():
            bad[col] = values
        verdict = section3_conclusions(bad)["holds"]
        assert not verdict[name], name
        assert verdict.drop(name).all(), (name, verdict.to_dict())
    with pytest.raises(ValueError, match="crack levels"):
        section3_conclusions(good.drop(index=0.5))


def test_paper_section3_sweep_rejects_bad_input():
    with pytest.raises(ValueError, match="healthy level 0.0"):
        paper_section3_sweep(levels=(0.1, 0.2))
    with pytest.raises(ValueError, match="runs"):
        paper_section3_sweep(runs=0)
    with pytest.raises(ValueError, match="snr_db"):
        paper_section3_sweep(snr_db=float("inf"))
