"""Angle-domain features of every gear and bearing of a gearbox, of one channel
(:func:`gearml.features.angle.angle_features`)."""

from __future__ import annotations

import numpy as np

from gearml.errors import InputError
from gearml.physics.gearbox import gearbox_from_dict

from ..angle import angle_feature_names, angle_features, choose_band
from .base import GEARBOX, HEALTHY, SPEED, FeatureFamily, names


class AngleDomain(FeatureFamily):
    """``<gear>__<indicator>``, ``<mesh>__harmonic_ratio_h<h>``, ``<gear>__ses_fault``,
    ``<bearing>__ses_<fault>``, ...: the classical TSA indicators per gear, order-spectrum ratios and
    squared-envelope order lines of the ``gearbox`` (the dict of a gearbox file) at every record's
    speed; the envelope band (``band_hz_``) is the kurtogram's most impulsive band of the healthy
    training records."""

    name = "angle"
    description = "angle-domain features of every gear and bearing of a gearbox (needs its speed)"
    fit_reads = frozenset({GEARBOX, HEALTHY})
    transform_reads = frozenset({GEARBOX, SPEED})

    def __init__(self, fs_hz: float = 5120.0, gearbox=None, cache: bool = True):
        self.fs_hz = fs_hz
        self.gearbox = gearbox
        self.cache = cache

    def check_params(self) -> None:
        super().check_params()
        if self.gearbox is None:
            raise InputError("features 'angle' need a gearbox (a gearbox TOML file or its dict)")
        gearbox_from_dict(self.gearbox, "gearbox")

    def _fit(self, X, healthy, speed_hz) -> None:
        self.band_hz_ = choose_band(X[healthy], self.fs_hz)
        self.feature_names_out_ = names(angle_feature_names(gearbox_from_dict(self.gearbox, "gearbox")))

    def _compute(self, X, speed_hz) -> np.ndarray:
        gearbox = gearbox_from_dict(self.gearbox, "gearbox")
        frame = angle_features(X, self.fs_hz, gearbox, speed_rpm=speed_hz * 60.0, band_hz=self.band_hz_)
        return frame.to_numpy(dtype=float)
