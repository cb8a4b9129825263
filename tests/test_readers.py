"""Readers (CSV, gzip, npy/npz, mat, wav), segmentation and import of recordings into the dataset format."""

from __future__ import annotations

import gzip
import json
import os
import re
import struct
import tracemalloc
import zipfile
import zlib

import h5py
import numpy as np
import pandas as pd
import pytest
import scipy.io
import scipy.io.wavfile

import gearml.datasets.readers as readers
from gearml.datasets import (
    SPECTRAQUEST_ASSUMED_FS_HZ,
    import_recordings,
    import_spectraquest,
    load,
    read_recording,
    segment,
    segment_starts,
)
from gearml.datasets.budget import memory_budget
from gearml.errors import InputError

FS = 1000.0


def sine_channels(n=4000, fs=FS):
    t = np.arange(n) / fs
    return {"a": np.sin(2 * np.pi * 50 * t), "b": 0.5 * np.cos(2 * np.pi * 120 * t) + 0.25}


@pytest.fixture
def channels():
    return sine_channels()


def write_csv(path, chans, header=True, time=False, sep=","):
    frame = pd.DataFrame(chans)
    if time:
        frame.insert(0, "time_s", np.arange(len(frame)) / FS)
    text = frame.to_csv(index=False, header=header, sep=sep, float_format="%.17g")
    if str(path).endswith(".gz"):
        with gzip.open(path, "wt") as handle:
            handle.write(text)
    else:
        path.write_text(text)
    return path


@pytest.mark.parametrize("header", [True, False])
@pytest.mark.parametrize("suffix", [".csv", ".csv.gz"])
def test_csv_with_and_without_header_and_gzip(tmp_path, channels, header, suffix):
    path = write_csv(tmp_path / f"rec{suffix}", channels, header=header)
    rec = read_recording(path, fs_hz=FS)
    names = ("a", "b") if header else ("ch0", "ch1")
    assert rec.channels == names
    np.testing.assert_array_equal(rec.signals[names[1]], channels["b"])
    assert rec.fs_hz == FS and rec.recording_id == "rec"
    # channel choice by name or index keeps only that channel
    only = read_recording(path, fs_hz=FS, channels=[1])
    assert only.channels == (names[1],)


def test_csv_semicolon_and_time_column_gives_fs(tmp_path, channels):
    path = write_csv(tmp_path / "t.csv", channels, time=True, sep=";")
    rec = read_recording(path)
    assert rec.fs_hz == pytest.approx(FS, rel=1e-9)
    assert rec.channels == ("a", "b")
    with pytest.raises(ValueError, match="file says fs"):
        read_recording(path, fs_hz=2 * FS)


def test_npy_npz_mat_wav_round_trip(tmp_path, channels):
    stacked = np.column_stack([channels["a"], channels["b"]])
    np.save(tmp_path / "x.npy", stacked)
    rec = read_recording(tmp_path / "x.npy", fs_hz=FS)
    np.testing.assert_array_equal(rec.signals["ch1"], channels["b"])

    np.savez(tmp_path / "x.npz", fs=FS, **channels)
    rec = read_recording(tmp_path / "x.npz")
    assert rec.fs_hz == FS and rec.channels == ("a", "b")
    np.testing.assert_array_equal(rec.signals["a"], channels["a"])

    scipy.io.savemat(tmp_path / "x.mat", {"Fs": FS, "accel": stacked})
    rec = read_recording(tmp_path / "x.mat")
    assert rec.fs_hz == FS and rec.channels == ("accel_0", "accel_1")
    np.testing.assert_allclose(rec.signals["accel_1"], channels["b"])

    pcm = np.round(stacked * 2**14).astype(np.int16)
    scipy.io.wavfile.write(tmp_path / "x.wav", int(FS), pcm)
    # int16 PCM holds counts: one count is 2**-14 of the signal's unit here, and that is what is given
    rec = read_recording(tmp_path / "x.wav", sample_scale=2**-14)
    assert rec.fs_hz == FS
    np.testing.assert_allclose(rec.signals["ch0"], channels["a"], atol=2**-15)
    np.testing.assert_array_equal(
        read_recording(tmp_path / "x.wav", sample_scale=1).signals["ch1"], pcm[:, 1]
    )


def test_bad_files_name_the_file(tmp_path, channels):
    path = write_csv(tmp_path / "trunc.csv.gz", channels)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="trunc.csv.gz.*truncated"):
        read_recording(path, fs_hz=FS)

    bad = dict(channels)
    bad["b"] = bad["b"].copy()
    bad["b"][1234] = np.nan
    np.savez(tmp_path / "nan.npz", fs=FS, **bad)
    with pytest.raises(
        ValueError, match=r"nan.npz: channel 'b' has 1 NaN/inf samples \(first at sample 1234\)"
    ):
        read_recording(tmp_path / "nan.npz")

    (tmp_path / "junk.npy").write_bytes(b"not a numpy file")
    with pytest.raises(ValueError, match="junk.npy: unreadable"):
        read_recording(tmp_path / "junk.npy", fs_hz=FS)
    (tmp_path / "junk.mat").write_bytes(b"garbage" * 20)
    with pytest.raises(ValueError, match="junk.mat: unreadable"):
        read_recording(tmp_path / "junk.mat")
    (tmp_path / "text.csv").write_text("a,b\n1,2\n3,oops\n")
    with pytest.raises(ValueError, match=r"text.csv: line 3, column 'b': 'oops' is not a number"):
        read_recording(tmp_path / "text.csv", fs_hz=FS)
    np.save(tmp_path / "nofs.npy", channels["a"])
    with pytest.raises(ValueError, match="nofs.npy: the file holds no sampling rate"):
        read_recording(tmp_path / "nofs.npy")
    with pytest.raises(ValueError, match="channel 'zz' not found"):
        read_recording(
            tmp_path / "x.npz" if (tmp_path / "x.npz").exists() else tmp_path / "nofs.npy",
            fs_hz=FS,
            channels=["zz"],
        )


def _truncate(path, fraction=0.5):
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])
    return path


def _bad_file(tmp_path, kind, channels):
    """One broken or inconsistent recording per kind (the rows of the docs' bad-input table)."""
    stacked = np.column_stack([channels["a"], channels["b"]])
    if kind == "truncated_npz":
        np.savez(tmp_path / "r.npz", fs=FS, **channels)
        return _truncate(tmp_path / "r.npz"), {}
    if kind == "truncated_npy":
        np.save(tmp_path / "r.npy", stacked)
        return _truncate(tmp_path / "r.npy"), {"fs_hz": FS}
    if kind in ("truncated_wav", "junk_wav", "wav_rate"):
        scipy.io.wavfile.write(tmp_path / "r.wav", int(FS), np.round(stacked * 2**14).astype(np.int16))
        if kind == "truncated_wav":
            return _truncate(tmp_path / "r.wav", 0.01), {}
        if kind == "junk_wav":
            (tmp_path / "r.wav").write_bytes(b"RIFF" + b"\0" * 40)
        return tmp_path / "r.wav", {"fs_hz": 2 * FS} if kind == "wav_rate" else {}
    if kind == "npz_rate":
        np.savez(tmp_path / "r.npz", fs=FS, **channels)
        return tmp_path / "r.npz", {"fs_hz": 1001.0}
    if kind == "pickled_npz":
        np.savez(tmp_path / "r.npz", fs=FS, a=np.array([{"x": 1}], dtype=object), b=channels["b"])
        return tmp_path / "r.npz", {}
    texts = {
        "empty": "",
        "blank": "\n\n  \n",
        "header_only": "a,b\n",
        "nan_csv": "a,b\n1,2\n3,nan\n",
        "inf_txt": "1 2\n3 4\n-Inf 5\n",
        "ragged_csv": "a,b\n1,2\n3\n",
        "long_row": "1;2\n3;4;5\n",
        "time_not_uniform": "time_s,a\n0,1\n0.001,2\n0.005,3\n",
        "time_decreasing": "t,a\n0,1\n-0.001,2\n",
    }
    suffix = ".txt" if kind == "inf_txt" else ".csv"
    (tmp_path / f"r{suffix}").write_text(texts[kind])
    return tmp_path / f"r{suffix}", {} if kind.startswith("time") else {"fs_hz": FS}


@pytest.mark.parametrize(
    "kind, message",
    [
        ("truncated_npz", r"r.npz: unreadable or truncated .npz file"),
        ("truncated_npy", r"r.npy: unreadable or truncated .npy file"),
        ("truncated_wav", r"r.wav: unreadable or truncated WAV file"),
        ("junk_wav", r"r.wav: unreadable or truncated WAV file"),
        ("pickled_npz", r"r.npz: unreadable or truncated .npz file .*allow_pickle"),
        ("wav_rate", r"r.wav: the file says fs = 1000 Hz but fs_hz=2000 was given"),
        ("npz_rate", r"r.npz: the file says fs = 1000 Hz but fs_hz=1001 was given"),
        ("empty", r"r.csv: empty file"),
        ("blank", r"r.csv: empty file"),
        ("header_only", r"r.csv: no samples \(a header line only\)"),
        ("nan_csv", r"r.csv: line 3, column 'b': 'nan' is not a finite number"),
        ("inf_txt", r"r.txt: line 3, column 1: '-Inf' is not a finite number"),
        ("ragged_csv", r"r.csv: line 3: 1 fields, expected 2 \(the file is truncated\?\)"),
        ("long_row", r"r.csv: line 2: 3 fields, expected 2"),
        ("time_not_uniform", r"r.csv: time column 'time_s' is not uniformly increasing"),
        ("time_decreasing", r"r.csv: time column 't' is not uniformly increasing"),
    ],
)
def test_corrupt_truncated_non_finite_and_inconsistent_files(tmp_path, channels, kind, message):
    path, kwargs = _bad_file(tmp_path, kind, channels)
    with pytest.raises(ValueError, match=message):
        read_recording(path, **kwargs)


@pytest.mark.parametrize("fs_hz", [0, -5000.0, float("nan"), float("inf"), "fast"])
def test_sampling_rate_must_be_positive_and_finite(tmp_path, channels, fs_hz):
    path = write_csv(tmp_path / "rec.csv", channels)
    with pytest.raises(ValueError, match="fs_hz must be a positive finite sampling rate in Hz"):
        read_recording(path, fs_hz=fs_hz)
    with pytest.raises(ValueError, match="fs_hz must be a positive finite sampling rate in Hz"):
        import_recordings(path, "x", label_pattern="(?P<label>rec)", fs_hz=fs_hz, datasets_dir=tmp_path / "d")
    assert not (tmp_path / "d").exists()


def test_segmentation_counts_as_the_paper():
    # 36 s at 5120 Hz into 2 s records: 18 records of 10240 samples
    fs = 5120
    signal = np.arange(36 * fs, dtype=float)
    records, starts = segment(signal, 2 * fs)
    assert records.shape == (18, 10240)
    np.testing.assert_array_equal(records[:, 0], np.arange(18) * 10240)
    # 50 % overlap: hop 5120 -> (36 - 2) / 1 + 1 = 35 records; each row is a contiguous slice
    records, starts = segment(signal, 2 * fs, overlap=0.5)
    assert records.shape == (35, 10240)
    np.testing.assert_array_equal(records[7], signal[7 * 5120 : 7 * 5120 + 10240])
    assert segment_starts(10, 4).tolist() == [0, 4]  # remainder dropped
    with pytest.raises(ValueError, match="short.wav.*shorter than one record"):
        segment_starts(100, 101, name="short.wav")
    with pytest.raises(ValueError, match="overlap"):
        segment_starts(100, 10, overlap=1.0)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"record_samples": 0}, "record_samples must be an integer >= 1"),
        ({"record_samples": -4}, "record_samples must be an integer >= 1"),
        ({"record_samples": 2.5}, "record_samples must be an integer >= 1"),
        ({"n_samples": -1}, "n_samples must be an integer >= 0"),
        ({"overlap": -0.1}, r"overlap must be a fraction in \[0, 1\)"),
        ({"overlap": float("nan")}, r"overlap must be a fraction in \[0, 1\)"),
        ({"max_records": 0}, "max_records must be an integer >= 1 or None"),
    ],
)
def test_segmentation_refuses_bad_parameters(kwargs, message):
    args = {"n_samples": 100, "record_samples": 10, **kwargs}
    with pytest.raises(ValueError, match=f"rec.wav: {message}"):
        segment_starts(name="rec.wav", **args)
    if "n_samples" not in kwargs:  # through segment(), as the readers call it
        with pytest.raises(ValueError, match=message):
            segment(np.zeros(100), args["record_samples"], args.get("overlap", 0.0), args.get("max_records"))


def test_segmentation_edge_counts():
    # whole numbers given as floats are accepted; hop = round(4 * (1 - 0.5)) = 2 -> starts 0, 2, 4, 6
    assert segment_starts(10.0, 4.0, overlap=0.5).tolist() == [0, 2, 4, 6]
    assert segment_starts(10, 4, overlap=0.5, max_records=2).tolist() == [0, 2]
    assert segment_starts(4, 4).tolist() == [0]  # exactly one record
    assert segment_starts(10, 1).tolist() == list(range(10))


def make_labelled_files(tmp_path, fs=FS):
    rng = np.random.default_rng(0)
    folder = tmp_path / "recs"
    folder.mkdir()
    for cls, scale in (("h", 1.0), ("b", 3.0)):
        for load_pct in (0, 50):
            chans = {"x": scale * rng.standard_normal(2500), "y": rng.standard_normal(2500)}
            np.savez(folder / f"{cls}_load{load_pct}.npz", fs_hz=fs, **chans)
    return folder


def test_import_by_pattern_keeps_recording_ids(tmp_path):
    folder = make_labelled_files(tmp_path)
    ds = import_recordings(
        folder,
        "pat",
        label_pattern=r"^(?P<label>[hb])_load(?P<load_percent>\d+)",
        label_map={"h": "healthy", "b": "broken"},
        record_samples=1000,
        overlap=0.5,
        datasets_dir=tmp_path / "datasets",
    )
    # 2500 samples, records of 1000 with hop 500: starts 0, 500, 1000, 1500 -> 4 per file, 4 files
    assert ds.signals("x").shape == (16, 1000)
    assert ds.fs_hz == FS and ds.channels == ("x", "y")
    meta = ds.metadata
    assert meta.groupby("recording_id").size().to_dict() == {
        "b_load0": 4,
        "b_load50": 4,
        "h_load0": 4,
        "h_load50": 4,
    }
    assert set(zip(meta.label, meta.damage_level, strict=True)) == {("healthy", 0), ("broken", 1)}
    assert sorted(meta.load_percent.unique()) == [0.0, 50.0]
    # the record rows are the source samples: record 1 of b_load0 starts at sample 500
    src = np.load(folder / "b_load0.npz")["x"]
    row = meta.index[(meta.recording_id == "b_load0") & (meta.segment_index == 1)][0]
    np.testing.assert_array_equal(ds.signals("x")[row], src[500:1500])
    assert ds.records().shape == (16, 2000)
    np.testing.assert_array_equal(ds.records()[:, 1000:], ds.signals("y"))


def test_import_by_manifest_and_errors(tmp_path):
    folder = make_labelled_files(tmp_path)
    manifest = tmp_path / "labels.csv"
    manifest.write_text(
        "file,label,load_nm\nrecs/h_load0.npz,new,0\nrecs/b_load0.npz,broken,200\nrecs/b_load50.npz,pitted,200\n"
    )
    ds = import_recordings(
        None,
        "man",
        manifest=manifest,
        label_order=["new", "pitted", "broken"],
        record_duration_s=1.0,
        datasets_dir=tmp_path / "datasets",
    )
    assert ds.metadata.groupby("label").damage_level.first().to_dict() == {"new": 0, "pitted": 1, "broken": 2}
    assert ds.signals("x").shape == (6, 1000)
    assert ds.metadata.load_nm.tolist() == [0.0] * 2 + [200.0] * 4

    root = tmp_path / "datasets"
    with pytest.raises(ValueError, match=r"label_pattern '\^nomatch\(\?P<label>x\)' matches no file name"):
        import_recordings(
            folder, "bad", label_pattern=r"^nomatch(?P<label>x)", record_samples=100, datasets_dir=root
        )
    with pytest.raises(
        ValueError, match=r"b_load0.npz\[x\]: recording of 2500 samples is shorter than one record of 3000"
    ):
        import_recordings(
            folder,
            "bad",
            label_pattern=r"(?P<label>[hb])_",
            label_order=["h", "b"],
            record_samples=3000,
            datasets_dir=root,
        )
    np.savez(folder / "h_load99.npz", fs_hz=2 * FS, x=np.zeros(3000), y=np.zeros(3000))
    with pytest.raises(ValueError, match="h_load99.npz: sampling rate 2000 Hz differs from 1000 Hz"):
        import_recordings(
            folder,
            "bad",
            label_pattern=r"(?P<label>[hb])_",
            label_order=["h", "b"],
            record_samples=100,
            datasets_dir=root,
        )
    assert not (root / "bad").exists()
    bad_manifest = tmp_path / "bad.csv"
    bad_manifest.write_text("file,label,colour\nrecs/h_load0.npz,new,red\n")
    with pytest.raises(ValueError, match=r"bad.csv: unknown columns \['colour'\]"):
        import_recordings(None, "bad", manifest=bad_manifest, record_samples=100, datasets_dir=root)
    # an existing dataset is never replaced silently, and stays loadable after a failed import
    with pytest.raises(FileExistsError):
        import_recordings(
            None,
            "man",
            manifest=manifest,
            record_duration_s=1.0,
            datasets_dir=root,
            label_order=["new", "pitted", "broken"],
        )
    with pytest.raises(ValueError):
        import_recordings(
            folder,
            "man",
            label_pattern=r"(?P<label>[hb])_",
            label_order=["h", "b"],
            record_samples=3000,
            datasets_dir=root,
            overwrite=True,
        )
    assert load("man", datasets_dir=root).signals("x").shape == (6, 1000)


def test_spectraquest_import(spectraquest_dir, tmp_path):
    ds = import_spectraquest(
        spectraquest_dir, datasets_dir=tmp_path, max_records_per_recording=3, channels=["a1"]
    )
    assert ds.fs_hz == SPECTRAQUEST_ASSUMED_FS_HZ
    assert ds.channels == ("a1",)
    meta = ds.metadata
    assert len(meta) == 10 * 3
    assert set(meta.label) == {"healthy", "broken"}
    assert meta.groupby("label").damage_level.first().to_dict() == {"healthy": 0, "broken": 1}
    assert sorted(meta.load_percent.unique()) == [0, 20, 40, 60, 80]
    assert set(meta.speed_rpm) == {1800.0}
    assert meta.crack_level.isna().all()
    # first record of h30hz0 = its first 10240 samples of a1
    raw = pd.read_csv(spectraquest_dir / "h30hz0.csv.gz", nrows=10240)["a1"].to_numpy()
    row = meta.index[(meta.recording_id == "h30hz0") & (meta.segment_index == 0)][0]
    np.testing.assert_array_equal(ds.signals("a1")[row], raw)
    # the README's observation: broken has lower a1 RMS than healthy at every load
    rms = pd.Series(np.sqrt((ds.signals("a1") ** 2).mean(axis=1)))
    by = rms.groupby([meta.label, meta.load_percent]).mean().unstack(0)
    assert (by["broken"] < by["healthy"]).all()


def test_cli_import_and_info(tmp_path, capsys):
    from gearml.cli import main

    folder = make_labelled_files(tmp_path)
    root = str(tmp_path / "datasets")
    args = [
        "dataset",
        "import",
        str(folder),
        "--name",
        "cli",
        "--datasets-dir",
        root,
        "--record-samples",
        "1000",
    ]
    pattern = ["--pattern", r"(?P<label>[hb])_load(?P<load_percent>\d+)", "--label-map", "h=healthy,b=broken"]
    assert main(args + pattern) == 0
    assert "cli: 8 records × 1000 samples at 1000 Hz from 4 recordings" in capsys.readouterr().out
    assert main(["dataset", "info", "cli", "--datasets-dir", root, "--verify"]) == 0
    out = capsys.readouterr().out
    assert "8 records × 1000 samples, fs = 1000 Hz" in out and "broken" in out
    assert "the checksums of both data files: ok" in out
    args[args.index("cli")] = "cli2"
    assert main(args + ["--pattern", r"(?P<label>zz)"]) == 1  # commands raise, the CLI prints one line
    err = capsys.readouterr().err
    assert err.startswith("gearml dataset: error: label_pattern") and "matches no file name" in err
    assert err.count("\n") == 1


def test_cli_import_reuses_only_the_same_request(tmp_path, capsys):
    from gearml.cli import main

    folder = make_labelled_files(tmp_path)
    root = str(tmp_path / "datasets")
    args = ["dataset", "import", str(folder), "--name", "cli", "--datasets-dir", root, "--record-samples"]
    pattern = ["--pattern", r"(?P<label>[hb])_load(?P<load_percent>\d+)", "--label-map", "h=healthy,b=broken"]
    assert main(args + ["1000"] + pattern) == 0
    assert "reused" not in capsys.readouterr().out
    manifest = tmp_path / "datasets" / "cli" / "manifest.json"
    written = manifest.read_bytes()
    assert main(args + ["1000", "--reuse"] + pattern) == 0
    assert "cli: 8 records × 1000 samples at 1000 Hz from 4 recordings, reused" in capsys.readouterr().out
    assert manifest.read_bytes() == written
    assert main(args + ["500", "--reuse"] + pattern) == 1
    err = capsys.readouterr().err
    assert "was imported with record_samples=1000, this import asks for 500" in err
    assert main(args + ["500"] + pattern) == 1  # without --reuse or --overwrite an existing name is refused
    assert "holds a dataset; pass overwrite=True (--overwrite) to replace it, or reuse=True (--reuse)" in (
        capsys.readouterr().err
    )
    with pytest.raises(SystemExit):
        main(args + ["1000", "--reuse", "--overwrite"] + pattern)
    assert "not allowed with argument" in capsys.readouterr().err
    assert manifest.read_bytes() == written
    # files are known by their content: touched (same bytes, new time) is the same request ...
    recording = folder / "h_load0.npz"
    os.utime(recording, ns=(recording.stat().st_atime_ns, recording.stat().st_mtime_ns + 10**9))
    assert main(args + ["1000", "--reuse"] + pattern) == 0
    assert "reused" in capsys.readouterr().out
    # ... rewritten with other samples of the same size and given back its time, it is not
    stat = recording.stat()
    with np.load(recording) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["x"] = arrays["x"][::-1].copy()
    np.savez(recording, **arrays)
    os.utime(recording, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    assert recording.stat().st_size == stat.st_size
    assert main(args + ["1000", "--reuse"] + pattern) == 1
    assert "was imported from files changed since (h_load0.npz in" in capsys.readouterr().err
    assert manifest.read_bytes() == written
    # a dataset whose manifest knows its files by size and time only (an earlier gearml) is not reused
    earlier = json.loads(written)
    del earlier["config"]["request"]["file_identity"]
    manifest.write_text(json.dumps(earlier))
    assert main(args + ["1000", "--reuse"] + pattern) == 1
    assert "knew its files by size and modification time only" in capsys.readouterr().err


# size limits, MATLAB v7.3 links, repeated header names, echoed tokens --------------------------------

LIMIT_TEXT = re.escape(
    " (the limit for a text table, gearml.datasets.readers.MAX_TEXT_BYTES); refused: split the recording "
    "or save it as .npy"
)
LIMIT_SAMPLES = re.escape(
    "; refused before reading or allocating it: raise the budget with --max-memory-gb (or "
    "$GEARML_MAX_MEMORY_GB) if the machine has the memory, or split the data"
)


def over_budget(what: str, needed: str, limit: str = "4 GiB") -> str:
    return (
        f"{what} (read and converted to float64): {needed} of memory, more than the run's memory budget of "
        f"{limit}"
    )


def refusal(head: str, limit: str) -> str:
    """The whole message as a regular expression: ``head`` and the limit's sentence."""
    return "^" + re.escape(head) + limit + "$"


def test_the_limits_leave_the_real_recordings_a_wide_margin(spectraquest_dir, phm09_dir):
    assert readers.MAX_TEXT_BYTES == 512 * 2**20 and memory_budget().limit_bytes == 4 * 2**30
    sizes = []
    for path in spectraquest_dir.glob("*.csv.gz"):  # a gzip's last 4 bytes: its uncompressed size
        sizes.append(struct.unpack("<I", path.read_bytes()[-4:])[0])
    for path in phm09_dir.glob("*.zip"):
        with zipfile.ZipFile(path) as archive:
            sizes.extend(m.file_size for m in archive.infolist())
    assert len(sizes) == 40 and max(sizes) == 13_332_800  # 12.7 MiB of PHM 2009 text
    assert 30 * max(sizes) < readers.MAX_TEXT_BYTES


def _gzip(data: bytes) -> bytes:
    packer = zlib.compressobj(1, zlib.DEFLATED, 31)  # gzip framing, fast
    return packer.compress(data) + packer.flush()


@pytest.mark.parametrize("suffix", [".csv", ".csv.gz", ".zip"])
def test_text_beyond_the_limit_is_refused_while_reading(tmp_path, monkeypatch, suffix):
    monkeypatch.setattr(readers, "MAX_TEXT_BYTES", 2**20)
    text = b"a,b\n" + b"1,2\n" * (16 * 2**20 // 4)  # 16 MiB: 16 times the (lowered) limit
    path = tmp_path / f"bomb{suffix}"
    if suffix == ".csv":
        path.write_bytes(text)
        message = f"{path}: more than 1 MiB of text"
    elif suffix == ".csv.gz":
        path.write_bytes(_gzip(text))
        assert path.stat().st_size < 100_000
        message = f"{path}: more than 1 MiB of text decompressed"
    else:
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("a.txt", text)
        message = f"{path}: member 'a.txt' is 16 MiB of text uncompressed, more than 1 MiB"
    tracemalloc.start()
    try:
        with pytest.raises(InputError, match=refusal(message, LIMIT_TEXT)):
            read_recording(path, fs_hz=FS)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 * 2**20  # reading stopped near the limit: the 16 MiB were never held


def test_npy_header_declaring_too_many_samples_is_refused_unread(tmp_path):
    path = tmp_path / "huge.npy"
    with open(path, "wb") as handle:  # 128 bytes: a header for 10**11 float64 and no data
        np.lib.format.write_array_header_1_0(
            handle, {"descr": "<f8", "fortran_order": False, "shape": (10**11,)}
        )
    assert path.stat().st_size < 200
    with pytest.raises(
        InputError,
        match=refusal(over_budget(f"{path}: shape (100000000000,) of float64", "1.46 TiB"), LIMIT_SAMPLES),
    ):
        read_recording(path, fs_hz=FS)


def test_npz_members_declaring_too_many_samples_are_refused_unread(tmp_path, monkeypatch):
    # a member header for 2**31 float64 (16 GiB) and no data
    header = tmp_path / "h.npy"
    with open(header, "wb") as handle:
        np.lib.format.write_array_header_1_0(
            handle, {"descr": "<f8", "fortran_order": False, "shape": (2**31,)}
        )
    with zipfile.ZipFile(tmp_path / "huge.npz", "w") as archive:
        archive.write(header, "a.npy")
        archive.writestr("fs.npy", b"")  # counted too: not an array header, its size
    with pytest.raises(
        InputError,
        match=refusal(over_budget(f"{tmp_path / 'huge.npz'}: its arrays", "32 GiB"), LIMIT_SAMPLES),
    ):
        read_recording(tmp_path / "huge.npz", fs_hz=FS)
    # a compressed member inflating far beyond its file (here 32 MiB of zeros in a few kB, 64 MiB held)
    np.savez_compressed(tmp_path / "bomb.npz", fs=FS, a=np.zeros(4 * 2**20))
    assert (tmp_path / "bomb.npz").stat().st_size < 100_000
    budget = memory_budget(16 / 1024)
    with pytest.raises(
        InputError,
        match=refusal(over_budget(f"{tmp_path / 'bomb.npz'}: its arrays", "64 MiB", "16 MiB"), LIMIT_SAMPLES),
    ):
        read_recording(tmp_path / "bomb.npz", budget=budget)
    assert budget.used_bytes == 0
    np.savez_compressed(tmp_path / "fits.npz", fs=FS, a=np.zeros(2**20 - 1))  # 16 MiB held with fs: read
    assert read_recording(tmp_path / "fits.npz", budget=budget).n_samples == 2**20 - 1
    assert budget.used_bytes == 0  # released on return: the caller counts what it keeps


def test_mat_v5_compressed_variables_are_sized_before_reading(tmp_path, monkeypatch):
    scipy.io.savemat(tmp_path / "bomb.mat", {"fs": FS, "a": np.zeros(4 * 2**20)}, do_compression=True)
    assert (tmp_path / "bomb.mat").stat().st_size < 100_000
    with pytest.raises(
        InputError,
        match=refusal(
            over_budget(f"{tmp_path / 'bomb.mat'}: its variables", "64 MiB", "16 MiB"), LIMIT_SAMPLES
        ),
    ):
        read_recording(tmp_path / "bomb.mat", budget=memory_budget(16 / 1024))


def test_a_mat_v5_element_longer_than_the_file_is_refused(tmp_path):
    """A top-level element whose byte count runs past the end of the file: scipy skips to that end and
    silently drops the variables behind it (here the sampling rate); refused, naming the element."""
    import struct

    for compressed in (False, True):
        path = tmp_path / f"cut{int(compressed)}.mat"
        scipy.io.savemat(path, {"x": np.arange(1000.0), "fs": FS}, do_compression=compressed)
        assert read_recording(path).fs_hz == FS
        written = path.read_bytes()
        data = bytearray(written)
        data[132:136] = struct.pack("<I", 0xFFFFFFF0)  # the first element's byte count
        path.write_bytes(bytes(data))
        with pytest.raises(
            InputError,
            match=rf"cut{int(compressed)}.mat: truncated or corrupt .mat file \(the element at byte 128 "
            rf"declares 4294967280 bytes, and {len(data) - 136} follow it\)",
        ):
            read_recording(path)
        path.write_bytes(written[:200])  # a cut file: its first element, as written, runs past the end
        with pytest.raises(InputError, match="truncated or corrupt .mat file"):
            read_recording(path)


def test_a_memory_error_while_reading_names_the_file(tmp_path, monkeypatch, channels):
    path = write_csv(tmp_path / "rec.csv", channels)

    def out_of_memory(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(readers.pd, "read_csv", out_of_memory)
    with pytest.raises(
        InputError, match=r"rec.csv: not enough memory to read it \(MemoryError\); split the recording"
    ):
        read_recording(path, fs_hz=FS)


MAT73_TEXT = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00 ."


def write_mat73(path, build):
    """A MATLAB v7.3 file: HDF5 after a 512-byte user block that starts with MATLAB's 128-byte header
    (text, subsystem offset, version 0x0200, endian 'IM'; what scipy detects as v7.3)."""
    with h5py.File(path, "w", userblock_size=512) as h5:
        build(h5)
    with open(path, "r+b") as handle:
        handle.write(MAT73_TEXT.ljust(116, b" ") + bytes(8) + b"\x00\x02IM")
    return path


def test_mat_v73_reads_its_own_variables(tmp_path, channels):
    stacked = np.column_stack([channels["a"], channels["b"]])

    def build(h5):
        h5["Fs"] = np.array([[FS]])
        h5["accel"] = stacked.T  # MATLAB's column-major order, as h5py sees it
        h5.create_group("meta")["note"] = np.arange(3.0)  # a struct: not a signal

    rec = read_recording(write_mat73(tmp_path / "v73.mat", build))
    assert rec.fs_hz == FS and rec.channels == ("accel_0", "accel_1")
    np.testing.assert_array_equal(rec.signals["accel_1"], channels["b"])


@pytest.mark.parametrize(
    "kind, problem",
    [
        ("external_storage", "is stored in external files"),
        ("virtual", "is a virtual dataset"),
        ("external_link", "is an external link"),
        ("soft_link", "is a soft link"),
    ],
)
def test_mat_v73_refuses_data_from_other_files(tmp_path, kind, problem):
    secret = np.arange(4000.0) + 0.5  # another file's bytes, which must not become samples
    (tmp_path / "secret.bin").write_bytes(secret.tobytes())
    with h5py.File(tmp_path / "other.h5", "w") as other:
        other["data"] = secret

    def build(h5):
        h5["fs"] = np.array([[FS]])
        if kind == "external_storage":
            h5.create_dataset("x", (4000,), "<f8", external=[(str(tmp_path / "secret.bin"), 0, 32000)])
        elif kind == "virtual":
            layout = h5py.VirtualLayout((4000,), "<f8")
            layout[:] = h5py.VirtualSource(str(tmp_path / "other.h5"), "data", shape=(4000,))
            h5.create_virtual_dataset("x", layout)
        elif kind == "external_link":
            h5["x"] = h5py.ExternalLink(str(tmp_path / "other.h5"), "/data")
        else:
            h5["real"] = np.zeros(4000)
            h5["x"] = h5py.SoftLink("/real")

    path = write_mat73(tmp_path / "link.mat", build)
    with pytest.raises(
        InputError,
        match=rf"link.mat: variable 'x' {problem}, not data stored in the file; refused "
        r"\(a MATLAB file holds its own data\)",
    ):
        read_recording(path)


def test_mat_v73_declaring_too_many_samples_is_refused_unread(tmp_path):
    def build(h5):  # (2**33, 1) float64: 64 GiB declared, no chunk written
        h5.create_dataset("x", (1, 2**33), "<f8", chunks=(1, 2**20))

    path = write_mat73(tmp_path / "huge.mat", build)
    assert path.stat().st_size < 10_000
    with pytest.raises(
        InputError,
        match=refusal(over_budget(f"{path}: its variables", "128 GiB"), LIMIT_SAMPLES),
    ):
        read_recording(path, fs_hz=FS)


@pytest.mark.parametrize(
    "text, shown",
    [
        ("acc_x,acc_y,acc_x\n1,2,3\n", "'acc_x'"),  # pandas would read the second as 'acc_x.1'
        ("a; b ;a;b\n1;2;3;4\n", "'a', 'b'"),
        ("t x x\n1 2 3\n", "'x'"),
    ],
)
def test_repeated_header_names_are_refused(tmp_path, text, shown):
    (tmp_path / "r.csv").write_text(text)
    with pytest.raises(
        InputError,
        match=rf"r.csv: the header repeats the column name\(s\) {shown}; give every column its own name$",
    ):
        read_recording(tmp_path / "r.csv", fs_hz=FS)


def test_messages_cut_the_tokens_they_echo(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("user,password_of_the_database_admin\n1,hunter2-correct-horse-battery-staple\n")
    with pytest.raises(InputError) as caught:
        read_recording(path, fs_hz=FS)
    assert str(caught.value) == (
        f"{path}: line 2, column 'password_of_the_d...': 'hunter2-correct-h...' is not a number"
    )


def test_a_channel_chosen_twice_is_refused(tmp_path, channels):
    """``--channels acc_x,acc_x`` (or a name and its index) would keep one channel where two were asked."""
    path = write_csv(tmp_path / "r.csv", channels)
    first = list(channels)[0]
    for chosen in ([first, first], [first, 0]):
        with pytest.raises(InputError, match="r.csv: channel .* is chosen twice; give each channel once"):
            read_recording(path, fs_hz=FS, channels=chosen)
    assert list(read_recording(path, fs_hz=FS, channels=[1, 0]).signals) == list(channels)[::-1]
