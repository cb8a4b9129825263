"""One tooth pair's stiffness by the improved potential-energy method, with a tooth-root crack: the
tooth-level half of :mod:`gearml.physics.stiffness` (which sums the pairs in contact into the mesh
stiffness and tabulates it).

Each tooth is a non-uniform cantilever clamped on its root circle; per tooth pair in contact
``1/k_pair = 1/k_h + sum over both gears (1/k_b + 1/k_s + 1/k_a [+ 1/k_f])`` (Yang & Lin 1987, Tian
2004, Liang et al. 2014; "improved": the straight root-to-base-circle segment, Chen & Shao / Ma et
al.). The equations, the crack's effective sections and the ring-tooth variant are in the
docstring of :mod:`gearml.physics.stiffness` and in docs/physics.md section 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from gearml.errors import CrackTooDeepError
from gearml.physics.geometry import GearPair, SpurGear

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


def _crack_tip_x(crack: ToothCrack, shape: _ToothShape, internal: bool) -> float:
    """Centre-line coordinate of the crack tip (m): from the root towards the tooth tip (outwards on an
    external tooth, inwards on a ring tooth)."""
    along = crack.depth_m * math.cos(crack.angle_rad)
    return shape.x_root - along if internal else shape.x_root + along


def _effective_height(
    x: np.ndarray, h: np.ndarray, crack: ToothCrack | None, shape: _ToothShape, internal: bool = False
) -> np.ndarray:
    """Effective section height (m): 2 h intact, h + h_q where the crack weakens the section."""
    full = 2.0 * h
    if crack is None or crack.depth_m == 0.0:
        return full
    h_q = crack.tip_height_m(shape.h_mouth)
    x_tip = _crack_tip_x(crack, shape, internal)
    below_tip = (x >= x_tip) if internal else (x <= x_tip)  # between the root and the crack tip
    if crack.section_rule == "tip_line" and h_q < 0:
        raise ValueError(
            "section_rule='tip_line' is only defined while the crack has not passed the centre line "
            f"(h_q = {h_q:.3e} m < 0); use 'liang'"
        )
    if crack.section_rule == "crack_extent":
        eff = np.where(below_tip, h + h_q, full)
    elif h_q >= 0:  # 'tip_line', and 'liang' case 1
        eff = np.where(h > h_q, h + h_q, full)
    else:  # 'liang' case 2: ligament below the crack tip, loaded half lost above it
        eff = np.where(below_tip, h + h_q, h)
    if np.any(eff <= 0):
        raise CrackTooDeepError(
            f"crack depth_m={crack.depth_m:.4g} m leaves no material in a tooth section (the crack "
            "reaches the opposite flank): reduce the depth"
        )
    return eff


def _crack_breakpoint_a(gear: SpurGear, crack: ToothCrack | None, shape: _ToothShape) -> float | None:
    """Involute pressure angle where the crack's weakened region ends (None if not on the involute)."""
    if crack is None or crack.depth_m == 0.0:
        return None
    a_tip = math.acos(gear.base_radius_m / gear.tip_radius_m)
    h_q = crack.tip_height_m(shape.h_mouth)
    by_height = crack.section_rule != "crack_extent" and h_q >= 0
    if by_height:
        fun = lambda a: float(_profile(gear, np.array([a]))[1][0]) - h_q  # noqa: E731
    else:
        x_tip = _crack_tip_x(crack, shape, gear.internal)
        fun = lambda a: float(_profile(gear, np.array([a]))[0][0]) - x_tip  # noqa: E731
    grid = np.linspace(shape.a_root, a_tip, 257)  # root to tip (a ring's a decreases towards its tip)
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
    height = _effective_height(x, h, crack, shape, gear.internal)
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
        # sections from the contact (inner) out to the root circle, split where the crack ends
        a_bp = _crack_breakpoint_a(gear, crack, shape)
        pieces = [(a_c, np.full_like(a_c, shape.a_root))]
        if a_bp is not None:
            mid = np.clip(a_bp, a_c, shape.a_root)
            pieces = [(a_c, mid), (mid, np.full_like(a_c, shape.a_root))]
        for lo, hi in pieces:
            a_nodes, wa = _gauss(lo, hi)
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
