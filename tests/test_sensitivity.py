"""Change percentage (paper Eq. 7), the per-condition sensitivity analysis and ranking, figures and the
``gearml sensitivity`` command; the feature bank on the real SpectraQuest recordings."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from factories import synthetic_fault_metadata, synthetic_fault_sweep

from gearml.features import GearSpec, feature_frame
from gearml.features.sensitivity import FIG11_FEATURES, change_percentage, sensitivity_analysis

LEVELS = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7])


def test_change_percentage_is_eq7_as_a_fraction():
    assert change_percentage(1.56, 1.0) == pytest.approx(0.56)
    assert change_percentage(0.5, 2.0) == pytest.approx(-0.75)
    out = change_percentage(np.array([[2.0, 3.0], [4.0, 9.0]]), np.array([2.0, 3.0]))
    np.testing.assert_allclose(out, [[0.0, 0.0], [1.0, 2.0]])
    s = change_percentage(pd.Series({"a": 3.0, "b": 1.0}), pd.Series({"a": 2.0, "b": 4.0}))
    assert s["a"] == pytest.approx(0.5) and s["b"] == pytest.approx(-0.75)
    with pytest.warns(RuntimeWarning, match="healthy value is 0"):
        z = change_percentage(np.array([1.0, 2.0]), np.array([0.0, 1.0]))
    assert np.isnan(z[0]) and z[1] == 1.0


def _analytic_frame(repeats=3):
    """Features with known change: a = (1 + L/100)(1 + c) -> change c at every load; b = 1 + c³."""
    rows = []
    for load in (0.0, 500.0):
        for c in LEVELS:
            for r in range(repeats):
                wobble = 0.01 * (r - (repeats - 1) / 2)  # averages out
                rows.append(
                    {
                        "s__a": (1 + load / 100) * (1 + c) * (1 + wobble),
                        "s__b": 1 + c**3,
                        "s__flat": 5.0,
                        "crack_level": c,
                        "damage_level": int(round(10 * c)),
                        "label": f"crack_{round(100 * c)}",
                        "load_nm": load,
                        "speed_rpm": 700.0,
                        "snr_db": np.nan,
                    }
                )
    return pd.DataFrame(rows)


def test_sensitivity_analysis_on_known_changes():
    res = sensitivity_analysis(_analytic_frame())
    assert res.level_column == "crack_level" and res.condition_columns == ("load_nm", "speed_rpm")
    table = res.to_dataframe()
    np.testing.assert_allclose(table["s__a"].xs(500.0, level="load_nm").to_numpy(), LEVELS, atol=1e-12)
    np.testing.assert_allclose(res.mean_change()["s__b"].to_numpy(), LEVELS**3, atol=1e-12)
    rk = res.ranking
    assert rk.loc["s__a", "slope"] == pytest.approx(1.0)
    assert rk.loc["s__a", "spearman"] == pytest.approx(1.0)
    assert rk.loc["s__a", "early_slope"] == pytest.approx(1.0)
    assert rk.loc["s__a", "severe_slope"] == pytest.approx(1.0)
    assert rk.loc["s__b", "change_at_max"] == pytest.approx(0.343)
    assert rk.loc["s__b", "early_slope"] == pytest.approx(0.027 / 0.3)
    assert rk.loc["s__b", "severe_slope"] == pytest.approx((0.343 - 0.027) / 0.4)
    # a is the most sensitive early (1.0 vs 0.09), and overall; b gains in the severe stage only
    assert rk.loc["s__a", "early_rank"] == 1 and rk.loc["s__b", "early_rank"] == 2
    assert rk.loc["s__flat", "change_at_max"] == 0.0 and rk.loc["s__flat", "rank"] == 3
    # per-record change against the healthy mean of the same load
    s = res.samples
    healthy_500 = (1 + 5.0) * 1.0
    row = s[(s.load_nm == 500.0) & (s.crack_level == 0.7)]
    np.testing.assert_allclose(row["s__a"], (6.0 * 1.7 * (1 + np.array([-0.01, 0, 0.01]))) / healthy_500 - 1)


def test_sensitivity_analysis_needs_a_healthy_baseline_per_condition():
    f = _analytic_frame()
    f = f[~((f.load_nm == 500.0) & (f.crack_level == 0.0))]
    with pytest.raises(ValueError, match="no healthy .*'load_nm': 500.0"):
        sensitivity_analysis(f)


def test_recording_frame_uses_damage_levels_and_draws_fig11():
    rng = np.random.default_rng(0)
    rows = []
    for load in (0, 200, 600, 1000):
        for level, label in enumerate(("new", "pitted", "broken")):
            for _ in range(6):
                rows.append(
                    {
                        "a1__kurtosis": 3 + 2 * level + 0.1 * rng.standard_normal(),
                        "a1__crest": 4 + level,
                        "a1__clearance": 6 + 2 * level,
                        "a1__impulse": 5 + 1.5 * level,
                        "crack_level": np.nan,
                        "damage_level": level,
                        "label": label,
                        "load_nm": float(load),
                        "speed_rpm": 700.0,
                    }
                )
    res = sensitivity_analysis(pd.DataFrame(rows))
    assert res.level_column == "damage_level" and res.early_max_level == 1.0
    assert res.ranking.loc["a1__crest", "early_slope"] == pytest.approx(0.25)
    fig = res.plot_boxes()
    assert len([ax for ax in fig.axes if ax.get_visible()]) == 4
    assert fig.axes[0].get_title() == "kurtosis"
    fig7 = res.plot()
    assert len(fig7.axes[0].lines) >= 4


# Records with a known change: x = A (sin wt + 0.5 cos 2wt) over whole periods (100 Hz and 200 Hz on
# the 2.5 Hz bins of 2048 samples at 5120 Hz). Every paper indicator but RMS and sigma is scale
# invariant, so Eq. 7 gives exactly: RMS and sigma change A/A_healthy - 1, the other nine 0 (the
# skewness of this wave is -0.375/0.625^1.5 != 0, so its change is defined). Repeats are circular
# shifts by whole samples: the same values.
FS_HZ = 5120.0
N_SAMPLES = 2048
TONE_HZ = 100.0
SCALE_INVARIANT = (
    "skewness",
    "kurtosis",
    "crest",
    "clearance",
    "shape",
    "impulse",
    "mean_frequency",
    "rms_frequency",
    "std_frequency",
)


def _wave(amplitude, n_samples=N_SAMPLES, shift=0):
    t = (np.arange(n_samples) + shift) / FS_HZ
    w = 2 * np.pi * TONE_HZ * t
    return amplitude * (np.sin(w) + 0.5 * np.cos(2 * w))


def test_sensitivity_command_table_matches_analytic_changes(tmp_path, capsys):
    from gearml.cli import main
    from gearml.datasets.metadata import RecordingInfo, metadata_table, record_metadata
    from gearml.datasets.store import write_dataset

    levels = (0.0, 0.1, 0.3, 0.7)
    growth = 2.0  # amplitude A = A_load (1 + growth * crack level): RMS change 200 % per unit level
    base = {0.0: 1.0, 300.0: 1.5}  # the healthy amplitude differs per load; the change does not
    rows, records = [], []
    for load, a0 in base.items():
        for c in levels:
            for r in range(2):
                records.append(_wave(a0 * (1 + growth * c), shift=7 * r))
                info = RecordingInfo(
                    f"L{load:g}-c{c}-r{r}",
                    f"crack_{round(100 * c)}",
                    levels.index(c),
                    "synthetic",
                    crack_level=c,
                    speed_rpm=700.0,
                    load_nm=load,
                    run=r,
                )
                rows.append(record_metadata(info, [0.0]))
    records = np.array(records)
    write_dataset(
        tmp_path / "ds" / "tones",
        {"sun2_accel": records, "housing_accel": records[::-1].copy()},
        metadata_table(rows),
        FS_HZ,
    )
    out = tmp_path / "out"
    assert main(["sensitivity", "tones", "--datasets-dir", str(tmp_path / "ds"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "sun2_accel" in printed and "impulse" in printed and "ranking" in printed
    for name in (
        "change_percentage.csv",
        "mean_change_percentage.csv",
        "ranking.csv",
        "fig7_change_percentage.png",
    ):
        assert (out / name).stat().st_size > 0, name
    assert not (out / "fig11_boxplots.png").exists()  # simulations: Fig. 7 only unless --boxes
    expected_rms_pct = 100 * growth * np.array(levels)  # 0, 20, 60, 140 %
    mean = pd.read_csv(out / "mean_change_percentage.csv", index_col=0)
    np.testing.assert_allclose(mean.index.to_numpy(), levels)
    assert sorted(mean.columns) == sorted(f"sun2_accel__{f}" for f in ("rms", "std", *SCALE_INVARIANT))
    for f in ("rms", "std"):
        np.testing.assert_allclose(mean[f"sun2_accel__{f}"], expected_rms_pct, rtol=1e-9, atol=1e-9)
    for f in SCALE_INVARIANT:
        np.testing.assert_allclose(mean[f"sun2_accel__{f}"], 0.0, atol=1e-7, err_msg=f)
    # per condition: the same numbers at both loads (the baseline is the healthy mean of that load)
    per = pd.read_csv(out / "change_percentage.csv", index_col=[0, 1, 2])
    assert list(per.index.names) == ["load_nm", "speed_rpm", "crack_level"] and len(per) == 8
    for load in base:
        part = per.xs(load, level="load_nm").droplevel("speed_rpm")
        np.testing.assert_allclose(part["sun2_accel__rms"], expected_rms_pct, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(part["sun2_accel__crest"], 0.0, atol=1e-7)
    # ranking (changes in %, as the tables): RMS slope 2 % per % of level everywhere, scale-invariant ~0
    rk = pd.read_csv(out / "ranking.csv", index_col=0)
    for col in ("slope", "early_slope", "severe_slope"):
        assert rk.loc["sun2_accel__rms", col] == pytest.approx(growth, rel=1e-9)
    assert rk.loc["sun2_accel__rms", "change_at_max_percent"] == pytest.approx(100 * growth * 0.7, rel=1e-9)
    assert rk.loc["sun2_accel__rms", "change_at_early_percent"] == pytest.approx(100 * growth * 0.3, rel=1e-9)
    assert rk.loc["sun2_accel__rms", "rank"] == 1 and abs(rk.loc["sun2_accel__crest", "slope"]) < 1e-9


def test_sensitivity_command_with_classical_indicators(tmp_path):
    from gearml.cli import main
    from gearml.datasets.store import write_dataset

    gear = GearSpec.paper_sun2(700.0)  # the gear `--features all` synchronises to
    X, lv = synthetic_fault_sweep(n_per_level=2, n_samples=2048, gear=gear)
    X2, _ = synthetic_fault_sweep(n_per_level=2, n_samples=2048, seed=4, gear=gear)
    meta = synthetic_fault_metadata(lv, loads_nm=(0.0, 300.0))
    write_dataset(
        tmp_path / "ds" / "sweep",
        {"sun2_accel": np.vstack([X, X2]), "housing_accel": np.vstack([X2, X])},
        meta,
        5120.0,
    )
    # with the classical TSA indicators of the paper's sun 2 (182 Hz mesh, 18.2 Hz sidebands at 700 rpm)
    out_all = tmp_path / "out_all"
    argv = [
        "sensitivity",
        "sweep",
        "--datasets-dir",
        str(tmp_path / "ds"),
        "--out",
        str(out_all),
        "--features",
        "all",
    ]
    assert main(argv) == 0
    mean_all = pd.read_csv(out_all / "mean_change_percentage.csv", index_col=0)
    assert mean_all.shape[1] == 20 and np.isfinite(mean_all.to_numpy()).all()
    # synthetic AM depth = crack level: the sideband level grows by orders of magnitude, FM0 hardly
    assert mean_all.loc[0.7, "sun2_accel__sideband_level"] > 1000
    assert mean_all.loc[0.7, "sun2_accel__sideband_level"] > 10 * abs(mean_all.loc[0.7, "sun2_accel__fm0"])


def test_sensitivity_command_on_imported_recordings_draws_fig11(tmp_path, capsys):
    """`gearml sensitivity` on a recording dataset (import_recordings of CSV files): damage levels
    from the labels, the Fig. 11 box plots, and the analytic changes in the table."""
    from gearml.cli import main
    from gearml.datasets.importing import import_recordings

    amplitude = {"healthy": 1.0, "pitted": 1.25, "broken": 0.8}  # RMS change +25 % / -20 %
    loads = (0, 50)
    raw = tmp_path / "raw"
    raw.mkdir()
    for label, a in amplitude.items():
        for load in loads:
            x = _wave(a * (1 + load / 100), n_samples=3 * N_SAMPLES)  # three whole-period records
            np.savetxt(raw / f"{label}_{load}.csv", x[:, None], fmt="%.17g", header="a1", comments="")
    ds = import_recordings(
        raw,
        "bench",
        label_pattern=r"(?P<label>[a-z]+)_(?P<load_percent>\d+)\.csv",
        label_order=["healthy", "pitted", "broken"],
        fs_hz=FS_HZ,
        record_samples=N_SAMPLES,
        datasets_dir=tmp_path / "ds",
    )
    assert ds.channels == ("a1",) and len(ds.metadata) == 18
    assert ds.metadata["crack_level"].isna().all()
    out = tmp_path / "out"
    assert main(["sensitivity", "bench", "--datasets-dir", str(tmp_path / "ds"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "level column 'damage_level'" in printed and "fig11_boxplots.png" in printed
    assert (out / "fig11_boxplots.png").stat().st_size > 10_000  # recordings: Fig. 11 always
    assert (out / "fig7_change_percentage.png").stat().st_size > 0
    per = pd.read_csv(out / "change_percentage.csv", index_col=[0, 1])
    assert list(per.index.names) == ["load_percent", "damage_level"]
    assert sorted(per.index) == [(float(load), d) for load in loads for d in (0, 1, 2)]  # every case
    expected = {0: 0.0, 1: 25.0, 2: -20.0}  # percent, at every load
    for (load, level), row in per.iterrows():
        assert row["a1__rms"] == pytest.approx(expected[level], abs=1e-9), (load, level)
        assert row["a1__std"] == pytest.approx(expected[level], abs=1e-9), (load, level)
        for f in FIG11_FEATURES:  # kurtosis, crest, clearance, impulse: scale invariant
            assert row[f"a1__{f}"] == pytest.approx(0.0, abs=1e-7), (f, load, level)
    mean = pd.read_csv(out / "mean_change_percentage.csv", index_col=0)
    np.testing.assert_allclose(mean["a1__rms"].to_numpy(), [0.0, 25.0, -20.0], atol=1e-9)


def test_feature_bank_on_spectraquest_recordings(spectraquest_dir, tmp_path):
    """Real vibration: every indicator finite; the data README's observation (broken lower RMS and
    kurtosis on a1 than healthy at every load) is reproduced by the feature bank."""
    from gearml.datasets.importing import import_spectraquest

    ds = import_spectraquest(
        spectraquest_dir, datasets_dir=tmp_path, channels=["a1"], max_records_per_recording=4
    )
    frame = feature_frame(ds, ["a1"])
    feats = [c for c in frame.columns if c.startswith("a1__")]
    assert np.isfinite(frame[feats].to_numpy()).all()
    means = frame.groupby(["load_percent", "label"])[["a1__rms", "a1__kurtosis"]].mean().unstack("label")
    assert (means[("a1__rms", "broken")] < means[("a1__rms", "healthy")]).all()
    assert (means[("a1__kurtosis", "broken")] < means[("a1__kurtosis", "healthy")]).all()
    res = sensitivity_analysis(frame)
    assert res.level_column == "damage_level" and res.condition_columns[0] == "load_percent"
    assert (res.to_dataframe().xs(1, level="damage_level")["a1__rms"] < 0).all()
