"""The paper's two-stage planetary gear set: geometry, kinematics, crack model, mesh-stiffness tables.

What the paper fixes (physics.md section 1): drive 700 rpm, f1 = 168 Hz, f2 = 182 Hz,
fs2 = 18.2 Hz, healthy sun2-planet mean stiffness 1.783e9 N/m, crack levels 10..70 % of a 9.42 mm
total crack length starting at the sun-2 tooth root. Everything else is an assumption, each a named
field of ``PaperDesign`` with its unit and reason (see docs/physics.md section 3):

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property, lru_cache

import numpy as np

from gearml.physics.geometry import STEEL, GearPair, Material, SpurGear
from gearml.physics.kinematics import (
    PlanetaryStage,
    PlanetaryTrain,
    TrainKinematics,
    geometric_mesh_phase_offsets_cycles,
)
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


def _check_level(crack_level: float) -> float:
    if isinstance(crack_level, bool) or not isinstance(crack_level, (int, float, np.floating, np.integer)):
        raise TypeError(f"crack_level must be a number (fraction in [0, 1]), got {crack_level!r}")
    c = float(crack_level)
    if not 0.0 <= c <= 1.0:
        raise ValueError(f"crack_level must be a fraction in [0, 1], got {crack_level}")
    return c


@dataclass(frozen=True)
class PaperDesign:
    """Every parameter of the paper's two-stage gear set; SI units (m, rad, Hz).

    Build with ``paper_design(**overrides)``; the derived gears, pairs, kinematics and tables are
    properties.
    """

    speed_rpm: float = 700.0
    """Input (drive, sun-1) shaft speed (rev/min); the ring is held (paper: 700 rpm drive motor)."""
    sun1_teeth: int = 18
    planet1_teeth: int = 27
    ring1_teeth: int = 72
    n_planets_stage1: int = 3
    sun2_teeth: int = 30
    planet2_sun_side_teeth: int = 18
    """Stage-2 planet meshing the sun (assumed; the paper does not give it)."""
    planet2_ring_side_teeth: int = 21
    """Stage-2 planet meshing the ring (assumed)."""
    ring2_teeth: int = 78
    n_planets_stage2: int = 3
    module_stage1_m: float = 3.5e-3
    """Stage-1 module (m), assumed equal to stage 2's."""
    module_stage2_m: float = 3.5e-3
    """Stage-2 module (m): 45 deg crack through the sun-2 root section = 9.38 mm ~ 9.42 mm."""
    face_width_m: float = 0.0416
    """Face width of every gear (m): fitted so the healthy sun2-planet mean is 1.783e9 N/m."""
    pressure_angle_rad: float = math.radians(20.0)
    addendum_coef: float = 1.0
    dedendum_coef: float = 1.25
    material: Material = field(default=STEEL)
    """Steel, E = 206.8 GPa, nu = 0.3 (assumed)."""
    total_crack_length_m: float = 9.42e-3
    """Crack length at crack level 1.0 (m) (paper)."""
    crack_angle_rad: float = math.radians(45.0)
    """Crack angle to the sun-2 tooth centre line (assumed, common in the crack literature)."""
    crack_section_rule: str = "liang"
    """How the crack weakens the tooth sections (see gearml.physics.stiffness.ToothCrack)."""
    gear2_driven_meshes: tuple[str, ...] = ("sun2_planet", "planet_planet", "planet_ring2")
    """Meshes whose gear2 drives (the contact runs from gear2's root to its tip). In the carrier
    frame power flows sun 1 -> planet -> ring in stage 1 and ring -> planets -> sun 2 in stage 2
    (sun 1 input, sun 2 loaded output, ring held)."""
    stiffness_options: StiffnessOptions = field(default_factory=StiffnessOptions)
    """Potential-energy model switches (no fillet foundation for the paper preset)."""

    # --- gears -----------------------------------------------------------------------------------
    def _gear(self, teeth: int, module: float, name: str, internal: bool = False) -> SpurGear:
        return SpurGear(
            teeth,
            module,
            self.face_width_m,
            self.pressure_angle_rad,
            self.addendum_coef,
            self.dedendum_coef,
            internal=internal,
            material=self.material,
            name=name,
        )

    @cached_property
    def gears(self) -> dict[str, SpurGear]:
        """``sun1, planet1, ring1, sun2, planet2_sun_side, planet2_ring_side, ring2``."""
        m1, m2 = self.module_stage1_m, self.module_stage2_m
        return {
            "sun1": self._gear(self.sun1_teeth, m1, "sun1"),
            "planet1": self._gear(self.planet1_teeth, m1, "planet1"),
            "ring1": self._gear(self.ring1_teeth, m1, "ring1", internal=True),
            "sun2": self._gear(self.sun2_teeth, m2, "sun2"),
            "planet2_sun_side": self._gear(self.planet2_sun_side_teeth, m2, "planet2_sun_side"),
            "planet2_ring_side": self._gear(self.planet2_ring_side_teeth, m2, "planet2_ring_side"),
            "ring2": self._gear(self.ring2_teeth, m2, "ring2", internal=True),
        }

    @cached_property
    def pairs(self) -> dict[str, GearPair]:
        """The five meshes (keys ``MESH_NAMES``); gear1 of each is the sun-side gear."""
        g = self.gears
        return {
            "sun1_planet": GearPair(g["sun1"], g["planet1"], name="sun1_planet"),
            "planet_ring1": GearPair(g["planet1"], g["ring1"], name="planet_ring1"),
            "sun2_planet": GearPair(g["sun2"], g["planet2_sun_side"], name="sun2_planet"),
            "planet_planet": GearPair(g["planet2_sun_side"], g["planet2_ring_side"], name="planet_planet"),
            "planet_ring2": GearPair(g["planet2_ring_side"], g["ring2"], name="planet_ring2"),
        }

    # --- layout ------------------------------------------------------------------------------------
    @property
    def carrier_radius_stage1_m(self) -> float:
        """Carrier radius of the stage-1 planets (m) = sun1-planet centre distance."""
        return self.pairs["sun1_planet"].operating_centre_distance_m

    @property
    def carrier_radius_stage2_sun_side_m(self) -> float:
        """Radius of the stage-2 sun-side planet centres (m) = sun2-planet centre distance."""
        return self.pairs["sun2_planet"].operating_centre_distance_m

    @property
    def carrier_radius_stage2_ring_side_m(self) -> float:
        """Radius of the stage-2 ring-side planet centres (m) = ring centre distance."""
        return self.pairs["planet_ring2"].operating_centre_distance_m

    @cached_property
    def planet2_offset_angle_rad(self) -> float:
        """Carrier-frame angle from a sun-side planet to its ring-side partner (rad, > 0).

        From the triangle (sun-side radius, ring-side radius, planet-planet centre distance).
        """
        a = self.carrier_radius_stage2_sun_side_m
        b = self.carrier_radius_stage2_ring_side_m
        c = self.pairs["planet_planet"].operating_centre_distance_m
        cos_g = (a * a + b * b - c * c) / (2 * a * b)
        if not -1.0 < cos_g < 1.0:
            raise ValueError(
                f"stage-2 planets do not close: sun-side radius {a:.4g} m, ring-side radius {b:.4g} m and "
                f"planet-planet distance {c:.4g} m violate the triangle inequality"
            )
        return math.acos(cos_g)

    @property
    def planet_angles_stage1_rad(self) -> np.ndarray:
        """Carrier-frame angles of the stage-1 planets (rad), equally spaced."""
        return 2 * np.pi * np.arange(self.n_planets_stage1) / self.n_planets_stage1

    @property
    def planet_angles_stage2_rad(self) -> dict[str, np.ndarray]:
        """Carrier-frame angles of the stage-2 planets (rad): ``sun_side`` and ``ring_side``."""
        sun_side = 2 * np.pi * np.arange(self.n_planets_stage2) / self.n_planets_stage2
        return {"sun_side": sun_side, "ring_side": sun_side + self.planet2_offset_angle_rad}

    def check_geometry(self) -> None:
        """Raise ValueError if planets overlap each other or the sun/ring, or the stages do not close."""
        g = self.gears
        tol = 1e-9
        # stage 1: sun-planet and planet-ring centre distances must coincide
        a_sp = self.pairs["sun1_planet"].operating_centre_distance_m
        a_pr = self.pairs["planet_ring1"].operating_centre_distance_m
        if abs(a_sp - a_pr) > tol:
            raise ValueError(f"stage 1 does not close: sun-planet {a_sp:.6g} m vs planet-ring {a_pr:.6g} m")
        _ = self.planet2_offset_angle_rad  # raises when the stage-2 triangle does not close
        # planet tip circles must clear every other body
        ang = self.planet_angles_stage2_rad
        rows = (
            (self.carrier_radius_stage2_sun_side_m, ang["sun_side"], g["planet2_sun_side"].tip_radius_m),
            (self.carrier_radius_stage2_ring_side_m, ang["ring_side"], g["planet2_ring_side"].tip_radius_m),
        )
        pts = [(r * math.cos(a), r * math.sin(a), tip) for r, angles, tip in rows for a in angles]
        for i in range(len(pts)):
            for j in range(i + 1, len(pts)):
                d = math.hypot(pts[i][0] - pts[j][0], pts[i][1] - pts[j][1])
                meshing = abs(d - self.pairs["planet_planet"].operating_centre_distance_m) < 1e-9
                if not meshing and d < pts[i][2] + pts[j][2]:
                    raise ValueError(f"stage-2 planets {i} and {j} overlap ({d:.4g} m between centres)")
        r_ring_side = self.carrier_radius_stage2_ring_side_m
        if r_ring_side - g["planet2_ring_side"].tip_radius_m < g["sun2"].tip_radius_m:
            raise ValueError("stage-2 ring-side planets touch the sun")
        if (
            self.carrier_radius_stage2_sun_side_m + g["planet2_sun_side"].tip_radius_m
            > g["ring2"].tip_radius_m
        ):
            raise ValueError("stage-2 sun-side planets touch the ring")
        d1 = 2 * self.carrier_radius_stage1_m * math.sin(math.pi / self.n_planets_stage1)
        if self.n_planets_stage1 > 1 and d1 < 2 * g["planet1"].tip_radius_m:
            raise ValueError("stage-1 planets overlap")

    # --- kinematics ----------------------------------------------------------------------------
    @cached_property
    def train(self) -> PlanetaryTrain:
        s1 = PlanetaryStage(
            "stage1",
            self.sun1_teeth,
            self.ring1_teeth,
            (self.planet1_teeth,),
            self.n_planets_stage1,
            sun="sun1",
        )
        s2 = PlanetaryStage(
            "stage2",
            self.sun2_teeth,
            self.ring2_teeth,
            (self.planet2_sun_side_teeth, self.planet2_ring_side_teeth),
            self.n_planets_stage2,
            sun="sun2",
        )
        return PlanetaryTrain((s1, s2))

    @cached_property
    def kinematics(self) -> TrainKinematics:
        """Ring held, sun 1 at ``speed_rpm``."""
        return self.train.solve({"sun1": self.speed_rpm / 60.0, "ring": 0.0})

    @property
    def mesh_frequencies_hz(self) -> dict[str, float]:
        """Mesh frequency of each mesh (Hz), keys ``MESH_NAMES``."""
        f1 = self.kinematics.stages["stage1"].mesh_frequency_hz
        f2 = self.kinematics.stages["stage2"].mesh_frequency_hz
        return {
            "sun1_planet": f1,
            "planet_ring1": f1,
            "sun2_planet": f2,
            "planet_planet": f2,
            "planet_ring2": f2,
        }

    @property
    def planet_phase_offsets_cycles(self) -> dict[str, np.ndarray]:
        """Per mesh (keys ``MESH_NAMES``), the phase offset of each planet set (cycles), shape (N,)."""
        o1 = self.kinematics.stages["stage1"].planet_phase_offsets_cycles()
        o2 = self.kinematics.stages["stage2"].planet_phase_offsets_cycles()
        return {
            "sun1_planet": o1["sun_planet"],
            "planet_ring1": o1["planet_ring"],
            "sun2_planet": o2["sun_planet"],
            "planet_planet": o2["planet_planet"],
            "planet_ring2": o2["planet_ring"],
        }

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
        p = self.pairs
        st = self.kinematics.stages
        o1 = geometric_mesh_phase_offsets_cycles(
            st["stage1"],
            (p["sun1_planet"], p["planet_ring1"]),
            (self.driver("sun1_planet"), self.driver("planet_ring1")),
        )
        o2 = geometric_mesh_phase_offsets_cycles(
            st["stage2"],
            (p["sun2_planet"], p["planet_planet"], p["planet_ring2"]),
            tuple(self.driver(n) for n in ("sun2_planet", "planet_planet", "planet_ring2")),
            planet_offsets_rad=(0.0, self.planet2_offset_angle_rad),
            planet_radii_m=(self.carrier_radius_stage2_sun_side_m, self.carrier_radius_stage2_ring_side_m),
        )
        return {
            "sun1_planet": o1["sun_planet"],
            "planet_ring1": o1["planet_ring"],
            "sun2_planet": o2["sun_planet"],
            "planet_planet": o2["planet_planet"],
            "planet_ring2": o2["planet_ring"],
        }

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


def paper_design(**overrides) -> PaperDesign:
    """The paper preset, with any field replaced (e.g. ``paper_design(face_width_m=0.04)``)."""
    unknown = set(overrides) - set(PaperDesign.__dataclass_fields__)
    if unknown:
        raise TypeError(f"paper_design: unknown parameters {sorted(unknown)}")
    design = replace(PaperDesign(), **overrides) if overrides else PaperDesign()
    bad = set(design.gear2_driven_meshes) - set(MESH_NAMES)
    if bad:
        raise ValueError(f"gear2_driven_meshes names unknown meshes {sorted(bad)}; meshes are {MESH_NAMES}")
    design.check_geometry()
    return design


@lru_cache(maxsize=64)
def _default_design() -> PaperDesign:
    return paper_design()


def paper_mesh_tables(
    crack_level: float = 0.0, points_per_cycle: int = 200, design: PaperDesign | None = None
) -> dict[str, MeshStiffnessTable]:
    """Mesh-stiffness tables of the paper preset for a sun-2 crack level (fraction in [0, 1]).

    Keys ``MESH_NAMES``; healthy tables have period 1 cycle, the cracked ``sun2_planet`` table
    Z_s2 = 30 cycles with phase 0 at the cracked tooth's first contact. Cached.
    """
    return (design or _default_design()).mesh_tables(crack_level, points_per_cycle)
