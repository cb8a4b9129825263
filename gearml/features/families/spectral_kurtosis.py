"""Spectral kurtosis of the short-time Fourier transform in 1/3-octave bands fixed in Hz, of one channel.

Definition (Antoni, MSSP 20, 2006): with S(m, f) the STFT of a record (periodic Hann window of
``window_samples`` samples, hop a quarter window, the record's mean removed first) at segment m and
bin f,

    SK(f) = <|S(m, f)|⁴>_m / <|S(m, f)|²>_m² − 2,

dimensionless: 0 for stationary Gaussian noise (E|S|⁴ = 2 (E|S|²)² for a circular Gaussian), −1 for a
stationary tone, positive and growing with the impulsiveness of what the band holds (a burst train, the
ringing of a resonance excited by a tooth impact). A band's feature ``sk_hz<centre>`` is the mean SK of
the STFT bins whose frequency lies in the band (DC and Nyquist bins are real-valued and never used).
Bands: centres 1000·2^((k + band_offset)/3) Hz, edges centre·2^(∓1/6), from the lowest band two bins
wide (bin width fs / ``window_samples``) up to the Nyquist frequency; the plan depends on the
sampling rate and the window only, so the family reads nothing but the samples (no speed, no gearbox).

The estimator scatters by about 2/√M per bin over M segments (M = 77 for 1 s at 5120 Hz with the
default window) and is biased by about −2/M' (M' the independent segments among them: −0.05 on
Gaussian noise at that length); a band's mean over its bins scatters less. A gain changes no value.
Constant records (σ = 0) have no spectrum: their row is NaN with a ``FeatureWarning``.
"""

from __future__ import annotations

import numpy as np

from gearml.errors import InputError
from gearml.signals.bands import THIRD_OCTAVE_HALF_WIDTH, third_octave_bands

from ..indicators import _warn_bad, degenerate_records
from .base import FeatureFamily, names


class SpectralKurtosisBands(FeatureFamily):
    """``sk_hz<centre>``: the STFT's spectral kurtosis averaged over each 1/3-octave band fixed in Hz
    (module docstring). ``window_samples``: STFT window length (samples, ≥ 16; records at least that
    long, holding at least 2 segments); ``band_offset``: shift of the band plan (a fraction of a band).
    Fitted: ``band_edges_`` (Hz, (n_bands, 2)) and ``bins_`` (the first and last + 1 STFT bin of each
    band). ``chunk_size``: records per STFT batch (memory only)."""

    name = "spectral_kurtosis"
    description = "spectral kurtosis of the STFT in 1/3-octave bands fixed in Hz (impulsiveness per band)"

    def __init__(
        self,
        fs_hz: float = 5120.0,
        window_samples: int = 256,
        band_offset: float = 0.0,
        chunk_size: int = 64,
        cache: bool = True,
    ):
        self.fs_hz = fs_hz
        self.window_samples = window_samples
        self.band_offset = band_offset
        self.chunk_size = chunk_size
        self.cache = cache

    def check_params(self) -> None:
        super().check_params()
        if not isinstance(self.window_samples, int | np.integer) or self.window_samples < 16:
            raise InputError(f"window_samples must be an integer >= 16, got {self.window_samples!r}")
        if not 0.0 <= self.band_offset < 1.0:
            raise InputError(f"band_offset must be a fraction of a band in [0, 1), got {self.band_offset!r}")
        if int(self.chunk_size) < 1:
            raise InputError(f"chunk_size must be >= 1, got {self.chunk_size!r}")

    def _fit(self, X, healthy, speed_hz) -> None:
        window = int(self.window_samples)
        if X.shape[1] < window + self._hop():
            raise InputError(
                f"records of {X.shape[1]} samples hold fewer than 2 STFT segments of window_samples={window}"
            )
        bin_hz = self.fs_hz / window
        lowest_centre = 2.0 * bin_hz / (THIRD_OCTAVE_HALF_WIDTH - 1.0 / THIRD_OCTAVE_HALF_WIDTH)
        edges = third_octave_bands(
            lowest_centre / THIRD_OCTAVE_HALF_WIDTH, self.fs_hz / 2.0, 1000.0, self.band_offset
        )
        freqs = np.fft.rfftfreq(window, d=1.0 / self.fs_hz)
        lo = np.maximum(np.searchsorted(freqs, edges[:, 0], side="left"), 1)
        hi = np.minimum(np.searchsorted(freqs, edges[:, 1], side="left"), window // 2)
        self.band_edges_ = edges
        self.bins_ = np.column_stack([lo, hi]).astype(np.int64)
        self.feature_names_out_ = names(f"sk_hz{c:.3g}" for c in np.sqrt(edges[:, 0] * edges[:, 1]))

    def _hop(self) -> int:
        return max(1, int(self.window_samples) // 4)

    def _compute(self, X, speed_hz) -> np.ndarray:
        window = int(self.window_samples)
        taper = np.hanning(window + 1)[:-1]  # periodic Hann
        lo, hi = self.bins_[:, 0], self.bins_[:, 1]
        top = int(hi.max())
        out = np.empty((len(X), len(lo)))
        for start in range(0, len(X), int(self.chunk_size)):
            x = X[start : start + int(self.chunk_size)]
            x = x - x.mean(axis=1, keepdims=True)
            segments = np.lib.stride_tricks.sliding_window_view(x, window, axis=1)[:, :: self._hop(), :]
            power = np.abs(np.fft.rfft(segments * taper, axis=2)[:, :, :top]) ** 2
            with np.errstate(divide="ignore", invalid="ignore"):
                sk = (power**2).mean(axis=1) / power.mean(axis=1) ** 2 - 2.0
            for band, (first, end) in enumerate(zip(lo, hi, strict=True)):
                out[start : start + len(x), band] = sk[:, first:end].mean(axis=1)
        constant, _ = degenerate_records(X.std(axis=1), np.abs(X).max(axis=1))
        if constant.any():
            out[constant] = np.nan
            _warn_bad(
                {"constant": [np.flatnonzero(constant)]},
                self.feature_names_out_,
                undefined_on={"constant": set(self.feature_names_out_)},
            )
        return out
