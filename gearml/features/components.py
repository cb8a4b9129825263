"""Signatures of every component of a gearbox at its own orders: pure functions over one channel's records.

Given the input shaft's angle θ(t) of every sample (revolutions: from the tachometer, or from a mesh
line's phase, :func:`gearml.signals.synchronous.line_angle`) and a ``gearml.physics.gearbox.Gearbox``,
:func:`component_signatures` describes each gear, turning shaft and bearing of the gearbox, and the
machine as a whole, by positive dimensionless signatures named ``<component>__<signature>`` (the
feature union adds the channel: ``<channel>__<component>__<signature>``). :func:`signature_plan` says
which components get which (a rotation turning fewer than ``min_revolutions`` times in a record at the
slowest speed gets no time-synchronous average, so its gears and shaft get none of their TSA
signatures); :data:`SIGNATURE_GROUPS` says to which family each belongs.

**Rotations.** One TSA per distinct rotation (a gear's ``sync_order``: its shaft, or relative to the
carrier for planetary gears; a shaft's speed ratio), at 2^⌈log2(2.5 · 6.5 · top)⌉ points per turn,
top = the highest mesh order synchronous with the rotation (in its own orders), holding orders below
0.45 × that (:func:`gearml.signals.synchronous.synchronous_averages`). *Isolation*: orders of a TSA
synchronous with a faster rotation of the machine (integer multiples of r'/r, e.g. input-shaft content
in the output shaft's TSA) belong to that rotation's components and are removed first, unless they
are mesh harmonics of this rotation.

**Gear** g (Z teeth = its mesh order in its own orders, q its sideband spacing, H = 3 harmonics inside
the band, A(k) the amplitude of order k of the isolated TSA t, var(t) = Σ_k A(k)²/2):

| signature | family | definition |
| --- | --- | --- |
| ``mesh`` | lines | Σ_h A(hZ)² / var(t) |
| ``low`` | lines | Σ_{k≤3} A(kq)² / var(t) |
| ``sb`` | modulation | Σ_{h≤H} Σ_{m≤2} A(hZ ± mq)² / Σ_{h≤H} A(hZ)² |
| ``sb_all`` | modulation | the same over every mesh harmonic in the band |
| ``am<h>``, ``fm<h>`` | modulation | band hZ ± w demodulated: std(\\|a\\|)/mean(\\|a\\|), std(phase) |
| ``er`` | local | rms(d) / rms(mesh harmonics) |
| ``na4``, ``fm4``, ``m6a``, ``crest`` | local | kurtosis of r; kurtosis, 6th moment, crest factor of d |

(w = min(Z/2, half the distance to the nearest line of another synchronous mesh); phases in rad)

with the regular signal = shaft orders 1-2 and every synchronous mesh harmonic, r = t − mean − regular,
d = r − the sidebands hZ ± mq (m ≤ 2).

**Shaft**: ``sync`` = var(TSA)/var(x), ``o1``, ``o2`` = A(k)²/var(x). **Bearing**: the squared envelope
of the band above the mesh harmonics [4 · highest mesh order · f_in, 0.95 fs/2] (the upper half of
that when narrower), order-tracked to the input shaft: ``bpfo``, ``bpfi``, ``bsf``, ``bsf2`` (2·BSF),
``ftf`` = peak within ± 1 bin / the median over orders 0.5 to 1.2 × the highest fault order.
**Machine**: ``rms``, ``kurt`` (kurtosis), ``crest`` of the record; ``hf`` = rms of the envelope band
/ rms; ``env_kurt`` = kurtosis of that band's envelope.

Cost: about 12 ms per record of 1 s at 66,667 Hz (the PHM 2009 gearbox: 3 rotations, 4 gears, 3
bearings), 1 ms at 5120 Hz (the paper's planetary set).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft

from gearml.errors import InputError
from gearml.signals.order_tracking import order_spectrum
from gearml.signals.synchronous import (
    MAX_ORDER_FRACTION,
    angle_domain,
    fast_length,
    line_angle,
    line_prominence,
    synchronous_averages,
    whole_revolutions,
)

__all__ = [
    "GEAR_SIGNATURES",
    "MACHINE",
    "RAISED_BY_DAMAGE",
    "SIGNATURE_GROUPS",
    "SignaturePlan",
    "component_signatures",
    "inseparable_groups",
    "signature_plan",
    "speed_scale",
    "tracked_angle",
    "tracking_line",
]

#: The machine as a whole: the component name of the machine-level signatures (reserved).
MACHINE = "machine"
H = 3
M_SIDEBANDS = 2
TSA_HARMONICS = 6.5
BEARING_BAND_HARMONICS = 4.0
GEAR_SIGNATURES = ("mesh", "low", "sb", "sb_all", "er", "na4", "fm4", "m6a", "crest") + tuple(
    f"{k}{h}" for h in range(1, H + 1) for k in ("am", "fm")
)
SHAFT_SIGNATURES = ("sync", "o1", "o2")
BEARING_SIGNATURES = ("bpfo", "bpfi", "bsf", "bsf2", "ftf")
MACHINE_SIGNATURES = ("rms", "kurt", "crest", "hf", "env_kurt")
#: (component kind, signature) -> family: what the damage index and the report group by.
SIGNATURE_GROUPS: dict[tuple[str, str], str] = {
    **{("gear", s): "lines" for s in ("mesh", "low")},
    **{
        ("gear", s): "modulation"
        for s in ("sb", "sb_all") + tuple(f"{k}{h}" for h in range(1, H + 1) for k in ("am", "fm"))
    },
    **{("gear", s): "local" for s in ("er", "na4", "fm4", "m6a", "crest")},
    **{("shaft", s): "shaft" for s in SHAFT_SIGNATURES},
    **{("bearing", s): "bearing" for s in BEARING_SIGNATURES},
    **{("machine", s): "machine_stats" for s in ("rms", "kurt", "crest", "env_kurt")},
    ("machine", "hf"): "machine_hf",
}
#: Signatures a local tooth or bearing fault can only raise (the damage index clips their drops).
RAISED_BY_DAMAGE: frozenset[tuple[str, str]] = frozenset(
    [k for k, g in SIGNATURE_GROUPS.items() if g in ("local", "modulation", "bearing")]
    + [("machine", "kurt"), ("machine", "crest"), ("machine", "env_kurt")]
)


def _pow2(x: float) -> int:
    return int(2 ** math.ceil(math.log2(max(x, 64.0))))


def _integer(x: float) -> bool:
    return abs(x - round(x)) < 1e-6 and round(x) >= 1


@dataclass(frozen=True)
class Rotation:
    """One time-synchronous average: ``ratio`` turns per input revolution, ``samples_per_rev``, the gears
    and shafts it describes."""

    ratio: float
    samples_per_rev: int
    gears: tuple[str, ...]
    shafts: tuple[str, ...]


@dataclass(frozen=True)
class SignaturePlan:
    """Which components of a gearbox get which signatures (:func:`signature_plan`)."""

    gearbox: object
    rotations: tuple[Rotation, ...]
    shafts: dict  # turning shaft -> |speed ratio|
    all_ratios: tuple[float, ...]  # every rotation of the machine, TSA or not (isolation)

    def names(self) -> list[str]:
        """``<component>__<signature>`` of every signature, in output order."""
        out = []
        for rot in self.rotations:
            for g in rot.gears:
                out += [f"{g}__{s}" for s in self.gear_signatures(g, rot)]
            out += [f"{s}__{k}" for s in rot.shafts for k in SHAFT_SIGNATURES]
        out += [f"{b}__{k}" for b in self.gearbox.bearing_orders for k in BEARING_SIGNATURES]
        out += [f"{MACHINE}__{k}" for k in MACHINE_SIGNATURES]
        return out

    def kinds(self) -> dict[str, str]:
        """Component name -> ``"gear"``, ``"shaft"``, ``"bearing"`` or ``"machine"``."""
        out = {g: "gear" for rot in self.rotations for g in rot.gears}
        out.update({s: "shaft" for rot in self.rotations for s in rot.shafts})
        out.update({b: "bearing" for b in self.gearbox.bearing_orders})
        out[MACHINE] = "machine"
        return out

    def gear_signatures(self, gear: str, rot: Rotation) -> list[str]:
        """The gear's signatures (its AM/FM only for the harmonics whose band fits in the TSA)."""
        z, _ = self._teeth(gear)
        band = MAX_ORDER_FRACTION * rot.samples_per_rev
        half = self._half_band(gear, rot)
        keep = [h for h in range(1, H + 1) if h * z + half < band]
        return [s for s in GEAR_SIGNATURES[:9]] + [f"{k}{h}" for h in keep for k in ("am", "fm")]

    def _teeth(self, gear: str) -> tuple[int, int]:
        lines = self.gearbox.gear_lines[gear]
        return int(lines.teeth), int(lines.sideband_order)

    def synchronous_meshes(self, ratio: float) -> dict[str, int]:
        """Mesh name -> its order in this rotation's orders, for the meshes synchronous with it."""
        out = {}
        for name, order in self.gearbox.mesh_orders.items():
            o = order / ratio
            if _integer(o):
                out[name] = int(round(o))
        return out

    def _half_band(self, gear: str, rot: Rotation) -> int:
        z, _ = self._teeth(gear)
        own = self.gearbox.gear_lines[gear].mesh
        band = MAX_ORDER_FRACTION * rot.samples_per_rev
        others = {
            m * j
            for name, m in self.synchronous_meshes(rot.ratio).items()
            if name != own
            for j in range(1, int(band // m) + 2)
        }
        half = max(1, z // 2)
        for h in range(1, H + 1):
            near = [abs(o - h * z) for o in others if o != h * z]
            if near:
                d = min(near)
                half = min(half, max(1, (d - 1) // 2) if d > 1 else 1)
        return half


def signature_plan(
    gearbox, *, slowest_hz: float, record_s: float, min_revolutions: float = 4.0
) -> SignaturePlan:
    """The rotations of ``gearbox`` (a ``Gearbox``) that turn at least ``min_revolutions`` times in a
    record of ``record_s`` seconds at the input speed ``slowest_hz``, with their gears and shafts."""
    groups: dict[float, tuple[list[str], list[str]]] = {}
    for name, lines in gearbox.gear_lines.items():
        if lines.sync_order > 0:
            groups.setdefault(round(lines.sync_order, 9), ([], []))[0].append(name)
    shafts = {s: abs(o) for s, o in gearbox.shaft_orders.items() if abs(o) > 1e-9}
    for s, o in shafts.items():
        groups.setdefault(round(o, 9), ([], []))[1].append(s)
    rotations = []
    for ratio in sorted(groups, reverse=True):
        gears, shaft_names = groups[ratio]
        if ratio * slowest_hz * record_s < min_revolutions:
            continue
        tops = [gearbox.gear_lines[g].teeth for g in gears]
        tops += [round(o / ratio) for o in gearbox.mesh_orders.values() if _integer(o / ratio)]
        spr = _pow2(2.5 * TSA_HARMONICS * max(tops, default=8))
        rotations.append(Rotation(ratio, spr, tuple(gears), tuple(shaft_names)))
    return SignaturePlan(gearbox, tuple(rotations), shafts, tuple(sorted(groups)))


def inseparable_groups(gearbox) -> dict[str, str]:
    """Gear name -> group name for gears on one rotation whose mesh orders are multiples of one another:
    their lines coincide in the rotation's TSA, so order analysis cannot tell them apart (the PHM 2009
    idler's 96T and 48T: meshes at 32 and 16 input orders)."""
    lines = gearbox.gear_lines
    out: dict[str, set[str]] = {}
    for a, la in lines.items():
        for b, lb in lines.items():
            if a < b and abs(la.sync_order - lb.sync_order) < 1e-9:
                big, small = max(la.teeth, lb.teeth), min(la.teeth, lb.teeth)
                if big % small == 0:
                    group = out.get(a, {a}) | out.get(b, {b})
                    for g in group:
                        out[g] = group
    return {g: "/".join(sorted(group)) for g, group in out.items()}


#: Mesh harmonics a line-phase angle may track (no tachometer).
TRACKED_HARMONICS = 39


def speed_scale(blocks, fs_hz: float, speed_hz, gearbox, search: float = 0.25) -> float:
    """How much faster the shaft turns than the nominal ``speed_hz`` says (a speed read from a file name,
    an undocumented sampling rate): the scale s in [1/(1 + search), 1 + search] that puts the gearbox's
    mesh harmonics (orders h·m, h ≤ 10) on the most prominent lines of the records' mean spectrum, an
    order axis per record, prominence = spectrum / its running median over ±5 %; 1 within ±1 %."""
    from scipy.ndimage import maximum_filter1d, median_filter

    speed = np.broadcast_to(np.asarray(speed_hz, dtype=float), (len(blocks[0]),))
    step = 5e-4  # log-order grid
    top = 0.9 * fs_hz / 2 / float(np.max(speed)) / (1 + search)
    u = np.exp(np.arange(np.log(0.5), np.log(top * (1 + search)), step))
    spectrum = np.zeros_like(u)
    for X in blocks:
        n = X.shape[1]
        length = fast_length(4 * n)
        S = np.abs(sfft.rfft((X - X.mean(axis=1, keepdims=True)) * np.hanning(n), n=length, axis=1))
        f = sfft.rfftfreq(length, 1.0 / fs_hz)
        spectrum += np.mean([np.interp(u * sp, f, row) for sp, row in zip(speed, S, strict=True)], axis=0)
    log_p = np.log(spectrum + 1e-300) - np.log(median_filter(spectrum, size=int(0.1 / step) | 1) + 1e-300)
    log_p = maximum_filter1d(log_p, size=5)  # ±0.1 %: the records' own scatter
    orders = sorted({h * m for m in gearbox.mesh_orders.values() for h in range(1, 11) if h * m <= top})
    if not orders:
        return 1.0
    base = np.round(np.log(np.asarray(orders) / u[0]) / step).astype(int)
    shifts = np.arange(int(np.floor(-np.log(1 + search) / step)), int(np.ceil(np.log(1 + search) / step)) + 1)
    score = [np.mean(log_p[np.clip(base + k, 0, len(u) - 1)]) for k in shifts]
    scale = float(np.exp(shifts[int(np.argmax(score))] * step))
    return 1.0 if abs(scale - 1.0) < 0.01 else scale


def tracking_line(blocks, fs_hz: float, speed_hz, gearbox) -> tuple[int, float, float, float]:
    """No tachometer: which record block (e.g. channel) and mesh harmonic (input orders) to take the
    input angle from: the line standing highest above its neighbourhood (:func:`line_prominence`, median
    over the records: give healthy ones) at the nominal speed times :func:`speed_scale`. Returns (block
    index, order, prominence, speed scale)."""
    scale = speed_scale(blocks, fs_hz, speed_hz, gearbox)
    speed = np.asarray(speed_hz, dtype=float) * scale
    candidates = sorted(
        {h * m for m in gearbox.mesh_orders.values() for h in range(1, TRACKED_HARMONICS + 1)}
    )
    best = (-1, float("nan"), -np.inf)
    for i, X in enumerate(blocks):
        score = line_prominence(X, fs_hz, speed, candidates)
        if np.isfinite(score).any() and np.nanmax(score) > best[2]:
            j = int(np.nanargmax(score))
            best = (i, float(candidates[j]), float(score[j]))
    if best[0] < 0:
        raise InputError(
            "no mesh harmonic lies below the Nyquist frequency to track the shaft angle on (no tachometer)"
        )
    return (*best, scale)


def tracked_angle(X, fs_hz: float, speed_hz, order: float, gearbox) -> np.ndarray:
    """Input angle (revolutions, (n, N)) of records from the phase of their line at ``order`` (input
    orders), low-passed below half the slowest rotation's frequency of ``gearbox`` at each record's
    ``speed_hz`` (:func:`gearml.signals.synchronous.line_angle`)."""
    speed = np.broadcast_to(np.asarray(speed_hz, dtype=float), (len(X),))
    slowest = min(
        [g.sync_order for g in gearbox.gear_lines.values() if g.sync_order > 0]
        + [abs(o) for o in gearbox.shaft_orders.values() if abs(o) > 1e-9]
    )
    return np.vstack(
        [line_angle(X[i : i + 1], fs_hz, speed[i], order, 0.5 * slowest * speed[i]) for i in range(len(X))]
    )


# -- signatures --------------------------------------------------------------------------------------------
def _moment(x: np.ndarray, k: int) -> np.ndarray:
    """k-th normalised central moment (k = 4: kurtosis, 6) of every row."""
    c = x - x.mean(axis=1, keepdims=True)
    c2 = c * c
    v = c2.mean(axis=1)
    ck = c2 * c2 if k == 4 else c2 * c2 * c2
    return ck.mean(axis=1) / v ** (k / 2)


def _foreign(n_bins: int, ratio: float, all_ratios) -> np.ndarray:
    mask = np.zeros(n_bins, bool)
    for other in all_ratios:
        k = other / ratio
        if k > 1 + 1e-9 and _integer(k):
            mask[int(round(k)) :: int(round(k))] = True
    return mask


def _gear(tsa: np.ndarray, F: np.ndarray, gear: str, rot: Rotation, plan: SignaturePlan, regular, meshonly):
    n, N = tsa.shape
    A2 = (2 * np.abs(F) / N) ** 2
    K = F.shape[1]
    band = int(MAX_ORDER_FRACTION * N)
    Z, q = plan._teeth(gear)
    var_t = A2[:, 1:].sum(axis=1) / 2
    side = np.zeros(K, bool)
    for h in range(1, band // Z + 1):
        for m in range(1, M_SIDEBANDS + 1):
            for k in (h * Z - m * q, h * Z + m * q):
                if 0 < k < band:
                    side[k] = True
    side &= ~regular
    Fr = np.where(regular, 0, F)
    Fr[:, 0] = 0
    r = sfft.irfft(Fr, n=N, axis=1)
    d = sfft.irfft(np.where(side, 0, Fr), n=N, axis=1)
    reg = sfft.irfft(np.where(meshonly, F, 0), n=N, axis=1)
    mesh_h = [h * Z for h in range(1, H + 1) if h * Z < band]
    mesh_e = A2[:, mesh_h].sum(axis=1)
    sb_idx = [
        k
        for h in range(1, H + 1)
        for m in range(1, M_SIDEBANDS + 1)
        for k in (h * Z - m * q, h * Z + m * q)
        if 0 < k < band and not regular[k] and h * Z < band
    ]
    all_mesh = [h * Z for h in range(1, band // Z + 1)]
    low = [k * q for k in (1, 2, 3) if k * q < band]
    d_std = d.std(axis=1)
    out = {
        "mesh": mesh_e / var_t,
        "low": A2[:, low].sum(axis=1) / var_t,
        "sb": A2[:, sb_idx].sum(axis=1) / mesh_e,
        "sb_all": A2[:, np.flatnonzero(side)].sum(axis=1) / A2[:, all_mesh].sum(axis=1),
        "er": d_std / reg.std(axis=1),
        "na4": _moment(r, 4),
        "fm4": _moment(d, 4),
        "m6a": _moment(d, 6),
        "crest": np.abs(d).max(axis=1) / d_std,
    }
    half = plan._half_band(gear, rot)
    full = sfft.fft(tsa, axis=1)
    k = np.arange(N)
    for name in plan.gear_signatures(gear, rot)[9::2]:
        h = int(name[2:])
        c = h * Z
        mask = np.zeros(N)
        mask[max(c - half, 1) : c + half + 1] = 2.0
        a = sfft.ifft(full * mask, axis=1)
        env = np.abs(a)
        out[f"am{h}"] = env.std(axis=1) / env.mean(axis=1)
        phase = np.unwrap(np.angle(a), axis=1) - 2 * np.pi * c * k / N
        out[f"fm{h}"] = (phase - phase.mean(axis=1, keepdims=True)).std(axis=1)
    return out


def _rotation_masks(rot: Rotation, plan: SignaturePlan, K: int):
    """(foreign orders removed, regular orders, mesh harmonics) of a rotation's TSA spectrum (K bins)."""
    band = int(MAX_ORDER_FRACTION * rot.samples_per_rev)
    meshonly = np.zeros(K, bool)
    for m in plan.synchronous_meshes(rot.ratio).values():
        meshonly[m::m] = True
    meshonly[band:] = False
    regular = meshonly.copy()
    regular[1:3] = True
    foreign = _foreign(K, rot.ratio, plan.all_ratios) & ~regular
    return foreign, regular, meshonly


def component_signatures(
    X, fs_hz: float, angle_rev: np.ndarray, plan: SignaturePlan
) -> dict[str, np.ndarray]:
    """Every signature of ``plan`` (:meth:`SignaturePlan.names`) of records X (n, N) of one channel at
    ``fs_hz`` with the input shaft's angle ``angle_rev`` (revolutions, (n, N)): name -> (n,)."""
    X = np.asarray(X, dtype=np.float64)
    X = X - X.mean(axis=1, keepdims=True)
    n, N = X.shape
    var_x = X.var(axis=1)
    if not (var_x > 0).all():
        raise InputError(
            f"records {np.flatnonzero(var_x <= 0)[:10].tolist()} are constant: no signature is defined"
        )
    out: dict[str, np.ndarray] = {}
    tsas = synchronous_averages(X, fs_hz, angle_rev, [(r.ratio, r.samples_per_rev) for r in plan.rotations])
    for rot, tsa in zip(plan.rotations, tsas, strict=True):
        F = sfft.rfft(tsa, axis=1)
        foreign, regular, meshonly = _rotation_masks(rot, plan, F.shape[1])
        F[:, foreign] = 0.0
        isolated = sfft.irfft(F, n=rot.samples_per_rev, axis=1)
        for gear in rot.gears:
            for key, value in _gear(isolated, F, gear, rot, plan, regular, meshonly).items():
                out[f"{gear}__{key}"] = value
        A2 = (2 * np.abs(sfft.rfft(tsa, axis=1)) / rot.samples_per_rev) ** 2
        for shaft in rot.shafts:
            out[f"{shaft}__sync"] = tsa.var(axis=1) / var_x
            out[f"{shaft}__o1"] = A2[:, 1] / var_x
            out[f"{shaft}__o2"] = A2[:, 2] / var_x
    speed = (angle_rev[:, -1] - angle_rev[:, 0]) / ((N - 1) / fs_hz)  # mean input Hz per record
    a = _envelope_band(X, fs_hz, speed, plan)
    env = np.abs(a)
    out[f"{MACHINE}__rms"] = np.sqrt(var_x)
    out[f"{MACHINE}__kurt"] = _moment(X, 4)
    out[f"{MACHINE}__crest"] = np.abs(X).max(axis=1) / np.sqrt(var_x)
    out[f"{MACHINE}__hf"] = np.sqrt((a.real**2).mean(axis=1) / var_x)
    out[f"{MACHINE}__env_kurt"] = _moment(env, 4)
    if plan.gearbox.bearing_orders:
        out.update(_bearing_lines(env**2, fs_hz, angle_rev, plan))
    return {name: out[name] for name in plan.names()}


def _envelope_band(X: np.ndarray, fs_hz: float, speed_hz: np.ndarray, plan: SignaturePlan) -> np.ndarray:
    """Analytic signal of the band above the mesh harmonics, per record (its lower edge follows the speed)."""
    n, N = X.shape
    length = fast_length(N)
    F = sfft.rfft(X, n=length, axis=1)
    f = sfft.rfftfreq(length, 1.0 / fs_hz)
    hi = 0.95 * fs_hz / 2
    lo = BEARING_BAND_HARMONICS * max(plan.gearbox.mesh_orders.values(), default=1.0) * speed_hz
    lo = np.where(lo > 0.7 * hi, 0.5 * hi, lo)
    gain = np.where((f[None, :] > lo[:, None]) & (f[None, :] <= hi), 2.0, 0.0)
    full = np.zeros((n, length), complex)
    full[:, : F.shape[1]] = F * gain
    return sfft.ifft(full, axis=1)[:, :N]


def _bearing_lines(env2: np.ndarray, fs_hz: float, angle_rev: np.ndarray, plan: SignaturePlan):
    bearings = plan.gearbox.bearing_orders
    faults = [v * h for fo in bearings.values() for v in fo.values() for h in (1, 2)]
    top = 1.2 * max(faults)
    spr = _pow2(2.5 * top)
    n_rev = whole_revolutions(angle_rev)
    names = [f"{b}__{k}" for b in bearings for k in BEARING_SIGNATURES]
    out = {name: np.empty(len(env2)) for name in names}
    for revs in np.unique(n_rev):  # each record over its own whole revolutions
        rows = np.flatnonzero(n_rev == revs)
        xa = angle_domain(
            env2[rows], fs_hz, angle_rev[rows], 1.0, spr, min(top * 1.25, MAX_ORDER_FRACTION * spr), int(revs)
        )
        orders, S = order_spectrum(xa, spr, window="hann")
        tol = 1.0 / revs
        inside = (orders > 0.5) & (orders < top)
        background = np.median(S[:, inside], axis=1)

        def line(order, S=S, orders=orders, tol=tol, background=background):
            sel = (orders >= order - tol) & (orders <= order + tol)
            return S[:, sel].max(axis=1) / background

        for name, fo in bearings.items():
            for key, order in (
                ("bpfo", fo["bpfo"]),
                ("bpfi", fo["bpfi"]),
                ("bsf", fo["bsf"]),
                ("bsf2", 2 * fo["bsf"]),
                ("ftf", fo["ftf"]),
            ):
                out[f"{name}__{key}"][rows] = line(order)
    return out
