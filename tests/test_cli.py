"""The one error layer of the command line (gearml.cli.run_command): every expected failure is one line
on stderr with exit 1, usage errors exit 2, Ctrl-C exits 130 with one line, nothing half-written."""

from __future__ import annotations

import pytest

from gearml import cli


def _run(capsys, *argv):
    rc = cli.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def test_missing_dataset_is_one_line_and_exit_1(tmp_path, capsys):
    """Issue 12: ``gearml sensitivity MISSING`` used to end in a FileNotFoundError traceback."""
    rc, out, err = _run(
        capsys, "sensitivity", "MISSING", "--datasets-dir", tmp_path, "--out", tmp_path / "out"
    )
    assert rc == 1 and out == ""
    assert (
        err.startswith("gearml sensitivity: error: dataset 'MISSING' not found")
        and len(err.splitlines()) == 1
    )
    assert not (tmp_path / "out").exists()  # nothing written


def test_usage_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as usage:
        cli.main(["sensitivity"])  # the dataset argument is missing
    assert usage.value.code == 2
    with pytest.raises(SystemExit) as unknown:
        cli.main(["no-such-command"])
    assert unknown.value.code == 2
    rc, _, err = _run(capsys, "modal")  # neither --preset nor a file: options that do not go together
    assert rc == 2 and "gearml modal: error: give exactly one of --preset or a gear-set TOML file" in err


@pytest.mark.parametrize(
    ("exc", "rc", "line"),
    [
        (KeyboardInterrupt(), 130, "gearml stiffness: interrupted"),
        (
            PermissionError(13, "Permission denied", "/x/y"),
            1,
            "gearml stiffness: error: [Errno 13] Permission denied: '/x/y'",
        ),
        (ValueError("bad value"), 1, "gearml stiffness: error: bad value"),
    ],
)
def test_interrupts_and_expected_errors_are_one_line(monkeypatch, capsys, exc, rc, line):
    import gearml.commands.stiffness as stiffness

    def fail(args):
        raise exc

    monkeypatch.setattr(stiffness, "run", fail)
    code, out, err = _run(capsys, "stiffness")
    assert code == rc and out == "" and err.strip() == line


def test_debug_keeps_the_traceback(monkeypatch):
    import gearml.commands.stiffness as stiffness

    def fail(args):
        raise ValueError("bad value")

    monkeypatch.setattr(stiffness, "run", fail)
    monkeypatch.setenv("GEARML_DEBUG", "1")
    with pytest.raises(ValueError, match="bad value"):
        cli.main(["stiffness"])


def test_a_bug_is_not_hidden(monkeypatch):
    import gearml.commands.stiffness as stiffness

    def fail(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(stiffness, "run", fail)
    with pytest.raises(ZeroDivisionError):
        cli.main(["stiffness"])
