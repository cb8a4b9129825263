"""Kurtogram: spectral kurtosis over a 1/3-binary filter bank, and the most impulsive band.

Antoni's fast kurtogram (MSSP 21, 2007) computes the kurtosis of the complex envelope of the signal
in the bands of a 1/3-binary tree: level k splits [0, fs/2] into 2^k bands, the levels in between
(k + log2(3) − 1 ≈ k + 0.6) into 3·2^(k−1). Here each band is an ideal band-pass taken straight
from the record's FFT: the band's bins, inverse-transformed at their own length, are the band's
complex envelope c decimated to its bandwidth; for one level that is one batched inverse FFT over
all bands and records (no FIR tree, same grid of (centre, bandwidth) dyads).

Spectral kurtosis of a band: SK = <|c|⁴> / <|c|²>² − 2 (0 for Gaussian noise, −1 for a pure tone,
large for repetitive transients). For a batch of records the kurtogram is the mean of the per-record
SK; :attr:`Kurtogram.best_band_hz` is the band with the highest mean. Levels go to
``max_level`` (default floor(log2 n) − 7, so every band keeps ≥ 64 envelope samples: the SK
estimate of fewer samples scatters too much and would favour narrow bands by chance).

Why not a package: the one maintained Python port found (PySDKit, a signal-decomposition
collection) processes one record at a time through the FIR tree; this version is ~60 lines of
numpy, vectorised over records, and checked against an impulse train in a known band in
``tests/test_signals.py``.

Cost per record (``benchmarks/bench_signals.py``; one rFFT plus one inverse FFT of n/2 points per
level): 1.1 ms for 1 s at 5120 Hz (levels 0-5: 10 rows, 108 bands); 16 ms at 66,667 Hz (levels 0-9).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from gearml.errors import InputError

from .order_tracking import _check_fs, _records

__all__ = ["Kurtogram", "kurtogram", "kurtogram_levels"]


def kurtogram_levels(max_level: int) -> list[tuple[float, int]]:
    """(level, number of bands) of the 1/3-binary tree up to ``max_level``: (0, 1), (1, 2), (1.6, 3),
    (2, 4), (2.6, 6), ...; level = log2(number of bands)."""
    counts = [1] + [2**k for k in range(1, max_level + 1)] + [3 * 2 ** (k - 1) for k in range(1, max_level)]
    return [(round(math.log2(nb), 1), nb) for nb in sorted(counts)]


@dataclass(frozen=True, eq=False)
class Kurtogram:
    """Mean spectral kurtosis per band of a batch of records."""

    fs_hz: float
    levels: tuple[float, ...]
    n_bands: tuple[int, ...]
    kurtosis: tuple[np.ndarray, ...]  # per level: (n_bands,) mean SK
    band_edges_hz: tuple[np.ndarray, ...]  # per level: (n_bands + 1,)
    n_records: int

    @property
    def best(self) -> tuple[int, int]:
        """(level index, band index) of the highest kurtosis."""
        scores = [(float(np.nanmax(k)), i, int(np.nanargmax(k))) for i, k in enumerate(self.kurtosis)]
        _, i, b = max(scores)
        return i, b

    @property
    def best_band_hz(self) -> tuple[float, float]:
        i, b = self.best
        e = self.band_edges_hz[i]
        return float(e[b]), float(e[b + 1])

    @property
    def best_kurtosis(self) -> float:
        i, b = self.best
        return float(self.kurtosis[i][b])

    def to_dataframe(self) -> pd.DataFrame:
        """One row per band: level, n_bands, f_lo_hz, f_hi_hz, kurtosis."""
        rows = []
        for lv, nb, k, e in zip(self.levels, self.n_bands, self.kurtosis, self.band_edges_hz, strict=True):
            rows += [(lv, nb, e[b], e[b + 1], k[b]) for b in range(nb)]
        return pd.DataFrame(rows, columns=["level", "n_bands", "f_lo_hz", "f_hi_hz", "kurtosis"])

    def plot(self, ax=None):
        """Kurtogram image (frequency × level), the best band marked; returns the axes."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(8, 4))
        n_cols = max(self.n_bands) * 3
        img = np.full((len(self.levels), n_cols), np.nan)
        for i, (nb, k) in enumerate(zip(self.n_bands, self.kurtosis, strict=True)):
            img[i] = np.repeat(k, n_cols // nb)
        im = ax.imshow(img, aspect="auto", origin="upper", extent=(0, self.fs_hz / 2, len(self.levels), 0),
                       cmap="viridis", interpolation="nearest")  # fmt: skip
        ax.set_yticks(
            np.arange(len(self.levels)) + 0.5,
            [f"{lv:g} ({nb})" for lv, nb in zip(self.levels, self.n_bands, strict=True)],
        )
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("level (bands)")
        lo, hi = self.best_band_hz
        i, _ = self.best
        ax.add_patch(plt.Rectangle((lo, i), hi - lo, 1, fill=False, edgecolor="red", linewidth=1.5))
        ax.set_title(f"kurtogram: best {lo:.0f}-{hi:.0f} Hz, SK {self.best_kurtosis:.2f}")
        plt.colorbar(im, ax=ax, label="spectral kurtosis")
        return ax


def kurtogram(X, fs_hz: float, *, max_level: int | None = None) -> Kurtogram:
    """Kurtogram of records ``X`` (n_records, n_samples) or one record (module docstring)."""
    X = _records(X)
    fs_hz = _check_fs(fs_hz)
    n = X.shape[1]
    top = max(1, int(math.floor(math.log2(n))) - 7)
    max_level = top if max_level is None else max_level
    if (
        isinstance(max_level, bool)
        or not isinstance(max_level, int | np.integer)
        or not 0 <= max_level <= top
    ):
        raise InputError(
            f"max_level must be an integer in 0..{top} for records of {n} samples (>= 64 envelope samples "
            f"per band), got {max_level!r}"
        )
    F = np.fft.rfft(X - X.mean(axis=1, keepdims=True), axis=1)[:, 1:]  # positive frequencies
    n_bins = F.shape[1]
    df = fs_hz / n
    levels, n_bands, kurt, edges = [], [], [], []
    for level, nb in kurtogram_levels(int(max_level)):
        m = n_bins // nb
        c = np.fft.ifft(F[:, : nb * m].reshape(len(X), nb, m), axis=2)
        p = c.real**2 + c.imag**2
        m2 = p.mean(axis=2)
        with np.errstate(divide="ignore", invalid="ignore"):
            sk = np.where(m2 > 0, (p * p).mean(axis=2) / m2**2 - 2.0, np.nan)
        levels.append(level)
        n_bands.append(nb)
        kurt.append(np.nanmean(sk, axis=0) if np.isfinite(sk).any() else np.full(nb, np.nan))
        edges.append((0.5 + np.arange(nb + 1) * m) * df)
    if not any(np.isfinite(k).any() for k in kurt):
        raise InputError("kurtogram: every record is constant (no spectral content)")
    return Kurtogram(fs_hz, tuple(levels), tuple(n_bands), tuple(kurt), tuple(edges), len(X))
