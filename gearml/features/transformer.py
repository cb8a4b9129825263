"""``FeatureExtractor`` (scikit-learn transformer over raw records) and ``feature_frame(dataset)``."""

from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted, validate_data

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

FEATURE_SETS = {
    "paper": PAPER_FEATURES,
    "classical": STATELESS_CLASSICAL_FEATURES,
    "all": PAPER_FEATURES + STATELESS_CLASSICAL_FEATURES,
}


def resolve_features(features) -> tuple[str, ...]:
    """Feature names of a set name (``"paper"``, ``"classical"``, ``"all"``) or a list of names."""
    if isinstance(features, str):
        if features not in FEATURE_SETS:
            raise ValueError(
                f"features must be one of {list(FEATURE_SETS)} or a list of names, got {features!r}"
            )
        return FEATURE_SETS[features]
    names = tuple(features)
    allowed = FEATURE_SETS["all"]
    unknown = [f for f in names if f not in allowed]
    if unknown or not names or len(set(names)) != len(names):
        raise ValueError(
            f"features: unknown, empty or repeated names {unknown or list(names)}; allowed: {list(allowed)}"
        )
    return names


class FeatureExtractor(TransformerMixin, BaseEstimator):
    """Indicator bank over raw records X (n_records, n_channels * n_samples), channel-major.

    Output: (n_records, n_channels * n_features), named ``<channel>__<feature>`` by
    ``get_feature_names_out()``. ``features``: ``"paper"`` (the 11 of Table 1, default),
    ``"classical"`` (FM0, FM4, M6A, M8A, NA4*, NB4*, energy ratio, sideband level, sideband level
    factor; needs ``gear``), ``"all"`` or a list of names. ``fs_hz``: sampling rate (Hz).
    Conventions (defaults = the paper's): see ``IndicatorConventions``. ``gear``: a ``GearSpec``
    (rotation frequency and mesh/sideband orders), a dict of its fields or ``"paper_sun2[@rpm]"``
    for the TSA-based indicators. NA4*/NB4* are
    normalised by the mean residual/envelope variance of the records seen by ``fit`` (fit on
    healthy records for Decker's NA4*). ``on_invalid``: ``"raise"`` (NaN/inf records raise
    ``ValueError`` naming them) or ``"nan"`` (NaN rows with a ``FeatureWarning``).

    Metadata routing: ``fit`` and ``transform`` accept ``conditions`` (a DataFrame, one row per record:
    the operating condition, e.g. ``speed_rpm``) for gear-synchronous features; the paper's indicators
    do not use it. ``fit(X, y)`` takes the NA4*/NB4* baseline from the healthy records (``y == min(y)``;
    all records without ``y``). ``cache``: remember each record's stateless features (keyed by the
    record's bytes and the parameters), so cross-validation computes every record once.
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
        return names

    def _split(self, X):
        if self.on_invalid not in ("raise", "nan"):
            raise ValueError(f"on_invalid must be 'raise' or 'nan', got {self.on_invalid!r}")
        n_ch = len(self._channels())
        if X.shape[1] % n_ch:
            raise ValueError(f"X has {X.shape[1]} columns, not a multiple of n_channels={n_ch}")
        n = X.shape[1] // n_ch
        if n < 2:
            raise ValueError(f"X has {X.shape[1]} feature(s): {n} sample(s) per channel, at least 2 needed")
        if self.on_invalid == "raise":
            bad = ~np.isfinite(X).all(axis=1)
            if bad.any():
                raise ValueError(f"X contains NaN or inf in record(s) {np.flatnonzero(bad)[:10].tolist()}")
        return [X[:, i * n : (i + 1) * n] for i in range(n_ch)]

    def _split_features(self):
        names = resolve_features(self.features)
        paper = tuple(f for f in names if f in PAPER_FEATURES)
        classical = tuple(f for f in names if f not in PAPER_FEATURES)
        if classical and self.gear is None:
            raise ValueError(
                f"features {list(classical)} need gear=GearSpec(...) (rotation frequency, mesh order), "
                "a dict of GearSpec fields or 'paper_sun2'; got gear=None"
            )
        return names, paper, classical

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

    # -- sklearn API -----------------------------------------------------------------------------
    def fit(self, X, y=None, conditions=None):
        """Check the parameters, learn the layout (and the NA4*/NB4* baseline of the healthy records,
        ``y == min(y)``); returns self."""
        X = validate_data(self, X, ensure_all_finite=False, dtype=np.float64, ensure_min_features=1)
        if y is not None:
            y = np.asarray(y)
            if len(y) != len(X):
                raise ValueError(f"X has {len(X)} records but y has {len(y)}")
            X = X[y == np.min(y)]
        if not np.isfinite(self.fs_hz) or self.fs_hz <= 0:
            raise ValueError(f"fs_hz must be a positive finite sampling rate in Hz, got {self.fs_hz!r}")
        self._conventions()
        names, _, classical = self._split_features()
        blocks = self._split(X)
        self.n_samples_per_channel_ = blocks[0].shape[1]
        self.feature_names_out_ = np.asarray(
            [f"{c}__{f}" for c in self._channels() for f in names], dtype=object
        )
        self.gear_ = self._gear() if classical else None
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
                for b in blocks
            ]
        return self

    def fit_transform(self, X, y=None, conditions=None):
        return self.fit(X, y, conditions=conditions).transform(X, conditions=conditions)

    def transform(self, X, conditions=None):
        """Indicators of every record: (n_records, n_channels * n_features) float64."""
        check_is_fitted(self, "feature_names_out_")
        X = validate_data(self, X, reset=False, ensure_all_finite=False, dtype=np.float64)
        if not self.cache or len(X) == 0:
            return self._compute(X)
        key = self._cache_key()
        digests = [(key, hashlib.blake2b(row.tobytes(), digest_size=16).digest()) for row in X]
        out = np.empty((len(X), len(self.feature_names_out_)))
        missing = []
        for i, d in enumerate(digests):
            if d in _MEMO:
                out[i] = _MEMO.get(d)
            else:
                missing.append(i)
        if missing:
            out[missing] = self._compute(X[missing])
            for i in missing:
                _MEMO.put(digests[i], out[i].copy())
        return out

    def _cache_key(self) -> tuple:
        base = self.baseline_variances_
        base = None if base is None else tuple(tuple(float(v) for v in b) for b in base)
        params = {k: v for k, v in self.get_params().items() if k not in ("cache", "chunk_size")}
        return (repr(sorted(params.items(), key=lambda kv: kv[0])), self.n_features_in_, base)

    def _compute(self, X) -> np.ndarray:
        names, paper, classical = self._split_features()
        out = []
        for i, block in enumerate(self._split(X)):
            cols = {}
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
            out.append(np.column_stack([cols[f] for f in names]))
        return np.hstack(out)

    def get_feature_names_out(self, input_features=None):
        """``<channel>__<feature>`` for every output column."""
        check_is_fitted(self, "feature_names_out_")
        return self.feature_names_out_.copy()

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = self.on_invalid == "nan"
        return tags


def feature_frame(dataset, channels=None, features="paper", *, gear=None, **conventions) -> pd.DataFrame:
    """Features of every record of a ``gearml.datasets.Dataset`` plus its metadata columns.

    channels: channel names (default: all of the dataset's); features, gear and conventions as
    in ``FeatureExtractor``; ``gear`` may also be a callable ``speed_rpm -> GearSpec`` (records are
    then grouped by ``speed_rpm``). Columns: ``<channel>__<feature>`` then the metadata columns.
    """
    channels = tuple(
        dataset.channels if channels is None else ([channels] if isinstance(channels, str) else channels)
    )
    meta = dataset.metadata.reset_index(drop=True)
    X = dataset.records(channels)
    if callable(gear) and not isinstance(gear, GearSpec):
        if "speed_rpm" not in meta:
            raise ValueError("gear given as a function of speed needs a speed_rpm metadata column")
        parts = []
        for speed, idx in meta.groupby("speed_rpm", sort=False).indices.items():
            ext = FeatureExtractor(
                fs_hz=dataset.fs_hz,
                n_channels=len(channels),
                channel_names=channels,
                features=features,
                gear=gear(speed),
                **conventions,
            )
            parts.append(
                pd.DataFrame(ext.fit_transform(X[idx]), index=idx, columns=ext.get_feature_names_out())
            )
        feats = pd.concat(parts).sort_index()
    else:
        ext = FeatureExtractor(
            fs_hz=dataset.fs_hz,
            n_channels=len(channels),
            channel_names=channels,
            features=features,
            gear=gear,
            **conventions,
        )
        feats = pd.DataFrame(ext.fit_transform(X), columns=ext.get_feature_names_out())
    return pd.concat([feats, meta], axis=1)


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
