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
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from gearml.conditions import NUMERIC_CONDITIONS
from gearml.errors import InputError

#: How far beyond the training range a record's indicator may lie (see the module docstring).
ENVELOPE_FACTOR = 4.0
#: How far beyond its training range a stated operating condition may lie (a ratio: [low / f, high · f]).
CONDITION_FACTOR = 1.25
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
    signature: SignalSignature | None = None
    condition_factor: float = CONDITION_FACTOR

    def __post_init__(self) -> None:
        n = len(self.feature_names)
        if not n or not (len(self.low) == len(self.high) == n):
            raise InputError("envelope: feature_names, low and high must be of one non-zero length")
        values = [*self.low, *self.high, *(v for pair in self.conditions.values() for v in pair)]
        if not all(isinstance(v, float) and math.isfinite(v) for v in values):
            raise InputError("envelope: every bound must be a finite number")
        for name in ("factor", "condition_factor"):
            value = getattr(self, name)
            if not (isinstance(value, float) and math.isfinite(value) and value >= 1.0):
                raise InputError(f"envelope: {name} must be >= 1, got {value!r}")

    @classmethod
    def fit(
        cls,
        records: np.ndarray,
        fs_hz: float,
        channel_names: Sequence[str],
        tachometer_channel: str | None = None,
        conditions: pd.DataFrame | None = None,
    ) -> TrainingEnvelope:
        """The envelope of training ``records`` (n, n_channels * n_samples) and their ``conditions``, with
        the records' :class:`SignalSignature`."""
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
            signature=SignalSignature.fit(
                records,
                fs_hz,
                channel_names,
                tachometer_channel,
                conditions,
                dict(zip(names, values.T, strict=True)),
            ),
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
                lowest, highest = low / self.condition_factor, high * self.condition_factor
                if pd.notna(v) and not (lowest <= v <= highest):
                    rows.append((r, name, float(v), lowest, highest))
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
            "condition_factor": self.condition_factor,
            "signature": None if self.signature is None else self.signature.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> TrainingEnvelope:
        """The envelope of :meth:`to_dict` (a model file's JSON), its types checked."""
        try:
            conditions = {str(k): (float(a), float(b)) for k, (a, b) in dict(data["conditions"]).items()}
            tach = data["tachometer_channel"]
            signature = data.get("signature")  # None in a model saved before signatures
            return cls(
                fs_hz=float(data["fs_hz"]),
                channel_names=tuple(_strings(data["channel_names"])),
                tachometer_channel=None if tach is None else str(tach),
                feature_names=tuple(_strings(data["feature_names"])),
                low=tuple(float(v) for v in data["low"]),
                high=tuple(float(v) for v in data["high"]),
                conditions=conditions,
                factor=float(data["factor"]),
                # a model saved before the condition factor checked its conditions with the indicators'
                condition_factor=float(data.get("condition_factor", data["factor"])),
                signature=None if signature is None else SignalSignature.from_dict(signature),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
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


# -- the signal signature ---------------------------------------------------------------------------------
#: Natural-log step of the log-frequency grid the spectral lines are compared on (0.5 % in frequency).
LINE_GRID_STEP = 0.005
#: The lowest frequency of that grid (Hz; at least 4 spectral lines) and its top (a fraction of fs).
LINE_LOW_HZ, LINE_TOP_FRACTION = 10.0, 0.45
#: Half width of the running mean a line stands out from (octaves).
LINE_WHITENING_OCTAVES = 1.0 / 6.0
#: Lowest 1/3-octave band of the spectral shape (Hz) and the spread floor of a band's level (dB).
SHAPE_LOW_HZ, SHAPE_FLOOR_DB = 20.0, 1.0
_CHUNK = 128  # records per spectrum block (bounds the memory of a long recording's spectra)


def _rounded(values) -> tuple[float, ...]:
    return tuple(float(f"{v:.5g}") for v in np.asarray(values, dtype=float).ravel())


@dataclass(frozen=True)
class SpectralMeasures:
    """Per record and vibration channel: ``lines`` (n_channels, n_records, n_grid) whitened log amplitude
    on the log-frequency grid, ``shape`` (n_channels, n_records, n_bands) 1/3-octave band levels relative
    to the record's power (dB) and ``level`` (n_channels, n_records) the record's power (dB)."""

    lines: np.ndarray
    shape: np.ndarray
    level: np.ndarray


def line_grid_hz(fs_hz: float, n_samples: int) -> np.ndarray:
    """The log-frequency grid (Hz) the spectral lines are compared on for records of ``n_samples``."""
    low = max(LINE_LOW_HZ, 4.0 * fs_hz / n_samples)
    top = LINE_TOP_FRACTION * fs_hz
    if top <= low * 2:
        return np.empty(0)
    return np.exp(np.arange(math.log(low), math.log(top), LINE_GRID_STEP))


def shape_band_edges_hz(fs_hz: float, n_samples: int) -> np.ndarray:
    """1/3-octave band edges (Hz, centres 1000·2^(k/3)) from ``SHAPE_LOW_HZ`` (or 4 spectral lines) to
    0.45 fs, each at least two spectral lines wide."""
    df = fs_hz / n_samples
    k = np.arange(-40, 40)
    edges = 1000.0 * 2.0 ** ((k - 0.5) / 3.0)
    edges = edges[(edges >= max(SHAPE_LOW_HZ, 4 * df)) & (edges <= LINE_TOP_FRACTION * fs_hz)]
    keep = [edges[0]] if len(edges) else []
    for e in edges[1:]:
        if e - keep[-1] >= 2 * df:
            keep.append(e)
    return np.asarray(keep)


def measure_spectra(records, fs_hz: float, channel_names, vibration, band_edges_hz) -> SpectralMeasures:
    """The :class:`SpectralMeasures` of ``records`` (n, n_channels * n_samples) for the ``vibration``
    channels (names among ``channel_names``): Hann-windowed power spectra, the mean removed; each cell of
    the line grid takes the loudest spectral line inside it (a cell narrower than a line, the log
    amplitude interpolated at its centre), less its running mean over ±1/6 octave (only lines stand out)."""
    from scipy.ndimage import uniform_filter1d

    records = np.asarray(records, dtype=np.float64)
    channel_names = list(channel_names)
    n = records.shape[1] // len(channel_names)
    freqs = np.fft.rfftfreq(n, 1.0 / fs_hz)
    grid = line_grid_hz(fs_hz, n)
    if not len(grid):  # a rate too low for lines above LINE_LOW_HZ: no line grid
        grid = np.array([LINE_LOW_HZ])
    edges = np.exp(np.append(np.log(grid) - LINE_GRID_STEP / 2, math.log(grid[-1]) + LINE_GRID_STEP / 2))
    first, last = np.searchsorted(freqs, edges[:-1]), np.searchsorted(freqs, edges[1:])
    has_bin = last > first
    position = np.interp(grid, freqs, np.arange(len(freqs)))
    low_bin = np.clip(np.floor(position).astype(int), 0, len(freqs) - 2)
    weight = position - low_bin
    half = max(1, int(round(LINE_WHITENING_OCTAVES * math.log(2) / LINE_GRID_STEP)))
    band_bins = np.searchsorted(freqs, band_edges_hz)
    window = np.hanning(n + 2)[1:-1]
    columns = [channel_names.index(c) for c in vibration]
    lines = np.zeros((len(columns), len(records), len(grid)), dtype=np.float32)
    shape = np.zeros((len(columns), len(records), max(len(band_bins) - 1, 0)))
    level = np.zeros((len(columns), len(records)))
    for i, c in enumerate(columns):
        for start in range(0, len(records), _CHUNK):
            x = records[start : start + _CHUNK, c * n : (c + 1) * n]
            rows = slice(start, start + len(x))
            power = np.abs(np.fft.rfft((x - x.mean(axis=1, keepdims=True)) * window, axis=1)) ** 2
            total = np.maximum(power.sum(axis=1), 1e-300)[:, None]
            level[i, rows] = 10 * np.log10(total[:, 0])
            if len(band_bins) > 1:
                cumulative = np.concatenate([np.zeros((len(x), 1)), np.cumsum(power, axis=1)], axis=1)
                bands = cumulative[:, band_bins[1:]] - cumulative[:, band_bins[:-1]]
                shape[i, rows] = 10 * np.log10(np.maximum(bands / total, 1e-15))
            log_amp = 0.5 * np.log(np.maximum(power, total * 1e-15))
            pooled = log_amp[:, low_bin] * (1 - weight) + log_amp[:, low_bin + 1] * weight
            if has_bin.any():
                stop = last[has_bin][-1]
                pooled[:, has_bin] = np.maximum.reduceat(log_amp[:, :stop], first[has_bin], axis=1)
            base = uniform_filter1d(pooled, 2 * half + 1, axis=1, mode="nearest")
            lines[i, rows] = np.maximum(pooled - base, 0.0)
    return SpectralMeasures(lines, shape, level)


@dataclass(frozen=True)
class SpeedMatch:
    """Per record: the mean over the vibration channels of the correlation (Pearson's) between the
    record's lines and the training template shifted to each candidate input speed (``score``
    (n_records, n_speeds)), and the candidate speeds (``speeds_rpm``, ascending on a log grid)."""

    speeds_rpm: np.ndarray
    score: np.ndarray

    def best(self) -> tuple[np.ndarray, np.ndarray]:
        """Per record: the speed whose lines match best (rpm) and that match."""
        j = np.argmax(self.score, axis=1)
        return self.speeds_rpm[j], self.score[np.arange(len(j)), j]

    def at(self, speed_rpm: np.ndarray, tolerance: float) -> np.ndarray:
        """Per record: the best match within ``speed_rpm`` (one per record) × / ÷ (1 + ``tolerance``);
        NaN where the speed is unknown or outside the candidates."""
        out = np.full(len(self.score), np.nan)
        for r, s in enumerate(np.asarray(speed_rpm, dtype=float)):
            near = np.abs(np.log(self.speeds_rpm / s)) <= math.log1p(tolerance) if s > 0 else None
            if near is not None and near.any():
                out[r] = self.score[r, near].max()
        return out


@dataclass(frozen=True)
class SignalSignature:
    """The spectra of the training records (see the module docstring), per vibration channel (``channels``):

    - ``template``: per channel, the mean whitened log amplitude of the lines (:func:`measure_spectra`)
      of the training records aligned at ``reference_speed_rpm`` (each record shifted by its own
      ``speed_rpm``), ``template_start`` its first grid index at that speed; ``speeds_rpm`` the training
      speeds' range and ``line_match`` the lowest match of a training record at its own speed (None
      without known training speeds: no template);
    - ``shape_mean``/``shape_sd`` per channel and 1/3-octave band (``band_edges_hz``), ``level_mean``/
      ``level_sd`` per channel (dB): what a channel of that name looks like;
    - ``levels_by_condition``: per numeric condition with two or more training values, the values and
      per value and channel the lowest and highest RMS (``low``/``high``, the channel's unit).
    """

    fs_hz: float
    n_samples: int
    channels: tuple[str, ...]
    band_edges_hz: tuple[float, ...]
    shape_mean: tuple[tuple[float, ...], ...]
    shape_sd: tuple[tuple[float, ...], ...]
    level_mean: tuple[float, ...]
    level_sd: tuple[float, ...]
    template: tuple[tuple[float, ...], ...] | None = None
    template_start: int = 0
    reference_speed_rpm: float | None = None
    speeds_rpm: tuple[float, float] | None = None
    line_match: float | None = None
    levels_by_condition: dict = field(default_factory=dict)

    @classmethod
    def fit(
        cls, records, fs_hz, channel_names, tachometer_channel, conditions, indicators
    ) -> SignalSignature | None:
        """The signature of training ``records`` and their ``conditions`` (``indicators``: the envelope's
        ``<channel>__<indicator>`` -> values per record); None for records too short to describe."""
        channel_names = list(channel_names)
        vibration = [c for c in channel_names if c != tachometer_channel]
        records = np.asarray(records, dtype=np.float64)
        n = records.shape[1] // len(channel_names)
        edges = shape_band_edges_hz(fs_hz, n)
        if len(edges) < 3 or not len(line_grid_hz(fs_hz, n)):
            return None
        measures = measure_spectra(records, fs_hz, channel_names, vibration, edges)
        shape = measures.shape.mean(axis=1)
        spread = measures.shape.std(axis=1)
        template, start, reference, speeds, floor = None, 0, None, None, None
        speed = np.full(len(records), np.nan)
        if conditions is not None and "speed_rpm" in conditions:
            speed = pd.to_numeric(conditions["speed_rpm"], errors="coerce").to_numpy(dtype=float)
        known = np.isfinite(speed) & (speed > 0)
        if known.sum() >= 2:
            reference = float(np.exp(np.mean(np.log(speed[known]))))
            shifts = np.round(np.log(speed[known] / reference) / LINE_GRID_STEP).astype(int)
            n_grid = measures.lines.shape[2]
            start, stop = int(max(0, -shifts.min())), int(n_grid - max(0, shifts.max()))
            if stop - start >= 20:
                lines = measures.lines[:, known]
                aligned = np.stack(
                    [lines[:, i, start + k : stop + k] for i, k in enumerate(shifts)], axis=1
                ).mean(axis=1)
                if np.all(aligned.sum(axis=1) > 0):
                    template = tuple(_rounded(row) for row in aligned)
                    speeds = (float(speed[known].min()), float(speed[known].max()))
        signature = cls(
            fs_hz=float(fs_hz),
            n_samples=int(n),
            channels=tuple(vibration),
            band_edges_hz=_rounded(edges),
            shape_mean=tuple(_rounded(row) for row in shape),
            shape_sd=tuple(_rounded(row) for row in spread),
            level_mean=_rounded(measures.level.mean(axis=1)),
            level_sd=_rounded(measures.level.std(axis=1)),
            template=template,
            template_start=start,
            reference_speed_rpm=None if template is None else reference,
            speeds_rpm=speeds,
            levels_by_condition=_levels_by_condition(conditions, vibration, indicators),
        )
        if template is not None:  # the lowest match of a training record at its own speed
            match = signature.speed_match(measures.lines[:, known], speeds)
            floor = float(np.nanmin(match.at(speed[known], 0.02)))
            signature = replace(signature, line_match=float(f"{floor:.5g}"))
        return signature

    def speed_match(
        self, lines: np.ndarray, around_rpm: tuple[float, float], factor: float = 4.0
    ) -> SpeedMatch:
        """How well ``lines`` (:attr:`SpectralMeasures.lines`, the channels of :attr:`channels`) match the
        template at every input speed from ``around_rpm[0] / factor`` to ``around_rpm[1] * factor``
        (those whose template lies at least half inside the grid)."""
        template = np.asarray(self.template, dtype=float)
        n_grid, length = lines.shape[2], template.shape[1]
        low, high = around_rpm[0] / factor, around_rpm[1] * factor
        k_low = int(np.floor(np.log(low / self.reference_speed_rpm) / LINE_GRID_STEP))
        k_high = int(np.ceil(np.log(high / self.reference_speed_rpm) / LINE_GRID_STEP))
        shifts = np.arange(k_low, k_high + 1)
        offsets = self.template_start + shifts  # grid index of the template's first point at each speed
        overlap = np.minimum(offsets + length, n_grid) - np.maximum(offsets, 0)
        keep = overlap >= length / 2
        shifts, offsets = shifts[keep], offsets[keep]
        size = 1 << int(np.ceil(np.log2(n_grid + length)))
        score = np.zeros((lines.shape[1], len(shifts)))
        a, b = np.clip(offsets, 0, n_grid), np.clip(offsets + length, 0, n_grid)
        for c in range(len(self.channels)):  # Pearson's correlation of the template and each window
            x = lines[c].astype(np.float64)
            t = template[c] - template[c].mean()
            correlation = np.fft.irfft(
                np.fft.rfft(x, size, axis=1) * np.conj(np.fft.rfft(t, size)), size, axis=1
            )[:, offsets % size]
            total = np.concatenate([np.zeros((len(x), 1)), np.cumsum(x, axis=1)], axis=1)
            energy = np.concatenate([np.zeros((len(x), 1)), np.cumsum(x**2, axis=1)], axis=1)
            inside = total[:, b] - total[:, a]
            spread = np.maximum(energy[:, b] - energy[:, a] - inside**2 / length, 0.0)
            norm = np.sqrt(spread) * np.linalg.norm(t)
            score += np.where(norm > 0, correlation / np.where(norm > 0, norm, 1.0), 0.0)
        speeds = self.reference_speed_rpm * np.exp(shifts * LINE_GRID_STEP)
        return SpeedMatch(speeds, score / len(self.channels))

    def to_dict(self) -> dict:
        return {
            "fs_hz": self.fs_hz,
            "n_samples": self.n_samples,
            "channels": list(self.channels),
            "band_edges_hz": list(self.band_edges_hz),
            "shape_mean": [list(r) for r in self.shape_mean],
            "shape_sd": [list(r) for r in self.shape_sd],
            "level_mean": list(self.level_mean),
            "level_sd": list(self.level_sd),
            "template": None if self.template is None else [list(r) for r in self.template],
            "template_start": self.template_start,
            "reference_speed_rpm": self.reference_speed_rpm,
            "speeds_rpm": None if self.speeds_rpm is None else list(self.speeds_rpm),
            "line_match": self.line_match,
            "levels_by_condition": self.levels_by_condition,
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> SignalSignature:
        """The signature of :meth:`to_dict`, its types and shapes checked (``InputError``)."""
        try:
            channels = tuple(_strings(data["channels"]))

            def rows(key, width=None):
                out = tuple(_finite(r) for r in data[key])
                if len(out) != len(channels) or (width is not None and any(len(r) != width for r in out)):
                    raise ValueError(f"{key}: one row per channel expected")
                return out

            edges = _finite(data["band_edges_hz"])
            template = data["template"]
            speeds = data["speeds_rpm"]
            levels = {}
            for column, table in dict(data["levels_by_condition"]).items():
                values = _finite(table["values"])
                low = tuple(_finite(r) for r in table["low"])
                high = tuple(_finite(r) for r in table["high"])
                if len(low) != len(values) or len(high) != len(values):
                    raise ValueError(f"levels_by_condition {column}: one row per value expected")
                levels[str(column)] = {
                    "values": list(values),
                    "low": [list(r) for r in low],
                    "high": [list(r) for r in high],
                }
            signature = cls(
                fs_hz=float(data["fs_hz"]),
                n_samples=int(data["n_samples"]),
                channels=channels,
                band_edges_hz=edges,
                shape_mean=rows("shape_mean", len(edges) - 1),
                shape_sd=rows("shape_sd", len(edges) - 1),
                level_mean=_finite(data["level_mean"]),
                level_sd=_finite(data["level_sd"]),
                template=None if template is None else rows("template"),
                template_start=int(data["template_start"]),
                reference_speed_rpm=None
                if data["reference_speed_rpm"] is None
                else float(data["reference_speed_rpm"]),
                speeds_rpm=None if speeds is None else tuple(_finite(speeds)),
                line_match=None if data["line_match"] is None else float(data["line_match"]),
                levels_by_condition=levels,
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise InputError(f"envelope: not a signal signature ({exc})") from exc
        return signature


def _finite(values) -> tuple[float, ...]:
    if not isinstance(values, list | tuple):
        raise TypeError("expected a list of numbers")
    out = tuple(float(v) for v in values)
    if not all(math.isfinite(v) for v in out):
        raise ValueError("a value is not finite")
    return out


def _levels_by_condition(conditions, vibration, indicators) -> dict:
    """Per numeric condition with two or more training values: the values and per value and channel the
    lowest and highest RMS of the training records at that value."""
    out = {}
    if conditions is None:
        return out
    rms = {c: np.asarray(indicators.get(f"{c}__rms", []), dtype=float) for c in vibration}
    if any(len(v) != len(conditions) for v in rms.values()):
        return out
    for column in NUMERIC_CONDITIONS:
        if column not in conditions:
            continue
        values = pd.to_numeric(conditions[column], errors="coerce").to_numpy(dtype=float)
        distinct = np.unique(values[np.isfinite(values)])
        if len(distinct) < 2:
            continue
        low, high = [], []
        for v in distinct:
            at = values == v
            low.append(_rounded([np.nanmin(rms[c][at]) for c in vibration]))
            high.append(_rounded([np.nanmax(rms[c][at]) for c in vibration]))
        out[column] = {
            "values": list(_rounded(distinct)),
            "low": [list(r) for r in low],
            "high": [list(r) for r in high],
        }
    return out
