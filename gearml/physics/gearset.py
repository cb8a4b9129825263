"""Lumped-parameter description of a gear train (planetary and fixed-axis stages) and assembly of
its matrices.

Every body (sun, ring, carrier, planet, fixed-axis gear, housing) has three degrees of freedom:
translations ``x``, ``y`` (m) and ``u = r·θ`` (m), the rotation times the body's reference radius
(base radius of a gear, planet circle of a carrier, 1 m for the housing), as in the paper's
Eqs. (1)-(6) and Lin & Parker (1999).

Frames: the bodies of a planetary stage are written in the frame rotating with its carrier at the
carrier's nominal speed, fixed-axis gears and the housing in the fixed (housing) frame; every
coordinate is a vibratory displacement about the nominal rigid-body motion. Gyroscopic and
centripetal terms are neglected (carrier speed 2.3 Hz against natural frequencies above 100 Hz;
Lin & Parker's Ω_c = 0 benchmark), so bodies of different frames couple through rotations (shaft
torsion) and isotropic supports only. Sensors in the fixed frame are obtained by rotating a body's
accelerations with its frame's angle (see :mod:`gearml.physics.simulate`).

Every linear element is a spring-damper acting on one linear combination ``g·q`` of the DOFs:
bearings (two springs per radial support, centre body to ground or planet pin to carrier),
torsional supports (``u`` to ground), couplings between two bodies (shaft torsion, a bearing in
the housing) and meshes (deflection along the line of action, ``δ = g·q``, positive in
compression). The mesh row vectors ``g`` follow from the positions of the bodies and the pressure
angle; for Lin & Parker's single-stage set they reproduce their Eq. (1).

Above 600 lines (about 630): the assembly checks (planets that overlap, supports, meshes) stay with
the gear set they validate, so a gear set cannot be built without them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from gearml.physics.tachometer import TachometerSensor

BODY_KINDS = ("sun", "ring", "carrier", "planet", "gear", "housing")
TOOTHED_KINDS = ("sun", "ring", "planet", "gear")
MESH_KINDS = ("external", "internal")
SUPPORT_KINDS = ("radial", "torsional")
SENSOR_KINDS = ("translational", "torsional")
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
    Planets sit on their carrier (``carrier``: its body name; None: the gear set's only carrier) at
    ``orbit_radius_m`` and angle ``angle_rad`` (carrier frame, measured from the x axis); centre
    bodies at the origin; a fixed-axis gear's centre at ``orbit_radius_m``, ``angle_rad`` in the
    housing frame. ``teeth`` is None for the carrier and the housing.
    ``frame_rev_per_input_rev``: the nominal speed of the frame its coordinates are written in
    (rev per input rev; None: ``GearSet.carrier_rev_per_input_rev``; 0: the fixed frame).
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
    carrier: str | None = None
    frame_rev_per_input_rev: float | None = None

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
        """Nominal centre position in its frame (m)."""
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
class Coupling:
    """A spring-damper between two bodies: ``kind="torsional"``: a shaft between the rotations,
    stiffness in N·m/rad (damping N·m·s/rad) on θ_a − θ_b (θ = u/r); ``kind="radial"``: an isotropic
    bearing (N/m, N·s/m) from ``body_a``'s centre to the point of ``body_b`` (the housing) under it."""

    body_a: str
    body_b: str
    kind: str
    stiffness: float
    damping: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in SUPPORT_KINDS:
            raise ValueError(f"coupling {self.body_a!r}-{self.body_b!r}: kind must be one of {SUPPORT_KINDS}")
        _non_negative(self.stiffness, f"coupling {self.body_a!r}-{self.body_b!r} stiffness")
        _non_negative(self.damping, f"coupling {self.body_a!r}-{self.body_b!r} damping")


@dataclass(frozen=True)
class Sensor:
    """An output channel: ``kind="translational"``: the fixed-frame acceleration of ``body`` along
    ``direction_rad`` (None: the simulation's ``sensor_direction_rad``), at ``position_m`` of a
    housing body (its centre otherwise); ``kind="torsional"``: ü = r·θ̈ of ``body`` (m/s²)."""

    name: str
    body: str
    kind: str = "translational"
    direction_rad: float | None = None
    position_m: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in SENSOR_KINDS:
            raise ValueError(f"sensor {self.name!r}: kind must be one of {SENSOR_KINDS}, got {self.kind!r}")


@dataclass(frozen=True)
class Mesh:
    """A gear mesh, a spring-damper along the line of action.

    ``kind="external"``: ``body_a``-``body_b`` (sun-planet, planet-planet, two fixed-axis gears);
    ``kind="internal"``: ``body_a`` carries the internal (ring) gear, ``body_b`` the pinion.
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
            values = np.asarray(self.stiffness.stiffness_n_per_m, dtype=float)  # 0 where a tooth is missing
            if (
                values.size == 0
                or not np.all(np.isfinite(values))
                or np.any(values < 0.0)
                or values.max() <= 0
            ):
                raise ValueError(
                    f"mesh {self.name!r}: stiffness table values must be >= 0, finite, not all 0"
                )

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
    ``sensors``: the output channels (:class:`Sensor`); without them ``sensor_bodies``: sensor name ->
    body whose fixed-frame acceleration it measures (names ending in ``_torsional_accel``: the body's
    rotational acceleration ü = r·θ̈ instead).
    ``couplings``: spring-dampers between bodies (shaft torsion, bearings in a housing body).
    ``frequency_markers``: name -> characteristic frequency per input revolution (plots, checks);
    ``mesh_markers`` the names among them drawn with their harmonics, ``sideband_markers`` sideband
    spacing name -> the mesh marker the sidebands sit around.
    ``assumptions``: name -> note for every assumed value (documentation, printed by the CLI).
    ``tachometer``: a :class:`TachometerSensor` whose pulse train every simulation adds to its sensors.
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
    couplings: tuple[Coupling, ...] = ()
    sensors: tuple[Sensor, ...] = ()
    mesh_markers: tuple[str, ...] = ()
    sideband_markers: dict[str, str] = field(default_factory=dict)
    tachometer: TachometerSensor | None = None

    def __post_init__(self) -> None:
        names = [b.name for b in self.bodies]
        if len(set(names)) != len(names):
            raise ValueError(f"gear set {self.name!r}: body names must be unique, got {names}")
        if not self.bodies:
            raise ValueError(f"gear set {self.name!r}: needs at least one body")
        by_name = {b.name: b for b in self.bodies}
        carriers = [b for b in self.bodies if b.kind == "carrier"]
        for b in self.bodies:
            if b.kind != "planet":
                continue
            if b.carrier is None and len(carriers) > 1:
                raise ValueError(f"planet {b.name!r}: name its carrier (the gear set has {len(carriers)})")
            if b.carrier is not None and (b.carrier not in by_name or by_name[b.carrier].kind != "carrier"):
                raise ValueError(f"planet {b.name!r}: carrier {b.carrier!r} is not a carrier body")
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
            if mesh.kind == "internal" and not (a.kind in ("ring", "gear") and b.kind in ("planet", "gear")):
                raise ValueError(
                    f"mesh {mesh.name!r}: an internal mesh needs body_a a ring (or fixed-axis internal gear) "
                    "and body_b a planet (or fixed-axis pinion)"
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
        for c in self.couplings:
            for body_name in (c.body_a, c.body_b):
                if body_name not in by_name:
                    raise ValueError(f"coupling: body {body_name!r} is not a body of {self.name!r}")
        _check_planets_apart(self.name, [b for b in self.bodies if b.kind == "planet"], self.meshes)
        for sensor in self.sensor_list:
            if sensor.body not in by_name:
                raise ValueError(
                    f"gear set {self.name!r}: sensor {sensor.name!r} names unknown body {sensor.body!r}"
                )
            if sensor.position_m is not None and by_name[sensor.body].kind != "housing":
                raise ValueError(f"sensor {sensor.name!r}: a position is for sensors on a housing body")
        if self.tachometer is not None and self.tachometer.channel in {s.name for s in self.sensor_list}:
            raise ValueError(f"tachometer channel {self.tachometer.channel!r} is also a sensor's name")

    @property
    def sensor_list(self) -> tuple[Sensor, ...]:
        """``sensors``, or the sensors of ``sensor_bodies`` (names ending in ``_torsional_accel``:
        torsional)."""
        if self.sensors:
            return self.sensors
        return tuple(
            Sensor(name, body, "torsional" if name.endswith("_torsional_accel") else "translational")
            for name, body in self.sensor_bodies.items()
        )

    def frame_rev_per_input_rev(self, body: str) -> float:
        """Nominal speed of the frame ``body``'s coordinates are written in (rev per input rev)."""
        rate = self.body(body).frame_rev_per_input_rev
        return self.carrier_rev_per_input_rev if rate is None else rate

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
        """The first carrier body (None without one)."""
        for b in self.bodies:
            if b.kind == "carrier":
                return b
        return None

    def carrier_of(self, planet: Body) -> Body:
        return self.body(planet.carrier) if planet.carrier is not None else self.carrier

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
        for s in self.supports:
            body = self.body(s.body)
            if s.kind == "torsional":
                g = np.zeros(self.n_dof)
                g[self.dof(body.name, "u")] = 1.0
                rows.append(g), k.append(s.stiffness_n_per_m), c.append(s.damping_ns_per_m), rest.append(0.0)
                continue
            if body.kind == "planet":
                carrier = self.carrier_of(body)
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
        for cp in self.couplings:
            a, b = self.body(cp.body_a), self.body(cp.body_b)
            if cp.kind == "torsional":
                g = np.zeros(self.n_dof)
                g[self.dof(a.name, "u")] += 1.0 / a.radius_m
                g[self.dof(b.name, "u")] -= 1.0 / b.radius_m
                rows.append(g), k.append(cp.stiffness), c.append(cp.damping), rest.append(0.0)
                continue
            px, py = a.position_m - b.position_m  # the point of b under a's centre, from b's centre
            for coord, lever in (("x", py / b.radius_m), ("y", -px / b.radius_m)):
                g = np.zeros(self.n_dof)
                g[self.dof(a.name, coord)] += 1.0
                g[self.dof(b.name, coord)] -= 1.0
                g[self.dof(b.name, "u")] += lever
                rows.append(g), k.append(cp.stiffness), c.append(cp.damping), rest.append(0.0)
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


def _check_planets_apart(name: str, planets: list[Body], meshes) -> None:
    """``ValueError`` when two planets of one carrier and stage (one plane: the stage of their meshes)
    sit inside each other: one's centre within the other's base circle, as 403 planets on one orbit
    would. Lumped parameters may overlap less than that (Lin & Parker's planet-count study puts six
    planets on the geometry of three), so a partial overlap of the base circles is let through."""
    stage_of: dict[str, str] = {}
    for m in meshes:
        for body in (m.body_a, m.body_b):
            stage_of.setdefault(body, m.stage)
    by_carrier: dict[tuple, list[Body]] = {}
    for p in planets:
        by_carrier.setdefault((p.carrier, stage_of.get(p.name, "")), []).append(p)
    for group in by_carrier.values():
        if len(group) < 2:
            continue
        xy = np.array([p.position_m for p in group])
        radius = np.array([p.radius_m for p in group])
        distance = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(distance, np.inf)
        overlapping = np.argwhere(distance < np.maximum(radius[:, None], radius[None]))
        if len(overlapping):
            i, j = overlapping[0]  # the first pair, in the bodies' order
            inside = max(radius[i], radius[j]) * 1e3
            raise ValueError(
                f"gear set {name!r}: planets {group[i].name!r} and {group[j].name!r} overlap: their centres "
                f"are {distance[i, j] * 1e3:.4g} mm apart, inside the {inside:.4g} mm "
                f"base radius ({len(group)} planets on the carrier); fewer planets, smaller ones or a larger "
                "orbit"
            )


def gearset_from_dict(data: dict, source: str = "<dict>") -> GearSet:
    """A :class:`GearSet` from the lumped-parameter TOML layout (:mod:`gearml.physics.gearset_file`)."""
    from gearml.physics.gearset_file import gearset_from_dict as from_dict

    return from_dict(data, source)


def load_gearset(path) -> GearSet:
    """Read a lumped-parameter gear-set TOML file (:mod:`gearml.physics.gearset_file`)."""
    from gearml.physics.gearset_file import load_gearset as load

    return load(path)
