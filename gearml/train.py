"""``python -m gearml.train``: the same as ``gearml train`` (:mod:`gearml.commands.train`)."""

from __future__ import annotations

from gearml.cli import exit_process
from gearml.commands.train import main

if __name__ == "__main__":
    exit_process(main())
