"""Classical indicators of gears on the time-synchronous average (:mod:`gearml.features.classical`): of
one fixed gear spec, or of the gears of a machine description at every record's speed."""

from __future__ import annotations

import numpy as np

from gearml.errors import InputError, is_expected
from gearml.signals.order_tracking import default_samples_per_rev

from ..classical import (
    STATELESS_CLASSICAL_FEATURES,
    GearSpec,
    classical_indicators,
    time_synchronous_average,
    tsa_components,
    tsa_variances,
)
from .base import GEAR, HEALTHY, SPEED, FeatureFamily, names

PAPER_SUN2 = "paper_sun2"


def fixed_spec(gear) -> bool:
    """Whether ``gear`` is one fixed :class:`GearSpec` (a GearSpec, a dict of its fields, ``"paper_sun2"``
    or ``"paper_sun2@<rpm>"``) rather than gear names of a gearbox."""
    return isinstance(gear, GearSpec | dict) or (isinstance(gear, str) and gear.split("@")[0] == PAPER_SUN2)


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
    if isinstance(gear, str) and gear.split("@")[0] == PAPER_SUN2:
        try:
            return GearSpec.paper_sun2(float(gear.split("@")[1]) if "@" in gear else 700.0)
        except ValueError as exc:
            raise InputError(f"gear {gear!r}: {exc}") from None
    raise InputError(
        f"gear must be a GearSpec, a dict of its fields, 'paper_sun2[@rpm]' or, with a gearbox (a machine "
        f"file), gear names of it; got {gear!r}"
    )


class _Reads:
    """``fit_reads`` / ``transform_reads`` of the classical family: on the class (the registry, the
    commands' choices) what a fixed gear spec reads; on an instance whose gears come from a gearbox, the
    shaft speed of every record too."""

    def __init__(self, *reads: str):
        self.fixed = frozenset(reads)

    def __get__(self, obj, owner=None) -> frozenset[str]:
        if obj is None or fixed_spec(obj.gear) or obj.gearbox is None:
            return self.fixed
        return self.fixed | {SPEED}


class ClassicalIndicators(FeatureFamily):
    """FM0, FM4, M6A, M8A, NA4*, NB4*, energy ratio, sideband level and sideband level factor on the
    record's TSA (``features``: a subset of :data:`STATELESS_CLASSICAL_FEATURES`), of

    - one fixed gear (``gear``: a :class:`GearSpec`, a dict of its fields or ``"paper_sun2[@rpm]"``:
      its rotation frequency fixed): features named ``<indicator>``;
    - the gears of ``gearbox`` (the union's machine or gearbox file, as its dict): ``gear`` a gear name,
      a list of them or None (every gear of it), each with the ``GearSpec`` of
      ``Gearbox.gear_spec_fields(gear, speed_rpm)`` at every record's input speed (the family then
      reads the speed: a tachometer or the records' ``speed_rpm``); features ``<gear>__<indicator>``.

    NA4* and NB4* are normalised by the mean residual and envelope variance of the healthy records seen by
    ``fit`` (``healthy_variances_``: one pair, or one per gear). Records with NaN/inf samples get NaN rows.
    """

    name = "classical"
    description = "classical TSA indicators of a gear or of every gear of a gearbox (FM0, FM4, NA4*, ...)"
    members = STATELESS_CLASSICAL_FEATURES
    fit_reads = _Reads(GEAR, HEALTHY)
    transform_reads = _Reads(GEAR)

    def __init__(
        self,
        fs_hz: float = 5120.0,
        features=STATELESS_CLASSICAL_FEATURES,
        gear=None,
        gearbox=None,
        cache: bool = True,
    ):
        self.fs_hz = fs_hz
        self.features = features
        self.gear = gear
        self.gearbox = gearbox
        self.cache = cache

    def check_params(self) -> None:
        super().check_params()
        unknown = [f for f in self.features if f not in STATELESS_CLASSICAL_FEATURES]
        if unknown or not len(self.features):
            raise InputError(
                f"features: unknown or none {unknown}; allowed: {list(STATELESS_CLASSICAL_FEATURES)}"
            )
        if fixed_spec(self.gear):
            gear_spec(self.gear)
            return
        if self.gearbox is None:
            if self.gear is None:
                raise InputError(
                    f"features {list(self.features)} need gear=GearSpec(...) (rotation frequency, mesh "
                    "order), a dict of GearSpec fields or 'paper_sun2', or a gearbox (a machine file: "
                    "[features] gearbox = ...) whose gears they describe; got gear=None"
                )
            raise InputError(
                f"gear {self.gear!r} is no GearSpec, dict of its fields or 'paper_sun2[@rpm]'; as gear names "
                "it needs their gearbox: give the machine file as [features] gearbox = ... "
                "(FeatureExtractor(gearbox=...))"
            )
        self._gears()

    def _gearbox(self):
        from gearml.physics.gearbox import gearbox_from_dict

        return gearbox_from_dict(self.gearbox, "gearbox")

    def _gears(self) -> tuple[str, ...]:
        """The gear names described (``InputError`` naming the gearbox's gears for an unknown one)."""
        lines = self._gearbox().gear_lines
        if self.gear is None:
            return tuple(lines)
        chosen = [self.gear] if isinstance(self.gear, str) else self.gear
        if not isinstance(chosen, list | tuple) or not chosen or not all(isinstance(g, str) for g in chosen):
            raise InputError(f"gear must be a gear name or a list of them, got {self.gear!r}")
        unknown = [g for g in chosen if g not in lines]
        if unknown or len(set(chosen)) != len(chosen):
            raise InputError(
                f"gearbox {self._gearbox().name!r} has no gear(s) {unknown or 'repeated'} (gear = "
                f"{self.gear!r}); its gears are {list(lines)}"
            )
        return tuple(chosen)

    def _spec(self, gearbox, gear: str, speed_hz: float, samples_per_rev: int | None = None) -> GearSpec:
        fields = gearbox.gear_spec_fields(gear, 60.0 * float(speed_hz))
        return GearSpec(**fields, samples_per_rev=samples_per_rev)

    def _fit(self, X, healthy, speed_hz) -> None:
        healthy_rows = X[healthy]
        finite = np.nan_to_num(healthy_rows[np.isfinite(healthy_rows).all(axis=1)])
        stars = {"na4_star", "nb4_star"} & set(self.features)
        self.healthy_variances_ = None
        if fixed_spec(self.gear):
            self.gear_ = gear_spec(self.gear)
            if stars:
                tsa = time_synchronous_average(finite, self.fs_hz, self.gear_)
                self.healthy_variances_ = tsa_variances(tsa_components(tsa, self.gear_))
            self.feature_names_out_ = names(self.features)
            return
        gearbox = self._gearbox()
        self.gear_ = None
        self.gears_ = self._gears()
        typical = float(np.median(speed_hz))  # the TSA's angle grid, fixed at fit (the same for every record)
        self.samples_per_rev_ = tuple(
            default_samples_per_rev(self.fs_hz, self._spec(gearbox, g, typical).rotation_frequency_hz)
            for g in self.gears_
        )
        if stars:
            variances = []
            speeds = np.asarray(speed_hz)[healthy][np.isfinite(healthy_rows).all(axis=1)]
            for gear, spr in zip(self.gears_, self.samples_per_rev_, strict=True):
                parts = []
                for s, rows in _by_speed(speeds):
                    spec = self._spec(gearbox, gear, s, spr)
                    tsa = time_synchronous_average(finite[rows], self.fs_hz, spec)
                    parts.append(tsa_components(tsa, spec))
                residual = np.concatenate([p.residual for p in parts])
                envelope = np.concatenate([p.envelope for p in parts])
                variances.append((float(residual.var(axis=1).mean()), float(envelope.var(axis=1).mean())))
            self.healthy_variances_ = tuple(variances)
        self.feature_names_out_ = names(f"{g}__{f}" for g in self.gears_ for f in self.features)

    def _compute(self, X, speed_hz) -> np.ndarray:
        finite = np.isfinite(X).all(axis=1)
        out = np.full((len(X), len(self.feature_names_out_)), np.nan)
        if not finite.any():
            return out
        if self.gear_ is not None:
            out[finite] = classical_indicators(
                X[finite], self.fs_hz, self.gear_, features=tuple(self.features),
                healthy_variances=self.healthy_variances_,
            )  # fmt: skip
            return out
        gearbox = self._gearbox()
        rows_ok = np.flatnonzero(finite)
        width = len(self.features)
        for speed, rows in _by_speed(np.asarray(speed_hz)[rows_ok]):  # one speed: one angle grid and length
            rows = rows_ok[rows]
            for i, (gear, spr) in enumerate(zip(self.gears_, self.samples_per_rev_, strict=True)):
                spec = self._spec(gearbox, gear, speed, spr)
                variances = None if self.healthy_variances_ is None else self.healthy_variances_[i]
                try:
                    out[rows, i * width : (i + 1) * width] = classical_indicators(
                        X[rows], self.fs_hz, spec, features=tuple(self.features), healthy_variances=variances
                    )
                except ValueError as exc:  # naming the gear: one turning less than once a record, ...
                    if not is_expected(exc):
                        raise
                    raise InputError(f"classical indicators of gear {gear!r}: {exc}") from None
        return out


def _by_speed(speed_hz: np.ndarray):
    """(speed, row indices) of every distinct speed, in order of first appearance."""
    speeds, first, inverse = np.unique(speed_hz, return_index=True, return_inverse=True)
    for k in np.argsort(first):
        yield float(speeds[k]), np.flatnonzero(inverse == k)
