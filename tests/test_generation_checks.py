"""Dataset configs are checked before the first work unit, estimated and held to their limits, bounded
while parsed; a full disk or a broken work folder ends in one line and a rerun finishes or starts clean
(issue 28, item 5). Recordings are 0.1 s so the few simulations stay cheap."""

from __future__ import annotations

import errno
import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

import gearml.datasets.folders as folders
import gearml.datasets.generation as generation
import gearml.datasets.plan as plan
from gearml.cli import main
from gearml.datasets.budget import memory_budget
from gearml.datasets.config import config_from_dict, load_config, n_units, records_per_unit
from gearml.datasets.generation import run_generation
from gearml.datasets.plan import estimate_generation
from gearml.errors import DiskFullError, InputError, MemoryBudgetError

TINY = {
    "name": "tiny",
    "seed": 3,
    "grid": {"crack_levels": [0.0, 0.4], "loads_nm": [0], "snr_db": [20], "repeats": 2},
    "recording": {"duration_s": 0.1, "record_duration_s": 0.05, "transient_s": 0.02},
}


def tiny(**changes):
    data = json.loads(json.dumps(TINY))
    for section, value in changes.items():
        if isinstance(value, dict):
            data.setdefault(section, {}).update(value)
        else:
            data[section] = value
    return config_from_dict(data)


def generate(config, root, **kwargs):
    return run_generation(config, datasets_dir=root, workers=1, progress=False, **kwargs)


# --- every config error before the first work unit, naming the key ---------------------------------------


@pytest.mark.parametrize(
    "changes, message",
    [
        (
            {"recording": {"fs_hz": 1.0}},
            r"recording.record_duration_s=0.05 s at fs_hz=1 is shorter than one sample",
        ),
        (
            {"recording": {"fs_hz": 1.0, "duration_s": 4.0, "record_duration_s": 2.0}},
            r"config recording.fs_hz: fs_hz=1 Hz is below 2 x the highest mesh",
        ),
        (
            {"recording": {"channels": ["sun2_accel", "nope"]}},
            r"config recording.channels: \['nope'\] are not sensors",
        ),
        (
            {"simulation": {"substeps": 1}},
            r"config \[simulation\] substeps=1 is below 17, the fewest .* stable",
        ),
        (
            {"simulation": {"substeps": 100000}},
            r"takes 6.3e\+07 steps, more than the simulator's limit of 2e\+07",
        ),
        (
            {"recording": {"fs_hz": 5.12e9}},
            r"of memory, more than the run's memory budget",
        ),  # the records alone
        (
            {
                "grid": {"speeds_rpm": [1e6]},
                "simulation": {"allow_aliasing": True},
                "recording": {"duration_s": 2.0, "record_duration_s": 1.0},
            },
            r"config \(recording.fs_hz=5120, .* outside the range the simulator resolves",
        ),
        (
            {"recording": {"duration_s": float("inf")}},
            r"recording.duration_s must be a positive finite number, got inf",
        ),
        (
            {"recording": {"duration_s": float("nan")}},
            r"recording.duration_s must be a positive finite number, got nan",
        ),
        (
            {"recording": {"record_duration_s": 1.0}},
            r"recording.record_duration_s must be in \(0, duration_s=0.1\]",
        ),
        ({"recording": {"record_duration_s": 1e-9}}, r"shorter than one sample"),
        ({"recording": {"overlap": 1.0}}, r"recording.overlap must be a fraction in \[0, 1\), got 1.0"),
        (
            {"recording": {"transient_s": float("inf")}},
            r"recording.transient_s must be a finite number >= 0 s, got inf",
        ),
        ({"recording": {"channels": ["sun2_accel", "sun2_accel"]}}, r"recording.channels has duplicates"),
        ({"recording": {"channels": [1]}}, r"recording.channels must be a string, got 1"),
        (
            {"grid": {"snr_db": [float("-inf")]}},
            r"grid.snr_db must be SNRs in dB, finite and >= -100, or inf",
        ),
        ({"grid": {"snr_db": [-4000]}}, r"grid.snr_db must be SNRs in dB.*got -4000"),
        ({"grid": {"speeds_rpm": [float("inf")]}}, r"grid.speeds_rpm must be finite speeds > 0 rpm, got inf"),
        ({"grid": {"loads_nm": [float("nan")]}}, r"grid.loads_nm must be finite loads >= 0 N·m, got nan"),
        ({"grid": {"loads_nm": [-5]}}, r"grid.loads_nm must be finite loads >= 0 N·m, got -5.0"),
        ({"grid": {"repeats": 1.5}}, r"grid.repeats must be an integer, got 1.5"),
        (
            {"grid": {"crack_levels": [0.0, 0.9]}},
            r"config grid.crack_levels: crack_level 0.9 is a crack 8.48 mm deep",
        ),
        ({"design": "random", "n_points": 1.5}, r"n_points must be a whole number, got 1.5"),
        ({"n_points": 3}, r"n_points = 3 applies to design = 'random' only"),
        ({"name": 5}, r"name \(the dataset folder\) must be a string, got int"),
        ({"name": "../x"}, r"name \(the dataset folder\) '../x' starts with '.'"),
        ({"seed": -1}, r"seed must be a whole number >= 0, got -1"),
        (
            {"scatter": {"speed_fluctuation_hz": float("inf")}},
            r"scatter.speed_fluctuation_hz must be a positive finite",
        ),
        ({"scatter": {"random_phase": 3}}, r"scatter.random_phase must be true or false, got 3"),
        (
            {"simulation": {"fs_hz": 100.0}},
            r"\[simulation\] fs_hz is not taken from \[simulation\] \(set it as recording.fs_hz\)",
        ),
        ({"simulation": {"duration_s": 0.01}}, r"\[simulation\] duration_s is not taken from \[simulation\]"),
        ({"simulation": {"store_dofs": True}}, r"\[simulation\] store_dofs is not taken"),
        (
            {"simulation": {"sensor_direction_rad": float("nan")}},
            r"\[simulation\] sensor_direction_rad must be finite, got nan",
        ),
        (
            {"simulation": {"mesh_harmonics": 100}},
            r"config recording.fs_hz: .*\(100 x .* \[simulation\] allow_aliasing = true",
        ),
        (
            {"gearset": {"bogus_mass": 1.0}},
            r"config \[gearset\] \['bogus_mass'\]: paper preset: unknown parameters",
        ),
    ],
)
def test_every_config_error_is_found_before_the_first_unit_naming_the_key(
    tmp_path, monkeypatch, changes, message
):
    """Before: fs_hz 1, an unknown channel, substeps 1, fs_hz 5.12e9 (and more) failed inside work unit 0
    with a chained traceback and left a .partial folder no rerun finished."""
    monkeypatch.setattr(generation, "simulate_units", lambda *a: pytest.fail("a work unit ran"))
    with pytest.raises(InputError, match=message):
        generate(tiny(**changes), tmp_path)
    assert not list(tmp_path.iterdir())  # no .partial folder, nothing written


def test_a_config_error_on_the_command_line_is_one_line(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text('name = "c"\n[recording]\nchannels = ["sun2_accel", "tachometer"]\n')
    assert main(["dataset", "generate", str(path), "--datasets-dir", str(tmp_path / "d")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "gearml dataset: error: config recording.channels: ['tachometer'] are not sensors of the simulation; "
        "sensors: ['housing_accel', 'sun2_accel', 'sun2_torsional_accel']"
    ]
    assert not (tmp_path / "d").exists() or not list((tmp_path / "d").iterdir())


# --- estimate and limits ---------------------------------------------------------------------------------


def test_the_estimate_counts_what_is_generated(tmp_path):
    config = tiny(recording={"overlap": 0.5})
    estimate = estimate_generation(config, workers=1)
    assert (estimate.n_recordings, n_units(config)) == (4, 4)
    assert records_per_unit(config) == 3  # 512 samples, records of 256 with hop 128: 3 records
    report = generate(config, tmp_path)
    ds = report.dataset
    assert estimate.n_records == ds.n_records == 12 and estimate.n_samples == ds.n_samples == 256
    assert estimate.signal_bytes == ds.n_records * ds.n_samples * len(ds.channels) * 8
    assert (
        estimate.disk_bytes >= 2 * estimate.signal_bytes
        and estimate.memory_bytes >= 2 * estimate.signal_bytes
    )
    # the time: the stated per-recording and per-step costs over the units, on the workers
    steps = estimate.steps_per_recording
    assert estimate.time_s == pytest.approx(4 * (plan.SECONDS_PER_RECORDING + plan.SECONDS_PER_STEP * steps))
    assert estimate_generation(config, workers=2, steps_per_recording=steps).time_s == pytest.approx(
        estimate.time_s / 2
    )
    assert "4 recordings -> 12 records × 256 samples × 2 channel(s)" in estimate.describe()


def test_a_huge_grid_is_refused_at_once_from_its_list_lengths(tmp_path):
    """An 826-byte config of a 2.4-PB grid ran; now the product of the list lengths is refused in
    milliseconds, before any unit object or gear set is built."""
    levels = [round(i / 1e4, 4) for i in range(8000)]
    config = tiny(grid={"crack_levels": levels, "loads_nm": list(range(1000)), "repeats": 100})
    start = time.perf_counter()
    with pytest.raises(
        MemoryBudgetError, match=r"800000000 recordings -> 1600000000 records .* TiB of memory, more than"
    ):
        generate(config, tmp_path)
    assert time.perf_counter() - start < 5
    assert not list(tmp_path.iterdir())


def test_time_and_disk_limits_are_refused_unless_confirmed(tmp_path, monkeypatch):
    monkeypatch.setattr(plan, "MAX_ESTIMATED_HOURS", 1e-7)
    with pytest.raises(
        InputError, match=r"longer than the 1e-07 h a generation may take unasked; confirm with --allow-large"
    ):
        generate(tiny(), tmp_path)
    monkeypatch.setattr(plan, "MAX_ESTIMATED_HOURS", 2.0)
    monkeypatch.setattr(plan, "_free_disk_bytes", lambda folder: 1000)
    with pytest.raises(InputError, match=r"1e\+03 B are free on the disk of .*confirm with --allow-large"):
        generate(tiny(), tmp_path)
    assert not list(tmp_path.iterdir())
    with pytest.raises(
        MemoryBudgetError, match=r"dataset 'tiny': .* more than the run's memory budget of 1 MiB"
    ):
        generate(tiny(), tmp_path, budget=memory_budget(1 / 1024), allow_large=True)
    assert generate(tiny(), tmp_path, allow_large=True).dataset.n_records == 8  # confirmed: done


def test_a_datasets_folder_that_cannot_be_made_is_called_so_not_a_full_disk(tmp_path, monkeypatch):
    """--datasets-dir /proc/gd: the pseudo file system reports 0 B free, but what is wrong is that no
    folder can be made there; nothing is left behind in a writable parent."""
    monkeypatch.setattr(plan, "_free_disk_bytes", lambda folder: 0)
    with pytest.raises(InputError, match=r"1e\+03 B|0 B are free on the disk of"):
        generate(tiny(), tmp_path)  # writable: the disk is the problem
    assert not list(tmp_path.iterdir())
    if not os.path.isdir("/proc/self"):
        pytest.skip("no /proc file system here")
    with pytest.raises(InputError, match=r"--datasets-dir /proc/gearml_d: no folder can be made in /proc \("):
        generate(tiny(), Path("/proc/gearml_d"))


def test_the_command_prints_the_estimate_before_it_starts(tmp_path, capsys):
    path = tmp_path / "t.toml"
    path.write_text(
        'name = "t"\n[grid]\ncrack_levels = [0.0]\nloads_nm = [0]\nrepeats = 1\n'
        "[recording]\nduration_s = 0.1\nrecord_duration_s = 0.05\ntransient_s = 0.02\n"
    )
    assert (
        main(["dataset", "generate", str(path), "--datasets-dir", str(tmp_path / "d"), "--workers", "1"]) == 0
    )
    err = capsys.readouterr().err
    assert "dataset t: 1 recordings -> 2 records × 256 samples × 2 channel(s): 8 KiB of signals" in err
    assert "on 1 worker(s)" in err


# --- config files bounded while parsed -------------------------------------------------------------------

ALIAS_BOMB = "\n".join(
    ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    + [f"{x}: &{x} [{','.join([f'*{p}'] * 9)}]" for p, x in zip("abcdefgh", "bcdefghi", strict=True)]
)


@pytest.mark.parametrize(
    "name, text, message",
    [
        ("bomb.yaml", ALIAS_BOMB, r"bomb.yaml: line 2: YAML alias \(\*a\); a config spells every value out"),
        ("merge.yaml", "base: &b {repeats: 1}\ngrid:\n  <<: *b\n", r"line 3: YAML alias \(\*b\)"),
        ("deep.yaml", "name: " + "[" * 5000 + "]" * 5000, r"deep.yaml: line 1: nested deeper than 32 levels"),
        ("deep.toml", "a = " + "[" * 100 + "]" * 100, r"deep.toml: nested deeper than 32 levels"),
        (
            "huge.toml",
            'name = "' + "x" * (2**20) + '"',
            r"huge.toml: larger than 1024 KiB .*refused unparsed",
        ),
        ("huge.yaml", "grid:\n  crack_levels: [" + "0.0," * 300_000 + "]\n", r"larger than 1024 KiB"),
        ("bin.toml", b"\x00\xff\xfe name", r"bin.toml: not UTF-8 text"),
        (
            "tag.yaml",
            "name: !!python/object/apply:os.system ['echo x']\n",
            r"tag.yaml: invalid YAML \(ConstructorError",
        ),
        ("list.yaml", "- a\n- b\n", r"list.yaml: a config file holds a table of keys, got list"),
    ],
)
def test_config_files_are_bounded_while_parsing(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    start = time.perf_counter()
    with pytest.raises(InputError, match=message):
        load_config(path)
    assert time.perf_counter() - start < 5


def test_the_826_byte_alias_bomb_is_that_small_and_a_bom_is_fine(tmp_path):
    assert len(ALIAS_BOMB) < 830
    path = tmp_path / "bom.toml"
    path.write_bytes("\ufeffname = 'b'\nseed = 2\n".encode())
    assert load_config(path).seed == 2


# --- a full disk, a broken work folder: one line, and a rerun finishes or starts clean ----------------------


def no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_full_disk_while_storing_units_keeps_the_finished_ones_and_the_rerun_resumes(tmp_path, monkeypatch):
    reference = generate(tiny(), tmp_path / "ref").dataset
    saved = []
    real_savez = np.savez

    def savez_until_full(path, **payload):
        if len(saved) == 2:
            with open(path, "wb") as handle:  # the disk fills half-way through the third unit's file
                handle.write(b"PK\x03\x04 half a unit")
            no_space()
        saved.append(path)
        real_savez(path, **payload)

    monkeypatch.setattr(generation.np, "savez", savez_until_full)
    root = tmp_path / "d"
    with pytest.raises(
        DiskFullError, match=r"No space left on device while storing work unit 2; the 2 finished unit"
    ):
        generate(tiny(), root)
    (work,) = root.glob(".tiny.partial-*")
    assert sorted(p.name for p in (work / "units").iterdir()) == ["000000.npz", "000001.npz"]  # no half file
    assert not (root / "tiny").exists()
    monkeypatch.setattr(generation.np, "savez", real_savez)
    report = generate(tiny(), root)
    assert (report.n_resumed, report.n_computed) == (2, 2)
    np.testing.assert_array_equal(report.dataset.signals("sun2_accel"), reference.signals("sun2_accel"))
    assert sorted(p.name for p in root.iterdir()) == ["tiny"]


@pytest.mark.parametrize("point", ["signals", "metadata", "manifest"])
def test_a_full_disk_while_writing_the_dataset_leaves_nothing_that_looks_complete(
    tmp_path, monkeypatch, point
):
    """The final write on a full disk segfaulted inside h5py at exit; now signals.h5 is built in memory and
    written with plain writes, and every step's failure removes the temporary folder."""
    import gearml.datasets.store as store

    calls = []
    real_write = folders.write_bytes

    def write_until_full(path, data):
        calls.append(path.name)
        if point == path.stem or (point == "signals" and path.name == "signals.h5"):
            no_space()
        real_write(path, data)

    monkeypatch.setattr(store, "write_bytes", write_until_full)
    if point == "metadata":
        monkeypatch.setattr(store.pd.DataFrame, "to_parquet", no_space)
    root = tmp_path / "d"
    with pytest.raises(
        DiskFullError,
        match=r"No space left on device while writing the dataset .* its temporary folder was removed",
    ):
        generate(tiny(), root)
    names = sorted(p.name for p in root.iterdir())
    assert len(names) == 1 and names[0].startswith(".tiny.partial-")  # the units, nothing else
    monkeypatch.undo()
    report = generate(tiny(), root)  # the rerun only writes
    assert (
        report.n_resumed == 4
        and report.n_computed == 0
        and sorted(p.name for p in root.iterdir()) == ["tiny"]
    )
    report.dataset.verify()


def test_full_disk_on_the_command_line_is_one_line(tmp_path, monkeypatch, capsys):
    import gearml.datasets.store as store

    monkeypatch.setattr(store, "write_bytes", no_space)
    path = tmp_path / "t.toml"
    path.write_text(
        'name = "t"\n[grid]\ncrack_levels = [0.0]\nloads_nm = [0]\nrepeats = 1\n'
        "[recording]\nduration_s = 0.1\nrecord_duration_s = 0.05\n"
    )
    assert (
        main(
            [
                "dataset",
                "generate",
                str(path),
                "--datasets-dir",
                str(tmp_path / "d"),
                "--no-progress",
                "--workers",
                "1",
            ]
        )
        == 1
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device while writing the dataset" in err[0]
    assert "the 1 finished units stay in" in err[0]


@pytest.mark.parametrize("broken", ["work folder is a file", "units is a file", "units is a link"])
def test_a_broken_work_folder_starts_clean(tmp_path, broken):
    """Before: 'Not a directory' / 'File exists' on every rerun; now the rerun starts clean (a link is
    removed, its target untouched)."""
    config = tiny()
    root = tmp_path / "d"
    root.mkdir()
    work = root / f".tiny.partial-{config.config_hash()[:16]}"
    target = tmp_path / "elsewhere"
    target.mkdir()
    if broken == "work folder is a file":
        work.write_text("junk")
    else:
        work.mkdir()
        if broken == "units is a file":
            (work / "units").write_text("junk")
        else:
            (work / "units").symlink_to(target)
    assert generate(config, root).n_computed == 4
    assert sorted(p.name for p in root.iterdir()) == ["tiny"] and not list(target.iterdir())


def test_a_nan_unit_is_recomputed_and_stale_work_folders_of_the_name_go(tmp_path):
    config = tiny()
    root = tmp_path / "d"
    work = root / f".tiny.partial-{config.config_hash()[:16]}" / "units"
    work.mkdir(parents=True)
    nan = np.full((2, 256), np.nan)
    info = {
        "index": 0,
        "speed_actual_rpm": 700.0,
        "contact_loss_fraction": 0.0,
        "sim_wall_s": 0,
        "sim_cpu_s": 0,
        "stats": {},
    }
    np.savez(
        work / "000000.npz",
        records__sun2_accel=nan,
        records__housing_accel=nan,
        start_s=np.zeros(2),
        info=np.array(json.dumps(info)),
    )
    (root / ".tiny.partial-0123456789abcdef").mkdir()  # another config's, left by an earlier failure
    report = generate(config, root)
    assert (report.n_resumed, report.n_computed) == (0, 4)
    assert np.isfinite(report.dataset.signals("sun2_accel")).all()
    assert sorted(p.name for p in root.iterdir()) == ["tiny"]  # no rerun could finish the stale one
