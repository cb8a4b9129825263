"""Coloured Gaussian noise and the one SNR definition of gearml.

``SNR_dB = 10·log10(P_signal / P_noise)`` with ``P_signal = mean(x²)`` of one record of one channel
(:func:`signal_power`, DC included) and ``P_noise`` the variance of the added zero-mean noise. Used by
the dataset generator, the example data and the noise-robustness evaluation.
"""

from __future__ import annotations

import numpy as np

NOISE_COLORS = ("white", "pink", "brown")
"""Spectral colours: power spectral density ∝ f^0 (white), f^-1 (pink), f^-2 (brown)."""

_COLOR_EXPONENTS = dict(zip(NOISE_COLORS, (0.0, 1.0, 2.0), strict=True))


def _check_color(color: str) -> None:
    if color not in _COLOR_EXPONENTS:
        raise ValueError(f"color must be one of {list(NOISE_COLORS)}, got {color!r}")


def _shaped_noise(rng: np.random.Generator, shape: tuple[int, ...], color: str) -> np.ndarray:
    """Gaussian noise of ``shape``, coloured along the last axis; unit variance per row (along that axis)."""
    _check_color(color)
    white = rng.standard_normal(shape)
    if color == "white":
        return white
    n = shape[-1]
    spectrum = np.fft.rfft(white, axis=-1)
    f = np.fft.rfftfreq(n)
    f[0] = f[1] if n > 1 else 1.0
    spectrum *= f ** (-_COLOR_EXPONENTS[color] / 2)
    spectrum[..., 0] = 0.0
    shaped = np.fft.irfft(spectrum, n, axis=-1)
    return shaped / shaped.std(axis=-1, keepdims=True)


def coloured_noise(rng: np.random.Generator, n: int, color: str) -> np.ndarray:
    """Unit-variance Gaussian noise with power spectral density ∝ f^0 (white), f^-1 (pink), f^-2 (brown).

    Pink and brown are scaled to a sample standard deviation of exactly 1 (their mean is 0); white is
    ``rng.standard_normal(n)`` (variance 1 in expectation). Unknown ``color``: ``ValueError``.
    """
    return _shaped_noise(rng, (int(n),), color)


def signal_power(x: np.ndarray) -> np.ndarray:
    """Signal power as gearml defines it for SNRs: the mean square ``mean(x²)`` over the last axis (a
    record of one channel), DC included; shape ``x.shape[:-1]``."""
    return np.mean(np.square(np.asarray(x, dtype=float)), axis=-1)


def add_noise(signal: np.ndarray, snr_db, color: str, rng: np.random.Generator) -> np.ndarray:
    """``signal`` plus Gaussian noise at ``snr_db`` (dB), independently for every row of the last axis.

    The one SNR definition of gearml (dataset generation, example data, noise-robustness evaluation):
    ``SNR_dB = 10·log10(P_signal / P_noise)`` with ``P_signal = mean(x²)`` over the last axis of
    ``signal`` (:func:`signal_power`: one record of one channel, DC included) and ``P_noise`` the
    variance of the added zero-mean noise (:func:`coloured_noise`, spectral ``color`` one of
    ``"white"``, ``"pink"``, ``"brown"``). Every row gets noise scaled to its own power: the dataset
    generator passes (n_records, n_samples) per channel, ``add_white_noise`` of the evaluation
    (n_records, n_channels, n_samples); a 1-D ``signal`` is one row. White noise has that variance in
    expectation (a record of n samples scatters by sqrt(2/n) in power), pink and brown exactly.

    ``snr_db``: a number, or an array broadcasting to ``signal.shape[:-1]`` (one SNR per row);
    ``+inf`` = no noise (that row is returned unchanged); NaN or ``-inf`` raise ``ValueError``, as does
    an unknown ``color``. An all-zero row gets no noise (its power is 0). Returns a new float array.
    """
    _check_color(color)
    x = np.asarray(signal, dtype=float)
    if x.ndim == 0 or x.shape[-1] < 1:
        raise ValueError(f"signal must have at least one sample along its last axis, got shape {x.shape}")
    snr = np.asarray(snr_db, dtype=float)
    if np.any(np.isnan(snr)) or np.any(snr == -np.inf):
        raise ValueError(f"snr_db must be a finite SNR in dB or +inf (no noise), got {snr_db!r}")
    try:
        snr = np.broadcast_to(snr, x.shape[:-1])
    except ValueError:
        raise ValueError(
            f"snr_db of shape {snr.shape} does not broadcast to the rows {x.shape[:-1]} of signal {x.shape}"
        ) from None
    if np.all(np.isposinf(snr)):
        return x.copy()
    noise_std = np.sqrt(signal_power(x) / 10.0 ** (np.where(np.isfinite(snr), snr, 0.0) / 10.0))
    noise_std = np.where(np.isfinite(snr), noise_std, 0.0)
    return x + noise_std[..., None] * _shaped_noise(rng, x.shape, color)
