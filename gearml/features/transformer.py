"""``FeatureExtractor``: the union of the feature families over raw records; ``feature_frame(dataset)``."""

from __future__ import annotations

import inspect

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, TransformerMixin, clone
from sklearn.utils.validation import check_is_fitted, validate_data

from gearml.datasets.metadata import known
from gearml.errors import InputError, MissingConditionError, UndefinedRecordsError

from .families import FAMILIES, family_class, feature_sets
from .families.base import ANGLE, SPEED, RecordAngles
from .memo import fingerprints, keys, memoised_rows, projections

__all__ = ["FeatureExtractor", "feature_frame", "record_channels", "resolve_features"]


def resolve_features(features) -> list[tuple[str, tuple[str, ...] | None]]:
    """The families a feature set takes, in output order, each with the members it takes (None: the
    family whole): ``features`` is a set name (a family's name or a combined set such as ``"all"``,
    :func:`gearml.features.families.feature_sets`) or a list of family names and single features
    (``["rms", "kurtosis", "order_bands"]``). ``ValueError`` naming what is unknown or repeated."""
    return _plan(features)[0]


def _plan(features):
    """(families with their members, tokens): the tokens in output order as (family index, member or None)."""
    sets = feature_sets()
    if isinstance(features, str):
        if features not in sets:
            raise InputError(f"features must be one of {list(sets)} or a list of names, got {features!r}")
        items = sets[features]
    else:
        items = tuple(features)
    member_of = {m: name for name in FAMILIES for m in family_class(name).members}
    allowed = list(FAMILIES) + list(member_of)
    unknown = [f for f in items if f not in allowed]
    whole = {f for f in items if f in FAMILIES}
    repeated = [f for f in items if list(items).count(f) > 1 or member_of.get(f) in whole]
    if unknown or repeated or not items:
        raise InputError(
            f"features: unknown, empty or repeated names {unknown or repeated or list(items)}; allowed: "
            f"{allowed} (a family's name takes all of its features)"
        )
    order: list[str] = []
    members: dict[str, list[str]] = {}
    tokens = []
    for item in items:
        family = item if item in FAMILIES else member_of[item]
        if family not in members:
            order.append(family)
            members[family] = []
        if item in FAMILIES:
            tokens.append((order.index(family), None))
        else:
            tokens.append((order.index(family), item))
            members[family].append(item)
    plan = [(f, tuple(members[f]) if f not in whole else None) for f in order]
    return plan, tokens


class FeatureExtractor(TransformerMixin, BaseEstimator):
    """The feature families of a feature set over raw records X (n_records, n_channels * n_samples),
    channel-major: one family transformer (:mod:`gearml.features.families`) per family and vibration
    channel.

    Output: (n_records, n_vibration_channels * n_features), named ``<channel>__<feature>`` by
    ``get_feature_names_out()`` (a ``tachometer_channel`` is read, not described). ``features``: a set
    name or a list of families and single features (:func:`resolve_features`; the families and sets:
    :data:`gearml.features.families.FAMILIES`, ``docs/features.md``). Each family takes the keywords of
    this class that share its parameters' names: the paper's conventions ``spectrum``, ``window``, ``ddof``,
    ``kurtosis``, ``std_frequency``, ``remove_mean``; ``gear`` (a ``GearSpec``, a dict of its fields or
    ``"paper_sun2[@rpm]"``) for the classical indicators; ``band_offset`` (a fraction of a band) for the
    band plans; ``gearbox``; ``on_invalid``, ``chunk_size``, ``cache``.

    A family's own parameters (not keywords of this class) are given by ``family_params`` (family name
    -> dict). Shaft speed, for the families that read it: from the ``tachometer_channel`` (pulses per
    revolution from the ``gearbox`` file's ``[tachometer]``), else the routed ``conditions["speed_rpm"]``,
    else estimated from the strongest line at the gearbox's first mesh order within its speed range; a
    speed outside the gearbox's range is an error. ``gearbox``: a gearbox TOML path or the dict of one
    (``gearml.physics.gearbox``); the fitted extractor keeps the dict (``gearbox_table_``), not the path.
    ``fs_hz``: sampling rate (Hz). ``on_invalid``: ``"raise"`` (NaN/inf records raise ``InputError`` naming
    them) or ``"nan"`` (NaN rows with a ``FeatureWarning``).

    Metadata routing: ``fit`` and ``transform`` accept ``conditions`` (a DataFrame, one row per record).
    ``fit(X, y)`` gives the families the healthy records (``y == min(y)``; all records without ``y``).
    ``cache``: the families remember every record's rows (:mod:`gearml.features.memo`), so
    cross-validation computes every record once per fitted state. Fitted: ``families_`` (channel -> the
    fitted families), ``feature_names_out_``, ``gearbox_table_``, ``n_samples_per_channel_``.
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
        gear=None,
        gearbox: str | dict | None = None,
        tachometer_channel: str | None = None,
        band_offset: float = 0.0,
        on_invalid: str = "raise",
        chunk_size: int = 256,
        cache: bool = True,
        family_params: dict | None = None,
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
        self.family_params = family_params

    # -- parameters ---------------------------------------------------------------------------------
    def check_params(self) -> None:
        """``ValueError`` for any parameter that cannot work, before a record is read: the feature set, the
        families' parameters and what they need (a gear, a gearbox file, a tachometer table), the
        channels, the rate (what an experiment's config check calls)."""
        self._checked()

    def _checked(self) -> tuple[dict | None, list]:
        """The gearbox's dict and the unfitted families, every parameter checked (:meth:`check_params`)."""
        if not np.isfinite(self.fs_hz) or self.fs_hz <= 0:
            raise InputError(f"fs_hz must be a positive finite sampling rate in Hz, got {self.fs_hz!r}")
        if self.on_invalid not in ("raise", "nan"):
            raise InputError(f"on_invalid must be 'raise' or 'nan', got {self.on_invalid!r}")
        self._channels()
        table = self._gearbox_table()
        families = self._templates(table)
        if self.tachometer_channel is not None and any(SPEED in f.reads() for f in families):
            gearbox = None if table is None else _gearbox(table)
            if gearbox is None or gearbox.tachometer is None:
                raise InputError(
                    f"tachometer_channel {self.tachometer_channel!r} needs a gearbox with a [tachometer] "
                    "table (its pulses per revolution and shaft)"
                )
        return table, families

    def _templates(self, gearbox_table) -> list:
        """The unfitted families of the feature set, built from this extractor's keywords of their names,
        their members, the gearbox's dict and ``family_params``; each checks its parameters."""
        plan = resolve_features(self.features)
        extra = {} if self.family_params is None else self.family_params
        if not isinstance(extra, dict) or not all(isinstance(v, dict) for v in extra.values()):
            raise InputError(f"family_params must map family names to tables of parameters, got {extra!r}")
        unknown = sorted(set(extra) - set(FAMILIES))
        if unknown:
            raise InputError(f"family_params: no family {unknown}; families: {list(FAMILIES)}")
        own = self.get_params(deep=False)
        families = []
        for name, members in plan:
            cls = family_class(name)
            accepted = set(inspect.signature(cls).parameters)
            clash = sorted(set(extra.get(name, {})) & set(own))
            if clash:
                raise InputError(f"family_params[{name!r}]: {clash} are keywords of FeatureExtractor itself")
            kwargs = {k: v for k, v in own.items() if k in accepted and k not in ("features", "gearbox")}
            if "gearbox" in accepted:
                kwargs["gearbox"] = gearbox_table
            if members is not None and "features" in accepted:
                kwargs["features"] = members
            try:
                family = cls(**kwargs, **extra.get(name, {}))
            except TypeError as exc:
                raise InputError(f"family_params[{name!r}]: {exc}") from None
            family.check_params()
            families.append(family)
        return families

    def _channels(self) -> tuple[str, ...]:
        if not isinstance(self.n_channels, int | np.integer) or self.n_channels < 1:
            raise InputError(f"n_channels must be a positive integer, got {self.n_channels!r}")
        if self.channel_names is None:
            return tuple(f"ch{i}" for i in range(self.n_channels))
        names = tuple(
            str(c)
            for c in ([self.channel_names] if isinstance(self.channel_names, str) else self.channel_names)
        )
        if len(names) != self.n_channels or len(set(names)) != len(names):
            raise InputError(f"channel_names must be {self.n_channels} distinct names, got {names}")
        if self.tachometer_channel is not None and self.tachometer_channel not in names:
            raise InputError(
                f"tachometer_channel {self.tachometer_channel!r} is not one of the channels {names}"
            )
        return names

    def _vibration_channels(self) -> tuple[str, ...]:
        return tuple(c for c in self._channels() if c != self.tachometer_channel)

    def _split(self, X, finite: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Each channel's block of the records X; with ``on_invalid="raise"`` a record holding NaN or inf
        is an error (``finite``: which records are finite, when already known)."""
        channels = self._channels()
        if X.shape[1] % len(channels):
            raise InputError(f"X has {X.shape[1]} columns, not a multiple of n_channels={len(channels)}")
        n = X.shape[1] // len(channels)
        if n < 2:
            raise InputError(f"X has {X.shape[1]} feature(s): {n} sample(s) per channel, at least 2 needed")
        if self.on_invalid == "raise":
            bad = ~(np.isfinite(X).all(axis=1) if finite is None else finite)
            if bad.any():
                raise InputError(f"X contains NaN or inf in record(s) {np.flatnonzero(bad)[:10].tolist()}")
        return {c: X[:, i * n : (i + 1) * n] for i, c in enumerate(channels)}

    def _keys(self, X) -> tuple[dict[str, list[bytes]], np.ndarray]:
        """The memo keys of every channel's block of the records X (one product over all of them) and
        which records are finite (from the same projections, each flagged record confirmed)."""
        channels = self._channels()
        n = X.shape[1] // len(channels)
        X = np.ascontiguousarray(X)
        projected = projections(X.reshape(len(X) * len(channels), n)).reshape(len(X), len(channels), 4)
        finite = np.isfinite(projected).all(axis=(1, 2))
        for i in np.flatnonzero(~finite):  # a projection may overflow where no sample is NaN or inf
            finite[i] = np.isfinite(X[i]).all()
        return {c: keys(projected[:, i], n) for i, c in enumerate(channels)}, finite

    def _gearbox_table(self) -> dict | None:
        """The gearbox as the plain dict of its TOML file (what the fitted extractor keeps), checked."""
        g = self.gearbox
        if g is None:
            return None
        if isinstance(g, dict):
            table = dict(g)
        else:
            from gearml.configfile import read_file

            table = read_file(g)
        _gearbox(table, str(g) if not isinstance(g, dict) else "gearbox")  # checked now
        return table

    def conditions_read(self) -> tuple[str, ...]:
        """The ``conditions`` columns ``transform`` reads: ``speed_rpm`` when a family reads the shaft speed
        at transform (order bands, angle features) and there is no tachometer channel, else none."""
        families = (
            next(iter(self.families_.values()))
            if hasattr(self, "families_")
            else self._templates(self._gearbox_table())
        )  # the families' own reads (the classical indicators of a gearbox's gears read the speed)
        reads = any(SPEED in family.transform_reads for family in families)
        return ("speed_rpm",) if reads and self.tachometer_channel is None else ()

    # -- shaft speed --------------------------------------------------------------------------------
    def _speeds_hz(self, blocks: dict[str, np.ndarray], conditions, gearbox, record_keys=None) -> np.ndarray:
        """Input-shaft speed (Hz) of every record: tachometer, else conditions, else the spectrum
        (``record_keys``: the records' memo keys per channel, when known)."""
        n = len(next(iter(blocks.values())))
        if self.tachometer_channel is not None:
            pulses = blocks[self.tachometer_channel]
            speeds = self._tachometer_speeds_hz(
                pulses, gearbox, None if record_keys is None else record_keys[self.tachometer_channel]
            )
        elif conditions is not None and "speed_rpm" in conditions and known(conditions["speed_rpm"]).all():
            speeds = conditions["speed_rpm"].to_numpy(dtype=float) / 60.0
            if len(speeds) != n:
                raise InputError(f"conditions have {len(speeds)} rows for {n} records")
        elif gearbox is not None and gearbox.mesh_orders:
            from gearml.signals.speed import speed_from_spectrum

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

    def _tachometer_speeds_hz(self, pulses: np.ndarray, gearbox, pulse_keys=None) -> np.ndarray:
        """Mean input-shaft speed (Hz) of every record from its tachometer pulses (remembered per record)."""
        from gearml.signals.tachometer import pulse_times

        if gearbox is None or gearbox.tachometer is None:
            raise InputError(
                f"tachometer_channel {self.tachometer_channel!r} needs a gearbox with a [tachometer] "
                "table (its pulses per revolution and shaft)"
            )
        ppr = gearbox.tachometer.pulses_per_rev * abs(gearbox.shaft_orders[gearbox.tachometer.shaft])

        def measured(indices: np.ndarray) -> np.ndarray:
            out = np.empty((len(indices), 1))
            for j, i in enumerate(indices):
                try:
                    times = pulse_times(pulses[i], self.fs_hz)
                    if len(times) < 2 or times[-1] <= times[0]:
                        raise InputError("the tachometer shows fewer than 2 pulses")
                except InputError as error:  # which record (a caller names its file), not only what
                    reason = f"tachometer channel {self.tachometer_channel!r}: {error}"
                    raise UndefinedRecordsError(
                        f"record {i}: {reason}", [int(i)], self.tachometer_channel, reason
                    ) from None
                out[j, 0] = (len(times) - 1) / ppr / (times[-1] - times[0])
            return out

        if not self.cache:
            return measured(np.arange(len(pulses)))[:, 0]
        owner = f"tachometer speed at {float(self.fs_hz).hex()} Hz, {float(ppr).hex()} pulses per revolution"
        rows = [(owner, fp, None) for fp in (fingerprints(pulses) if pulse_keys is None else pulse_keys)]
        return memoised_rows(rows, 1, measured)[:, 0]

    def _tachometer_angles(self, pulses: np.ndarray, gearbox, pulse_keys=None) -> RecordAngles | None:
        """The input shaft's angle (revolutions) at every sample of every record from the tachometer
        channel, computed for the records a family asks for (None without a tachometer)."""
        if self.tachometer_channel is None:
            return None
        from gearml.signals.tachometer import shaft_angle_from_tachometer

        wheel = gearbox.tachometer.pulses_per_rev
        order = abs(gearbox.shaft_orders[gearbox.tachometer.shaft])

        def compute(index: np.ndarray) -> np.ndarray:
            out = np.empty((len(index), pulses.shape[1]))
            for j, i in enumerate(index):
                try:
                    out[j] = shaft_angle_from_tachometer(pulses[i], self.fs_hz, wheel) / order
                except InputError as error:
                    reason = f"tachometer channel {self.tachometer_channel!r}: {error}"
                    raise UndefinedRecordsError(
                        f"record {i}: {reason}", [int(i)], self.tachometer_channel, reason
                    ) from None
            return out

        return RecordAngles(pulse_keys, compute)

    def _line_angles(self, blocks, speeds_hz, record_keys) -> RecordAngles:
        """Without a tachometer: the input angle of every record from the phase of the mesh line
        ``angle_tracking_`` chose at fit (its channel, order and speed scale), for every channel's
        families."""
        from .components import tracked_angle

        channel, order = self.angle_tracking_["channel"], self.angle_tracking_["order"]
        speeds_hz = np.asarray(speeds_hz, dtype=float) * self.angle_tracking_.get("speed_scale", 1.0)
        source, gearbox = blocks[channel], self._gearbox_object()
        keys = None
        if record_keys is not None:
            keys = [(fp, float(order)) for fp in record_keys[channel]]
        return RecordAngles(
            keys, lambda index: tracked_angle(source[index], self.fs_hz, speeds_hz[index], order, gearbox)
        )

    def input_angles(self, X, conditions=None) -> np.ndarray | None:
        """The input shaft's angle (revolutions, (n_records, n_samples)) of records X as the families that
        read it get it (fitted extractor): the tachometer's, else the phase of the tracked mesh line; None
        when no family reads the angle."""
        check_is_fitted(self, "feature_names_out_")
        X = validate_data(self, X, reset=False, ensure_all_finite=False, dtype=np.float64)
        blocks = self._split(X)
        if self.tachometer_channel is not None:
            angles = self._tachometer_angles(blocks[self.tachometer_channel], self._gearbox_object())
        elif getattr(self, "angle_tracking_", None) is not None:
            speeds = self._speeds_hz(blocks, conditions, self._gearbox_object())
            angles = self._line_angles(blocks, speeds, None)
        else:
            return None
        if not any(ANGLE in f.transform_reads for families in self.families_.values() for f in families):
            return None
        return angles.rows(np.arange(len(X)))

    def vibration_block(self, X, channel: str) -> np.ndarray:
        """The samples of one channel of records X (n_records, n_samples)."""
        X = validate_data(self, X, reset=False, ensure_all_finite=False, dtype=np.float64)
        return self._split(X)[channel]

    def measured_speeds_rpm(self, X) -> np.ndarray | None:
        """Input-shaft speed (rpm) of every record from the tachometer channel (fitted extractor), None
        without one: what lets a record's measured speed stand for its condition."""
        check_is_fitted(self, "feature_names_out_")
        if self.tachometer_channel is None:
            return None
        X = np.asarray(X, dtype=np.float64)
        blocks = self._split(X)
        return 60.0 * self._speeds_hz(blocks, None, self._gearbox_object())

    def _gearbox_object(self):
        table = getattr(self, "gearbox_table_", None)
        return None if table is None else _gearbox(table)

    # -- sklearn API --------------------------------------------------------------------------------
    def fit(self, X, y=None, conditions=None):
        """Check the parameters, learn the layout and fit every family on every vibration channel (the
        healthy records, ``y == min(y)``, for those that read them); returns self."""
        X = validate_data(self, X, ensure_all_finite=False, dtype=np.float64, ensure_min_features=1)
        table, templates = self._checked()
        if y is not None:
            y = np.asarray(y)
            if len(y) != len(X):
                raise InputError(f"X has {len(X)} records but y has {len(y)}")
        blocks = self._split(X)
        vibration = self._vibration_channels()
        self.n_samples_per_channel_ = blocks[vibration[0]].shape[1]
        self.gearbox_table_ = table
        speeds = None
        if any(SPEED in family.fit_reads for family in templates):
            speeds = self._speeds_hz(blocks, conditions, self._gearbox_object())
        angles = None
        self.angle_tracking_ = None
        if any(ANGLE in family.fit_reads for family in templates):
            gearbox = self._gearbox_object()
            if self.tachometer_channel is not None:
                tach = self._tachometer_angles(blocks[self.tachometer_channel], gearbox)
                angles = tach.rows(np.arange(len(X)))
            elif gearbox is not None:
                from .components import tracking_line

                healthy = np.ones(len(X), dtype=bool) if y is None else y == np.min(y)
                index, order, prominence, scale = tracking_line(
                    [blocks[c][healthy] for c in vibration], self.fs_hz, speeds[healthy], gearbox
                )
                self.angle_tracking_ = {
                    "channel": vibration[index],
                    "order": order,
                    "prominence": prominence,
                    "speed_scale": scale,
                }
                angles = self._line_angles(blocks, speeds, None).rows(np.arange(len(X)))

        def fitted(family, block):
            kwargs = {"angle_rev": angles} if ANGLE in family.fit_reads else {}
            return clone(family).fit(block, y, speed_hz=speeds, **kwargs)

        self.families_ = {
            channel: [fitted(family, blocks[channel]) for family in templates] for channel in vibration
        }
        fitted = self.families_[vibration[0]]
        _, tokens = _plan(self.features)
        offsets = np.cumsum([0] + [len(f.feature_names_out_) for f in fitted])
        order = []
        for family, member in tokens:
            names = list(fitted[family].feature_names_out_)
            start = offsets[family]
            order += range(start, offsets[family + 1]) if member is None else [start + names.index(member)]
        self.column_order_ = np.asarray(order, dtype=np.int64)
        per_channel = np.concatenate([f.feature_names_out_ for f in fitted])[self.column_order_]
        self.feature_names_out_ = np.asarray(
            [f"{c}__{f}" for c in vibration for f in per_channel], dtype=object
        )
        return self

    def fit_transform(self, X, y=None, conditions=None):
        return self.fit(X, y, conditions=conditions).transform(X, conditions=conditions)

    def transform(self, X, conditions=None):
        """Features of every record: (n_records, n_vibration_channels * n_features) float64."""
        check_is_fitted(self, "feature_names_out_")
        X = validate_data(self, X, reset=False, ensure_all_finite=False, dtype=np.float64)
        if len(X) == 0:
            return np.empty((0, len(self.feature_names_out_)))
        record_keys, finite = self._keys(X) if self.cache else (None, None)
        blocks = self._split(X, finite)
        speeds = None
        if any(SPEED in f.transform_reads for families in self.families_.values() for f in families):
            speeds = self._speeds_hz(blocks, conditions, self._gearbox_object(), record_keys)
        angles = None
        if any(ANGLE in f.transform_reads for families in self.families_.values() for f in families):
            if self.tachometer_channel is not None:
                tach_keys = None if record_keys is None else record_keys[self.tachometer_channel]
                angles = _remembered(
                    self._tachometer_angles(
                        blocks[self.tachometer_channel], self._gearbox_object(), tach_keys
                    )
                )
            elif getattr(self, "angle_tracking_", None) is not None:
                angles = _remembered(self._line_angles(blocks, speeds, record_keys))
        identity = np.array_equal(self.column_order_, np.arange(len(self.column_order_)))
        out = []
        for channel, families in self.families_.items():
            block, block_keys = blocks[channel], None if record_keys is None else record_keys[channel]
            values = np.hstack(
                [family.transform_records(block, speeds, block_keys, angles) for family in families]
            )
            out.append(values if identity else values[:, self.column_order_])
        return np.hstack(out)

    def get_feature_names_out(self, input_features=None):
        """``<channel>__<feature>`` for every output column."""
        check_is_fitted(self, "feature_names_out_")
        return self.feature_names_out_.copy()

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = self.on_invalid == "nan"
        return tags


def _remembered(angles: RecordAngles) -> RecordAngles:
    """``angles`` computing each record once for all the channels of one transform."""
    done: dict[int, np.ndarray] = {}

    def rows(index: np.ndarray) -> np.ndarray:
        missing = [int(i) for i in index if int(i) not in done]
        if missing:
            for i, row in zip(missing, angles.rows(np.asarray(missing)), strict=True):
                done[i] = row
        return np.stack([done[int(i)] for i in index])

    return RecordAngles(angles.keys, rows)


def _gearbox(table: dict, source: str = "gearbox"):
    from gearml.physics.gearbox import gearbox_from_dict

    return gearbox_from_dict(table, source)


def record_channels(available, tachometer: str | None, listed=None) -> tuple[str, ...]:
    """The channels of the records a model reads: ``listed`` (default: every ``available`` one) and the
    ``tachometer`` channel whenever there is one (listed or not); ``InputError`` naming channels that are
    not ``available``."""
    available = tuple(available)
    chosen = list(available if listed is None else ([listed] if isinstance(listed, str) else listed))
    missing = [c for c in chosen if c not in available]
    if missing:
        raise InputError(f"channels {missing} not among {list(available)}")
    if tachometer is not None and tachometer not in chosen:
        chosen.append(tachometer)
    return tuple(chosen)


def feature_frame(dataset, channels=None, features="paper", *, gear=None, **conventions) -> pd.DataFrame:
    """Features of every record of a ``gearml.datasets.Dataset`` plus its metadata columns.

    channels: the channels to read (default: all; the dataset's tachometer is read whenever it has one,
    :func:`record_channels`); features, gear and further keywords as in ``FeatureExtractor`` (its
    ``conditions`` are the dataset's metadata, so speed-dependent features take each record's
    ``speed_rpm``, or the tachometer channel when the dataset has one); ``gear`` may also be a callable
    ``speed_rpm -> GearSpec`` (records are then grouped by ``speed_rpm``). Columns: ``<channel>__<feature>``
    of every vibration channel, then the metadata columns.
    """
    from .classical import GearSpec

    tach = getattr(dataset, "tachometer_channel", None)
    channels = record_channels(dataset.channels, tach, channels)
    if tach is not None:
        conventions.setdefault("tachometer_channel", tach)
    meta = dataset.metadata.reset_index(drop=True)
    X = dataset.records(list(channels))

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
            raise InputError("gear given as a function of speed needs a speed_rpm on every record")
        parts = [
            extract(idx, gear(speed)) for speed, idx in meta.groupby("speed_rpm", sort=False).indices.items()
        ]
        feats = pd.concat(parts).sort_index()
    else:
        feats = extract(np.arange(len(meta)), gear)
    return pd.concat([feats, meta], axis=1)
