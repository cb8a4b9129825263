"""Zip archives of whitespace-separated text with a tachometer column (the PHM 2009 gearbox format), a
manifest with speeds in Hz, categorical loads and runs, and the real PHM 2009 folder when present."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from gearml.datasets import import_recordings, load, read_recording
from gearml.errors import InputError

CHANNELS = ["input_accel", "output_accel", "tach"]
FS = 2000.0
ORDER = ["healthy", "chipped", "broken"]


def phm_text(table: np.ndarray) -> str:
    """The PHM 2009 layout: leading blanks, columns of '%.7e', Windows line ends, no header."""
    return "".join("  " + "  ".join(f"{v: .7e}" for v in row) + "\r\n" for row in table)


def phm_table(n=1000, speed_hz=30.0, amplitude=1.0, seed=0):
    """Input accel (mesh tone), output accel (noise), tach (10 pulses per rev of a 5 V square wave)."""
    t = np.arange(n) / FS
    rng = np.random.default_rng(seed)
    tach = np.where((t * speed_hz * 10) % 1.0 < 0.3, 5.0, 0.0)
    return np.column_stack(
        [amplitude * np.sin(2 * np.pi * 32 * speed_hz * t / 10), 0.01 * rng.standard_normal(n), tach]
    )


def write_zip(path: Path, members: dict[str, str | bytes]) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, text in members.items():
            archive.writestr(name, text)
    return path


def as_parsed(table: np.ndarray) -> np.ndarray:
    """What a reader must return: the decimal strings written, parsed (not the unrounded floats)."""
    return np.vectorize(lambda v: float(f"{v: .7e}"))(table)


def phm_folder(tmp_path: Path) -> tuple[Path, dict[str, np.ndarray]]:
    """Six archives 'spur <case>_<speed>hz_<High|Low>_1.zip' with a manifest (speed in Hz, load class)."""
    folder = tmp_path / "phm like"
    folder.mkdir()
    tables = {}
    lines = ["file,label,speed_hz,load,run"]
    for case, label in ((1, "healthy"), (2, "chipped"), (4, "broken")):
        for speed, load_class in ((30, "High"), (50, "Low")):
            stem = f"spur {case}_{speed}hz_{load_class}_1"
            tables[stem] = phm_table(speed_hz=speed, amplitude=case, seed=case * speed)
            write_zip(folder / f"{stem}.zip", {f"{stem}.txt": phm_text(tables[stem])})
            lines.append(f"{stem}.zip,{label},{speed},{load_class.lower()},1")
    (folder / "manifest.csv").write_text("\n".join(lines) + "\n")
    return folder, tables


def test_zip_of_whitespace_text_reads_the_phm_layout(tmp_path):
    table = phm_table()
    path = write_zip(tmp_path / "spur 1_30hz_High_1.zip", {"spur 1_30hz_High_1.txt": phm_text(table)})
    rec = read_recording(path, fs_hz=FS, channel_names=CHANNELS, tachometer_channel="tach")
    assert rec.channels == tuple(CHANNELS) and rec.tachometer_channel == "tach"
    assert rec.recording_id == "spur 1_30hz_High_1" and rec.n_samples == 1000
    expected = as_parsed(table)
    for i, name in enumerate(CHANNELS):
        np.testing.assert_array_equal(rec.signals[name], expected[:, i])
    # without names the columns are ch0..ch2; a subset keeps the tachometer only if it is chosen
    assert read_recording(path, fs_hz=FS).channels == ("ch0", "ch1", "ch2")
    assert read_recording(path, fs_hz=FS, channel_names=CHANNELS, channels=[0, "tach"]).channels == (
        "input_accel",
        "tach",
    )
    with pytest.raises(InputError, match="tachometer_channel 'tach' is not among the channels"):
        read_recording(path, fs_hz=FS, channel_names=CHANNELS, channels=[0], tachometer_channel="tach")
    with pytest.raises(InputError, match=r"3 column\(s\) but 2 channel_names"):
        read_recording(path, fs_hz=FS, channel_names=CHANNELS[:2])
    with pytest.raises(InputError, match="the file holds no sampling rate"):
        read_recording(path, channel_names=CHANNELS)


def test_import_with_manifest_speed_hz_load_class_run_and_tachometer(tmp_path):
    folder, tables = phm_folder(tmp_path)
    ds = import_recordings(
        folder,
        "phm like",
        manifest="manifest.csv",  # relative: looked up in the recordings' folder
        channel_names=CHANNELS,
        tachometer_channel="tach",
        fs_hz=FS,
        record_samples=400,
        label_order=ORDER,
        units="V",
        datasets_dir=tmp_path / "datasets",
    )
    again = load("phm like", datasets_dir=tmp_path / "datasets")
    assert again.tachometer_channel == "tach" and again.manifest["tachometer_channel"] == "tach"
    assert again.channels == tuple(CHANNELS) and again.units == {c: "V" for c in CHANNELS}
    meta = again.metadata
    # 1000 samples -> 2 records of 400 per recording, 6 recordings
    assert len(meta) == 12 and meta.recording_id.nunique() == 6
    assert meta.groupby("label").damage_level.first().to_dict() == {"healthy": 0, "chipped": 1, "broken": 2}
    assert sorted(meta.speed_rpm.unique()) == [1800.0, 3000.0]
    assert sorted(meta.load_class.unique()) == ["high", "low"]
    assert set(meta.run) == {1} and meta.load_nm.isna().all() and meta.load_percent.isna().all()
    assert meta.file.iloc[0].endswith(".zip") and " " in meta.recording_id.iloc[0]
    # the tachometer is a channel like the others: record 1 of 'spur 4_50hz_Low_1' is rows 400..799
    row = meta.index[(meta.recording_id == "spur 4_50hz_Low_1") & (meta.segment_index == 1)][0]
    expected = as_parsed(tables["spur 4_50hz_Low_1"])[400:800]
    for i, name in enumerate(CHANNELS):
        np.testing.assert_array_equal(again.signals(name)[row], expected[:, i])
    assert ds.manifest["config"]["label_order"] == ORDER


def test_cli_imports_the_phm_layout(tmp_path, capsys):
    from gearml.cli import main

    folder, _ = phm_folder(tmp_path)
    root = tmp_path / "datasets"
    args = ["dataset", "import", str(folder), "--name", "phm", "--datasets-dir", str(root)]
    args += ["--manifest", str(folder / "manifest.csv"), "--label-order", ",".join(ORDER)]
    args += ["--channel-names", ",".join(CHANNELS), "--tachometer-channel", "tach", "--fs-hz", str(FS)]
    assert main(args + ["--record-samples", "500"]) == 0
    assert (
        "phm: 12 records × 500 samples at 2000 Hz from 6 recordings, tachometer tach"
        in capsys.readouterr().out
    )
    assert main(["dataset", "info", "phm", "--datasets-dir", str(root)]) == 0
    assert "tach [recorder units] (tachometer)" in capsys.readouterr().out


def good_lines(n=50):
    return phm_text(phm_table(n)).splitlines(keepends=True)


@pytest.mark.parametrize(
    "members, message",
    [
        (
            {"readme.md": "x"},
            r"no text member \(.txt, .csv, .dat, .tsv, .asc\) in the archive; members: \['readme.md'\]",
        ),
        (
            {"a.txt": "".join(good_lines()), "b.txt": "".join(good_lines())},
            r"2 text members \['a.txt', 'b.txt'\]",
        ),
        ({"../up.txt": "".join(good_lines())}, r"member '../up.txt' contains '..'; refusing the archive"),
        ({"/etc/abs.txt": "".join(good_lines())}, r"member '/etc/abs.txt' is an absolute path"),
        (
            {"a.txt": "".join(good_lines()[:9]) + "  1.0  2.0\r\n"},
            r"member 'a.txt': line 10: 2 fields, expected 3",
        ),
        ({"a.txt": "".join(good_lines()[:4]) + " 1 2 3 4\n" + "".join(good_lines()[4:])}, "line 5: 4 fields"),
        (
            {"a.txt": "".join(good_lines()[:6]) + " 1 NaN 3\n"},
            r"line 7, column 2: 'NaN' is not a finite number",
        ),
        ({"a.txt": "".join(good_lines()[:6]) + " 1 2 -inf\n"}, r"line 7, column 3: '-inf' is not a finite"),
        ({"a.txt": "".join(good_lines()[:2]) + " 1 2,5 3\n"}, r"line 3, column 2: '2,5' is not a number"),
        (
            {"a.txt": "".join(good_lines())[:-20]},
            r"line 50: 2 fields, expected 3 \(the file is truncated\?\)",
        ),
        ({"a.txt": ""}, r"member 'a.txt': empty file"),
        ({"a.txt": b"\xff\xfe binary"}, r"member 'a.txt': line 1: not UTF-8 text"),
    ],
)
def test_bad_archives_name_the_file_and_line(tmp_path, members, message):
    path = write_zip(tmp_path / "spur 2_35hz_Low_1.zip", members)
    with pytest.raises(InputError, match=r"spur 2_35hz_Low_1.zip: .*" + message):
        read_recording(path, fs_hz=FS, channel_names=CHANNELS)


def test_truncated_corrupt_and_symlinked_archives(tmp_path):
    good = write_zip(tmp_path / "good.zip", {"a.txt": phm_text(phm_table(2000))})
    data = good.read_bytes()
    (tmp_path / "cut.zip").write_bytes(data[: len(data) // 2])  # the central directory is gone
    with pytest.raises(InputError, match=r"cut.zip: unreadable or truncated zip archive \(BadZipFile"):
        read_recording(tmp_path / "cut.zip", fs_hz=FS)
    corrupt = bytearray(data)
    corrupt[200:260] = bytes(60)  # inside the deflated member: fails to inflate or its CRC check
    (tmp_path / "corrupt.zip").write_bytes(bytes(corrupt))
    with pytest.raises(InputError, match=r"corrupt.zip: unreadable or truncated zip archive"):
        read_recording(tmp_path / "corrupt.zip", fs_hz=FS)
    link = zipfile.ZipInfo("a.txt")
    link.external_attr = 0o120777 << 16  # a symbolic link to a file outside the archive
    with zipfile.ZipFile(tmp_path / "link.zip", "w") as archive:
        archive.writestr(link, "/etc/passwd")
    with pytest.raises(InputError, match="link.zip: archive member 'a.txt' is a symbolic link"):
        read_recording(tmp_path / "link.zip", fs_hz=FS)
    # nothing was ever extracted next to the archives
    assert sorted(p.name for p in tmp_path.iterdir()) == ["corrupt.zip", "cut.zip", "good.zip", "link.zip"]


def test_manifest_errors_are_caught_before_reading(tmp_path, monkeypatch):
    folder, _ = phm_folder(tmp_path)
    import gearml.datasets.importing as importing

    def no_reading(*args, **kwargs):
        raise AssertionError("a recording was read before the manifest was checked")

    monkeypatch.setattr(importing, "read_recording", no_reading)
    kwargs = dict(channel_names=CHANNELS, fs_hz=FS, record_samples=100, datasets_dir=tmp_path / "ds")
    manifest = folder / "manifest.csv"
    text = manifest.read_text()

    def attempt(new_text, **extra):
        manifest.write_text(new_text)
        import_recordings(folder, "x", manifest="manifest.csv", **{"label_order": ORDER, **kwargs, **extra})

    with pytest.raises(InputError, match=r"manifest.csv line 2: load '200' is a number; .* load_nm"):
        attempt(text.replace(",high,", ",200,", 1))
    with pytest.raises(InputError, match=r"manifest.csv line 3: speed_hz 'fast' is not a number"):
        attempt(text.replace(",50,", ",fast,", 1))
    with pytest.raises(InputError, match=r"manifest.csv line 2: run '1.5' is not an integer in \[0, 10+\]"):
        attempt(text.replace(",1\n", ",1.5\n", 1))
    with pytest.raises(FileNotFoundError, match=r"manifest.csv lists 1 recording\(s\) that do not exist"):
        attempt(text.replace("spur 1_30hz_High_1.zip", "spur 9_30hz_High_1.zip"))
    with pytest.raises(InputError, match=r"files listed more than once: \['spur 1_30hz_High_1.zip'\]"):
        attempt(text.replace("spur 1_50hz_Low_1.zip", "spur 1_30hz_High_1.zip"))
    with pytest.raises(InputError, match=r"label_order \['healthy', 'broken'\] misses labels \['chipped'\]"):
        attempt(text, label_order=["healthy", "broken"])
    with pytest.raises(InputError, match=r"labels \['healthy', 'chipped', 'broken'\]: give label_order"):
        attempt(text, label_order=None)
    with pytest.raises(InputError, match="tachometer_channel 'tacho' is not one of channel_names"):
        attempt(text, tachometer_channel="tacho")
    with pytest.raises(InputError, match=r"unknown columns \['torque'\]"):
        attempt(text.replace("run\n", "run,torque\n", 1))


def test_real_phm09_folder(phm09_dir, tmp_path):
    """The shared subset: 30 archives of 4 s at 66,666.67 Hz, 3 labels, 5 speeds, 2 load classes."""
    ds = import_recordings(
        phm09_dir,
        "phm09",
        manifest="manifest.csv",
        channel_names=CHANNELS,
        tachometer_channel="tach",
        fs_hz=66666.67,
        record_samples=66663,  # 266,655-266,656 rows: 4 records of 1.0 s per recording
        max_records_per_recording=1,  # keeps the test light; every file is still read and checked
        label_order=ORDER,
        units="V",
        datasets_dir=tmp_path,
    )
    meta = ds.metadata
    assert meta.recording_id.nunique() == 30 and len(meta) == 30
    assert ds.channels == tuple(CHANNELS) and ds.tachometer_channel == "tach"
    levels = meta.groupby("label").damage_level.first().sort_values()
    assert list(levels.index) == ORDER and list(levels) == [0, 1, 2]
    assert meta.groupby("label").size().to_dict() == {"healthy": 10, "chipped": 10, "broken": 10}
    assert sorted(meta.speed_rpm.unique()) == [1800.0, 2100.0, 2400.0, 2700.0, 3000.0]
    assert sorted(meta.load_class.unique()) == ["high", "low"]
    # the tachometer swings between ~0 V and ~5 V; the accelerometers are centred
    tach = ds.signals("tach")
    assert np.all(tach.max(axis=1) > 4.0) and np.all(tach.min(axis=1) < 1.0)
    assert np.all(np.abs(ds.signals("input_accel").mean(axis=1)) < 0.1)
