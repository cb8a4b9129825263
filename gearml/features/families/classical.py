"""Classical indicators of one gear on the time-synchronous average (:mod:`gearml.features.classical`)."""

from __future__ import annotations

import numpy as np

from gearml.errors import InputError

from ..classical import (
    STATELESS_CLASSICAL_FEATURES,
    GearSpec,
    classical_indicators,
    time_synchronous_average,
    tsa_components,
    tsa_variances,
)
from .base import GEAR, HEALTHY, FeatureFamily, names


def gear_spec(gear) -> GearSpec:
    """``gear`` as a :class:`GearSpec`: a GearSpec, a dict of its fields (TOML configs), ``"paper_sun2"``
    (the paper's sun 2 at 700 rpm) or ``"paper_sun2@<rpm>"``."""
    if isinstance(gear, GearSpec):
        return gear
    if isinstance(gear, dict):
        try:
            return GearSpec(**gear)
        except TypeError as exc:
            raise InputError(f"gear: {exc}") from None
    if isinstance(gear, str) and gear.split("@")[0] == "paper_sun2":
        try:
            return GearSpec.paper_sun2(float(gear.split("@")[1]) if "@" in gear else 700.0)
        except ValueError as exc:
            raise InputError(f"gear {gear!r}: {exc}") from None
    raise InputError(f"gear must be a GearSpec, a dict of its fields or 'paper_sun2[@rpm]', got {gear!r}")


class ClassicalIndicators(FeatureFamily):
    """FM0, FM4, M6A, M8A, NA4*, NB4*, energy ratio, sideband level and sideband level factor of one gear
    (``gear``: a :class:`GearSpec`, a dict of its fields or ``"paper_sun2[@rpm]"``) on the record's TSA
    (``features``: a subset of :data:`STATELESS_CLASSICAL_FEATURES`). NA4* and NB4* are normalised by the
    mean residual and envelope variance of the healthy records seen by ``fit`` (``healthy_variances_``).
    Records with NaN/inf samples get NaN rows."""

    name = "classical"
    description = "classical TSA indicators of one gear (FM0, FM4, NA4*, NB4*, sideband level, ...)"
    members = STATELESS_CLASSICAL_FEATURES
    fit_reads = frozenset({GEAR, HEALTHY})
    transform_reads = frozenset({GEAR})

    def __init__(
        self, fs_hz: float = 5120.0, features=STATELESS_CLASSICAL_FEATURES, gear=None, cache: bool = True
    ):
        self.fs_hz = fs_hz
        self.features = features
        self.gear = gear
        self.cache = cache

    def check_params(self) -> None:
        super().check_params()
        unknown = [f for f in self.features if f not in STATELESS_CLASSICAL_FEATURES]
        if unknown or not len(self.features):
            raise InputError(
                f"features: unknown or none {unknown}; allowed: {list(STATELESS_CLASSICAL_FEATURES)}"
            )
        if self.gear is None:
            raise InputError(
                f"features {list(self.features)} need gear=GearSpec(...) (rotation frequency, mesh order), "
                "a dict of GearSpec fields or 'paper_sun2'; got gear=None"
            )
        gear_spec(self.gear)

    def _fit(self, X, healthy, speed_hz) -> None:
        self.gear_ = gear_spec(self.gear)
        self.healthy_variances_ = None
        if {"na4_star", "nb4_star"} & set(self.features):
            healthy_rows = X[healthy]
            finite = np.nan_to_num(healthy_rows[np.isfinite(healthy_rows).all(axis=1)])
            components = tsa_components(time_synchronous_average(finite, self.fs_hz, self.gear_), self.gear_)
            self.healthy_variances_ = tsa_variances(components)
        self.feature_names_out_ = names(self.features)

    def _compute(self, X, speed_hz) -> np.ndarray:
        finite = np.isfinite(X).all(axis=1)
        out = np.full((len(X), len(self.features)), np.nan)
        if finite.any():
            out[finite] = classical_indicators(
                X[finite],
                self.fs_hz,
                self.gear_,
                features=tuple(self.features),
                healthy_variances=self.healthy_variances_,
            )
        return out
