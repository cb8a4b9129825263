"""``FeatureExtractor`` (scikit-learn transformer over raw records) and ``feature_frame(dataset)``."""

from __future__ import annotations

import secrets
from collections import OrderedDict

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from gearml.datasets.metadata import known
from gearml.errors import InputError, MissingConditionError, UndefinedRecordsError
from gearml.physics.gearbox import gearbox_from_dict
from gearml.signals.bands import (
    THIRD_OCTAVE_HALF_WIDTH,
    band_names,
    band_powers,
    third_octave_bands,
    third_octave_order_bands,
)
from gearml.signals.speed import speed_from_spectrum
from gearml.signals.tachometer import pulse_times

from .angle import angle_feature_names, angle_features, choose_band
from .classical import (
    STATELESS_CLASSICAL_FEATURES,
    GearSpec,
    baseline_variances,
    classical_indicators,
    time_synchronous_average,
    tsa_components,
)
from .indicators import PAPER_FEATURES, IndicatorConventions, paper_indicators

__all__ = ["FeatureExtractor", "feature_frame", "resolve_features"]

#: Feature families whose columns depend on the fitted state (band plan, gearbox): tokens in ``features``.
ORDER_BANDS = "order_bands"
HZ_BANDS = "hz_bands"
ANGLE = "angle"
FAMILIES = (ORDER_BANDS, HZ_BANDS, ANGLE)

FEATURE_SETS = {
    "paper": PAPER_FEATURES,
    "classical": STATELESS_CLASSICAL_FEATURES,
    "all": PAPER_FEATURES + STATELESS_CLASSICAL_FEATURES,
    ORDER_BANDS: (ORDER_BANDS,),
    HZ_BANDS: (HZ_BANDS,),
    ANGLE: (ANGLE,),
}


def resolve_features(features) -> tuple[str, ...]:
    """Feature names (and family tokens) of a set name (``"paper"``, ``"classical"``, ``"all"``,
    ``"order_bands"``, ``"hz_bands"``, ``"angle"``) or a list of names and tokens."""
    if isinstance(features, str):
        if features not in FEATURE_SETS:
            raise ValueError(
                f"features must be one of {list(FEATURE_SETS)} or a list of names, got {features!r}"
            )
        return FEATURE_SETS[features]
    names = tuple(features)
    allowed = FEATURE_SETS["all"] + FAMILIES
    unknown = [f for f in names if f not in allowed]
    if unknown or not names or len(set(names)) != len(names):
        raise ValueError(
            f"features: unknown, empty or repeated names {unknown or list(names)}; allowed: {list(allowed)}"
        )
    return names


class FeatureExtractor(TransformerMixin, BaseEstimator):
    """Indicator bank over raw records X (n_records, n_channels * n_samples), channel-major.

    Output: (n_records, n_vibration_channels * n_features), named ``<channel>__<feature>`` by
    ``get_feature_names_out()`` (a ``tachometer_channel`` is read, not described). ``features``:

    - ``"paper"``: the 11 indicators of Table 1 (default); conventions (defaults = the paper's):
      ``IndicatorConventions``;
    - ``"classical"``: FM0, FM4, M6A, M8A, NA4*, NB4*, energy ratio, sideband level, sideband level
      factor of one gear on its time-synchronous average; ``gear``: a ``GearSpec``, a dict of its
      fields or ``"paper_sun2[@rpm]"``; NA4*/NB4* are normalised by the mean residual/envelope
      variance of the healthy records seen by ``fit``;
    - ``"order_bands"``: the power in 1/3-octave bands whose edges are in orders of the input shaft
      (:mod:`gearml.signals.bands`), ``<channel>__band_o<centre>``; the band plan is fixed by ``fit``:
      from order 1 up to the Nyquist order at the gearbox's ``speed_max_rpm`` (without a gearbox: the
      fastest training record), bands of at least two spectral lines at the slowest training record;
    - ``"hz_bands"``: the power in 1/3-octave bands fixed in Hz (centres 1000·2^(k/3) Hz),
      ``<channel>__band_hz<centre>``, from 0.8 × the slowest training speed (or the lowest band two
      spectral lines wide) up to the Nyquist frequency: the structural resonances, whatever the speed;
      ``band_offset`` (a fraction of a band, both band families) shifts the band plan by that much;
    - ``"angle"``: the angle-domain features of every gear and bearing of ``gearbox``
      (:func:`gearml.features.angle.angle_features`), the envelope band chosen by the kurtogram of the
      healthy training records (``fit``);
    - ``"all"`` (paper + classical) or a list of names and family tokens.

    Shaft speed (order bands, angle features), per record: from the ``tachometer_channel`` (pulses per
    revolution from the ``gearbox`` file's ``[tachometer]``), else the routed ``conditions["speed_rpm"]``
    (nominal), else estimated from the strongest line at the gearbox's first mesh order within its
    speed range; a speed outside the gearbox's range is an error. ``gearbox``: a gearbox TOML path or
    the dict of one (``gearml.physics.gearbox``); the fitted extractor keeps the dict, not the path.
    ``fs_hz``: sampling rate (Hz). ``on_invalid``: ``"raise"`` (NaN/inf records raise ``ValueError``
    naming them) or ``"nan"`` (NaN rows with a ``FeatureWarning``).

    Metadata routing: ``fit`` and ``transform`` accept ``conditions`` (a DataFrame, one row per record).
    ``fit(X, y)`` takes the NA4*/NB4* baselines and the kurtogram band from the healthy records
    (``y == min(y)``; all records without ``y``). ``cache``: remember each record's features (keyed by
    four random projections of its samples, drawn per process, its speed and the fitted state), so
    cross-validation computes every record once.
    """

    __metadata_request__fit = {"conditions": True}
    __metadata_request__transform = {"conditions": True}

    def __init__(
        self,
        fs_hz: float = 5120.0,
        n_channels: int = 1,
        channel_names=None,
        features="paper",
        spectrum: str = "amplitude",
        window: str = "boxcar",
        ddof: int = 0,
        kurtosis: str = "pearson",
        std_frequency: str = "weighted",
        remove_mean: bool = True,
        gear: GearSpec | dict | str | None = None,
        gearbox: str | dict | None = None,
        tachometer_channel: str | None = None,
        band_offset: float = 0.0,
        on_invalid: str = "raise",
        chunk_size: int = 256,
        cache: bool = True,
    ):
        self.fs_hz = fs_hz
        self.n_channels = n_channels
        self.channel_names = channel_names
        self.features = features
        self.spectrum = spectrum
        self.window = window
        self.ddof = ddof
        self.kurtosis = kurtosis
        self.std_frequency = std_frequency
        self.remove_mean = remove_mean
        self.gear = gear
        self.gearbox = gearbox
        self.tachometer_channel = tachometer_channel
        self.band_offset = band_offset
        self.on_invalid = on_invalid
        self.chunk_size = chunk_size
        self.cache = cache

    # -- helpers ---------------------------------------------------------------------------------
    def _conventions(self) -> IndicatorConventions:
        return IndicatorConventions(
            self.spectrum, self.window, self.ddof, self.kurtosis, self.std_frequency, self.remove_mean
        )

    def _channels(self) -> tuple[str, ...]:
        if not isinstance(self.n_channels, int | np.integer) or self.n_channels < 1:
            raise ValueError(f"n_channels must be a positive integer, got {self.n_channels!r}")
        if self.channel_names is None:
            return tuple(f"ch{i}" for i in range(self.n_channels))
        names = tuple(
            str(c)
            for c in ([self.channel_names] if isinstance(self.channel_names, str) else self.channel_names)
        )
        if len(names) != self.n_channels or len(set(names)) != len(names):
            raise ValueError(f"channel_names must be {self.n_channels} distinct names, got {names}")
        if self.tachometer_channel is not None and self.tachometer_channel not in names:
            raise ValueError(
                f"tachometer_channel {self.tachometer_channel!r} is not one of the channels {names}"
            )
        return names

    def _vibration_channels(self) -> tuple[str, ...]:
        return tuple(c for c in self._channels() if c != self.tachometer_channel)

    def _split(self, X) -> dict[str, np.ndarray]:
        if self.on_invalid not in ("raise", "nan"):
            raise ValueError(f"on_invalid must be 'raise' or 'nan', got {self.on_invalid!r}")
        channels = self._channels()
        if X.shape[1] % len(channels):
            raise ValueError(f"X has {X.shape[1]} columns, not a multiple of n_channels={len(channels)}")
        n = X.shape[1] // len(channels)
        if n < 2:
            raise ValueError(f"X has {X.shape[1]} feature(s): {n} sample(s) per channel, at least 2 needed")
        if self.on_invalid == "raise":
            bad = ~np.isfinite(X).all(axis=1)
            if bad.any():
                raise ValueError(f"X contains NaN or inf in record(s) {np.flatnonzero(bad)[:10].tolist()}")
        return {c: X[:, i * n : (i + 1) * n] for i, c in enumerate(channels)}

    def _split_features(self):
        names = resolve_features(self.features)
        paper = tuple(f for f in names if f in PAPER_FEATURES)
        families = tuple(f for f in names if f in FAMILIES)
        classical = tuple(f for f in names if f not in PAPER_FEATURES and f not in FAMILIES)
        if classical and self.gear is None:
            raise ValueError(
                f"features {list(classical)} need gear=GearSpec(...) (rotation frequency, mesh order), "
                "a dict of GearSpec fields or 'paper_sun2'; got gear=None"
            )
        if ANGLE in families and self.gearbox is None:
            raise ValueError("features 'angle' need a gearbox (a gearbox TOML file or its dict)")
        return names, paper, classical, families

    def _gear(self) -> GearSpec | None:
        """``gear`` as a GearSpec: a GearSpec, a dict of its fields (TOML configs) or ``"paper_sun2"``
        (the paper's sun 2 at 700 rpm) or ``"paper_sun2@<rpm>"``."""
        g = self.gear
        if g is None or isinstance(g, GearSpec):
            return g
        if isinstance(g, dict):
            return GearSpec(**g)
        if isinstance(g, str) and g.split("@")[0] == "paper_sun2":
            return GearSpec.paper_sun2(float(g.split("@")[1]) if "@" in g else 700.0)
        raise ValueError(f"gear must be a GearSpec, a dict of its fields or 'paper_sun2[@rpm]', got {g!r}")

    def _gearbox_table(self) -> dict | None:
        """The gearbox as the plain dict of its TOML file (what the fitted extractor keeps)."""
        g = self.gearbox
        if g is None:
            return None
        if isinstance(g, dict):
            table = dict(g)
        else:
            from gearml.configfile import read_file

            table = read_file(g)
        gearbox_from_dict(table, str(g) if not isinstance(g, dict) else "gearbox")  # checked now
        return table

    def _gearbox_object(self):
        table = getattr(self, "gearbox_table_", None)
        return None if table is None else gearbox_from_dict(table, "gearbox")

    def conditions_read(self) -> tuple[str, ...]:
        """The ``conditions`` columns ``transform`` reads: ``speed_rpm`` for speed-needing features
        (order bands, angle) without a tachometer channel, else none."""
        _, _, _, families = self._split_features()
        return ("speed_rpm",) if families and self.tachometer_channel is None else ()

    def _speeds_hz(self, blocks: dict[str, np.ndarray], conditions, gearbox, fingerprints=None) -> np.ndarray:
        """Input-shaft speed (Hz) of every record: tachometer, else conditions, else the spectrum."""
        n = len(next(iter(blocks.values())))
        if self.tachometer_channel is not None:
            if gearbox is None or gearbox.tachometer is None:
                raise ValueError(
                    f"tachometer_channel {self.tachometer_channel!r} needs a gearbox with a [tachometer] "
                    "table (its pulses per revolution and shaft)"
                )
            ppr = gearbox.tachometer.pulses_per_rev * abs(gearbox.shaft_orders[gearbox.tachometer.shaft])
            speeds = np.empty(n)
            for i, record in enumerate(blocks[self.tachometer_channel]):
                key = None if fingerprints is None else ("tach", self.fs_hz, ppr, fingerprints[i])
                if key is not None and key in _MEMO:
                    speeds[i] = _MEMO.get(key)
                    continue
                try:
                    times = pulse_times(record, self.fs_hz)
                    if len(times) < 2 or times[-1] <= times[0]:
                        raise InputError("the tachometer shows fewer than 2 pulses")
                except InputError as error:  # which record (a caller names its file), not only what
                    reason = f"tachometer channel {self.tachometer_channel!r}: {error}"
                    raise UndefinedRecordsError(
                        f"record {i}: {reason}", [i], self.tachometer_channel, reason
                    ) from None
                speeds[i] = (len(times) - 1) / ppr / (times[-1] - times[0])
                if key is not None:
                    _MEMO.put(key, speeds[i])
        elif conditions is not None and "speed_rpm" in conditions and known(conditions["speed_rpm"]).all():
            speeds = conditions["speed_rpm"].to_numpy(dtype=float) / 60.0
            if len(speeds) != n:
                raise ValueError(f"conditions have {len(speeds)} rows for {n} records")
        elif gearbox is not None and gearbox.mesh_orders:
            order = next(iter(gearbox.mesh_orders.values()))
            first = blocks[self._vibration_channels()[0]]
            estimate = speed_from_spectrum(
                first, self.fs_hz, order, gearbox.speed_min_rpm, gearbox.speed_max_rpm
            )
            speeds = np.asarray(estimate.speed_rpm, dtype=float) / 60.0
        else:
            raise MissingConditionError(
                "these features need the shaft speed of every record: a tachometer_channel, speed_rpm in the "
                "conditions (metadata routing), or a gearbox to estimate it from the spectrum",
                ("speed_rpm",),
            )
        if gearbox is not None:
            gearbox.check_speed(speeds * 60.0)
        return speeds

    def measured_speeds_rpm(self, X) -> np.ndarray | None:
        """Input-shaft speed (rpm) of every record from the tachometer channel (fitted extractor), None
        without one: what lets a record's measured speed stand for its condition."""
        check_is_fitted(self, "feature_names_out_")
        if self.tachometer_channel is None:
            return None
        X = np.asarray(X, dtype=np.float64)
        return 60.0 * self._speeds_hz(self._split(X), None, self._gearbox_object(), _fingerprints(X))

    # -- sklearn API -----------------------------------------------------------------------------
    def fit(self, X, y=None, conditions=None):
        """Check the parameters, learn the layout, the band plan, the NA4*/NB4* baselines and the
        envelope band (the last two from the healthy records, ``y == min(y)``); returns self."""
        X = validate_data(self, X, ensure_all_finite=False, dtype=np.float64, ensure_min_features=1)
        if not np.isfinite(self.fs_hz) or self.fs_hz <= 0:
            raise ValueError(f"fs_hz must be a positive finite sampling rate in Hz, got {self.fs_hz!r}")
        self._conventions()
        names, _, classical, families = self._split_features()
        healthy = np.ones(len(X), dtype=bool)
        if y is not None:
            y = np.asarray(y)
            if len(y) != len(X):
                raise ValueError(f"X has {len(X)} records but y has {len(y)}")
            healthy = y == np.min(y)
        blocks = self._split(X)
        vibration = self._vibration_channels()
        self.n_samples_per_channel_ = blocks[vibration[0]].shape[1]
        self.gearbox_table_ = self._gearbox_table()
        gearbox = self._gearbox_object()
        self.gear_ = self._gear() if classical else None
        self.band_edges_orders_ = None
        self.band_edges_hz_ = None
        self.angle_bands_hz_ = None
        speeds = self._speeds_hz(blocks, conditions, gearbox, _fingerprints(X)) if families else None
        if ORDER_BANDS in families:
            fastest = None if gearbox is None else gearbox.speed_max_rpm / 60.0
            self.band_edges_orders_ = _band_plan(
                self.fs_hz, self.n_samples_per_channel_, speeds, fastest, self.band_offset
            )
        if HZ_BANDS in families:
            self.band_edges_hz_ = _hz_band_plan(
                self.fs_hz, self.n_samples_per_channel_, float(np.min(speeds)), self.band_offset
            )
        if ANGLE in families:
            self.angle_bands_hz_ = {c: choose_band(blocks[c][healthy], self.fs_hz) for c in vibration}
        per_channel = []
        for f in names:
            if f == ORDER_BANDS:
                per_channel += band_names(self.band_edges_orders_)
            elif f == HZ_BANDS:
                per_channel += band_names(self.band_edges_hz_, "hz")
            elif f == ANGLE:
                per_channel += angle_feature_names(gearbox)
            else:
                per_channel.append(f)
        self.feature_names_out_ = np.asarray(
            [f"{c}__{f}" for c in vibration for f in per_channel], dtype=object
        )
        self.baseline_variances_ = None
        if {"na4_star", "nb4_star"} & set(classical):
            self.baseline_variances_ = [
                baseline_variances(
                    tsa_components(
                        time_synchronous_average(
                            np.nan_to_num(b[np.isfinite(b).all(axis=1)]), self.fs_hz, self.gear_
                        ),
                        self.gear_,
                    )
                )
                for b in (blocks[c][healthy] for c in vibration)
            ]
        return self

    def fit_transform(self, X, y=None, conditions=None):
        return self.fit(X, y, conditions=conditions).transform(X, conditions=conditions)

    def transform(self, X, conditions=None):
        """Indicators of every record: (n_records, n_vibration_channels * n_features) float64."""
        check_is_fitted(self, "feature_names_out_")
        X = validate_data(self, X, reset=False, ensure_all_finite=False, dtype=np.float64)
        if len(X) == 0:
            return np.empty((0, len(self.feature_names_out_)))
        _, _, _, families = self._split_features()
        fingerprints = _fingerprints(X)
        speeds = None
        if families:
            speeds = self._speeds_hz(self._split(X), conditions, self._gearbox_object(), fingerprints)
        if not self.cache:
            return self._compute(X, speeds)
        key = self._cache_key()
        digests = [
            (key, fp, None if speeds is None else float(speeds[i])) for i, fp in enumerate(fingerprints)
        ]
        out = np.empty((len(X), len(self.feature_names_out_)))
        missing = []
        for i, d in enumerate(digests):
            if d in _MEMO:
                out[i] = _MEMO.get(d)
            else:
                missing.append(i)
        if missing:
            out[missing] = self._compute(X[missing], None if speeds is None else speeds[missing])
            for i in missing:
                _MEMO.put(digests[i], out[i].copy())
        return out

    def _cache_key(self) -> tuple:
        base = self.baseline_variances_
        base = None if base is None else tuple(tuple(float(v) for v in b) for b in base)
        plan = tuple(
            None if e is None else e.tobytes() for e in (self.band_edges_orders_, self.band_edges_hz_)
        )
        bands = None if self.angle_bands_hz_ is None else tuple(sorted(self.angle_bands_hz_.items()))
        params = {k: v for k, v in self.get_params().items() if k not in ("cache", "chunk_size")}
        return (repr(sorted(params.items(), key=lambda kv: kv[0])), self.n_features_in_, base, plan, bands)

    def _compute(self, X, speeds) -> np.ndarray:
        names, paper, classical, families = self._split_features()
        blocks = self._split(X)
        gearbox = self._gearbox_object() if ANGLE in families else None
        out = []
        for i, channel in enumerate(self._vibration_channels()):
            block = blocks[channel]
            cols: dict[str, np.ndarray] = {}
            if paper:
                vals = paper_indicators(
                    block,
                    self.fs_hz,
                    features=paper,
                    conventions=self._conventions(),
                    on_invalid=self.on_invalid,
                    chunk_size=self.chunk_size,
                )
                cols.update(zip(paper, vals.T, strict=True))
            if classical:
                finite = np.isfinite(block).all(axis=1)
                vals = np.full((len(block), len(classical)), np.nan)
                if finite.any():
                    base = self.baseline_variances_[i] if self.baseline_variances_ else None
                    vals[finite] = classical_indicators(
                        block[finite], self.fs_hz, self.gear_, features=classical, baseline=base
                    )
                cols.update(zip(classical, vals.T, strict=True))
            parts = []
            for f in names:
                if f == ORDER_BANDS:
                    parts.append(band_powers(block, self.fs_hz, self.band_edges_orders_, speeds))
                elif f == HZ_BANDS:
                    parts.append(band_powers(block, self.fs_hz, self.band_edges_hz_))
                elif f == ANGLE:
                    frame = angle_features(
                        block,
                        self.fs_hz,
                        gearbox,
                        speed_rpm=speeds * 60.0,
                        band_hz=self.angle_bands_hz_[channel],
                    )
                    parts.append(frame.to_numpy(dtype=float))
                else:
                    parts.append(cols[f][:, None])
            out.append(np.hstack(parts))
        return np.hstack(out)

    def get_feature_names_out(self, input_features=None):
        """``<channel>__<feature>`` for every output column."""
        check_is_fitted(self, "feature_names_out_")
        return self.feature_names_out_.copy()

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = self.on_invalid == "nan"
        return tags


def _band_plan(
    fs_hz: float, n_samples: int, speeds_hz: np.ndarray, fastest_hz: float | None = None, offset: float = 0.0
) -> np.ndarray:
    """1/3-octave order bands from order 1 to the Nyquist order of the fastest speed (the gearbox's
    ``speed_max_rpm`` when given, else the fastest training record), keeping the bands at least two
    spectral lines wide at the slowest training record."""
    edges = third_octave_order_bands((fs_hz / 2.0) / float(fastest_hz or np.max(speeds_hz)), offset)
    line_hz = fs_hz / n_samples
    wide = (edges[:, 1] - edges[:, 0]) * float(np.min(speeds_hz)) >= 2.0 * line_hz
    if not wide.any():
        raise ValueError(f"records of {n_samples} samples are too short for any order band at this speed")
    return edges[wide]


def _hz_band_plan(fs_hz: float, n_samples: int, slowest_hz: float, offset: float = 0.0) -> np.ndarray:
    """1/3-octave bands fixed in Hz (centres 1000·2^(k/3) Hz) from 0.8 × the slowest shaft speed, at
    least two spectral lines wide, to the Nyquist frequency."""
    line_hz = fs_hz / n_samples
    two_lines = 2.0 * line_hz / (THIRD_OCTAVE_HALF_WIDTH - 1.0 / THIRD_OCTAVE_HALF_WIDTH)  # lowest centre
    low = max(0.8 * slowest_hz, two_lines / THIRD_OCTAVE_HALF_WIDTH)
    return third_octave_bands(low, fs_hz / 2.0, 1000.0, offset)


def feature_frame(dataset, channels=None, features="paper", *, gear=None, **conventions) -> pd.DataFrame:
    """Features of every record of a ``gearml.datasets.Dataset`` plus its metadata columns.

    channels: channel names (default: all of the dataset's but its tachometer); features, gear and
    further keywords as in ``FeatureExtractor`` (its ``conditions`` are the dataset's metadata, so
    speed-dependent features take each record's ``speed_rpm``, or the tachometer channel when the
    dataset has one); ``gear`` may also be a callable ``speed_rpm -> GearSpec`` (records are then
    grouped by ``speed_rpm``). Columns: ``<channel>__<feature>`` then the metadata columns.
    """
    tach = getattr(dataset, "tachometer_channel", None)
    channels = tuple(
        [c for c in dataset.channels if c != tach]
        if channels is None
        else ([channels] if isinstance(channels, str) else channels)
    )
    if tach is not None and tach not in channels:
        channels = (*channels, tach)
        conventions.setdefault("tachometer_channel", tach)
    meta = dataset.metadata.reset_index(drop=True)
    X = dataset.records(channels)

    def extract(rows, gear_spec):
        ext = FeatureExtractor(
            fs_hz=dataset.fs_hz,
            n_channels=len(channels),
            channel_names=channels,
            features=features,
            gear=gear_spec,
            **conventions,
        )
        part = meta.iloc[rows]
        values = ext.fit(X[rows], conditions=part).transform(X[rows], conditions=part)
        return pd.DataFrame(values, index=rows, columns=ext.get_feature_names_out())

    if callable(gear) and not isinstance(gear, GearSpec):
        if meta["speed_rpm"].isna().any():
            raise ValueError("gear given as a function of speed needs a speed_rpm on every record")
        parts = [
            extract(idx, gear(speed)) for speed, idx in meta.groupby("speed_rpm", sort=False).indices.items()
        ]
        feats = pd.concat(parts).sort_index()
    else:
        feats = extract(np.arange(len(meta)), gear)
    return pd.concat([feats, meta], axis=1)


_PROJECTIONS: dict[int, np.ndarray] = {}
_PROJECTION_KEY = secrets.randbits(128)  # drawn per process: no input can be made to lie in their null space


def _fingerprints(X: np.ndarray) -> list[bytes]:
    """A cache key per record, one pass over the data: four random projections of the whole record
    (drawn from a per-process secret, so a record cannot be crafted to collide with another) and its
    length (any change of a sample larger than the projections' rounding moves them)."""
    n = X.shape[1]
    if n not in _PROJECTIONS:
        if len(_PROJECTIONS) > 64:
            _PROJECTIONS.clear()
        _PROJECTIONS[n] = np.random.default_rng([_PROJECTION_KEY, n]).standard_normal((n, 4))
    projected = np.ascontiguousarray(X @ _PROJECTIONS[n])
    return [n.to_bytes(8, "little") + row.tobytes() for row in projected]


class _FeatureMemo:
    """Bounded memo of per-record feature rows, shared by the extractors of one process (a record's
    features depend only on its samples and the extractor's parameters, so folds and grid candidates
    reuse them). Oldest entries are dropped beyond ``max_rows``."""

    def __init__(self, max_rows: int = 200_000):
        self.max_rows = max_rows
        self._rows: OrderedDict = OrderedDict()

    def __contains__(self, key) -> bool:
        return key in self._rows

    def get(self, key) -> np.ndarray:
        return self._rows[key]

    def put(self, key, row: np.ndarray) -> None:
        self._rows[key] = row
        while len(self._rows) > self.max_rows:
            self._rows.popitem(last=False)

    def clear(self) -> None:
        self._rows.clear()


_MEMO = _FeatureMemo()
