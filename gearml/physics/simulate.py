"""Time response of a gear set: ``simulate(gearset, condition, options) -> SimulationResult``.

The run starts from the static equilibrium under the load (stiffness frozen at t = 0), integrates
``transient_s + duration_s`` with the compiled fixed-step RK4 kernel (:mod:`gearml.physics.solver`)
and discards the start-up transient. DOF displacements, velocities and accelerations are sampled at
the output rate; sensor signals (fixed-frame accelerations, m/s²) are computed at every internal
step and decimated to the output rate with an anti-alias FIR filter (scipy ``resample_poly``), as a
data-acquisition system would.

Example::

    from gearml.physics.presets import paper_gearset
    from gearml.physics.simulate import OperatingCondition, SimulationOptions, simulate
    result = simulate(paper_gearset(crack_level=0.5), OperatingCondition(700.0, 500.0), SimulationOptions())
    result.sensors["sun2_accel"]          # (10240,) m/s²
    result.plot()
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd
import scipy.linalg
import scipy.signal

from gearml.physics import solver
from gearml.physics.gearset import GearSet

DEFAULT_SENSOR_DIRECTION_RAD = math.pi / 2  # fixed y
DECIMATION_TAIL_SAMPLES = 16  # extra output samples simulated so the anti-alias filter has no edge at the end


class SimulationDivergedError(RuntimeError):
    """The integration produced NaN/inf or displacements beyond the blow-up limit."""


@dataclass(frozen=True)
class OperatingCondition:
    """Input (motor) speed (rpm, > 0) and load torque on the load body (N·m, >= 0).

    Speed fluctuation (scatter): speed = nominal·(1 + ``speed_fluctuation``·cos(2π
    ``speed_fluctuation_hz`` t + ``speed_fluctuation_phase_rad``)), applied to the mesh phases
    and the carrier angle (quasi-static: the inertia of the fluctuation itself is neglected).
    """

    input_speed_rpm: float = 700.0
    load_torque_nm: float = 0.0
    speed_fluctuation: float = 0.0
    speed_fluctuation_hz: float = 0.0
    speed_fluctuation_phase_rad: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.input_speed_rpm) and self.input_speed_rpm > 0):
            raise ValueError(
                f"input_speed_rpm must be a positive finite number, got {self.input_speed_rpm!r}"
            )
        if not (math.isfinite(self.load_torque_nm) and self.load_torque_nm >= 0):
            raise ValueError(f"load_torque_nm must be finite and >= 0 N·m, got {self.load_torque_nm!r}")
        if not 0.0 <= self.speed_fluctuation < 1.0:
            raise ValueError(
                f"speed_fluctuation must be a fraction in [0, 1), got {self.speed_fluctuation!r}"
            )
        if not (math.isfinite(self.speed_fluctuation_hz) and self.speed_fluctuation_hz >= 0):
            raise ValueError(f"speed_fluctuation_hz must be >= 0 Hz, got {self.speed_fluctuation_hz!r}")

    @property
    def input_speed_hz(self) -> float:
        return self.input_speed_rpm / 60.0


@dataclass(frozen=True)
class SimulationOptions:
    """Output rate and record length (s), discarded start-up ``transient_s`` (s), sensors.

    ``substeps``: internal RK4 steps per output sample (None: chosen so that
    ω_max·dt <= ``max_omega_dt`` with ω_max the highest natural frequency at the stiffest mesh
    state). ``seed``: with ``random_mesh_phase`` (default on when a seed is given), each stage's
    meshes get a common random phase shift (uniform over the stage's longest table period: where
    the cracked tooth starts), the planet phasing inside a stage is kept.
    ``blowup_limit_m``: a displacement beyond this (or 100 times the static one) counts as divergence.
    """

    fs_hz: float = 5120.0
    duration_s: float = 2.0
    transient_s: float = 0.2
    substeps: int | None = None
    max_omega_dt: float = 1.4
    sensor_direction_rad: float = DEFAULT_SENSOR_DIRECTION_RAD
    seed: int | None = None
    random_mesh_phase: bool | None = None
    blowup_limit_m: float = 1e-2
    warn_contact_loss: bool = True

    def __post_init__(self) -> None:
        for name in ("fs_hz", "duration_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if not (math.isfinite(self.transient_s) and self.transient_s >= 0):
            raise ValueError(f"transient_s must be >= 0 s, got {self.transient_s!r}")
        if self.substeps is not None and (int(self.substeps) != self.substeps or self.substeps < 1):
            raise ValueError(f"substeps must be a positive integer or None, got {self.substeps!r}")
        if not 0 < self.max_omega_dt <= 2.5:
            raise ValueError(
                f"max_omega_dt must be in (0, 2.5] (RK4 stability 2.8), got {self.max_omega_dt!r}"
            )


@dataclass
class SimulationResult:
    """Simulated response after the transient.

    ``time_s`` (n,), ``fs_hz``; ``sensors`` name -> (n,) m/s²; ``displacement`` / ``velocity`` /
    ``acceleration`` (n, n_dof) in m, m/s, m/s² (carrier frame, ``u`` = r·θ) with columns
    ``dof_labels``; ``stats`` work counters (steps, rhs_evaluations, wall_time_s, ...);
    ``frequencies_hz`` characteristic frequencies at this speed (f1, f2, fs2, ...);
    ``contact_loss_fraction`` mesh -> fraction of steps out of contact on the loaded flank.
    """

    time_s: np.ndarray
    fs_hz: float
    sensors: dict[str, np.ndarray]
    displacement: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    dof_labels: tuple[str, ...]
    stats: dict
    condition: OperatingCondition
    options: SimulationOptions
    gearset_name: str
    frequencies_hz: dict[str, float] = field(default_factory=dict)
    contact_loss_fraction: dict[str, float] = field(default_factory=dict)

    def to_dataframe(self, dofs: bool = False) -> pd.DataFrame:
        """Columns ``time_s``, the sensors and, with ``dofs=True``, ``<dof>_disp/_vel/_acc``."""
        data = {"time_s": self.time_s, **self.sensors}
        if dofs:
            for i, label in enumerate(self.dof_labels):
                data[f"{label}_disp_m"] = self.displacement[:, i]
                data[f"{label}_vel_m_per_s"] = self.velocity[:, i]
                data[f"{label}_acc_m_per_s2"] = self.acceleration[:, i]
        return pd.DataFrame(data)

    def dof(self, label: str, kind: str = "displacement") -> np.ndarray:
        return getattr(self, kind)[:, self.dof_labels.index(label)]

    def spectrum(self, sensor: str = "sun2_accel") -> tuple[np.ndarray, np.ndarray]:
        """Single-sided amplitude spectrum (Hann window, amplitude-corrected): (freq_hz, amplitude)."""
        from gearml.signals.spectrum import amplitude_spectrum

        return amplitude_spectrum(self.sensors[sensor], self.fs_hz)

    def save_npz(self, path) -> None:
        np.savez_compressed(
            path,
            time_s=self.time_s,
            fs_hz=self.fs_hz,
            dof_labels=np.array(self.dof_labels),
            displacement=self.displacement,
            velocity=self.velocity,
            acceleration=self.acceleration,
            **{f"sensor_{k}": v for k, v in self.sensors.items()},
            condition=str(asdict(self.condition)),
            frequencies_hz=str(self.frequencies_hz),
        )

    def plot(
        self,
        sensor: str = "sun2_accel",
        max_frequency_hz: float = 1000.0,
        time_window_s: float = 0.2,
        sidebands: int = 3,
        fig=None,
    ):
        """The paper's Fig. 3-6 layout: (a) time response, (b) spectrum with f1, f2, harmonics and
        sidebands k·f2 ± m·fs2 marked."""
        import matplotlib.pyplot as plt

        if fig is None:
            fig = plt.figure(figsize=(9, 6))
        ax_t, ax_f = fig.subplots(2, 1)
        n = min(len(self.time_s), int(round(time_window_s * self.fs_hz)))
        ax_t.plot(self.time_s[:n] - self.time_s[0], self.sensors[sensor][:n], lw=0.7)
        ax_t.set_xlabel("time (s)")
        ax_t.set_ylabel(f"{sensor} (m/s²)")
        ax_t.set_title(
            f"(a) {self.gearset_name}: {self.condition.input_speed_rpm:g} rpm, "
            f"{self.condition.load_torque_nm:g} N·m"
        )
        freq, amp = self.spectrum(sensor)
        keep = freq <= max_frequency_hz
        ax_f.plot(freq[keep], amp[keep], lw=0.7, color="k")
        f1, f2, fs2 = (self.frequencies_hz.get(k) for k in ("f1", "f2", "fs2"))
        top = amp[keep].max() if np.any(keep) else 1.0
        for name, f, color in (("f1", f1, "tab:blue"), ("f2", f2, "tab:red")):
            if not f:
                continue
            for k in range(1, int(max_frequency_hz // f) + 1):
                ax_f.axvline(k * f, color=color, ls="--", lw=0.6, alpha=0.7)
                ax_f.text(
                    k * f, top * 1.02, f"{k}{name}" if k > 1 else name, color=color, fontsize=7, ha="center"
                )
        if f2 and fs2:
            for k in range(1, int(max_frequency_hz // f2) + 1):
                for m in range(1, sidebands + 1):
                    for s in (-1, 1):
                        fb = k * f2 + s * m * fs2
                        if 0 < fb <= max_frequency_hz:
                            ax_f.axvline(fb, color="tab:orange", ls=":", lw=0.5, alpha=0.6)
        ax_f.set_xlabel("frequency (Hz)")
        ax_f.set_ylabel("amplitude (m/s²)")
        ax_f.set_title("(b) spectrum: f1, f2 and harmonics (dashed), sidebands k·f2 ± m·fs2 (dotted)")
        fig.tight_layout()
        return fig


# ------------------------------------------------------------------------------------ set-up
def kinematic_parameters(gearset: GearSet, condition: OperatingCondition) -> solver.KinematicParameters:
    f_in = condition.input_speed_hz
    return solver.KinematicParameters(
        mesh_rate_hz=np.array([m.cycles_per_input_rev * f_in for m in gearset.meshes], dtype=float),
        carrier_rate_hz=gearset.carrier_rev_per_input_rev * f_in,
        fluctuation_amplitude=condition.speed_fluctuation,
        fluctuation_hz=condition.speed_fluctuation_hz,
        fluctuation_phase_rad=condition.speed_fluctuation_phase_rad,
    )


def highest_angular_frequency(gearset: GearSet) -> float:
    """ω_max (rad/s) with every mesh at its largest tabulated stiffness."""
    k_max = []
    for m in gearset.meshes:
        if isinstance(m.stiffness, (int, float)):
            k_max.append(float(m.stiffness))
        else:
            k_max.append(float(np.max(m.stiffness.stiffness_n_per_m)))
    eig = scipy.linalg.eigvalsh(gearset.stiffness_matrix(np.array(k_max)), gearset.mass_matrix())
    return float(np.sqrt(max(eig.max(), 0.0)))


def choose_substeps(gearset: GearSet, options: SimulationOptions) -> int:
    if options.substeps is not None:
        return int(options.substeps)
    return max(4, int(math.ceil(highest_angular_frequency(gearset) / (options.fs_hz * options.max_omega_dt))))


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


def _sensors(gearset: GearSet, options: SimulationOptions) -> dict[str, tuple[str, float]]:
    if not gearset.sensor_bodies:
        raise ValueError(
            f"gear set {gearset.name!r} defines no sensor_bodies (e.g. {{'sun2_accel': 'sun2'}})"
        )
    return {
        name: (body, "u") if name.endswith("_torsional_accel") else (body, options.sensor_direction_rad)
        for name, body in gearset.sensor_bodies.items()
    }


@dataclass
class _Setup:
    model: solver.CompiledModel
    kin: solver.KinematicParameters
    q0: np.ndarray
    v0: np.ndarray
    substeps: int
    n_out: int
    n_transient: int
    n_record: int


def _prepare(gearset: GearSet, condition: OperatingCondition, options: SimulationOptions) -> _Setup:
    if not isinstance(gearset, GearSet):
        raise TypeError(f"gearset must be a GearSet, got {type(gearset).__name__}")
    if not isinstance(condition, OperatingCondition):
        raise TypeError(f"condition must be an OperatingCondition, got {type(condition).__name__}")
    if gearset.load_body is None:
        raise ValueError(f"gear set {gearset.name!r} has no load_body: cannot apply the load torque")
    if condition.load_torque_nm > gearset.rated_torque_nm:
        warnings.warn(
            f"load_torque_nm={condition.load_torque_nm:g} exceeds the rated "
            f"{gearset.rated_torque_nm:g} N·m of "
            f"gear set {gearset.name!r}: outside the range the model's parameters were chosen for",
            RuntimeWarning,
            stacklevel=3,
        )
    model = solver.compile_model(
        gearset,
        condition.load_torque_nm,
        _sensors(gearset, options),
        mesh_overrides={"phase_offset_cycles": _phase_offsets(gearset, options)},
    )
    kin = kinematic_parameters(gearset, condition)
    try:
        q0, v0 = solver.initial_state(model, kin)
    except np.linalg.LinAlgError as exc:
        raise ValueError(
            f"gear set {gearset.name!r}: singular stiffness matrix (an unsupported rigid-body "
            "mode); give the input body a torsional support (motor shaft)"
        ) from exc
    n_transient = int(round(options.transient_s * options.fs_hz))
    n_record = int(round(options.duration_s * options.fs_hz))
    return _Setup(
        model,
        kin,
        q0,
        v0,
        choose_substeps(gearset, options),
        n_transient + n_record + DECIMATION_TAIL_SAMPLES,
        n_transient,
        n_record,
    )


def _describe(gearset: GearSet, condition: OperatingCondition, options: SimulationOptions) -> str:
    return (
        f"gear set {gearset.name!r}, input_speed_rpm={condition.input_speed_rpm:g}, "
        f"load_torque_nm={condition.load_torque_nm:g}, speed_fluctuation={condition.speed_fluctuation:g}, "
        f"fs_hz={options.fs_hz:g}, substeps={options.substeps}, seed={options.seed}"
    )


def _finish(
    gearset: GearSet,
    condition: OperatingCondition,
    options: SimulationOptions,
    setup: _Setup,
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    sensor_signals: np.ndarray,
    contact_loss: np.ndarray,
    stats: dict,
) -> SimulationResult:
    sl = slice(setup.n_transient, setup.n_transient + setup.n_record)
    sensors = {}
    for s, name in enumerate(gearset.sensor_bodies):
        decimated = scipy.signal.resample_poly(sensor_signals[s], 1, setup.substeps)
        sensors[name] = np.ascontiguousarray(decimated[sl])
    arrays = [q[sl], v[sl], a[sl], *sensors.values()]
    if not all(np.all(np.isfinite(x)) for x in arrays):
        raise SimulationDivergedError(
            f"simulation produced non-finite values: {_describe(gearset, condition, options)}"
        )
    f_in = condition.input_speed_hz
    freqs = {k: abs(v_) * f_in for k, v_ in gearset.frequency_markers.items()}
    loss = {m.name: float(x) for m, x in zip(gearset.meshes, contact_loss, strict=True)}
    if options.warn_contact_loss:
        lost = [name for name, x in loss.items() if x > 0.01]
        if lost and len(lost) == len(loss):
            warnings.warn(
                f"tooth separation on every mesh (up to {max(loss.values()):.0%} of the time) at "
                f"load_torque_nm={condition.load_torque_nm:g}: the load is outside what the model carries "
                f"in contact; {_describe(gearset, condition, options)}",
                RuntimeWarning,
                stacklevel=3,
            )
        elif lost:
            warnings.warn(
                f"tooth separation on meshes {lost} (up to {max(loss.values()):.0%} of the time) at "
                f"load_torque_nm={condition.load_torque_nm:g}",
                RuntimeWarning,
                stacklevel=3,
            )
    time_s = np.arange(setup.n_record) / options.fs_hz
    return SimulationResult(
        time_s=time_s,
        fs_hz=options.fs_hz,
        sensors=sensors,
        displacement=np.ascontiguousarray(q[sl]),
        velocity=np.ascontiguousarray(v[sl]),
        acceleration=np.ascontiguousarray(a[sl]),
        dof_labels=tuple(gearset.dof_labels),
        stats=stats,
        condition=condition,
        options=options,
        gearset_name=gearset.name,
        frequencies_hz=freqs,
        contact_loss_fraction=loss,
    )


# ------------------------------------------------------------------------------------ entry points
def simulate(
    gearset: GearSet, condition: OperatingCondition | None = None, options: SimulationOptions | None = None
) -> SimulationResult:
    """Simulate ``gearset`` at ``condition`` with the compiled fixed-step RK4 solver.

    Raises ValueError/TypeError for bad input, :class:`SimulationDivergedError` (naming the
    parameter set) when the response blows up; warns (RuntimeWarning) on tooth separation.
    """
    condition = condition or OperatingCondition()
    options = options or SimulationOptions()
    start = time.perf_counter()
    setup = _prepare(gearset, condition, options)
    limit = max(options.blowup_limit_m, 100.0 * float(np.max(np.abs(setup.q0))))
    raw = solver.integrate_fixed_step(
        setup.model, setup.kin, setup.q0, setup.v0, options.fs_hz, setup.n_out, setup.substeps, limit_m=limit
    )
    if raw.status != solver.STATUS_OK:
        raise SimulationDivergedError(
            f"simulation diverged at t = {raw.failed_at_s:.4f} s (displacement beyond {limit:.3g} m "
            f"or NaN): {_describe(gearset, condition, options)}; reduce max_omega_dt/raise substeps or check "
            "stiffness, mass and damping values"
        )
    stats = dict(raw.stats)
    stats["setup_s"] = time.perf_counter() - start - raw.stats["wall_time_s"]
    result = _finish(
        gearset,
        condition,
        options,
        setup,
        raw.displacement,
        raw.velocity,
        raw.acceleration,
        raw.sensor_signals,
        raw.contact_loss_fraction,
        stats,
    )
    stats["total_s"] = time.perf_counter() - start
    return result


def simulate_reference(
    gearset: GearSet,
    condition: OperatingCondition | None = None,
    options: SimulationOptions | None = None,
    method: str = "LSODA",
    rtol: float = 1e-8,
    atol: float | None = None,
    rhs: str = "compiled",
) -> SimulationResult:
    """The same model solved with scipy ``solve_ivp`` (``method`` Radau/LSODA/BDF, ``rtol``),
    evaluated on the fast solver's internal time grid and post-processed identically."""
    condition = condition or OperatingCondition()
    options = options or SimulationOptions()
    setup = _prepare(gearset, condition, options)
    dt = 1.0 / (options.fs_hz * setup.substeps)
    n_internal = setup.n_out * setup.substeps
    t_grid = np.arange(n_internal) * dt
    sol, stats = solver.integrate_reference(
        setup.model,
        setup.kin,
        setup.q0,
        setup.v0,
        t_grid[-1],
        t_grid,
        method=method,
        rtol=rtol,
        atol=atol,
        rhs=rhs,
    )
    n = setup.model.n_dof
    sensor_signals, acc = solver.reference_sensors(setup.model, setup.kin, t_grid, sol.y)
    out_idx = np.arange(setup.n_out) * setup.substeps
    ys = sol.y[:, out_idx]
    contact_loss = np.zeros(setup.model.n_mesh)
    stats["substeps"] = setup.substeps
    return _finish(
        gearset,
        condition,
        options,
        setup,
        ys[:n].T,
        ys[n:].T,
        acc[out_idx],
        sensor_signals,
        contact_loss,
        stats,
    )


def relative_rms_error(signal: np.ndarray, reference: np.ndarray) -> float:
    """‖signal − reference‖₂ / ‖reference‖₂ (the acceptance metric against solve_ivp)."""
    reference = np.asarray(reference, dtype=float)
    return float(np.sqrt(np.mean((np.asarray(signal) - reference) ** 2)) / np.sqrt(np.mean(reference**2)))
