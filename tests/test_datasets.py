"""Dataset store: HDF5 + Parquet + manifest written atomically, readable without gearml, loaded back."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pandas as pd
import pytest

from gearml.datasets import load, write_dataset
from gearml.datasets.metadata import RecordingInfo, metadata_table, record_metadata
from gearml.datasets.store import METADATA_FILE, SIGNALS_FILE, sha256_file
from gearml.signals.noise import add_noise, signal_power


def small_dataset(n_records=6, n_samples=64):
    rng = np.random.default_rng(1)
    signals = {
        "sun2_accel": rng.standard_normal((n_records, n_samples)),
        "housing_accel": rng.standard_normal((n_records, n_samples)),
    }
    frames = [
        record_metadata(
            RecordingInfo(
                f"r{r}",
                f"crack_{10 * r:02d}",
                r,
                "simulation",
                crack_level=0.1 * r,
                speed_rpm=700.0,
                load_nm=200.0,
                snr_db=20.0,
            ),
            [0.0, 1.0],
        )
        for r in range(n_records // 2)
    ]
    meta = metadata_table(frames)
    return signals, meta


def test_write_and_load_round_trip(tmp_path):
    signals, meta = small_dataset()
    ds = write_dataset(
        tmp_path / "demo", signals, meta, 5120.0, units={"sun2_accel": "m/s^2"}, config={"a": 1}, seed=7
    )
    again = load(tmp_path / "demo")
    assert again.name == "demo" and again.fs_hz == 5120.0
    assert again.channels == ("sun2_accel", "housing_accel")
    np.testing.assert_array_equal(again.signals("housing_accel"), signals["housing_accel"])
    assert again.metadata.record_id.tolist() == list(range(6))
    assert again.records().shape == (6, 128)
    np.testing.assert_array_equal(again.records(["housing_accel"]), signals["housing_accel"])
    assert list(again.groups) == ["r0", "r0", "r1", "r1", "r2", "r2"]
    ds.verify()
    # by name under a datasets root (the environment variable: test_load_by_name_through_the_environment)
    assert load("demo", datasets_dir=tmp_path).n_records == 6
    # plain h5py / pyarrow / json read it without gearml
    with h5py.File(tmp_path / "demo" / SIGNALS_FILE) as h5:
        assert h5["sun2_accel"].shape == (6, 64) and h5["sun2_accel"].chunks == (1, 64)
        assert h5["sun2_accel"].compression == "gzip" and h5.attrs["fs_hz"] == 5120.0
        assert h5["sun2_accel"].attrs["unit"] == "m/s^2"
    manifest = json.loads((tmp_path / "demo" / "manifest.json").read_text())
    assert manifest["seed"] == 7 and manifest["config"] == {"a": 1}
    assert manifest["checksums"][METADATA_FILE] == sha256_file(tmp_path / "demo" / METADATA_FILE)
    assert pd.read_parquet(tmp_path / "demo" / METADATA_FILE).shape[0] == 6


def test_load_by_name_through_the_environment(tmp_path, monkeypatch):
    signals, meta = small_dataset()
    root = tmp_path / "store"
    write_dataset(root / "demo", signals, meta, 5120.0)
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # neither ./demo nor ./datasets/demo exists here
    monkeypatch.delenv("GEARML_DATASETS_DIR", raising=False)
    with pytest.raises(FileNotFoundError, match="'demo' not found"):
        load("demo")
    monkeypatch.setenv("GEARML_DATASETS_DIR", str(root))
    again = load("demo")
    assert again.path.resolve() == (root / "demo").resolve() and again.n_records == 6
    np.testing.assert_array_equal(again.signals("sun2_accel"), signals["sun2_accel"])
    # an explicit datasets_dir wins over the environment variable
    with pytest.raises(FileNotFoundError, match="'demo' not found"):
        load("demo", datasets_dir=elsewhere)


def test_corruption_and_bad_input_are_reported(tmp_path):
    signals, meta = small_dataset()
    write_dataset(tmp_path / "demo", signals, meta, 5120.0)
    with pytest.raises(FileExistsError):
        write_dataset(tmp_path / "demo", signals, meta, 5120.0)
    bad = {k: v.copy() for k, v in signals.items()}
    bad["sun2_accel"][3, 5] = np.inf
    with pytest.raises(ValueError, match=r"signals\['sun2_accel'\]: non-finite sample at record 3, sample 5"):
        write_dataset(tmp_path / "demo", bad, meta, 5120.0, overwrite=True)
    with pytest.raises(ValueError, match="fs_hz"):
        write_dataset(tmp_path / "other", signals, meta, -1.0)
    # the failed overwrite left the old dataset intact and no temporary folders behind
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo"]
    load(tmp_path / "demo").verify()
    with h5py.File(tmp_path / "demo" / SIGNALS_FILE, "r+") as h5:
        h5["sun2_accel"][0, 0] = 99.0
    with pytest.raises(ValueError, match="signals.h5: checksum"):
        load(tmp_path / "demo").verify()
    with pytest.raises(FileNotFoundError, match="'nope' not found: neither nope nor .* holds a manifest"):
        load("nope", datasets_dir=tmp_path)
    absent = tmp_path / "absent"  # an absolute path is one place, named once
    with pytest.raises(FileNotFoundError, match=f"not found: {absent} holds no manifest.json; datasets in"):
        load(absent, datasets_dir=tmp_path)


def test_summary_and_plot(tmp_path):
    signals, meta = small_dataset()
    ds = write_dataset(tmp_path / "demo", signals, meta, 5120.0)
    summary = ds.summary()
    assert summary[["label", "records", "recordings"]].values.tolist() == [
        ["crack_00", 2, 1],
        ["crack_10", 2, 1],
        ["crack_20", 2, 1],
    ]
    fig = ds.plot("housing_accel")
    assert (
        len(fig.axes) == 3
        and fig.axes[0].lines[0].get_ydata().tolist() == signals["housing_accel"][0].tolist()
    )


def test_add_noise_per_record_and_channel_reaches_the_snr():
    # rows of different power, one SNR per (record, channel): each row's noise is scaled to its own
    # mean square, so SNR_dB = 10 log10(mean(x²) / var(noise)) holds row by row
    rng = np.random.default_rng(3)
    t = np.arange(8192) / 5120.0
    amplitude = np.array([[1.0, 30.0], [0.01, 2.0], [5.0, 0.5]])[..., None]
    x = amplitude * np.sin(2 * np.pi * 160.0 * t) + 0.2 * amplitude  # 256 periods, DC offset counted
    np.testing.assert_allclose(signal_power(x), amplitude[..., 0] ** 2 * (0.5 + 0.04))
    snr = np.array([[0.0, 10.0], [20.0, -6.0], [30.0, np.inf]])
    for color in ("white", "pink", "brown"):
        noisy = add_noise(x, snr, color, rng)
        noise = noisy - x
        assert np.all(noise[2, 1] == 0.0)  # inf dB: that row untouched
        finite = np.isfinite(snr)
        measured = 10 * np.log10(signal_power(x)[finite] / np.var(noise, axis=-1)[finite])
        # white: the variance of 8192 samples scatters by sqrt(2/8192) = 1.6 % = 0.07 dB; pink and brown
        # are scaled to exactly unit variance per row
        np.testing.assert_allclose(measured, snr[finite], atol=0.3 if color == "white" else 1e-9)
    # a scalar SNR applies to every row; a 1-D signal is one row (the generator's whole recording)
    noise = add_noise(x, 15.0, "white", rng) - x
    np.testing.assert_allclose(10 * np.log10(signal_power(x) / noise.var(axis=-1)), 15.0, atol=0.3)
    one = x[0, 0]
    assert 10 * np.log10(np.mean(one**2) / np.var(add_noise(one, 5.0, "pink", rng) - one)) == pytest.approx(
        5.0
    )
    np.testing.assert_array_equal(add_noise(one, np.inf, "white", rng), one)


@pytest.mark.parametrize(
    "snr_db, color, message",
    [
        (float("nan"), "white", "snr_db must be a finite SNR in dB or \\+inf"),
        (-np.inf, "white", "snr_db must be a finite SNR in dB or \\+inf"),
        ([10.0, float("nan")], "white", "snr_db must be a finite SNR"),
        (10.0, "blue", r"color must be one of \['white', 'pink', 'brown'\], got 'blue'"),
        (10.0, "White", "color must be one of"),
        ([10.0, 20.0, 30.0], "white", r"snr_db of shape \(3,\) does not broadcast to the rows \(2,\)"),
    ],
)
def test_add_noise_refuses_bad_parameters(snr_db, color, message):
    with pytest.raises(ValueError, match=message):
        add_noise(np.ones((2, 16)), snr_db, color, np.random.default_rng(0))
