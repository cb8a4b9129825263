"""Tooth damage on a named gear: a root crack, a chipped tip or a missing (broken) tooth.

A :class:`Damage` names the gear and the damage as the user gives it (``"stage2_sun:crack=0.3"``,
``"input_32t:chip=0.5"``, ``"output_80t:missing"``; a planet of set i: ``"stage1_planet_2:crack=0.2"``);
:func:`tooth_damage` turns it into the :class:`ToothDamage` the stiffness model takes, from the gear's
geometry:

- ``crack=c``: a straight crack from the root of the loaded flank at the machine's crack angle ν to
  the tooth centre line (``[damage] crack_angle_deg``, 45° by default), of length
  q = c·q_full; q_full is the gear's ``full_crack_length_m`` or, by default, the straight path
  across the root section, 2 h_c / sin ν (h_c the half thickness at the crack mouth), so c = 1 reaches
  the opposite flank (deeper cracks are refused once a section has no ligament left). External and
  internal (ring) teeth; on a planet the crack sits on the flank loaded by the sun-side mesh.
- ``chip=c``: tip loss, the tooth's addendum shortened by c·h_a (h_a = addendum coefficient ×
  module) across the face width: the tooth carries no load where the contact would lie on the lost
  tip (:func:`gearml.physics.stiffness.mesh_stiffness`), 0 < c ≤ 1.
- ``missing``: the tooth carries no load at all (broken off at the root).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from gearml.errors import InputError
from gearml.physics.stiffness import ToothCrack, ToothDamage

__all__ = [
    "DAMAGE_KINDS",
    "Damage",
    "ToothDamage",
    "parse_damage",
    "damage_name",
    "resolve_gear",
    "tooth_damage",
    "full_crack_length_m",
    "check_damage",
    "damaged_mesh_stiffness",
    "DamagedMeshStiffness",
]

DAMAGE_KINDS = ("crack", "chip", "missing")
_SPEC = re.compile(
    r"^\s*(?P<gear>[A-Za-z][A-Za-z0-9_]*)\s*:\s*(?P<kind>[a-z]+)\s*(=\s*(?P<level>[^,]+))?\s*$"
)


@dataclass(frozen=True)
class Damage:
    """Damage on one gear: ``kind`` one of :data:`DAMAGE_KINDS`, ``level`` a fraction (crack: of the
    full crack length; chip: of the addendum; missing: 1), ``planet`` the planet set (1-based) of a
    planet gear (None: set 1)."""

    gear: str
    kind: str
    level: float = 1.0
    planet: int | None = None

    def __post_init__(self):
        if self.kind not in DAMAGE_KINDS:
            raise InputError(
                f"damage on {self.gear!r}: kind must be one of {DAMAGE_KINDS}, got {self.kind!r}"
            )
        level = self.level
        if isinstance(level, bool) or not isinstance(level, int | float) or not math.isfinite(level):
            raise InputError(f"damage {self.label}: the level must be a number, got {level!r}")
        if self.kind == "crack" and not 0.0 <= level <= 1.0:
            raise InputError(f"damage {self.label}: a crack level is a fraction in [0, 1]")
        if self.kind == "chip" and not 0.0 < level <= 1.0:
            raise InputError(f"damage {self.label}: a chip is a fraction of the addendum in (0, 1]")
        if self.kind == "missing" and level != 1.0:
            raise InputError(f"damage {self.label}: a missing tooth takes no level")
        if self.planet is not None and (isinstance(self.planet, bool) or not isinstance(self.planet, int)
                                        or self.planet < 1):  # fmt: skip
            raise InputError(f"damage on {self.gear!r}: planet must be a planet set number >= 1")

    @property
    def label(self) -> str:
        """The spec as text: ``gear[_i]:kind[=level]``."""
        gear = self.gear if self.planet is None else f"{self.gear}_{self.planet}"
        return f"{gear}:{self.kind}" + ("" if self.kind == "missing" else f"={self.level:g}")

    @property
    def is_healthy(self) -> bool:
        return self.kind == "crack" and self.level == 0.0


def parse_damage(text: str) -> tuple[Damage, ...]:
    """``"GEAR:crack=0.3"``, ``"GEAR:chip=0.5"``, ``"GEAR:missing"``, several joined by ``,``, or
    ``"healthy"`` (no damage). A planet of set i is ``<planet gear>_<i>``; the gear name is checked
    against a machine by :func:`tooth_damage`."""
    if text.strip() == "healthy":
        return ()
    out = []
    for part in text.split(","):
        m = _SPEC.match(part)
        if not m:
            raise InputError(
                f"damage {part.strip()!r}: expected GEAR:crack=LEVEL, GEAR:chip=LEVEL, GEAR:missing or "
                "healthy"
            )
        kind, level = m["kind"], m["level"]
        if kind not in DAMAGE_KINDS:
            raise InputError(f"damage {part.strip()!r}: kind must be one of {DAMAGE_KINDS}, got {kind!r}")
        if kind == "missing" and level is not None:
            raise InputError(f"damage {part.strip()!r}: a missing tooth takes no level")
        if kind != "missing" and level is None:
            raise InputError(f"damage {part.strip()!r}: give its level, e.g. {m['gear']}:{kind}=0.3")
        try:
            value = 1.0 if level is None else float(level)
        except ValueError:
            raise InputError(f"damage {part.strip()!r}: the level {level!r} is not a number") from None
        out.append(Damage(m["gear"], kind, value))
    gears = [d.gear for d in out]
    if len(set(gears)) != len(gears):
        raise InputError(f"damage {text!r}: at most one damage per gear")
    return tuple(out)


def damage_name(damage) -> str:
    """A damage state as a name (labels, file names): ``healthy``, ``input_32t-chip50``,
    ``output_80t-missing``, several joined by ``__`` (levels in percent, to 10 significant digits)."""
    parts = []
    for d in damage:
        gear = d.gear if d.planet is None else f"{d.gear}_{d.planet}"
        level = f"{100.0 * d.level:.10g}".replace("+", "")
        parts.append(f"{gear}-{d.kind}" + ("" if d.kind == "missing" else level))
    return "__".join(parts) or "healthy"


def resolve_gear(machine, damage: Damage) -> Damage:
    """``damage`` with a planet body name (``stage1_planet_2``) split into its gear and planet set;
    ``InputError`` naming the machine's gears if the gear is unknown."""
    names = {g.name for g in machine.gears}
    if damage.gear in names:
        return damage
    head, _, tail = damage.gear.rpartition("_")
    planets = {n for p in machine.gearbox.planetary for n in p.planet_names}
    if head in planets and tail.isdigit():
        stage = next(p for p in machine.gearbox.planetary if head in p.planet_names)
        if not 1 <= int(tail) <= stage.n_planets:
            raise InputError(f"damage {damage.label}: stage {stage.name!r} has planets 1-{stage.n_planets}")
        return Damage(head, damage.kind, damage.level, int(tail))
    raise InputError(
        f"damage {damage.label}: machine {machine.name!r} has no gear {damage.gear!r}; "
        f"gears are {sorted(names)}"
        + (f" (a planet of set i: <planet gear>_<i>, e.g. {sorted(planets)[0]}_2)" if planets else "")
    )


def full_crack_length_m(machine, gear: str, angle_rad: float | None = None) -> float:
    """Crack length at crack level 1 (m): the gear's ``full_crack_length_m`` or the straight path across
    its root section at the crack angle, 2 h_c / sin ν."""
    from gearml.physics.stiffness import StiffnessOptions, _tooth_shape

    geometry = machine.gear(gear)
    if geometry.full_crack_length_m is not None:
        return geometry.full_crack_length_m
    nu = machine.crack_model.angle_rad if angle_rad is None else angle_rad
    shape = _tooth_shape(geometry.spur_gear(), StiffnessOptions(improved=machine.stiffness.improved).improved)
    return 2.0 * shape.h_mouth / math.sin(nu)


def tooth_damage(machine, damage: Damage) -> ToothDamage | None:
    """The stiffness model's :class:`ToothDamage` of ``damage`` on ``machine`` (None for a 0 crack)."""
    damage = resolve_gear(machine, damage)
    if damage.is_healthy:
        return None
    if damage.kind == "crack":
        depth = damage.level * full_crack_length_m(machine, damage.gear)
        return ToothDamage(
            "crack", ToothCrack(depth, machine.crack_model.angle_rad, machine.crack_model.section_rule)
        )
    if damage.kind == "chip":
        gear = machine.gear(damage.gear).spur_gear()
        return ToothDamage("chip", tip_loss_m=damage.level * gear.addendum_coef * gear.module_m)
    return ToothDamage("missing")


def check_damage(machine, damage: Damage) -> None:
    """Raise ``CrackTooDeepError`` (a ``ValueError``) when a crack leaves no ligament in some tooth section
    of its gear, naming the largest crack level the gear takes (to 0.001); cheap (the compliance of the
    cracked tooth loaded at its tip, where every section carries the load), so a config can check every
    level before any simulation."""
    from gearml.errors import CrackTooDeepError
    from gearml.physics.stiffness import StiffnessOptions, tooth_compliance

    damage = resolve_gear(machine, damage)
    if damage.kind != "crack" or damage.level == 0.0:
        return
    gear = machine.gear(damage.gear).spur_gear()
    tip = math.sqrt(gear.tip_radius_m**2 - gear.base_radius_m**2)
    options = StiffnessOptions(improved=machine.stiffness.improved)

    def builds(level: float) -> bool:
        td = tooth_damage(machine, Damage(damage.gear, "crack", level, damage.planet))
        if td is None:
            return True
        try:
            tooth_compliance(gear, tip, td.crack, options)
        except CrackTooDeepError:
            return False
        return True

    if builds(damage.level):
        return
    low, high = 0.0, 1.0  # the largest level that builds (the same answer whatever level was asked)
    while high - low > 1e-4:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if builds(mid) else (low, mid)
    low = math.floor(low * 1000.0) / 1000.0  # printed to 0.001, never above the limit
    depth_mm = 1e3 * damage.level * full_crack_length_m(machine, damage.gear)
    raise CrackTooDeepError(
        f"damage {damage.label} is a crack {depth_mm:.2f} mm deep, which leaves no material in a tooth "
        f"section of gear {damage.gear} (the crack reaches the opposite flank); this design takes crack "
        f"levels up to {low:.3f}"
    )


@dataclass(frozen=True)
class DamagedMesh:
    """One mesh a damage acts in: its name (the first planet set's in a planetary stage), the healthy and
    the damaged :class:`~gearml.physics.stiffness.MeshStiffnessTable` (period: the damaged gear's teeth,
    phase 0 the damaged tooth's first contact), and the damaged gear's tooth count."""

    name: str
    healthy: object
    damaged: object
    teeth: int

    @property
    def window_cycles(self) -> float:
        """The damaged tooth's mesh duration (cycles): the contact ratio."""
        return float(self.damaged.contact_ratio)

    def window_means_n_per_m(self) -> tuple[float, float]:
        """Healthy and damaged mean stiffness (N/m) over the damaged tooth's mesh duration."""
        eps = self.window_cycles
        return self.healthy.window_mean(0.0, eps), self.damaged.window_mean(0.0, eps)


@dataclass(frozen=True)
class DamagedMeshStiffness:
    """The mesh stiffness a damage changes (:func:`damaged_mesh_stiffness`): ``meshes`` one
    :class:`DamagedMesh` per distinct damaged table; ``to_dataframe()``, ``summary()``, ``plot()``."""

    machine: str
    damage: tuple[Damage, ...]
    meshes: tuple[DamagedMesh, ...]

    def summary(self):
        """DataFrame, one row per mesh: healthy and damaged mean (N/m) over the damaged tooth's mesh
        duration and the relative change."""
        import pandas as pd

        rows = []
        for m in self.meshes:
            healthy, damaged = m.window_means_n_per_m()
            rows.append({"mesh": m.name, "window_cycles": m.window_cycles, "healthy_mean_n_per_m": healthy,
                         "damaged_mean_n_per_m": damaged, "change": damaged / healthy - 1.0})  # fmt: skip
        return pd.DataFrame(rows)

    def to_dataframe(self):
        """Long table: mesh, phase_cycles, healthy_n_per_m, damaged_n_per_m over each damaged table."""
        import pandas as pd

        frames = []
        for m in self.meshes:
            phase = m.damaged.phase_cycles
            frames.append(pd.DataFrame({"mesh": m.name, "phase_cycles": phase,
                                        "healthy_n_per_m": m.healthy.at(phase),
                                        "damaged_n_per_m": m.damaged.stiffness_n_per_m}))  # fmt: skip
        return pd.concat(frames, ignore_index=True)

    def plot(self, cycles_before: float = 1.0, cycles_after: float = 1.0, fig=None):
        """Healthy and damaged stiffness around the damaged tooth's mesh duration (shaded), one panel per
        mesh, against the mesh phase (cycles; one cycle = one base pitch)."""
        import matplotlib.pyplot as plt

        n = max(len(self.meshes), 1)
        if fig is None:
            fig = plt.figure(figsize=(8, 2.8 * n))
        axes = fig.subplots(n, 1, squeeze=False)[:, 0]
        for ax, m in zip(axes, self.meshes, strict=False):
            eps = m.window_cycles
            phase = np.linspace(-cycles_before, math.ceil(eps) + cycles_after, 2000)
            ax.plot(phase, m.healthy.at(phase) / 1e9, color="0.5", lw=1.0, label="healthy")
            ax.plot(phase, m.damaged.at(phase) / 1e9, color="tab:red", lw=1.2,
                    label=", ".join(d.label for d in self.damage))  # fmt: skip
            ax.axvspan(0.0, eps, color="0.92", zorder=0, label="damaged tooth in mesh")
            ax.set_ylabel("stiffness (1e9 N/m)")
            ax.set_title(f"{self.machine}: mesh {m.name} ({m.teeth}-tooth gear damaged)")
            ax.legend(fontsize=8, loc="lower right")
            ax.grid(alpha=0.3)
        axes[-1].set_xlabel("mesh phase (cycles from the damaged tooth's first contact)")
        fig.tight_layout()
        return fig


def damaged_mesh_stiffness(machine, damage) -> DamagedMeshStiffness:
    """The meshes ``damage`` (one :class:`Damage` or several) changes on ``machine``, with their healthy and
    damaged stiffness tables as the dynamic model uses them."""
    from gearml.physics.build import build_gearset

    damage = (damage,) if isinstance(damage, Damage) else tuple(damage)
    damage = tuple(resolve_gear(machine, d) for d in damage)
    healthy = {m.name: m for m in build_gearset(machine).meshes}
    out, seen = [], set()
    for mesh in build_gearset(machine, damage).meshes:
        table = mesh.stiffness
        if isinstance(table, int | float) or table.period_cycles == 1.0 or id(table) in seen:
            continue
        seen.add(id(table))
        out.append(DamagedMesh(mesh.name, healthy[mesh.name].stiffness, table, int(table.period_cycles)))
    return DamagedMeshStiffness(machine.name, damage, tuple(out))
