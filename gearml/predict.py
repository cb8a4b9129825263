"""``python -m gearml.predict``: the same as ``gearml predict`` (:mod:`gearml.commands.predict`)."""

from __future__ import annotations

from gearml.cli import exit_process
from gearml.commands.predict import main

if __name__ == "__main__":
    exit_process(main())
