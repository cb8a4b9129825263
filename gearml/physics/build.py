"""A machine description turned into the lumped-parameter model: :func:`build_gearset`.

Bodies (3 DOF each, ``x``, ``y``, ``u = r·θ``): one per shaft (a rigid shaft carries all its gears as
sections of one body; a shaft with a torsional stiffness has one body per gear, joined by torsional
springs in the order the gears are declared), one per planet of every planetary stage, the housing.
The bodies of a planetary stage are written in its carrier's frame, fixed-axis gears in the housing
frame; a rigid body whose gears mesh in two frames is refused (give its shaft a torsional stiffness).

Supports: each bearing's radial stiffness under its body (to the housing body when there is one and
the body is in the housing frame, else to the ground); a held shaft's torsional stiffness to the
ground; planet bearings to their carrier's pins (with the pin errors); the shafts' torsion; the
housing's mounts; the motor's torsional spring on the input shaft's first body, damped so the lowest
mode has the motor's damping ratio. The load torque (plus drag) acts on the load shaft's last body
against its rotation.

Meshes: the potential-energy stiffness of every pair (or a constant), damage on any gear
(:mod:`gearml.physics.damage`); the driving gear of each mesh from the power flow (the gear that
delivers power to the mesh in the mesh's frame, at the static load); the mesh phases from the
kinematics (planet phasing; ``phasing="geometric"`` adds the phase between a planet's meshes read off
its teeth) and, for fixed-axis meshes that share a gear, the angle between them around it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable

import numpy as np

from gearml.errors import InputError
from gearml.physics.damage import Damage, resolve_gear, tooth_damage
from gearml.physics.gearset import Body, Coupling, GearSet, Mesh, Sensor, Support
from gearml.physics.kinematics import geometric_mesh_phase_offsets_cycles
from gearml.physics.layout import MachineLayout
from gearml.physics.machine import HOUSING, Machine
from gearml.physics.stiffness import StiffnessOptions, mesh_stiffness_table
from gearml.physics.tachometer import TachometerSensor

HOUSING_RADIUS_M = 1.0
"""Reference radius of the housing's rotation coordinate (u = 1 m × θ)."""
FLANK_LOAD_NM = 1000.0
"""Load at which the loaded flanks and the drivers are read off the static solution (signs only)."""


def mesh_drivers(machine: Machine) -> dict[str, int]:
    """The driving gear (1: the mesh's first gear, the sun-side one in a planetary stage) of every mesh
    of ``machine``, from the power flow at the static load."""
    b = _Builder(machine, (), None)
    b.add_bodies()
    supports, couplings = b.supports()
    specs = b.mesh_specs()
    return b._drivers(b._model(specs, supports, couplings, {}, {}), specs)


def build_gearset(machine: Machine, damage: Iterable[Damage] = (), name: str | None = None) -> GearSet:
    """The :class:`GearSet` of ``machine`` with ``damage`` (a :class:`~gearml.physics.damage.Damage`
    or several, at most one per gear and per mesh); ``InputError`` naming what is missing or wrong."""
    if isinstance(damage, Damage):
        damage = (damage,)
    damage = tuple(resolve_gear(machine, d) for d in damage)
    if len({d.gear for d in damage}) != len(damage):
        raise InputError(
            f"machine {machine.name!r}: at most one damage per gear, got {[d.label for d in damage]}"
        )
    return _Builder(machine, damage, name).gearset()


class _Builder:
    def __init__(self, machine: Machine, damage: tuple[Damage, ...], name: str | None):
        self.m, self.damage, self.gb = machine, damage, machine.gearbox
        self.name = name or machine.name + "".join(f"-{d.label}" for d in damage if not d.is_healthy)
        self.layout = MachineLayout(machine)
        self.orders = self.gb.shaft_orders
        self.options = StiffnessOptions(machine.stiffness.fillet_foundation, None, machine.stiffness.improved,
                                        machine.stiffness.shear_factor)  # fmt: skip
        self.bodies: list[Body] = []
        self.body_of_gear: dict[str, str] = {}  # gear (planets: "<gear>_<i>") -> body
        self.frame: dict[str, str | None] = {}  # body -> carrier body whose frame it is in (None: housing)
        self.speed: dict[str, float] = {}  # body -> absolute speed (input orders)
        self.shaft_of: dict[str, str] = {}  # body -> shaft (planets: none)
        self.planet_gears = {g for p in self.gb.planetary for g in p.planet_names}

    # ----------------------------------------------------------------------------------- bodies
    def _shaft_gears(self) -> dict[str, list[tuple[str, str | None]]]:
        """shaft -> [(gear, carrier of its meshes' frame or None)] in declaration order."""
        out: dict[str, list] = {s.name: [] for s in self.m.shafts}
        for p in self.gb.planetary:
            for member in ("sun", "ring"):
                shaft = p.shaft_of(member)
                if shaft is None:
                    raise InputError(
                        f"machine {self.m.name!r}: planetary stage {p.name!r}: its {member} needs a shaft to "
                        "be "
                        f"simulated (a held member: a [[shafts]] entry with held = true)"
                    )
                out[shaft].append((f"{p.name}_{member}", p.carrier_shaft))
        for g in self.gb.gears:
            out[g.shaft].append((g.name, None))
        return out

    def _carrier_stages(self) -> dict[str, list]:
        out: dict[str, list] = {}
        for p in self.gb.planetary:
            if p.carrier_shaft is None:
                raise InputError(f"machine {self.m.name!r}: planetary stage {p.name!r} needs a carrier_shaft")
            out.setdefault(p.carrier_shaft, []).append(p)
        return out

    def add_bodies(self) -> None:
        gears_on, carriers = self._shaft_gears(), self._carrier_stages()
        centres = self.layout.fixed_axis.centres_m if self.gb.meshes else {}
        for shaft in self.m.shafts:
            gears = gears_on[shaft.name]
            if shaft.name in carriers:
                self._add_carrier(shaft, carriers[shaft.name])
                if gears and not shaft.flexible:
                    raise InputError(
                        f"machine {self.m.name!r}: shaft {shaft.name!r} is a carrier and carries gears "
                        f"{[g for g, _ in gears]}: give it a torsional_stiffness_nm_per_rad (each gear then "
                        "is a body joined to the carrier by the shaft's torsion)"
                    )
                for gear, frame in gears:
                    self._add_gear_body(gear, shaft, [gear], frame, centres.get(shaft.name))
                continue
            if not gears:
                raise InputError(
                    f"machine {self.m.name!r}: shaft {shaft.name!r} carries no gear and no planets"
                )
            groups = [[g] for g in gears] if shaft.flexible and len(gears) > 1 else [gears]
            for group in groups:
                frames = {f for _, f in group}
                if len(frames) > 1:
                    raise InputError(
                        f"machine {self.m.name!r}: shaft {shaft.name!r} carries gears meshing in different "
                        f"frames ({[g for g, _ in group]}: a planetary stage turns with its carrier, "
                        "fixed-axis meshes do not): give the shaft a torsional_stiffness_nm_per_rad so each "
                        "gear is a body"
                    )
                body = shaft.name if len(groups) == 1 else group[0][0]
                self._add_gear_body(body, shaft, [g for g, _ in group], frames.pop(), centres.get(shaft.name))
        for p in self.gb.planetary:
            self._add_planets(p)
        if self.m.housing is not None:
            h = self.m.housing
            self.bodies.append(Body(HOUSING, "housing", h.mass_kg, h.inertia_kg_m2 / HOUSING_RADIUS_M**2,
                                    HOUSING_RADIUS_M, frame_rev_per_input_rev=0.0))  # fmt: skip
            self.frame[HOUSING], self.speed[HOUSING] = None, 0.0

    def _frame_rate(self, carrier: str | None) -> float:
        return 0.0 if carrier is None else self.orders[carrier]

    def _add_gear_body(self, name, shaft, gears, carrier, centre) -> None:
        geometry = [self.m.gear(g) for g in gears]
        mass = inertia = 0.0
        for g in geometry:
            mg, ig = g.body_mass()
            mass, inertia = mass + mg, inertia + ig
        if shaft.name not in self.shaft_of.values():  # the shaft's own mass and inertia, on its first body
            mass, inertia = mass + shaft.mass_kg, inertia + shaft.inertia_kg_m2
        radius = geometry[0].reference_radius_m()
        kinds = {"sun": "sun", "ring": "ring"}
        kind = kinds.get(gears[0].rsplit("_", 1)[-1], "gear") if carrier is not None else "gear"
        orbit, angle = (
            (0.0, 0.0) if centre is None else (math.hypot(*centre), math.atan2(centre[1], centre[0]))
        )
        self.bodies.append(Body(name, kind, mass, inertia / radius**2, radius, teeth=geometry[0].teeth,
                                orbit_radius_m=orbit, angle_rad=angle,
                                frame_rev_per_input_rev=self._frame_rate(carrier)))  # fmt: skip
        for g in gears:
            self.body_of_gear[g] = name
        self.frame[name], self.speed[name] = carrier, self.orders[shaft.name]
        self.shaft_of[name] = shaft.name

    def _add_carrier(self, shaft, stages) -> None:
        layout = self.layout.stages[stages[0].name]
        radius = layout.planet_radii_m[0]
        if shaft.mass_kg <= 0 or shaft.inertia_kg_m2 <= 0:
            raise InputError(
                f"machine {self.m.name!r}: carrier shaft {shaft.name!r} needs mass_kg and inertia_kg_m2 "
                "(the carrier's own)"
            )
        self.bodies.append(Body(shaft.name, "carrier", shaft.mass_kg, shaft.inertia_kg_m2 / radius**2, radius,
                                frame_rev_per_input_rev=self.orders[shaft.name]))  # fmt: skip
        self.frame[shaft.name], self.speed[shaft.name] = shaft.name, self.orders[shaft.name]
        self.shaft_of[shaft.name] = shaft.name

    def _add_planets(self, p) -> None:
        layout = self.layout.stages[p.name]
        kin = self.gb.stage_kinematics[p.name]
        dyn = self.m.stage(p.name)
        pins = {body: (r, t) for body, r, t in dyn.pin_errors_m}
        for i, psi in enumerate(layout.angles_rad):
            for k, gear in enumerate(p.planet_names):
                body = f"{gear}_{i + 1}"
                g = self.m.gear(gear)
                mass, inertia = g.body_mass()
                radius = g.reference_radius_m()
                self.bodies.append(Body(
                    body, "planet", mass, inertia / radius**2, radius, teeth=g.teeth,
                    orbit_radius_m=layout.planet_radii_m[k],
                    angle_rad=float(psi + layout.planet_offsets_rad[k]),
                    pin_error_m=pins.pop(body, (0.0, 0.0)), carrier=p.carrier_shaft,
                    frame_rev_per_input_rev=self.orders[p.carrier_shaft],
                ))  # fmt: skip
                self.body_of_gear[body] = body
                self.frame[body], self.speed[body] = p.carrier_shaft, kin.planet_speeds_hz[k]
        if pins:
            raise InputError(
                f"machine {self.m.name!r}: planetary stage {p.name!r}: pin_errors_m names unknown planets "
                f"{sorted(pins)}; its planets are "
                f"{[f'{g}_{i + 1}' for i in range(p.n_planets) for g in p.planet_names]}"
            )

    # --------------------------------------------------------------------------------- supports
    def supports(self) -> tuple[list[Support], list[Coupling]]:
        m, d = self.m, self.m.defaults
        supports, couplings = [], []
        housing = m.housing is not None
        by_name = {b.name: b for b in self.bodies}
        for b in m.bearings:
            if b.radial_stiffness_n_per_m is None:
                continue
            body = self._bearing_body(b)
            k = b.radial_stiffness_n_per_m
            c = (d.bearing_damping_s if b.damping_s is None else b.damping_s) * k
            if housing and self.frame[body] is None:
                couplings.append(Coupling(body, HOUSING, "radial", k, c))
            else:
                supports.append(Support(body, "radial", k, c))
        for s in m.shafts:
            if not s.held:
                continue
            body = self._first_body(s.name)
            r = by_name[body].radius_m
            k = s.torsional_stiffness_n_per_m
            if k is None:
                if s.torsional_stiffness_nm_per_rad is None:
                    raise InputError(
                        f"machine {self.m.name!r}: held shaft {s.name!r} needs "
                        "torsional_stiffness_nm_per_rad (or _n_per_m), its mounting to the housing"
                    )
                k = s.torsional_stiffness_nm_per_rad / r**2
            mu = d.bearing_damping_s if s.torsional_damping_s is None else s.torsional_damping_s
            if housing and self.frame[body] is None:
                couplings.append(Coupling(body, HOUSING, "torsional", k * r**2, mu * k * r**2))
            else:
                supports.append(Support(body, "torsional", k, mu * k))
        for p in self.gb.planetary:
            dyn = m.stage(p.name)
            if dyn.planet_bearing_stiffness_n_per_m is None:
                raise InputError(
                    f"machine {self.m.name!r}: planetary stage {p.name!r} needs "
                    "planet_bearing_stiffness_n_per_m"
                )
            k = dyn.planet_bearing_stiffness_n_per_m
            mu = d.bearing_damping_s if dyn.planet_bearing_damping_s is None else dyn.planet_bearing_damping_s
            for i in range(p.n_planets):
                for gear in p.planet_names:
                    supports.append(Support(f"{gear}_{i + 1}", "radial", k, mu * k))
        for s in m.shafts:
            bodies = self._bodies_of(s.name)
            if len(bodies) < 2 or s.held:
                continue
            k_t = s.torsional_stiffness_nm_per_rad
            if k_t is None:
                k_t = s.torsional_stiffness_n_per_m * by_name[bodies[0]].radius_m ** 2
            mu = d.bearing_damping_s if s.torsional_damping_s is None else s.torsional_damping_s
            for a, b in zip(bodies[:-1], bodies[1:], strict=True):
                couplings.append(Coupling(a, b, "torsional", k_t, mu * k_t))
        if housing:
            h = m.housing
            supports.append(Support(HOUSING, "radial", h.mount_stiffness_n_per_m,
                                    h.mount_damping_s * h.mount_stiffness_n_per_m))  # fmt: skip
            k_u = h.mount_torsional_stiffness_nm_per_rad / HOUSING_RADIUS_M**2
            supports.append(Support(HOUSING, "torsional", k_u, h.mount_damping_s * k_u))
        if m.motor is not None:
            body = self._first_body(self.gb.input_shaft)
            supports.append(
                Support(body, "torsional", m.motor.stiffness_nm_per_rad / by_name[body].radius_m ** 2, 0.0)
            )
        return supports, couplings

    def _bodies_of(self, shaft: str) -> list[str]:
        return [b.name for b in self.bodies if self.shaft_of.get(b.name) == shaft]

    def _first_body(self, shaft: str) -> str:
        return self._bodies_of(shaft)[0]

    def _last_body(self, shaft: str) -> str:
        return self._bodies_of(shaft)[-1]

    def _bearing_body(self, bearing) -> str:
        bodies = self._bodies_of(bearing.shaft)
        if len(bodies) == 1:
            return bodies[0]
        if bearing.gear is None or bearing.gear not in self.body_of_gear:
            raise InputError(
                f"machine {self.m.name!r}: bearing {bearing.name!r}: shaft {bearing.shaft!r} has one body "
                "per gear "
                f"({bodies}): name the gear it sits at (gear = ...)"
            )
        return self.body_of_gear[bearing.gear]

    # ----------------------------------------------------------------------------------- meshes
    def mesh_specs(self) -> list[dict]:
        """Every mesh: its bodies, gears, pair, mesh order, frame, stage label and kinematic offset."""
        specs = []
        for p in self.gb.planetary:
            layout, kin, dyn = (
                self.layout.stages[p.name],
                self.gb.stage_kinematics[p.name],
                self.m.stage(p.name),
            )
            offsets = kin.planet_phase_offsets_cycles()
            chain = [f"{p.name}_sun", *p.planet_names, f"{p.name}_ring"]
            for i in range(p.n_planets):
                for j, key in enumerate(kin.mesh_names):
                    a, b = chain[j], chain[j + 1]
                    gear_a = a if j == 0 else f"{a}_{i + 1}"
                    gear_b = f"{b}_{i + 1}" if b != chain[-1] else b
                    internal = key == "planet_ring"
                    body_a, body_b = (self.body_of_gear[gear_b], self.body_of_gear[gear_a]) if internal else (
                        self.body_of_gear[gear_a], self.body_of_gear[gear_b])  # fmt: skip
                    specs.append(dict(
                        name=f"{p.name}_{key}_{i + 1}", key=key, stage=p.name, planet=i, gears=(a, b),
                        bodies=(body_a, body_b), internal=internal,
                        pair=None if layout.pairs is None else layout.pairs[key],
                        order=self.gb.mesh_orders[p.name], frame=p.carrier_shaft,
                        offset=float(offsets[key][i]),
                        constant=dyn.mesh_stiffness_n_per_m, mu=dyn.mesh_damping_s, backlash=dyn.backlash_m,
                        linear=dyn.linear, te=None,
                    ))  # fmt: skip
        fixed = self.layout.fixed_axis if self.gb.meshes else None
        for mesh in self.gb.meshes:
            dyn = self.m.mesh(mesh.name)
            a, b = mesh.gears
            body_a, body_b = self.body_of_gear[a], self.body_of_gear[b]
            specs.append(dict(
                name=mesh.name, key="fixed", stage=mesh.name, planet=None, gears=(a, b),
                bodies=(body_b, body_a) if mesh.internal else (body_a, body_b), internal=mesh.internal,
                pair=fixed.pairs[mesh.name], order=self.gb.mesh_orders[mesh.name], frame=None, offset=0.0,
                constant=dyn.stiffness_n_per_m, mu=dyn.damping_s, backlash=dyn.backlash_m, linear=dyn.linear,
                te=dyn.transmission_error_m,
            ))  # fmt: skip
        self._fixed_axis_phasing([s for s in specs if s["key"] == "fixed"])
        return specs

    def _fixed_axis_phasing(self, specs: list[dict]) -> None:
        """Meshes sharing a gear: the later one's offset is the earlier's minus Z·Δψ/2π, Δψ the angle
        the shared gear turns from one mesh to the other; each group of such meshes is one stage."""
        centre = {b.name: b.position_m for b in self.bodies}
        done: list[dict] = []
        for spec in specs:
            for prev in done:
                shared = set(spec["gears"]) & set(prev["gears"])
                if not shared:
                    continue
                gear = shared.pop()
                body = self.body_of_gear[gear]

                def direction(s, body=body):
                    other = s["bodies"][1] if s["bodies"][0] == body else s["bodies"][0]
                    d = centre[other] - centre[body]
                    return math.atan2(d[1], d[0])

                turn = (direction(spec) - direction(prev)) * math.copysign(1.0, self.speed[body] or 1.0)
                spec["offset"] = prev["offset"] - self.m.gear(gear).teeth * (turn % (2 * math.pi)) / (
                    2 * math.pi
                )
                spec["stage"] = prev["stage"]
                break
            done.append(spec)

    def gearset(self) -> GearSet:
        self.add_bodies()
        supports, couplings = self.supports()
        specs = self.mesh_specs()
        loaded = self._model(specs, supports, couplings, {}, {})
        drivers = self._drivers(loaded, specs)
        tables = self._tables(specs, drivers)
        offsets = self._offsets(specs, drivers)
        gs = self._model(specs, supports, couplings, tables, offsets, flanks=[m.flank for m in loaded.meshes])
        if self.m.motor is not None and self.m.motor.damping_ratio > 0:
            gs = drive_line_damped(gs, self.m.motor.damping_ratio)
        return gs

    def _model(self, specs, supports, couplings, tables, offsets, flanks=None) -> GearSet:
        d = self.m.defaults
        meshes = []
        for j, s in enumerate(specs):
            if s["name"] in tables:
                stiffness = tables[s["name"]]
            elif s["constant"] is not None:
                stiffness = float(s["constant"])
            else:
                if s["pair"] is None:
                    self.m.gear(s["gears"][0]).spur_gear()  # names the missing geometry
                stiffness = mesh_stiffness_table(s["pair"], self.m.stiffness.points_per_cycle, None, 1,
                                                 self.options, s["key"]).mean_n_per_m  # fmt: skip
            backlash = None if s["linear"] else (d.backlash_m if s["backlash"] is None else s["backlash"])
            ra, rb = (self._section_radius(s, k) for k in (0, 1))
            meshes.append(Mesh(
                s["name"], s["bodies"][0], s["bodies"][1], "internal" if s["internal"] else "external",
                self._pressure_angle(s), stiffness, cycles_per_input_rev=s["order"],
                phase_offset_cycles=offsets.get(s["name"], s["offset"]),
                damping_coefficient_s=d.mesh_damping_s if s["mu"] is None else s["mu"],
                flank=(-1 if s["internal"] else 1) if flanks is None else flanks[j], backlash_m=backlash,
                transmission_error_m=d.transmission_error_m if s["te"] is None else s["te"],
                radius_a_m=ra, radius_b_m=rb, stage=s["stage"],
            ))  # fmt: skip
        load = self._last_body(self.m.load_shaft) if self.m.load_shaft is not None else None
        gs = GearSet(
            name=self.name, bodies=tuple(self.bodies), meshes=tuple(meshes), supports=tuple(supports),
            input_body=self._first_body(self.gb.input_shaft), load_body=load,
            load_direction=-int(math.copysign(1, self.orders[self.m.load_shaft])) if load else -1,
            carrier_rev_per_input_rev=next(
                (self.orders[b.name] for b in self.bodies if b.kind == "carrier"), 0.0
            ), drag_torque_nm=self.m.drag_torque_nm,
            rated_torque_nm=self.m.rated_torque_nm, frequency_markers=self._markers(),
            assumptions=dict(self.m.assumptions), couplings=tuple(couplings), sensors=self._sensors(),
            mesh_markers=tuple(f"mesh_{m}" for m in self.gb.mesh_orders),
            sideband_markers={f"sideband_{d.gear}": f"mesh_{self._mesh_of(d.gear)}" for d in self.damage},
            tachometer=self._tachometer(),
        )  # fmt: skip
        if flanks is not None or load is None or self.m.motor is None:
            return gs  # without a load path (a free benchmark set): Lin & Parker's flanks
        return gs.with_loaded_flanks(FLANK_LOAD_NM)

    def _section_radius(self, spec, k: int) -> float | None:
        """Base radius of the gear body ``k`` of the mesh meshes with, if it is not the body's first
        (reference) gear (a ring body with two toothed sections)."""
        gears = spec["gears"][::-1] if spec["internal"] else spec["gears"]
        reference = next(b for b in self.bodies if b.name == spec["bodies"][k]).radius_m
        r = self.m.gear(gears[k]).reference_radius_m()
        return None if r == reference else r

    def _pressure_angle(self, spec) -> float:
        if spec["pair"] is not None:
            return spec["pair"].operating_pressure_angle_rad
        return self.m.gear(spec["gears"][0]).pressure_angle_rad

    def _mesh_of(self, gear: str) -> str:
        return self.gb.gear_lines[gear].mesh

    def _markers(self) -> dict[str, float]:
        out = {f"mesh_{name}": order for name, order in self.gb.mesh_orders.items()}
        out.update({f"shaft_{s}": abs(v) for s, v in self.orders.items() if v != 0.0})
        for d in self.damage:
            lines = self.gb.gear_lines[d.gear]
            out[f"sideband_{d.gear}"] = lines.sync_order if lines.kind == "fixed_axis" else lines.fault_order
        return out

    def _tachometer(self) -> TachometerSensor | None:
        t = self.gb.tachometer
        if t is None:
            return None
        return TachometerSensor(t.channel, abs(self.orders[t.shaft]), t.pulses_per_rev)

    def _sensors(self) -> tuple[Sensor, ...]:
        out = []
        for s in self.m.sensors:
            body = self.body_of_gear.get(s.body, s.body)
            if body not in {b.name for b in self.bodies}:
                raise InputError(
                    f"machine {self.m.name!r}: sensor {s.name!r} names {s.body!r}, which is no body or gear; "
                    f"bodies: {[b.name for b in self.bodies]}"
                )
            kind = "torsional" if s.kind == "torsional" else "translational"
            out.append(Sensor(s.name, body, kind, s.direction_rad, s.position_m))
        return tuple(out)

    def _drivers(self, gs: GearSet, specs) -> dict[str, int]:
        """Gear 1 (the mesh's first gear) drives when it delivers power to the mesh in the mesh's frame:
        its u-row entry times its speed relative to the frame is positive (the mesh force, along the
        row, then opposes its rotation)."""
        out = {}
        for s, mesh in zip(specs, gs.meshes, strict=True):
            row = gs.mesh_row(mesh)
            body = s["bodies"][1] if s["internal"] else s["bodies"][0]  # the body of gear 1
            rel = self.speed[body] - self._frame_rate(s["frame"])
            out[s["name"]] = 1 if row[gs.dof(body, "u")] * rel > 0 else 2
        return out

    def _damage_of(self, spec) -> tuple:
        """(damage, its gear's index 1 or 2 in the mesh) of a mesh, (None, 1) if healthy. A planet's
        damage is on planet set ``planet``; its crack sits on the flank loaded by its sun-side mesh (the
        ring-side mesh compresses it), a chip or a missing tooth acts in both meshes."""
        found = []
        for d in self.damage:
            for k, gear in enumerate(spec["gears"]):
                if gear != d.gear:
                    continue
                if spec["planet"] is not None and gear in self.planet_gears:
                    if spec["planet"] != (d.planet or 1) - 1 or (d.kind == "crack" and k == 0):
                        continue
                found.append((d, k + 1))
        if len(found) > 1:
            raise InputError(f"mesh {spec['name']!r}: damage on both its gears is not modelled")
        return found[0] if found else (None, 1)

    def _tables(self, specs, drivers) -> dict:
        out = {}
        ppc = self.m.stiffness.points_per_cycle
        for s in specs:
            damage, gear = self._damage_of(s)
            if s["constant"] is not None:
                if damage is not None:
                    raise InputError(
                        f"mesh {s['name']!r} has a constant stiffness: its damage cannot be modelled"
                    )
                continue
            if s["pair"] is None:
                self.m.gear(s["gears"][0]).spur_gear()
            td = None if damage is None else tooth_damage(self.m, damage)
            options = self.options
            if self.m.stiffness.fillet_foundation:
                bore = max(self.m.gear(g).bore_radius_m for g in s["gears"])
                if not bore > 0:
                    raise InputError(
                        f"mesh {s['name']!r}: the fillet foundation needs the gears' bore_radius_m"
                    )
                options = dataclasses.replace(options, bore_radius_m=bore)
            out[s["name"]] = mesh_stiffness_table(
                s["pair"], ppc, td, gear, options, s["key"], drivers[s["name"]]
            )
        return out

    def _offsets(self, specs, drivers) -> dict[str, float]:
        out = {s["name"]: s["offset"] for s in specs}
        for p in self.gb.planetary:
            dyn, layout = self.m.stage(p.name), self.layout.stages[p.name]
            mine = [s for s in specs if s["stage"] == p.name]
            if dyn.phasing == "geometric" and layout.pairs is not None:
                keys = self.gb.stage_kinematics[p.name].mesh_names
                geo = geometric_mesh_phase_offsets_cycles(
                    self.gb.stage_kinematics[p.name], [layout.pairs[k] for k in keys],
                    [drivers[f"{p.name}_{k}_1"] for k in keys], layout.planet_offsets_rad,
                    layout.planet_radii_m,
                )  # fmt: skip
                for s in mine:
                    out[s["name"]] = float(geo[s["key"]][s["planet"]])
            for s in mine:  # a damaged planet meets its ring-side mate about half a turn later
                damage, gear = self._damage_of(s)
                if damage is not None and gear == 1 and damage.gear in p.planet_names:
                    out[s["name"]] += math.floor(self.m.gear(damage.gear).teeth / 2)
        return out


def drive_line_damped(gs: GearSet, zeta: float) -> GearSet:
    """Set the motor's damping (the input body's last torsional support) so the drive-line mode has
    damping ratio ``zeta``: c φ_u² = 2 ζ ω for the mass-normalised mode φ that holds the largest share
    of its strain energy in the motor's spring (the lowest mode of the paper's set)."""
    from gearml.physics.modal import modal_analysis

    modal = modal_analysis(gs)
    u = gs.dof(gs.input_body, "u")
    motor = max(j for j, s in enumerate(gs.supports) if s.body == gs.input_body and s.kind == "torsional")
    k_motor = gs.supports[motor].stiffness_n_per_m
    omega = 2 * math.pi * modal.frequencies_hz
    share = np.where(omega > 0, k_motor * modal.shapes[u] ** 2 / np.maximum(omega, 1e-300) ** 2, -1.0)
    i = int(np.argmax(share))
    c = 2 * zeta * omega[i] / max(modal.shapes[u, i] ** 2, 1e-30)
    supports = tuple(
        Support(s.body, s.kind, s.stiffness_n_per_m, c) if j == motor else s
        for j, s in enumerate(gs.supports)
    )
    return gs.replace(supports=supports)
