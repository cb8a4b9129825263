"""Classical gear indicators on the time-synchronous average (Lebold et al. 2000; Samuel & Pines 2005).

All rest on the time-synchronous average (TSA) of a record over revolutions of the rotation the gear
follows (``GearSpec.rotation_frequency_hz``, or a sampled angle), resampled to ``samples_per_rev``
points per revolution, so FFT bin k of the TSA is order k of that rotation. The signal processing
(TSA, regular / residual / difference signals, envelope) is ``gearml.signals.tsa``; this module
computes the indicators on it. With Z the mesh order (tooth count of the gear) and the sideband
spacing q (fault frequency / rotation frequency):

- regular signal: shaft orders 1..``shaft_orders`` and mesh harmonics h·Z (h = 1..``n_harmonics``);
- residual r = TSA − mean − regular;
- difference d = residual − sidebands h·Z ± m·q (m = 1..``n_sidebands``);
- FM0 = peak-to-peak(TSA) / Σ_h A(h·Z);  FM4, M6A, M8A = normalised 4th/6th/8th moments of d;
- NA4 = N Σ(r − r̄)⁴ / [(1/M) Σ_{j≤M} Σ_i (r_ij − r̄_j)²]², M records of the run so far
  (stateful: ``RunHistory``); NA4* uses a fixed variance, the healthy run's, instead;
- NB4: as NA4 on the envelope of the TSA band-passed around the mesh fundamental (Z ± Z/2);
- energy ratio = RMS(d) / RMS(regular);
- sideband level = Σ_h Σ_m [A(h·Z − m·q) + A(h·Z + m·q)] / Σ_h A(h·Z)  (dimensionless);
- sideband level factor = [A(Z − q) + A(Z + q)] / σ(TSA).

A(·) is the one-sided amplitude of the TSA at an order.

Degenerate records: every indicator here is a ratio of the TSA's AC content, so on a constant
record (σ = 0, the same test as ``paper_indicators``) or an all-zero one all of them are
undefined: they are NaN and a ``FeatureWarning`` names the records (never inf, never a finite 0).
Records with NaN/inf raise ``ValueError`` naming them.

Any gear of a ``gearml.physics.gearbox.Gearbox``: ``GearSpec.from_gearbox(gearbox, gear, speed_rpm)``
(TSA over the gear's own rotation, relative to the carrier for planetary gears; sideband spacing its
local-fault order), and :func:`gear_indicators` for several gears of a gearbox at once, at a given
input speed (one per record allowed) or from the input shaft's angle θ(t) (a tachometer).
``GearSpec.paper_sun2(speed_rpm)`` is the paper's cracked sun gear s2 (``paper_gearbox()``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from gearml.errors import InputError, is_expected
from gearml.signals import tsa as _tsa
from gearml.signals.order_tracking import default_samples_per_rev
from gearml.signals.tsa import TSAComponents

from .indicators import _warn_bad, check_records, degenerate_records

__all__ = [
    "CLASSICAL_FEATURES",
    "STATELESS_CLASSICAL_FEATURES",
    "GearSpec",
    "TSAComponents",
    "time_synchronous_average",
    "tsa_components",
    "classical_indicators",
    "gear_indicators",
    "normalised_moment",
    "RunHistory",
]

CLASSICAL_FEATURES = (
    "fm0",
    "fm4",
    "m6a",
    "m8a",
    "na4",
    "na4_star",
    "nb4",
    "energy_ratio",
    "sideband_level",
    "sideband_level_factor",
)
# What a stateless transformer may compute per record (NA4/NB4 need the run's history; their
# normalised forms use the healthy variance learnt at fit).
STATELESS_CLASSICAL_FEATURES = (
    "fm0",
    "fm4",
    "m6a",
    "m8a",
    "na4_star",
    "nb4_star",
    "energy_ratio",
    "sideband_level",
    "sideband_level_factor",
)


@dataclass(frozen=True)
class GearSpec:
    """Where the gear's lines are, in orders of the synchronising shaft.

    rotation_frequency_hz: rotation frequency of the shaft the TSA synchronises to (Hz; for a
        planetary sun gear seen from the carrier: |f_sun − f_carrier|).
    mesh_order: mesh frequency / rotation frequency (the tooth count; integer).
    sideband_order: sideband spacing in orders, fault frequency / rotation frequency (integer, 1
        for a local fault on a fixed-axis gear, the planet count for a planetary sun gear).
    """

    rotation_frequency_hz: float
    mesh_order: int
    sideband_order: int = 1
    n_harmonics: int = 3
    n_sidebands: int = 1
    shaft_orders: int = 1
    samples_per_rev: int | None = None

    def __post_init__(self):
        if not (np.isfinite(self.rotation_frequency_hz) and self.rotation_frequency_hz > 0):
            raise InputError(f"rotation_frequency_hz must be > 0, got {self.rotation_frequency_hz!r}")
        for name in ("mesh_order", "sideband_order", "n_harmonics", "n_sidebands"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise InputError(f"{name} must be a positive integer, got {v!r}")
        if int(self.shaft_orders) != self.shaft_orders or self.shaft_orders < 0:
            raise InputError(f"shaft_orders must be a non-negative integer, got {self.shaft_orders!r}")

    @property
    def mesh_frequency_hz(self) -> float:
        return self.mesh_order * self.rotation_frequency_hz

    @property
    def fault_frequency_hz(self) -> float:
        return self.sideband_order * self.rotation_frequency_hz

    @classmethod
    def from_frequencies(
        cls,
        mesh_frequency_hz: float,
        rotation_frequency_hz: float,
        fault_frequency_hz: float | None = None,
        **kwargs,
    ) -> GearSpec:
        """From frequencies in Hz; the orders must come out integer (within 1e-6)."""

        def order(f, name):
            o = f / rotation_frequency_hz
            if abs(o - round(o)) > 1e-6 * max(1.0, o) or round(o) < 1:
                raise InputError(f"{name} / rotation_frequency_hz = {o:.6g} is not a positive integer order")
            return int(round(o))

        fault = rotation_frequency_hz if fault_frequency_hz is None else fault_frequency_hz
        return cls(
            rotation_frequency_hz,
            order(mesh_frequency_hz, "mesh_frequency_hz"),
            order(fault, "fault_frequency_hz"),
            **kwargs,
        )

    @classmethod
    def sun_of_stage(cls, stage_kinematics, **kwargs) -> GearSpec:
        """Sun gear of a solved planetary stage (``gearml.physics.kinematics.StageKinematics``):
        TSA over the sun's rotation relative to the carrier, mesh order Z_sun, sidebands at the
        sun local-fault frequency N |f_s - f_c| (order N)."""
        st = stage_kinematics.stage
        return cls(
            abs(stage_kinematics.sun_relative_speed_hz), int(st.sun_teeth), int(st.n_planets), **kwargs
        )

    @classmethod
    def from_gearbox(cls, gearbox, gear: str, speed_rpm: float, **kwargs) -> GearSpec:
        """Gear ``gear`` of a ``gearml.physics.gearbox.Gearbox`` at input speed ``speed_rpm``
        (checked against the gearbox's range): TSA over its rotation (relative to the carrier for
        planetary gears), mesh order = its teeth, sideband order = its local-fault order over that."""
        lines = gearbox.gear_lines
        if gear not in lines:
            raise InputError(f"gearbox {gearbox.name!r} has no gear {gear!r}; gears are {list(lines)}")
        g = lines[gear]
        speed_hz = float(gearbox.check_speed(speed_rpm)) / 60.0
        return cls(g.sync_order * speed_hz, g.teeth, g.sideband_order, **kwargs)

    @classmethod
    def paper_sun2(cls, speed_rpm: float = 700.0, **kwargs) -> GearSpec:
        """The paper's cracked sun gear s2 at a drive (sun-1, input) speed (``paper_gearbox()``,
        gear ``stage2_sun``; at 700 rpm: mesh 182 Hz, fault 18.2 Hz, TSA over the sun-2 turn relative
        to the carrier)."""
        from gearml.physics.gearbox import paper_gearbox

        return cls.from_gearbox(paper_gearbox(), "stage2_sun", float(speed_rpm), **kwargs)


def _samples_per_rev(fs_hz: float, spec: GearSpec) -> int:
    return spec.samples_per_rev or default_samples_per_rev(fs_hz, spec.rotation_frequency_hz)


def time_synchronous_average(X, fs_hz: float, spec: GearSpec, *, angle_rev=None, speed_hz=None) -> np.ndarray:
    """TSA of each record: (n_records, samples_per_rev), averaged over the whole revolutions.

    ``gearml.signals.tsa.time_synchronous_average`` over the rotation of ``spec``: at the constant
    ``spec.rotation_frequency_hz`` by default, at ``speed_hz`` (one per record) or along the sampled
    angle ``angle_rev`` (revolutions of that rotation). ``samples_per_rev`` default: next power of
    two above fs / f_rot.
    """
    X = check_records(X)
    if angle_rev is None and speed_hz is None:
        speed_hz = spec.rotation_frequency_hz
    return _tsa.time_synchronous_average(
        X, fs_hz, speed_hz=speed_hz, angle_rev=angle_rev, samples_per_rev=_samples_per_rev(fs_hz, spec)
    )


def tsa_components(tsa: np.ndarray, spec: GearSpec) -> TSAComponents:
    """Regular, residual, difference and envelope signals of TSAs, and line amplitudes
    (``gearml.signals.tsa.tsa_components`` with the orders of ``spec``)."""
    return _tsa.tsa_components(
        tsa,
        spec.mesh_order,
        sideband_order=spec.sideband_order,
        n_harmonics=spec.n_harmonics,
        n_sidebands=spec.n_sidebands,
        shaft_orders=spec.shaft_orders,
    )


def normalised_moment(x: np.ndarray, k: int) -> np.ndarray:
    """N^(k/2−1) Σ(x−x̄)^k / (Σ(x−x̄)²)^(k/2) per row (FM4 for k=4, M6A k=6, M8A k=8)."""
    c = x - x.mean(axis=1, keepdims=True)
    c2 = (c * c).mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(c2 > 0, (c**k).mean(axis=1) / c2 ** (k / 2), np.nan)


def _sum_sq(x):
    c = x - x.mean(axis=1, keepdims=True)
    return (c * c).mean(axis=1)


class RunHistory:
    """The run's history for NA4 and NB4: mean residual (envelope) variance of records so far.

    ``update(components)`` takes the next records of the run in time order and returns their NA4
    and NB4 (each normalised by the average variance of all records up to and including itself).
    """

    def __init__(self):
        self.reset()

    def reset(self):
        self.n_records = 0
        self._residual_var_sum = 0.0
        self._envelope_var_sum = 0.0

    def update(self, comps: TSAComponents) -> tuple[np.ndarray, np.ndarray]:
        rv, ev = _sum_sq(comps.residual), _sum_sq(comps.envelope)
        counts = self.n_records + np.arange(1, len(rv) + 1)
        r_mean = (self._residual_var_sum + np.cumsum(rv)) / counts
        e_mean = (self._envelope_var_sum + np.cumsum(ev)) / counts
        self.n_records = int(counts[-1]) if len(rv) else self.n_records
        self._residual_var_sum += float(rv.sum())
        self._envelope_var_sum += float(ev.sum())
        return _fourth(comps.residual, r_mean), _fourth(comps.envelope, e_mean)


def _fourth(x, var):
    c = x - x.mean(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(var > 0, (c**4).mean(axis=1) / np.asarray(var) ** 2, np.nan)


def tsa_variances(comps: TSAComponents) -> tuple[float, float]:
    """Mean residual and envelope variance over a batch (of healthy records: what normalises NA4*/NB4*)."""
    return float(_sum_sq(comps.residual).mean()), float(_sum_sq(comps.envelope).mean())


def classical_indicators(
    X,
    fs_hz: float,
    spec: GearSpec,
    *,
    features=STATELESS_CLASSICAL_FEATURES,
    history: RunHistory | None = None,
    healthy_variances: tuple[float, float] | None = None,
    record_offset: int = 0,
    angle_rev=None,
    speed_hz=None,
) -> np.ndarray:
    """Classical indicators of each record: (n_records, len(features)).

    X records in time order when ``na4``/``nb4`` are asked for (``history`` carries the run over
    calls; a fresh one is used otherwise). ``healthy_variances`` = (residual variance, envelope variance)
    for ``na4_star``/``nb4_star``; default: the batch's own mean (the batch as the reference run).
    Constant and all-zero records get NaN for every indicator and a ``FeatureWarning`` naming
    them (indices plus ``record_offset``). ``angle_rev`` / ``speed_hz``: the rotation's sampled angle
    or per-record speed instead of ``spec.rotation_frequency_hz`` (see ``time_synchronous_average``).
    """
    features = tuple(features)
    allowed = set(CLASSICAL_FEATURES) | set(STATELESS_CLASSICAL_FEATURES)
    unknown = [f for f in features if f not in allowed]
    if unknown:
        raise InputError(f"unknown classical feature(s) {unknown}; allowed: {sorted(allowed)}")
    X = check_records(X)
    if not np.isfinite(X).all():
        rows = np.flatnonzero(~np.isfinite(X).all(axis=1))
        raise InputError(f"X contains NaN or inf in record(s) {rows[:10].tolist()}")
    comps = tsa_components(
        time_synchronous_average(X, fs_hz, spec, angle_rev=angle_rev, speed_hz=speed_hz), spec
    )
    res: dict[str, np.ndarray] = {}
    with np.errstate(divide="ignore", invalid="ignore"):
        mesh_sum = comps.mesh_amplitudes.sum(axis=1)
        res["fm0"] = np.where(mesh_sum > 0, np.ptp(comps.tsa, axis=1) / mesh_sum, np.nan)
        res["fm4"] = normalised_moment(comps.difference, 4)
        res["m6a"] = normalised_moment(comps.difference, 6)
        res["m8a"] = normalised_moment(comps.difference, 8)
        rms_reg = np.sqrt((comps.regular**2).mean(axis=1))
        rms_d = np.sqrt((comps.difference**2).mean(axis=1))
        res["energy_ratio"] = np.where(rms_reg > 0, rms_d / rms_reg, np.nan)
        res["sideband_level"] = np.where(
            mesh_sum > 0, comps.sideband_amplitudes.sum(axis=(1, 2)) / mesh_sum, np.nan
        )
        ns = comps.n_sidebands
        first = comps.sideband_amplitudes[:, 0, ns - 1] + comps.sideband_amplitudes[:, 0, ns]
        sd = comps.tsa.std(axis=1)
        res["sideband_level_factor"] = np.where(sd > 0, first / sd, np.nan)
    if "na4" in features or "nb4" in features:
        res["na4"], res["nb4"] = (history or RunHistory()).update(comps)
    if "na4_star" in features or "nb4_star" in features:
        rv, ev = healthy_variances if healthy_variances is not None else tsa_variances(comps)
        res["na4_star"] = _fourth(comps.residual, rv)
        res["nb4_star"] = _fourth(comps.envelope, ev)
    out = np.column_stack([res[f] for f in features]) if features else np.empty((len(X), 0))
    constant, zero = degenerate_records(X.std(axis=1), np.abs(X).max(axis=1))
    if constant.any():
        out[constant] = np.nan
        undefined = set(CLASSICAL_FEATURES) | set(STATELESS_CLASSICAL_FEATURES)
        bad = {
            "constant": [np.flatnonzero(constant & ~zero) + record_offset],
            "zero": [np.flatnonzero(zero) + record_offset],
        }
        _warn_bad(bad, features, undefined_on={"constant": undefined, "zero": undefined})
    return out


def gear_indicators(
    X,
    fs_hz: float,
    gearbox,
    gears=None,
    *,
    speed_rpm=None,
    angle_rev=None,
    features=STATELESS_CLASSICAL_FEATURES,
    healthy_variances: dict | None = None,
    **spec_options,
) -> pd.DataFrame:
    """Classical indicators of several gears of a ``Gearbox``: columns ``<gear>__<indicator>``.

    X: records (n_records, n_samples) of one channel; ``gears``: gear names (default: every gear
    of the gearbox); the input shaft's speed ``speed_rpm`` (scalar or one per record, checked
    against the gearbox's range) or its angle ``angle_rev`` (revolutions at every sample, e.g.
    ``gearml.signals.shaft_angle_from_tachometer``); each gear's TSA follows its own rotation
    (sync order × the input's). ``healthy_variances``: gear -> (residual, envelope variance) for
    NA4*/NB4* (default: the batch's own); ``spec_options``: ``GearSpec`` fields (n_harmonics, ...).
    """
    lines = gearbox.gear_lines
    gears = list(lines) if gears is None else list(gears)
    unknown = [g for g in gears if g not in lines]
    if unknown:
        raise InputError(f"gearbox {gearbox.name!r} has no gear(s) {unknown}; gears are {list(lines)}")
    if (speed_rpm is None) == (angle_rev is None):
        raise InputError("give exactly one of speed_rpm (input shaft) and angle_rev (input shaft angle)")
    X = check_records(X)
    if speed_rpm is not None:
        speed_hz = np.broadcast_to(gearbox.check_speed(speed_rpm), (len(X),)) / 60.0
        nominal_hz = float(speed_hz.mean())
    else:
        angle_rev = np.asarray(angle_rev, dtype=float)
        a2 = np.atleast_2d(angle_rev)
        nominal_hz = float(np.mean(a2[:, -1] - a2[:, 0]) / (a2.shape[1] - 1) * fs_hz)
        gearbox.check_speed(60.0 * nominal_hz)
    cols = {}
    for g in gears:
        gl = lines[g]
        spec = GearSpec(gl.sync_order * nominal_hz, gl.teeth, gl.sideband_order, **spec_options)
        kw = (
            {"speed_hz": gl.sync_order * speed_hz}
            if speed_rpm is not None
            else {"angle_rev": gl.sync_order * angle_rev}
        )
        try:
            vals = classical_indicators(
                X, fs_hz, spec, features=features, healthy_variances=(healthy_variances or {}).get(g), **kw
            )
        except ValueError as exc:  # naming the gear: a gear turning less than once a record, ...
            if not is_expected(exc):
                raise
            raise InputError(f"gear {g!r}: {exc}") from None
        cols.update({f"{g}__{f}": vals[:, i] for i, f in enumerate(features)})
    return pd.DataFrame(cols)
