"""Time response of a gear set: ``simulate(gearset, condition, options) -> SimulationResult``, and
``simulate_batch`` for several recordings in one compiled loop.

The run starts from the static equilibrium under the load (stiffness frozen at t = 0), integrates
``transient_s + duration_s`` with the compiled fixed-step multistep kernel (:mod:`gearml.physics.kernels`)
and discards the start-up transient. DOF displacements, velocities and accelerations are sampled at
the output rate; sensor signals (fixed-frame accelerations, m/s²) are computed at every internal
step and decimated to the output rate with an anti-alias FIR filter (scipy ``resample_poly``'s:
:func:`decimate`), as a data-acquisition system would.

Example::

    from gearml.physics.presets import paper_gearset
    from gearml.physics.simulate import OperatingCondition, SimulationOptions, simulate
    result = simulate(paper_gearset(crack_level=0.5), OperatingCondition(speed_rpm=700.0, load_nm=500.0))
    result.sensors["sun2_accel"]          # (10240,) m/s²
    result.plot()

Above 600 lines (about 640): the options, the checks that refuse them before any step (sampling,
speed, substeps, tachometer rate) and the runners that rely on those checks are kept in one module so
no runner can skip a check.
"""

from __future__ import annotations

import functools
import math
import numbers
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.signal

from gearml.errors import InputError
from gearml.physics import integrators
from gearml.physics.decimation import DECIMATION_HALF_SAMPLES, decimate  # noqa: F401 (re-exported)
from gearml.physics.gearset import GearSet
from gearml.physics.model import (
    CompiledModel,
    KinematicParameters,
    compile_model,
    initial_state,
    sensor_frames,
)
from gearml.physics.result import SimulationResult
from gearml.physics.tachometer import check_rate, pulse_train

DEFAULT_SENSOR_DIRECTION_RAD = math.pi / 2  # fixed y
DECIMATION_TAIL_SAMPLES = 16  # extra output samples simulated so the anti-alias filter has no edge at the end
MIN_STEPS_PER_MESH_CYCLE = 100
"""Smallest number of steps per cycle of the fastest mesh: 4 steps across each 0.04-cycle contact
change (``CONTACT_RAMP_CYCLES``). Binding only at speeds well above the paper's (from about 3,350 rpm for the
paper preset at 5120 Hz); then the step is shortened, with a warning."""
MAX_STEPS = 20_000_000
"""Refuse a simulation needing more steps than this (about 2 min of CPU): the inputs are out of range."""
UNDAMPED_STABILITY_LIMIT = math.sqrt(2.0)
"""The multistep scheme's stability limit on ω·dt for an undamped mode (from ζ ≈ 0.2 damping lowers
it): at ω·dt = √2 a root of the fourth-order Störmer formula's characteristic polynomial reaches −1."""


class SimulationDivergedError(RuntimeError):
    """The integration produced NaN/inf or displacements beyond the blow-up limit."""


@dataclass(frozen=True)
class OperatingCondition:
    """Input (drive) shaft speed ``speed_rpm`` (rev/min, > 0) and load torque ``load_nm`` on the load
    body (N·m, >= 0).

    Speed fluctuation (scatter): speed = nominal·(1 + ``speed_fluctuation``·cos(2π
    ``speed_fluctuation_hz`` t + ``speed_fluctuation_phase_rad``)), applied to the mesh phases
    and the carrier angle (quasi-static: the inertia of the fluctuation itself is neglected).
    """

    speed_rpm: float = 700.0
    load_nm: float = 0.0
    speed_fluctuation: float = 0.0
    speed_fluctuation_hz: float = 0.0
    speed_fluctuation_phase_rad: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed_rpm) and self.speed_rpm > 0):
            raise InputError(f"speed_rpm must be a positive finite number, got {self.speed_rpm!r}")
        if not (math.isfinite(self.load_nm) and self.load_nm >= 0):
            raise InputError(f"load_nm must be finite and >= 0 N·m, got {self.load_nm!r}")
        if not 0.0 <= self.speed_fluctuation < 1.0:
            raise InputError(
                f"speed_fluctuation must be a fraction in [0, 1), got {self.speed_fluctuation!r}"
            )
        if not (math.isfinite(self.speed_fluctuation_hz) and self.speed_fluctuation_hz >= 0):
            raise InputError(f"speed_fluctuation_hz must be >= 0 Hz, got {self.speed_fluctuation_hz!r}")

    @property
    def speed_hz(self) -> float:
        return self.speed_rpm / 60.0


@dataclass(frozen=True)
class SimulationOptions:
    """Output rate and record length (s), discarded start-up ``transient_s`` (s), sensors.

    ``substeps``: internal steps per output sample (None: the largest step meeting three bounds, see
    :func:`choose_substeps`): stability, the multistep scheme stable on every mode of the gear set at
    mean and at peak mesh stiffness with its frequency raised by 1/``stability_margin``
    (:func:`gearml.physics.integrators.stability_radius`; the scheme's limit is ω·dt < √2 undamped
    and up to ζ = 0.18, the paper set's mesh modes, and falls with more damping: 1.09 at ζ = 0.3);
    accuracy, ω_N·dt <= ``band_omega_dt`` (ω_N = π·fs_hz, the top of the band the anti-alias filter
    keeps; 0.17, at most 1/18.5 of the sample period, so 19 substeps at 5120 Hz: checked against LSODA
    at rtol 1e-8, every sensor of the paper preset's four corner cases is within 0.15 % at 19 substeps,
    0.16 % at 18 and 0.19 % at 17, the fewest stable without the margin); and at least
    ``MIN_STEPS_PER_MESH_CYCLE`` steps per cycle of the fastest mesh.
    ``mesh_harmonics``: the highest mesh harmonic of interest; ``fs_hz`` below twice that harmonic of
    the fastest mesh is an error (the mesh content would alias) unless ``allow_aliasing``.
    ``seed``: with ``random_mesh_phase`` (default on when a seed is given), each stage's meshes get a
    common random phase shift (uniform over the stage's longest table period: where the cracked tooth
    starts), the planet phasing inside a stage is kept.
    ``blowup_limit_m``: a displacement beyond this (or 100 times the static one) counts as divergence.
    ``store_dofs``: keep the DOF displacements/velocities/accelerations (dataset generation does not).
    """

    fs_hz: float = 5120.0
    duration_s: float = 2.0
    transient_s: float = 0.2
    substeps: int | None = None
    stability_margin: float = 0.88
    band_omega_dt: float = 0.17
    sensor_direction_rad: float = DEFAULT_SENSOR_DIRECTION_RAD
    seed: int | None = None
    random_mesh_phase: bool | None = None
    blowup_limit_m: float = 1e-2
    warn_contact_loss: bool = True
    mesh_harmonics: int = 1
    allow_aliasing: bool = False
    store_dofs: bool = True

    def __post_init__(self) -> None:
        for name in ("fs_hz", "duration_s", "transient_s", "stability_margin", "band_omega_dt"):
            if isinstance(getattr(self, name), bool) or not isinstance(getattr(self, name), numbers.Real):
                raise InputError(f"{name} must be a number, got {getattr(self, name)!r}")
        for name in ("fs_hz", "duration_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"{name} must be a positive finite number, got {value!r}")
        if not (math.isfinite(self.transient_s) and self.transient_s >= 0):
            raise InputError(f"transient_s must be >= 0 s, got {self.transient_s!r}")
        if self.substeps is not None and not _whole(self.substeps, 1):
            raise InputError(f"substeps must be a positive integer or None, got {self.substeps!r}")
        if not 0 < self.stability_margin <= 1.0:
            raise InputError(
                "stability_margin must be in (0, 1] (1: at the stability limit), "
                f"got {self.stability_margin!r}"
            )
        if not 0 < self.band_omega_dt <= 1.0:
            raise InputError(f"band_omega_dt must be in (0, 1], got {self.band_omega_dt!r}")
        if not _whole(self.mesh_harmonics, 1):
            raise InputError(f"mesh_harmonics must be a positive integer, got {self.mesh_harmonics!r}")
        if not math.isfinite(self.sensor_direction_rad):
            raise InputError(
                f"sensor_direction_rad must be a finite angle in rad, got {self.sensor_direction_rad!r}"
            )
        if not (math.isfinite(self.blowup_limit_m) and self.blowup_limit_m > 0):
            raise InputError(
                f"blowup_limit_m must be a positive finite length in m, got {self.blowup_limit_m!r}"
            )
        if self.seed is not None and not _whole(self.seed, 0):
            raise InputError(f"seed must be an integer >= 0 or None, got {self.seed!r}")
        for name in ("warn_contact_loss", "allow_aliasing", "store_dofs"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise InputError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if self.random_mesh_phase is not None and not isinstance(self.random_mesh_phase, bool | np.bool_):
            raise InputError(f"random_mesh_phase must be true, false or None, got {self.random_mesh_phase!r}")


def _whole(value, minimum: int) -> bool:
    """Whether ``value`` is a whole number >= ``minimum`` (not a bool, not NaN)."""
    try:
        return not isinstance(value, bool) and math.isfinite(value) and int(value) == value >= minimum
    except (TypeError, ValueError, OverflowError):
        return False


# ------------------------------------------------------------------------------------ set-up
def kinematic_parameters(
    gearset: GearSet, condition: OperatingCondition, options: SimulationOptions | None = None
) -> KinematicParameters:
    f_in = condition.speed_hz
    frames, _ = sensor_frames(gearset, _sensors(gearset, options or SimulationOptions()))
    return KinematicParameters(
        mesh_rate_hz=np.array([m.cycles_per_input_rev * f_in for m in gearset.meshes], dtype=float),
        frame_rate_hz=np.array([rate * f_in for rate in frames], dtype=float),
        fluctuation_amplitude=condition.speed_fluctuation,
        fluctuation_hz=condition.speed_fluctuation_hz,
        fluctuation_phase_rad=condition.speed_fluctuation_phase_rad,
    )


def highest_mesh_frequency_hz(gearset: GearSet, condition: OperatingCondition) -> float:
    """Largest mesh frequency (Hz) at the condition's peak speed (nominal × (1 + fluctuation))."""
    if not gearset.meshes:
        return 0.0
    rate = max(abs(m.cycles_per_input_rev) for m in gearset.meshes) * condition.speed_hz
    return rate * (1.0 + condition.speed_fluctuation)


def check_sampling(gearset: GearSet, condition: OperatingCondition, options: SimulationOptions) -> None:
    """``InputError`` when ``fs_hz`` is below twice the highest mesh harmonic of interest
    (``mesh_harmonics`` × the fastest mesh frequency), unless ``options.allow_aliasing``."""
    f_mesh = highest_mesh_frequency_hz(gearset, condition)
    needed = 2.0 * options.mesh_harmonics * f_mesh
    if options.allow_aliasing or not needed > options.fs_hz:
        return
    raise InputError(
        f"fs_hz={options.fs_hz:g} Hz is below 2 x the highest mesh harmonic of interest "
        f"({options.mesh_harmonics} x {f_mesh:.1f} Hz at speed_rpm={condition.speed_rpm:g}), i.e. "
        f"{needed:.1f} Hz: the mesh content would alias; raise fs_hz or allow it explicitly "
        "(SimulationOptions(allow_aliasing=True), --allow-aliasing)"
    )


def check_speed(gearset: GearSet, condition: OperatingCondition, options: SimulationOptions) -> None:
    """``InputError`` when the fastest mesh completes less than one cycle in the recording
    (``duration_s``): the gears barely turn (``speed_rpm = 1e-9``), and the signals would hold a static
    deflection and round-off, not a gear's vibration."""
    f_mesh = highest_mesh_frequency_hz(gearset, condition)
    if gearset.meshes and f_mesh * options.duration_s < 1.0:
        raise InputError(
            f"speed_rpm={condition.speed_rpm:g}: the fastest mesh of gear set {gearset.name!r} runs at "
            f"{f_mesh:.3g} Hz, {f_mesh * options.duration_s:.3g} cycles in the {options.duration_s:g} s "
            "recording: the gears barely turn and the signals would hold no mesh vibration; give a speed "
            f"of at least {condition.speed_rpm / (f_mesh * options.duration_s):.3g} rpm or a longer "
            "duration_s"
        )


def modal_frequencies_and_damping(gearset: GearSet) -> tuple[np.ndarray, np.ndarray]:
    """Angular frequencies ω (rad/s) and damping ratios ζ of the gear set's modes with every mesh at
    its mean and at its largest tabulated stiffness (both sets, concatenated): the eigenvalues of
    the first-order system, one per conjugate pair."""
    return _modes(*_modal_key(gearset))


def _modal_key(gearset: GearSet) -> tuple:
    """The matrices the modes depend on, as bytes (a cache key): M, then K and C at mean and peak."""
    matrices = [gearset.mass_matrix()]
    for reduce in (np.mean, np.max):
        k_mesh = np.array(
            [
                float(m.stiffness)
                if isinstance(m.stiffness, (int, float))
                else float(reduce(m.stiffness.stiffness_n_per_m))
                for m in gearset.meshes
            ]
        )
        matrices += [gearset.stiffness_matrix(k_mesh), gearset.damping_matrix(k_mesh)]
    return gearset.n_dof, *(np.ascontiguousarray(x, dtype=np.float64).tobytes() for x in matrices)


@functools.lru_cache(maxsize=64)
def _modes(n: int, *matrices: bytes) -> tuple[np.ndarray, np.ndarray]:
    mass, k_mean, c_mean, k_peak, c_peak = (np.frombuffer(x).reshape(n, n) for x in matrices)
    inv_mass = np.linalg.inv(mass)
    omegas, zetas = [], []
    for k, c in ((k_mean, c_mean), (k_peak, c_peak)):
        system = np.block([[np.zeros((n, n)), np.eye(n)], [-inv_mass @ k, -inv_mass @ c]])
        lam = scipy.linalg.eigvals(system)
        lam = lam[(lam.imag >= 0) & (np.abs(lam) > 0)]
        omegas.append(np.abs(lam))
        zetas.append(-lam.real / np.abs(lam))
    undamped = float(np.sqrt(max(scipy.linalg.eigvalsh(k_peak, mass).max(), 0.0)))
    omega, zeta = np.append(np.concatenate(omegas), undamped), np.append(np.concatenate(zetas), 0.0)
    omega.setflags(write=False)
    zeta.setflags(write=False)
    return omega, zeta


def stable_substeps(gearset: GearSet, fs_hz: float, margin: float) -> int:
    """Fewest steps per output sample at which the multistep scheme is stable on every mode of
    :func:`modal_frequencies_and_damping` with ω raised to ω/``margin``; the modes include an
    undamped one at the highest frequency (the time-varying mesh stiffness between the two states).
    Cached per gear-set matrices, rate and margin."""
    return _stable_substeps(_modal_key(gearset), float(fs_hz), float(margin))


@functools.lru_cache(maxsize=256)
def _stable_substeps(key: tuple, fs_hz: float, margin: float) -> int:
    omega, zeta = _modes(*key)
    omega = omega / margin
    lowest = max(1, math.ceil(float(omega.max()) / (fs_hz * UNDAMPED_STABILITY_LIMIT)))
    for substeps in range(lowest, MAX_STEPS):
        if np.all(integrators.stability_radius(omega / (fs_hz * substeps), zeta) <= 1.0 + 1e-9):
            return substeps
    raise InputError("no stable step found")  # pragma: no cover (a step 1/MAX_STEPS is stable)


def substep_bounds(
    gearset: GearSet, condition: OperatingCondition, options: SimulationOptions
) -> dict[str, int]:
    """Steps per output sample each bound of :func:`choose_substeps` asks for: ``stability``
    (:func:`stable_substeps` with ``stability_margin``), ``accuracy`` (π·fs_hz·dt <= ``band_omega_dt``)
    and ``mesh_cycle`` (``MIN_STEPS_PER_MESH_CYCLE`` steps per cycle of the fastest mesh)."""
    f_mesh = highest_mesh_frequency_hz(gearset, condition)
    return {
        "stability": stable_substeps(gearset, options.fs_hz, options.stability_margin),
        "accuracy": math.ceil(math.pi / options.band_omega_dt),
        "mesh_cycle": int(math.ceil(MIN_STEPS_PER_MESH_CYCLE * f_mesh / options.fs_hz)),
    }


def choose_substeps(gearset: GearSet, condition: OperatingCondition, options: SimulationOptions) -> int:
    """Steps per output sample: the largest step stable on every mode (:func:`stable_substeps`),
    with π·fs_hz·dt <= ``band_omega_dt`` (accuracy up to the output band's edge) and at least
    ``MIN_STEPS_PER_MESH_CYCLE`` steps per cycle of the fastest mesh. Warns when the mesh bound shortens
    the step; ``InputError`` when the run would need more than ``MAX_STEPS`` steps. Given
    ``options.substeps`` are used as they are (no bounds), with a warning when they are fewer than the
    scheme needs to be stable on the gear set's modes without any margin: the top modes then grow
    until contact loss bounds them, so the run need not diverge yet can be several % off."""
    if options.substeps is not None:
        substeps = int(options.substeps)
        stable = stable_substeps(gearset, options.fs_hz, 1.0)
        if substeps < stable:
            warnings.warn(
                f"substeps={substeps} is below {stable}, the fewest at which the multistep scheme is "
                f"stable on the modes of gear set {gearset.name!r} at fs_hz={options.fs_hz:g}: the "
                "result can be several % off without diverging (paper preset at 16 instead of 17: "
                "5-21 % against LSODA)",
                RuntimeWarning,
                stacklevel=3,
            )
        return substeps
    bounds = substep_bounds(gearset, condition, options)
    by_mode = max(4, bounds["stability"], bounds["accuracy"])
    by_mesh = bounds["mesh_cycle"]
    f_mesh = highest_mesh_frequency_hz(gearset, condition)
    substeps = max(by_mode, by_mesh)
    steps = substeps * (options.duration_s + options.transient_s) * options.fs_hz
    per_cycle = MIN_STEPS_PER_MESH_CYCLE
    if steps > MAX_STEPS:
        raise InputError(
            f"speed_rpm={condition.speed_rpm:g}: the fastest mesh runs at {f_mesh:.4g} Hz, so a step of at "
            f"most 1/{per_cycle} of its period ({1 / (per_cycle * f_mesh):.3g} s) would need "
            f"{steps:.3g} steps (limit {MAX_STEPS:.0e}): outside the range the simulator resolves"
        )
    if by_mesh > by_mode:
        warnings.warn(
            f"speed_rpm={condition.speed_rpm:g}: the step from the highest mode and the accuracy bound "
            f"({1 / (options.fs_hz * by_mode):.3g} s) exceeds 1/{per_cycle} of the mesh period "
            f"({1 / f_mesh:.3g} s at {f_mesh:.4g} Hz); step shortened to "
            f"{1 / (options.fs_hz * substeps):.3g} s ({substeps} substeps per sample)",
            RuntimeWarning,
            stacklevel=3,
        )
    return substeps


def _phase_offsets(gearset: GearSet, options: SimulationOptions) -> np.ndarray:
    offsets = np.array([m.phase_offset_cycles for m in gearset.meshes], dtype=float)
    use_random = (
        options.random_mesh_phase if options.random_mesh_phase is not None else options.seed is not None
    )
    if use_random:
        rng = np.random.default_rng(options.seed)
        stages = sorted({m.stage for m in gearset.meshes})
        for stage in stages:
            idx = [j for j, m in enumerate(gearset.meshes) if m.stage == stage]
            period = max(gearset.meshes[j].period_cycles for j in idx)
            offsets[idx] += rng.uniform(0.0, period)
    return offsets


def _sensors(gearset: GearSet, options: SimulationOptions) -> dict[str, tuple]:
    """name -> (body, direction rad or "u", housing position or None) of every sensor."""
    sensors = gearset.sensor_list
    if not sensors:
        raise InputError(
            f"gear set {gearset.name!r} defines no sensors (e.g. sensor_bodies={{'sun2_accel': 'sun2'}})"
        )
    out = {}
    for s in sensors:
        if s.kind == "torsional":
            out[s.name] = (s.body, "u", None)
        else:
            direction = options.sensor_direction_rad if s.direction_rad is None else s.direction_rad
            out[s.name] = (s.body, direction, s.position_m)
    return out


@dataclass
class _Setup:
    gearset: GearSet
    condition: OperatingCondition
    options: SimulationOptions
    model: CompiledModel
    kin: KinematicParameters
    q0: np.ndarray
    v0: np.ndarray
    substeps: int
    n_out: int
    n_transient: int
    n_record: int
    limit_m: float
    setup_s: float


def _prepare(gearset: GearSet, condition: OperatingCondition, options: SimulationOptions) -> _Setup:
    start = time.perf_counter()
    if not isinstance(gearset, GearSet):
        raise TypeError(f"gearset must be a GearSet, got {type(gearset).__name__}")
    if not isinstance(condition, OperatingCondition):
        raise TypeError(f"condition must be an OperatingCondition, got {type(condition).__name__}")
    if gearset.load_body is None:
        raise InputError(f"gear set {gearset.name!r} has no load_body: cannot apply the load torque")
    if not gearset.meshes:
        raise InputError(f"gear set {gearset.name!r} has no meshes: nothing to simulate but its supports")
    check_sampling(gearset, condition, options)
    check_speed(gearset, condition, options)
    if gearset.tachometer is not None:
        check_rate(gearset.tachometer, condition.speed_hz, condition.speed_fluctuation, options.fs_hz)
    if condition.load_nm > gearset.rated_torque_nm:
        warnings.warn(
            f"load_nm={condition.load_nm:g} exceeds the rated {gearset.rated_torque_nm:g} N·m of "
            f"gear set {gearset.name!r}: outside the range the model's parameters were chosen for",
            RuntimeWarning,
            stacklevel=4,
        )
    substeps = choose_substeps(gearset, condition, options)
    model = compile_model(
        gearset,
        condition.load_nm,
        _sensors(gearset, options),
        mesh_overrides={"phase_offset_cycles": _phase_offsets(gearset, options)},
    )
    kin = kinematic_parameters(gearset, condition, options)
    try:
        q0, v0 = initial_state(model, kin)
    except np.linalg.LinAlgError as exc:
        raise InputError(
            f"gear set {gearset.name!r}: singular stiffness matrix (an unsupported rigid-body "
            "mode); give the input body a torsional support (motor shaft)"
        ) from exc
    n_transient = int(round(options.transient_s * options.fs_hz))
    n_record = int(round(options.duration_s * options.fs_hz))
    limit = max(options.blowup_limit_m, 100.0 * float(np.max(np.abs(q0))))
    return _Setup(
        gearset,
        condition,
        options,
        model,
        kin,
        q0,
        v0,
        substeps,
        n_transient + n_record + DECIMATION_TAIL_SAMPLES,
        n_transient,
        n_record,
        limit,
        time.perf_counter() - start,
    )


def _describe(gearset: GearSet, condition: OperatingCondition, options: SimulationOptions) -> str:
    return (
        f"gear set {gearset.name!r}, speed_rpm={condition.speed_rpm:g}, "
        f"load_nm={condition.load_nm:g}, speed_fluctuation={condition.speed_fluctuation:g}, "
        f"fs_hz={options.fs_hz:g}, substeps={options.substeps}, seed={options.seed}"
    )


def _finish(setup: _Setup, solution: integrators.Solution, out_index: slice | np.ndarray | None = None):
    gearset, condition, options = setup.gearset, setup.condition, setup.options
    sl = slice(setup.n_transient, setup.n_transient + setup.n_record)
    sensors = {
        sensor.name: decimate(solution.sensor_signals[s], setup.substeps, setup.n_transient, setup.n_record)
        for s, sensor in enumerate(gearset.sensor_list)
    }
    tach = gearset.tachometer
    if tach is not None:  # the pulse train of the input's nominal motion (gearml.physics.tachometer)
        sensors[tach.channel] = pulse_train(
            tach, setup.kin, condition.speed_hz, options.fs_hz, setup.n_transient, setup.n_record
        )
    dofs = [solution.displacement, solution.velocity, solution.acceleration]
    dofs = [np.ascontiguousarray(x[sl]) if len(x) else np.zeros((0, gearset.n_dof)) for x in dofs]
    if not all(np.all(np.isfinite(x)) for x in [*dofs, *sensors.values()]):
        raise SimulationDivergedError(
            f"simulation produced non-finite values: {_describe(gearset, condition, options)}"
        )
    f_in = condition.speed_hz
    freqs = {k: abs(v_) * f_in for k, v_ in gearset.frequency_markers.items()}
    loss = {m.name: float(x) for m, x in zip(gearset.meshes, solution.contact_loss_fraction, strict=True)}
    if options.warn_contact_loss:
        lost = [name for name, x in loss.items() if x > 0.01]
        if lost and len(lost) == len(loss):
            warnings.warn(
                f"tooth separation on every mesh (up to {max(loss.values()):.0%} of the time) at "
                f"load_nm={condition.load_nm:g}: the load is outside what the model carries "
                f"in contact; {_describe(gearset, condition, options)}",
                RuntimeWarning,
                stacklevel=4,
            )
        elif lost:
            warnings.warn(
                f"tooth separation on meshes {lost} (up to {max(loss.values()):.0%} of the time) at "
                f"load_nm={condition.load_nm:g}",
                RuntimeWarning,
                stacklevel=4,
            )
    stats = dict(solution.stats)
    stats["setup_s"] = setup.setup_s
    return SimulationResult(
        time_s=np.arange(setup.n_record) / options.fs_hz,
        fs_hz=options.fs_hz,
        sensors=sensors,
        displacement=dofs[0],
        velocity=dofs[1],
        acceleration=dofs[2],
        dof_labels=tuple(gearset.dof_labels),
        stats=stats,
        condition=condition,
        options=options,
        gearset_name=gearset.name,
        frequencies_hz=freqs,
        contact_loss_fraction=loss,
        mesh_lines=tuple(gearset.mesh_markers),
        sideband_lines=dict(gearset.sideband_markers),
        tachometer_channel=None if tach is None else tach.channel,
    )


# ------------------------------------------------------------------------------------ entry points
def simulate(
    gearset: GearSet, condition: OperatingCondition | None = None, options: SimulationOptions | None = None
) -> SimulationResult:
    """Simulate ``gearset`` at ``condition`` with the compiled fixed-step multistep solver.

    Raises ``InputError`` (a ValueError)/TypeError for bad input, :class:`SimulationDivergedError`
    (naming the parameter set) when the response blows up; warns (RuntimeWarning) on tooth separation.
    """
    result = simulate_batch([(gearset, condition or OperatingCondition(), options or SimulationOptions())])[0]
    return result


def simulate_batch(
    runs: Sequence[tuple[GearSet, OperatingCondition, SimulationOptions]], return_exceptions: bool = False
) -> list[SimulationResult | Exception]:
    """Simulate several recordings in one compiled loop (the batch index innermost, one vector loop).

    ``runs``: (gear set, condition, options) per recording; the gear sets must share their topology
    (e.g. the paper preset at different crack levels, loads, speeds, tolerances, seeds). Recordings
    with the same step and length run together; each result is bit-identical to ``simulate`` of that
    recording alone. ``return_exceptions``: a failing recording gives its exception in its place
    instead of raising (the others still run).
    """
    start = time.perf_counter()
    results: list[SimulationResult | Exception | None] = [None] * len(runs)
    setups: dict[int, _Setup] = {}
    for i, (gearset, condition, options) in enumerate(runs):
        try:
            setups[i] = _prepare(gearset, condition, options)
        except Exception as exc:
            if not return_exceptions:
                raise
            results[i] = exc
    groups: dict[tuple, list[int]] = {}
    for i, s in setups.items():
        groups.setdefault((s.options.fs_hz, s.n_out, s.substeps, s.options.store_dofs), []).append(i)
    for (fs_hz, n_out, substeps, store_dofs), members in groups.items():
        chosen = [setups[i] for i in members]
        solutions = integrators.integrate_fixed_step(
            [s.model for s in chosen],
            [s.kin for s in chosen],
            [s.q0 for s in chosen],
            [s.v0 for s in chosen],
            fs_hz,
            n_out,
            substeps,
            [s.limit_m for s in chosen],
            store_dofs,
        )
        for i, setup, solution in zip(members, chosen, solutions, strict=True):
            try:
                if solution.status != integrators.STATUS_OK:
                    described = _describe(setup.gearset, setup.condition, setup.options)
                    raise SimulationDivergedError(
                        f"simulation diverged at t = {solution.failed_at_s:.4f} s (displacement beyond "
                        f"{setup.limit_m:.3g} m or NaN): {described}; lower stability_margin/raise "
                        "substeps or check stiffness, mass and damping values"
                    )
                results[i] = _finish(setup, solution)
            except Exception as exc:
                if not return_exceptions:
                    raise
                results[i] = exc
    total = time.perf_counter() - start
    for r in results:
        if isinstance(r, SimulationResult):
            r.stats["total_s"] = total / len(runs)
    return results  # type: ignore[return-value]


def simulate_reference(
    gearset: GearSet,
    condition: OperatingCondition | None = None,
    options: SimulationOptions | None = None,
    method: str = "LSODA",
    rtol: float = 1e-8,
    atol: float | None = None,
    rhs=None,
) -> SimulationResult:
    """The same model solved with scipy ``solve_ivp`` (``method`` LSODA/Radau/BDF, ``rtol``), evaluated
    on the fast solver's internal time grid and post-processed identically (same result type).

    ``rhs``: None for the compiled right-hand side with analytic Jacobian, or a callable
    ``rhs(model, kin) -> f(t, y)`` building another implementation of the same equations (the
    plain-Python baseline ``benchmarks/reference_rhs.py``)."""
    condition = condition or OperatingCondition()
    options = options or SimulationOptions()
    setup = _prepare(gearset, condition, options)
    dt = 1.0 / (options.fs_hz * setup.substeps)
    n_internal = setup.n_out * setup.substeps
    t_grid = np.arange(n_internal) * dt
    out_index = np.arange(setup.n_out) * setup.substeps
    if not options.store_dofs:
        out_index = out_index[:0]
    solution = integrators.integrate_reference(
        setup.model,
        setup.kin,
        setup.q0,
        setup.v0,
        t_grid,
        out_index,
        method=method,
        rtol=rtol,
        atol=atol,
        rhs=None if rhs is None else rhs(setup.model, setup.kin),
    )
    solution.stats["substeps"] = setup.substeps
    result = _finish(setup, solution)
    result.stats["total_s"] = result.stats["wall_time_s"] + setup.setup_s
    return result


def relative_rms_error(signal: np.ndarray, reference: np.ndarray) -> float:
    """‖signal − reference‖₂ / ‖reference‖₂ (the acceptance metric against solve_ivp)."""
    reference = np.asarray(reference, dtype=float)
    return float(np.sqrt(np.mean((np.asarray(signal) - reference) ** 2)) / np.sqrt(np.mean(reference**2)))
