"""Time-varying mesh stiffness by the improved potential-energy method, with a tooth-root crack.

Model (Yang & Lin 1987, Tian 2004, Liang et al. 2014; "improved": Chen & Shao / Ma et al.):
each tooth is a non-uniform cantilever clamped on its root circle; per tooth pair in contact

    1/k_pair = 1/k_h + sum over both gears (1/k_b + 1/k_s + 1/k_a [+ 1/k_f])

and the mesh stiffness is the sum over the pairs in contact (single/double contact alternation
follows from the contact ratio). The bending, shear and axial compliances are the centre-line
integrals (x along the tooth centre line, I_x = (2 h_x)^3 L / 12, A_x = 2 h_x L for an intact
section, F = 1 N along the line of action, M(x) the bending moment of F about the section):

    1/k_b = int M(x)^2 / (E I_x) dx,  1/k_s = int 1.2 F_perp^2 / (G A_x) dx,  1/k_a = int F_par^2 / (E A_x) dx

evaluated with Gauss-Legendre quadrature over the straight root-to-base-circle segment (external
teeth whose root circle lies inside the base circle, half thickness r_b sin(alpha2)) and over the
involute, parametrised by its pressure angle. Internal (ring) teeth use the same integrals with the
ring's involute (tooth thickening outwards) clamped on the outer root circle.

Crack (``ToothCrack``): straight, starting at the root of the loaded flank, at angle nu to the
centre line, depth q along its path, through the whole face width. Crack-tip height
h_q = h_c - q sin(nu) (h_c = half thickness at the crack mouth; negative once the crack passes the
centre line). Effective sections I = h_e^3 L / 12, A = h_e L with ``section_rule="liang"``
(default; Liang et al. 2014): case 1 (h_q >= 0) h_e = h_x + h_q wherever h_x > h_q (Wu/Tian),
else 2 h_x; case 2 (crack past the centre line, h_q < 0) h_e = h_x + h_q (the ligament) for the
sections below the crack tip, x <= x_mouth + q cos(nu), and h_e = h_x (the unloaded half) above
it. Both cases meet continuously at h_q = 0. ``"tip_line"`` is case 1 alone; ``"crack_extent"``
weakens only the sections spanned by the crack. See docs/physics.md section 2.

Damage (``ToothDamage``) on one tooth of either gear: a crack (above; external and internal teeth:
on a ring tooth the crack runs from the root, the outer circle, towards the tip), a chipped tip
(``tip_loss_m`` of the addendum gone: the tooth carries no load where the contact would lie on the
lost tip) or a missing tooth (no load at all).

Phase convention: a mesh cycle is one base pitch travelled along the line of action; at phase 0
a tooth pair (for a cracked gear: the cracked tooth) enters contact at the start of the active
line of action, and the contact moves from the driver's root towards its tip (gear1 drives by
default; ``driver=2`` runs the curve backwards).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from gearml.physics.geometry import GearPair
from gearml.physics.tooth import (
    SECTION_RULES,
    StiffnessOptions,
    ToothCompliance,
    ToothCrack,
    _profile,
    _tooth_shape,
    hertz_stiffness,
    pair_stiffness,
    tooth_compliance,
)

__all__ = [
    "ToothCrack",
    "ToothDamage",
    "StiffnessOptions",
    "MeshStiffnessTable",
    "ToothCompliance",
    "hertz_stiffness",
    "tooth_compliance",
    "pair_stiffness",
    "mesh_stiffness",
    "mesh_stiffness_table",
    "cracked_tooth_mean_stiffness",
    "damage_breakpoints_cycles",
    "SECTION_RULES",
]
_ = (_profile, _tooth_shape)  # the tooth geometry's helpers, for benchmarks/bench_stiffness.py

DAMAGE_KINDS = ("crack", "chip", "missing")


@dataclass(frozen=True)
class ToothDamage:
    """Damage of one tooth as the stiffness model takes it: ``kind="crack"`` with its ``crack``,
    ``"chip"`` with ``tip_loss_m`` (radial depth of the tip removed, m) or ``"missing"``."""

    kind: str
    crack: ToothCrack | None = None
    tip_loss_m: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in DAMAGE_KINDS:
            raise ValueError(f"damage kind must be one of {DAMAGE_KINDS}, got {self.kind!r}")
        if (self.kind == "crack") != (self.crack is not None):
            raise ValueError("a crack damage needs its ToothCrack (and only a crack has one)")
        if self.kind == "chip" and not self.tip_loss_m > 0:
            raise ValueError(f"a chip needs tip_loss_m > 0 (m), got {self.tip_loss_m!r}")


def _as_damage(damage) -> ToothDamage | None:
    """A ToothCrack, a ToothDamage or None as a ToothDamage (None for no or a zero-depth crack)."""
    if damage is None:
        return None
    if isinstance(damage, ToothCrack):
        return ToothDamage("crack", damage) if damage.depth_m > 0 else None
    if damage.kind == "crack" and damage.crack.depth_m == 0:
        return None
    return damage


def mesh_stiffness(
    pair: GearPair,
    phase_cycles: np.ndarray | float,
    crack: ToothCrack | ToothDamage | None = None,
    cracked_gear: int = 1,
    options: StiffnessOptions | None = None,
    driver: int = 1,
) -> np.ndarray:
    """Total mesh stiffness (N/m) at mesh phases (cycles), summed over the pairs in contact.

    The tooth pair entering contact at phase k (integer) is in contact for k <= phase < k + eps
    (eps the contact ratio); with damage (a :class:`ToothCrack` or a :class:`ToothDamage`), gear
    ``cracked_gear`` (1 or 2)'s tooth that enters at phase 0 (and every Z cycles after) is the damaged
    one. ``driver`` (1 or 2) is the driving gear: the contact moves from the driver's root to its tip,
    so ``driver=2`` runs the same curve backwards, k(phase) = k_(driver=1)(eps - phase).
    """
    if driver not in (1, 2):
        raise ValueError(f"driver must be 1 or 2, got {driver!r}")
    if driver == 2:
        phase = pair.contact_ratio - np.atleast_1d(np.asarray(phase_cycles, dtype=float))
        return mesh_stiffness(pair, phase, crack, cracked_gear, options, driver=1)
    if cracked_gear not in (1, 2):
        raise ValueError(f"cracked_gear must be 1 or 2, got {cracked_gear!r}")
    damage = _as_damage(crack)
    phase = np.atleast_1d(np.asarray(phase_cycles, dtype=float))
    eps = pair.contact_ratio
    start, _ = pair.contact_limits_m
    pb = pair.base_pitch_m
    n_pairs = int(math.ceil(eps)) + 1
    k0 = np.floor(phase)
    total = np.zeros_like(phase)
    z = pair.gear1.teeth if cracked_gear == 1 else pair.gear2.teeth
    lost = None if damage is None or damage.kind != "chip" else _chip_window(pair, damage, cracked_gear)
    for j in range(n_pairs):
        s = phase - (k0 - j)
        inside = s < eps
        if not np.any(inside):
            continue
        l1 = start + s[inside] * pb
        k = pair_stiffness(pair, l1, options=options)
        if damage is not None:
            damaged = np.mod(k0[inside] - j, z) == 0
            if damage.kind == "missing":
                k[damaged] = 0.0
            elif damage.kind == "chip":
                k[damaged & (s[inside] >= lost[0]) & (s[inside] < lost[1])] = 0.0
            elif np.any(damaged):
                kw = {"crack1": damage.crack} if cracked_gear == 1 else {"crack2": damage.crack}
                k[damaged] = pair_stiffness(pair, l1[damaged], options=options, **kw)
        total[inside] += k
    return total


def _chip_window(pair: GearPair, damage: ToothDamage, gear: int) -> tuple[float, float]:
    """The part (s0, s1) of a tooth pair's contact, in cycles from its first contact (driver-1
    convention: 0 <= s < eps), that would lie on the chipped gear's lost tip."""
    eps, (start, _) = pair.contact_ratio, pair.contact_limits_m
    g = pair.gear1 if gear == 1 else pair.gear2
    rb, h = g.base_radius_m, damage.tip_loss_m
    if gear == 1:  # gear1's contact radius grows towards the end of the path (its tip)
        r_new = g.tip_radius_m - h
        if r_new <= rb:
            return 0.0, eps
        return (math.sqrt(r_new**2 - rb**2) - start) / pair.base_pitch_m, eps
    # gear 2 enters at its tip: its contact radius shrinks (external) / grows (ring) from the start
    r_new = g.tip_radius_m + h if g.internal else g.tip_radius_m - h
    if r_new <= rb:
        return 0.0, eps
    l2 = math.sqrt(r_new**2 - rb**2)
    l1 = l2 - pair.tangent_distance_m if g.internal else pair.tangent_distance_m - l2
    return 0.0, min(max((l1 - start) / pair.base_pitch_m, 0.0), eps)


def damage_breakpoints_cycles(pair: GearPair, damage, cracked_gear: int = 1, driver: int = 1) -> tuple:
    """Phases (cycles, in [0, eps)) where a damaged tooth's contribution starts or stops inside a
    contact segment (a chip's edge): the stiffness fit cuts its segments there."""
    damage = _as_damage(damage)
    if damage is None or damage.kind != "chip":
        return ()
    s0, s1 = _chip_window(pair, damage, cracked_gear)
    eps = pair.contact_ratio
    edges = [e for e in (s0, s1) if 1e-9 < e < eps - 1e-9]
    if driver == 2:
        edges = [eps - e for e in edges]
    return tuple(sorted(float(e) for e in edges))


@dataclass(frozen=True)
class MeshStiffnessTable:
    """A pair's mesh stiffness tabulated over the mesh phase (the stiffness -> dynamics contract).

    phase_cycles: (n,) phases in [0, period_cycles), uniformly spaced (mesh cycles = base pitches
        travelled along the line of action).
    stiffness_n_per_m: (n,) mesh stiffness (N/m).
    period_cycles: 1 for a healthy pair; the damaged gear's tooth count for a damaged one
        (phase 0 = the damaged tooth's first contact).
    contact_ratio: the pair's contact ratio (the cracked tooth is in contact for 0 <= phase < it).
    name: mesh label, e.g. ``"sun2_planet"``.
    """

    phase_cycles: np.ndarray
    stiffness_n_per_m: np.ndarray
    period_cycles: float = 1.0
    contact_ratio: float = float("nan")
    name: str = ""
    metadata: dict = field(default_factory=dict, compare=False)
    breakpoints_cycles: tuple[float, ...] = ()
    """Phases (cycles) where the curve jumps inside a contact segment (a chipped tooth's edges)."""

    def __post_init__(self) -> None:
        p = np.asarray(self.phase_cycles, dtype=float)
        k = np.asarray(self.stiffness_n_per_m, dtype=float)
        if p.ndim != 1 or p.shape != k.shape or len(p) < 2:
            raise ValueError("phase_cycles and stiffness_n_per_m must be 1-D arrays of equal length >= 2")
        if not self.period_cycles > 0:
            raise ValueError(f"period_cycles must be > 0, got {self.period_cycles}")
        p.flags.writeable = False
        k.flags.writeable = False
        object.__setattr__(self, "phase_cycles", p)
        object.__setattr__(self, "stiffness_n_per_m", k)

    def at(self, phase_cycles: np.ndarray | float) -> np.ndarray:
        """Stiffness (N/m) at any phase (cycles): periodic linear interpolation."""
        return np.interp(
            np.asarray(phase_cycles, dtype=float),
            self.phase_cycles,
            self.stiffness_n_per_m,
            period=self.period_cycles,
        )

    def at_time(self, time_s: np.ndarray, mesh_frequency_hz: float, offset_cycles: float = 0.0) -> np.ndarray:
        """Stiffness (N/m) at times t: phase = f_mesh t + offset."""
        return self.at(mesh_frequency_hz * np.asarray(time_s, dtype=float) + offset_cycles)

    @property
    def mean_n_per_m(self) -> float:
        """Mean over one period (N/m) (uniform grid: arithmetic mean)."""
        return float(np.mean(self.stiffness_n_per_m))

    def window_mean(self, start_cycles: float, stop_cycles: float, n: int = 4000) -> float:
        """Mean stiffness over a phase window (N/m), sampled through ``at``."""
        if not stop_cycles > start_cycles:
            raise ValueError("stop_cycles must exceed start_cycles")
        x = start_cycles + (np.arange(n) + 0.5) * (stop_cycles - start_cycles) / n
        return float(np.mean(self.at(x)))

    def to_dataframe(self):
        import pandas as pd

        return pd.DataFrame({"phase_cycles": self.phase_cycles, "stiffness_n_per_m": self.stiffness_n_per_m})

    def plot(self, ax=None, teeth: int | None = None, **kwargs):
        """Stiffness vs phase (or vs the gear angle in degrees if ``teeth`` is given: 360/Z per cycle)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(7, 3.5))
        x = self.phase_cycles if teeth is None else self.phase_cycles * 360.0 / teeth
        ax.plot(x, self.stiffness_n_per_m, label=kwargs.pop("label", self.name), **kwargs)
        ax.set_xlabel("mesh phase (cycles)" if teeth is None else "gear angle (deg)")
        ax.set_ylabel("mesh stiffness (N/m)")
        return ax


def mesh_stiffness_table(
    pair: GearPair,
    points_per_cycle: int = 200,
    crack: ToothCrack | ToothDamage | None = None,
    cracked_gear: int = 1,
    options: StiffnessOptions | None = None,
    name: str = "",
    driver: int = 1,
) -> MeshStiffnessTable:
    """Tabulate ``mesh_stiffness`` over one period (1 cycle healthy, Z cycles with a damaged tooth).

    ``crack``: a :class:`ToothCrack` or any :class:`ToothDamage` of gear ``cracked_gear``.
    ``driver``: the driving gear of the pair (1 or 2), see ``mesh_stiffness``; phase 0 is the
    damaged tooth's first contact either way.

    The tables are cached (pairs, damage and options are frozen, hashable dataclasses).
    """
    if isinstance(points_per_cycle, bool) or not isinstance(points_per_cycle, (int, np.integer)):
        raise TypeError(f"points_per_cycle must be an integer, got {points_per_cycle!r}")
    if points_per_cycle < 8:
        raise ValueError(f"points_per_cycle must be >= 8, got {points_per_cycle}")
    if driver not in (1, 2):
        raise ValueError(f"driver must be 1 or 2, got {driver!r}")
    return _table_cached(
        pair,
        int(points_per_cycle),
        _as_damage(crack),
        cracked_gear,
        options or StiffnessOptions(),
        name,
        driver,
    )


@lru_cache(maxsize=512)
def _table_cached(pair, points_per_cycle, damage, cracked_gear, options, name, driver) -> MeshStiffnessTable:
    healthy_phase = np.arange(points_per_cycle) / points_per_cycle
    healthy = mesh_stiffness(pair, healthy_phase, options=options, driver=driver)
    if damage is None:
        return MeshStiffnessTable(healthy_phase, healthy, 1.0, pair.contact_ratio, name or pair.name)
    z = pair.gear1.teeth if cracked_gear == 1 else pair.gear2.teeth
    # only the cycles in which the damaged tooth is in contact differ from the healthy curve
    n_affected = int(math.ceil(pair.contact_ratio))
    phase = np.arange(z * points_per_cycle) / points_per_cycle
    stiff = np.tile(healthy, z)
    m = n_affected * points_per_cycle
    stiff[:m] = mesh_stiffness(pair, phase[:m], damage, cracked_gear, options, driver)
    meta = {"damage": damage.kind, "damaged_gear": cracked_gear}
    if damage.crack is not None:
        meta.update(crack_depth_m=damage.crack.depth_m, crack_angle_rad=damage.crack.angle_rad)
    if damage.kind == "chip":
        meta["tip_loss_m"] = damage.tip_loss_m
    return MeshStiffnessTable(
        phase, stiff, float(z), pair.contact_ratio, name or pair.name, meta,
        damage_breakpoints_cycles(pair, damage, cracked_gear, driver),
    )  # fmt: skip


def cracked_tooth_mean_stiffness(
    pair: GearPair,
    crack: ToothCrack | ToothDamage | None = None,
    cracked_gear: int = 1,
    options: StiffnessOptions | None = None,
    n: int = 4000,
) -> float:
    """Mean mesh stiffness (N/m) over the damaged tooth's mesh duration, 0 <= phase < eps.

    This is the paper's averaging window ("from the cracked sun gear starting to mesh to the
    ending of mesh"); with ``crack=None`` the same window on the healthy pair.
    """
    eps = pair.contact_ratio
    phase = (np.arange(n) + 0.5) * eps / n
    return float(np.mean(mesh_stiffness(pair, phase, crack, cracked_gear, options)))
