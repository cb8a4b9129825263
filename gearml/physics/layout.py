"""Where every gear of a machine sits and which pairs mesh: the geometry the dynamic model is built on.

- Planetary stage: the member gears (:class:`~gearml.physics.geometry.SpurGear`), the pairs along
  the planet chain (sun-planet, planet-planet, planet-ring; gear1 of each on the sun side), the
  radius of each chain planet's centre (the pairs' centre distances; a simple stage must close:
  sun-planet and planet-ring distances equal), the angle of a double planet's ring-side planet
  from its sun-side partner (from the triangle of the three centre distances, positive: leading
  counter-clockwise) and a clearance check (no planet's tip circle overlaps another's, the sun's or
  the ring's). Lumped descriptions (no tooth geometry, ``carrier_radius_m`` given) skip the pairs.
- Fixed-axis gears: the centres of the shafts, placed from the input shaft (or a planetary stage's
  axis, the origin) along each mesh's direction ``angle_rad`` at the pair's operating centre
  distance; a mesh closing a loop must agree with the positions already placed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from gearml.errors import InputError
from gearml.physics.geometry import GearPair
from gearml.physics.machine import Machine


@dataclass(frozen=True)
class StageLayout:
    """One planetary stage's geometry: ``pairs`` (names ``sun_planet``[, ``planet_planet``],
    ``planet_ring``; None for a lumped description), ``planet_radii_m`` (per chain planet),
    ``planet_offsets_rad`` (chain planet angle from its set's angle), set angles ``angles_rad``."""

    name: str
    pairs: dict[str, GearPair] | None
    planet_radii_m: tuple[float, ...]
    planet_offsets_rad: tuple[float, ...]
    angles_rad: tuple[float, ...]


def _pair(machine: Machine, a: str, b: str, name: str) -> GearPair:
    try:
        return GearPair(machine.gear(a).spur_gear(), machine.gear(b).spur_gear(), name=name)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(f"machine {machine.name!r}, mesh {name!r} ({a}-{b}): {exc}") from None


def stage_layout(machine: Machine, stage_name: str) -> StageLayout:
    stage = next(p for p in machine.gearbox.planetary if p.name == stage_name)
    dyn = machine.stage(stage_name)
    angles = tuple(float(a) for a in stage.stage.angles_rad)
    sun, ring, planets = f"{stage.name}_sun", f"{stage.name}_ring", stage.planet_names
    geometric = all(machine.gear(g).has_geometry for g in (sun, ring, *planets))
    if not geometric:
        if dyn.carrier_radius_m is None or len(planets) != 1:
            missing = next(g for g in (sun, ring, *planets) if not machine.gear(g).has_geometry)
            machine.gear(missing).spur_gear()  # names the missing key
        return StageLayout(stage.name, None, (dyn.carrier_radius_m,), (0.0,), angles)
    pairs = {"sun_planet": _pair(machine, sun, planets[0], f"{stage.name}_sun_planet")}
    if len(planets) == 2:
        pairs["planet_planet"] = _pair(machine, planets[0], planets[1], f"{stage.name}_planet_planet")
    pairs["planet_ring"] = _pair(machine, planets[-1], ring, f"{stage.name}_planet_ring")
    a_sp = pairs["sun_planet"].operating_centre_distance_m
    a_pr = pairs["planet_ring"].operating_centre_distance_m
    where = f"machine {machine.name!r}, planetary stage {stage.name!r}"
    if len(planets) == 1:
        if abs(a_sp - a_pr) > 1e-9:
            raise InputError(
                f"{where} does not close: sun-planet centre distance {a_sp:.6g} m, planet-ring {a_pr:.6g} m "
                "(Z_ring = Z_sun + 2 Z_planet for unshifted gears of one module)"
            )
        radii, offsets = (dyn.carrier_radius_m or a_sp,), (0.0,)
    else:
        c = pairs["planet_planet"].operating_centre_distance_m
        cos_g = (a_sp * a_sp + a_pr * a_pr - c * c) / (2 * a_sp * a_pr)
        if not -1.0 < cos_g < 1.0:
            raise InputError(
                f"{where}: the double planets do not close: sun-side radius {a_sp:.4g} m, ring-side radius "
                f"{a_pr:.4g} m and planet-planet distance {c:.4g} m violate the triangle inequality"
            )
        radii, offsets = (a_sp, a_pr), (0.0, math.acos(cos_g))
    layout = StageLayout(stage.name, pairs, radii, offsets, angles)
    _check_clearance(machine, stage, layout, where)
    return layout


def _check_clearance(machine, stage, layout: StageLayout, where: str) -> None:
    """Planet tip circles clear each other (unless meshing), the sun's and the ring's."""
    tips = [machine.gear(g).spur_gear().tip_radius_m for g in stage.planet_names]
    sun_tip = machine.gear(f"{stage.name}_sun").spur_gear().tip_radius_m
    ring_tip = machine.gear(f"{stage.name}_ring").spur_gear().tip_radius_m
    pts = [
        (r * math.cos(psi + off), r * math.sin(psi + off), tip, k)
        for psi in layout.angles_rad
        for k, (r, off, tip) in enumerate(
            zip(layout.planet_radii_m, layout.planet_offsets_rad, tips, strict=True)
        )
    ]
    meshing = (
        layout.pairs["planet_planet"].operating_centre_distance_m if "planet_planet" in layout.pairs else None
    )
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            d = math.hypot(pts[i][0] - pts[j][0], pts[i][1] - pts[j][1])
            if meshing is not None and pts[i][3] != pts[j][3] and abs(d - meshing) < 1e-9:
                continue
            if d < pts[i][2] + pts[j][2]:
                raise InputError(f"{where}: planets overlap ({d:.4g} m between centres, tip radii "
                                 f"{pts[i][2]:.4g} and {pts[j][2]:.4g} m)")  # fmt: skip
    for k, (r, tip) in enumerate(zip(layout.planet_radii_m, tips, strict=True)):
        if k > 0 and r - tip < sun_tip:
            raise InputError(f"{where}: the ring-side planets touch the sun")
        if k < len(tips) - 1 and r + tip > ring_tip:
            raise InputError(f"{where}: the sun-side planets touch the ring")


@dataclass(frozen=True)
class FixedAxisLayout:
    """Fixed-axis meshes' pairs (gear1 = the mesh's first gear) and every shaft's centre (m, housing
    frame)."""

    pairs: dict[str, GearPair | None]
    centres_m: dict[str, tuple[float, float]]


def fixed_axis_layout(machine: Machine) -> FixedAxisLayout:
    gb = machine.gearbox
    shaft_of = {g.name: g.shaft for g in gb.gears}
    pairs: dict[str, GearPair | None] = {}
    for m in gb.meshes:
        a, b = m.gears
        geometric = machine.gear(a).has_geometry and machine.gear(b).has_geometry
        pairs[m.name] = _pair(machine, a, b, m.name) if geometric else None
    centres: dict[str, tuple[float, float]] = {}
    for p in gb.planetary:  # a planetary stage's members turn about the origin
        for member in ("sun", "ring", "carrier"):
            if p.shaft_of(member) is not None:
                centres[p.shaft_of(member)] = (0.0, 0.0)
    if not centres:
        centres[gb.input_shaft] = (0.0, 0.0)
    pending = list(gb.meshes)
    while pending:
        progressed = False
        for m in list(pending):
            sa, sb = shaft_of[m.gears[0]], shaft_of[m.gears[1]]
            if sa not in centres and sb not in centres:
                continue
            pair = pairs[m.name]
            if pair is None:  # no tooth geometry to place the gears: name the missing value
                for g in m.gears:
                    machine.gear(g).spur_gear()
            dist = pair.operating_centre_distance_m
            angle = machine.mesh(m.name).angle_rad
            step = np.array([math.cos(angle), math.sin(angle)]) * dist  # gear a's centre to gear b's
            if sa in centres and sb in centres:
                gap = np.hypot(*(np.subtract(centres[sb], centres[sa]))) - dist
                if abs(gap) > 1e-9:
                    raise InputError(
                        f"machine {machine.name!r}: mesh {m.name!r} closes a loop at {dist:.6g} m centre "
                        f"distance but its shafts are placed {dist + gap:.6g} m apart"
                    )
            elif sa in centres:
                centres[sb] = tuple(np.add(centres[sa], step))
            else:
                centres[sa] = tuple(np.subtract(centres[sb], step))
            pending.remove(m)
            progressed = True
        if not progressed:
            raise InputError(
                f"machine {machine.name!r}: meshes {[m.name for m in pending]} are not connected to the "
                "input shaft or a planetary stage"
            )
    return FixedAxisLayout(pairs, centres)


class MachineLayout:
    """Every stage's and the fixed-axis gears' layout of a machine (computed on demand)."""

    def __init__(self, machine: Machine):
        self.machine = machine

    @cached_property
    def stages(self) -> dict[str, StageLayout]:
        return {p.name: stage_layout(self.machine, p.name) for p in self.machine.gearbox.planetary}

    @cached_property
    def fixed_axis(self) -> FixedAxisLayout:
        return fixed_axis_layout(self.machine)
