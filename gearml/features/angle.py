"""Angle-domain features of one channel for any gearbox: pure functions over records (n, n_samples).

Given the input shaft's speed per record (``speed_rpm``) or its angle θ(t) (``angle_rev``, e.g.
from the tachometer), a ``gearml.physics.gearbox.Gearbox`` and a demodulation band, every feature
is dimensionless or in orders, so it carries over across speed (and, as far as the physics allows,
load). Names are ``<component>__<indicator>`` (the extractor adds the channel prefix):

- per gear, the classical TSA indicators (``gearml.features.classical.gear_indicators``):
  ``<gear>__fm0``, ``fm4``, ``m6a``, ``m8a``, ``na4_star``, ``nb4_star``, ``energy_ratio``,
  ``sideband_level``, ``sideband_level_factor``;
- order spectrum of the record resampled to the input shaft (amplitude, Hann):
  ``<mesh>__harmonic_ratio_h<h>`` = A(h·M) / A(M) for h = 2..n_harmonics (M the mesh order);
  ``<gear>__os_sideband_h<h>`` = Σ_m [A(h·M − m·F) + A(h·M + m·F)] / A(h·M), F the gear's fault
  order, m = 1..n_sidebands, h = 1..n_harmonics;
- squared-envelope order spectrum of ``band_hz`` (input-shaft orders, amplitude, Hann), each line
  read as the peak within the tolerance and divided by the spectrum's median over
  [0.5 / n_revolutions, min(max order, band width / speed)] (the background level, where the band's
  squared envelope has content: dimensionless, independent of gain; a fault order above the band
  width cannot show, so choose a band wider than the highest fault frequency of interest):
  ``<gear>__ses_fault`` = Σ_{h ≤ fault_harmonics} SES(h·F) / median; per bearing
  ``<bearing>__ses_<ftf|bpfo|bpfi|bsf>`` likewise at its fault orders.

Tolerance (orders): ``tolerance_orders`` (default one bin, 1 / n_revolutions; a line between bins
peaks within half a bin), capped at 0.45 × the spacing to the next line read; with ``speed_rpm``
(no tachometer) the speed's relative error × order must stay below it.

:func:`choose_band` picks the demodulation band by the kurtogram of the records given (call it on
training records only). Cost per record (``benchmarks/bench_signals.py``): 9.7 ms for 1 s at 5120 Hz
(the paper's gearbox, 7 gears), 123 ms for 1 s at 66,667 Hz (PHM gearbox, 4 gears, 3 bearings), mostly
the full-bandwidth TSA of each gear's rotation.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from gearml.errors import InputError
from gearml.physics.gearbox import BEARING_FAULTS
from gearml.signals.envelope import check_band, squared_envelope_order_spectrum
from gearml.signals.kurtogram import kurtogram
from gearml.signals.lines import line_levels
from gearml.signals.order_tracking import angle_resample, order_spectrum

from .classical import STATELESS_CLASSICAL_FEATURES, gear_indicators
from .indicators import check_records

__all__ = ["angle_features", "angle_feature_names", "choose_band"]


def _gear_list(gearbox, gears) -> list[str]:
    lines = gearbox.gear_lines
    out = list(lines) if gears is None else list(gears)
    unknown = [g for g in out if g not in lines]
    if unknown:
        raise InputError(f"gearbox {gearbox.name!r} has no gear(s) {unknown}; gears are {list(lines)}")
    return out


def _names(gearbox, n_harmonics, classical, gears=None):
    gears = _gear_list(gearbox, gears)
    meshes = [m for m in gearbox.mesh_orders if any(gearbox.gear_lines[g].mesh == m for g in gears)]
    names = [f"{g}__{f}" for g in gears for f in classical]
    names += [f"{m}__harmonic_ratio_h{h}" for m in meshes for h in range(2, n_harmonics + 1)]
    names += [f"{g}__os_sideband_h{h}" for g in gears for h in range(1, n_harmonics + 1)]
    names += [f"{g}__ses_fault" for g in gears]
    names += [f"{b}__ses_{f}" for b in gearbox.bearing_orders for f in BEARING_FAULTS]
    return names


def angle_feature_names(
    gearbox, *, n_harmonics: int = 3, classical=STATELESS_CLASSICAL_FEATURES, gears=None
) -> list[str]:
    """Column names of :func:`angle_features` for this gearbox, in order."""
    return _names(gearbox, n_harmonics, tuple(classical), gears)


def _spr_for(max_order: float) -> int:
    return max(16, int(2 ** math.ceil(math.log2(2.5 * max_order))))


def _read(orders, spec, centres, tol):
    return line_levels(orders, spec, centres, tol, how="peak")


def angle_features(
    records,
    fs_hz: float,
    gearbox,
    *,
    speed_rpm=None,
    angle_rev=None,
    band_hz=None,
    n_harmonics: int = 3,
    n_sidebands: int = 1,
    fault_harmonics: int = 3,
    tolerance_orders: float | None = None,
    classical=STATELESS_CLASSICAL_FEATURES,
    healthy_variances: dict | None = None,
    gears=None,
) -> pd.DataFrame:
    """Angle-domain features of each record (module docstring): DataFrame (n_records, n_features).

    records: (n_records, n_samples) of one channel at ``fs_hz``; ``speed_rpm`` (input shaft, scalar
    or one per record, checked against the gearbox's range) or ``angle_rev`` (input shaft angle in
    revolutions at every sample, (n_samples,) or (n_records, n_samples)); ``band_hz`` (f_lo, f_hi)
    for the envelope (None: the whole band); ``healthy_variances``: gear -> the healthy variances that
    normalise NA4*/NB4*;
    ``gears``: the gears to describe (default all; a gear turning less than once a record cannot be
    time-synchronously averaged and raises ``InputError`` naming it, so leave such gears out).
    """
    X = check_records(records)
    band = check_band(band_hz, fs_hz)
    if (speed_rpm is None) == (angle_rev is None):
        raise InputError("give exactly one of speed_rpm (input shaft) and angle_rev (input shaft angle)")
    classical = tuple(classical)
    cols = {}
    if classical:
        cls = gear_indicators(
            X, fs_hz, gearbox, _gear_list(gearbox, gears), speed_rpm=speed_rpm, angle_rev=angle_rev,
            features=classical, healthy_variances=healthy_variances, n_harmonics=n_harmonics,
            n_sidebands=n_sidebands,
        )  # fmt: skip
        cols.update({c: cls[c].to_numpy() for c in cls.columns})
    kw = (
        {"speed_hz": np.broadcast_to(gearbox.check_speed(speed_rpm), (len(X),)) / 60.0}
        if speed_rpm is not None
        else {"angle_rev": angle_rev}
    )
    gears = {g: gearbox.gear_lines[g] for g in _gear_list(gearbox, gears)}
    meshes = {m: o for m, o in gearbox.mesh_orders.items() if any(gl.mesh == m for gl in gears.values())}
    top = n_harmonics * max(meshes.values()) + n_sidebands * max(g.fault_order for g in gears.values())
    xa, spr = angle_resample(X, fs_hz, samples_per_rev=_spr_for(top), **kw)
    n_rev = xa.shape[1] // spr
    tol0 = 1.0 / n_rev if tolerance_orders is None else float(tolerance_orders)
    orders, A = order_spectrum(xa, spr)
    with np.errstate(divide="ignore", invalid="ignore"):
        for name, m in meshes.items():
            h = np.arange(1, n_harmonics + 1)
            amp = _read(orders, A, h * m, min(tol0, 0.45 * m))
            for j in range(1, n_harmonics):
                cols[f"{name}__harmonic_ratio_h{j + 1}"] = amp[:, j] / amp[:, 0]
        for g, gl in gears.items():
            m, f = meshes[gl.mesh], gl.fault_order
            tol = min(tol0, 0.45 * f)
            for h in range(1, n_harmonics + 1):
                centre = _read(orders, A, [h * m], tol)[:, 0]
                ms = f * np.arange(1, n_sidebands + 1)
                side = _read(orders, A, np.r_[h * m - ms, h * m + ms], tol).sum(axis=1)
                cols[f"{g}__os_sideband_h{h}"] = side / centre
        # squared envelope order spectrum
        faults = [gl.fault_order for gl in gears.values()]
        faults += [v for b in gearbox.bearing_orders.values() for v in b.values()]
        max_order = 1.2 * fault_harmonics * max(faults)
        o_env, S = squared_envelope_order_spectrum(X, fs_hz, band, max_order=max_order, **kw)
        # background: median over the orders the band's squared envelope can hold (up to its width)
        lo, hi = band if band is not None else (0.0, fs_hz / 2)
        speed = xa.shape[1] / spr / ((X.shape[1] - 1) / fs_hz)  # mean revolutions per second
        width = np.minimum(max_order, (hi - lo) / np.broadcast_to(kw.get("speed_hz", speed), (len(X),)))
        inside = (o_env[None, :] >= 0.5 / n_rev) & (o_env[None, :] <= width[:, None])
        background = np.nanmedian(np.where(inside, S, np.nan), axis=1)
        h = np.arange(1, fault_harmonics + 1)

        def ses(order):
            tol = min(tol0, 0.45 * order)
            return _read(o_env, S, h * order, tol).sum(axis=1) / background

        for g, gl in gears.items():
            cols[f"{g}__ses_fault"] = ses(gl.fault_order)
        for b, fo in gearbox.bearing_orders.items():
            for k in BEARING_FAULTS:
                cols[f"{b}__ses_{k}"] = ses(fo[k])
    names = _names(gearbox, n_harmonics, classical, list(gears))
    return pd.DataFrame({c: cols[c] for c in names})


def choose_band(
    records,
    fs_hz: float,
    *,
    max_level: int | None = None,
    min_frequency_hz: float = 0.0,
    min_bandwidth_hz: float = 0.0,
) -> tuple[float, float]:
    """Demodulation band (f_lo, f_hi) Hz: the kurtogram's most impulsive band over ``records``
    (mean spectral kurtosis; ``gearml.signals.kurtogram``), among bands starting at or above
    ``min_frequency_hz`` and at least ``min_bandwidth_hz`` wide (a squared envelope holds orders up
    to bandwidth / speed: ask for ~3 × the highest fault frequency to see its harmonics). Call it on
    training records only."""
    table = kurtogram(check_records(records), fs_hz, max_level=max_level).to_dataframe()
    table = table[
        (table.f_lo_hz >= min_frequency_hz)
        & (table.f_hi_hz - table.f_lo_hz >= min_bandwidth_hz)
        & np.isfinite(table["kurtosis"])
    ]
    if table.empty:
        raise InputError(
            f"no kurtogram band starts at or above min_frequency_hz={min_frequency_hz:g} with a width of "
            f"at least min_bandwidth_hz={min_bandwidth_hz:g}"
        )
    best = table.loc[table["kurtosis"].idxmax()]
    return float(best.f_lo_hz), float(best.f_hi_hz)
