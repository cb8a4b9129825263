"""The kinematics of a machine: shafts, gears, meshes, planetary stages, bearings and their orders.

Any gearbox: fixed-axis meshes (external or internal), planetary stages (simple or double-planet,
any member held or none, compound trains sharing shafts), an input (reference) shaft with its
allowed speed range, an optional tachometer and optional rolling bearings. It is the kinematic part
of a machine description (:mod:`gearml.physics.machine`, ``machine.gearbox``); :func:`load_gearbox`
reads any machine file, the kinematic keys alone included (``docs/physics.md`` section 7, examples in
``experiments/machines/`` and ``experiments/gearboxes/``). ``gear_spec_fields`` gives a gear's data
for the classical (TSA) indicators.

Every characteristic frequency is given as an **order** of the input shaft: frequency / input-shaft
frequency, so it holds at every speed. Shaft speed ratios are signed (a fixed-axis external mesh
reverses the direction); the other orders are magnitudes.

- shaft: speed ratio ω / ω_input, from the linear system of the mesh conditions
  (Z_a ω_a = −Z_b ω_b external, +Z_b ω_b internal) and, per planetary stage, Willis' equation
  (``gearml.physics.kinematics.PlanetaryStage.willis_ratio``), with held members at 0.
- mesh order: Z |ω| (fixed axis); Z_sun |ω_sun − ω_carrier| (planetary, one per stage), from
  ``gearml.physics.kinematics.StageKinematics``.
- gear: ``sync_order`` = the rotation a time-synchronous average follows: |ω| of its shaft (fixed
  axis) or its rotation relative to the carrier (planetary gears); ``mesh_order`` = teeth ·
  sync_order; ``fault_order`` = local tooth fault: mates · |ω| (fixed axis: a tooth meets each mating
  gear once a turn), N |ω_s − ω_c| (sun), N |ω_r − ω_c| (ring), |ω_p − ω_c| (planet, one flank),
  the planetary ones from ``StageKinematics``; ``sideband_order`` = fault_order / sync_order
  (an integer: the sideband spacing in the gear's own synchronous orders).
- bearing (inner race on the shaft, outer race held; d element, D pitch diameter, φ contact angle,
  n elements, f_r the shaft's order): FTF = f_r/2 (1 − d/D cos φ), BPFO = n FTF,
  BPFI = n f_r/2 (1 + d/D cos φ), BSF = f_r D/(2d) (1 − (d/D cos φ)²) (one element turn; a spall
  striking both races repeats at 2 BSF).

The paper's set: ``paper_gearbox()`` (the kinematics of ``experiments/machines/paper.toml``) gives at
700 rpm f1 = 168 Hz, f2 = 182 Hz, fs2 = 18.2 Hz.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import pandas as pd

from gearml.errors import InputError
from gearml.physics.kinematics import PlanetaryStage, PlanetaryTrain, StageKinematics

__all__ = [
    "Gear",
    "Mesh",
    "PlanetarySet",
    "Tachometer",
    "Bearing",
    "Gearbox",
    "GearLines",
    "load_gearbox",
    "gearbox_from_dict",
    "paper_gearbox",
    "BEARING_FAULTS",
]

BEARING_FAULTS = ("ftf", "bpfo", "bpfi", "bsf")
PLANETARY_MEMBERS = ("sun", "ring", "carrier")
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_MM_PER_IN = 25.4


def _clean(x: float) -> float:
    """Round off the linear solve's last digits (and -0.0, and the round-off of a held shaft's 0): orders
    are exact ratios of tooth counts."""
    return 0.0 if abs(x) < 1e-12 else float(f"{x:.13g}") + 0.0


def _check_name(name, what: str) -> str:
    if not isinstance(name, str) or not _NAME.match(name) or "__" in name:
        raise InputError(
            f"{what} {name!r} is not a valid name: letters, digits and single underscores, starting "
            "with a letter (names become feature names '<name>__<indicator>')"
        )
    return name


def _check_int(value, what: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise InputError(f"{what} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_positive(value, what: str) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise InputError(f"{what} must be a positive number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Gear:
    """A fixed-axis gear: tooth count and the shaft it sits on."""

    name: str
    teeth: int
    shaft: str


@dataclass(frozen=True)
class Mesh:
    """A fixed-axis mesh of two gears; ``internal`` when one is an internal (ring) gear."""

    name: str
    gears: tuple[str, str]
    internal: bool = False


@dataclass(frozen=True)
class PlanetarySet:
    """A planetary stage: sun, ring and planet teeth (``(Zp,)`` simple, ``(Zp_sun_side, Zp_ring_side)``
    double planet), number of planet sets, the shaft of each member and which member is held.

    The held member (``fixed``) has no shaft or a held one (``Gearbox.held_shafts``, e.g. one ring
    body shared by two stages); the others name a shaft each. Its gears are named
    ``<name>_sun``, ``<name>_ring``, ``<name>_planet`` (``_planet1``/``_planet2`` for a double planet).
    """

    name: str
    sun_teeth: int
    ring_teeth: int
    planet_teeth: tuple[int, ...]
    n_planets: int
    carrier_shaft: str | None
    sun_shaft: str | None = None
    ring_shaft: str | None = None
    fixed: str | None = "ring"
    planet_angles_rad: tuple[float, ...] | None = None
    """Carrier-frame angle of each planet set (rad), counter-clockwise; None: equally spaced."""

    def shaft_of(self, member: str) -> str | None:
        return getattr(self, f"{member}_shaft")

    @property
    def planet_names(self) -> tuple[str, ...]:
        if len(self.planet_teeth) == 1:
            return (f"{self.name}_planet",)
        return tuple(f"{self.name}_planet{i + 1}" for i in range(len(self.planet_teeth)))

    @property
    def stage(self) -> PlanetaryStage:
        """The ``gearml.physics.kinematics`` stage (runs its assembly check)."""
        return PlanetaryStage(
            self.name,
            self.sun_teeth,
            self.ring_teeth,
            tuple(self.planet_teeth),
            self.n_planets,
            self.planet_angles_rad,
            sun=f"{self.name}_sun",
            ring=f"{self.name}_ring",
            carrier=f"{self.name}_carrier",
        )


@dataclass(frozen=True)
class Tachometer:
    """Tachometer on ``shaft`` giving ``pulses_per_rev`` pulses per revolution; ``channel``: the name of
    its pulse train in simulated recordings (``gearml.physics.tachometer``)."""

    shaft: str
    pulses_per_rev: int
    channel: str = "tach"


@dataclass(frozen=True)
class Bearing:
    """Rolling bearing on ``shaft`` (inner race turns with it, outer race held); SI units."""

    name: str
    shaft: str
    n_elements: int
    element_diameter_m: float
    pitch_diameter_m: float
    contact_angle_rad: float = 0.0

    def fault_orders_per_shaft_rev(self) -> dict[str, float]:
        """FTF, BPFO, BPFI, BSF in orders of the bearing's own shaft (module docstring formulas)."""
        r = self.element_diameter_m / self.pitch_diameter_m * math.cos(self.contact_angle_rad)
        ftf = 0.5 * (1.0 - r)
        return {
            "ftf": ftf,
            "bpfo": self.n_elements * ftf,
            "bpfi": self.n_elements * 0.5 * (1.0 + r),
            "bsf": self.pitch_diameter_m / (2.0 * self.element_diameter_m) * (1.0 - r * r),
        }


@dataclass(frozen=True)
class GearLines:
    """Where one gear's lines are, in input-shaft orders (see the module docstring)."""

    name: str
    kind: str  # "fixed_axis", "sun", "ring", "planet"
    teeth: int
    mesh: str
    shaft: str | None  # its shaft (planets: the carrier's; a held ring: None)
    rotation_order: float  # signed absolute speed / input speed
    sync_order: float  # |rotation the TSA follows| / input speed
    mesh_order: float  # teeth * sync_order
    fault_order: float
    sideband_order: int  # fault_order / sync_order


@dataclass(frozen=True)
class Gearbox:
    """A gearbox (frozen): build with :func:`load_gearbox`, :func:`gearbox_from_dict` or directly.

    Construction checks the names and solves the speed ratios; an underdetermined, inconsistent or
    unassemblable gearbox raises ``InputError`` naming the problem.
    """

    name: str
    shafts: tuple[str, ...]
    input_shaft: str
    speed_min_rpm: float
    speed_max_rpm: float
    gears: tuple[Gear, ...] = ()
    meshes: tuple[Mesh, ...] = ()
    planetary: tuple[PlanetarySet, ...] = ()
    tachometer: Tachometer | None = None
    bearings: tuple[Bearing, ...] = ()
    description: str = field(default="", compare=False)
    held_shafts: tuple[str, ...] = ()
    """Shafts held by the housing (speed 0), e.g. a ring gear's body shared by two stages."""

    def __post_init__(self):
        self._validate()
        _ = self.shaft_orders  # solve now: a bad gearbox fails at construction

    # -- validation ---------------------------------------------------------------------------
    def _validate(self) -> None:
        _check_name(self.name.replace("-", "_"), "gearbox name")
        if not self.shafts:
            raise InputError("gearbox has no shafts")
        names: dict[str, str] = {}

        def register(name, what):
            _check_name(name, what)
            if name in names:
                raise InputError(f"{what} name {name!r} is already used by a {names[name]}")
            names[name] = what

        for s in self.shafts:
            register(s, "shaft")
        shafts = set(self.shafts)

        def need_shaft(shaft, what):
            if shaft not in shafts:
                raise InputError(f"{what}: shaft {shaft!r} is not declared; shafts are {list(self.shafts)}")

        need_shaft(self.input_shaft, "input_shaft")
        for h in self.held_shafts:
            need_shaft(h, "held shaft")
        if self.input_shaft in self.held_shafts:
            raise InputError(f"input_shaft {self.input_shaft!r} is held: the input shaft must turn")
        lo, hi = self.speed_min_rpm, self.speed_max_rpm
        _check_positive(lo, "speed_min_rpm")
        _check_positive(hi, "speed_max_rpm")
        if lo >= hi:
            raise InputError(f"speed_min_rpm ({lo:g}) must be below speed_max_rpm ({hi:g})")
        for g in self.gears:
            register(g.name, "gear")
            _check_int(g.teeth, f"gear {g.name!r}: teeth", 1)
            need_shaft(g.shaft, f"gear {g.name!r}")
        gear_names = {g.name for g in self.gears}
        for m in self.meshes:
            register(m.name, "mesh")
            if len(m.gears) != 2 or m.gears[0] == m.gears[1]:
                raise InputError(f"mesh {m.name!r}: gears must be two different gear names, got {m.gears!r}")
            for g in m.gears:
                if g not in gear_names:
                    raise InputError(
                        f"mesh {m.name!r}: gear {g!r} is not declared; gears are {sorted(gear_names)}"
                    )
        meshed = {g for m in self.meshes for g in m.gears}
        lonely = sorted(gear_names - meshed)
        if lonely:
            raise InputError(f"gear(s) {lonely} are in no mesh")
        for p in self.planetary:
            register(p.name, "planetary stage")
            for member_gear in (f"{p.name}_sun", f"{p.name}_ring", *p.planet_names):
                register(member_gear, "planetary gear")
            if p.fixed is not None and p.fixed not in PLANETARY_MEMBERS:
                raise InputError(
                    f"planetary stage {p.name!r}: fixed must be one of {list(PLANETARY_MEMBERS)}, "
                    f"got {p.fixed!r}"
                )
            for member in PLANETARY_MEMBERS:
                shaft = p.shaft_of(member)
                if member == p.fixed and shaft is not None and shaft not in self.held_shafts:
                    raise InputError(
                        f"planetary stage {p.name!r}: the {member} is fixed, so it has no shaft or a held "
                        f"one; remove {member}_shaft = {shaft!r} or declare the shaft held = true"
                    )
                if member != p.fixed:
                    if shaft is None:
                        raise InputError(f"planetary stage {p.name!r}: {member}_shaft is missing")
                    need_shaft(shaft, f"planetary stage {p.name!r} {member}_shaft")
            try:
                _ = p.stage
            except (TypeError, ValueError) as exc:
                raise InputError(f"planetary stage {p.name!r}: {exc}") from None
        if self.tachometer is not None:
            need_shaft(self.tachometer.shaft, "tachometer")
            _check_int(self.tachometer.pulses_per_rev, "tachometer pulses_per_rev", 1)
        for b in self.bearings:
            register(b.name, "bearing")
            need_shaft(b.shaft, f"bearing {b.name!r}")
            _check_int(b.n_elements, f"bearing {b.name!r}: n_elements", 1)
            d = _check_positive(b.element_diameter_m, f"bearing {b.name!r}: element diameter")
            pd_ = _check_positive(b.pitch_diameter_m, f"bearing {b.name!r}: pitch diameter")
            if d >= pd_:
                raise InputError(f"bearing {b.name!r}: element diameter must be below the pitch diameter")
            if not 0.0 <= b.contact_angle_rad < math.pi / 2:
                raise InputError(f"bearing {b.name!r}: contact angle must be in [0, 90) degrees")

    # -- kinematics ---------------------------------------------------------------------------
    @cached_property
    def shaft_orders(self) -> dict[str, float]:
        """Signed speed ratio ω / ω_input of every shaft."""
        index = {s: i for i, s in enumerate(self.shafts)}
        teeth = {g.name: g.teeth for g in self.gears}
        shaft_of = {g.name: g.shaft for g in self.gears}
        rows, labels = [], []
        first = np.zeros(len(index))
        first[index[self.input_shaft]] = 1.0
        rows.append(first)
        labels.append("input")
        for h in self.held_shafts:
            row = np.zeros(len(index))
            row[index[h]] = 1.0
            rows.append(row)
            labels.append(f"held shaft {h!r}")
        for m in self.meshes:
            a, b = m.gears
            row = np.zeros(len(index))
            row[index[shaft_of[a]]] += teeth[a]
            row[index[shaft_of[b]]] += -teeth[b] if m.internal else teeth[b]
            rows.append(row)
            labels.append(f"mesh {m.name!r}")
        for p in self.planetary:
            w = p.stage.willis_ratio  # (ws - wc) - W (wr - wc) = 0, held members contribute 0
            row = np.zeros(len(index))
            for member, coef in (("sun", 1.0), ("ring", -w), ("carrier", w - 1.0)):
                shaft = p.shaft_of(member)
                if shaft is not None:
                    row[index[shaft]] += coef
            rows.append(row)
            labels.append(f"planetary stage {p.name!r}")
        a = np.asarray(rows)
        a /= np.abs(a).max(axis=1, keepdims=True).clip(min=1e-300)  # rows of similar scale
        rhs = np.zeros(len(rows))
        rhs[0] = 1.0  # the input; held shafts 0
        if np.linalg.matrix_rank(a) < len(index):
            _, _, vt = np.linalg.svd(a)
            free = [s for s, v in zip(self.shafts, vt[-1], strict=True) if abs(v) > 1e-9]
            raise InputError(
                f"gearbox {self.name!r}: the speeds of shaft(s) {free} are not determined by the input "
                "shaft, the meshes and the planetary stages"
            )
        speeds, *_ = np.linalg.lstsq(a, rhs, rcond=None)
        speeds += np.linalg.lstsq(a, rhs - a @ speeds, rcond=None)[0]  # one refinement step
        resid = a @ speeds - rhs
        if np.abs(resid).max() > 1e-9 * max(1.0, np.abs(a).max()):
            bad = labels[int(np.argmax(np.abs(resid)))]
            raise InputError(f"gearbox {self.name!r}: the speed conditions contradict each other (at {bad})")
        return {s: _clean(speeds[index[s]]) for s in self.shafts}

    def member_order(self, stage: PlanetarySet, member: str) -> float:
        shaft = stage.shaft_of(member)
        return 0.0 if shaft is None else self.shaft_orders[shaft]

    @cached_property
    def stage_kinematics(self) -> dict[str, StageKinematics]:
        """Per planetary stage, ``gearml.physics.kinematics`` at an input speed of 1 Hz (Hz = orders)."""
        out = {}
        for p in self.planetary:
            st = p.stage
            speeds = {st.sun: self.member_order(p, "sun"), st.carrier: self.member_order(p, "carrier")}
            out[p.name] = PlanetaryTrain((st,)).solve(speeds).stages[p.name]
        return out

    @cached_property
    def mesh_orders(self) -> dict[str, float]:
        """Mesh order of every fixed-axis mesh and planetary stage."""
        teeth = {g.name: g.teeth for g in self.gears}
        shaft_of = {g.name: g.shaft for g in self.gears}
        out = {m.name: teeth[m.gears[0]] * abs(self.shaft_orders[shaft_of[m.gears[0]]]) for m in self.meshes}
        out.update({name: k.mesh_frequency_hz for name, k in self.stage_kinematics.items()})
        return {k: _clean(v) for k, v in out.items()}

    @cached_property
    def gear_lines(self) -> dict[str, GearLines]:
        """Every gear's :class:`GearLines`, fixed-axis gears first, then each stage's sun, ring, planets."""
        out = {}
        mates = {g.name: 0 for g in self.gears}
        mesh_of = {}
        for m in self.meshes:
            for g in m.gears:
                mates[g] += 1
                mesh_of.setdefault(g, m.name)
        for g in self.gears:
            w = self.shaft_orders[g.shaft]
            out[g.name] = GearLines(
                g.name, "fixed_axis", g.teeth, mesh_of[g.name], g.shaft, w, abs(w), g.teeth * abs(w),
                mates[g.name] * abs(w), mates[g.name],
            )  # fmt: skip
        for p in self.planetary:
            k = self.stage_kinematics[p.name]
            n = p.n_planets
            rel_sun, rel_ring = abs(k.sun_relative_speed_hz), abs(k.ring_relative_speed_hz)
            out[f"{p.name}_sun"] = GearLines(
                f"{p.name}_sun", "sun", p.sun_teeth, p.name, p.sun_shaft, k.sun_speed_hz, rel_sun,
                k.mesh_frequency_hz, k.sun_fault_frequency_hz, n,
            )  # fmt: skip
            out[f"{p.name}_ring"] = GearLines(
                f"{p.name}_ring", "ring", p.ring_teeth, p.name, p.ring_shaft, k.ring_speed_hz, rel_ring,
                k.mesh_frequency_hz, k.ring_fault_frequency_hz, n,
            )  # fmt: skip
            for name, z, w, rel, fault in zip(
                p.planet_names, p.planet_teeth, k.planet_speeds_hz, k.planet_relative_speeds_hz,
                k.planet_fault_frequencies_hz, strict=True,
            ):  # fmt: skip
                out[name] = GearLines(
                    name, "planet", z, p.name, p.carrier_shaft, w, abs(rel), k.mesh_frequency_hz, fault, 1
                )
        return {
            k: GearLines(
                g.name, g.kind, g.teeth, g.mesh, g.shaft, _clean(g.rotation_order), _clean(g.sync_order),
                _clean(g.mesh_order), _clean(g.fault_order), g.sideband_order,
            )
            for k, g in out.items()
        }  # fmt: skip

    @cached_property
    def bearing_orders(self) -> dict[str, dict[str, float]]:
        """Per bearing, FTF/BPFO/BPFI/BSF in input-shaft orders."""
        return {
            b.name: {
                k: v * abs(self.shaft_orders[b.shaft]) for k, v in b.fault_orders_per_shaft_rev().items()
            }
            for b in self.bearings
        }

    def gear_spec_fields(self, gear: str, speed_rpm: float) -> dict[str, float | int]:
        """What a gear's classical (TSA) indicators need at input speed ``speed_rpm`` (checked against
        the range): ``rotation_frequency_hz`` (the rotation its TSA follows: its shaft, or relative to
        the carrier), ``mesh_order`` (its teeth) and ``sideband_order`` (fault / rotation), the fields of
        ``gearml.features.classical.GearSpec``."""
        if gear not in self.gear_lines:
            raise InputError(f"gearbox {self.name!r} has no gear {gear!r}; gears are {list(self.gear_lines)}")
        g = self.gear_lines[gear]
        speed_hz = float(self.check_speed(speed_rpm)) / 60.0
        return {
            "rotation_frequency_hz": g.sync_order * speed_hz,
            "mesh_order": g.teeth,
            "sideband_order": g.sideband_order,
        }

    # -- speed ----------------------------------------------------------------------------------
    def check_speed(self, speed_rpm) -> np.ndarray:
        """``speed_rpm`` (scalar or array, input shaft) as a float array; ``InputError`` naming the
        gearbox's range if any value is outside [speed_min_rpm, speed_max_rpm] or not finite."""
        s = np.asarray(speed_rpm, dtype=float)
        bad = ~np.isfinite(s) | (s < self.speed_min_rpm) | (s > self.speed_max_rpm)
        if bad.any():
            vals = np.atleast_1d(s)[np.atleast_1d(bad)][:5].tolist()
            raise InputError(
                f"speed_rpm {vals} outside gearbox {self.name!r} range "
                f"{self.speed_min_rpm:g}-{self.speed_max_rpm:g} rpm (speed_min_rpm/speed_max_rpm)"
            )
        return s

    # -- tables ---------------------------------------------------------------------------------
    def orders(self, speed_rpm: float | None = None) -> pd.DataFrame:
        """Every characteristic order: columns component, kind, quantity, order (input orders) and,
        given ``speed_rpm`` (checked against the range), frequency_hz."""
        rows = [("shaft", s, "speed_ratio", w) for s, w in self.shaft_orders.items()]
        rows += [("mesh", m, "mesh", o) for m, o in self.mesh_orders.items()]
        for g in self.gear_lines.values():
            rows += [
                ("gear", g.name, "rotation", g.rotation_order),
                ("gear", g.name, "sync", g.sync_order),
                ("gear", g.name, "fault", g.fault_order),
            ]
        for b, faults in self.bearing_orders.items():
            rows += [("bearing", b, k, v) for k, v in faults.items()]
        out = pd.DataFrame(rows, columns=["kind", "component", "quantity", "order"])
        if speed_rpm is not None:
            hz = float(self.check_speed(speed_rpm)) / 60.0
            out["frequency_hz"] = out["order"].abs() * hz
        return out

    def to_dataframe(self) -> pd.DataFrame:
        """The description, one row per gear (and bearing): kind, teeth, shaft/mesh and its orders."""
        rows = [
            {
                "component": g.name, "kind": g.kind, "teeth": g.teeth, "mesh": g.mesh, "shaft": g.shaft,
                "rotation_order": g.rotation_order, "sync_order": g.sync_order, "mesh_order": g.mesh_order,
                "fault_order": g.fault_order, "sideband_order": g.sideband_order,
            }
            for g in self.gear_lines.values()
        ]  # fmt: skip
        for b in self.bearings:
            rows.append(
                {"component": b.name, "kind": "bearing", "shaft": b.shaft, **self.bearing_orders[b.name]}
            )
        return pd.DataFrame(rows)


# -- files ----------------------------------------------------------------------------------------
def gearbox_from_dict(data: dict, source: str = "gearbox") -> Gearbox:
    """The kinematic :class:`Gearbox` of a machine description (a parsed TOML table; ``source`` names
    the file in messages). Kinematic-only files (shafts, gears, meshes, planetary stages, tachometer,
    bearings without dynamics) are machine descriptions too: see :mod:`gearml.physics.machine`."""
    from gearml.physics.machine import machine_from_dict

    return machine_from_dict(data, source).gearbox


def load_gearbox(path) -> Gearbox:
    """The kinematic :class:`Gearbox` of a machine (or gearbox) TOML file (``docs/physics.md``
    section 7; examples in ``experiments/machines/`` and ``experiments/gearboxes/``)."""
    from gearml.physics.machine import load_machine

    return load_machine(path).gearbox


def paper_gearbox() -> Gearbox:
    """The paper's two-stage planetary set: the kinematic part of ``experiments/machines/paper.toml``
    (ring held in both stages, one carrier, sun 1 on the input shaft, sun 2 on the output shaft)."""
    from gearml.physics.presets import paper_machine

    return paper_machine().gearbox
