"""The spectrum around a moved component's orders: a record against its healthy baseline.

What a person checks after the damage index names a component: are its lines really different from the
healthy machine's at the same condition? :func:`component_spectrum` takes the fitted features step of an
index model (its extractor gives the input angle: tachometer or tracked mesh line), records X of the
model's layout and the reference records of the same condition, and returns a :class:`ComponentSpectrum`
of the channel where that component moved most:

- a gear: the order spectrum (input orders, Hann amplitude, angle-domain) around its first mesh
  harmonic, ± 8 sideband spacings (its fault order), the mesh line and its sidebands marked;
- a bearing: the squared-envelope order spectrum of the band above the mesh harmonics, its fault
  orders (FTF, BPFO, BPFI, BSF) marked;
- a shaft: the order spectrum of orders 0 to 6 × its speed ratio, its harmonics marked;
- the machine: the amplitude spectrum in Hz.

The record's spectrum is the mean amplitude over the records given; the baseline's the mean over the
references (read on the record's order axis: the two may hold different whole revolutions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gearml.errors import InputError

__all__ = ["ComponentSpectrum", "component_spectrum"]


@dataclass
class ComponentSpectrum:
    """Mean amplitude spectra of records and of their healthy references around one component's lines:
    ``axis`` (input orders, or Hz for the machine), ``record``, ``baseline``, ``lines`` (label -> position),
    the component, channel and what the axis is."""

    component: str
    channel: str
    kind: str
    axis: np.ndarray
    record: np.ndarray
    baseline: np.ndarray
    lines: dict[str, float] = field(default_factory=dict)
    axis_label: str = "input-shaft order"
    title: str = ""

    def plot(self, ax=None):
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8, 3.4)) if ax is None else (ax.figure, ax)
        floor = max(float(np.nanmax(self.baseline)) * 1e-4, 1e-300)
        ax.semilogy(
            self.axis,
            np.maximum(self.baseline, floor),
            color="0.45",
            lw=1.0,
            label="healthy baseline (same condition)",
        )
        ax.semilogy(
            self.axis,
            np.maximum(self.record, floor),
            color="tab:red",
            lw=1.0,
            alpha=0.85,
            label="assessed record(s)",
        )
        top = ax.get_ylim()[1]
        for label, position in self.lines.items():
            ax.axvline(position, color="tab:blue", lw=0.7, ls=":", alpha=0.8)
            ax.text(position, top, label, rotation=90, va="top", ha="right", fontsize=7, color="tab:blue")
        ax.set_xlim(self.axis[0], self.axis[-1])
        ax.set_xlabel(self.axis_label)
        ax.set_ylabel("amplitude (recording units)")
        ax.set_title(f"{self.title or self.component} [{self.channel}]", fontsize=8)
        ax.legend(fontsize=7, loc="lower right")
        ax.grid(alpha=0.25, which="both")
        fig.tight_layout()
        return fig


def _pow2(x: float) -> int:
    return int(2 ** math.ceil(math.log2(max(x, 16.0))))


def _order_spectrum(x, angle, fs_hz, top_order, envelope_band=None):
    from gearml.signals.order_tracking import order_spectrum
    from gearml.signals.synchronous import MAX_ORDER_FRACTION, angle_domain, whole_revolutions

    if envelope_band is not None:
        from gearml.signals.envelope import squared_envelope

        x = squared_envelope(x, fs_hz, envelope_band)
    spr = _pow2(top_order / MAX_ORDER_FRACTION * 1.1)
    speed = float(np.min(np.diff(angle, axis=1)) * fs_hz)
    max_order = min(MAX_ORDER_FRACTION * spr, 0.95 * fs_hz / 2 / speed)
    xa = angle_domain(x, fs_hz, angle, 1.0, spr, max_order, int(whole_revolutions(angle).min()))
    orders, S = order_spectrum(xa, spr, window="hann")
    return orders, S.mean(axis=0)


def component_spectrum(step, X, conditions, reference_records, reference_conditions, component, channel=None):
    """:class:`ComponentSpectrum` of ``component`` (module docstring) for records X and the healthy
    ``reference_records`` at their condition (raw records of the model's layout, with their conditions);
    ``channel``: which vibration channel (default: the first)."""
    from gearml.features.components import BEARING_BAND_HARMONICS, MACHINE
    from gearml.physics.gearbox import gearbox_from_dict

    extractor = step.extractor_
    gearbox = gearbox_from_dict(extractor.gearbox_table_, "gearbox")
    channel = channel or next(iter(extractor.families_))
    fs = float(extractor.fs_hz)
    x = extractor.vibration_block(X, channel)
    xr = extractor.vibration_block(reference_records, channel)
    if component == MACHINE:
        from gearml.signals.spectrum import one_sided_spectrum

        f, S = one_sided_spectrum(x, fs, window="hann")
        _, R = one_sided_spectrum(xr, fs, window="hann")
        return ComponentSpectrum(
            component,
            channel,
            "machine",
            f,
            S.mean(axis=0),
            R.mean(axis=0),
            {},
            "frequency (Hz)",
            f"machine: amplitude spectrum of {channel}",
        )
    angle = extractor.input_angles(X, conditions)
    angle_ref = extractor.input_angles(reference_records, reference_conditions)
    if angle is None or angle_ref is None:
        raise InputError("the model's features take no shaft angle: no order spectrum around a component")
    if component in gearbox.gear_lines:
        g = gearbox.gear_lines[component]
        spacing = g.fault_order
        lo, hi = max(g.mesh_order - 8 * spacing, 0.0), g.mesh_order + 8 * spacing
        lines = {f"mesh {g.mesh_order:g}": g.mesh_order}
        for m in (1, 2):
            lines[f"-{m}"] = g.mesh_order - m * spacing
            lines[f"+{m}"] = g.mesh_order + m * spacing
        kind, band = "gear", None
        title = (
            f"{component}: mesh at order {g.mesh_order:.4g} ({g.teeth} teeth), sidebands every {spacing:.3g}"
        )
    elif component in gearbox.bearing_orders:
        faults = gearbox.bearing_orders[component]
        lo, hi = 0.0, 1.3 * max(2 * faults["bsf"], faults["bpfi"])
        lines = {k.upper(): v for k, v in faults.items()}
        speed = float(np.median(np.diff(angle, axis=1)) * fs)
        top_hz = 0.95 * fs / 2
        band_lo = BEARING_BAND_HARMONICS * max(gearbox.mesh_orders.values()) * speed
        band = (band_lo if band_lo < 0.7 * top_hz else 0.5 * top_hz, top_hz)
        kind, title = (
            "bearing",
            f"{component}: squared-envelope order spectrum ({band[0]:.0f}-{band[1]:.0f} Hz)",
        )
    elif component in gearbox.shaft_orders:
        ratio = abs(gearbox.shaft_orders[component])
        lo, hi = 0.0, 6.0 * ratio
        lines = {f"{k}x": k * ratio for k in range(1, 6)}
        kind, band, title = "shaft", None, f"{component}: shaft harmonics (speed ratio {ratio:g})"
    else:
        raise InputError(f"no component {component!r} in gearbox {gearbox.name!r}")
    orders, S = _order_spectrum(x, angle, fs, hi, band)
    ref_orders, R = _order_spectrum(xr, angle_ref, fs, hi, band)
    keep = (orders >= lo) & (orders <= hi)
    R = np.interp(orders[keep], ref_orders, R)  # the references may hold other whole revolutions
    return ComponentSpectrum(component, channel, kind, orders[keep], S[keep], R, lines, title=title)
