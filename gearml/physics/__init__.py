"""physics stage of the gearml pipeline: one machine description (planetary and fixed-axis stages),
gear geometry and mesh stiffness with tooth damage, the lumped-parameter dynamic model, modal
analysis and the fast solver.

Names are imported lazily (the numba kernels load on first use); the simulator entry point is
``gearml.physics.simulate.simulate`` (the sub-module of the same name).
"""

from __future__ import annotations

import importlib

_LAZY = {
    "GearSet": "gearml.physics.gearset",
    "Body": "gearml.physics.gearset",
    "Mesh": "gearml.physics.gearset",
    "Support": "gearml.physics.gearset",
    "load_gearset": "gearml.physics.gearset",
    "Coupling": "gearml.physics.gearset",
    "Sensor": "gearml.physics.gearset",
    "Machine": "gearml.physics.machine",
    "load_machine": "gearml.physics.machine",
    "machine_from_dict": "gearml.physics.machine",
    "build_gearset": "gearml.physics.build",
    "Damage": "gearml.physics.damage",
    "parse_damage": "gearml.physics.damage",
    "lin_parker_1999": "gearml.physics.presets",
    "paper_gearset": "gearml.physics.presets",
    "paper_machine": "gearml.physics.presets",
    "PAPER_OVERRIDES": "gearml.physics.presets",
    "modal_analysis": "gearml.physics.modal",
    "ModalResult": "gearml.physics.modal",
    "OperatingCondition": "gearml.physics.simulate",
    "SimulationOptions": "gearml.physics.simulate",
    "SimulationResult": "gearml.physics.simulate",
    "SimulationDivergedError": "gearml.physics.simulate",
    "simulate_batch": "gearml.physics.simulate",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'gearml.physics' has no attribute {name!r}")
