"""Gear-set presets: Lin & Parker's (1999) single-stage example and the paper's two-stage set.

``lin_parker_1999(n_planets)``: Table 1 of Lin, J., Parker, R. G. (1999) "Analytical
characterization of the unique properties of planetary gear free vibration", J. Vib. Acoust. 121,
316-321 (values in ``../shared/reference/physics.md`` section 4).

``paper_gearset(crack_level, **overrides)``: the paper's set (docs/physics.md section 3); every
assumed value is a named field of :class:`PaperDynamics` (dynamics) or ``PaperDesign`` (geometry).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from gearml.errors import CrackTooDeepError
from gearml.physics.gearset import Body, GearSet, Mesh, Support

LIN_PARKER_ASSUMPTIONS = {
    "source": "Lin & Parker (1999), Table 1; planets equally spaced; carrier speed 0",
    "mesh": "k_sp = k_rp = 5e8 N/m, pressure angle 24.6 deg, no damping, linear (no backlash)",
}


def lin_parker_1999(n_planets: int = 3) -> GearSet:
    """Lin & Parker's (1999) benchmark planetary set with ``n_planets`` equally spaced planets."""
    if int(n_planets) != n_planets or n_planets < 1:
        raise ValueError(f"n_planets must be a positive integer, got {n_planets!r}")
    n_planets = int(n_planets)
    alpha = math.radians(24.6)
    r_carrier = 0.1768 / 2
    bodies = [
        Body("sun", "sun", 0.4, 0.39, 0.0774 / 2),
        Body("ring", "ring", 2.35, 3.00, 0.2750 / 2),
        Body("carrier", "carrier", 5.43, 6.29, r_carrier),
    ]
    meshes, supports = (
        [],
        [
            Support("sun", "radial", 1e8),
            Support("ring", "radial", 1e8),
            Support("carrier", "radial", 1e8),
            Support("ring", "torsional", 1e9),
        ],
    )
    for i in range(n_planets):
        name = f"planet{i + 1}"
        bodies.append(
            Body(
                name,
                "planet",
                0.66,
                0.61,
                0.1003 / 2,
                orbit_radius_m=r_carrier,
                angle_rad=2 * math.pi * i / n_planets,
            )
        )
        supports.append(Support(name, "radial", 1e8))
        meshes.append(Mesh(f"sun-{name}", "sun", name, "external", alpha, 5e8, flank=1, backlash_m=None))
        meshes.append(Mesh(f"ring-{name}", "ring", name, "internal", alpha, 5e8, flank=-1, backlash_m=None))
    return GearSet(
        f"lin-parker-1999-{n_planets}p",
        tuple(bodies),
        tuple(meshes),
        tuple(supports),
        assumptions=dict(LIN_PARKER_ASSUMPTIONS),
    )


# ------------------------------------------------------------------------------------------ paper
@dataclass(frozen=True)
class PaperDynamics:
    """Dynamic parameters of the paper's two-stage set the paper does not give (SI); each is an
    assumption, named here with its source. Geometry, tooth counts and stiffness come from
    :class:`gearml.physics.paper_design.PaperDesign`.
    """

    density_kg_per_m3: float = 7850.0
    """Steel density; gear masses and inertias are solid discs of the pitch diameter times the face
    width (bores neglected), the ring two rims of ``ring_rim_thickness_m`` outside the pitch circle."""
    ring_rim_thickness_m: float = 0.0175
    """Ring rim thickness outside the pitch circle (m), 5 modules (assumed)."""
    carrier_mass_kg: float = 8.0
    """Common carrier (two plates and pins) (kg), assumed for the 0.26 m carrier diameter."""
    carrier_outer_radius_m: float = 0.13
    """Carrier plate radius (m); inertia of a uniform disc m R²/2 (assumed)."""
    bearing_stiffness_n_per_m: float = 1e8
    """Radial bearing stiffness of suns, carrier and ring (N/m): Lin & Parker (1999) Table 1."""
    planet_bearing_stiffness_n_per_m: float = 1e8
    """Planet bearing stiffness (N/m): Lin & Parker (1999) Table 1."""
    ring_torsional_stiffness_n_per_m: float = 1e9
    """Ring-to-housing torsional stiffness in u = r·θ units (N/m): Lin & Parker (1999)."""
    input_shaft_torsional_stiffness_nm_per_rad: float = 5e3
    """Motor shaft and flexible coupling to sun 1 (N·m/rad): the paper's F_us1 support. Assumed soft
    (flexible coupling, ~1e4-1e5 N·m/rad) so the drive-line mode stays far below f1 = 168 Hz."""
    input_shaft_damping_ratio: float = 0.1
    """Modal damping ratio of the drive-line (coupling) mode (assumed)."""
    mesh_damping_s: float = 3e-6
    """Mesh damping c = μ·k (the paper's form), μ in s (assumed). It gives the 15 mesh-dominated modes
    (6.1-17.4 kHz) damping ratios of 5.5-16.4 %, within the 0.03-0.17 of Kahraman & Singh 1991; the
    0.5-3 kHz modes hold under 1.5 % of their strain energy in the meshes (bearing modes), so their
    1.8-6.8 % come from the bearings (over 80 % of it; the 782 Hz mode about half from the motor shaft;
    ``tests/test_damping.py``)."""
    bearing_damping_s: float = 1e-5
    """Bearing damping c_b = μ_b·k_b, μ_b in s (assumed): ζ_b = μ_b ω e_b / 2 for a mode with the share e_b
    of its strain energy in the bearings."""
    backlash_m: float | None = 1e-4
    """Backlash (m) of the dead zone (about 0.03 module); ``None`` = linear meshes."""
    transmission_error_m: float = 0.0
    """Amplitude of a sinusoidal transmission error at the mesh frequency (m); 0 = none."""
    drag_torque_nm: float = 10.0
    """Load-independent drag torque on sun 2 (N·m): churning, seals, bearings (assumed 1 % of the
    1000 N·m maximum load) so that a 0 N·m condition still loads the teeth."""
    rated_torque_nm: float = 1000.0
    """Largest load of the paper's experiment (N·m); higher loads warn."""
    planet_pin_errors_m: tuple[tuple[str, float, float], ...] = (("p1_1", 0.0, 5e-6), ("p2s_1", 0.0, 5e-6))
    """(planet, radial, tangential) pin-position errors (m): 5 µm tangential on the first planet of each
    stage (assumed, within ISO pin-hole tolerances). Without any error the equally spaced, in-phase
    planets cancel every translational excitation of the suns and the healthy sun-2 response along
    y would be zero; real sets share load unequally (Bodas & Kahraman 2004)."""
    points_per_cycle: int = 200
    """Resolution of the stiffness tables (points per mesh cycle)."""


def _disc(density: float, radius: float, width: float) -> tuple[float, float]:
    m = density * math.pi * radius**2 * width
    return m, 0.5 * m * radius**2


CRACKABLE_BODIES = ("sun2",)


def paper_gearset(crack_level: float = 0.0, cracked_body: str = "sun2", **overrides) -> GearSet:
    """The paper's two-stage planetary set (Eqs. 1-6) with a crack on sun 2.

    Stage 1: sun1 - 3 planets ``p1_i`` - ring; stage 2: sun2 - 3 sun-side planets ``p2s_i`` -
    ring-side planets ``p2r_i`` - ring; one carrier and one ring body (two toothed sections).
    Sun 1 is driven by the motor through a torsional support (shaft/coupling), the ring is held by
    a torsional support, the load torque acts on sun 2 against its rotation.

    ``cracked_body``: the gear carrying the crack (the stiffness model covers sun 2 only; the carrier
    has no teeth). ``overrides``: any field of :class:`PaperDynamics` (masses, supports, damping,
    backlash, transmission error, pin errors, drag) or of
    :class:`gearml.physics.paper_design.PaperDesign` (geometry, material, crack model).
    """
    from gearml.physics.paper_design import paper_design, paper_mesh_tables

    if cracked_body == "carrier":
        raise ValueError("cracked_body='carrier': the carrier has no teeth and cannot carry a tooth crack")
    if cracked_body not in CRACKABLE_BODIES:
        raise ValueError(
            f"cracked_body must be one of {CRACKABLE_BODIES} (tooth-crack stiffness is modelled for "
            f"the sun-2 mesh only), got {cracked_body!r}"
        )
    unknown = set(overrides) - set(PaperDynamics.__dataclass_fields__) - set(_design_fields())
    if unknown:
        raise TypeError(
            f"paper_gearset: unknown parameters {sorted(unknown)}; see PaperDynamics and PaperDesign"
        )

    dyn_fields = set(PaperDynamics.__dataclass_fields__)
    dyn = PaperDynamics(**{k: v for k, v in overrides.items() if k in dyn_fields})
    design_overrides = {k: v for k, v in overrides.items() if k not in dyn_fields}
    design = paper_design(**design_overrides)
    tables = paper_mesh_tables(crack_level, dyn.points_per_cycle, design if design_overrides else None)
    return _paper_gearset(design, tables, dyn, crack_level)


def check_crack_level(crack_level: float, **overrides) -> None:
    """Raise the physics' own ``ValueError`` when ``paper_gearset(crack_level, **overrides)`` cannot be
    built because of the crack (outside [0, 1], or so deep it leaves no material in a tooth section:
    above about 0.8 for the paper design). Cheap (one stiffness evaluation of the cracked tooth), so
    configs can check every level before any simulation starts."""
    from gearml.physics.paper_design import paper_design
    from gearml.physics.stiffness import cracked_tooth_mean_stiffness

    design_fields = set(_design_fields())
    design = paper_design(**{k: v for k, v in overrides.items() if k in design_fields})

    def builds(level: float) -> bool:
        crack = design.crack(level)
        if crack is not None:
            try:
                cracked_tooth_mean_stiffness(
                    design.pairs["sun2_planet"], crack, 1, design.stiffness_options, n=4
                )
            except CrackTooDeepError:
                return False
        return True

    if builds(crack_level):
        return
    low, high = 0.0, 1.0  # the largest level that builds (the same answer whatever level was asked)
    while high - low > 1e-4:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if builds(mid) else (low, mid)
    low = math.floor(low * 1000.0) / 1000.0  # printed to 0.001, never above the limit
    depth_mm = 1e3 * design.crack(crack_level).depth_m
    raise CrackTooDeepError(
        f"crack_level {crack_level:g} is a crack {depth_mm:.2f} mm deep, which leaves no material in a "
        f"tooth section of sun 2 (the crack reaches the opposite flank); this design takes crack levels "
        f"up to {low:.3f}"
    )


def _design_fields() -> tuple[str, ...]:
    from gearml.physics.paper_design import PaperDesign

    return tuple(PaperDesign.__dataclass_fields__)


def _paper_gearset(design, tables, dyn: PaperDynamics, crack_level: float) -> GearSet:
    g = design.gears
    width = design.face_width_m
    rho = dyn.density_kg_per_m3
    kin = design.kinematics
    f_in = design.speed_rpm / 60.0
    mesh_f = design.mesh_frequencies_hz
    offsets = design.planet_phase_offsets_cycles

    def gear_body(name: str, gear, **kw) -> Body:
        m, inertia = _disc(rho, gear.pitch_radius_m, width)
        return Body(
            name,
            kw.pop("kind"),
            m,
            inertia / gear.base_radius_m**2,
            gear.base_radius_m,
            teeth=gear.teeth,
            **kw,
        )

    bodies = [gear_body("sun1", g["sun1"], kind="sun"), gear_body("sun2", g["sun2"], kind="sun")]
    # ring: two rims, reference radius = stage-1 base radius
    ring_mass, ring_inertia = 0.0, 0.0
    for section in ("ring1", "ring2"):
        r_in = g[section].pitch_radius_m
        r_out = r_in + dyn.ring_rim_thickness_m
        m = rho * math.pi * (r_out**2 - r_in**2) * width
        ring_mass += m
        ring_inertia += 0.5 * m * (r_in**2 + r_out**2)
    r_ring = g["ring1"].base_radius_m
    bodies.append(Body("ring", "ring", ring_mass, ring_inertia / r_ring**2, r_ring, teeth=g["ring1"].teeth))
    r_c = design.carrier_radius_stage1_m
    carrier_inertia = 0.5 * dyn.carrier_mass_kg * dyn.carrier_outer_radius_m**2
    bodies.append(Body("carrier", "carrier", dyn.carrier_mass_kg, carrier_inertia / r_c**2, r_c))

    supports = [
        Support(
            n, "radial", dyn.bearing_stiffness_n_per_m, dyn.bearing_damping_s * dyn.bearing_stiffness_n_per_m
        )
        for n in ("sun1", "sun2", "ring", "carrier")
    ]
    supports.append(
        Support(
            "ring",
            "torsional",
            dyn.ring_torsional_stiffness_n_per_m,
            dyn.bearing_damping_s * dyn.ring_torsional_stiffness_n_per_m,
        )
    )
    k_pb = dyn.planet_bearing_stiffness_n_per_m
    c_pb = dyn.bearing_damping_s * k_pb

    meshes = []
    per_rev = {name: f / f_in for name, f in mesh_f.items()}

    def mesh(name, a, b, kind, pair_name, i):
        meshes.append(
            Mesh(
                f"{pair_name}_{i + 1}",
                a,
                b,
                kind,
                design.pressure_angle_rad,
                tables[pair_name],
                cycles_per_input_rev=per_rev[pair_name],
                phase_offset_cycles=float(offsets[pair_name][i]),
                damping_coefficient_s=dyn.mesh_damping_s,
                backlash_m=dyn.backlash_m,
                transmission_error_m=dyn.transmission_error_m,
                radius_a_m=g["ring2"].base_radius_m if (kind == "internal" and "2" in pair_name) else None,
                stage="stage1" if pair_name in ("sun1_planet", "planet_ring1") else "stage2",
            )
        )

    angles1 = design.planet_angles_stage1_rad
    angles2 = design.planet_angles_stage2_rad
    for i, psi in enumerate(angles1):
        name = f"p1_{i + 1}"
        bodies.append(gear_body(name, g["planet1"], kind="planet", orbit_radius_m=r_c, angle_rad=float(psi)))
        supports.append(Support(name, "radial", k_pb, c_pb))
        mesh(name, "sun1", name, "external", "sun1_planet", i)
        mesh(name, "ring", name, "internal", "planet_ring1", i)
    for i in range(design.n_planets_stage2):
        ns, nr = f"p2s_{i + 1}", f"p2r_{i + 1}"
        bodies.append(
            gear_body(
                ns,
                g["planet2_sun_side"],
                kind="planet",
                orbit_radius_m=design.carrier_radius_stage2_sun_side_m,
                angle_rad=float(angles2["sun_side"][i]),
            )
        )
        bodies.append(
            gear_body(
                nr,
                g["planet2_ring_side"],
                kind="planet",
                orbit_radius_m=design.carrier_radius_stage2_ring_side_m,
                angle_rad=float(angles2["ring_side"][i]),
            )
        )
        supports += [Support(ns, "radial", k_pb, c_pb), Support(nr, "radial", k_pb, c_pb)]
        mesh(ns, "sun2", ns, "external", "sun2_planet", i)
        mesh(ns, ns, nr, "external", "planet_planet", i)
        mesh(nr, "ring", nr, "internal", "planet_ring2", i)

    # drive line: motor shaft on sun 1, damping from the drive-line mode's damping ratio
    r_s1 = g["sun1"].base_radius_m
    k_shaft = dyn.input_shaft_torsional_stiffness_nm_per_rad / r_s1**2
    supports.append(Support("sun1", "torsional", k_shaft, 0.0))
    speeds = kin.member_speeds_hz
    markers = {
        "f1": mesh_f["sun1_planet"] / f_in,
        "f2": mesh_f["sun2_planet"] / f_in,
        "fs2": kin.stages["stage2"].sun_fault_frequency_hz / f_in,
        "fc": speeds["carrier"] / f_in,
    }
    errors = {name: (float(r), float(t)) for name, r, t in dyn.planet_pin_errors_m}
    unknown = set(errors) - {b.name for b in bodies if b.kind == "planet"}
    if unknown:
        raise ValueError(f"planet_pin_errors_m names unknown planets {sorted(unknown)}")
    bodies = [dataclasses.replace(b, pin_error_m=errors[b.name]) if b.name in errors else b for b in bodies]
    gs = GearSet(
        name=f"paper-two-stage-crack{crack_level:.2f}",
        bodies=tuple(bodies),
        meshes=tuple(meshes),
        supports=tuple(supports),
        input_body="sun1",
        load_body="sun2",
        load_direction=-int(math.copysign(1, speeds["sun2"])),
        carrier_rev_per_input_rev=speeds["carrier"] / f_in,
        drag_torque_nm=dyn.drag_torque_nm,
        rated_torque_nm=dyn.rated_torque_nm,
        sensor_bodies={"sun2_accel": "sun2", "housing_accel": "ring", "sun2_torsional_accel": "sun2"},
        frequency_markers=markers,
        assumptions=PAPER_ASSUMPTIONS,
    )
    gs = gs.with_loaded_flanks()
    return _with_drive_line_damping(gs, dyn.input_shaft_damping_ratio)


def _with_drive_line_damping(gs: GearSet, zeta: float) -> GearSet:
    """Set the motor-shaft damping so the lowest mode (the drive-line mode) has damping ratio zeta."""
    from gearml.physics.modal import modal_analysis

    modal = modal_analysis(gs)
    i = int(np.argmax(modal.frequencies_hz > 0))
    omega = 2 * math.pi * modal.frequencies_hz[i]
    shape = modal.shapes[:, i]  # mass-normalised
    u = gs.dof(gs.input_body, "u")
    # modal damping of a dashpot c on DOF u: c φ_u² = 2 ζ ω
    c = 2 * zeta * omega / max(shape[u] ** 2, 1e-30)
    supports = tuple(
        Support(s.body, s.kind, s.stiffness_n_per_m, c)
        if (s.body == gs.input_body and s.kind == "torsional")
        else s
        for s in gs.supports
    )
    return gs.replace(supports=supports)


PAPER_ASSUMPTIONS = {
    "geometry": "gearml.physics.paper_design.PaperDesign (tooth counts, module, face width, crack model)",
    "masses": "solid steel discs (pitch diameter x face width); ring = two rims; carrier 8 kg",
    "supports": "bearings 1e8 N/m, ring torsional 1e9 N/m (Lin & Parker 1999); motor shaft 5e3 N.m/rad",
    "damping": "mesh c = 3e-6 s * k(t); bearings c = 1e-5 s * k; drive-line mode 10 %",
    "pin errors": "5 um tangential pin error on p1_1 and p2s_1 (unequal load sharing)",
    "nonlinearity": "dead zone with 0.1 mm backlash; no transmission error",
    "frame": "carrier frame at nominal speed, gyroscopic terms neglected; vibratory coordinates",
    "load": "motor drives sun 1 through the shaft support; load + 10 N.m drag on sun 2 against its rotation",
}
