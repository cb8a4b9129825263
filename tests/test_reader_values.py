"""Readers keep physical meaning (integer samples are counts, never rescaled; complex samples refused),
and one memory budget bounds a whole run, checked before anything is allocated (issue 28, items 2 and 6).
Every file here is built in tmp_path and a few kB."""

from __future__ import annotations

import io
import math
import struct

import h5py
import numpy as np
import pytest
import scipy.io
import scipy.io.wavfile

from gearml.datasets import import_recordings, read_recording
from gearml.datasets.budget import (
    DEFAULT_MAX_MEMORY_GB,
    ENV_VAR,
    MemoryBudget,
    array_bytes,
    memory_budget,
    physical_memory_bytes,
)
from gearml.errors import InputError, IntegerSamplesError, MemoryBudgetError

FS = 1000.0
PATTERN = {"label_pattern": r"(?P<label>[hb])_", "label_map": {"h": "healthy", "b": "broken"}}


def wav_bytes(samples: np.ndarray, rate: int = int(FS)) -> bytes:
    buffer = io.BytesIO()
    scipy.io.wavfile.write(buffer, rate, samples)
    return buffer.getvalue()


def wav24(path, counts):
    """A 24-bit PCM WAV (scipy writes none): little-endian 3-byte samples."""
    data = b"".join(struct.pack("<i", int(c))[:3] for c in counts)
    fmt = struct.pack("<HHIIHH", 1, 1, int(FS), 3 * int(FS), 3, 24)
    body = (
        b"WAVE" + b"fmt " + struct.pack("<I", len(fmt)) + fmt + b"data" + struct.pack("<I", len(data)) + data
    )
    path.write_bytes(b"RIFF" + struct.pack("<I", len(body)) + body)
    return path


# --- integer samples are counts ------------------------------------------------------------------------


def test_integer_wav_is_refused_without_a_scale_and_read_as_counts_times_the_scale(tmp_path):
    """A 50 % crack read as 10-20 %: int16 PCM used to be divided by 2**15 behind the user's back."""
    counts = np.array([0, 1, -1, 1000, -32768, 32767] * 50, dtype=np.int16)
    path = tmp_path / "rec.wav"
    path.write_bytes(wav_bytes(counts))
    with pytest.raises(
        IntegerSamplesError, match=r"rec.wav: holds integer samples \(int16, counts"
    ) as caught:
        read_recording(path)
    assert "--sample-scale" in str(caught.value) and caught.value.dtype == "int16"
    scale = 9.81 / 32768  # m/s² per count when full scale is 1 g
    np.testing.assert_array_equal(read_recording(path, sample_scale=scale).signals["ch0"], counts * scale)
    np.testing.assert_array_equal(read_recording(path, sample_scale=1).signals["ch0"], counts)
    assert read_recording(path, sample_scale="9.81/32768").signals["ch0"][3] == pytest.approx(1000 * scale)


def test_8_and_24_bit_wav_counts_are_decoded_not_rescaled(tmp_path):
    unsigned = np.array([0, 128, 255, 129] * 100, dtype=np.uint8)  # 8-bit PCM: offset binary, 128 = 0
    (tmp_path / "u8.wav").write_bytes(wav_bytes(unsigned))
    np.testing.assert_array_equal(
        read_recording(tmp_path / "u8.wav", sample_scale=1).signals["ch0"], unsigned.astype(int) - 128
    )
    counts = [1, -1, 1000, -(2**23), 2**23 - 1] * 100  # scipy left-aligns 24-bit samples in int32
    rec = read_recording(wav24(tmp_path / "s24.wav", counts), sample_scale=1)
    np.testing.assert_array_equal(rec.signals["ch0"], counts)


def test_float_wav_and_text_stay_as_they_are_and_take_no_scale(tmp_path):
    values = np.linspace(-3.0, 3.0, 500).astype(np.float32)
    (tmp_path / "f.wav").write_bytes(wav_bytes(values))
    np.testing.assert_array_equal(read_recording(tmp_path / "f.wav").signals["ch0"], values)
    with pytest.raises(
        InputError, match=r"f.wav: holds floating-point samples .* but sample_scale was given"
    ):
        read_recording(tmp_path / "f.wav", sample_scale=2.0)
    (tmp_path / "t.csv").write_text("a\n" + "\n".join(str(i) for i in range(300)))  # integers as text
    np.testing.assert_array_equal(read_recording(tmp_path / "t.csv", fs_hz=FS).signals["a"], np.arange(300))


def test_integer_npy_npz_mat_need_a_scale_or_hold_their_own(tmp_path):
    counts = (np.arange(600) % 200 - 100).astype(np.int16)
    np.save(tmp_path / "c.npy", counts)
    with pytest.raises(IntegerSamplesError, match="c.npy: holds integer samples"):
        read_recording(tmp_path / "c.npy", fs_hz=FS)
    np.testing.assert_array_equal(
        read_recording(tmp_path / "c.npy", fs_hz=FS, sample_scale=0.5).signals["ch0"], counts / 2
    )
    np.savez(tmp_path / "own.npz", fs_hz=FS, x=counts, sample_scale=0.01)  # the file's own scale
    np.testing.assert_allclose(read_recording(tmp_path / "own.npz").signals["x"], counts * 0.01)
    with pytest.raises(InputError, match=r"own.npz: the file says sample_scale = 0.01 but sample_scale=0.02"):
        read_recording(tmp_path / "own.npz", sample_scale=0.02)
    np.savez(tmp_path / "mixed.npz", fs_hz=FS, x=counts, y=counts.astype(float))
    with pytest.raises(
        InputError, match=r"mixed.npz: channels \['x'\] hold integer samples and \['y'\] floating"
    ):
        read_recording(tmp_path / "mixed.npz", sample_scale=1)
    scipy.io.savemat(tmp_path / "c.mat", {"fs": FS, "x": counts})
    with pytest.raises(IntegerSamplesError, match="c.mat: holds integer samples"):
        read_recording(tmp_path / "c.mat")
    for bad in (0, -1, math.nan, "abc", "1/0"):
        with pytest.raises(InputError, match="sample_scale must be a positive finite number"):
            read_recording(tmp_path / "c.mat", sample_scale=bad)


def test_cli_import_of_integer_wav_names_the_option(tmp_path, capsys):
    from gearml.cli import main

    folder = tmp_path / "recs"
    folder.mkdir()
    for cls in "hb":
        (folder / f"{cls}_1.wav").write_bytes(wav_bytes((np.arange(2000) % 50).astype(np.int16)))
    args = ["dataset", "import", str(folder), "--name", "w", "--pattern", r"(?P<label>[hb])_"]
    args += [
        "--label-map",
        "h=healthy,b=broken",
        "--record-samples",
        "500",
        "--datasets-dir",
        str(tmp_path / "d"),
    ]
    assert main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds integer samples (int16" in err[0] and "--sample-scale" in err[0]
    assert main(args + ["--sample-scale", "0.001", "--units", "m/s^2"]) == 0
    capsys.readouterr()
    from gearml.datasets import load

    ds = load("w", datasets_dir=tmp_path / "d")
    assert ds.signals("ch0")[0, 7] == pytest.approx(0.007) and ds.units["ch0"] == "m/s^2"


# --- complex samples -----------------------------------------------------------------------------------


def write_mat73(path, build):
    with h5py.File(path, "w", userblock_size=512) as h5:
        build(h5)
    with open(path, "r+b") as handle:
        handle.write(b"MATLAB 7.3 MAT-file".ljust(116, b" ") + bytes(8) + b"\x00\x02IM")
    return path


def test_complex_samples_are_refused_naming_the_file(tmp_path):
    """A complex .npy used to lose its imaginary part without a word."""
    z = np.exp(1j * np.linspace(0, 20, 800))
    np.save(tmp_path / "z.npy", z)
    np.savez(tmp_path / "z.npz", fs_hz=FS, x=z.astype(np.complex64))
    scipy.io.savemat(tmp_path / "z.mat", {"fs": FS, "x": z})

    def complex73(h5):
        h5["fs"] = np.array([[FS]])
        h5["x"] = np.zeros(800, dtype=[("real", "<f8"), ("imag", "<f8")])  # MATLAB's complex layout

    write_mat73(tmp_path / "z73.mat", complex73)
    for name, what in (
        ("z.npy", "the array"),
        ("z.npz", "array 'x'"),
        ("z.mat", "variable 'x'"),
        ("z73.mat", "variable 'x'"),
    ):
        with pytest.raises(InputError, match=rf"{name}: {what} holds complex samples \(complex"):
            read_recording(tmp_path / name, fs_hz=None if name != "z.npy" else FS)


# --- WAV headers scipy reads without a word ------------------------------------------------------------


@pytest.mark.parametrize(
    "offset, value, fmt, message",
    [
        (22, 0, "<H", r"its header says 0 channel\(s\)"),  # was a ZeroDivisionError traceback in scipy
        (34, 0, "<H", r"of 0 bits"),  # was read as int16
        (40, 0xFFFFFFF0, "<I", r"the data chunk declares 4294967280 bytes, and 1200 follow it"),  # was read
    ],
)
def test_inconsistent_wav_headers_are_refused(tmp_path, offset, value, fmt, message):
    data = bytearray(wav_bytes(np.zeros(600, dtype=np.int16)))
    data[offset : offset + struct.calcsize(fmt)] = struct.pack(fmt, value)
    (tmp_path / "w.wav").write_bytes(bytes(data))
    with pytest.raises(InputError, match=message):
        read_recording(tmp_path / "w.wav", sample_scale=1)


def test_text_with_cr_line_ends_or_nameless_or_too_many_columns(tmp_path):
    (tmp_path / "cr.csv").write_bytes(b"a,b\r" + b"".join(f"{i},{-i}\r".encode() for i in range(300)))
    assert read_recording(tmp_path / "cr.csv", fs_hz=FS).channels == ("a", "b")
    (tmp_path / "unnamed.csv").write_text("a,\n" + "1,2\n" * 300)
    with pytest.raises(InputError, match="unnamed.csv: the header leaves column 2 without a name"):
        read_recording(tmp_path / "unnamed.csv", fs_hz=FS)
    (tmp_path / "wide.csv").write_text(",".join("1" for _ in range(2000)) + "\n")
    with pytest.raises(InputError, match=r"wide.csv: 2000 columns, more than a recording's 1024 channels"):
        read_recording(tmp_path / "wide.csv", fs_hz=FS)


# --- the memory budget ---------------------------------------------------------------------------------


def test_the_budget_counts_charges_and_names_its_option(monkeypatch):
    monkeypatch.delenv(ENV_VAR, raising=False)
    budget = memory_budget()
    assert budget.limit_bytes == int(DEFAULT_MAX_MEMORY_GB * 2**30) == 4 * 2**30
    assert budget.charge(2**30, "a") == 2**30 and budget.free_bytes == 3 * 2**30
    with pytest.raises(MemoryBudgetError) as caught:
        budget.charge(3 * 2**30 + 1, "rec.npz: its arrays")
    message = str(caught.value)
    assert message.startswith("rec.npz: its arrays: 3 GiB of memory on top of the 1 GiB this run holds")
    assert "raise the budget with --max-memory-gb (or $GEARML_MAX_MEMORY_GB)" in message
    assert caught.value.needed_bytes == 4 * 2**30 + 1 and caught.value.option == "--max-memory-gb"
    budget.release(2**30)
    assert budget.used_bytes == 0 and array_bytes(10, 20, 3) == 4800
    monkeypatch.setenv(ENV_VAR, "0.5")
    assert memory_budget().limit_bytes == 2**29 and memory_budget(2).limit_bytes == 2 * 2**30
    for bad in ("lots", "0", "-1", "nan"):
        monkeypatch.setenv(ENV_VAR, bad)
        with pytest.raises(InputError, match=r"\$GEARML_MAX_MEMORY_GB must be a positive number of GiB"):
            memory_budget()
    monkeypatch.delenv(ENV_VAR)
    machine = physical_memory_bytes()
    if machine is not None:  # more than the machine has: it would swap or be killed, not be refused
        with pytest.raises(InputError, match=r"--max-memory-gb [0-9.]+ is more than this machine's"):
            memory_budget(2 * machine / 2**30 + 1)


def three_mat73(folder, n_samples):
    """Three 2.5 KB MATLAB v7.3 files each declaring ``n_samples`` float64 (no chunk written)."""
    folder.mkdir()
    for name in ("h_1", "h_2", "b_1"):

        def build(h5):
            h5["fs"] = np.array([[FS]])
            h5.create_dataset("x", (1, n_samples), "<f8", chunks=(1, 2**16), fillvalue=0.0)

        write_mat73(folder / f"{name}.mat", build)
    return folder


def test_one_budget_bounds_the_whole_run_not_each_file(tmp_path):
    """Three small v7.3 files, each within the budget alone, together beyond it: the third is refused
    before it is read (a per-file cap let all three through to a MemoryError)."""
    folder = three_mat73(tmp_path / "mats", 2**20)  # 8 MiB of samples each
    assert max(p.stat().st_size for p in folder.iterdir()) < 4000
    budget = memory_budget(40 / 1024)  # 40 MiB: one file read (16 MiB) fits, three files' records do not
    with pytest.raises(
        MemoryBudgetError,
        match=r"h_2.mat: its variables \(read and converted to float64\): 16 MiB of memory on top of the 32",
    ):
        import_recordings(
            folder, "m", **PATTERN, record_samples=2**17, datasets_dir=tmp_path / "d", budget=budget
        )
    assert not (tmp_path / "d").exists()
    ds = import_recordings(
        folder, "m", **PATTERN, record_samples=2**17, datasets_dir=tmp_path / "d", budget=memory_budget(0.25)
    )
    assert ds.n_records == 24


def test_an_overlap_that_multiplies_the_records_is_refused_before_cutting(tmp_path):
    folder = tmp_path / "recs"
    folder.mkdir()
    for cls in "hb":  # 20 s at 512 Hz: a record of 2 s with overlap 0.9999999 steps one sample
        np.savez(folder / f"{cls}_1.npz", fs_hz=512.0, x=np.sin(np.arange(20 * 512) / 7.0))
    with pytest.raises(
        MemoryBudgetError,
        match=r"b_1.npz: 9217 records of 1024 samples × 1 channel\(s\) \(overlap 0.9999999\)",
    ):
        import_recordings(
            folder, "o", **PATTERN, record_duration_s=2.0, overlap=0.9999999, datasets_dir=tmp_path / "d",
            budget=MemoryBudget(64 * 2**20),
        )  # fmt: skip
    assert import_recordings(folder, "o", **PATTERN, overlap=0.5, datasets_dir=tmp_path / "d").n_records == 38


def test_a_compressed_npz_is_sized_from_its_headers_for_the_run(tmp_path, capsys):
    """A 9.6 MB .npz expanding to 1.7 GiB, here 30 kB expanding to 64 MiB: refused unread under a 32 MiB
    budget, naming the option; the command line says it in one line."""
    from gearml.cli import main

    folder = tmp_path / "recs"
    folder.mkdir()
    np.savez_compressed(folder / "h_1.npz", fs_hz=FS, x=np.zeros(2**23))
    np.savez(folder / "b_1.npz", fs_hz=FS, x=np.ones(4000))
    assert (folder / "h_1.npz").stat().st_size < 100_000
    args = ["dataset", "import", str(folder), "--name", "z", "--pattern", r"(?P<label>[hb])_"]
    args += ["--label-map", "h=healthy,b=broken", "--datasets-dir", str(tmp_path / "d"), "--max-memory-gb"]
    assert main(args + [str(32 / 1024)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1 and "h_1.npz: its arrays (read and converted to float64): 128 MiB of memory" in err[0]
    )
    assert "--max-memory-gb" in err[0] and not (tmp_path / "d").exists()
    assert main(args + ["1"]) == 0


def test_a_mat_rate_or_scale_stored_as_text_is_refused_not_taken_as_no_rate(tmp_path):
    """``fs_hz = 'fast'`` in a .mat was skipped with the text variables, and the file called rate-less."""
    x = np.sin(np.arange(2000) / 10.0)
    scipy.io.savemat(tmp_path / "m.mat", {"fs_hz": "fast", "a": x})
    with pytest.raises(InputError, match=r"m.mat: variable 'fs_hz' is a MATLAB char, not a real scalar"):
        read_recording(tmp_path / "m.mat")
    scipy.io.savemat(tmp_path / "s.mat", {"fs_hz": FS, "sample_scale": "1/4096", "a": x})
    with pytest.raises(InputError, match=r"s.mat: variable 'sample_scale' is a MATLAB char"):
        read_recording(tmp_path / "s.mat")
    scipy.io.savemat(tmp_path / "ok.mat", {"fs_hz": FS, "note": "run 3", "a": x})  # other text: ignored
    assert read_recording(tmp_path / "ok.mat").fs_hz == FS
