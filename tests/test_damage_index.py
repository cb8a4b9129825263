"""The damage index (gearml.learning.damage_index) on analytic gear-train signals: a gear's AM/FM at its own
rotation raises that gear's index (or the group it cannot be told from) and no other's, on a fixed-axis
train with a tachometer and a planetary set without one; a healthy record at another speed and load stays
inside the band against its own condition's baseline; a condition without a baseline is refused, or
assessed and marked when asked; the arithmetic of the index; the family's signatures of a record do not
depend on the other records it is computed with."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import sklearn
from factories import gear_train_conditions, gear_train_records

from gearml.errors import InputError, MissingReferenceError
from gearml.features import FeatureExtractor
from gearml.features.conditioned import ConditionAwareFeatures, ReferenceRecords
from gearml.learning.damage_index import (
    IndexDesign,
    damage_index,
    feature_table,
    index_from_z,
    shipped_thresholds,
)
from gearml.physics.gearbox import load_gearbox
from gearml.physics.presets import paper_machine

SPUR = "experiments/gearboxes/phm09_spur.toml"
T = shipped_thresholds().healthy_band


def _repo(path):
    from gearml.learning.schema import REPO_ROOT

    return str(REPO_ROOT / path)


def _step(gearbox, fs_hz, X_ref, ref_conditions, tachometer=True):
    channels = ["vib", "tach"] if tachometer else ["vib"]
    extractor = FeatureExtractor(
        fs_hz=fs_hz,
        n_channels=len(channels),
        channel_names=channels,
        tachometer_channel="tach" if tachometer else None,
        features="component_signatures",
        gearbox=gearbox,
    )
    step = ConditionAwareFeatures(extractor, baseline="change", representation="z")
    reference = ReferenceRecords(X_ref, ref_conditions)
    with sklearn.config_context(enable_metadata_routing=True):
        step.fit(X_ref, np.zeros(len(X_ref), int), conditions=ref_conditions, reference=reference)
    return step, reference


@pytest.fixture(scope="module")
def spur():
    """The PHM 2009 spur train (input 32T; idler 96T/48T; output 80T) at 30 Hz, with a tachometer: a
    healthy baseline of 12 records and the index of records with each gear modulated."""
    gearbox = load_gearbox(_repo(SPUR))
    X_ref = gear_train_records(gearbox, 12, seed=1)
    cond = gear_train_conditions(12, 30.0, "high", "healthy")
    step, reference = _step(_repo(SPUR), 8192.0, X_ref, cond)
    out = {}
    for fault in (None, "input_32t", "idler_96t", "output_80t"):
        X = gear_train_records(gearbox, 6, seed=2, fault=fault)
        out[fault] = damage_index(step, X, gear_train_conditions(6, 30.0, "high", f"test_{fault}"), reference)
    return out


def test_a_gears_modulation_raises_its_own_index_and_no_other_gears(spur):
    healthy = spur[None].grouped_components()
    assert (spur[None].index <= T).all()  # healthy records inside the band
    assert (healthy.drop(columns="machine") <= T).to_numpy().mean() > 0.9
    for fault, own in (
        ("input_32t", "input_32t"),
        ("output_80t", "output_80t"),
        ("idler_96t", "idler_48t/idler_96t"),
    ):
        C = spur[fault].grouped_components().median()
        gears = C[[c for c in C.index if c not in ("machine",) and not c.startswith("bearing")]]
        assert gears.idxmax() == own, (fault, gears.round(2).to_dict())
        assert gears[own] > 3 * T  # far outside its band
        others = gears.drop(index=own)
        assert (others <= T).all(), (fault, others.round(2).to_dict())  # every other gear inside its band
        assert (spur[fault].index > T).all()
        assert set(spur[fault].top_components()) == {own}


def test_gears_whose_lines_coincide_are_named_as_one_group(spur):
    """The idler's 96T and 48T turn together and mesh at 32 and 16 input orders: one group."""
    assert spur["idler_96t"].groups == {
        "idler_96t": "idler_48t/idler_96t",
        "idler_48t": "idler_48t/idler_96t",
    }
    moved = spur["idler_96t"].moved()
    assert all(m and m[0][0] == "idler_48t/idler_96t" for m in moved)
    assert spur[None].moved() == [[]] * 6  # inside the band: nothing named


def test_a_planetary_gears_modulation_raises_its_index_without_a_tachometer():
    """The paper's two-stage planetary set at 700 rpm, the angle from a mesh line's phase: stage 2's sun
    modulated at its rotation relative to the carrier. The gears of a stage share one mesh, so some of the
    sun's modulation leaks into the ring's and planets' averages (non-synchronous lines of a few
    revolutions do not average out completely): the sun's index is several times theirs, not theirs zero."""
    gearbox = paper_machine().gearbox
    kw = dict(fs_hz=2048.0, duration_s=4.0, speed_hz=700 / 60, tachometer=False)
    X_ref = gear_train_records(gearbox, 12, seed=3, **kw)
    cond = gear_train_conditions(12, 700 / 60, "", "healthy")
    table = paper_machine_table()
    step, reference = _step(table, 2048.0, X_ref, cond, tachometer=False)
    assert step.extractor_.angle_tracking_["speed_scale"] == 1.0
    healthy = damage_index(step, gear_train_records(gearbox, 6, seed=4, **kw), cond.iloc[:6], reference)
    sun = damage_index(
        step, gear_train_records(gearbox, 6, seed=4, fault="stage2_sun", **kw), cond.iloc[:6], reference
    )
    assert np.median(healthy.index) <= T and (healthy.index <= T).sum() >= 5  # one record of 6 may lie out
    assert (sun.index > 2 * T).all()
    C = sun.grouped_components().median().drop(index="machine")
    assert C.idxmax() == "stage2_sun" and C["stage2_sun"] > 5 * T
    assert (C.drop(index="stage2_sun") < C["stage2_sun"] / 4).all(), C.round(2).to_dict()
    stage1 = C[[c for c in C.index if c.startswith("stage1")]]
    assert (stage1 <= T).all()  # the other stage's gears: inside their bands
    assert set(sun.top_components()) == {"stage2_sun"}


def paper_machine_table():
    from gearml.configfile import read_file

    return read_file(_repo("experiments/machines/paper.toml"))


def test_a_healthy_record_at_another_speed_and_load_stays_inside_its_own_conditions_band():
    """Baselines at three conditions (30 Hz at load 1; 45 Hz at 2.5; 50 Hz at 3): the healthy records at
    45 Hz against their own condition's baseline are inside the band, a modulated gear there is not;
    against the 30 and 50 Hz baselines alone they are refused, or with interpolation asked assessed and
    marked (and further from the healthy state than against their own: why it is not the default)."""
    gearbox = load_gearbox(_repo(SPUR))
    parts = [
        (
            gear_train_records(gearbox, 8, seed=5 + i, speed_hz=f, load=w),
            gear_train_conditions(8, f, "high", f"h{f:g}"),
        )
        for i, (f, w) in enumerate(((30.0, 1.0), (45.0, 2.5), (50.0, 3.0)))
    ]
    X_ref = np.vstack([x for x, _ in parts])
    cond_ref = pd.concat([c for _, c in parts], ignore_index=True)
    step, reference = _step(_repo(SPUR), 8192.0, X_ref, cond_ref)
    test = gear_train_records(gearbox, 6, seed=9, speed_hz=45.0, load=2.5)
    cond = gear_train_conditions(6, 45.0, "high", "new")
    inside = damage_index(step, test, cond, reference)
    assert (inside.index <= T).all() and set(inside.baseline) == {"same"}
    fault = gear_train_records(gearbox, 6, seed=9, speed_hz=45.0, load=2.5, fault="output_80t")
    assert (damage_index(step, fault, cond, reference).index > T).all()
    others = np.flatnonzero(cond_ref["speed_rpm"].to_numpy() != 2700.0)
    without = ReferenceRecords(X_ref[others], cond_ref.iloc[others].reset_index(drop=True))
    with pytest.raises(MissingReferenceError, match="no healthy reference at the condition of record 0"):
        damage_index(step, test, cond, without)
    step.set_params(baseline_match="interpolate")
    try:
        marked = damage_index(step, test, cond, without)
    finally:
        step.set_params(baseline_match="same")
    assert set(marked.baseline) == {"interpolated"}
    assert np.median(marked.index) > np.median(inside.index)


def test_the_index_arithmetic():
    """C_k = RMS of a component's z (those a fault can only raise clipped at 0), D = RMS of the C_k, both
    divided by the 95th percentile of the healthy null."""
    table = pd.DataFrame(
        {
            "feature": ["a__x", "a__y", "b__x", "band"],
            "channel": "ch",
            "component": ["a", "a", "b", ""],
            "kind": ["gear", "gear", "gear", ""],
            "signature": ["na4", "mesh", "na4", "band"],
            "group": ["local", "lines", "local", "order_bands"],
            "raised_by_damage": [True, False, True, False],
        }
    )
    design = IndexDesign(groups=("local", "lines"))
    null = np.array([[1.0, 0.0, 1.0, 9.0], [1.0, 0.0, 1.0, 9.0]])  # C = 1/sqrt(2) and 1; D = sqrt(3)/2
    Z = np.array([[-3.0, 4.0, 2.0, 100.0]])
    D, C, D_null = index_from_z(Z, null, table, design)
    c_a = np.sqrt((0.0**2 + 4.0**2) / 2) / np.sqrt(0.5)  # -3 clipped (raised by damage), / null of a
    c_b = 2.0 / 1.0
    np.testing.assert_allclose(C.loc[0, "a"], c_a)
    np.testing.assert_allclose(C.loc[0, "b"], c_b)
    raw_d = np.sqrt((np.sqrt(8.0) ** 2 + 2.0**2) / 2)
    np.testing.assert_allclose(D[0], raw_d / np.sqrt(0.75))
    np.testing.assert_allclose(D_null, 1.0)
    with pytest.raises(InputError, match="healthy null of at least two"):
        index_from_z(Z, null[:1], table, design)
    with pytest.raises(InputError, match="no signature of the families"):
        index_from_z(Z, null, table, IndexDesign(groups=("bearing",)))


def test_signatures_of_a_record_do_not_depend_on_the_others_in_its_batch():
    """The memo remembers a record's row: it must be the same whatever records it was computed with (each
    record averages over its own whole revolutions)."""
    gearbox = load_gearbox(_repo(SPUR))
    slow = gear_train_records(gearbox, 2, seed=8, speed_hz=28.0)
    fast = gear_train_records(gearbox, 2, seed=9, speed_hz=50.0)
    X = np.vstack([slow, fast])
    extractor = FeatureExtractor(
        fs_hz=8192.0,
        n_channels=2,
        channel_names=["vib", "tach"],
        tachometer_channel="tach",
        features="component_signatures",
        gearbox=_repo(SPUR),
        cache=False,
    ).fit(X)
    together = extractor.transform(X)
    alone = np.vstack([extractor.transform(X[i : i + 1]) for i in range(4)])
    np.testing.assert_allclose(together, alone, rtol=1e-9, atol=1e-12)


def test_the_feature_table_names_every_signatures_component_and_family(spur):
    gearbox = load_gearbox(_repo(SPUR))
    X = gear_train_records(gearbox, 4, seed=1)
    step, _ = _step(_repo(SPUR), 8192.0, X, gear_train_conditions(4, 30.0, "high", "h"))
    table = feature_table(step)
    assert list(table["feature"]) == list(step.extractor_.get_feature_names_out())
    assert set(table["component"]) == {
        "input_32t", "idler_96t", "idler_48t", "output_80t", "input", "idler", "output",
        "bearing_input", "bearing_idler", "bearing_output", "machine",
    }  # fmt: skip
    gear = table[table["component"] == "input_32t"].set_index("signature")
    assert gear.loc["na4", "group"] == "local" and gear.loc["na4", "raised_by_damage"]
    assert gear.loc["mesh", "group"] == "lines" and not gear.loc["mesh", "raised_by_damage"]
    assert (table["feature"].str.startswith("vib__")).all()
