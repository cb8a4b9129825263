"""The lumped-parameter gear-set TOML format (docs/physics.md section 7): bodies, supports and meshes
given directly, in SI units; :func:`load_gearset`, :func:`gearset_from_dict`. A machine description
(:mod:`gearml.physics.machine`) derives the same model from gear geometry instead."""

from __future__ import annotations

import math

from gearml.physics.gearset import Body, GearSet, Mesh, Support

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
    if "bodies" not in data and any(k in data for k in ("shafts", "planetary", "gears")):
        raise ValueError(
            f"{source} is a machine description (shafts, gears, stages), not a lumped gear set: read it with "
            "gearml.physics.machine.load_machine(path) and build the model with machine.gearset()"
        )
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
