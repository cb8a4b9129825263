"""Train on one dataset, assess another (gearml.learning.transfer): the layout check, the scores on B and
the per-feature damage effects, on synthetic datasets whose damage has an analytic effect.

Every dataset is one channel of a gear signal at two input speeds: a mesh tone at order 20 of the input
shaft and white noise. Damage doubles a tone at order 50 (its band power x4) and scales a tone at order
80. In A the order-80 tone doubles; in B it doubles as well (B is the same machine recorded in other units,
x1000, with its own noise, and numbers its damaged state 3 where A says 1: labels go by name); in "flip_b"
it halves. So the order-50 signature carries from A to both, the order-80 one carries to B and is
"opposite" in flip_b, and the band of the mesh tone alone (order 20) moves in neither.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from factories import pair_gearbox_toml

from gearml.datasets.metadata import RecordingInfo, metadata_table, record_metadata
from gearml.datasets.provision import DatasetSpec
from gearml.datasets.store import write_dataset
from gearml.errors import InputError
from gearml.learning.schema import config_from_dict
from gearml.learning.transfer import SHOWN_EFFECT, run_transfer, signatures
from gearml.signals.bands import band_names, third_octave_order_bands

FS_HZ = 4096.0
N_SAMPLES = 4096
SPEEDS_RPM = (600.0, 900.0)
SPEED_MAX_RPM = 960.0  # the gearbox's: the band plan's Nyquist order (leave-one-speed-out trains at 600 rpm)
GEARBOX = pair_gearbox_toml(540.0, SPEED_MAX_RPM)
RECORDS = 4  # per recording: the first half of a healthy one is its reference


def _dataset(root, name, *, scale, order80_gain, seed, fs_hz=FS_HZ, repeats=3, damaged_level=1):
    """Recordings of every (state, speed) x ``repeats``; damage: order 50 x2, order 80 x ``order80_gain``."""
    rng = np.random.default_rng(seed)
    t = np.arange(N_SAMPLES) / fs_hz
    blocks, frames = [], []
    for label, level in (("healthy", 0), ("damaged", damaged_level)):
        for speed in SPEEDS_RPM:
            f = speed / 60.0
            for r in range(repeats):
                a50, a80 = (2.0, 0.3 * order80_gain) if level else (1.0, 0.3)
                phase = rng.uniform(0, 2 * np.pi, 3)
                clean = (
                    np.sin(2 * np.pi * 20 * f * t + phase[0])
                    + 0.2 * a50 * np.sin(2 * np.pi * 50 * f * t + phase[1])
                    + a80 * np.sin(2 * np.pi * 80 * f * t + phase[2])
                )
                records = clean + 0.02 * rng.standard_normal((RECORDS, N_SAMPLES))
                blocks.append(scale * records)
                info = RecordingInfo(f"{name}-{label}-{speed:g}-{r}", label, level, "synthetic",
                                     speed_rpm=speed, load_nm=10.0, run=r)  # fmt: skip
                frames.append(record_metadata(info, np.arange(RECORDS) * N_SAMPLES / fs_hz))
    write_dataset(root / name, {"acc": np.concatenate(blocks)}, metadata_table(frames), fs_hz,
                  units={"acc": "m/s^2"}, overwrite=True)  # fmt: skip


def _config(tmp_path, dataset="sim_a"):
    (tmp_path / "pair.toml").write_text(GEARBOX)
    raw = {
        "experiment": {
            "name": "transfer-test",
            "registered_model": "transfer-test",
            "seed": 0,
            "primary": "leave_one_speed_out",
        },  # fmt: skip
        "dataset": {"name": dataset},
        "features": {
            "set": "order_bands",
            "gearbox": "pair.toml",
            "baseline": "change",
            "representation": "log",
        },
        "evaluation": {"schemes": ["leave_one_speed_out"], "reference_fraction": 0.5},
        "models": [{"name": "lda"}],
    }
    return config_from_dict(raw, source="transfer-test.toml", base_dir=tmp_path)


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("transfer")
    _dataset(root, "sim_a", scale=1.0, order80_gain=2.0, seed=1)
    _dataset(root, "real_b", scale=1000.0, order80_gain=2.0, seed=2, repeats=2, damaged_level=3)
    _dataset(root, "flip_b", scale=1000.0, order80_gain=0.5, seed=4, repeats=2)
    _dataset(root, "other_rate", scale=1.0, order80_gain=2.0, seed=3, fs_hz=2 * FS_HZ, repeats=1)
    return root


def _band_of(order: float) -> str:
    """The order band (``band_o<centre>`` of the plan) holding ``order``."""
    edges = third_octave_order_bands(FS_HZ / 2 / (SPEED_MAX_RPM / 60.0))
    return next(name for (lo, hi), name in zip(edges, band_names(edges), strict=True) if lo <= order < hi)


def test_transfer_scores_b_with_a_model_and_its_own_healthy_references(datasets, tmp_path):
    config = _config(tmp_path)
    result = run_transfer(config, DatasetSpec("real_b"), datasets_dir=datasets, workers=1, progress=False)
    # B: 2 states x 2 speeds x 2 recordings x 4 records; half of every healthy recording is reference
    assert (result.n_test_reference, result.n_test_scored) == (8, 24)
    assert (result.n_train, result.class_names) == (48, ["healthy", "damaged"])
    (model,) = result.models
    assert model.label == result.champion == "lda"
    assert model.train_accuracy == 1.0  # A's leave-one-speed-out
    # B's "damaged" (its level 3) is A's level 1: matched by name
    assert model.levels == [0, 1] and sorted(set(model.y_true.tolist())) == [0, 1]
    # x4 at orders 50 and 80 against B's own healthy references, in B's units: every scored record right
    assert model.accuracy == model.damage_accuracy == 1.0
    assert model.recall() == {"healthy": 1.0, "damaged": 1.0}
    assert model.confusion().tolist() == [[8, 0], [0, 16]]
    table = result.to_dataframe()
    assert table.loc[0, "accuracy"] == 1.0 and bool(table.loc[0, "champion"])

    # nothing of B is fitted: the model that assessed B is the one fitted on A, whatever B is
    flipped = run_transfer(config, DatasetSpec("flip_b"), datasets_dir=datasets, workers=1, progress=False)
    coef = result.experiment.models[0].exported[-1].coef_
    np.testing.assert_array_equal(flipped.experiment.models[0].exported[-1].coef_, coef)
    # and a signature that flips sign in B (order 80) moves B's damaged records against A's boundary
    assert flipped.models[0].accuracy < 1.0


def test_signatures_carry_where_the_effect_has_the_same_sign_and_not_where_it_flips(datasets, tmp_path):
    from gearml.datasets import load

    config = _config(tmp_path)
    a = load(datasets / "sim_a")
    same = signatures(config, a, load(datasets / "real_b")).set_index("feature")
    flip = signatures(config, a, load(datasets / "flip_b")).set_index("feature")
    assert set(same["state"]) == set(flip["state"]) == {"damaged"}
    order20, order50, order80 = (next(f for f in same.index if f.endswith(_band_of(o))) for o in (20, 50, 80))
    assert len({order20, order50, order80}) == 3
    for table in (same, flip):
        row = table.loc[order50]
        assert row["verdict"] == "carries"
        assert row["effect_train"] > SHOWN_EFFECT and row["effect_test"] > SHOWN_EFFECT
        # the band of the mesh tone alone does not move with damage in either dataset
        assert table.loc[order20, "verdict"] == "neither"
    assert same.loc[order80, "verdict"] == "carries"
    row = flip.loc[order80]
    assert row["verdict"] == "opposite"
    assert row["effect_train"] > SHOWN_EFFECT and row["effect_test"] < -SHOWN_EFFECT


def test_transfer_refuses_another_sampling_rate_in_one_line_before_any_work(datasets, tmp_path):
    with pytest.raises(InputError) as info:
        run_transfer(_config(tmp_path), DatasetSpec("other_rate"), datasets_dir=datasets, progress=False)
    message = str(info.value)
    assert "\n" not in message
    assert "fs_hz 8192 of 'other_rate' differs from 4096" in message
    assert not (tmp_path / "mlruns").exists()


def test_transfer_refuses_labels_a_does_not_know(datasets, tmp_path):
    frame = pd.DataFrame({"label": ["healthy", "cracked"]})
    from gearml.learning.transfer import _levels_of

    with pytest.raises(InputError, match=r"labels \['cracked'\] are not among the training labels"):
        _levels_of(frame, ["healthy", "damaged"], [0, 1], "transfer")
    assert _levels_of(frame.iloc[:1], ["healthy", "damaged"], [0, 1], "t").tolist() == [0]


def test_transfer_refuses_a_test_dataset_without_the_models_channels_or_tachometer():
    from types import SimpleNamespace

    from gearml.learning.transfer import _check_layout

    def ds(name, channels, tach="tach", fs_hz=FS_HZ, n=N_SAMPLES):
        return SimpleNamespace(
            name=name, fs_hz=fs_hz, n_samples=n, channels=channels, tachometer_channel=tach
        )

    a = ds("sim", ["acc", "tach"])
    _check_layout(a, ds("real", ["acc", "tach", "extra"]), ("acc", "tach"))  # more channels are fine
    cases = [
        (
            ds("real", ["acc2", "tach"]),
            r"channels \['acc'\] of the model are not in 'real' \(\['acc2', 'tach'\]\)",
        ),
        (ds("real", ["acc", "speed"], tach="speed"), r"tachometer channels 'tach' and 'speed' differ"),
        (ds("real", ["acc", "tach"], n=N_SAMPLES // 2), r"records of 4096 and 2048 samples"),
        (ds("real", ["acc", "tach"], fs_hz=2 * FS_HZ), r"sampling rates differ \(4096 Hz, 8192 Hz\)"),
    ]
    for b, message in cases:
        with pytest.raises(InputError, match=message) as info:
            _check_layout(a, b, ("acc", "tach") if b.tachometer_channel == "tach" else ("acc",))
        assert "\n" not in str(info.value) and "transfer from 'sim' to 'real'" in str(info.value)
