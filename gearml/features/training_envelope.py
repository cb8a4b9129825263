"""The training envelope: how far records and operating conditions may lie from the training data before
an exported model refuses to assess them.

A classifier answers for any input, with confidence. A recording in the wrong unit (g for m/s², mV for
V), of another machine, from a broken sensor or of damage beyond anything in training then gets a
label it has no ground for. :class:`TrainingEnvelope` keeps, per vibration channel, the range of the
paper's indicators (:data:`gearml.features.indicators.PAPER_FEATURES` but skewness; the mean removed as
every gearml feature removes it: a DC offset, such as gravity on a DC-coupled accelerometer, changes no
answer and is not refused) over the training records, and the range of every numeric operating
condition. A record is outside when one indicator lies beyond its range by more than a factor
:data:`ENVELOPE_FACTOR` (the indicators are positive by definition; a ratio scale), or is undefined (a
constant or all-zero channel); the impulsiveness indicators (:data:`IMPULSE_INDICATORS`) are bounded
below only, and skewness not at all: a fault more impulsive than any in training (a broken tooth after
cracks) must reach the classifier rather than be refused, and a unit mix-up does not change them. A
condition is outside beyond the factor too.

The factor is set by what the envelope must let through: recordings at an operating condition that
the training data did not cover. Fitted with one condition held out, the held-out records lie within
these factors of the rest (``python benchmarks/envelope_margin.py``): SpectraQuest, one load out,
1.13; PHM 2009, one speed out 1.40, one load class out 1.49; the default simulation, one load out 1.67,
except the 0 N·m fold at 18.8 (the sun 2 torsional RMS: the teeth separate there, a regime no other
load shows). ``ENVELOPE_FACTOR = 4`` passes every one of the real ones and still refuses every record
of those recordings in another unit (×9.81, g for m/s²; ×1000), and half of the simulated ones ×9.81.
What it cannot see: a recording whose indicators all lie in the range, such as white noise of the
training level, or a damaged machine's recording given as its own healthy baseline.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from gearml.conditions import NUMERIC_CONDITIONS
from gearml.errors import InputError

#: How far beyond the training range a record's indicator or a condition may lie (see the module doc).
ENVELOPE_FACTOR = 4.0
#: Scale-free indicators of impulsiveness, bounded below only (see the module docstring).
IMPULSE_INDICATORS = ("kurtosis", "crest", "clearance", "shape", "impulse")
#: Indicators left out: skewness takes either sign and grows with asymmetric impulses (damage).
UNBOUNDED_INDICATORS = ("skewness",)


@dataclass(frozen=True)
class TrainingEnvelope:
    """Ranges of the training data (see the module docstring): ``feature_names``
    (``<channel>__<indicator>``) and their training ``low``/``high``; ``conditions``: column ->
    (low, high) in its unit (rpm, N·m, %); the sampling rate ``fs_hz`` (Hz), channels and tachometer
    channel of the records."""

    fs_hz: float
    channel_names: tuple[str, ...]
    tachometer_channel: str | None
    feature_names: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]
    conditions: dict[str, tuple[float, float]] = field(default_factory=dict)
    factor: float = ENVELOPE_FACTOR

    def __post_init__(self) -> None:
        n = len(self.feature_names)
        if not n or not (len(self.low) == len(self.high) == n):
            raise InputError("envelope: feature_names, low and high must be of one non-zero length")
        values = [*self.low, *self.high, *(v for pair in self.conditions.values() for v in pair)]
        if not all(isinstance(v, float) and math.isfinite(v) for v in values):
            raise InputError("envelope: every bound must be a finite number")
        if not (math.isfinite(self.factor) and self.factor >= 1.0):
            raise InputError(f"envelope: factor must be >= 1, got {self.factor!r}")

    @classmethod
    def fit(
        cls,
        records: np.ndarray,
        fs_hz: float,
        channel_names: Sequence[str],
        tachometer_channel: str | None = None,
        conditions: pd.DataFrame | None = None,
    ) -> TrainingEnvelope:
        """The envelope of training ``records`` (n, n_channels * n_samples) and their ``conditions``."""
        names, values = _indicators(records, fs_hz, channel_names, tachometer_channel)
        finite = np.where(np.isfinite(values), values, np.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN column: no range, skipped
            low, high = np.nanmin(finite, axis=0), np.nanmax(finite, axis=0)
        kept = [n.rsplit("__", 1)[-1] not in UNBOUNDED_INDICATORS for n in names]
        keep = np.isfinite(low) & np.isfinite(high) & np.asarray(kept)
        ranges = {}
        for column in NUMERIC_CONDITIONS:
            if conditions is not None and column in conditions:
                known = pd.to_numeric(conditions[column], errors="coerce").dropna()
                if len(known):
                    ranges[column] = (float(known.min()), float(known.max()))
        return cls(
            fs_hz=float(fs_hz),
            channel_names=tuple(channel_names),
            tachometer_channel=tachometer_channel,
            feature_names=tuple(n for n, k in zip(names, keep, strict=True) if k),
            low=tuple(float(v) for v in low[keep]),
            high=tuple(float(v) for v in high[keep]),
            conditions=ranges,
        )

    def allowed(self) -> pd.DataFrame:
        """Per feature: training ``low``/``high`` and the ``lowest``/``highest`` value a record may have."""
        low, high = np.asarray(self.low), np.asarray(self.high)
        return pd.DataFrame(
            {
                "low": low,
                "high": high,
                "lowest": low / self.factor,
                "highest": np.where(self._bounded_above(), high * self.factor, np.inf),
            },
            index=pd.Index(self.feature_names, name="feature"),
        )

    def _bounded_above(self) -> np.ndarray:
        """Per feature: whether it has an upper bound (all but :data:`IMPULSE_INDICATORS`)."""
        return np.array([n.rsplit("__", 1)[-1] not in IMPULSE_INDICATORS for n in self.feature_names])

    def excess(self, records: np.ndarray) -> pd.DataFrame:
        """Per record (rows) and feature (columns): the least factor that would admit it (value / high,
        or low / value), 1 inside the training range; NaN where the indicator is undefined."""
        return pd.DataFrame(self._measure(records)[1], columns=list(self.feature_names))

    def _measure(self, records) -> tuple[np.ndarray, np.ndarray]:
        """The envelope's features of ``records`` and their excess (see :meth:`excess`)."""
        names, values = _indicators(records, self.fs_hz, self.channel_names, self.tachometer_channel)
        v = values[:, [names.index(n) for n in self.feature_names]]
        low, high = np.asarray(self.low), np.asarray(self.high)
        with np.errstate(divide="ignore", invalid="ignore"):
            above = np.where(self._bounded_above(), v / high, 1.0)
            below = np.where(v > 0, low / v, np.inf)
            out = np.maximum(np.maximum(above, below), 1.0)
        out[~np.isfinite(v)] = np.nan
        return v, out

    def outside(self, records: np.ndarray, conditions: pd.DataFrame | None = None) -> pd.DataFrame:
        """One row per record outside the envelope: ``record`` (index), ``what`` (the feature or condition
        farthest outside), ``value``, ``lowest``, ``highest`` (what ``value`` may be); empty when every
        record is inside."""
        values, excess = self._measure(records)
        bounds = self.allowed()
        rows = []
        for r, row in enumerate(excess):
            if np.isnan(row).any() or row.max() > self.factor:
                j = int(np.argmax(np.where(np.isnan(row), np.inf, row)))
                feature = self.feature_names[j]
                lowest, highest = bounds.loc[feature, ["lowest", "highest"]].astype(float)
                rows.append((r, feature, float(values[r, j]), lowest, highest))
                continue
            for name, (low, high) in self.conditions.items():
                if conditions is None or name not in conditions:
                    continue
                v = pd.to_numeric(pd.Series([conditions[name].iloc[r]]), errors="coerce").iloc[0]
                if pd.notna(v) and not (low / self.factor <= v <= high * self.factor):
                    rows.append((r, name, float(v), low / self.factor, high * self.factor))
                    break
        return pd.DataFrame(rows, columns=["record", "what", "value", "lowest", "highest"])

    def to_dict(self) -> dict:
        return {
            "fs_hz": self.fs_hz,
            "channel_names": list(self.channel_names),
            "tachometer_channel": self.tachometer_channel,
            "feature_names": list(self.feature_names),
            "low": list(self.low),
            "high": list(self.high),
            "conditions": {k: list(v) for k, v in self.conditions.items()},
            "factor": self.factor,
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> TrainingEnvelope:
        """The envelope of :meth:`to_dict` (a model file's JSON), its types checked."""
        try:
            conditions = {str(k): (float(a), float(b)) for k, (a, b) in dict(data["conditions"]).items()}
            tach = data["tachometer_channel"]
            return cls(
                fs_hz=float(data["fs_hz"]),
                channel_names=tuple(_strings(data["channel_names"])),
                tachometer_channel=None if tach is None else str(tach),
                feature_names=tuple(_strings(data["feature_names"])),
                low=tuple(float(v) for v in data["low"]),
                high=tuple(float(v) for v in data["high"]),
                conditions=conditions,
                factor=float(data["factor"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"envelope: not a training envelope ({exc})") from exc


def _strings(values) -> list[str]:
    if not isinstance(values, list) or not all(isinstance(v, str) for v in values):
        raise TypeError("expected a list of names")
    return values


def _indicators(records, fs_hz: float, channel_names: Sequence[str], tachometer_channel: str | None):
    """The paper's indicators of every vibration channel, the mean removed: (names, (n_records, n) array)."""
    from .indicators import FeatureWarning
    from .transformer import FeatureExtractor

    extractor = FeatureExtractor(
        fs_hz=fs_hz,
        n_channels=len(channel_names),
        channel_names=list(channel_names),
        features="paper",
        remove_mean=True,
        tachometer_channel=tachometer_channel,
        on_invalid="nan",
        cache=False,
    )
    records = np.asarray(records, dtype=np.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FeatureWarning)  # undefined indicators are NaN: outside
        values = extractor.fit(records).transform(records)
    return list(extractor.get_feature_names_out()), np.asarray(values, dtype=np.float64)
