"""The one error layer of the command line (gearml.cli.run_command): every expected failure is one line
on stderr with exit 1, usage errors exit 2, Ctrl-C exits 130 with one line, nothing half-written."""

from __future__ import annotations

import pytest

from gearml import cli
from gearml.errors import InputError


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
        (InputError("bad value"), 1, "gearml stiffness: error: bad value"),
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
        raise InputError("bad value")

    monkeypatch.setattr(stiffness, "run", fail)
    monkeypatch.setenv("GEARML_DEBUG", "1")
    with pytest.raises(InputError, match="bad value"):
        cli.main(["stiffness"])


@pytest.mark.parametrize("exc", [ZeroDivisionError("a bug"), ValueError("a bug"), KeyError("a bug")])
def test_a_bug_is_not_hidden(monkeypatch, exc):
    """Only gearml's own error types are expected: a ValueError or KeyError of a bug (here raised by code
    outside gearml's stages) keeps its traceback."""
    import gearml.commands.stiffness as stiffness

    def fail(args):
        raise exc

    monkeypatch.setattr(stiffness, "run", fail)
    with pytest.raises(type(exc)):
        cli.main(["stiffness"])


def test_a_stage_that_reports_bad_input_with_value_error_is_one_line(monkeypatch, capsys):
    """A stage of gearml.errors.VALUE_ERROR_STAGES (here gearml.signals) still reports some bad input with
    a plain ValueError raised by its own code: that stays one line; the same error raised by a library it
    calls (numpy) is a bug."""
    import numpy as np

    import gearml.commands.stiffness as stiffness
    from gearml.errors import VALUE_ERROR_STAGES, is_expected
    from gearml.signals.spectrum import one_sided_spectrum

    assert "gearml.signals" in VALUE_ERROR_STAGES
    monkeypatch.setattr(stiffness, "run", lambda args: one_sided_spectrum(np.ones((1, 8)), 8.0, spectrum="x"))
    code, out, err = _run(capsys, "stiffness")
    assert code == 1 and err.startswith("gearml stiffness: error: spectrum must be one of")
    try:
        np.reshape(np.ones(3), (2, 2))
    except ValueError as from_numpy:
        assert not is_expected(from_numpy)


def test_warnings_are_one_line_and_restored_after_the_command(monkeypatch, capsys):
    """Through ``warnings.warn`` in a fresh interpreter (pytest's own warning capture is not in the way):
    the command's warnings are one line each, prefixed with the command, without a source line."""
    import subprocess
    import sys
    import warnings

    import gearml.commands.stiffness as stiffness

    script = (
        "import warnings, gearml.commands.stiffness as s\n"
        "def run(args):\n"
        "    warnings.warn(\"separation on ['m']\", RuntimeWarning)\n"
        "    warnings.warn('old', DeprecationWarning)\n"
        "    return 0\n"
        "s.run = run\n"
        "from gearml.cli import main\n"
        "raise SystemExit(main(['stiffness']))\n"
    )
    done = subprocess.run(
        [sys.executable, "-W", "always", "-c", script], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr.splitlines() == [
        "gearml stiffness: warning: separation on ['m']",
        "gearml stiffness: DeprecationWarning: old",
    ]
    plain = warnings.formatwarning
    monkeypatch.setattr(stiffness, "run", lambda args: 0)
    assert _run(capsys, "stiffness")[0] == 0
    assert warnings.formatwarning is plain  # restored for the rest of the process


def test_a_closed_stdout_ends_quietly_and_another_broken_pipe_is_an_error(monkeypatch, capsys):
    import io
    import sys

    import gearml.commands.stiffness as stiffness

    class ClosedPipe(io.TextIOBase):  # stdout whose reader went away (| head)
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            raise BrokenPipeError(32, "Broken pipe")

    def printing(args):
        print("a line nobody reads")

    def other_pipe(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(stiffness, "run", printing)
    with monkeypatch.context() as m:
        m.setattr(sys, "stdout", ClosedPipe())
        code = cli.main(["stiffness"])
    assert code == 1 and capsys.readouterr().err == ""
    monkeypatch.setattr(stiffness, "run", other_pipe)  # stdout is fine: the broken pipe is elsewhere
    code, _, err = _run(capsys, "stiffness")
    assert code == 1 and err.strip() == "gearml stiffness: error: [Errno 32] Broken pipe"


def test_out_onto_a_file_is_one_line(tmp_path, capsys):
    (tmp_path / "afile").write_text("")
    code, out, err = _run(capsys, "simulate", "--duration-s", "0.05", "--out", tmp_path / "afile")
    assert code == 1 and out == ""
    expected = f"--out {tmp_path / 'afile'}: a file, not a folder; give a folder to write into"
    assert err.strip() == f"gearml simulate: error: {expected}"
