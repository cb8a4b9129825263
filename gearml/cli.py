"""Command-line entry: ``gearml <command> ...`` or ``python -m gearml <command> ...``.

Each command lives in ``gearml.commands.<name>`` and exposes ``configure_parser(parser)`` and
``run(args) -> int``; modules are imported only when their command runs. This module is the one place
that turns failures into what a user sees, the same for every command:

- exit 0: done; exit 2: usage error (argparse: unknown option, missing argument; or
  :class:`~gearml.errors.UsageError`: options that do not go together), usage and one error line;
- exit 1: an expected failure (:func:`gearml.errors.is_expected`: gearml's own error types for bad
  input and unusable stores, a missing or unreadable file): one line
  ``gearml <command>: error: <message>`` on stderr, no traceback (``GEARML_DEBUG=1`` re-raises); any
  other exception (a ``ValueError`` or ``KeyError`` of a bug among them) keeps its traceback;
- exit 130: interrupted (Ctrl-C): one line ``gearml <command>: interrupted``, also while the command's
  modules are imported (the first seconds: :func:`_interrupted_hook`);
- stdout closed by its reader (``| head``): exit 1 quietly (another broken pipe is an error line);
- warnings: one line each, ``gearml <command>: warning: <message>`` (no source line).
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
import select
import sys
import warnings
from typing import NoReturn

from gearml.errors import UsageError, is_expected

COMMANDS: dict[str, str] = {
    "stiffness": "time-varying mesh stiffness of the paper preset vs the paper's values",
    "modal": "natural frequencies and mode shapes of a gear-set model",
    "simulate": "simulate the dynamic response and write signals and plots",
    "dataset": "generate, import and inspect labelled datasets",
    "sensitivity": "change-percentage sensitivity of the feature bank on a dataset",
    "train": "train and track the learning pipelines (same as python -m gearml.train)",
    "predict": "apply an exported classifier to recordings (same as python -m gearml.predict)",
}

EXIT_OK, EXIT_FAILURE, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def _interrupted_hook(kind, value, traceback, _default=sys.excepthook) -> None:
    """``sys.excepthook``: a Ctrl-C that no command caught (pressed while the modules of a command are
    imported, before its own handling starts) ends in one line and exit 130, not a traceback; every other
    exception goes to the default hook."""
    if not issubclass(kind, KeyboardInterrupt):
        _default(kind, value, traceback)
        return
    try:
        print(f"{_program()}: interrupted", file=sys.stderr, flush=True)
    finally:
        os._exit(EXIT_INTERRUPTED)


def _program() -> str:
    """How the running command is spelt (``gearml predict``, ``python -m gearml.train``)."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    name = getattr(spec, "name", "") or ""
    if name.startswith("gearml.") and name != "gearml.__main__":
        return f"python -m {name}"
    command = next((a for a in sys.argv[1:2] if a in COMMANDS), "")
    return f"gearml {command}".strip()


sys.excepthook = _interrupted_hook


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gearml", description="gearml: damage-status assessment of planetary gearboxes from vibration"
    )
    sub = parser.add_subparsers(dest="command", metavar="command")
    sub.required = True
    for name, help_text in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def _message(exc: BaseException) -> str:
    if isinstance(exc, KeyError) and exc.args:
        return str(exc.args[0])
    text = str(exc).strip() or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename and str(exc.filename) not in text:
        text = f"{exc.filename}: {text}"
    return text


def run_command(name: str, argv: list[str], prog: str | None = None) -> int:
    """Parse ``argv`` for command ``name`` and run it, with the error handling of the module docstring."""
    prog = prog or f"gearml {name}"
    # MLflow's INFO notices ("Creating initial MLflow database tables", "Validating input example ...")
    # are nothing a user can act on; its warnings and errors stay
    os.environ.setdefault("MLFLOW_LOGGING_LEVEL", "WARNING")
    if "mlflow" in sys.modules:  # imported before (a program calling main()): the variable came too late
        import logging

        logging.getLogger("mlflow").setLevel(os.environ["MLFLOW_LOGGING_LEVEL"].upper())
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")  # a bar per model download
    # a tracking server that stops answering mid-run: a few retries, not MLflow's minutes of them
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "3")
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", "20")
    try:
        module = importlib.import_module(f"gearml.commands.{name}")
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    description = COMMANDS[name]
    if prog.startswith("python -m"):  # the module form: "same as" names the other spelling
        description = description.replace(f"(same as {prog})", f"(same as gearml {name})")
    parser = argparse.ArgumentParser(prog=prog, description=description)
    module.configure_parser(parser)
    args = parser.parse_args(argv)  # exits 2 on a usage error
    plain_format = warnings.formatwarning
    warnings.formatwarning = lambda message, category, *_, **__: (  # one line, no source line
        f"{prog}: warning: {message}\n" if issubclass(category, RuntimeWarning | UserWarning)
        else f"{prog}: {category.__name__}: {message}\n"
    )  # fmt: skip
    try:
        return _run(module, args, parser, prog)
    finally:
        warnings.formatwarning = plain_format


def _run(module, args: argparse.Namespace, parser: argparse.ArgumentParser, prog: str) -> int:
    try:
        return int(module.run(args) or 0)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError as exc:
        if os.environ.get("GEARML_DEBUG"):
            raise
        if _stdout_closed():  # stdout's reader went away (| head): stop quietly, as Unix tools do
            _silence_stdout()
            return EXIT_FAILURE
        print(f"{prog}: error: {_message(exc)}", file=sys.stderr)  # another pipe broke
        return EXIT_FAILURE
    except UsageError as exc:
        parser.print_usage(sys.stderr)
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:
        if os.environ.get("GEARML_DEBUG") or not is_expected(exc):
            raise
        first, *rest = _message(exc).splitlines() or [""]
        print(f"{prog}: error: {first}", file=sys.stderr)
        for line in rest:  # a multi-line message (e.g. a migration command) stays readable
            print(f"  {line}" if line.strip() else "", file=sys.stderr)
        return EXIT_FAILURE


def _stdout_closed() -> bool:
    """Whether stdout's reader has gone: the pipe reports an error to poll(); a stdout without a file
    descriptor is asked by flushing it."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        fd = None
    if fd is not None and hasattr(select, "poll"):
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        return any(events & (select.POLLERR | select.POLLHUP) for _, events in poller.poll(0))
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        return True
    return False


def _silence_stdout() -> None:
    """Point file descriptor 1 at /dev/null, so the interpreter's final flush of the broken stdout is
    quiet too (its reader is gone: nothing written there can arrive)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
    except OSError:
        return
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # a stdout without a file descriptor
        pass
    finally:
        os.close(devnull)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] not in COMMANDS:
        parser.parse_args(argv)  # prints usage / error and exits 2
        return EXIT_USAGE
    return run_command(argv[0], argv[1:])


def exit_process(code: int) -> NoReturn:
    """End a command-line process with ``code``. ``gc.freeze()`` first: the interpreter's final
    collections then skip the objects of the ~2,000 modules a command imports (about 0.3 s of a
    2 s prediction); atexit handlers and stream flushing run as usual."""
    gc.freeze()
    raise SystemExit(code)


def console() -> NoReturn:
    """The ``gearml`` console script. Its main module is named ``gearml.__main__`` for the worker
    processes (forkserver), so they never run the script file again: a console script without an
    ``if __name__ == "__main__"`` guard would otherwise start the command once more in every worker."""
    import importlib.machinery

    script = sys.modules.get("__main__")
    if script is not None and getattr(script, "__spec__", None) is None:
        script.__spec__ = importlib.machinery.ModuleSpec("gearml.__main__", None)
    exit_process(main())


if __name__ == "__main__":
    console()
