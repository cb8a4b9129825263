"""Power in 1/3-octave bands of one channel, fixed in orders of the input shaft or in Hz
(:mod:`gearml.signals.bands`; units² per band). ``fit`` fixes the band plan from the training records;
``band_offset`` (a fraction of a band) shifts it by that much (0.5 puts the centres on the edges of the
unshifted plan)."""

from __future__ import annotations

import numpy as np

from gearml.errors import InputError
from gearml.physics.gearbox import gearbox_from_dict
from gearml.signals.bands import (
    THIRD_OCTAVE_HALF_WIDTH,
    band_names,
    band_powers,
    third_octave_bands,
    third_octave_order_bands,
)

from .base import SPEED, FeatureFamily, names


class _Bands(FeatureFamily):
    def check_params(self) -> None:
        super().check_params()
        if not 0.0 <= self.band_offset < 1.0:
            raise InputError(f"band_offset must be a fraction of a band in [0, 1), got {self.band_offset!r}")


class OrderBands(_Bands):
    """``band_o<centre>``: the power in 1/3-octave bands whose edges are in orders of the input shaft, so
    they move with every record's speed. The plan (``band_edges_``, orders) runs from order 1 up to the
    Nyquist order at the ``gearbox``'s ``speed_max_rpm`` (without a gearbox: the fastest training
    record), bands at least two spectral lines wide at the slowest training record."""

    name = "order_bands"
    description = "power in 1/3-octave bands fixed in orders of the input shaft (needs its speed)"
    fit_reads = frozenset({SPEED})
    transform_reads = frozenset({SPEED})

    def __init__(self, fs_hz: float = 5120.0, band_offset: float = 0.0, gearbox=None, cache: bool = True):
        self.fs_hz = fs_hz
        self.band_offset = band_offset
        self.gearbox = gearbox
        self.cache = cache

    def _fit(self, X, healthy, speed_hz) -> None:
        fastest = None
        if self.gearbox is not None:
            fastest = gearbox_from_dict(self.gearbox, "gearbox").speed_max_rpm / 60.0
        self.band_edges_ = order_band_plan(self.fs_hz, X.shape[1], speed_hz, fastest, self.band_offset)
        self.feature_names_out_ = names(band_names(self.band_edges_))

    def _compute(self, X, speed_hz) -> np.ndarray:
        return band_powers(X, self.fs_hz, self.band_edges_, speed_hz)


class HzBands(_Bands):
    """``band_hz<centre>``: the power in 1/3-octave bands fixed in Hz (centres 1000·2^(k/3) Hz), from 0.8 ×
    the slowest training speed (or the lowest band two spectral lines wide) up to the Nyquist frequency:
    the structural resonances, whatever the speed. Only ``fit`` reads the speed (``band_edges_``, Hz)."""

    name = "hz_bands"
    description = "power in 1/3-octave bands fixed in Hz (the training speeds fix the lowest band)"
    fit_reads = frozenset({SPEED})

    def __init__(self, fs_hz: float = 5120.0, band_offset: float = 0.0, cache: bool = True):
        self.fs_hz = fs_hz
        self.band_offset = band_offset
        self.cache = cache

    def _fit(self, X, healthy, speed_hz) -> None:
        self.band_edges_ = hz_band_plan(self.fs_hz, X.shape[1], float(np.min(speed_hz)), self.band_offset)
        self.feature_names_out_ = names(band_names(self.band_edges_, "hz"))

    def _compute(self, X, speed_hz) -> np.ndarray:
        return band_powers(X, self.fs_hz, self.band_edges_)


def order_band_plan(
    fs_hz: float, n_samples: int, speeds_hz: np.ndarray, fastest_hz: float | None = None, offset: float = 0.0
) -> np.ndarray:
    """1/3-octave order bands from order 1 to the Nyquist order of the fastest speed (the gearbox's
    ``speed_max_rpm`` when given, else the fastest training record), keeping the bands at least two
    spectral lines wide at the slowest training record."""
    edges = third_octave_order_bands((fs_hz / 2.0) / float(fastest_hz or np.max(speeds_hz)), offset)
    line_hz = fs_hz / n_samples
    wide = (edges[:, 1] - edges[:, 0]) * float(np.min(speeds_hz)) >= 2.0 * line_hz
    if not wide.any():
        raise InputError(f"records of {n_samples} samples are too short for any order band at this speed")
    return edges[wide]


def hz_band_plan(fs_hz: float, n_samples: int, slowest_hz: float, offset: float = 0.0) -> np.ndarray:
    """1/3-octave bands fixed in Hz (centres 1000·2^(k/3) Hz) from 0.8 × the slowest shaft speed, at
    least two spectral lines wide, to the Nyquist frequency."""
    line_hz = fs_hz / n_samples
    two_lines = 2.0 * line_hz / (THIRD_OCTAVE_HALF_WIDTH - 1.0 / THIRD_OCTAVE_HALF_WIDTH)  # lowest centre
    low = max(0.8 * slowest_hz, two_lines / THIRD_OCTAVE_HALF_WIDTH)
    return third_octave_bands(low, fs_hz / 2.0, 1000.0, offset)
