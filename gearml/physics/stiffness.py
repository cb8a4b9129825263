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

from gearml.errors import CrackTooDeepError
from gearml.physics.geometry import GearPair, SpurGear

__all__ = [
    "ToothCrack",
    "StiffnessOptions",
    "MeshStiffnessTable",
    "ToothCompliance",
    "hertz_stiffness",
    "tooth_compliance",
    "pair_stiffness",
    "mesh_stiffness",
    "mesh_stiffness_table",
    "cracked_tooth_mean_stiffness",
    "SECTION_RULES",
]

SECTION_RULES = ("liang", "tip_line", "crack_extent")
_GAUSS_NODES = 24
_GX, _GW = np.polynomial.legendre.leggauss(_GAUSS_NODES)


@dataclass(frozen=True)
class ToothCrack:
    """A straight tooth-root crack through the whole face width.

    Parameters
    ----------
    depth_m: crack length q along its path (m), >= 0.
    angle_rad: angle nu between the crack and the tooth centre line (rad), in (0, 90 deg).
    section_rule: how the crack weakens the tooth sections, one of ``SECTION_RULES``.
    """

    depth_m: float
    angle_rad: float = math.radians(45.0)
    section_rule: str = "liang"

    def __post_init__(self) -> None:
        if not self.depth_m >= 0:
            raise ValueError(f"depth_m must be >= 0 (m), got {self.depth_m}")
        if not 0.0 < self.angle_rad < math.pi / 2:
            raise ValueError(f"angle_rad must be in (0, 90 deg), got {math.degrees(self.angle_rad):.3f} deg")
        if self.section_rule not in SECTION_RULES:
            raise ValueError(f"section_rule must be one of {SECTION_RULES}, got {self.section_rule!r}")

    def tip_height_m(self, mouth_half_thickness_m: float) -> float:
        """h_q = h_c - q sin(nu): signed distance of the crack tip from the centre line (m)."""
        return mouth_half_thickness_m - self.depth_m * math.sin(self.angle_rad)


@dataclass(frozen=True)
class StiffnessOptions:
    """Switches of the potential-energy model.

    include_foundation: add the fillet-foundation compliance of Sainsot, Velex & Duverger (2004)
        for external gears (needs ``bore_radius_m``); off for the paper preset.
    bore_radius_m: hub bore radius of external gears for the foundation term (m).
    improved: model the root-circle-to-base-circle segment (the "improved" method); False clamps
        the tooth on its base circle (the original method).
    shear_factor: Timoshenko shear factor (1.2 for a rectangular section).
    """

    include_foundation: bool = False
    bore_radius_m: float | None = None
    improved: bool = True
    shear_factor: float = 1.2

    def __post_init__(self) -> None:
        if self.include_foundation and not (self.bore_radius_m and self.bore_radius_m > 0):
            raise ValueError("include_foundation=True needs bore_radius_m > 0 (m)")


# ---------------------------------------------------------------------------------------------
# tooth geometry along the centre line
# ---------------------------------------------------------------------------------------------
def _profile(gear: SpurGear, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Involute point with pressure angle ``a``: (x, h, dx/da, theta) in the tooth frame."""
    rb = gear.base_radius_m
    rho = rb / np.cos(a)
    ta = np.tan(a)
    if gear.internal:
        theta = gear.half_tooth_angle_base_rad + (ta - a)
        dxda = rho * ta * (np.cos(theta) - ta * np.sin(theta))
    else:
        theta = gear.half_tooth_angle_base_rad - (ta - a)
        dxda = rho * ta * (np.cos(theta) + ta * np.sin(theta))
    return rho * np.cos(theta), rho * np.sin(theta), dxda, theta


@dataclass(frozen=True)
class _ToothShape:
    """Clamp and segment data of one gear's tooth."""

    a_root: (
        float  # pressure angle where the involute part starts (0 = base circle) [ext] / ends at root [int]
    )
    x_root: float  # centre-line coordinate of the clamped root section (m)
    x_base: float  # end of the straight segment (= x_root when there is none) (m)
    h_seg: float  # half thickness of the straight segment (m)
    h_mouth: float  # half thickness at the crack mouth (root of the loaded flank) (m)


@lru_cache(maxsize=256)
def _tooth_shape(gear: SpurGear, improved: bool) -> _ToothShape:
    rb, rf = gear.base_radius_m, gear.root_radius_m
    if gear.internal:
        a_root = math.acos(rb / rf)
        x, h, _, _ = _profile(gear, np.array([a_root]))
        return _ToothShape(a_root, float(x[0]), float(x[0]), float(h[0]), float(h[0]))
    a2 = gear.half_tooth_angle_base_rad
    h_b = rb * math.sin(a2)
    x_b = rb * math.cos(a2)
    if rf < rb and improved:
        if rf <= h_b:
            raise ValueError(f"gear with {gear.teeth} teeth: root radius below the base half thickness")
        x_f = math.sqrt(rf**2 - h_b**2)
        return _ToothShape(0.0, x_f, x_b, h_b, h_b)
    if rf < rb:  # original method: clamp on the base circle
        return _ToothShape(0.0, x_b, x_b, h_b, h_b)
    a_root = math.acos(rb / rf)
    x, h, _, _ = _profile(gear, np.array([a_root]))
    return _ToothShape(a_root, float(x[0]), float(x[0]), float(h[0]), float(h[0]))


@dataclass(frozen=True)
class ToothCompliance:
    """Compliances (m/N) of one tooth for contacts along its profile; arrays of equal shape."""

    bending_m_per_n: np.ndarray
    shear_m_per_n: np.ndarray
    axial_m_per_n: np.ndarray
    foundation_m_per_n: np.ndarray

    @property
    def total_m_per_n(self) -> np.ndarray:
        return self.bending_m_per_n + self.shear_m_per_n + self.axial_m_per_n + self.foundation_m_per_n


def _gauss(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nodes (n, G) and weights (n, G) on the intervals [lo, hi] (hi < lo gives zero weights)."""
    lo = np.asarray(lo, dtype=float)[..., None]
    hi = np.asarray(hi, dtype=float)[..., None]
    half = 0.5 * np.maximum(hi - lo, 0.0)
    return lo + half * (1.0 + _GX), half * _GW


def _effective_height(
    x: np.ndarray, h: np.ndarray, crack: ToothCrack | None, shape: _ToothShape
) -> np.ndarray:
    """Effective section height (m): 2 h intact, h + h_q where the crack weakens the section."""
    full = 2.0 * h
    if crack is None or crack.depth_m == 0.0:
        return full
    h_q = crack.tip_height_m(shape.h_mouth)
    x_tip = shape.x_root + crack.depth_m * math.cos(crack.angle_rad)
    if crack.section_rule == "tip_line" and h_q < 0:
        raise ValueError(
            "section_rule='tip_line' is only defined while the crack has not passed the centre line "
            f"(h_q = {h_q:.3e} m < 0); use 'liang'"
        )
    if crack.section_rule == "crack_extent":
        eff = np.where(x <= x_tip, h + h_q, full)
    elif h_q >= 0:  # 'tip_line', and 'liang' case 1
        eff = np.where(h > h_q, h + h_q, full)
    else:  # 'liang' case 2: ligament below the crack tip, loaded half lost above it
        eff = np.where(x <= x_tip, h + h_q, h)
    if np.any(eff <= 0):
        raise CrackTooDeepError(
            f"crack depth_m={crack.depth_m:.4g} m leaves no material in a tooth section (the crack "
            "reaches the opposite flank): reduce the depth"
        )
    return eff


def _crack_breakpoint_a(gear: SpurGear, crack: ToothCrack | None, shape: _ToothShape) -> float | None:
    """Involute pressure angle where the crack's weakened region ends (None if not on the involute)."""
    if crack is None or crack.depth_m == 0.0 or gear.internal:
        return None
    a_tip = math.acos(gear.base_radius_m / gear.tip_radius_m)
    h_q = crack.tip_height_m(shape.h_mouth)
    by_height = crack.section_rule != "crack_extent" and h_q >= 0
    if by_height:
        fun = lambda a: float(_profile(gear, np.array([a]))[1][0]) - h_q  # noqa: E731
    else:
        x_tip = shape.x_root + crack.depth_m * math.cos(crack.angle_rad)
        fun = lambda a: float(_profile(gear, np.array([a]))[0][0]) - x_tip  # noqa: E731
    grid = np.linspace(shape.a_root, a_tip, 257)
    vals = np.array([fun(a) for a in grid])
    sign = np.sign(vals)
    idx = np.nonzero(sign[:-1] * sign[1:] < 0)[0]
    if len(idx) == 0:
        return None
    from scipy.optimize import brentq

    i = int(idx[-1] if by_height else idx[0])
    return float(brentq(fun, grid[i], grid[i + 1], xtol=1e-14))


def _section_integrals(
    gear: SpurGear,
    x: np.ndarray,
    h: np.ndarray,
    w: np.ndarray,
    px: np.ndarray,
    py: np.ndarray,
    fx: np.ndarray,
    fy: np.ndarray,
    crack: ToothCrack | None,
    shape: _ToothShape,
    shear_factor: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quadrature sums of the three energy integrals; x, h, w are (n, G); px.. are (n, 1)."""
    e = gear.material.youngs_modulus_pa
    g = gear.material.shear_modulus_pa
    width = gear.face_width_m
    height = _effective_height(x, h, crack, shape)
    inertia = height**3 * width / 12.0
    area = height * width
    moment = (px - x) * fy - py * fx
    bend = np.sum(w * moment**2 / (e * inertia), axis=-1)
    shear = np.sum(w * shear_factor * fy**2 / (g * area), axis=-1)
    axial = np.sum(w * fx**2 / (e * area), axis=-1)
    return bend, shear, axial


_SAINSOT = {  # Sainsot, Velex & Duverger (2004) coefficients A..F for L*, M*, P*, Q*
    "L": (-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045),
    "M": (60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086),
    "P": (-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236),
    "Q": (-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904),
}


def _sainsot(name: str, h_fi: float, theta_f: float) -> float:
    a, b, c, d, e, f = _SAINSOT[name]
    return a / theta_f**2 + b * h_fi**2 + c * h_fi / theta_f + d / theta_f + e * h_fi + f


def tooth_compliance(
    gear: SpurGear,
    contact_distance_m: np.ndarray | float,
    crack: ToothCrack | None = None,
    options: StiffnessOptions | None = None,
) -> ToothCompliance:
    """Bending, shear, axial (and foundation) compliance of one tooth (m/N).

    ``contact_distance_m``: distance l of the contact point from the gear's base-circle tangent
    point along the line of action (m); the contact's pressure angle is atan(l / r_b).
    """
    options = options or StiffnessOptions()
    if crack is not None and crack.depth_m > 0 and gear.internal:
        raise ValueError("crack: tooth-root cracks are modelled on external gears only (got a ring gear)")
    l = np.atleast_1d(np.asarray(contact_distance_m, dtype=float))
    rb = gear.base_radius_m
    shape = _tooth_shape(gear, options.improved)
    a_c = np.arctan(l / rb)
    px, py, _, theta_c = _profile(gear, a_c)
    phi = theta_c + a_c if gear.internal else theta_c - a_c
    fx, fy = np.sin(phi), -np.cos(phi)  # unit force on the tooth, tooth frame
    cols = [v[:, None] for v in (px, py, fx, fy)]
    bend = np.zeros_like(l)
    shear = np.zeros_like(l)
    axial = np.zeros_like(l)

    def add(x, h, w):
        b, s, a = _section_integrals(gear, x, h, w, *cols, crack, shape, options.shear_factor)
        bend[:] += b
        shear[:] += s
        axial[:] += a

    if gear.internal:
        # sections from the contact (inner) out to the root circle
        a_nodes, wa = _gauss(a_c, np.full_like(a_c, shape.a_root))
        x, h, dxda, _ = _profile(gear, a_nodes)
        add(x, h, wa * np.abs(dxda))
    else:
        if shape.x_base > shape.x_root:  # straight segment root circle -> base circle
            bps = [shape.x_root, shape.x_base]
            if (
                crack is not None
                and crack.depth_m > 0
                and not (crack.section_rule != "crack_extent" and crack.tip_height_m(shape.h_mouth) >= 0)
            ):
                x_tip = shape.x_root + crack.depth_m * math.cos(crack.angle_rad)
                if shape.x_root < x_tip < shape.x_base:
                    bps = [shape.x_root, x_tip, shape.x_base]
            for lo, hi in zip(bps[:-1], bps[1:], strict=True):
                xs, ws = _gauss(np.full_like(l, lo), np.full_like(l, hi))
                add(xs, np.full_like(xs, shape.h_seg), ws)
        a_bp = _crack_breakpoint_a(gear, crack, shape)
        pieces = [(np.full_like(a_c, shape.a_root), a_c)]
        if a_bp is not None:
            mid = np.clip(a_bp, shape.a_root, a_c)
            pieces = [(np.full_like(a_c, shape.a_root), mid), (mid, a_c)]
        for lo, hi in pieces:
            a_nodes, wa = _gauss(lo, hi)
            x, h, dxda, _ = _profile(gear, a_nodes)
            add(x, h, wa * dxda)

    found = np.zeros_like(l)
    if options.include_foundation and not gear.internal:
        rf = gear.root_radius_m
        theta_f = math.asin(shape.h_mouth / rf)  # half angle of the tooth on the root circle
        h_fi = rf / options.bore_radius_m
        s_f = 2.0 * rf * theta_f
        alpha_m = np.arctan2(-fx, -fy)  # angle between the force and the section normal
        u_f = px - py * np.tan(alpha_m) - shape.x_root
        lam = u_f / s_f
        found = (np.cos(alpha_m) ** 2 / (gear.material.youngs_modulus_pa * gear.face_width_m)) * (
            _sainsot("L", h_fi, theta_f) * lam**2
            + _sainsot("M", h_fi, theta_f) * lam
            + _sainsot("P", h_fi, theta_f) * (1.0 + _sainsot("Q", h_fi, theta_f) * np.tan(alpha_m) ** 2)
        )
    return ToothCompliance(bend, shear, axial, found)


def hertz_stiffness(gear1: SpurGear, gear2: SpurGear) -> float:
    """Hertzian contact stiffness pi E* L / 4 (N/m), 1/E* = ((1-nu1^2)/E1 + (1-nu2^2)/E2) / 2.

    For equal materials this is Yang & Lin's k_h = pi E L / (4 (1 - nu^2)); L is the common face width.
    """
    m1, m2 = gear1.material, gear2.material
    inv_e = 0.5 * (
        (1 - m1.poisson_ratio**2) / m1.youngs_modulus_pa + (1 - m2.poisson_ratio**2) / m2.youngs_modulus_pa
    )
    width = min(gear1.face_width_m, gear2.face_width_m)
    return math.pi * width / (4.0 * inv_e)


def pair_stiffness(
    pair: GearPair,
    contact_distance_m: np.ndarray | float,
    crack1: ToothCrack | None = None,
    crack2: ToothCrack | None = None,
    options: StiffnessOptions | None = None,
) -> np.ndarray:
    """Stiffness of one tooth pair (N/m) for contacts at distance l1 from gear1's tangent point (m)."""
    l1 = np.atleast_1d(np.asarray(contact_distance_m, dtype=float))
    c1 = tooth_compliance(pair.gear1, l1, crack1, options).total_m_per_n
    c2 = tooth_compliance(pair.gear2, pair.contact_distance_gear2_m(l1), crack2, options).total_m_per_n
    return 1.0 / (1.0 / hertz_stiffness(pair.gear1, pair.gear2) + c1 + c2)


def mesh_stiffness(
    pair: GearPair,
    phase_cycles: np.ndarray | float,
    crack: ToothCrack | None = None,
    cracked_gear: int = 1,
    options: StiffnessOptions | None = None,
    driver: int = 1,
) -> np.ndarray:
    """Total mesh stiffness (N/m) at mesh phases (cycles), summed over the pairs in contact.

    The tooth pair entering contact at phase k (integer) is in contact for k <= phase < k + eps
    (eps the contact ratio); with a crack, gear ``cracked_gear`` (1 or 2)'s tooth that enters at
    phase 0 (and every Z cycles after) is the cracked one. ``driver`` (1 or 2) is the driving
    gear: the contact moves from the driver's root to its tip, so ``driver=2`` runs the same
    curve backwards, k(phase) = k_(driver=1)(eps - phase).
    """
    if driver not in (1, 2):
        raise ValueError(f"driver must be 1 or 2, got {driver!r}")
    if driver == 2:
        phase = pair.contact_ratio - np.atleast_1d(np.asarray(phase_cycles, dtype=float))
        return mesh_stiffness(pair, phase, crack, cracked_gear, options, driver=1)
    if cracked_gear not in (1, 2):
        raise ValueError(f"cracked_gear must be 1 or 2, got {cracked_gear!r}")
    phase = np.atleast_1d(np.asarray(phase_cycles, dtype=float))
    eps = pair.contact_ratio
    start, _ = pair.contact_limits_m
    pb = pair.base_pitch_m
    n_pairs = int(math.ceil(eps)) + 1
    k0 = np.floor(phase)
    total = np.zeros_like(phase)
    z = pair.gear1.teeth if cracked_gear == 1 else pair.gear2.teeth
    has_crack = crack is not None and crack.depth_m > 0
    for j in range(n_pairs):
        s = phase - (k0 - j)
        inside = s < eps
        if not np.any(inside):
            continue
        l1 = start + s[inside] * pb
        k = pair_stiffness(pair, l1, options=options)
        if has_crack:
            cracked = np.mod(k0[inside] - j, z) == 0
            if np.any(cracked):
                kw = {"crack1": crack} if cracked_gear == 1 else {"crack2": crack}
                k[cracked] = pair_stiffness(pair, l1[cracked], options=options, **kw)
        total[inside] += k
    return total


@dataclass(frozen=True)
class MeshStiffnessTable:
    """A pair's mesh stiffness tabulated over the mesh phase (the stiffness -> dynamics contract).

    phase_cycles: (n,) phases in [0, period_cycles), uniformly spaced (mesh cycles = base pitches
        travelled along the line of action).
    stiffness_n_per_m: (n,) mesh stiffness (N/m).
    period_cycles: 1 for a healthy pair; the cracked gear's tooth count for a cracked one
        (phase 0 = the cracked tooth's first contact).
    contact_ratio: the pair's contact ratio (the cracked tooth is in contact for 0 <= phase < it).
    name: mesh label, e.g. ``"sun2_planet"``.
    """

    phase_cycles: np.ndarray
    stiffness_n_per_m: np.ndarray
    period_cycles: float = 1.0
    contact_ratio: float = float("nan")
    name: str = ""
    metadata: dict = field(default_factory=dict, compare=False)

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
    crack: ToothCrack | None = None,
    cracked_gear: int = 1,
    options: StiffnessOptions | None = None,
    name: str = "",
    driver: int = 1,
) -> MeshStiffnessTable:
    """Tabulate ``mesh_stiffness`` over one period (1 cycle healthy, Z cycles with a crack).

    ``driver``: the driving gear of the pair (1 or 2), see ``mesh_stiffness``; phase 0 is the
    cracked tooth's first contact either way.

    The healthy tables are cached (pairs, cracks and options are frozen, hashable dataclasses).
    """
    if isinstance(points_per_cycle, bool) or not isinstance(points_per_cycle, (int, np.integer)):
        raise TypeError(f"points_per_cycle must be an integer, got {points_per_cycle!r}")
    if points_per_cycle < 8:
        raise ValueError(f"points_per_cycle must be >= 8, got {points_per_cycle}")
    if crack is not None and crack.depth_m == 0:
        crack = None
    if driver not in (1, 2):
        raise ValueError(f"driver must be 1 or 2, got {driver!r}")
    return _table_cached(
        pair, int(points_per_cycle), crack, cracked_gear, options or StiffnessOptions(), name, driver
    )


@lru_cache(maxsize=512)
def _table_cached(pair, points_per_cycle, crack, cracked_gear, options, name, driver) -> MeshStiffnessTable:
    healthy_phase = np.arange(points_per_cycle) / points_per_cycle
    healthy = mesh_stiffness(pair, healthy_phase, options=options, driver=driver)
    if crack is None:
        return MeshStiffnessTable(healthy_phase, healthy, 1.0, pair.contact_ratio, name or pair.name)
    z = pair.gear1.teeth if cracked_gear == 1 else pair.gear2.teeth
    # only the cycles in which the cracked tooth is in contact differ from the healthy curve
    n_affected = int(math.ceil(pair.contact_ratio))
    phase = np.arange(z * points_per_cycle) / points_per_cycle
    stiff = np.tile(healthy, z)
    m = n_affected * points_per_cycle
    stiff[:m] = mesh_stiffness(pair, phase[:m], crack, cracked_gear, options, driver)
    return MeshStiffnessTable(
        phase,
        stiff,
        float(z),
        pair.contact_ratio,
        name or pair.name,
        {"crack_depth_m": crack.depth_m, "crack_angle_rad": crack.angle_rad},
    )


def cracked_tooth_mean_stiffness(
    pair: GearPair,
    crack: ToothCrack | None = None,
    cracked_gear: int = 1,
    options: StiffnessOptions | None = None,
    n: int = 4000,
) -> float:
    """Mean mesh stiffness (N/m) over the cracked tooth's mesh duration, 0 <= phase < eps.

    This is the paper's averaging window ("from the cracked sun gear starting to mesh to the
    ending of mesh"); with ``crack=None`` the same window on the healthy pair.
    """
    eps = pair.contact_ratio
    phase = (np.arange(n) + 0.5) * eps / n
    return float(np.mean(mesh_stiffness(pair, phase, crack, cracked_gear, options)))
