"""The paper's two-stage planetary gear set: geometry, kinematics, crack model, mesh-stiffness tables,
read from ``experiments/machines/paper.toml`` (:func:`gearml.physics.presets.paper_machine`).

What the paper fixes (physics.md section 1): drive 700 rpm, f1 = 168 Hz, f2 = 182 Hz,
fs2 = 18.2 Hz, healthy sun2-planet mean stiffness 1.783e9 N/m, crack levels 10..70 % of a 9.42 mm
total crack length starting at the sun-2 tooth root. Everything else is an assumption of the file
(docs/physics.md section 3):

- stage 1: sun 18, planet 27, ring 72, 3 planets (physics.md section 2); stage 2 (double planet):
  sun 30, planets 18 (meshing the sun) and 21 (meshing the ring), ring 78, 3 planet sets. The ring
  is held, sun 1 driven, the carrier is common to both stages.
- module 3.5 mm: a 45 deg crack through the whole root section of the 30-tooth sun
  (2 r_b sin(alpha2) / sin 45 deg = 9.38 mm) then matches the paper's 9.42 mm total crack length.
- face width 41.6 mm (all gears): the value that puts the healthy sun2-planet mean over the
  cracked tooth's mesh duration on the paper's 1.783e9 N/m (the one fitted number; the crack levels
  are not fitted).
- 20 deg pressure angle, standard addendum 1 m / dedendum 1.25 m, no profile shift, steel
  E = 206.8 GPa, nu = 0.3, no fillet-foundation term.

Crack level c (fraction): crack length q = c * 9.42 mm along a straight path at 45 deg to the
tooth centre line, from the root of the loaded flank of one sun-2 tooth.

:class:`PaperDesign` is a view of that machine under the paper's names (gears ``sun1``,
``planet1``, ``ring1``, ``sun2``, ``planet2_sun_side``, ``planet2_ring_side``, ``ring2``; meshes
:data:`MESH_NAMES`); ``paper_design(**overrides)`` takes the names of
``gearml.physics.presets.PAPER_OVERRIDES``.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from gearml.physics.geometry import GearPair, SpurGear
from gearml.physics.kinematics import PlanetaryStage, PlanetaryTrain, TrainKinematics
from gearml.physics.stiffness import (
    MeshStiffnessTable,
    StiffnessOptions,
    ToothCrack,
    cracked_tooth_mean_stiffness,
    mesh_stiffness_table,
)

__all__ = [
    "PaperDesign",
    "paper_design",
    "paper_mesh_tables",
    "PAPER_CRACK_LEVELS",
    "PAPER_MEAN_STIFFNESS_N_PER_M",
    "MESH_NAMES",
]

PAPER_CRACK_LEVELS: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
"""Crack levels of the paper (fractions of the total crack length)."""

PAPER_MEAN_STIFFNESS_N_PER_M: dict[float, float] = {
    0.0: 1.783e9,
    0.1: 1.672e9,
    0.2: 1.564e9,
    0.3: 1.463e9,
    0.4: 1.351e9,
    0.5: 1.234e9,
    0.6: 1.119e9,
    0.7: 0.9889e9,
}
"""Paper's mean sun2-planet mesh stiffness (N/m) per crack level (Sect. 2 of the paper)."""

MESH_NAMES: tuple[str, ...] = ("sun1_planet", "planet_ring1", "sun2_planet", "planet_planet", "planet_ring2")
"""Keys of ``PaperDesign.pairs`` and ``paper_mesh_tables``."""

_MESHES = {  # paper name -> (stage, the stage's mesh key)
    "sun1_planet": ("stage1", "sun_planet"),
    "planet_ring1": ("stage1", "planet_ring"),
    "sun2_planet": ("stage2", "sun_planet"),
    "planet_planet": ("stage2", "planet_planet"),
    "planet_ring2": ("stage2", "planet_ring"),
}
_GEARS = {
    "sun1": "stage1_sun", "planet1": "stage1_planet", "ring1": "stage1_ring", "sun2": "stage2_sun",
    "planet2_sun_side": "stage2_planet1", "planet2_ring_side": "stage2_planet2", "ring2": "stage2_ring",
}  # fmt: skip


def _check_level(crack_level: float) -> float:
    if isinstance(crack_level, bool) or not isinstance(crack_level, (int, float, np.floating, np.integer)):
        raise TypeError(f"crack_level must be a number (fraction in [0, 1]), got {crack_level!r}")
    c = float(crack_level)
    if not 0.0 <= c <= 1.0:
        raise ValueError(f"crack_level must be a fraction in [0, 1], got {crack_level}")
    return c


class PaperDesign:
    """The paper's two-stage gear set under the paper's names, a view of its :class:`Machine`
    (``machine``; SI units: m, rad, Hz). Build with ``paper_design(**overrides)``."""

    def __init__(self, machine):
        self.machine = machine
        self.layout = _layout(machine)

    def __eq__(self, other):
        return isinstance(other, PaperDesign) and other.machine == self.machine

    def __hash__(self):
        return hash(self.machine)

    # --- the file's values under the paper's names -------------------------------------------------
    @property
    def speed_rpm(self) -> float:
        """Input (drive, sun-1) speed the kinematics refer to (rev/min); the ring is held."""
        return self.machine.nominal_speed_rpm

    def _stage(self, name):
        return next(p for p in self.machine.gearbox.planetary if p.name == name)

    sun1_teeth = property(lambda self: self._stage("stage1").sun_teeth)
    planet1_teeth = property(lambda self: self._stage("stage1").planet_teeth[0])
    ring1_teeth = property(lambda self: self._stage("stage1").ring_teeth)
    n_planets_stage1 = property(lambda self: self._stage("stage1").n_planets)
    sun2_teeth = property(lambda self: self._stage("stage2").sun_teeth)
    planet2_sun_side_teeth = property(lambda self: self._stage("stage2").planet_teeth[0])
    planet2_ring_side_teeth = property(lambda self: self._stage("stage2").planet_teeth[1])
    ring2_teeth = property(lambda self: self._stage("stage2").ring_teeth)
    n_planets_stage2 = property(lambda self: self._stage("stage2").n_planets)
    module_stage1_m = property(lambda self: self.gears["sun1"].module_m)
    module_stage2_m = property(lambda self: self.gears["sun2"].module_m)
    face_width_m = property(lambda self: self.gears["sun2"].face_width_m)
    pressure_angle_rad = property(lambda self: self.gears["sun2"].pressure_angle_rad)
    addendum_coef = property(lambda self: self.gears["sun2"].addendum_coef)
    dedendum_coef = property(lambda self: self.gears["sun2"].dedendum_coef)
    material = property(lambda self: self.gears["sun2"].material)

    @property
    def total_crack_length_m(self) -> float:
        """Crack length at crack level 1.0 (m) (paper: 9.42 mm)."""
        from gearml.physics.damage import full_crack_length_m

        return full_crack_length_m(self.machine, "stage2_sun")

    crack_angle_rad = property(lambda self: self.machine.crack_model.angle_rad)
    crack_section_rule = property(lambda self: self.machine.crack_model.section_rule)

    @property
    def stiffness_options(self) -> StiffnessOptions:
        s = self.machine.stiffness
        return StiffnessOptions(s.fillet_foundation, None, s.improved, s.shear_factor)

    @cached_property
    def gear2_driven_meshes(self) -> tuple[str, ...]:
        """Meshes whose gear2 drives (the contact runs from gear2's root to its tip), from the power
        flow: in the carrier frame power flows sun 1 -> planet -> ring in stage 1 and ring -> planets ->
        sun 2 in stage 2 (sun 1 input, sun 2 loaded output, ring held)."""
        from gearml.physics.build import mesh_drivers

        drivers = mesh_drivers(self.machine)
        return tuple(n for n, (st, key) in _MESHES.items() if drivers[f"{st}_{key}_1"] == 2)

    # --- gears -----------------------------------------------------------------------------------
    @cached_property
    def gears(self) -> dict[str, SpurGear]:
        """``sun1, planet1, ring1, sun2, planet2_sun_side, planet2_ring_side, ring2``."""
        return {name: self.machine.gear(gear).spur_gear() for name, gear in _GEARS.items()}

    @cached_property
    def pairs(self) -> dict[str, GearPair]:
        """The five meshes (keys ``MESH_NAMES``); gear1 of each is the sun-side gear."""
        out = {}
        for name, (stage, key) in _MESHES.items():
            pair = self.layout.stages[stage].pairs[key]
            out[name] = GearPair(pair.gear1, pair.gear2, name=name)
        return out

    # --- layout ------------------------------------------------------------------------------------
    @property
    def carrier_radius_stage1_m(self) -> float:
        """Carrier radius of the stage-1 planets (m) = sun1-planet centre distance."""
        return self.layout.stages["stage1"].planet_radii_m[0]

    @property
    def carrier_radius_stage2_sun_side_m(self) -> float:
        """Radius of the stage-2 sun-side planet centres (m) = sun2-planet centre distance."""
        return self.layout.stages["stage2"].planet_radii_m[0]

    @property
    def carrier_radius_stage2_ring_side_m(self) -> float:
        """Radius of the stage-2 ring-side planet centres (m) = ring centre distance."""
        return self.layout.stages["stage2"].planet_radii_m[1]

    @property
    def planet2_offset_angle_rad(self) -> float:
        """Carrier-frame angle from a sun-side planet to its ring-side partner (rad, > 0), from the
        triangle (sun-side radius, ring-side radius, planet-planet centre distance)."""
        return self.layout.stages["stage2"].planet_offsets_rad[1]

    @property
    def planet_angles_stage1_rad(self) -> np.ndarray:
        """Carrier-frame angles of the stage-1 planets (rad)."""
        return np.asarray(self.layout.stages["stage1"].angles_rad)

    @property
    def planet_angles_stage2_rad(self) -> dict[str, np.ndarray]:
        """Carrier-frame angles of the stage-2 planets (rad): ``sun_side`` and ``ring_side``."""
        sun_side = np.asarray(self.layout.stages["stage2"].angles_rad)
        return {"sun_side": sun_side, "ring_side": sun_side + self.planet2_offset_angle_rad}

    def check_geometry(self) -> None:
        """Raise ValueError if planets overlap each other or the sun/ring, or the stages do not close
        (the machine's layout checks, run when the design is built)."""
        _layout(self.machine).stages  # noqa: B018

    # --- kinematics ----------------------------------------------------------------------------
    @cached_property
    def train(self) -> PlanetaryTrain:
        s1, s2 = self._stage("stage1"), self._stage("stage2")
        return PlanetaryTrain((
            PlanetaryStage("stage1", s1.sun_teeth, s1.ring_teeth, s1.planet_teeth, s1.n_planets, sun="sun1"),
            PlanetaryStage("stage2", s2.sun_teeth, s2.ring_teeth, s2.planet_teeth, s2.n_planets, sun="sun2"),
        ))  # fmt: skip

    @cached_property
    def kinematics(self) -> TrainKinematics:
        """Ring held, sun 1 at ``speed_rpm``."""
        return self.train.solve({"sun1": self.speed_rpm / 60.0, "ring": 0.0})

    @property
    def mesh_frequencies_hz(self) -> dict[str, float]:
        """Mesh frequency of each mesh (Hz), keys ``MESH_NAMES``."""
        return {n: self.kinematics.stages[st].mesh_frequency_hz for n, (st, _) in _MESHES.items()}

    @property
    def planet_phase_offsets_cycles(self) -> dict[str, np.ndarray]:
        """Per mesh (keys ``MESH_NAMES``), the phase offset of each planet set (cycles), shape (N,)."""
        offsets = {
            st: self.kinematics.stages[st].planet_phase_offsets_cycles() for st in ("stage1", "stage2")
        }
        return {n: offsets[st][key] for n, (st, key) in _MESHES.items()}

    def driver(self, mesh: str) -> int:
        """Driving gear (1 or 2) of a mesh (see ``gear2_driven_meshes``)."""
        if mesh not in MESH_NAMES:
            raise ValueError(f"mesh must be one of {MESH_NAMES}, got {mesh!r}")
        return 2 if mesh in self.gear2_driven_meshes else 1

    @cached_property
    def mesh_phase_offsets_cycles(self) -> dict[str, np.ndarray]:
        """``planet_phase_offsets_cycles`` plus the phase between the meshes of one planet (cycles).

        The sun offsets are the kinematic ones; the planet-planet and ring offsets get their
        fraction from the tooth geometry of each planet (see
        ``gearml.physics.kinematics.geometric_mesh_phase_offsets_cycles``).
        """
        from gearml.physics.kinematics import geometric_mesh_phase_offsets_cycles

        out = {}
        for stage in ("stage1", "stage2"):
            names = [n for n, (st, _) in _MESHES.items() if st == stage]
            lay = self.layout.stages[stage]
            geo = geometric_mesh_phase_offsets_cycles(
                self.kinematics.stages[stage], [self.pairs[n] for n in names],
                [self.driver(n) for n in names],
                planet_offsets_rad=lay.planet_offsets_rad, planet_radii_m=lay.planet_radii_m,
            )  # fmt: skip
            out.update({n: geo[_MESHES[n][1]] for n in names})
        return out

    # --- crack and stiffness -----------------------------------------------------------------
    def crack(self, crack_level: float) -> ToothCrack | None:
        """The sun-2 crack at a crack level (fraction of ``total_crack_length_m``); None when 0."""
        c = _check_level(crack_level)
        if c == 0.0:
            return None
        return ToothCrack(c * self.total_crack_length_m, self.crack_angle_rad, self.crack_section_rule)

    def mesh_tables(
        self, crack_level: float = 0.0, points_per_cycle: int = 200
    ) -> dict[str, MeshStiffnessTable]:
        """Tables for the five meshes (keys ``MESH_NAMES``); only ``sun2_planet`` carries the crack."""
        c = _check_level(crack_level)
        out = {}
        for name, pair in self.pairs.items():
            crack = self.crack(c) if name == "sun2_planet" else None
            out[name] = mesh_stiffness_table(
                pair, points_per_cycle, crack, 1, self.stiffness_options, name, self.driver(name)
            )
        return out

    def cracked_tooth_mean_stiffness(self, crack_level: float) -> float:
        """Mean sun2-planet stiffness over the cracked tooth's mesh duration (N/m)."""
        return cracked_tooth_mean_stiffness(
            self.pairs["sun2_planet"], self.crack(crack_level), 1, self.stiffness_options
        )

    def comparison(self, crack_levels: tuple[float, ...] = PAPER_CRACK_LEVELS):
        """DataFrame: crack_level, mean_stiffness (N/m), paper (N/m), relative_error."""
        import pandas as pd

        rows = []
        for c in crack_levels:
            k = self.cracked_tooth_mean_stiffness(c)
            paper = PAPER_MEAN_STIFFNESS_N_PER_M.get(round(float(c), 6), float("nan"))
            rows.append(
                {
                    "crack_level": float(c),
                    "mean_stiffness": k,
                    "paper": paper,
                    "relative_error": (k - paper) / paper,
                }
            )
        return pd.DataFrame(rows)


def _layout(machine):
    from gearml.physics.layout import MachineLayout

    layout = MachineLayout(machine)
    _ = layout.stages  # the layout checks (closing, clearances) run now
    return layout


def paper_design(**overrides) -> PaperDesign:
    """The paper preset, with any of ``gearml.physics.presets.PAPER_OVERRIDES`` replaced (e.g.
    ``paper_design(face_width_m=0.04)``)."""
    from gearml.physics.presets import paper_machine

    try:
        machine = paper_machine(**overrides)
    except TypeError as exc:
        raise TypeError(str(exc).replace("paper preset", "paper_design")) from None
    return _cached_design(machine)


_DESIGNS: dict = {}


def _cached_design(machine) -> PaperDesign:
    if machine not in _DESIGNS:
        if len(_DESIGNS) > 64:
            _DESIGNS.clear()
        _DESIGNS[machine] = PaperDesign(machine)
    return _DESIGNS[machine]


def paper_mesh_tables(
    crack_level: float = 0.0, points_per_cycle: int = 200, design: PaperDesign | None = None
) -> dict[str, MeshStiffnessTable]:
    """Mesh-stiffness tables of the paper preset for a sun-2 crack level (fraction in [0, 1]).

    Keys ``MESH_NAMES``; healthy tables have period 1 cycle, the cracked ``sun2_planet`` table
    Z_s2 = 30 cycles with phase 0 at the cracked tooth's first contact. Cached.
    """
    return (design or paper_design()).mesh_tables(crack_level, points_per_cycle)
