"""A gear set flattened into arrays for the solvers: :func:`compile_model` (one recording) and
:func:`pack_batch` (several recordings side by side, the batch index last, for the compiled kernels).

Equations (all SI): ``M q̈ + C_s q̇ + K_s q + Σ_j g_j F_j = F`` with the mesh force of mesh j
``F_j = k_j(φ_j) h(δ_j − e_j) + μ_j k_j(φ_j) (δ̇_j − ė_j)`` while in contact (0 in the dead zone),
``δ_j = g_j·q``, ``h`` the backlash dead zone (contact lost for δ < 0, back flank for δ < −b),
``φ_j = rate_j τ(t) + offset_j`` the mesh phase (cycles), ``e_j`` an optional sinusoidal
transmission error, ``k_j`` the stiffness lookup of :mod:`gearml.physics.stiffness_fit`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gearml.physics.gearset import GearSet
from gearml.physics.stiffness_fit import CONTACT_RAMP_CYCLES, StiffnessLookup, lookup_table

MAX_MESH_NNZ = 6


def sensor_frames(gearset: GearSet, sensors: dict) -> tuple[tuple[float, ...], np.ndarray]:
    """The distinct frames of the sensors (nominal speed, rev per input rev, in order of first
    appearance) and each sensor's frame index: a body's translations are turned into the fixed frame
    with the angle of the frame they are written in (a torsional sensor needs none: frame 0)."""
    frames: list[float] = []
    index = np.zeros(len(sensors), dtype=np.int64)
    for s, (body, direction, *_) in enumerate(sensors.values()):
        if direction == "u":
            continue
        rate = float(gearset.frame_rev_per_input_rev(body))
        if rate not in frames:
            frames.append(rate)
        index[s] = frames.index(rate)
    return tuple(frames) or (0.0,), index


@dataclass(frozen=True)
class KinematicParameters:
    """Nominal motion entering the time-varying terms: mesh rates (cycles/s), the sensors' frame rates
    (rev/s, :func:`sensor_frames`), and a sinusoidal speed fluctuation:
    speed = nominal·(1 + amplitude·cos(2π f t + phase))."""

    mesh_rate_hz: np.ndarray
    frame_rate_hz: np.ndarray
    fluctuation_amplitude: float = 0.0
    fluctuation_hz: float = 0.0
    fluctuation_phase_rad: float = 0.0

    def time_params(self) -> np.ndarray:
        return np.array(
            [self.fluctuation_amplitude, self.fluctuation_hz, self.fluctuation_phase_rad], dtype=np.float64
        )

    def kinematic_time(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """τ(t) (s at nominal speed) and dτ/dt."""
        t = np.asarray(t, dtype=float)
        amp, freq, phase = self.fluctuation_amplitude, self.fluctuation_hz, self.fluctuation_phase_rad
        if amp == 0.0 or freq == 0.0:
            return t, np.ones_like(t)
        w = 2.0 * np.pi * freq
        return t + amp / w * (np.sin(w * t + phase) - np.sin(phase)), 1.0 + amp * np.cos(w * t + phase)


@dataclass(frozen=True)
class CompiledModel:
    """One gear set as arrays (SI). ``k_support``/``c_support`` dense (n, n); ``g_idx``/``g_val`` the
    mesh rows (n_mesh, MAX_MESH_NNZ); ``stiffness`` one lookup per mesh. Sensors: ``sensor_xy`` (S, 3)
    DOF indices (x, y and the housing's u for a point of a housing; (u, -1, -1) torsional),
    ``sensor_dir`` direction (rad), ``sensor_lever`` (S, 2) (−p_y, p_x)/R of a housing point;
    ``frame_sensors`` the sensors grouped by frame, frame f's from ``frame_start[f]``."""

    n_dof: int
    inv_mass: np.ndarray
    k_support: np.ndarray
    c_support: np.ndarray
    g_idx: np.ndarray
    g_val: np.ndarray
    stiffness: tuple[StiffnessLookup, ...]
    mesh_offset: np.ndarray
    mesh_mu: np.ndarray
    mesh_backlash: np.ndarray
    mesh_linear: np.ndarray
    mesh_te_amp: np.ndarray
    sensor_xy: np.ndarray
    sensor_dir: np.ndarray
    force: np.ndarray
    sensor_lever: np.ndarray
    frame_start: np.ndarray
    frame_sensors: np.ndarray

    @property
    def n_mesh(self) -> int:
        return len(self.mesh_offset)

    def mesh_rows(self) -> np.ndarray:
        """Dense mesh rows G (n_mesh, n_dof): δ = G q."""
        g = np.zeros((self.n_mesh, self.n_dof))
        for j in range(self.n_mesh):
            np.add.at(g[j], self.g_idx[j], self.g_val[j])
        return g

    def mesh_stiffness_at(self, phase_cycles: np.ndarray) -> np.ndarray:
        """Stiffness (N/m) of every mesh at the given phases (n_mesh,)."""
        return np.array([float(s.at(p)) for s, p in zip(self.stiffness, phase_cycles, strict=True)])


def compile_model(
    gearset: GearSet,
    load_nm: float,
    sensors: dict[str, tuple[str, float | str]],
    mesh_overrides: dict | None = None,
    contact_ramp_cycles: float = CONTACT_RAMP_CYCLES,
) -> CompiledModel:
    """Flatten ``gearset`` at load ``load_nm`` (N·m).

    ``sensors``: name -> (body, direction in the fixed frame, rad; π/2 = y[, (x, y) position on a
    housing body, m]), or (body, "u") for the body's rotational acceleration ü = r·θ̈ (m/s²).
    ``mesh_overrides``: optional per-mesh arrays ``phase_offset_cycles`` replacing the gear set's.
    ``contact_ramp_cycles``: width (mesh cycles) over which each contact change is blended.
    """
    n = gearset.n_dof
    k_s, c_s = gearset.support_matrices()
    g = gearset.mesh_rows()
    n_mesh = len(gearset.meshes)
    g_idx = np.zeros((n_mesh, MAX_MESH_NNZ), dtype=np.int64)
    g_val = np.zeros((n_mesh, MAX_MESH_NNZ), dtype=np.float64)
    for j, mesh in enumerate(gearset.meshes):
        nz = np.flatnonzero(g[j])
        if len(nz) > MAX_MESH_NNZ:
            raise ValueError(f"mesh {mesh.name!r}: more than {MAX_MESH_NNZ} DOFs in its deflection")
        g_idx[j, : len(nz)] = nz
        g_val[j, : len(nz)] = g[j, nz]
    offsets = np.array([m.phase_offset_cycles for m in gearset.meshes], dtype=np.float64)
    if mesh_overrides and "phase_offset_cycles" in mesh_overrides:
        offsets = np.asarray(mesh_overrides["phase_offset_cycles"], dtype=np.float64)
        if offsets.shape != (n_mesh,):
            raise ValueError(f"phase_offset_cycles must have shape ({n_mesh},), got {offsets.shape}")
    sensor_xy = np.full((len(sensors), 3), -1, dtype=np.int64)
    sensor_dir = np.zeros(len(sensors), dtype=np.float64)
    lever = np.zeros((len(sensors), 2), dtype=np.float64)
    for s, (body, direction, *position) in enumerate(sensors.values()):
        if direction == "u":
            sensor_xy[s, 0] = gearset.dof(body, "u")
            continue
        sensor_xy[s, :2] = (gearset.dof(body, "x"), gearset.dof(body, "y"))
        sensor_dir[s] = direction
        if position and position[0] is not None:
            px, py = position[0]
            radius = gearset.body(body).radius_m
            sensor_xy[s, 2] = gearset.dof(body, "u")
            lever[s] = (-py / radius, px / radius)
    frames, frame_of = sensor_frames(gearset, sensors)
    order = np.argsort(frame_of, kind="stable")
    start = np.searchsorted(frame_of[order], np.arange(len(frames) + 1))
    return CompiledModel(
        n_dof=n,
        inv_mass=1.0 / gearset.mass_vector(),
        k_support=np.ascontiguousarray(k_s, dtype=np.float64),
        c_support=np.ascontiguousarray(c_s, dtype=np.float64),
        g_idx=g_idx,
        g_val=g_val,
        stiffness=tuple(lookup_table(m.stiffness, contact_ramp_cycles) for m in gearset.meshes),
        mesh_offset=offsets,
        mesh_mu=np.array([m.damping_coefficient_s for m in gearset.meshes], dtype=np.float64),
        mesh_backlash=np.array(
            [np.inf if m.backlash_m is None else m.backlash_m for m in gearset.meshes], dtype=np.float64
        ),
        mesh_linear=np.array([m.backlash_m is None for m in gearset.meshes], dtype=np.bool_),
        mesh_te_amp=np.array([m.transmission_error_m for m in gearset.meshes], dtype=np.float64),
        sensor_xy=sensor_xy,
        sensor_dir=sensor_dir,
        force=gearset.load_vector(load_nm),
        sensor_lever=lever,
        frame_start=start.astype(np.uint64),
        frame_sensors=order.astype(np.uint64),
    )


def initial_state(model: CompiledModel, kin: KinematicParameters) -> tuple[np.ndarray, np.ndarray]:
    """Static equilibrium (linear, stiffness frozen at t = 0) as the initial displacement, zero velocity."""
    g = model.mesh_rows()
    k = model.k_support + (g.T * model.mesh_stiffness_at(model.mesh_offset)) @ g
    return np.linalg.solve(k, model.force), np.zeros(model.n_dof)


BATCH_FIELDS = (
    "inv_mass",  # (n, B)
    "lin_indptr",  # (n + 1,)   CSR pattern of K_s and C_s (union over the batch)
    "lin_indices",  # (nnz,)
    "lin_k",  # (nnz, B)
    "lin_c",  # (nnz, B)
    "g_idx",  # (m, MAX_MESH_NNZ)
    "g_val",  # (m, MAX_MESH_NNZ, B)
    "tab_coef",  # (rows, 4)   all lookups of the batch, concatenated
    "tab_start",  # (m, B)
    "tab_n",  # (m, B)
    "tab_inv_period",  # (m, B)
    "mesh_rate",  # (m, B)
    "mesh_offset",  # (m, B)
    "mesh_mu",  # (m, B)
    "mesh_backlash",  # (m, B)
    "mesh_linear",  # (m,)
    "mesh_te_amp",  # (m, B)
    "force",  # (n, B)
    "time_params",  # (3, B)   fluctuation amplitude, frequency (Hz), phase (rad)
    "sensor_xy",  # (S, 3)
    "sensor_cos",  # (S,)
    "sensor_sin",  # (S,)
    "sensor_lever",  # (S, 2)
    "frame_rate",  # (F, B)    the sensors' frame rates (rev/s)
    "frame_start",  # (F + 1,)
    "frame_sensors",  # (S,)
)
"""Order of the arrays in the tuple the kernels take (:func:`pack_batch`); B = recordings in the batch.
Arrays with a batch index are stored flat (C order, the batch index last: element ``(r, b)`` at
``r * B + b``) so the kernels index them with one unsigned offset; indices are unsigned (uint64)."""


def pack_batch(models: list[CompiledModel], kins: list[KinematicParameters]) -> tuple:
    """The recordings of a batch as one tuple of arrays (:data:`BATCH_FIELDS`), the batch index last.

    The recordings must share their topology (DOFs, mesh rows' DOFs, linear meshes, sensors); values
    (masses, supports, stiffness tables, speeds, phases, loads) may differ.
    """
    if not models or len(models) != len(kins):
        raise ValueError("pack_batch needs one KinematicParameters per model and at least one model")
    first = models[0]
    for m in models[1:]:
        same = (
            m.n_dof == first.n_dof
            and np.array_equal(m.g_idx, first.g_idx)
            and np.array_equal(m.mesh_linear, first.mesh_linear)
            and np.array_equal(m.sensor_xy, first.sensor_xy)
            and np.array_equal(m.sensor_dir, first.sensor_dir)
            and np.array_equal(m.sensor_lever, first.sensor_lever)
            and np.array_equal(m.frame_start, first.frame_start)
            and np.array_equal(m.frame_sensors, first.frame_sensors)
        )
        if not same:
            raise ValueError(
                "pack_batch: the recordings of a batch must share the gear-set topology and sensors"
            )
    n, n_mesh = first.n_dof, first.n_mesh
    pattern = np.zeros((n, n), dtype=bool)
    for m in models:
        pattern |= (m.k_support != 0) | (m.c_support != 0)
    rows, cols = np.nonzero(pattern)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, rows + 1, 1)
    indptr = np.cumsum(indptr)

    def stack(values, dtype=np.float64):
        return np.ascontiguousarray(np.stack(values, axis=-1), dtype=dtype).ravel()

    tables = []
    start = np.zeros((n_mesh, len(models)), np.uint64)
    tab_n = np.zeros((n_mesh, len(models)), np.uint64)
    inv_period = np.zeros((n_mesh, len(models)))
    row = 0
    seen: dict[int, int] = {}
    for b, m in enumerate(models):
        for j, lookup in enumerate(m.stiffness):
            if id(lookup) not in seen:  # identical lookups (same table) are stored once
                seen[id(lookup)] = row
                tables.append(lookup.coef)
                row += lookup.n_intervals
            start[j, b] = seen[id(lookup)]
            tab_n[j, b] = lookup.n_intervals
            inv_period[j, b] = 1.0 / lookup.period_cycles
    return (
        stack([m.inv_mass for m in models]),
        indptr.astype(np.uint64),  # unsigned indices: no negative-index wraparound in the kernels
        cols.astype(np.uint64),
        stack([m.k_support[rows, cols] for m in models]),
        stack([m.c_support[rows, cols] for m in models]),
        np.ascontiguousarray(first.g_idx, dtype=np.uint64),
        stack([m.g_val for m in models]),
        np.ascontiguousarray(np.concatenate(tables), dtype=np.float64),
        start.ravel(),
        tab_n.ravel(),
        inv_period.ravel(),
        stack([np.asarray(k.mesh_rate_hz, dtype=np.float64) for k in kins]),
        stack([m.mesh_offset for m in models]),
        stack([m.mesh_mu for m in models]),
        stack([m.mesh_backlash for m in models]),
        np.ascontiguousarray(first.mesh_linear),
        stack([m.mesh_te_amp for m in models]),
        stack([m.force for m in models]),
        stack([k.time_params() for k in kins]),
        np.ascontiguousarray(first.sensor_xy),
        np.cos(first.sensor_dir),
        np.sin(first.sensor_dir),
        np.ascontiguousarray(first.sensor_lever),
        stack([np.asarray(k.frame_rate_hz, dtype=np.float64) for k in kins]),
        np.ascontiguousarray(first.frame_start),
        np.ascontiguousarray(first.frame_sensors),
    )
