"""One machine description for any gear train: planetary stages and fixed-axis stages, each gear's
geometry, shafts, bearings, sensors and the speed range (read from TOML by :func:`load_machine`;
format and examples: ``docs/physics.md`` section 7 and ``experiments/machines/``).

A :class:`Machine` is the one source of everything the pipeline knows about a gearbox:

- ``machine.gearbox``: the kinematics (:class:`gearml.physics.gearbox.Gearbox`): shaft speed ratios,
  mesh orders, every gear's rotation, mesh and fault orders (``gear_lines``; the classical indicators'
  ``GearSpec`` fields by ``gearbox.gear_spec_fields(gear, speed_rpm)``), bearing fault orders,
  tachometer, speed range;
- ``machine.gearset(damage)``: the lumped-parameter dynamic model (:class:`gearml.physics.gearset.GearSet`)
  with the mesh stiffness of every mesh from the improved potential-energy method and the tooth
  damage of :mod:`gearml.physics.damage` (:func:`gearml.physics.build.build_gearset`);
- ``machine.gear(name)``: the tooth geometry of a gear (``spur_gear()`` gives the
  :class:`~gearml.physics.geometry.SpurGear` the stiffness is computed from).

A file with the kinematic keys only (the former gearbox format: shafts, gears, meshes, planetary
stages, tachometer, bearing fault geometry) is a machine description too; it gives orders but no
dynamic model (building one names the first missing value).

Gear names: fixed-axis gears as given; the gears of planetary stage ``S`` are ``S_sun``, ``S_ring``,
``S_planet`` (``S_planet1``/``S_planet2`` for a double planet: sun side, ring side). Bodies of the
dynamic model: one per shaft (named after it; a shaft with a torsional stiffness: one per gear, named
after the gear), planet ``k`` of set ``i`` is ``<planet gear>_<i>``, and ``housing``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

from gearml.errors import InputError
from gearml.physics.gearbox import Gearbox
from gearml.physics.geometry import STEEL, Material, SpurGear

__all__ = [
    "GearGeometry",
    "ShaftDynamics",
    "BearingSupport",
    "StageDynamics",
    "MeshDynamics",
    "SensorSpec",
    "MotorSpec",
    "HousingSpec",
    "MeshDefaults",
    "StiffnessSettings",
    "CrackModel",
    "Machine",
    "load_machine",
    "machine_from_dict",
    "STEEL",
]

SENSOR_KINDS = ("accelerometer", "torsional")
PHASINGS = ("geometric", "kinematic")
HOUSING = "housing"


def _positive(value, what: str, allow_none: bool = False, allow_zero: bool = False) -> None:
    if value is None and allow_none:
        return
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (value == 0 and not allow_zero):
        kind = "non-negative" if allow_zero else "positive"
        raise InputError(f"{what} must be a {kind} number, got {value!r}")


@dataclass(frozen=True)
class GearGeometry:
    """One gear's tooth geometry and body (SI). ``module_m`` and ``face_width_m`` are None in a
    kinematic-only description. Optional overrides of the solid-disc body (``mass_kg``,
    ``inertia_kg_m2`` or ``inertia_over_r2_kg``, ``base_radius_m``) serve lumped-parameter benchmarks
    (Lin & Parker 1999) whose values do not come from a tooth geometry."""

    name: str
    teeth: int
    module_m: float | None = None
    face_width_m: float | None = None
    pressure_angle_rad: float = math.radians(20.0)
    addendum_coef: float = 1.0
    dedendum_coef: float = 1.25
    profile_shift: float = 0.0
    internal: bool = False
    material: Material = STEEL
    bore_radius_m: float = 0.0
    """Hub bore (m): the disc is an annulus; the fillet-foundation term uses it."""
    rim_thickness_m: float | None = None
    """Internal gears: rim outside the pitch circle (m); default 5 modules."""
    base_radius_m: float | None = None
    mass_kg: float | None = None
    inertia_kg_m2: float | None = None
    inertia_over_r2_kg: float | None = None
    full_crack_length_m: float | None = None
    """Crack length at crack level 1 (m); default the straight path across the root section at the
    crack angle, 2 h_c / sin(nu) (:mod:`gearml.physics.damage`)."""

    def __post_init__(self):
        where = f"gear {self.name!r}"
        for key in ("module_m", "face_width_m", "base_radius_m", "mass_kg", "rim_thickness_m"):
            _positive(getattr(self, key), f"{where}: {key}", allow_none=True)
        for key in ("inertia_kg_m2", "inertia_over_r2_kg", "full_crack_length_m"):
            _positive(getattr(self, key), f"{where}: {key}", allow_none=True)
        _positive(self.bore_radius_m, f"{where}: bore_radius_m", allow_zero=True)
        if self.inertia_kg_m2 is not None and self.inertia_over_r2_kg is not None:
            raise InputError(f"{where}: give inertia_kg_m2 or inertia_over_r2_kg, not both")

    @property
    def has_geometry(self) -> bool:
        return self.module_m is not None and self.face_width_m is not None

    def spur_gear(self) -> SpurGear:
        """The :class:`SpurGear` of this gear (``InputError`` naming the missing key if the description
        gives no tooth geometry)."""
        missing = [k for k in ("module_m", "face_width_m") if getattr(self, k) is None]
        if missing:
            raise InputError(
                f"gear {self.name!r} has no {missing[0]}: the description gives its kinematics only; "
                f"add {missing[0]} (or module_mm / face_width_mm) to the gear, its stage or [defaults]"
            )
        try:
            return SpurGear(
                self.teeth, self.module_m, self.face_width_m, self.pressure_angle_rad, self.addendum_coef,
                self.dedendum_coef, self.profile_shift, self.internal, self.material, self.name,
            )  # fmt: skip
        except (TypeError, ValueError) as exc:
            raise InputError(f"gear {self.name!r}: {exc}") from None

    def reference_radius_m(self) -> float:
        """The radius of its ``u = r·θ`` coordinate: the base radius (m)."""
        if self.base_radius_m is not None:
            return self.base_radius_m
        return self.spur_gear().base_radius_m

    def body_mass(self) -> tuple[float, float]:
        """(mass kg, inertia kg m²): the overrides, else a solid disc of the pitch diameter times the
        face width (an annulus inside the bore) or, for an internal gear, a rim of ``rim_thickness_m``
        outside the pitch circle."""
        if self.mass_kg is not None and (
            self.inertia_kg_m2 is not None or self.inertia_over_r2_kg is not None
        ):
            if self.inertia_kg_m2 is not None:
                return self.mass_kg, self.inertia_kg_m2
            return self.mass_kg, self.inertia_over_r2_kg * self.reference_radius_m() ** 2
        gear = self.spur_gear()
        rho, width, r = self.material.density_kg_per_m3, gear.face_width_m, gear.pitch_radius_m
        if gear.internal:
            r_out = r + (self.rim_thickness_m if self.rim_thickness_m is not None else 5.0 * gear.module_m)
            m = rho * math.pi * (r_out**2 - r**2) * width
            inertia = 0.5 * m * (r**2 + r_out**2)
        elif self.bore_radius_m > 0.0:
            if self.bore_radius_m >= gear.root_radius_m:
                raise InputError(f"gear {self.name!r}: bore_radius_m reaches the root circle")
            m = rho * math.pi * (r**2 - self.bore_radius_m**2) * width
            inertia = 0.5 * m * (r**2 + self.bore_radius_m**2)
        else:
            m = rho * math.pi * r**2 * width
            inertia = 0.5 * m * r**2
        return (self.mass_kg if self.mass_kg is not None else m), inertia


@dataclass(frozen=True)
class ShaftDynamics:
    """A shaft's dynamic data: ``held`` (by the housing: speed 0; its torsional stiffness then ties it
    to the housing); ``torsional_stiffness_nm_per_rad`` between consecutive gears on it (None: rigid,
    one body) or, alternatively, ``torsional_stiffness_n_per_m`` in ``u = r·θ`` units of its first
    gear; ``torsional_damping_s`` (c = μ·k; default the bearings'); added ``mass_kg``,
    ``inertia_kg_m2`` (a carrier: its own)."""

    name: str
    held: bool = False
    torsional_stiffness_nm_per_rad: float | None = None
    torsional_stiffness_n_per_m: float | None = None
    torsional_damping_s: float | None = None
    mass_kg: float = 0.0
    inertia_kg_m2: float = 0.0

    def __post_init__(self):
        where = f"shaft {self.name!r}"
        _positive(self.torsional_stiffness_nm_per_rad, f"{where}: torsional_stiffness_nm_per_rad", True)
        _positive(self.torsional_stiffness_n_per_m, f"{where}: torsional_stiffness_n_per_m", True)
        if self.torsional_stiffness_nm_per_rad is not None and self.torsional_stiffness_n_per_m is not None:
            raise InputError(f"{where}: give torsional_stiffness_nm_per_rad or _n_per_m, not both")
        _positive(self.torsional_damping_s, f"{where}: torsional_damping_s", True, True)
        _positive(self.mass_kg, f"{where}: mass_kg", allow_zero=True)
        _positive(self.inertia_kg_m2, f"{where}: inertia_kg_m2", allow_zero=True)

    @property
    def flexible(self) -> bool:
        """One body per gear, joined by the torsional stiffness (a held shaft's ties it to the housing)."""
        given = (
            self.torsional_stiffness_nm_per_rad is not None or self.torsional_stiffness_n_per_m is not None
        )
        return given and not self.held


@dataclass(frozen=True)
class BearingSupport:
    """A bearing's support of its shaft: radial stiffness (N/m, isotropic) and damping c = μ·k
    (``damping_s``, default ``[defaults] bearing_damping_s``); on a shaft with several bodies,
    ``gear`` names the gear whose body it carries. Fault geometry lives in the kinematic
    ``gearbox.bearings``."""

    name: str
    shaft: str
    radial_stiffness_n_per_m: float | None = None
    damping_s: float | None = None
    gear: str | None = None

    def __post_init__(self):
        _positive(self.radial_stiffness_n_per_m, f"bearing {self.name!r}: radial_stiffness_n_per_m", True)
        _positive(self.damping_s, f"bearing {self.name!r}: damping_s", True, True)


@dataclass(frozen=True)
class MeshDefaults:
    """Defaults of every mesh and bearing: mesh damping c = μ·k(t) (``mesh_damping_s``, s), backlash
    (m; ``math.inf``: no back-flank contact; None: linear, never losing contact), transmission-error
    amplitude (m) and bearing damping μ_b (s)."""

    mesh_damping_s: float = 0.0
    backlash_m: float | None = math.inf
    transmission_error_m: float = 0.0
    bearing_damping_s: float = 0.0


@dataclass(frozen=True)
class MeshDynamics:
    """A fixed-axis mesh's layout and overrides: ``angle_rad`` the direction from gear a's centre to
    gear b's (housing frame); constant ``stiffness_n_per_m`` instead of the potential-energy curve;
    damping, backlash and transmission error (None: the defaults)."""

    name: str
    angle_rad: float = 0.0
    stiffness_n_per_m: float | None = None
    damping_s: float | None = None
    backlash_m: float | None = None
    linear: bool = False
    transmission_error_m: float | None = None


@dataclass(frozen=True)
class StageDynamics:
    """A planetary stage's layout and dynamic data: ``carrier_radius_m`` (the sun-planet centre
    distance by default), planet bearings (N/m, μ s), planet pin errors ((body, radial m, tangential
    m), ...), a constant ``mesh_stiffness_n_per_m`` and ``pressure_angle_rad`` of the line of action
    for lumped benchmarks, mesh damping/backlash overrides, and ``phasing``: ``"geometric"`` (the phase
    between a planet's meshes read off its teeth) or ``"kinematic"`` (integer planet offsets only)."""

    name: str
    carrier_radius_m: float | None = None
    planet_bearing_stiffness_n_per_m: float | None = None
    planet_bearing_damping_s: float | None = None
    pin_errors_m: tuple[tuple[str, float, float], ...] = ()
    mesh_stiffness_n_per_m: float | None = None
    mesh_damping_s: float | None = None
    backlash_m: float | None = None
    linear: bool = False
    phasing: str = "geometric"

    def __post_init__(self):
        if self.phasing not in PHASINGS:
            raise InputError(f"planetary stage {self.name!r}: phasing must be one of {PHASINGS}")


@dataclass(frozen=True)
class SensorSpec:
    """An output channel: ``kind="accelerometer"``: the fixed-frame acceleration of ``body`` along
    ``direction_rad`` (None: ``SimulationOptions.sensor_direction_rad``), on the housing at
    ``position_m``; ``kind="torsional"``: ü = r·θ̈ of ``body`` (m/s²)."""

    name: str
    body: str
    kind: str = "accelerometer"
    direction_rad: float | None = None
    position_m: tuple[float, float] | None = None

    def __post_init__(self):
        if self.kind not in SENSOR_KINDS:
            raise InputError(f"sensor {self.name!r}: kind must be one of {SENSOR_KINDS}, got {self.kind!r}")
        if self.position_m is not None and self.body != HOUSING:
            raise InputError(f"sensor {self.name!r}: position_m is for sensors on the housing")


@dataclass(frozen=True)
class MotorSpec:
    """The drive: a torsional spring (N·m/rad) from the motor (turning at the nominal speed) to the
    input shaft's first body, damped so the lowest mode (the drive line's) has ``damping_ratio``."""

    stiffness_nm_per_rad: float
    damping_ratio: float = 0.0

    def __post_init__(self):
        _positive(self.stiffness_nm_per_rad, "[motor] stiffness_nm_per_rad")
        if not 0.0 <= self.damping_ratio < 1.0:
            raise InputError(f"[motor] damping_ratio must be in [0, 1), got {self.damping_ratio!r}")


@dataclass(frozen=True)
class HousingSpec:
    """A rigid housing body (planar: x, y, rotation) on mounts to the ground; the bearings of the
    fixed-axis shafts sit in it and accelerometers on it read its motion at their position."""

    mass_kg: float
    inertia_kg_m2: float
    mount_stiffness_n_per_m: float
    mount_torsional_stiffness_nm_per_rad: float
    mount_damping_s: float = 0.0

    def __post_init__(self):
        for key in (
            "mass_kg",
            "inertia_kg_m2",
            "mount_stiffness_n_per_m",
            "mount_torsional_stiffness_nm_per_rad",
        ):
            _positive(getattr(self, key), f"[housing] {key}")
        _positive(self.mount_damping_s, "[housing] mount_damping_s", allow_zero=True)


@dataclass(frozen=True)
class StiffnessSettings:
    """Potential-energy model switches (``improved``: root-to-base-circle segment; the Sainsot fillet
    foundation, which needs every external gear's ``bore_radius_m``) and the table resolution."""

    improved: bool = True
    fillet_foundation: bool = False
    shear_factor: float = 1.2
    points_per_cycle: int = 200


@dataclass(frozen=True)
class CrackModel:
    """Tooth-root crack model of the description: crack angle to the tooth centre line (rad) and
    the effective-section rule (:class:`gearml.physics.stiffness.ToothCrack`)."""

    angle_rad: float = math.radians(45.0)
    section_rule: str = "liang"


@dataclass(frozen=True)
class Machine:
    """A gear train, read from one description (build with :func:`load_machine`). SI units."""

    gearbox: Gearbox
    gears: tuple[GearGeometry, ...]
    shafts: tuple[ShaftDynamics, ...]
    bearings: tuple[BearingSupport, ...] = ()
    meshes: tuple[MeshDynamics, ...] = ()
    stages: tuple[StageDynamics, ...] = ()
    sensors: tuple[SensorSpec, ...] = ()
    motor: MotorSpec | None = None
    housing: HousingSpec | None = None
    load_shaft: str | None = None
    nominal_speed_rpm: float | None = None
    nominal_load_nm: float | None = None
    rated_torque_nm: float = math.inf
    drag_torque_nm: float = 0.0
    defaults: MeshDefaults = field(default_factory=MeshDefaults)
    stiffness: StiffnessSettings = field(default_factory=StiffnessSettings)
    crack_model: CrackModel = field(default_factory=CrackModel)
    assumptions: tuple[tuple[str, str], ...] = ()
    source: str = field(default="", compare=False)

    @property
    def name(self) -> str:
        return self.gearbox.name

    @cached_property
    def _gears(self) -> dict[str, GearGeometry]:
        return {g.name: g for g in self.gears}

    def gear(self, name: str) -> GearGeometry:
        if name not in self._gears:
            raise InputError(f"machine {self.name!r} has no gear {name!r}; gears are {list(self._gears)}")
        return self._gears[name]

    def shaft(self, name: str) -> ShaftDynamics:
        for s in self.shafts:
            if s.name == name:
                return s
        raise InputError(f"machine {self.name!r} has no shaft {name!r}")

    def stage(self, name: str) -> StageDynamics:
        return next(s for s in self.stages if s.name == name)

    def mesh(self, name: str) -> MeshDynamics:
        return next(m for m in self.meshes if m.name == name)

    @property
    def gear_lines(self):
        """Every gear's rotation, mesh and fault orders (``gearbox.gear_lines``)."""
        return self.gearbox.gear_lines

    def gearset(self, damage=(), **options):
        """The dynamic model with ``damage`` (:func:`gearml.physics.build.build_gearset`)."""
        from gearml.physics.build import build_gearset

        return build_gearset(self, damage, **options)


def machine_from_dict(data: dict, source: str = "machine") -> Machine:
    """A :class:`Machine` from a parsed TOML table (``source`` names the file in messages)."""
    from gearml.physics.machine_file import parse_machine

    return parse_machine(data, source)


def load_machine(path) -> Machine:
    """Read a machine TOML file (``docs/physics.md`` section 7; examples in ``experiments/machines/``).
    Parsed files are cached by path and modification time (machines are immutable)."""
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        if path.exists():  # a folder, a pipe (reading it would wait for a writer)
            raise InputError(f"{path}: not a file (a machine file is a TOML file)")
        raise FileNotFoundError(f"{path}: no such machine file")
    return _load_cached(str(path.resolve()), path.stat().st_mtime_ns, str(path))


_CACHE: dict[tuple[str, int], Machine] = {}


def _load_cached(resolved: str, mtime_ns: int, shown: str) -> Machine:
    key = (resolved, mtime_ns)
    if key not in _CACHE:
        from gearml.configfile import read_file

        if len(_CACHE) > 64:
            _CACHE.clear()
        _CACHE[key] = machine_from_dict(read_file(resolved), shown)
    return _CACHE[key]
