"""The shipped machines: the paper's two-stage set and Lin & Parker's (1999) single-stage example, each
built from its machine file in ``experiments/machines/``.

``lin_parker_1999(n_planets)``: Table 1 of Lin, J., Parker, R. G. (1999) "Analytical
characterization of the unique properties of planetary gear free vibration", J. Vib. Acoust. 121,
316-321 (``lin_parker_1999.toml``; values in ``../shared/reference/physics.md`` section 4).

``paper_gearset(crack_level, **overrides)``: the paper's set (``paper.toml``, docs/physics.md section
3) with a crack on sun 2. ``overrides``: any name of :data:`PAPER_OVERRIDES` (geometry, masses,
supports, damping, backlash, pin errors, crack model), written into the file's values before the
model is built.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

from gearml.errors import CrackTooDeepError, InputError
from gearml.physics.damage import Damage, check_damage
from gearml.physics.gearset import GearSet
from gearml.physics.machine import Machine, machine_from_dict

MACHINES_DIR = Path(__file__).resolve().parents[2] / "experiments" / "machines"
"""The shipped machine files (``paper.toml``, ``lin_parker_1999.toml``, ``phm09_spur.toml``)."""
PAPER_SUN2 = "stage2_sun"
"""The paper's cracked gear, sun 2."""


def machine_file(name: str) -> Path:
    """Path of a shipped machine file (``InputError`` if the checkout lacks it)."""
    path = MACHINES_DIR / f"{name}.toml"
    if not path.is_file():
        raise InputError(
            f"machine file {path} is missing (gearml runs from its checkout: experiments/machines/)"
        )
    return path


def _data(name: str) -> dict:
    from gearml.configfile import read_file

    key = (name, machine_file(name).stat().st_mtime_ns)
    if key not in _RAW:
        _RAW[key] = read_file(machine_file(name))
    return copy.deepcopy(_RAW[key])


_RAW: dict = {}
_MACHINES: dict = {}


def _stage(data, name):
    return next(p for p in data["planetary"] if p["name"] == name)


def _set_suffixed(table: dict, base: str, key: str, value) -> None:
    """Set ``key`` and drop the other unit spellings of ``base`` (``_deg`` vs ``_rad``, ``_m`` vs ``_mm``)."""
    for suffix in ("_m", "_mm", "_deg", "_rad"):
        table.pop(base + suffix, None)
    table[key] = value


def _backlash(value):
    return "linear" if value is None else ("inf" if value == math.inf else value)


def _material(data, material) -> None:
    data.setdefault("materials", {})["override"] = {
        "youngs_modulus_pa": material.youngs_modulus_pa, "poisson_ratio": material.poisson_ratio,
        "density_kg_per_m3": material.density_kg_per_m3,
    }  # fmt: skip
    data["defaults"]["material"] = "override"


def _density(data, value) -> None:
    name = data["defaults"].get("material", "steel")
    entry = data.setdefault("materials", {}).setdefault(name, {})
    entry["density_kg_per_m3"] = value


def _pins(data, value) -> None:
    for stage in data["planetary"]:
        stage["pin_errors_m"] = {}
    for body, radial, tangential in value:
        stage = next((p for p in data["planetary"] if body.startswith(p["name"] + "_")), None)
        if stage is None:
            raise InputError(f"planet_pin_errors_m names unknown planet {body!r} (e.g. stage1_planet_1)")
        stage["pin_errors_m"][body] = [float(radial), float(tangential)]


def _stiffness_options(data, options) -> None:
    data["stiffness"].update(improved=options.improved, fillet_foundation=options.include_foundation,
                             shear_factor=options.shear_factor)  # fmt: skip
    if options.bore_radius_m is not None:
        data["defaults"]["bore_radius_m"] = options.bore_radius_m


def _carrier_radius(data, radius) -> None:
    carrier = next(s for s in data["shafts"] if s["name"] == "carrier")
    carrier["inertia_kg_m2"] = 0.5 * carrier["mass_kg"] * radius**2


def _shaft(name, key):
    return lambda data, v: next(s for s in data["shafts"] if s["name"] == name).__setitem__(key, v)


def _stages(key, *names):
    return lambda data, v: [_stage(data, n).__setitem__(key, v) for n in names]


def _planet_teeth(stage, index):
    return lambda data, v: _stage(data, stage)["planet_teeth"].__setitem__(index, v)


def _member(stage, member, key):
    return lambda data, v: _stage(data, stage).setdefault(member, {}).__setitem__(key, v)


def _at(*path):
    def apply(data, v):
        table = data
        for p in path[:-1]:
            table = table.setdefault(p, {})
        table[path[-1]] = v

    return apply


PAPER_OVERRIDES = {
    "speed_rpm": (_at("nominal_speed_rpm"), "drive (sun-1) speed the geometry's kinematics refer to, rpm"),
    "sun1_teeth": (_stages("sun_teeth", "stage1"), "stage-1 sun teeth"),
    "planet1_teeth": (_planet_teeth("stage1", 0), "stage-1 planet teeth"),
    "ring1_teeth": (_stages("ring_teeth", "stage1"), "stage-1 ring teeth"),
    "n_planets_stage1": (_stages("n_planets", "stage1"), "stage-1 planets"),
    "sun2_teeth": (_stages("sun_teeth", "stage2"), "stage-2 sun teeth"),
    "planet2_sun_side_teeth": (_planet_teeth("stage2", 0), "stage-2 planet meshing the sun"),
    "planet2_ring_side_teeth": (_planet_teeth("stage2", 1), "stage-2 planet meshing the ring"),
    "ring2_teeth": (_stages("ring_teeth", "stage2"), "stage-2 ring teeth"),
    "n_planets_stage2": (_stages("n_planets", "stage2"), "stage-2 planet sets"),
    "module_stage1_m": (_stages("module_m", "stage1"), "stage-1 module (m)"),
    "module_stage2_m": (_stages("module_m", "stage2"), "stage-2 module (m)"),
    "face_width_m": (
        lambda d, v: _set_suffixed(d["defaults"], "face_width", "face_width_m", v),
        "every gear's face width (m)",
    ),
    "pressure_angle_rad": (
        lambda d, v: _set_suffixed(d["defaults"], "pressure_angle", "pressure_angle_rad", v),
        "pressure angle (rad)",
    ),
    "addendum_coef": (_at("defaults", "addendum_coef"), "addendum (modules)"),
    "dedendum_coef": (_at("defaults", "dedendum_coef"), "dedendum (modules)"),
    "material": (_material, "gear material (a geometry.Material)"),
    "total_crack_length_m": (
        _member("stage2", "sun", "full_crack_length_m"),
        "sun-2 crack length at level 1 (m)",
    ),
    "crack_angle_rad": (
        lambda d, v: _set_suffixed(d["damage"], "crack_angle", "crack_angle_rad", v),
        "crack angle (rad)",
    ),
    "crack_section_rule": (_at("damage", "crack_section_rule"), "crack section rule (stiffness.ToothCrack)"),
    "stiffness_options": (_stiffness_options, "potential-energy switches (a stiffness.StiffnessOptions)"),
    "density_kg_per_m3": (_density, "gear material density (kg/m³)"),
    "ring_rim_thickness_m": (
        lambda d, v: [_member(s, "ring", "rim_thickness_m")(d, v) for s in ("stage1", "stage2")],
        "ring rims outside the pitch circles (m)",
    ),
    "carrier_mass_kg": (_shaft("carrier", "mass_kg"), "carrier mass (kg)"),
    "carrier_outer_radius_m": (_carrier_radius, "carrier plate radius (m): inertia m R²/2"),
    "bearing_stiffness_n_per_m": (
        lambda d, v: [b.__setitem__("radial_stiffness_n_per_m", v) for b in d["bearings"]],
        "radial bearings of the suns, ring and carrier (N/m)",
    ),
    "planet_bearing_stiffness_n_per_m": (
        _stages("planet_bearing_stiffness_n_per_m", "stage1", "stage2"),
        "N/m",
    ),
    "ring_torsional_stiffness_n_per_m": (
        _shaft("ring", "torsional_stiffness_n_per_m"),
        "ring to housing (N/m, u units)",
    ),
    "input_shaft_torsional_stiffness_nm_per_rad": (
        _at("motor", "stiffness_nm_per_rad"),
        "motor coupling (N·m/rad)",
    ),
    "input_shaft_damping_ratio": (_at("motor", "damping_ratio"), "damping ratio of the drive-line mode"),
    "mesh_damping_s": (_at("defaults", "mesh_damping_s"), "mesh damping c = μ·k(t), μ (s)"),
    "bearing_damping_s": (_at("defaults", "bearing_damping_s"), "bearing damping c = μ_b·k, μ_b (s)"),
    "backlash_m": (lambda d, v: _at("defaults", "backlash_m")(d, _backlash(v)), "backlash (m; None: linear)"),
    "transmission_error_m": (_at("defaults", "transmission_error_m"), "transmission error amplitude (m)"),
    "drag_torque_nm": (_at("drag_torque_nm"), "drag torque on sun 2 (N·m)"),
    "rated_torque_nm": (_at("rated_torque_nm"), "largest load before a warning (N·m)"),
    "planet_pin_errors_m": (_pins, "((planet body, radial m, tangential m), ...) pin errors"),
    "points_per_cycle": (_at("stiffness", "points_per_cycle"), "stiffness table resolution"),
}
"""``paper_gearset``/``paper_design`` keyword overrides: name -> (what it sets in ``paper.toml``, doc)."""


def paper_machine(**overrides) -> Machine:
    """The paper's :class:`Machine` (``experiments/machines/paper.toml``) with :data:`PAPER_OVERRIDES`."""
    unknown = set(overrides) - set(PAPER_OVERRIDES)
    if unknown:
        raise TypeError(
            f"paper preset: unknown parameters {sorted(unknown)}; see gearml.physics.presets.PAPER_OVERRIDES"
        )
    try:
        key = tuple(sorted(overrides.items()))
        hash(key)
    except TypeError:
        key = None
    file_key = (key, machine_file("paper").stat().st_mtime_ns)
    if key is not None and file_key in _MACHINES:
        return _MACHINES[file_key]
    data = _data("paper")
    for name, value in overrides.items():
        PAPER_OVERRIDES[name][0](data, value)
    machine = machine_from_dict(data, str(machine_file("paper")))
    if key is not None:
        if len(_MACHINES) > 64:
            _MACHINES.clear()
        _MACHINES[file_key] = machine
    return machine


def _paper_gear(cracked_body: str, machine: Machine) -> str:
    bodies = {"sun1": "stage1_sun", "sun2": "stage2_sun"}
    if cracked_body == "carrier":
        raise ValueError("cracked_body='carrier': the carrier has no teeth and cannot carry a tooth crack")
    if cracked_body in bodies:
        return bodies[cracked_body]
    if cracked_body in {g.name for g in machine.gears}:
        return cracked_body
    raise ValueError(
        "cracked_body must be sun1, sun2 or a gear of the paper's set "
        f"{sorted(g.name for g in machine.gears)}, "
        f"got {cracked_body!r}"
    )


def paper_gearset(crack_level: float = 0.0, cracked_body: str = "sun2", **overrides) -> GearSet:
    """The paper's two-stage planetary set (Eqs. 1-6) with a crack of ``crack_level`` (fraction of the
    9.42 mm full crack length) on ``cracked_body`` (sun 2, or any gear of the file, e.g. ``stage1_ring``).

    Stage 1: sun 1 - 3 planets - ring; stage 2: sun 2 - 3 sun-side planets - ring-side planets - ring;
    one carrier and one ring body (two toothed sections). Sun 1 is driven by the motor through a
    torsional support (shaft/coupling), the ring is held by a torsional support, the load torque acts
    on sun 2 against its rotation. ``overrides``: names of :data:`PAPER_OVERRIDES`.
    """
    from gearml.physics.build import build_gearset

    if isinstance(crack_level, bool) or not isinstance(crack_level, int | float):
        raise TypeError(f"crack_level must be a number (fraction in [0, 1]), got {crack_level!r}")
    if not 0.0 <= crack_level <= 1.0:
        raise ValueError(f"crack_level must be a fraction in [0, 1], got {crack_level}")
    machine = paper_machine(**overrides)
    gear = _paper_gear(cracked_body, machine)
    damage = (Damage(gear, "crack", float(crack_level)),) if crack_level > 0 else ()
    gs = build_gearset(machine, damage, name=f"paper-two-stage-crack{crack_level:.2f}")
    return with_paper_markers(gs, machine)


def with_paper_markers(gs: GearSet, machine: Machine) -> GearSet:
    """The paper's names for its lines: f1, f2 (stage meshes), fs2 (sun-2 fault), fc (carrier)."""
    lines = machine.gear_lines
    markers = {
        "f1": machine.gearbox.mesh_orders["stage1"],
        "f2": machine.gearbox.mesh_orders["stage2"],
        "fs2": lines[PAPER_SUN2].fault_order,
        "fc": abs(machine.gearbox.shaft_orders["carrier"]),
    }
    return gs.replace(frequency_markers=markers, mesh_markers=("f1", "f2"), sideband_markers={"fs2": "f2"})


def check_crack_level(crack_level: float, **overrides) -> None:
    """Raise the physics' own ``ValueError`` when ``paper_gearset(crack_level, **overrides)`` cannot be
    built because of the crack (outside [0, 1], or so deep it leaves no material in a tooth section:
    above about 0.8 for the paper design). Cheap (one stiffness evaluation of the cracked tooth), so
    configs can check every level before any simulation starts."""
    if isinstance(crack_level, bool) or not isinstance(crack_level, int | float):
        raise TypeError(f"crack_level must be a number (fraction in [0, 1]), got {crack_level!r}")
    if not 0.0 <= crack_level <= 1.0:
        raise ValueError(f"crack_level must be a fraction in [0, 1], got {crack_level}")
    machine = paper_machine(**{k: v for k, v in overrides.items() if k in PAPER_OVERRIDES})
    try:
        check_damage(machine, Damage(PAPER_SUN2, "crack", float(crack_level)))
    except CrackTooDeepError as exc:
        raise CrackTooDeepError(str(exc).replace(f"damage {PAPER_SUN2}:crack=", "crack_level ")) from None


def lin_parker_machine(n_planets: int = 3) -> Machine:
    """Lin & Parker's (1999) set (``experiments/machines/lin_parker_1999.toml``) with ``n_planets``."""
    if isinstance(n_planets, bool) or int(n_planets) != n_planets or n_planets < 1:
        raise ValueError(f"n_planets must be a positive integer, got {n_planets!r}")
    key = ("lin_parker", int(n_planets), machine_file("lin_parker_1999").stat().st_mtime_ns)
    if key not in _MACHINES:
        data = _data("lin_parker_1999")
        data["planetary"][0]["n_planets"] = int(n_planets)
        _MACHINES[key] = machine_from_dict(data, str(machine_file("lin_parker_1999")))
    return _MACHINES[key]


def lin_parker_1999(n_planets: int = 3) -> GearSet:
    """Lin & Parker's (1999) benchmark planetary set with ``n_planets`` equally spaced planets."""
    from gearml.physics.build import build_gearset

    gs = build_gearset(lin_parker_machine(n_planets), name=f"lin-parker-1999-{int(n_planets)}p")
    return gs.replace(assumptions=dict(LIN_PARKER_ASSUMPTIONS))


LIN_PARKER_ASSUMPTIONS = {
    "source": "Lin & Parker (1999), Table 1; planets equally spaced; carrier speed 0",
    "mesh": "k_sp = k_rp = 5e8 N/m, pressure angle 24.6 deg, no damping, linear (no backlash)",
}
