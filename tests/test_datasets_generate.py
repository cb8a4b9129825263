"""Simulated sweeps with the real simulator: labels, shapes, determinism, parallel/Dask, cache, kill + resume.

Durations are short (0.3 s recordings cut into 0.15 s records of 768 samples) to stay within the test budget.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gearml.datasets import load
from gearml.datasets.config import config_from_dict
from gearml.datasets.generation import WorkUnitError, run_generation
from gearml.errors import GearmlError, InputError

FS = 5120.0
SMALL = {
    "name": "small",
    "seed": 11,
    "grid": {"crack_levels": [0.0, 0.5], "loads_nm": [0, 1000], "snr_db": [20], "repeats": 1},
    "recording": {"fs_hz": FS, "duration_s": 0.3, "record_duration_s": 0.15, "transient_s": 0.05},
    "scatter": {"speed_std_fraction": 0.01, "tolerance_fraction": 0.01, "random_phase": True},
}


def small_config(**changes):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in SMALL.items()}
    for key, value in changes.items():
        if isinstance(value, dict):
            data[key] = {**data.get(key, {}), **value}
        else:
            data[key] = value
    return config_from_dict(data)


def write_toml(path: Path, cfg_dict: dict) -> Path:
    lines = [f'name = "{cfg_dict["name"]}"', f"seed = {cfg_dict['seed']}"]
    for section in ("grid", "recording", "scatter"):
        lines.append(f"[{section}]")
        for key, value in cfg_dict[section].items():
            lines.append(f"{key} = {str(value).lower() if isinstance(value, bool) else value}")
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    root = tmp_path_factory.mktemp("reference")
    report = run_generation(small_config(), datasets_dir=root, workers=1, progress=False)
    return report


def assert_same_data(a, b):
    assert a.channels == b.channels
    for channel in a.channels:
        np.testing.assert_array_equal(a.signals(channel), b.signals(channel))
    pd.testing.assert_frame_equal(a.metadata, b.metadata)
    assert a.manifest["checksums"] == b.manifest["checksums"]


def test_small_grid_loads_back_labelled(reference):
    ds = load(reference.dataset.path)
    assert not reference.cache_hit and reference.n_computed == 4
    assert ds.fs_hz == FS and ds.channels == ("sun2_accel", "housing_accel")
    # 4 recordings (2 cracks x 2 loads) of 0.3 s, each cut into 2 records of 0.15 s = 768 samples
    assert ds.signals("sun2_accel").shape == (8, 768)
    assert ds.records().shape == (8, 2 * 768)
    meta = ds.metadata
    assert meta.groupby("recording_id").size().tolist() == [2, 2, 2, 2]
    assert meta.start_s.tolist() == [0.0, 0.15] * 4
    assert set(zip(meta.label, meta.damage_level, meta.crack_level, strict=True)) == {
        ("crack_00", 0, 0.0),
        ("crack_50", 1, 0.5),
    }
    assert sorted(meta.load_nm.unique()) == [0.0, 1000.0]
    assert (meta.snr_db == 20.0).all() and (meta.source == "simulation").all()
    # speed scatter: 1 % std, clipped at 3 sigma, differs between recordings
    actual = meta.drop_duplicates("recording_id").speed_actual_rpm.to_numpy()
    assert np.all(np.abs(actual / 700.0 - 1) <= 0.03) and len(set(actual)) == 4
    assert ds.manifest["seed"] == 11 and ds.manifest["config"]["grid"]["repeats"] == 1
    ds.verify()
    # the records of one recording are consecutive pieces of one signal: not equal, similar level
    x = ds.signals("sun2_accel")
    assert not np.array_equal(x[0], x[1])
    assert np.all(np.isfinite(x)) and np.std(x) > 0


def test_same_seed_is_bit_identical_other_seed_differs_and_cache_hit(reference, tmp_path):
    again = run_generation(small_config(), datasets_dir=tmp_path, workers=1, progress=False)
    assert_same_data(reference.dataset, again.dataset)
    hit = run_generation(
        small_config(description="same data"), datasets_dir=tmp_path, workers=1, progress=False
    )
    assert hit.cache_hit and hit.n_computed == 0
    other = run_generation(
        small_config(name="other", seed=12), datasets_dir=tmp_path, workers=1, progress=False
    )
    assert not np.array_equal(other.dataset.signals("sun2_accel"), again.dataset.signals("sun2_accel"))
    # another config under an existing name is refused; the existing dataset stays intact
    with pytest.raises(FileExistsError, match="another config"):
        run_generation(small_config(seed=99), datasets_dir=tmp_path, workers=1, progress=False)
    assert_same_data(reference.dataset, load("small", datasets_dir=tmp_path))


def test_noise_is_added_at_the_configured_snr(tmp_path):
    # same seed and unit index: same speed, tolerances and phase, so noisy - clean is the noise alone
    one = {"crack_levels": [0.3], "loads_nm": [600]}
    clean = run_generation(
        small_config(name="clean", grid={**one, "snr_db": [math.inf]}),
        datasets_dir=tmp_path,
        workers=1,
        progress=False,
    ).dataset
    noisy = run_generation(
        small_config(name="noisy", grid={**one, "snr_db": [10.0], "noise_colors": ["pink"]}),
        datasets_dir=tmp_path,
        workers=1,
        progress=False,
    ).dataset
    white = run_generation(
        small_config(name="white", grid={**one, "snr_db": [0.0], "noise_colors": ["white"]}),
        datasets_dir=tmp_path,
        workers=1,
        progress=False,
    ).dataset
    assert noisy.metadata.noise_color.eq("pink").all() and np.isinf(clean.metadata.snr_db).all()
    assert white.metadata.snr_db.eq(0.0).all() and white.metadata.noise_color.eq("white").all()
    for channel in clean.channels:
        s, n = clean.signals(channel).ravel(), noisy.signals(channel).ravel() - clean.signals(channel).ravel()
        assert 10 * np.log10(np.mean(s**2) / np.var(n)) == pytest.approx(10.0, abs=0.3)
        # every record has its labelled SNR (P_signal = mean(x²) of the record, as add_noise defines
        # it; the two records' powers differ by ~2 dB here, so recording-level noise would miss by ~1 dB);
        # white noise of 768 samples scatters by sqrt(2/768) = 5 % = 0.22 dB (sigma)
        s, n = clean.signals(channel), white.signals(channel) - clean.signals(channel)
        measured = 10 * np.log10(np.mean(s**2, axis=1) / np.var(n, axis=1))
        np.testing.assert_allclose(measured, white.metadata.snr_db.to_numpy(), atol=0.75)  # 3.4 sigma


def test_worker_threads_and_dask_give_the_same_bits(reference, tmp_path):
    from distributed import LocalCluster

    from gearml.physics import kernels

    # local workers are threads: they run side by side only because the compiled loop releases the GIL
    assert kernels.multistep.targetoptions["nogil"]
    threads = run_generation(
        small_config(), datasets_dir=tmp_path / "threads", workers=2, batch_size=1, progress=False
    )
    assert threads.n_computed == 4
    assert_same_data(reference.dataset, threads.dataset)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dask = run_generation(
            small_config(),
            datasets_dir=tmp_path / "dask",
            scheduler=cluster.scheduler_address,
            progress=False,
        )
    assert dask.n_computed == 4
    assert_same_data(reference.dataset, dask.dataset)


def test_killed_generation_resumes_to_the_same_result(reference, tmp_path):
    # 32 recordings: 4 batches of 8 (DEFAULT_BATCH_SIZE) in one process, so the kill lands between batches
    cfg_dict = {**SMALL, "grid": {**SMALL["grid"], "loads_nm": [0, 200, 600, 1000], "repeats": 4}}
    config_path = write_toml(tmp_path / "kill.toml", cfg_dict)
    root = tmp_path / "datasets"
    cmd = [
        sys.executable,
        "-m",
        "gearml",
        "dataset",
        "generate",
        str(config_path),
        "--datasets-dir",
        str(root),
        "--workers",
        "1",
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={**os.environ})
    deadline = time.monotonic() + 90
    units_dir = None
    while time.monotonic() < deadline and proc.poll() is None:
        found = list(root.glob(".small.partial-*/units/[0-9]*.npz"))
        if len(found) >= 2:
            units_dir = found[0].parent
            os.kill(proc.pid, signal.SIGKILL)
            break
        time.sleep(0.01)
    proc.wait(timeout=30)
    assert units_dir is not None, f"generation ended before it could be killed: {proc.stderr.read().decode()}"
    finished = sorted(p.name for p in units_dir.glob("[0-9]*.npz"))
    assert 2 <= len(finished) < 32
    assert not (root / "small").exists()  # nothing half-written under the dataset's name

    # a damaged unit file (e.g. a full disk) is recomputed, not trusted
    damaged = units_dir / finished[0]
    damaged.write_bytes(damaged.read_bytes()[:100])

    resumed = run_generation(config_path, datasets_dir=root, workers=1, progress=False)
    assert resumed.n_resumed == len(finished) - 1 and resumed.n_computed == 32 - resumed.n_resumed
    uninterrupted = run_generation(config_path, datasets_dir=tmp_path / "straight", workers=1, progress=False)
    assert_same_data(uninterrupted.dataset, resumed.dataset)
    assert not list(root.glob(".small.partial-*"))  # the work folder is gone once the dataset is complete
    assert resumed.dataset.n_records == 64


def test_bad_overrides_and_failing_units_name_the_key(tmp_path):
    with pytest.raises(ValueError, match=r"\[gearset\] \['bogus_mass'\].*bogus_mass"):
        run_generation(
            small_config(gearset={"bogus_mass": 1.0}), datasets_dir=tmp_path, workers=1, progress=False
        )
    with pytest.raises(ValueError, match=r"\[simulation\] \['fs'\]"):
        run_generation(small_config(simulation={"fs": 1.0}), datasets_dir=tmp_path, workers=1, progress=False)
    one = {"crack_levels": [0.0], "loads_nm": [0]}
    bad_channel = small_config(grid=one, recording={"channels": ["sun2_accel", "tachometer"]})
    with pytest.raises(
        InputError, match=r"config recording.channels: \['tachometer'\] are not sensors of the simulation"
    ):
        run_generation(bad_channel, datasets_dir=tmp_path, workers=1, progress=False)
    assert not list(tmp_path.iterdir())  # found before the first unit: no .partial folder


def test_a_unit_failing_in_the_physics_is_one_line_and_leaves_no_empty_work_folder(tmp_path, monkeypatch):
    import gearml.datasets.generation as generation
    from gearml.physics.simulate import SimulationDivergedError

    def diverges(runs, return_exceptions=False):
        return [SimulationDivergedError("simulation diverged at t = 0.0006 s") for _ in runs]

    monkeypatch.setattr("gearml.physics.simulate.simulate_batch", diverges)
    with pytest.raises(WorkUnitError, match=r"work unit 0 \(sim00000_c00.*diverged.*a rerun of the same"):
        run_generation(small_config(), datasets_dir=tmp_path, workers=1, progress=False)
    assert isinstance(WorkUnitError("x"), GearmlError)  # the command line prints one line
    assert not list(tmp_path.iterdir())  # no unit finished: nothing to resume, nothing left
    assert generation.WorkUnitError is WorkUnitError


def test_ensure_reuses_an_up_to_date_dataset(reference, tmp_path, monkeypatch):
    from gearml.datasets import ensure

    monkeypatch.chdir(tmp_path)
    (tmp_path / "experiments" / "datasets").mkdir(parents=True)
    write_toml(tmp_path / "experiments" / "datasets" / "small.toml", SMALL)
    root = reference.dataset.path.parent
    before = reference.dataset.manifest["checksums"]
    ds = ensure("small", datasets_dir=root)  # same config as the reference: a cache hit, nothing simulated
    assert ds.manifest["checksums"] == before and ds.n_records == 8
    with pytest.raises(FileNotFoundError, match="'absent' not found"):
        ensure("absent", datasets_dir=root)


# --- issue 12: bad input is refused before any work, Ctrl-C is one line ----------------------------------


def test_crack_level_the_physics_refuses_fails_the_config_check_before_any_work(tmp_path, capsys):
    from gearml.cli import main

    deep = small_config(grid={"crack_levels": [0.0, 0.9]})
    with pytest.raises(
        ValueError, match=r"config grid.crack_levels: crack_level 0\.9 is a crack 8\.48 mm deep"
    ):
        run_generation(deep, datasets_dir=tmp_path, workers=1, progress=False)
    assert not list(tmp_path.iterdir())  # no .partial folder, nothing simulated
    config_path = write_toml(
        tmp_path / "deep.toml", {**SMALL, "grid": {**SMALL["grid"], "crack_levels": [0.0, 0.9]}}
    )
    code = main(
        ["dataset", "generate", str(config_path), "--datasets-dir", str(tmp_path / "d"), "--no-progress"]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1 and "leaves no material in a tooth section" in err[0]
    assert not (tmp_path / "d").exists() or not list((tmp_path / "d").iterdir())


def test_zero_workers_and_an_unreachable_scheduler_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match=r"workers must be a whole number >= 1 .*got 0"):
        run_generation(small_config(), datasets_dir=tmp_path, workers=0, progress=False)
    start = time.monotonic()
    with pytest.raises(
        ValueError, match=r"cannot reach the Dask scheduler 'tcp://127\.0\.0\.1:9' within 5 s"
    ):
        run_generation(small_config(), datasets_dir=tmp_path, scheduler="tcp://127.0.0.1:9", progress=False)
    assert time.monotonic() - start < 15
    assert not list(tmp_path.glob(".small.partial-*"))  # refused before the work folder exists


def test_ctrl_c_prints_one_line_and_keeps_the_resumable_work_folder(tmp_path):
    cfg_dict = {**SMALL, "grid": {**SMALL["grid"], "loads_nm": [0, 200, 600, 1000], "repeats": 4}}
    config_path = write_toml(tmp_path / "intr.toml", cfg_dict)
    root = tmp_path / "datasets"
    cmd = [sys.executable, "-m", "gearml", "dataset", "generate", str(config_path)]
    cmd += ["--datasets-dir", str(root), "--workers", "2", "--no-progress"]
    # a terminal's Ctrl-C: SIGINT to the whole process group (the command and its workers)
    # SIGINT back to its default in the child: a shell's background job (`pytest &`, CI wrappers) starts
    # with SIGINT ignored, and a process that inherits SIG_IGN never sees Ctrl-C
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 90
    interrupted = False
    while time.monotonic() < deadline and proc.poll() is None:
        if list(root.glob(".small.partial-*/units/[0-9]*.npz")):
            os.killpg(proc.pid, signal.SIGINT)
            interrupted = True
            break
        time.sleep(0.01)
    _, stderr = proc.communicate(timeout=60)
    assert interrupted, "the generation finished before its first unit was seen"
    lines = [line for line in stderr.decode().splitlines() if line.strip()]
    assert proc.returncode == 130, stderr.decode()
    assert lines == ["gearml dataset: interrupted"], lines  # no worker tracebacks
    partial = list(root.glob(".small.partial-*"))
    assert len(partial) == 1 and not (root / "small").exists()
    resumed = run_generation(config_path, datasets_dir=root, workers=1, progress=False)
    assert resumed.n_resumed >= 1
    straight = run_generation(config_path, datasets_dir=tmp_path / "straight", workers=1, progress=False)
    assert_same_data(straight.dataset, resumed.dataset)
