"""The sensors' anti-alias decimation: scipy ``resample_poly(x, 1, factor)``'s filter and alignment,
computed for the kept samples only (:func:`decimate`, the compiled sums of
:func:`gearml.physics.kernels.decimation_sums`), bit-identical to it."""

from __future__ import annotations

import functools

import numpy as np
import scipy.signal

from gearml.physics import kernels

DECIMATION_HALF_SAMPLES = 10  # the anti-alias filter's half length in output samples (resample_poly's)


@functools.lru_cache(maxsize=32)
def _decimation_blocks(factor: int) -> np.ndarray:
    """scipy ``resample_poly(x, 1, factor)``'s filter (Kaiser β = 5, ``DECIMATION_HALF_SAMPLES`` output
    samples each side), reversed and cut into rows of ``factor`` taps, the last row zero-padded:
    (n_blocks, factor)."""
    half = DECIMATION_HALF_SAMPLES * factor
    taps = scipy.signal.firwin(2 * half + 1, 1.0 / factor, window=("kaiser", 5.0))
    n_blocks = -(-len(taps) // factor)
    blocks = np.zeros(n_blocks * factor)
    blocks[: len(taps)] = taps[::-1]
    blocks = blocks.reshape(n_blocks, factor)
    blocks.setflags(write=False)
    return blocks


def decimate(x: np.ndarray, factor: int, start: int, count: int) -> np.ndarray:
    """Output samples ``start .. start + count`` of ``scipy.signal.resample_poly(x, 1, factor)`` (the
    same filter, alignment and summation order: bit-identical; zeros outside ``x``), computed
    for those samples only: y[m] = Σ_i h[2H − i] x[m·factor − H + i] with H =
    ``DECIMATION_HALF_SAMPLES``·factor, by :func:`~gearml.physics.kernels.decimation_sums` (compiled,
    no BLAS: the same bits on every machine). y has x's units."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or factor < 1 or start < 0 or count < 0:
        raise ValueError(
            "decimate: need a 1-D signal, factor >= 1 and start, count >= 0; "
            f"got shape {x.shape}, factor={factor}, start={start}, count={count}"
        )
    if factor == 1:
        padded = np.zeros(count)
        part = x[start : start + count]
        padded[: len(part)] = part
        return padded
    first = (start - DECIMATION_HALF_SAMPLES) * factor  # x index of the filter's first tap for sample start
    return kernels.decimation_sums(x, first, _decimation_blocks(factor), count)
