"""Issue 12 on datasets: names that would leave the datasets folder, --overwrite of a folder that is not
a dataset, replacement that fails half-way, and bad recordings through `gearml dataset import`: one
line on stderr, exit 1, nothing destroyed and nothing left behind."""

from __future__ import annotations

import gzip
import json
import os
import re

import numpy as np
import pytest

import gearml.datasets.folders as folders
import gearml.datasets.importing as importing
from gearml.cli import main
from gearml.datasets import import_recordings, load, write_dataset
from gearml.datasets.metadata import RecordingInfo, metadata_table, record_metadata
from gearml.errors import InputError, StoreError

FS = 1000.0
PATTERN = ["--pattern", r"(?P<label>[hb])_", "--label-map", "h=healthy,b=broken"]


def recordings(folder, n=2000, seed=0):
    rng = np.random.default_rng(seed)
    folder.mkdir(exist_ok=True)
    for cls in "hb":
        np.savez(folder / f"{cls}_1.npz", fs_hz=FS, x=rng.standard_normal(n))
    return folder


def tiny_dataset(path, value=0.0, overwrite=False):
    meta = metadata_table([record_metadata(RecordingInfo("r0", "healthy", 0, "recording"), [0.0, 1.0])])
    return write_dataset(path, {"x": np.full((2, 8), value)}, meta, FS, overwrite=overwrite)


def tree(root):
    """Every path below ``root`` with file contents: what must not change."""
    return {
        str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None) for p in sorted(root.rglob("*"))
    }


@pytest.fixture
def no_reading(monkeypatch):
    """Fails the test if a recording is read: names and targets are checked before any file."""

    def refuse(*args, **kwargs):
        raise AssertionError("a recording was read before the dataset name and target were checked")

    monkeypatch.setattr(importing, "read_recording", refuse)


def run_cli(capsys, *args):
    code = main(["dataset", "import", *map(str, args)])
    captured = capsys.readouterr()
    return code, captured.err


@pytest.mark.parametrize("name", ["../victim", ".", "..", "../evil", "a/b", "ABSOLUTE", "", ".hidden"])
def test_names_outside_the_datasets_folder_are_refused_before_reading(tmp_path, capsys, no_reading, name):
    src = recordings(tmp_path / "recs")
    root = tmp_path / "datasets"
    tiny_dataset(root / "other")  # another dataset, which `--name .` used to replace with the whole root
    victim = tmp_path / "victim"  # an unrelated folder, which `--name ../victim --overwrite` deleted
    victim.mkdir()
    (victim / "thesis.tex").write_text("years of work")
    name = str(tmp_path / "evil") if name == "ABSOLUTE" else name
    before = tree(tmp_path)
    code, err = run_cli(capsys, src, "--name", name, "--datasets-dir", root, "--overwrite", *PATTERN)
    assert code == 1
    assert err.startswith("gearml dataset: error: dataset name") and err.count("\n") == 1, err
    assert "Traceback" not in err
    assert tree(tmp_path) == before  # nothing deleted, replaced or written, inside or outside the root
    with pytest.raises(InputError, match="dataset name"):
        import_recordings(src, name, label_pattern="(?P<label>[hb])_", datasets_dir=root, overwrite=True)


def test_a_symlinked_name_is_refused(tmp_path, no_reading):
    root = tmp_path / "datasets"
    tiny_dataset(root / "real")
    outside = tmp_path / "outside"
    outside.mkdir()
    (root / "inside-link").symlink_to(root / "real")  # resolves inside the root, but is a link
    (root / "outside-link").symlink_to(outside)
    before = tree(tmp_path)
    with pytest.raises(StoreError, match="inside-link is a symbolic link"):
        import_recordings(
            tmp_path, "inside-link", label_pattern="(?P<label>x)", datasets_dir=root, overwrite=True
        )
    with pytest.raises(InputError, match="resolves outside"):
        import_recordings(
            tmp_path, "outside-link", label_pattern="(?P<label>x)", datasets_dir=root, overwrite=True
        )
    assert tree(tmp_path) == before


def test_overwrite_refuses_a_folder_that_is_not_a_dataset(tmp_path, capsys, no_reading):
    src = recordings(tmp_path / "recs")
    root = tmp_path / "datasets"
    for name, content in (("notes", None), ("fake", {"name": "fake"}), ("broken", "{not json")):
        folder = root / name
        folder.mkdir(parents=True)
        (folder / "keep.txt").write_text("mine")
        if content is not None:  # a manifest.json gearml did not write, or one that is not JSON
            text = content if isinstance(content, str) else json.dumps(content)
            (folder / "manifest.json").write_text(text)
    (root / "plain-file").write_text("a file, not a folder")
    before = tree(tmp_path)
    for name in ("notes", "fake", "broken", "plain-file"):
        code, err = run_cli(capsys, src, "--name", name, "--datasets-dir", root, "--overwrite", *PATTERN)
        assert code == 1 and err.count("\n") == 1
        assert f"{name} exists and is not a gearml dataset" in err and "refusing to replace it" in err
    assert tree(tmp_path) == before
    # the same through the store itself (generation calls write_dataset with overwrite=True)
    with pytest.raises(StoreError, match="notes exists and is not a gearml dataset"):
        tiny_dataset(root / "notes")
    assert tree(tmp_path) == before


def test_a_killed_writers_folder_is_removed_by_the_next_write(tmp_path):
    """A writer killed outright (SIGKILL) leaves ``.<name>.writing-<host>-<pid>-<id>``; the next write
    of that dataset removes it when that process is gone, and keeps a live writer's and another
    host's."""
    import subprocess
    import sys

    root = tmp_path / "datasets"
    root.mkdir()
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True)
    dead_pid = int(gone.stdout)
    prefix = f".rig.writing-{folders.HOST}"
    dead = root / f"{prefix}-{dead_pid}-0badc0de"
    live = root / f"{prefix}-{os.getpid()}-0000beef"
    other_host = root / f".rig.writing-elsewhere-{dead_pid}-00000001"
    for folder in (dead, live, other_host):
        folder.mkdir()
        (folder / "signals.h5").write_bytes(b"half written")
    tiny_dataset(root / "rig")
    assert not dead.exists()
    assert live.exists() and other_host.exists()
    assert load(root / "rig").n_records == 2


def test_overwrite_replaces_a_dataset_and_leaves_nothing_behind(tmp_path, capsys):
    src = recordings(tmp_path / "recs")
    root = tmp_path / "datasets"
    args = [src, "--name", "rig", "--datasets-dir", root, "--record-samples", "500", *PATTERN]
    assert run_cli(capsys, *args)[0] == 0
    code, err = run_cli(capsys, *args)
    assert code == 1 and "rig holds a dataset; pass overwrite=True (--overwrite)" in err
    recordings(src, seed=1)  # new contents
    assert run_cli(capsys, *args, "--overwrite")[0] == 0
    ds = load("rig", datasets_dir=root)
    ds.verify()
    np.testing.assert_array_equal(ds.signals("x")[0], np.load(src / "b_1.npz")["x"][:500])
    assert sorted(p.name for p in root.iterdir()) == ["rig"]  # no .writing-* or .old-* folders


def test_a_replacement_failing_half_way_keeps_the_old_dataset(tmp_path, monkeypatch):
    root = tmp_path / "datasets"
    tiny_dataset(root / "rig", value=1.0)

    # 1. the atomic swap itself fails: nothing moved
    def swap_fails(a, b):
        raise OSError(5, "Input/output error", str(b))

    monkeypatch.setattr(folders, "_exchange", swap_fails)
    with pytest.raises(OSError, match="Input/output error"):
        tiny_dataset(root / "rig", value=2.0, overwrite=True)
    assert load(root / "rig").signals("x")[0, 0] == 1.0 and sorted(os.listdir(root)) == ["rig"]

    # 2. no atomic swap (another system or file system): the new folder fails to move in, the old
    # one is moved back
    monkeypatch.setattr(folders, "_exchange", lambda a, b: False)
    real_rename = os.rename
    calls = []

    def rename(src, dst):
        calls.append((str(src), str(dst)))
        if len(calls) == 2:  # target -> .old went through; new -> target fails
            raise OSError(28, "No space left on device", str(dst))
        return real_rename(src, dst)

    monkeypatch.setattr(folders.os, "rename", rename)
    with pytest.raises(OSError, match="No space left"):
        write_dataset(root / "rig", {"x": np.zeros((2, 8))}, load(root / "rig").metadata, FS, overwrite=True)
    monkeypatch.setattr(folders.os, "rename", real_rename)
    assert len(calls) == 3 and ".rig.old-" in calls[0][1]
    ds = load(root / "rig")
    ds.verify()
    assert ds.signals("x")[0, 0] == 1.0 and sorted(os.listdir(root)) == ["rig"]

    # 3. even moving the old one back fails: it is kept under its temporary name, and said where
    calls.clear()

    def rename_then_stuck(src, dst):
        calls.append((str(src), str(dst)))
        if len(calls) >= 2:
            raise OSError(5, "Input/output error", str(dst))
        return real_rename(src, dst)

    monkeypatch.setattr(folders.os, "rename", rename_then_stuck)
    with pytest.raises(StoreError, match=r"previous dataset back failed .* it is kept at .*\.rig\.old-"):
        write_dataset(root / "rig", {"x": np.zeros((2, 8))}, ds.metadata, FS, overwrite=True)
    monkeypatch.setattr(folders.os, "rename", real_rename)
    (kept,) = [p for p in root.iterdir() if p.name.startswith(".rig.old-")]
    assert load(kept).signals("x")[0, 0] == 1.0  # intact; the new one was removed
    assert sorted(os.listdir(root)) == [kept.name]
    with pytest.raises(
        FileNotFoundError, match=r"interrupted replacement kept the previous dataset at .*\.rig\.old-"
    ):
        load("rig", datasets_dir=root)


def test_the_atomic_swap_is_used_where_available(tmp_path, monkeypatch):
    root = tmp_path / "datasets"
    tiny_dataset(root / "rig", value=1.0)
    swaps = []
    real = folders._exchange
    monkeypatch.setattr(folders, "_exchange", lambda a, b: swaps.append(real(a, b)) or swaps[-1])
    monkeypatch.setattr(folders.os, "rename", lambda *a: pytest.fail("renamed instead of swapped"))
    (tmp_path / "p").mkdir()
    (tmp_path / "q").mkdir()
    if not real(tmp_path / "p", tmp_path / "q"):  # the system or file system cannot swap: nothing to test
        pytest.skip("renameat2(RENAME_EXCHANGE) not available here")
    ds = write_dataset(
        root / "rig", {"x": np.full((2, 8), 2.0)}, load(root / "rig").metadata, FS, overwrite=True
    )
    assert swaps == [True] and ds.signals("x")[0, 0] == 2.0 and sorted(os.listdir(root)) == ["rig"]


def write_csv(path, x, extra=""):
    path.write_text("a,b\n" + "".join(f"{v:.6f},{-v:.6f}\n" for v in x) + extra)
    return path


@pytest.mark.parametrize(
    "case, options, message",
    [
        ("nan", [], r"h_1.csv: line 5, column 'b': 'nan' is not a finite number"),
        ("inf", [], r"h_1.csv: line 4, column 'a': 'inf' is not a finite number"),
        ("text", [], r"h_1.csv: line 3, column 'a': 'oops' is not a number"),
        ("ragged", [], r"h_1.csv: line 6: 1 fields, expected 2"),
        ("truncated_gz", [], r"b_1.csv.gz: unreadable or truncated file"),
        (
            "short",
            ["--record-samples", "5000"],
            r"recording of 2000 samples is shorter than one record of 5000",
        ),
        ("rates", [], r"sampling rate 2000 Hz differs from 1000 Hz of .*; one dataset has one rate"),
        ("fs_zero", ["--fs-hz", "0"], r"fs_hz must be a positive finite sampling rate in Hz, got 0.0"),
        ("fs_nan", ["--fs-hz", "nan"], r"fs_hz must be a positive finite sampling rate in Hz, got nan"),
        ("fs_conflict", ["--fs-hz", "1000"], r"h_1.npz: the file says fs = 2000 Hz but fs_hz=1000 was given"),
        ("channel", ["--channels", "zz"], r"channel 'zz' not found; channels: \['a', 'b'\]"),
        ("label", ["--label-map", "h=healthy"], r"label code 'b' not in label_map"),
    ],
)
def test_bad_recordings_give_one_line_and_write_nothing(tmp_path, capsys, case, options, message):
    src = tmp_path / "recs"
    src.mkdir()
    x = np.sin(np.arange(2000) / 7.0)
    if case in ("rates", "fs_conflict"):
        np.savez(src / "h_1.npz", fs_hz=2 * FS, a=x)
        np.savez(src / "b_1.npz", fs_hz=FS, a=x)
    else:
        good = write_csv(src / "b_1.csv", x)
        bad = {
            "nan": lambda: write_csv(src / "h_1.csv", x[:3], "1.0,nan\n"),
            "inf": lambda: write_csv(src / "h_1.csv", x[:2], "inf,1.0\n"),
            "text": lambda: write_csv(src / "h_1.csv", x[:1], "oops,1.0\n"),
            "ragged": lambda: write_csv(src / "h_1.csv", x[:4], "1.0\n2.0,3.0\n"),
        }
        if case in bad:
            bad[case]()
        else:
            write_csv(src / "h_1.csv", x)
        if case == "truncated_gz":
            data = gzip.compress(good.read_bytes())
            good.unlink()
            (src / "b_1.csv.gz").write_bytes(data[: len(data) // 2])
    root = tmp_path / "datasets"
    fs = [] if case in ("rates", "fs_conflict") or "--fs-hz" in options else ["--fs-hz", str(FS)]
    code, err = run_cli(capsys, src, "--name", "rig", "--datasets-dir", root, *PATTERN, *fs, *options)
    assert code == 1, err
    assert err.startswith("gearml dataset: error: ") and err.count("\n") == 1, err
    assert len(re.findall(message, err)) == 1, err
    assert not root.exists() or not any(root.iterdir())  # nothing written, no temporary folder


def test_import_without_labels_or_source_names_the_options(tmp_path, capsys):
    src = recordings(tmp_path / "recs")
    root = tmp_path / "datasets"
    fs = ["--fs-hz", "1000"]
    code, err = run_cli(capsys, tmp_path / "nowhere", "--name", "x", "--datasets-dir", root, *fs)
    assert code == 1 and f"{tmp_path / 'nowhere'}: no such file or folder" in err, err
    code, err = run_cli(capsys, src, "--name", "x", "--datasets-dir", root, *fs)
    assert code == 1 and "exactly one of --pattern" in err and "--manifest" in err, err
    assert "label_pattern" not in err  # the API's parameter names are not the command line's
    assert not root.exists() or not any(root.iterdir())


def test_old_option_spellings_are_hidden_aliases(tmp_path, capsys):
    src = tmp_path / "recs"
    src.mkdir()
    x = np.arange(1000.0)
    for cls in "hb":
        (src / f"{cls}_1.csv").write_text("a,b\n" + "".join(f"{v},{-v}\n" for v in x))
    root = tmp_path / "datasets"
    old = ["--fs", "500", "--channel", "b", "--channel", "a"]  # the vocabulary: --fs-hz, --channels b,a
    code, err = run_cli(
        capsys, src, "--name", "old", "--datasets-dir", root, *old, "--record-samples", "250", *PATTERN
    )
    assert code == 0, err
    ds = load("old", datasets_dir=root)
    assert ds.fs_hz == 500.0 and ds.channels == ("b", "a") and ds.n_records == 8
    with pytest.raises(SystemExit) as exit_info:
        main(["dataset", "import", "--help"])
    assert exit_info.value.code == 0
    helps = capsys.readouterr().out
    assert "--fs-hz" in helps and "--channels" in helps and "--channel-names" in helps
    assert not re.search(r"--fs\b(?!-)", helps) and not re.search(r"--channel\b(?![-s])", helps)


def outside_recording(tmp_path):
    """A recording outside the source folder (what a link or a manifest path must not reach)."""
    private = tmp_path / "private"
    private.mkdir()
    np.savez(private / "secret.npz", fs_hz=FS, x=np.arange(2000.0))
    return private / "secret.npz"


def outside_message(file, real, folder):
    return (
        f"{file} resolves to {real}, outside {folder}: recordings must lie inside {folder}; "
        "copy or link the folder itself"
    )


def test_a_link_out_of_the_source_folder_is_refused_before_reading(tmp_path, capsys, no_reading):
    src = recordings(tmp_path / "recs")
    secret = outside_recording(tmp_path)
    (src / "b_2.npz").symlink_to(secret)
    root = tmp_path / "datasets"
    before = tree(tmp_path)
    message = outside_message(src / "b_2.npz", secret, src)
    for source in (src, src / "*.npz"):  # the folder, and a glob in it
        code, err = run_cli(capsys, source, "--name", "rig", "--datasets-dir", root, *PATTERN)
        assert code == 1 and err == f"gearml dataset: error: {message}\n", err
        with pytest.raises(InputError) as caught:
            import_recordings(source, "rig", label_pattern="(?P<label>[hb])_", datasets_dir=root)
        assert str(caught.value) == message
    assert tree(tmp_path) == before


def test_a_linked_source_folder_and_links_inside_it_are_read(tmp_path, capsys):
    (tmp_path / "disk").mkdir()
    real = recordings(tmp_path / "disk" / "recs")
    (real / "sub").mkdir()
    np.savez(real / "sub" / "kept.npz", fs_hz=FS, x=np.zeros(2000))
    (real / "h_2.npz").symlink_to("sub/kept.npz")  # a link that stays inside the folder
    (tmp_path / "recs").symlink_to(real)  # the folder itself may be a link, and lie anywhere
    root = tmp_path / "datasets"
    args = [tmp_path / "recs", "--name", "rig", "--datasets-dir", root, "--record-samples", "1000"]
    code, err = run_cli(capsys, *args, *PATTERN)
    assert code == 0, err
    assert load("rig", datasets_dir=root).metadata.recording_id.nunique() == 3


@pytest.mark.parametrize("entry", ["../private/secret.npz", "ABSOLUTE", "link.npz"])
def test_manifest_paths_outside_its_folder_are_refused_before_reading(tmp_path, no_reading, entry):
    folder = recordings(tmp_path / "recs")
    secret = outside_recording(tmp_path)
    if entry == "ABSOLUTE":
        entry = str(secret)
    if entry == "link.npz":
        (folder / "link.npz").symlink_to(secret)
    manifest = folder / "labels.csv"
    manifest.write_text(f"file,label\nh_1.npz,healthy\n{entry},broken\n")
    root = tmp_path / "datasets"
    file = secret if entry == str(secret) else folder / entry
    message = f"{manifest} line 3: " + outside_message(file, secret, folder)
    with pytest.raises(InputError) as caught:
        import_recordings(None, "rig", manifest=manifest, datasets_dir=root)
    assert str(caught.value) == message
    if entry != "link.npz":  # with the folder as source a link in it is refused as the folder's file
        with pytest.raises(InputError) as caught:
            import_recordings(folder, "rig", manifest="labels.csv", datasets_dir=root)
        assert str(caught.value) == message
    assert not root.exists()
