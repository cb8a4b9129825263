"""The damage index in a transfer (gearml.learning.transfer: train on A, assess B): its label-free
thresholds come from A alone and are applied to B against B's own healthy references.

Synthetic datasets: one channel of a 20-tooth pinion (input shaft) meshing with a 40-tooth wheel at two
input speeds, the mesh tone at order 20 and white noise, with a tachometer of 10 pulses per revolution.
Damage on the pinion modulates its mesh at the pinion's shaft order: sidebands at orders 19 and 21, small
for "chipped", large for "broken", so the pinion's signatures move against the healthy baseline. A: gain 1;
B: the same machine recorded in other units (x1000) with its own noise; "far_b": B with twice A's sidebands.
The thresholds read from A's index alone, so B and far_b get the same ones, and B's broken records, whose
pinion signatures moved most, are called damaged, its healthy ones healthy.
"""

from __future__ import annotations

import numpy as np
import pytest
from factories import pair_gearbox_toml

from gearml.datasets.metadata import RecordingInfo, metadata_table, record_metadata
from gearml.datasets.provision import DatasetSpec
from gearml.datasets.store import write_dataset
from gearml.learning.label_free import fit_thresholds
from gearml.learning.schema import config_from_dict
from gearml.learning.transfer import run_transfer

FS_HZ = 4096.0
N_SAMPLES = 4096
SPEEDS_RPM = (1800.0, 2400.0)
GEARBOX = pair_gearbox_toml(1620.0, 2640.0, tachometer_pulses=10)
RECORDS = 4  # per recording: the first half of a healthy one is its reference
STATES = (("healthy", 0, 0.0), ("chipped", 1, 0.06), ("broken", 2, 0.3))  # label, level, sideband amplitude


def _dataset(root, name, *, scale, gain, seed, repeats=3):
    rng = np.random.default_rng(seed)
    t = np.arange(N_SAMPLES) / FS_HZ
    blocks, tach, frames = [], [], []
    for label, level, sideband in STATES:
        for speed in SPEEDS_RPM:
            f = speed / 60.0
            for r in range(repeats):
                theta = f * t + rng.uniform(0, 1, (RECORDS, 1))  # input shaft angle, revolutions
                phase = rng.uniform(0, 2 * np.pi, (3, RECORDS, 1))
                clean = np.sin(2 * np.pi * 20 * theta + phase[0]) + gain * sideband * (
                    np.sin(2 * np.pi * 19 * theta + phase[1]) + np.sin(2 * np.pi * 21 * theta + phase[2])
                )
                blocks.append(scale * (clean + 0.02 * rng.standard_normal((RECORDS, N_SAMPLES))))
                tach.append(5.0 * (np.mod(10 * theta, 1.0) < 0.5))  # 10 pulses per revolution, 0-5 V
                info = RecordingInfo(f"{name}-{label}-{speed:g}-{r}", label, level, "synthetic",
                                     speed_rpm=speed, load_nm=10.0, run=r)  # fmt: skip
                frames.append(record_metadata(info, np.arange(RECORDS) * N_SAMPLES / FS_HZ))
    signals = {"acc": np.concatenate(blocks), "tach": np.concatenate(tach)}
    write_dataset(root / name, signals, metadata_table(frames), FS_HZ, units={"acc": "m/s^2", "tach": "V"},
                  tachometer_channel="tach", overwrite=True)  # fmt: skip


def _config(tmp_path):
    (tmp_path / "pair.toml").write_text(GEARBOX)
    raw = {
        "experiment": {"name": "t", "registered_model": "t", "seed": 0, "primary": "leave_one_speed_out"},
        "dataset": {"name": "sim_a", "channels": ["acc"]},
        "features": {
            "set": "component_signatures",
            "gearbox": "pair.toml",
            "baseline": "change",
            "representation": "z",
        },  # fmt: skip
        "evaluation": {"schemes": ["leave_one_speed_out"], "reference_fraction": 0.5},
        "models": [{"name": "slda", "run_name": "index_classifier"}],
    }
    return config_from_dict(raw, source="t.toml", base_dir=tmp_path)


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("transfer_index")
    _dataset(root, "sim_a", scale=1.0, gain=1.0, seed=1)
    _dataset(root, "real_b", scale=1000.0, gain=1.0, seed=2, repeats=2)
    _dataset(root, "far_b", scale=1000.0, gain=2.0, seed=3, repeats=2)
    return root


def test_index_thresholds_come_from_a_alone_and_call_bs_moved_records_damaged(datasets, tmp_path):
    config = _config(tmp_path)
    result = run_transfer(config, DatasetSpec("real_b"), datasets_dir=datasets, workers=1, progress=False)
    (index,) = result.indices
    assert index.label == "index_classifier"
    # fitted on A's scored records' index alone with the shipped procedure
    expected = fit_thresholds([index.index_train], [index.levels_train], [(1,)])
    assert index.thresholds.healthy_band == pytest.approx(expected.healthy_band)
    assert index.thresholds.advanced == pytest.approx(expected.advanced)
    assert index.thresholds.fitted_on == ("sim_a",) and index.early == (1,)
    assert len(index.index_train) == result.n_train - 12  # A's reference records are not fitted on
    T, T_adv = index.thresholds.healthy_band, index.thresholds.advanced
    assert 0 < T < T_adv
    # B's values do not move them: B with twice the sidebands gets the very same thresholds
    far = run_transfer(config, DatasetSpec("far_b"), datasets_dir=datasets, workers=1, progress=False)
    assert far.indices[0].thresholds == index.thresholds
    # B's damaged records moved their pinion signatures against B's own references: called damaged
    table = index.test.table
    assert len(table) == result.n_test_scored == 40
    label = table["label"].to_numpy()
    assert (table.loc[label == "broken", "damage_index"] > T).all()
    assert (table.loc[label == "healthy", "damage_index"] <= T).all()
    assert table.loc[label == "chipped", "damage_index"].median() > T
    assert index.damage_accuracy >= 0.85 and index.recall()["healthy"] == 1.0
    # B's own fit would have put the band elsewhere: what B was assessed with is not B's
    own = fit_thresholds([table["damage_index"]], [table["damage_level"]], [(1,)])
    assert own.healthy_band != pytest.approx(T, rel=0.05)
    m = index.metrics()
    assert m["pair_order"] > 0.95 and m["fitted_on"] == ["sim_a"] and m["early_states"] == ["chipped"]
    assert m["named"]["broken"]["largest"] == "pinion" and m["named"]["broken"]["largest_share"] == 1.0
    assert m["named_train"]["broken"]["largest"] == "pinion"
    # the index rows in the table and the dict beside the classifier's
    frame = result.to_dataframe().set_index("model")
    assert frame.loc["index_classifier index", "mode"] == "label_free"
    assert frame.loc["index_classifier index", "damage_accuracy"] == index.damage_accuracy
    assert set(result.to_dict()["index"]) == {"index_classifier"}
