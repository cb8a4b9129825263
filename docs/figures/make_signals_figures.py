"""Figures of docs/signals.md: python docs/figures/make_signals_figures.py (writes the PNGs beside it)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gearml.signals import (  # noqa: E402
    angle_resample,
    kurtogram,
    one_sided_spectrum,
    order_spectrum,
    squared_envelope_order_spectrum,
)

HERE = Path(__file__).resolve().parent
FS = 5120.0


def order_tracking():
    t = np.arange(int(4 * FS)) / FS
    theta = 10 * t + 0.5 * (20 - 10) / 4 * t**2  # 10 -> 20 Hz ramp
    x = np.sin(2 * np.pi * 12 * theta) + 0.5 * np.cos(2 * np.pi * 30 * theta)
    f, a = one_sided_spectrum(x[None], FS, window="hann")
    xa, spr = angle_resample(x, FS, angle_rev=theta)
    o, b = order_spectrum(xa, spr)
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].plot(f, a[0], lw=0.8)
    ax[0].set(xlim=(0, 800), ylim=(0, 1.05), xlabel="frequency (Hz)", ylabel="amplitude",
              title="plain spectrum: the lines smear (10→20 Hz ramp)")  # fmt: skip
    ax[1].plot(o, b[0], lw=0.8, color="C1")
    ax[1].set(xlim=(0, 40), ylim=(0, 1.05), xlabel="order (of the shaft)", ylabel="amplitude",
              title="order spectrum: orders 12 (1.0) and 30 (0.5)")  # fmt: skip
    fig.tight_layout()
    fig.savefig(HERE / "order_tracking.png", dpi=110)


def kurtogram_figure():
    rng = np.random.default_rng(1)
    t = np.arange(int(4 * FS)) / FS
    since = ((t * 37.0) % 1.0) / 37.0  # a fault at 3.7 orders of a 10 Hz shaft
    x = 2 * np.sin(2 * np.pi * 250 * t) + np.exp(-since / 3e-3) * np.sin(2 * np.pi * 1800 * since)
    x = x + 0.3 * rng.standard_normal(t.size)
    k = kurtogram(x, FS)
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8), gridspec_kw={"width_ratios": [1.4, 1]})
    k.plot(ax[0])
    o, s = squared_envelope_order_spectrum(x, FS, k.best_band_hz, speed_hz=10.0, max_order=12)
    ax[1].plot(o, s[0], lw=0.8)
    ax[1].set(xlim=(0, 12), xlabel="order (of the 10 Hz shaft)", ylabel="amplitude",
              title="SES of the best band: order 3.7 + harmonics")  # fmt: skip
    fig.tight_layout()
    fig.savefig(HERE / "kurtogram.png", dpi=110)


if __name__ == "__main__":
    order_tracking()
    kurtogram_figure()
