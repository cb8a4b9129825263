"""``python -m gearml.train``: the same as ``gearml train`` (:mod:`gearml.commands.train`)."""

from __future__ import annotations

import sys

from gearml.cli import run_command


def main(argv: list[str] | None = None) -> int:
    return run_command("train", list(sys.argv[1:] if argv is None else argv), prog="python -m gearml.train")


if __name__ == "__main__":
    raise SystemExit(main())
