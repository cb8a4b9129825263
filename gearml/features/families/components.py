"""Signatures of every gear, bearing and shaft of a gearbox at its own orders, of one channel
(:func:`gearml.features.components.component_signatures`)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from gearml.errors import InputError
from gearml.physics.gearbox import gearbox_from_dict

from ..components import (
    MACHINE,
    RAISED_BY_DAMAGE,
    SIGNATURE_GROUPS,
    component_signatures,
    signature_plan,
    tracked_angle,
    tracking_line,
)
from .base import ANGLE, GEARBOX, HEALTHY, SPEED, FeatureFamily, names


class ComponentSignatures(FeatureFamily):
    """``<component>__<signature>`` for every gear, turning shaft and bearing of the ``gearbox`` (the
    dict of a gearbox file) and ``machine__<signature>`` (``gearml.features.components``: TSA of each
    rotation with the faster rotations' content removed, residual and difference signals, mesh
    sidebands at the gear's own shaft order, AM/FM of its mesh bands, bearing envelope orders, machine
    statistics). The input shaft's angle: the one the union gives (``angle_rev``: the tachometer's, else
    the phase of a mesh line of its best channel); given none at ``fit``, the family tracks the mesh
    harmonic that stands highest above its neighbourhood in its own healthy training records
    (``tracking_order_``, input orders, :func:`gearml.features.components.tracking_line`).
    ``fit`` also fixes which rotations get a TSA: those turning at least ``min_revolutions`` times in a
    record at the slowest training speed (``synchronous_components_``)."""

    name = "component_signatures"
    description = (
        "signatures of every gear, bearing and shaft of a gearbox at its own orders (needs its speed; "
        "the tachometer's angle when there is one)"
    )
    fit_reads = frozenset({GEARBOX, HEALTHY, SPEED, ANGLE})
    transform_reads = frozenset({GEARBOX, SPEED, ANGLE})

    def __init__(self, fs_hz: float = 5120.0, gearbox=None, min_revolutions: float = 4.0, cache: bool = True):
        self.fs_hz = fs_hz
        self.gearbox = gearbox
        self.min_revolutions = min_revolutions
        self.cache = cache

    def check_params(self) -> None:
        super().check_params()
        if self.gearbox is None:
            raise InputError(
                "features 'component_signatures' need a gearbox (a gearbox TOML file or its dict)"
            )
        gearbox = gearbox_from_dict(self.gearbox, "gearbox")
        names_ = set(gearbox.gear_lines) | set(gearbox.shaft_orders) | set(gearbox.bearing_orders)
        if MACHINE in names_:
            raise InputError(f"gearbox {gearbox.name!r}: the component name {MACHINE!r} is reserved")
        if not (np.isfinite(self.min_revolutions) and self.min_revolutions >= 1):
            raise InputError(f"min_revolutions must be >= 1, got {self.min_revolutions!r}")

    def _gearbox(self):
        return gearbox_from_dict(self.gearbox, "gearbox")

    def _plan(self):
        gearbox = self._gearbox()
        plan = signature_plan(gearbox, slowest_hz=1.0, record_s=np.inf)
        keep = set(self.synchronous_components_)
        rotations = tuple(r for r in plan.rotations if set(r.gears + r.shafts) & keep)
        return type(plan)(gearbox, rotations, plan.shafts, plan.all_ratios)

    def _fit(self, X, healthy, speed_hz, angle_rev=None) -> None:
        gearbox = self._gearbox()
        record_s = (X.shape[1] - 1) / self.fs_hz
        self.tracking_order_ = None
        self.tracking_prominence_ = None
        self.speed_scale_ = 1.0
        if angle_rev is None:
            _, self.tracking_order_, self.tracking_prominence_, self.speed_scale_ = tracking_line(
                [X[healthy]], self.fs_hz, speed_hz[healthy], gearbox
            )
            slowest = float(np.min(speed_hz)) * self.speed_scale_
        else:
            slowest = float(np.min((angle_rev[:, -1] - angle_rev[:, 0]) / record_s))
        plan = signature_plan(
            gearbox, slowest_hz=slowest, record_s=record_s, min_revolutions=self.min_revolutions
        )
        self.synchronous_components_ = tuple(c for r in plan.rotations for c in r.gears + r.shafts)
        self.feature_names_out_ = names(self._plan().names())

    def _compute(self, X, speed_hz, angle_rev=None) -> np.ndarray:
        if angle_rev is None:
            if self.tracking_order_ is None:
                raise InputError(
                    "component_signatures was fitted with the tachometer's angle: the records need it too"
                )
            speed = np.asarray(speed_hz, dtype=float) * self.speed_scale_
            angle_rev = tracked_angle(X, self.fs_hz, speed, self.tracking_order_, self._gearbox())
        values = component_signatures(X, self.fs_hz, angle_rev, self._plan())
        return np.column_stack([values[n] for n in self.feature_names_out_])

    def signature_table(self) -> pd.DataFrame:
        """One row per feature: ``feature``, ``component``, ``kind`` (gear, shaft, bearing, machine),
        ``signature``, ``group`` (local, modulation, lines, shaft, bearing, machine_stats, machine_hf) and
        ``raised_by_damage`` (a fault can only raise it)."""
        plan = self._plan()
        kinds = plan.kinds()
        rows = []
        for name in self.feature_names_out_:
            component, _, signature = str(name).partition("__")
            kind = kinds[component]
            rows.append(
                {
                    "feature": str(name),
                    "component": component,
                    "kind": kind,
                    "signature": signature,
                    "group": SIGNATURE_GROUPS[(kind, signature)],
                    "raised_by_damage": (kind, signature) in RAISED_BY_DAMAGE,
                }
            )
        return pd.DataFrame(rows)
