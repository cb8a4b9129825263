"""Lumped-parameter description of a planetary gear set and assembly of its matrices.

Every body (sun, ring, carrier, planet) has three degrees of freedom: translations ``x``, ``y`` (m)
and ``u = r·θ`` (m), the rotation times the body's reference radius (base radius of a gear, planet
circle of a carrier), as in the paper's Eqs. (1)-(6) and Lin & Parker (1999).

Frame: the equations are written in the frame rotating with the carrier at its nominal speed, and
all coordinates are vibratory displacements about the nominal rigid-body motion. Gyroscopic and
centripetal terms are neglected (carrier speed 2.3 Hz against natural frequencies above 100 Hz;
Lin & Parker's Ω_c = 0 benchmark). Sensors in the fixed frame are obtained by rotating the
carrier-frame accelerations with the carrier angle (see :mod:`gearml.physics.simulate`).

Every linear element is a spring-damper acting on one linear combination ``g·q`` of the DOFs:
bearings (two springs per radial support, centre body to ground or planet pin to carrier),
torsional supports (``u`` to ground) and meshes (deflection along the line of action,
``δ = g·q``, positive in compression). The mesh row vectors ``g`` follow from the positions of the
bodies and the pressure angle; for Lin & Parker's single-stage set they reproduce their Eq. (1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

BODY_KINDS = ("sun", "ring", "carrier", "planet")
TOOTHED_KINDS = ("sun", "ring", "planet")
MESH_KINDS = ("external", "internal")
SUPPORT_KINDS = ("radial", "torsional")
COORDS = ("x", "y", "u")


def _positive(value: float, name: str) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return value


def _non_negative(value: float, name: str) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"{name} must be a non-negative finite number, got {value!r}")
    return value


@dataclass(frozen=True)
class Body:
    """One rigid body.

    ``mass_kg`` translational mass; ``inertia_over_r2_kg`` = I / r² (kg) with r = ``radius_m``,
    the base radius of a gear or the planet-circle radius of the carrier (u = r·θ).
    Planets sit on the carrier at ``orbit_radius_m`` and angle ``angle_rad`` (carrier frame,
    measured from the x axis); centre bodies at the origin. ``teeth`` is None for the carrier.
    """

    name: str
    kind: str
    mass_kg: float
    inertia_over_r2_kg: float
    radius_m: float
    teeth: int | None = None
    orbit_radius_m: float = 0.0
    angle_rad: float = 0.0
    pin_error_m: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if self.kind not in BODY_KINDS:
            raise ValueError(f"body {self.name!r}: kind must be one of {BODY_KINDS}, got {self.kind!r}")
        _positive(self.mass_kg, f"body {self.name!r} mass_kg")
        _positive(self.inertia_over_r2_kg, f"body {self.name!r} inertia_over_r2_kg")
        _positive(self.radius_m, f"body {self.name!r} radius_m")
        if self.kind == "planet":
            _positive(self.orbit_radius_m, f"planet {self.name!r} orbit_radius_m")
        if len(self.pin_error_m) != 2 or not all(math.isfinite(float(x)) for x in self.pin_error_m):
            raise ValueError(
                f"body {self.name!r}: pin_error_m must be two finite numbers (radial, tangential) m"
            )
        if self.kind != "planet" and any(float(x) != 0.0 for x in self.pin_error_m):
            raise ValueError(f"body {self.name!r}: pin_error_m applies to planets only")
        if self.teeth is not None and int(self.teeth) < 3:
            raise ValueError(f"body {self.name!r}: teeth must be an integer >= 3, got {self.teeth!r}")

    @property
    def position_m(self) -> np.ndarray:
        """Nominal centre position in the carrier frame (m)."""
        return self.orbit_radius_m * np.array([math.cos(self.angle_rad), math.sin(self.angle_rad)])


@dataclass(frozen=True)
class Support:
    """A bearing (``kind="radial"``: isotropic x/y spring to ground, or for a planet to its carrier
    pin) or a torsional support (``kind="torsional"``: spring on ``u`` to ground).
    Stiffness in N/m, damping in N·s/m (torsional values in u = r·θ units: k_θ / r²)."""

    body: str
    kind: str
    stiffness_n_per_m: float
    damping_ns_per_m: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in SUPPORT_KINDS:
            raise ValueError(
                f"support on {self.body!r}: kind must be one of {SUPPORT_KINDS}, got {self.kind!r}"
            )
        _non_negative(self.stiffness_n_per_m, f"support {self.kind} on {self.body!r} stiffness_n_per_m")
        _non_negative(self.damping_ns_per_m, f"support {self.kind} on {self.body!r} damping_ns_per_m")


@dataclass(frozen=True)
class Mesh:
    """A gear mesh, a spring-damper along the line of action.

    ``kind="external"``: ``body_a``-``body_b`` (sun-planet or planet-planet);
    ``kind="internal"``: ``body_a`` is the ring, ``body_b`` the planet.
    ``stiffness`` is a constant (N/m) or a :class:`~gearml.physics.stiffness.MeshStiffnessTable`
    (anything with ``phase_cycles``, ``stiffness_n_per_m``, ``period_cycles``, ``mean_n_per_m``).
    The mesh phase is ``cycles_per_input_rev · (input revolutions) + phase_offset_cycles``.
    Damping ``c = damping_coefficient_s · k(t)`` (the paper's μ, s).
    ``flank`` (+1/-1) selects which tooth flank carries the load (the line of action mirrored).
    ``backlash_m``: dead-zone width (contact lost for δ < 0, back-flank contact for δ < -backlash);
    ``math.inf`` = no back-flank contact; ``None`` = linear (never loses contact).
    ``transmission_error_m``: amplitude of a sinusoidal transmission error at the mesh frequency.
    ``radius_a_m`` / ``radius_b_m``: base radius of the toothed section if it differs from the
    body's reference radius (e.g. a ring with two toothed sections).
    """

    name: str
    body_a: str
    body_b: str
    kind: str
    pressure_angle_rad: float
    stiffness: Any
    cycles_per_input_rev: float = 0.0
    phase_offset_cycles: float = 0.0
    damping_coefficient_s: float = 0.0
    flank: int = 1
    backlash_m: float | None = math.inf
    transmission_error_m: float = 0.0
    radius_a_m: float | None = None
    radius_b_m: float | None = None
    stage: str = ""

    def __post_init__(self) -> None:
        if self.kind not in MESH_KINDS:
            raise ValueError(f"mesh {self.name!r}: kind must be one of {MESH_KINDS}, got {self.kind!r}")
        if not 0.0 < self.pressure_angle_rad < math.pi / 2:
            raise ValueError(
                f"mesh {self.name!r}: pressure_angle_rad must be in (0, pi/2), "
                f"got {self.pressure_angle_rad!r}"
            )
        if self.flank not in (1, -1):
            raise ValueError(f"mesh {self.name!r}: flank must be +1 or -1, got {self.flank!r}")
        _non_negative(self.damping_coefficient_s, f"mesh {self.name!r} damping_coefficient_s")
        if self.backlash_m is not None and not (self.backlash_m >= 0.0):
            raise ValueError(
                f"mesh {self.name!r}: backlash_m must be >= 0, inf or None, got {self.backlash_m!r}"
            )
        if isinstance(self.stiffness, (int, float)):
            _positive(self.stiffness, f"mesh {self.name!r} stiffness")
        else:
            values = np.asarray(self.stiffness.stiffness_n_per_m, dtype=float)
            if values.size == 0 or not np.all(np.isfinite(values)) or np.any(values <= 0.0):
                raise ValueError(f"mesh {self.name!r}: stiffness table values must be positive and finite")

    @property
    def mean_stiffness_n_per_m(self) -> float:
        if isinstance(self.stiffness, (int, float)):
            return float(self.stiffness)
        return float(self.stiffness.mean_n_per_m)

    @property
    def period_cycles(self) -> float:
        if isinstance(self.stiffness, (int, float)):
            return 1.0
        return float(self.stiffness.period_cycles)


@dataclass(frozen=True)
class GearSet:
    """A complete lumped-parameter model.

    ``input_body``: body driven by the motor (its torsional support is the motor shaft/coupling,
    the motor runs at the nominal speed); ``load_body``: body on which the load torque acts, against
    its rotation: ``load_direction`` is the sign of the load's generalised force on ``u``
    (minus the sign of the load body's speed for a positive input speed).
    ``rated_torque_nm``: largest load the model is meant for (a higher load warns).
    ``carrier_rev_per_input_rev``: nominal carrier speed / input speed (signed).
    ``drag_torque_nm``: load-independent drag (churning, seals, bearings) added to the load torque.
    ``sensor_bodies``: sensor name -> body whose fixed-frame y acceleration it measures (names ending
    in ``_torsional_accel``: the body's rotational acceleration ü = r·θ̈ instead).
    ``frequency_markers``: name -> characteristic frequency per input revolution (plots, checks).
    ``assumptions``: name -> note for every assumed value (documentation, printed by the CLI).
    """

    name: str
    bodies: tuple[Body, ...]
    meshes: tuple[Mesh, ...]
    supports: tuple[Support, ...]
    input_body: str | None = None
    load_body: str | None = None
    load_direction: int = -1
    carrier_rev_per_input_rev: float = 0.0
    drag_torque_nm: float = 0.0
    rated_torque_nm: float = math.inf
    sensor_bodies: dict[str, str] = field(default_factory=dict)
    frequency_markers: dict[str, float] = field(default_factory=dict)
    assumptions: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = [b.name for b in self.bodies]
        if len(set(names)) != len(names):
            raise ValueError(f"gear set {self.name!r}: body names must be unique, got {names}")
        if not self.bodies:
            raise ValueError(f"gear set {self.name!r}: needs at least one body")
        by_name = {b.name: b for b in self.bodies}
        carriers = [b for b in self.bodies if b.kind == "carrier"]
        if len(carriers) > 1:
            raise ValueError(f"gear set {self.name!r}: at most one carrier, got {len(carriers)}")
        for mesh in self.meshes:
            for role in ("body_a", "body_b"):
                body_name = getattr(mesh, role)
                if body_name not in by_name:
                    raise ValueError(
                        f"mesh {mesh.name!r}: {role}={body_name!r} is not a body of {self.name!r}"
                    )
                if by_name[body_name].kind not in TOOTHED_KINDS:
                    raise ValueError(
                        f"mesh {mesh.name!r}: {body_name!r} is a {by_name[body_name].kind} and has no teeth"
                    )
            a, b = by_name[mesh.body_a], by_name[mesh.body_b]
            if mesh.kind == "internal" and not (a.kind == "ring" and b.kind == "planet"):
                raise ValueError(
                    f"mesh {mesh.name!r}: an internal mesh needs body_a a ring and body_b a planet"
                )
            if mesh.kind == "external" and "ring" in (a.kind, b.kind):
                raise ValueError(f"mesh {mesh.name!r}: a ring mesh must be kind='internal'")
        for support in self.supports:
            if support.body not in by_name:
                raise ValueError(f"support: body {support.body!r} is not a body of {self.name!r}")
            if support.kind == "torsional" and by_name[support.body].kind == "planet":
                raise ValueError(f"support on planet {support.body!r}: planets take radial supports only")
        if any(b.kind == "planet" for b in self.bodies) and not carriers:
            if any(s.kind == "radial" and by_name[s.body].kind == "planet" for s in self.supports):
                raise ValueError(f"gear set {self.name!r}: planet bearings need a carrier body")
        for role in ("input_body", "load_body"):
            value = getattr(self, role)
            if value is not None and value not in by_name:
                raise ValueError(f"gear set {self.name!r}: {role}={value!r} is not a body")
        if self.load_direction not in (1, -1):
            raise ValueError(f"gear set {self.name!r}: load_direction must be +1 or -1")
        _non_negative(self.drag_torque_nm, f"gear set {self.name!r} drag_torque_nm")
        for sensor, body_name in self.sensor_bodies.items():
            if body_name not in by_name:
                raise ValueError(
                    f"gear set {self.name!r}: sensor {sensor!r} names unknown body {body_name!r}"
                )

    # ------------------------------------------------------------------ indexing
    @property
    def n_dof(self) -> int:
        return 3 * len(self.bodies)

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(f"no body {name!r} in gear set {self.name!r}; bodies: {[b.name for b in self.bodies]}")

    def body_index(self, name: str) -> int:
        for i, b in enumerate(self.bodies):
            if b.name == name:
                return i
        raise KeyError(f"no body {name!r} in gear set {self.name!r}")

    def dof(self, body: str, coord: str) -> int:
        """Index of DOF ``coord`` ('x', 'y' or 'u') of ``body``."""
        return 3 * self.body_index(body) + COORDS.index(coord)

    @property
    def dof_labels(self) -> list[str]:
        return [f"{b.name}.{c}" for b in self.bodies for c in COORDS]

    @property
    def carrier(self) -> Body | None:
        for b in self.bodies:
            if b.kind == "carrier":
                return b
        return None

    def replace(self, **changes: Any) -> GearSet:
        return replace(self, **changes)

    # ------------------------------------------------------------------ matrices
    def mass_vector(self) -> np.ndarray:
        """Diagonal of the mass matrix (kg): m, m, I/r² per body."""
        return np.array([v for b in self.bodies for v in (b.mass_kg, b.mass_kg, b.inertia_over_r2_kg)])

    def mass_matrix(self) -> np.ndarray:
        return np.diag(self.mass_vector())

    def support_elements(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows ``g`` (n_el, n_dof), stiffness (n_el,) and damping (n_el,) of all support springs."""
        rows, k, c, _ = self._support_elements()
        return rows, k, c

    def support_rest_force(self) -> np.ndarray:
        """Constant generalised force (N) of the support springs' rest offsets (planet pin errors)."""
        rows, k, _, rest = self._support_elements()
        return rows.T @ (k * rest) if len(k) else np.zeros(self.n_dof)

    def _support_elements(self):
        rows, k, c, rest = [], [], [], []
        carrier = self.carrier
        for s in self.supports:
            body = self.body(s.body)
            if s.kind == "torsional":
                g = np.zeros(self.n_dof)
                g[self.dof(body.name, "u")] = 1.0
                rows.append(g), k.append(s.stiffness_n_per_m), c.append(s.damping_ns_per_m), rest.append(0.0)
                continue
            if body.kind == "planet":
                psi = body.angle_rad
                e = np.array([math.cos(psi), math.sin(psi)])
                t = np.array([-math.sin(psi), math.cos(psi)])
                lever = body.orbit_radius_m / carrier.radius_m
                for direction, u_coef, offset in (
                    (e, 0.0, body.pin_error_m[0]),
                    (t, lever, body.pin_error_m[1]),
                ):
                    g = np.zeros(self.n_dof)
                    g[self.dof(body.name, "x")] += direction[0]
                    g[self.dof(body.name, "y")] += direction[1]
                    g[self.dof(carrier.name, "x")] -= direction[0]
                    g[self.dof(carrier.name, "y")] -= direction[1]
                    g[self.dof(carrier.name, "u")] -= u_coef
                    rows.append(g), k.append(s.stiffness_n_per_m), c.append(s.damping_ns_per_m)
                    rest.append(offset)
            else:
                for coord in ("x", "y"):
                    g = np.zeros(self.n_dof)
                    g[self.dof(body.name, coord)] = 1.0
                    (
                        rows.append(g),
                        k.append(s.stiffness_n_per_m),
                        c.append(s.damping_ns_per_m),
                        rest.append(0.0),
                    )
        if not rows:
            return np.zeros((0, self.n_dof)), np.zeros(0), np.zeros(0), np.zeros(0)
        return np.array(rows), np.array(k, dtype=float), np.array(c, dtype=float), np.array(rest, dtype=float)

    def support_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """Constant stiffness and damping matrices of the supports (N/m, N·s/m)."""
        g, k, c = self.support_elements()
        return (g.T * k) @ g, (g.T * c) @ g

    def mesh_line_of_action(self, mesh: Mesh) -> np.ndarray:
        """Unit vector of the line of action (carrier frame), direction of the force on ``body_b``
        for an external mesh and on the ring for an internal one."""
        a, b = self.body(mesh.body_a), self.body(mesh.body_b)
        centre_line = b.position_m - a.position_m
        dist = float(np.hypot(*centre_line))
        if dist <= 0.0:
            raise ValueError(f"mesh {mesh.name!r}: bodies {a.name!r} and {b.name!r} share a centre")
        e = centre_line / dist
        angle = mesh.flank * (math.pi / 2 - mesh.pressure_angle_rad)
        rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
        return rot @ e

    def mesh_row(self, mesh: Mesh) -> np.ndarray:
        """Row ``g`` with mesh deflection δ = g·q (m), positive in compression of the loaded flank."""
        a, b = self.body(mesh.body_a), self.body(mesh.body_b)
        n = self.mesh_line_of_action(mesh)
        rho_a = (mesh.radius_a_m or a.radius_m) / a.radius_m
        rho_b = (mesh.radius_b_m or b.radius_m) / b.radius_m
        g = np.zeros(self.n_dof)
        if mesh.kind == "external":
            sign_a, sign_b, disp_sign = 1.0, 1.0, 1.0
        else:  # ring a, planet b: delta = (d_p - d_r).n + flank (u_p - u_r)
            sign_a, sign_b, disp_sign = -1.0, 1.0, -1.0
        g[self.dof(a.name, "x")] += disp_sign * n[0]
        g[self.dof(a.name, "y")] += disp_sign * n[1]
        g[self.dof(b.name, "x")] -= disp_sign * n[0]
        g[self.dof(b.name, "y")] -= disp_sign * n[1]
        g[self.dof(a.name, "u")] += mesh.flank * sign_a * rho_a
        g[self.dof(b.name, "u")] += mesh.flank * sign_b * rho_b
        return g

    def mesh_rows(self) -> np.ndarray:
        if not self.meshes:
            return np.zeros((0, self.n_dof))
        return np.array([self.mesh_row(m) for m in self.meshes])

    def mean_mesh_stiffness(self) -> np.ndarray:
        return np.array([m.mean_stiffness_n_per_m for m in self.meshes], dtype=float)

    def stiffness_matrix(self, mesh_stiffness_n_per_m: np.ndarray | None = None) -> np.ndarray:
        """K = supports + Σ_j k_j g_j g_jᵀ, by default at mean mesh stiffness (N/m)."""
        k_sup, _ = self.support_matrices()
        k_mesh = (
            self.mean_mesh_stiffness()
            if mesh_stiffness_n_per_m is None
            else np.asarray(mesh_stiffness_n_per_m)
        )
        g = self.mesh_rows()
        return k_sup + (g.T * k_mesh) @ g

    def damping_matrix(self, mesh_stiffness_n_per_m: np.ndarray | None = None) -> np.ndarray:
        """C = supports + Σ_j μ_j k_j g_j g_jᵀ (N·s/m)."""
        _, c_sup = self.support_matrices()
        k_mesh = (
            self.mean_mesh_stiffness()
            if mesh_stiffness_n_per_m is None
            else np.asarray(mesh_stiffness_n_per_m)
        )
        mu = np.array([m.damping_coefficient_s for m in self.meshes], dtype=float)
        g = self.mesh_rows()
        return c_sup + (g.T * (mu * k_mesh)) @ g

    def load_vector(self, load_nm: float) -> np.ndarray:
        """Constant generalised force (N): the load torque ``load_nm`` (N·m, plus drag) on the load
        body's ``u`` and the planet pin errors' support preload."""
        f = self.support_rest_force()
        if self.load_body is None:
            return f
        body = self.body(self.load_body)
        f[self.dof(body.name, "u")] = self.load_direction * (load_nm + self.drag_torque_nm) / body.radius_m
        return f

    def static_deflection(self, load_nm: float) -> np.ndarray:
        """Static displacement (m) at mean mesh stiffness under the load torque ``load_nm`` (N·m; linear)."""
        k = self.stiffness_matrix()
        f = self.load_vector(load_nm)
        try:
            return np.linalg.solve(k, f)
        except np.linalg.LinAlgError as exc:
            raise ValueError(
                f"gear set {self.name!r}: stiffness matrix is singular (a rigid-body mode is not "
                "held by a support); add a torsional support to the input body"
            ) from exc

    def static_mesh_forces(self, load_nm: float) -> np.ndarray:
        """Static mesh forces (N, positive = loaded flank in contact) at mean stiffness."""
        return self.mean_mesh_stiffness() * (self.mesh_rows() @ self.static_deflection(load_nm))

    def with_loaded_flanks(self, load_nm: float = 1000.0) -> GearSet:
        """Copy with every mesh's ``flank`` chosen so that the load compresses it (δ > 0)."""
        gs = self
        for _ in range(4):
            forces = gs.static_mesh_forces(load_nm)
            flip = forces < 0.0
            if not np.any(flip):
                return gs
            meshes = tuple(
                replace(m, flank=-m.flank) if f else m for m, f in zip(gs.meshes, flip, strict=True)
            )
            gs = replace(gs, meshes=meshes)
        raise ValueError(f"gear set {self.name!r}: could not find loaded flanks consistent with the load")


# ---------------------------------------------------------------------------------------- TOML files
_TOP_KEYS = {
    "name",
    "input_body",
    "load_body",
    "load_direction",
    "carrier_rev_per_input_rev",
    "drag_torque_nm",
    "rated_torque_nm",
    "sensor_bodies",
    "frequency_markers",
    "assumptions",
    "bodies",
    "meshes",
    "supports",
}
_BODY_KEYS = {
    "name",
    "kind",
    "mass_kg",
    "inertia_over_r2_kg",
    "radius_m",
    "teeth",
    "orbit_radius_m",
    "angle_rad",
    "angle_deg",
    "pin_error_m",
}
_SUPPORT_KEYS = {"body", "kind", "stiffness_n_per_m", "damping_ns_per_m"}
_MESH_KEYS = {
    "name",
    "body_a",
    "body_b",
    "kind",
    "pressure_angle_rad",
    "pressure_angle_deg",
    "stiffness_n_per_m",
    "cycles_per_input_rev",
    "phase_offset_cycles",
    "damping_coefficient_s",
    "flank",
    "backlash_m",
    "transmission_error_m",
    "radius_a_m",
    "radius_b_m",
    "stage",
}


def _check_keys(entry: dict, allowed: set, where: str) -> None:
    unknown = set(entry) - allowed
    if unknown:
        raise ValueError(f"{where}: unknown keys {sorted(unknown)}; allowed: {sorted(allowed)}")


def _angle(entry: dict, base: str, where: str, required: bool) -> float:
    if f"{base}_rad" in entry and f"{base}_deg" in entry:
        raise ValueError(f"{where}: give {base}_rad or {base}_deg, not both")
    if f"{base}_rad" in entry:
        return float(entry[f"{base}_rad"])
    if f"{base}_deg" in entry:
        return math.radians(float(entry[f"{base}_deg"]))
    if required:
        raise ValueError(f"{where}: missing {base}_rad (or {base}_deg)")
    return 0.0


def gearset_from_dict(data: dict, source: str = "<dict>") -> GearSet:
    """Build a :class:`GearSet` from the TOML layout documented in docs/physics.md section 7 (SI units;
    angles as ``*_rad`` or ``*_deg``; a mesh without ``backlash_m`` is linear)."""
    _check_keys(data, _TOP_KEYS, source)
    try:
        bodies = []
        for i, b in enumerate(data.get("bodies", [])):
            where = f"{source}: bodies[{i}]"
            _check_keys(b, _BODY_KEYS, where)
            kw = {k: v for k, v in b.items() if k not in ("angle_rad", "angle_deg")}
            if "pin_error_m" in kw:
                kw["pin_error_m"] = tuple(kw["pin_error_m"])
            bodies.append(Body(angle_rad=_angle(b, "angle", where, False), **kw))
        supports = []
        for i, s in enumerate(data.get("supports", [])):
            _check_keys(s, _SUPPORT_KEYS, f"{source}: supports[{i}]")
            supports.append(Support(**s))
        meshes = []
        for i, m in enumerate(data.get("meshes", [])):
            where = f"{source}: meshes[{i}]"
            _check_keys(m, _MESH_KEYS, where)
            if "stiffness_n_per_m" not in m:
                raise ValueError(f"{where}: missing stiffness_n_per_m")
            kw = {
                k: v
                for k, v in m.items()
                if k not in ("pressure_angle_rad", "pressure_angle_deg", "stiffness_n_per_m", "backlash_m")
            }
            backlash = m.get("backlash_m")
            if isinstance(backlash, str):
                if backlash != "inf":
                    raise ValueError(f"{where}: backlash_m must be a number or 'inf', got {backlash!r}")
                backlash = math.inf
            meshes.append(
                Mesh(
                    pressure_angle_rad=_angle(m, "pressure_angle", where, True),
                    stiffness=float(m["stiffness_n_per_m"]),
                    backlash_m=backlash,
                    **kw,
                )
            )
        top = {k: v for k, v in data.items() if k not in ("bodies", "meshes", "supports")}
        if "name" not in top:
            raise ValueError(f"{source}: missing top-level 'name'")
        try:  # the topology checks (a mesh naming an unknown body, ...) name the file too
            return GearSet(bodies=tuple(bodies), meshes=tuple(meshes), supports=tuple(supports), **top)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from exc
    except TypeError as exc:  # missing required field
        raise ValueError(f"{source}: {exc}") from exc


def load_gearset(path) -> GearSet:
    """Read a gear-set TOML file (format: docs/physics.md section 7, example: experiments/gearsets/)."""
    import tomllib
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"gear-set file {str(path)!r} does not exist")
    with path.open("rb") as fh:
        try:
            data = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: invalid TOML: {exc}") from exc
    return gearset_from_dict(data, str(path))
