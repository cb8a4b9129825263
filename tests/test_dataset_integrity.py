"""`gearml dataset info` checks what it can cheaply and says what only --verify can tell; a full disk or
Ctrl-C while a dataset is written leaves nothing that looks complete; hostile paths and manifests on
`gearml dataset import` are one line (issue 28, item 5 and the hostile-user pass)."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal

import h5py
import numpy as np
import pytest

import gearml.datasets.importing as importing
import gearml.datasets.store as store
from gearml.cli import main
from gearml.datasets import import_recordings, load, write_dataset
from gearml.datasets.metadata import RecordingInfo, metadata_table, record_metadata
from gearml.errors import DiskFullError, InputError, StoreError

FS = 1000.0
PATTERN = {"label_pattern": r"(?P<label>[hb])_", "label_map": {"h": "healthy", "b": "broken"}}
CLI_PATTERN = ["--pattern", r"(?P<label>[hb])_", "--label-map", "h=healthy,b=broken"]


def recordings(folder, n=6000, seed=0):
    rng = np.random.default_rng(seed)
    folder.mkdir(exist_ok=True)
    for cls in "hb":
        np.savez(folder / f"{cls}_1.npz", fs_hz=FS, x=rng.standard_normal(n), y=rng.standard_normal(n))
    return folder


@pytest.fixture
def dataset(tmp_path):
    return import_recordings(
        recordings(tmp_path / "recs"), "rig", **PATTERN, record_samples=1000, datasets_dir=tmp_path / "d"
    )


def info(capsys, ds, *extra):
    code = main(["dataset", "info", str(ds.path), *extra])
    captured = capsys.readouterr()
    return code, captured.out, captured.err.strip().splitlines()


# --- dataset info ------------------------------------------------------------------------------------------


def test_info_says_what_it_checked_and_what_only_verify_can_tell(dataset, capsys):
    code, out, err = info(capsys, dataset)
    assert code == 0 and not err
    assert "checked: the files, the size of signals.h5, the size of metadata.parquet, the checksum of " in out
    assert "not checked: the samples inside signals.h5 (--verify recomputes its checksum)" in out
    code, out, _ = info(capsys, dataset, "--verify")
    assert code == 0 and "the checksums of both data files: ok" in out and "not checked" not in out


def flip(path, where):
    data = bytearray(path.read_bytes())
    data[int(len(data) * where)] ^= 0x01
    path.write_bytes(bytes(data))


@pytest.mark.parametrize(
    "damage, message",
    [
        ("truncate signals", r"signals.h5: \d+ bytes, the manifest says \d+ \(the file was truncated"),
        ("truncate metadata", r"metadata.parquet: unreadable \(ArrowInvalid"),
        ("flip metadata", r"metadata.parquet: checksum differs from the manifest's"),
        ("signals header", r"signals.h5: (damaged|not a readable HDF5 file)"),
        ("no signals", r"signals.h5: missing \(the dataset is incomplete\)"),
        (
            "n_samples",
            r"signals.h5: channel 'x' is float64 \(12, 1000\), the manifest says float64 \(12, 5\)",
        ),
        ("manifest list", r"manifest.json: holds a list, not a gearml manifest"),
        ("manifest channels", r"manifest.json: channels is not a non-empty list of names"),
        ("manifest fs", r"manifest.json: fs_hz 'fast' is not a positive finite rate"),
        (
            "manifest checksums",
            r"manifest.json: checksums names files other than signals.h5 and metadata.parquet",
        ),
    ],
)
def test_info_without_verify_finds_damage_it_can_see_cheaply(dataset, capsys, damage, message):
    """Before: a truncated or bit-flipped signals.h5 was 'fine' without --verify."""
    path = dataset.path
    manifest = json.loads((path / "manifest.json").read_text())
    if damage == "truncate signals":
        (path / "signals.h5").write_bytes((path / "signals.h5").read_bytes()[:-100])
    elif damage == "truncate metadata":
        (path / "metadata.parquet").write_bytes((path / "metadata.parquet").read_bytes()[:-1])
    elif damage == "flip metadata":
        flip(path / "metadata.parquet", 0.5)
    elif damage == "signals header":
        flip(path / "signals.h5", 0.001)  # the superblock or the root group's header
    elif damage == "no signals":
        (path / "signals.h5").unlink()
    else:
        if damage == "n_samples":
            manifest["n_samples"] = 5
        elif damage == "manifest list":
            manifest = [manifest]
        elif damage == "manifest channels":
            manifest["channels"] = "xy"
        elif damage == "manifest fs":
            manifest["fs_hz"] = "fast"
        else:
            manifest["checksums"]["../../etc/passwd"] = "0" * 64
        (path / "manifest.json").write_text(json.dumps(manifest))
    code, _, err = info(capsys, dataset)
    assert code == 1 and len(err) == 1, err
    assert err[0].startswith("gearml dataset: error: ") and __import__("re").search(message, err[0]), err[0]


def test_a_bit_flip_inside_a_chunk_is_a_read_error_and_verify_names_it(dataset, capsys):
    """Only --verify (or reading) sees it; the chunks' Fletcher-32 checksums make the read an error,
    never other numbers."""
    with h5py.File(dataset.path / "signals.h5", "r") as h5:
        offset = h5["x"].id.get_chunk_info(5).byte_offset  # the chunk of record 5 of channel x
    data = bytearray((dataset.path / "signals.h5").read_bytes())
    data[offset + 100] ^= 0x04
    (dataset.path / "signals.h5").write_bytes(bytes(data))
    code, out, _ = info(capsys, dataset)
    assert code == 0 and "not checked: the samples inside signals.h5 (--verify" in out
    code, _, err = info(capsys, dataset, "--verify")
    assert code == 1 and "signals.h5: checksum" in err[0] and "differs from manifest" in err[0]
    with pytest.raises(StoreError, match=r"signals.h5: channel 'x' cannot be read \(.*\): damaged bytes"):
        load(dataset.path).signals("x")
    load(dataset.path).signals("y")  # the other channel's chunks are intact


# --- writing: a full disk, Ctrl-C ---------------------------------------------------------------------------


def tiny_dataset(path, value, overwrite=False):
    meta = metadata_table([record_metadata(RecordingInfo("r0", "healthy", 0, "recording"), [0.0, 1.0])])
    return write_dataset(path, {"x": np.full((2, 8), value)}, meta, FS, overwrite=overwrite)


@pytest.mark.parametrize("point", ["signals.h5", "metadata.parquet", "manifest.json"])
def test_a_full_disk_while_replacing_a_dataset_keeps_the_old_one(tmp_path, monkeypatch, point):
    root = tmp_path / "d"
    tiny_dataset(root / "rig", 1.0)
    real_write = store.write_bytes

    def full_at(path, data):
        if path.name == point:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        real_write(path, data)

    monkeypatch.setattr(store, "write_bytes", full_at)
    if point == "metadata.parquet":
        monkeypatch.setattr(store.pd.DataFrame, "to_parquet", lambda *a, **k: full_at(tmp_path / point, b""))
    with pytest.raises(DiskFullError, match=r"rig: No space left on device while writing the dataset"):
        tiny_dataset(root / "rig", 2.0, overwrite=True)
    assert isinstance(DiskFullError("x"), OSError)  # an OSError too, for code that catches those
    assert sorted(os.listdir(root)) == ["rig"] and load(root / "rig").signals("x")[0, 0] == 1.0


def test_ctrl_c_during_an_import_stops_at_the_next_file_and_writes_nothing(tmp_path, monkeypatch):
    real_read = importing.read_recording
    calls = []

    def read_then_interrupt(*args, **kwargs):
        calls.append(args[0])
        rec = real_read(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C while the first file is read
        return rec

    monkeypatch.setattr(importing, "read_recording", read_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        import_recordings(
            recordings(tmp_path / "recs"), "rig", **PATTERN, record_samples=500, datasets_dir=tmp_path / "d"
        )
    assert len(calls) == 1 and not (tmp_path / "d").exists()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler is given back


def test_ctrl_c_while_the_dataset_is_written_removes_the_temporary_folder(tmp_path, monkeypatch):
    real_write = store.write_bytes

    def write_then_interrupt(path, data):
        real_write(path, data)
        if path.name == "signals.h5":
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(store, "write_bytes", write_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        tiny_dataset(tmp_path / "d" / "rig", 1.0)
    assert os.listdir(tmp_path / "d") == []


# --- hostile paths and manifests on import -------------------------------------------------------------


def run_import(capsys, *args):
    code = main(["dataset", "import", *map(str, args)])
    return code, capsys.readouterr().err.strip().splitlines()


def test_a_file_given_alone_that_links_out_of_its_folder_is_refused(tmp_path, capsys):
    """The folder and glob forms refused such a link; the file given alone was followed (here to
    /etc/passwd, whose first characters the parse error echoed)."""
    folder = tmp_path / "recs"
    folder.mkdir()
    (folder / "h_1.csv").symlink_to("/etc/passwd")
    code, err = run_import(
        capsys, folder / "h_1.csv", "--name", "x", *CLI_PATTERN, "--datasets-dir", tmp_path / "d"
    )
    assert code == 1 and err == [
        f"gearml dataset: error: {folder / 'h_1.csv'} resolves to /etc/passwd, outside {folder}: recordings "
        f"must lie inside {folder}; copy or link the folder itself"
    ]
    (folder / "loop.csv").symlink_to(folder / "loop.csv")
    code, err = run_import(capsys, folder / "loop.csv", "--name", "x", *CLI_PATTERN)
    assert code == 1 and "a symbolic link that leads nowhere (a loop or a missing target)" in err[0]
    os.mkfifo(folder / "h_2.csv")  # a pipe: reading it would wait for a writer forever
    code, err = run_import(capsys, folder / "h_2.csv", "--name", "x", *CLI_PATTERN, "--fs-hz", 1000)
    assert code == 1 and "h_2.csv: not a regular file (a folder, a pipe or a device)" in err[0]


@pytest.mark.parametrize(
    "rows, extra, message",
    [
        ("h_1.npz,healthy,,1e30", {}, r"line 2: run '1e30' is not an integer in \[0, 1000000000\]"),
        ("h_1.npz,healthy,-5,0", {}, r"line 2: speed_rpm -5 is not a finite number >= 0"),
        ("h_1.npz,healthy,inf,0", {}, r"line 2: speed_rpm inf is not a finite number >= 0"),
        (
            "h_1.npz,healthy,,0\nb_1.npz,healthy,,0",
            {"damage_level": "0,1"},
            r"label 'healthy' has several damage_level",
        ),
        (
            "h_1.npz,healthy,,0\nb_1.npz,broken,,0",
            {"damage_level": "1,1"},
            r"labels \['broken', 'healthy'\] share damage_level 1",
        ),
        (
            "h_1.npz,healthy,,0\nb_1.npz,broken,,0",
            {"damage_level": "1,0", "order": ["healthy", "broken"]},
            r"damage_level 'healthy'=1, 'broken'=0 contradicts label_order",
        ),
    ],
)
def test_manifest_values_are_checked_row_by_row(tmp_path, rows, extra, message):
    folder = recordings(tmp_path / "recs")
    lines = rows.split("\n")
    if "damage_level" in extra:
        levels = extra["damage_level"].split(",")
        text = "file,label,speed_rpm,run,damage_level\n" + "".join(
            f"{r},{lv}\n" for r, lv in zip(lines, levels, strict=True)
        )
    else:
        text = "file,label,speed_rpm,run\n" + "".join(f"{r}\n" for r in lines)
    (folder / "m.csv").write_text(text)
    with pytest.raises(InputError, match=message):
        import_recordings(
            None, "m", manifest=folder / "m.csv", record_samples=500, label_order=extra.get("order"),
            datasets_dir=tmp_path / "d",
        )  # fmt: skip


def test_a_manifest_that_is_a_folder_or_lists_one_is_refused(tmp_path):
    folder = recordings(tmp_path / "recs")
    (folder / "m.csv").write_text("file,label\n.,healthy\n")
    with pytest.raises(InputError, match=r"recs: not a regular file \(a folder, a pipe or a device\)"):
        import_recordings(
            None, "m", manifest=folder / "m.csv", record_samples=500, datasets_dir=tmp_path / "d"
        )
    big = folder / "big.csv"
    with open(big, "wb") as handle:
        handle.truncate(importing_max_manifest() + 1)
    with pytest.raises(InputError, match=r"big.csv: larger than 16 MiB"):
        import_recordings(None, "m", manifest=big, record_samples=500, datasets_dir=tmp_path / "d")
    assert not (tmp_path / "d").exists()
    os.mkfifo(folder / "pipe.csv")  # the manifest itself a pipe: refused as such, not "not found"
    with pytest.raises(InputError, match=r"pipe.csv: not a regular file \(a folder, a pipe or a device\)"):
        import_recordings(None, "m", manifest=folder / "pipe.csv", record_samples=500)


def importing_max_manifest():
    from gearml.datasets.labels import MAX_MANIFEST_BYTES

    return MAX_MANIFEST_BYTES


def test_the_datasets_folder_must_be_a_folder(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    folder = recordings(tmp_path / "recs")
    for where in (tmp_path / "afile", tmp_path / "afile" / "sub"):
        code, err = run_import(
            capsys, folder, "--name", "x", *CLI_PATTERN, "--datasets-dir", where, "--record-samples", 500
        )
        assert code == 1 and err == [
            f"gearml dataset: error: {tmp_path / 'afile'}: a file, not a folder; the datasets folder must "
            "be a folder (--datasets-dir)"
        ]
    shutil.rmtree(folder)


def test_a_vibration_channel_named_as_the_tachometer_is_refused(tmp_path):
    """``--tachometer-channel x`` on noise was imported as asked, and every order feature would have read
    a shaft speed from it; a pulse train (two levels, one pulse every 20 ms) is taken."""
    folder = recordings(tmp_path / "recs")
    with pytest.raises(InputError, match=r"b_1.npz: tachometer_channel 'x': tachometer pulses are irregular"):
        import_recordings(folder, "t", **PATTERN, record_samples=1000, tachometer_channel="x",
                          datasets_dir=tmp_path / "d")  # fmt: skip
    assert not (tmp_path / "d" / "t").exists()
    pulses = 5.0 * ((np.arange(6000) % 20) < 5)  # 50 pulses per second at 1000 Hz
    noise = np.random.default_rng(1).standard_normal(6000)
    for cls in "hb":
        np.savez(folder / f"{cls}_1.npz", fs_hz=FS, x=noise, y=pulses)
    ds = import_recordings(folder, "t", **PATTERN, record_samples=1000, tachometer_channel="y",
                           datasets_dir=tmp_path / "d")  # fmt: skip
    assert ds.tachometer_channel == "y" and ds.n_records == 12
