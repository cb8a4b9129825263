"""The machine TOML format read into a :class:`gearml.physics.machine.Machine`: every key checked
(unknown keys, wrong types and missing values are ``InputError`` naming the file, the table and the
key). Lengths take a ``_m`` or ``_mm`` suffix (bearing diameters also ``_in``), angles ``_deg`` or
``_rad``. The format is in ``docs/physics.md`` section 7."""

from __future__ import annotations

import math
from typing import Any

from gearml.errors import InputError, quoted
from gearml.physics.gearbox import Bearing, Gear, Gearbox, Mesh, PlanetarySet, Tachometer
from gearml.physics.geometry import STEEL, Material
from gearml.physics.machine import (
    BearingSupport,
    CrackModel,
    GearGeometry,
    HousingSpec,
    Machine,
    MeshDefaults,
    MeshDynamics,
    MotorSpec,
    SensorSpec,
    ShaftDynamics,
    StageDynamics,
    StiffnessSettings,
)

_LENGTH_SUFFIX = {"_m": 1.0, "_mm": 1e-3}
_ANGLE_SUFFIX = {"_deg": math.pi / 180.0, "_rad": 1.0}


def _keys(*names: str, lengths=(), angles=()) -> set[str]:
    out = set(names)
    out |= {f"{n}{s}" for n in lengths for s in _LENGTH_SUFFIX}
    out |= {f"{n}{s}" for n in angles for s in _ANGLE_SUFFIX}
    return out


_GEAR_LENGTHS = ("module", "face_width", "bore_radius", "rim_thickness", "full_crack_length")
_GEOMETRY = _keys(
    "addendum_coef", "dedendum_coef", "profile_shift", "material",
    lengths=_GEAR_LENGTHS, angles=("pressure_angle",),
)  # fmt: skip
_BODY = _keys("mass_kg", "inertia_kg_m2", "inertia_over_r2_kg", lengths=("base_radius",))
_MESH = {"mesh_damping_s", "backlash_m", "transmission_error_m"}
_TOP = {
    "name", "description", "input_shaft", "load_shaft", "speed_min_rpm", "speed_max_rpm",
    "nominal_speed_rpm", "nominal_load_nm", "rated_torque_nm", "drag_torque_nm", "defaults", "materials",
    "stiffness", "damage", "motor", "housing", "shafts", "gears", "meshes", "planetary", "tachometer",
    "bearings", "sensors", "assumptions",
}  # fmt: skip
_TABLES = {
    "top": _TOP,
    "defaults": _GEOMETRY | _MESH | {"bearing_damping_s"},
    "shafts": {"name", "held", "torsional_stiffness_nm_per_rad", "torsional_stiffness_n_per_m",
               "torsional_damping_s", "mass_kg", "inertia_kg_m2"},
    "gears": {"name", "teeth", "shaft"} | _GEOMETRY | _BODY,
    "meshes": _keys("name", "gears", "internal", "stiffness_n_per_m", "damping_s", "backlash_m",
                    "transmission_error_m", angles=("angle",)),
    "planetary": _keys(
        "name", "sun_teeth", "ring_teeth", "planet_teeth", "n_planets", "fixed", "sun_shaft", "ring_shaft",
        "carrier_shaft", "planet_bearing_stiffness_n_per_m", "planet_bearing_damping_s", "pin_errors_m",
        "mesh_stiffness_n_per_m", "phasing", "sun", "ring", "planet", "planet1", "planet2",
        "mesh_damping_s", "backlash_m", lengths=("carrier_radius",), angles=("planet_angles",),
    ) | _GEOMETRY,
    "tachometer": {"shaft", "pulses_per_rev", "channel"},
    "bearings": {"name", "shaft", "gear", "n_elements", "contact_angle_deg", "radial_stiffness_n_per_m",
                 "damping_s"}
    | {f"{d}_diameter_{u}" for d in ("element", "pitch") for u in ("m", "mm", "in")},
    "sensors": _keys("name", "body", "kind", "position_m", "position_mm", angles=("direction",)),
    "motor": {"stiffness_nm_per_rad", "damping_ratio"},
    "housing": {"mass_kg", "inertia_kg_m2", "mount_stiffness_n_per_m", "mount_torsional_stiffness_nm_per_rad",
                "mount_damping_s"},
    "stiffness": {"improved", "fillet_foundation", "shear_factor", "points_per_cycle"},
    "damage": _keys("crack_section_rule", angles=("crack_angle",)),
    "materials": {"youngs_modulus_pa", "poisson_ratio", "density_kg_per_m3"},
    "member": _GEOMETRY | _BODY,
}  # fmt: skip
_REQUIRED = {
    "shafts": {"name"}, "gears": {"name", "teeth", "shaft"}, "meshes": {"name", "gears"},
    "planetary": {"name", "sun_teeth", "ring_teeth", "planet_teeth", "n_planets"},
    "tachometer": {"shaft", "pulses_per_rev"}, "bearings": {"name", "shaft"}, "sensors": {"name", "body"},
    "motor": {"stiffness_nm_per_rad"},
    "housing": {"mass_kg", "inertia_kg_m2", "mount_stiffness_n_per_m",
                "mount_torsional_stiffness_nm_per_rad"},
}  # fmt: skip


class _Table:
    """One TOML table being read: typed getters whose errors name the file, the table and the key."""

    def __init__(self, entry: Any, kind: str, where: str):
        if not isinstance(entry, dict):
            raise InputError(f"{where} must be a table, got {type(entry).__name__}")
        unknown = sorted(set(entry) - _TABLES[kind])
        if unknown:
            raise InputError(f"{where}: unknown key {unknown[0]!r}; allowed keys: {sorted(_TABLES[kind])}")
        missing = sorted(_REQUIRED.get(kind, set()) - set(entry))
        if missing:
            raise InputError(f"{where}: missing key {missing[0]!r}")
        self.entry, self.where = entry, where

    def __contains__(self, key):
        return key in self.entry

    def raw(self, key, default=None):
        return self.entry.get(key, default)

    def number(self, key, default=None):
        if key not in self.entry:
            return default
        v = self.entry[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise InputError(f"{self.where}: {key} must be a finite number, got {quoted(v)}")
        return float(v)

    def integer(self, key, minimum: int = 1, default=None):
        if key not in self.entry:
            return default
        v = self.entry[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
            raise InputError(f"{self.where}: {key} must be an integer >= {minimum}, got {quoted(v)}")
        return int(v)

    def flag(self, key, default=False):
        v = self.entry.get(key, default)
        if not isinstance(v, bool):
            raise InputError(f"{self.where}: {key} must be true or false, got {quoted(v)}")
        return v

    def text(self, key, default=None):
        v = self.entry.get(key, default)
        if v is not None and not isinstance(v, str):
            raise InputError(f"{self.where}: {key} must be a string, got {quoted(v)}")
        return v

    def _suffixed(self, base, suffixes, default):
        given = [s for s in suffixes if f"{base}{s}" in self.entry]
        if len(given) > 1:
            raise InputError(f"{self.where}: give one of {[base + s for s in given]}, not several")
        if not given:
            return default
        key = f"{base}{given[0]}"
        v = self.entry[key]
        if isinstance(v, list):
            return [self._scalar(key, x) * suffixes[given[0]] for x in v]
        return self._scalar(key, v) * suffixes[given[0]]

    def _scalar(self, key, v):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise InputError(f"{self.where}: {key} must be a finite number, got {quoted(v)}")
        return float(v)

    def length(self, base, default=None):
        return self._suffixed(base, _LENGTH_SUFFIX, default)

    def angle(self, base, default=None):
        return self._suffixed(base, _ANGLE_SUFFIX, default)

    def backlash(self, key="backlash_m"):
        """(backlash m or None, linear): a number, "inf" (no back flank) or "linear" (never separates)."""
        v = self.entry.get(key)
        if v is None:
            return None, False
        if v == "linear":
            return None, True
        if v == "inf":
            return math.inf, False
        b = self.number(key)
        if b < 0:
            raise InputError(f"{self.where}: {key} must be >= 0, 'inf' or 'linear', got {quoted(v)}")
        return b, False


def _entries(data, key, source):
    items = data.get(key, [])
    if not isinstance(items, list):
        raise InputError(f"{source}: {key} must be an array of tables ([[{key}]])")
    out = []
    for i, e in enumerate(items):
        label = e.get("name") if isinstance(e, dict) else None
        where = f"{source}: [[{key}]] entry {i + 1}" + (f" ({label!r})" if label else "")
        out.append(_Table(e, key, where))
    return out


def _single(data, key, source):
    return _Table(data[key], key, f"{source}: [{key}]") if key in data else None


def _materials(data, source) -> dict[str, Material]:
    out = {"steel": STEEL}
    table = data.get("materials", {})
    if not isinstance(table, dict):
        raise InputError(f"{source}: [materials] must be a table of [materials.<name>] tables")
    for name, entry in table.items():
        t = _Table(entry, "materials", f"{source}: [materials.{name}]")
        try:
            out[name] = Material(
                t.number("youngs_modulus_pa", STEEL.youngs_modulus_pa),
                t.number("poisson_ratio", STEEL.poisson_ratio),
                t.number("density_kg_per_m3", STEEL.density_kg_per_m3), name,
            )  # fmt: skip
        except ValueError as exc:
            raise InputError(f"{t.where}: {exc}") from None
    return out


def _geometry(layers: list[_Table], name: str, teeth: int, internal: bool, materials) -> GearGeometry:
    """A gear's geometry from its tables, the most specific last (defaults, stage, member, gear)."""
    values: dict[str, Any] = {}
    for t in layers:
        for base in _GEAR_LENGTHS:
            v = t.length(base)
            if v is not None:
                values[f"{base}_m"] = v
        a = t.angle("pressure_angle")
        if a is not None:
            values["pressure_angle_rad"] = a
        for key in ("addendum_coef", "dedendum_coef", "profile_shift"):
            if key in t:
                values[key] = t.number(key)
        if "material" in t:
            m = t.text("material")
            if m not in materials:
                raise InputError(f"{t.where}: material {m!r} is not defined; materials: {sorted(materials)}")
            values["material"] = materials[m]
        for key in ("mass_kg", "inertia_kg_m2", "inertia_over_r2_kg"):  # gear and member tables only
            if key in t:
                values[key] = t.number(key)
        r = t.length("base_radius")
        if r is not None:
            values["base_radius_m"] = r
    return GearGeometry(name, teeth, internal=internal, **values)


def parse_machine(data: dict, source: str = "machine") -> Machine:
    """See the module docstring; :func:`gearml.physics.machine.machine_from_dict` is the entry point."""
    if not isinstance(data, dict):
        raise InputError(f"{source}: a machine description must be a table")
    if "bodies" in data and "shafts" not in data:
        raise InputError(
            f"{source} is a lumped gear-set file (bodies, supports, meshes), not a machine description: "
            "read it with gearml.physics.gearset.load_gearset(path)"
        )
    unknown = sorted(set(data) - _TOP)
    if unknown:
        raise InputError(f"{source}: unknown key {unknown[0]!r}; allowed keys: {sorted(_TOP)}")
    for key in ("name", "input_shaft", "speed_min_rpm", "speed_max_rpm", "shafts"):
        if key not in data:
            raise InputError(f"{source}: missing key {key!r}")
    top = _Table({k: v for k, v in data.items() if not isinstance(v, dict | list)}, "top", source)
    materials = _materials(data, source)
    defaults = _single(data, "defaults", source)
    layers0 = [defaults] if defaults else []

    shafts = _entries(data, "shafts", source)
    shaft_dyn = tuple(
        ShaftDynamics(
            t.text("name"), t.flag("held"), t.number("torsional_stiffness_nm_per_rad"),
            t.number("torsional_stiffness_n_per_m"), t.number("torsional_damping_s"),
            t.number("mass_kg", 0.0), t.number("inertia_kg_m2", 0.0),
        )
        for t in shafts
    )  # fmt: skip
    gear_tables = _entries(data, "gears", source)
    mesh_tables = _entries(data, "meshes", source)
    internal_gears = set()
    meshes, mesh_dyn = [], []
    for t in mesh_tables:
        names = t.raw("gears")
        if not isinstance(names, list) or len(names) != 2 or not all(isinstance(n, str) for n in names):
            raise InputError(f"{t.where}: gears must be a list of two gear names")
        internal = t.flag("internal")
        if internal:
            internal_gears.add(names[1])  # the second gear of an internal mesh is the ring gear
        meshes.append(Mesh(t.text("name"), tuple(names), internal))
        backlash, linear = t.backlash()
        mesh_dyn.append(
            MeshDynamics(t.text("name"), t.angle("angle", 0.0), t.number("stiffness_n_per_m"),
                         t.number("damping_s"), backlash, linear, t.number("transmission_error_m"))
        )  # fmt: skip
    gears, geometry = [], []
    for t in gear_tables:
        name, teeth = t.text("name"), t.integer("teeth")
        gears.append(Gear(name, teeth, t.text("shaft")))
        geometry.append(_geometry([*layers0, t], name, teeth, name in internal_gears, materials))

    stages, stage_dyn = [], []
    for t in _entries(data, "planetary", source):
        planets = t.raw("planet_teeth")
        if not isinstance(planets, list) or len(planets) not in (1, 2):
            raise InputError(
                f"{t.where}: planet_teeth must be a list of 1 (simple) or 2 (double planet) counts"
            )
        if not all(isinstance(z, int) and not isinstance(z, bool) and z >= 1 for z in planets):
            raise InputError(f"{t.where}: planet_teeth must be integers >= 1, got {quoted(planets)}")
        teeth = [int(z) for z in planets]
        angles = t.angle("planet_angles")
        if angles is not None and not isinstance(angles, list):
            raise InputError(f"{t.where}: planet_angles_deg must be a list (one angle per planet set)")
        stage = PlanetarySet(
            t.text("name"), t.integer("sun_teeth"), t.integer("ring_teeth"), tuple(teeth),
            t.integer("n_planets"),
            t.text("carrier_shaft"), t.text("sun_shaft"), t.text("ring_shaft"), t.text("fixed"),
            None if angles is None else tuple(angles),
        )  # fmt: skip
        stages.append(stage)
        members = {"sun": stage.sun_teeth, "ring": stage.ring_teeth}
        keys = {"sun": f"{stage.name}_sun", "ring": f"{stage.name}_ring"}
        sub = ("planet",) if len(teeth) == 1 else ("planet1", "planet2")
        for key, z, gear_name in zip(sub, teeth, stage.planet_names, strict=True):
            members[key], keys[key] = z, gear_name
        for key in {"planet", "planet1", "planet2"} - set(sub):
            if key in t:
                raise InputError(
                    f"{t.where}: [{key}] does not apply to a stage with {len(teeth)} planet gear(s)"
                )
        stage_layer = _Table({k: v for k, v in t.entry.items() if k in _GEOMETRY}, "member", t.where)
        for key, z in members.items():
            layer = [*layers0, stage_layer]
            if key in t:
                layer.append(_Table(t.raw(key), "member", f"{t.where} [{key}]"))
            geometry.append(_geometry(layer, keys[key], z, key == "ring", materials))
        pins = t.raw("pin_errors_m", {})
        if not isinstance(pins, dict) or not all(
            isinstance(v, list) and len(v) == 2 and all(isinstance(x, int | float) for x in v)
            for v in pins.values()
        ):
            raise InputError(
                f"{t.where}: pin_errors_m must be a table of planet body = [radial_m, tangential_m]"
            )
        backlash, linear = t.backlash()
        stage_dyn.append(
            StageDynamics(
                stage.name, t.length("carrier_radius"), t.number("planet_bearing_stiffness_n_per_m"),
                t.number("planet_bearing_damping_s"),
                tuple((body, float(r), float(tg)) for body, (r, tg) in pins.items()),
                t.number("mesh_stiffness_n_per_m"), t.number("mesh_damping_s"), backlash, linear,
                t.text("phasing", "geometric"),
            )
        )  # fmt: skip

    tach = None
    if "tachometer" in data:
        t = _single(data, "tachometer", source)
        tach = Tachometer(t.text("shaft"), t.integer("pulses_per_rev"), t.text("channel", "tach"))
    bearings, supports = [], []
    for t in _entries(data, "bearings", source):
        diameters = {}
        for what in ("element", "pitch"):
            given = [u for u in ("m", "mm", "in") if f"{what}_diameter_{u}" in t]
            if len(given) > 1:
                raise InputError(f"{t.where}: give one {what}_diameter_(m|mm|in), not several")
            if given:
                scale = {"m": 1.0, "mm": 1e-3, "in": 25.4e-3}[given[0]]
                diameters[what] = t.number(f"{what}_diameter_{given[0]}") * scale
        fault = [k for k in ("n_elements",) if k in t] + list(diameters)
        if fault and len(fault) != 3:
            raise InputError(
                f"{t.where}: a bearing's fault geometry needs n_elements, element_diameter and "
                "pitch_diameter "
                f"together (given: {fault})"
            )
        if fault:
            bearings.append(
                Bearing(t.text("name"), t.text("shaft"), t.integer("n_elements"), diameters["element"],
                        diameters["pitch"], math.radians(t.number("contact_angle_deg", 0.0)))
            )  # fmt: skip
        supports.append(
            BearingSupport(t.text("name"), t.text("shaft"), t.number("radial_stiffness_n_per_m"),
                           t.number("damping_s"), t.text("gear"))
        )  # fmt: skip
    try:
        gearbox = Gearbox(
            top.text("name"), tuple(s.name for s in shaft_dyn), top.text("input_shaft"),
            top.number("speed_min_rpm"), top.number("speed_max_rpm"), tuple(gears), tuple(meshes),
            tuple(stages), tach, tuple(bearings), str(top.text("description", "")),
            tuple(s.name for s in shaft_dyn if s.held),
        )  # fmt: skip
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None
    sensors = tuple(_sensors(data, source))
    if tach is not None and (not tach.channel or tach.channel in {s.name for s in sensors}):
        raise InputError(
            f"{source}: [tachometer] channel {tach.channel!r} must be a name of its own (the sensors are "
            f"{[s.name for s in sensors]})"
        )
    return Machine(
        gearbox,
        tuple(geometry),
        shaft_dyn,
        tuple(supports),
        tuple(mesh_dyn),
        tuple(stage_dyn),
        sensors,
        _motor(data, source),
        _housing(data, source),
        top.text("load_shaft"),
        top.number("nominal_speed_rpm"),
        top.number("nominal_load_nm"),
        top.number("rated_torque_nm", math.inf),
        top.number("drag_torque_nm", 0.0),
        _defaults(defaults),
        _stiffness(data, source),
        _crack(data, source),
        _assumptions(data, source),
        source,
    )


def _defaults(t: _Table | None) -> MeshDefaults:
    if t is None:
        return MeshDefaults()
    backlash, linear = t.backlash()
    return MeshDefaults(
        t.number("mesh_damping_s", 0.0),
        None if linear else (math.inf if backlash is None else backlash),
        t.number("transmission_error_m", 0.0),
        t.number("bearing_damping_s", 0.0),
    )


def _sensors(data, source) -> list[SensorSpec]:
    out = []
    for t in _entries(data, "sensors", source):
        position = None
        for key, scale in (("position_m", 1.0), ("position_mm", 1e-3)):
            if key in t:
                v = t.raw(key)
                if not isinstance(v, list) or len(v) != 2 or not all(isinstance(x, int | float) for x in v):
                    raise InputError(f"{t.where}: {key} must be [x, y]")
                position = (float(v[0]) * scale, float(v[1]) * scale)
        kind = t.text("kind", "accelerometer")
        out.append(SensorSpec(t.text("name"), t.text("body"), kind, t.angle("direction"), position))
    names = [s.name for s in out]
    if len(set(names)) != len(names):
        raise InputError(f"{source}: sensor names must be unique, got {names}")
    return out


def _motor(data, source):
    t = _single(data, "motor", source)
    return None if t is None else MotorSpec(t.number("stiffness_nm_per_rad"), t.number("damping_ratio", 0.0))


def _housing(data, source):
    t = _single(data, "housing", source)
    if t is None:
        return None
    return HousingSpec(
        t.number("mass_kg"), t.number("inertia_kg_m2"), t.number("mount_stiffness_n_per_m"),
        t.number("mount_torsional_stiffness_nm_per_rad"), t.number("mount_damping_s", 0.0),
    )  # fmt: skip


def _stiffness(data, source):
    t = _single(data, "stiffness", source)
    if t is None:
        return StiffnessSettings()
    return StiffnessSettings(
        t.flag("improved", True), t.flag("fillet_foundation", False), t.number("shear_factor", 1.2),
        t.integer("points_per_cycle", 8, 200),
    )  # fmt: skip


def _crack(data, source):
    t = _single(data, "damage", source)
    if t is None:
        return CrackModel()
    from gearml.physics.stiffness import SECTION_RULES

    rule = t.text("crack_section_rule", "liang")
    if rule not in SECTION_RULES:
        raise InputError(f"{t.where}: crack_section_rule must be one of {SECTION_RULES}, got {rule!r}")
    return CrackModel(t.angle("crack_angle", math.radians(45.0)), rule)


def _assumptions(data, source) -> tuple[tuple[str, str], ...]:
    a = data.get("assumptions", {})
    if not isinstance(a, dict) or not all(isinstance(v, str) for v in a.values()):
        raise InputError(f'{source}: [assumptions] must be a table of name = "note"')
    return tuple((str(k), v) for k, v in a.items())
