"""What a prediction is told, checked against what the records show, before a model assesses them.

A classifier believes the conditions it is given: a recording at 700 rpm stated as 350 rpm, at 600 N·m
stated as 0 N·m, or with two channel names swapped in its header, gets a confident answer computed from
the wrong inputs. The model's training envelope (:class:`~gearml.features.training_envelope.
TrainingEnvelope`, its :class:`~gearml.features.training_envelope.SignalSignature`) keeps what the
training records looked like; :func:`outside` compares every record with it, beyond the envelope's own
ranges of indicators and conditions:

- **speed**: the spectral lines of the training records (mostly the mesh orders) move with the input
  speed; the speed at which a record's lines match them best is what the signal says. A stated speed
  more than :data:`SPEED_TOLERANCE` away from it is refused when the lines say so clearly (a match of
  at least :data:`SPEED_EVIDENCE`, and the stated speed's below :data:`SPEED_CONTRAST` of the best):
  ``the mesh-order lines say 700 rpm, speed_rpm (--speed-rpm) says 350``. A model that is not told the
  speed refuses a record whose lines say a speed outside its training speeds (× / ÷ the envelope's
  condition factor).
- **channels**: each channel's level and 1/3-octave spectral shape against the training channel of
  its name; when another assignment of the names fits better by :data:`SWAP_MARGIN` (mean squared
  z-score, summed over the channels; the mean over a recording's records), the names are refused as
  swapped.
- **lines at all**: a record whose lines match the template at no speed (the training and stated
  speeds × / ÷ 4) nearly as well as the worst training record
  did at its own (below :data:`LINE_SHARE` of it) is no vibration of this machine: white noise at the
  training level, another machine, a disconnected sensor.
- **load (or any numeric condition with two or more training values)**: each channel's RMS against
  the training records at the stated value (between two training values: either's range), widened by
  :data:`LEVEL_MARGIN`: ``the vibration levels fit load_nm 600 of the training data, load_nm
  (--load-nm) says 0``.

:func:`resolve_conditions` converts a load given in another unit than the model's (a percentage for a
model trained in N·m, or back) with the machine's rated torque, or refuses it: a number is never read
in another unit. The thresholds were set on the simulated default dataset and the SpectraQuest and
PHM 2009 recordings, each condition held out in turn (``python benchmarks/condition_margin.py``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd

from gearml.conditions import NUMERIC_CONDITIONS, NUMERIC_LOADS, option
from gearml.errors import InputError, MissingConditionError

#: A stated speed this far (a fraction) from the speed the lines say is a contradiction.
SPEED_TOLERANCE = 0.10
#: The lines say a speed when they match the training lines at least this well (Pearson's r; white noise
#: reaches 0.2).
SPEED_EVIDENCE = 0.30
#: ... and the stated speed matches at most this share of the best match.
SPEED_CONTRAST = 0.75
#: A record's best line match below this share of the worst training record's (at its own speed) shows
#: none of the machine's lines (held-out conditions of the three datasets: 0.94 and above; white noise
#: at their level: 0.71 and below; ``python benchmarks/condition_margin.py``, case ``white noise``).
LINE_SHARE = 0.82
#: A channel's RMS may lie this factor beyond the training range at the stated condition.
LEVEL_MARGIN = 2.0
#: Another assignment of the channel names must fit better by this much to call them swapped.
SWAP_MARGIN = 1.0
#: The most vibration channels the assignment test compares (one linear assignment per recording).
MAX_SWAP_CHANNELS = 16
_COLUMNS = ["record", "what", "value", "lowest", "highest", "reason"]
UNITS = {"speed_rpm": "rpm", "load_nm": "N·m", "load_percent": "%"}


def _said(column: str) -> str:
    return f"{column} ({option(column)})"


# -- the load's unit ------------------------------------------------------------------------------------
def trained_loads(model) -> tuple[str, ...]:
    """The numeric load columns the model was trained with (known in its training envelope)."""
    envelope = getattr(model, "envelope", None)
    return () if envelope is None else tuple(c for c in NUMERIC_LOADS if c in envelope.conditions)


def model_rated_torque_nm(model) -> float | None:
    """The rated torque (N·m) of the machine file the model's features read, None if none states one."""
    from gearml.features import FeatureExtractor
    from gearml.physics.machine import machine_from_dict

    from .walk import find

    for extractor in find(model.pipeline, FeatureExtractor):
        table = getattr(extractor, "gearbox_table_", None)
        if table is not None:
            rated = machine_from_dict(table, "the model's gearbox").rated_torque_nm
            if math.isfinite(rated):
                return float(rated)
    return None


def resolve_conditions(
    model, conditions: Mapping[str, object] | None, rated_torque_nm: float | None = None
) -> tuple[dict, str]:
    """``conditions`` with a load in another unit than the model's converted (returns the conditions and
    a note saying so, "" when nothing changed); ``InputError`` when it cannot be converted. A model that
    reads a numeric load and was trained in one unit gets that unit: a percentage of the rated torque
    (``rated_torque_nm``, N·m, else the model's machine file's) for N·m, or back. A missing load the
    model needs is a :class:`~gearml.errors.MissingConditionError` naming the unit it was trained in."""
    out = {k: v for k, v in dict(conditions or {}).items() if v is not None}
    units = trained_loads(model)
    read = model.conditions_read()
    if not units or not any(c in read for c in NUMERIC_LOADS):
        return out, ""
    given = [c for c in NUMERIC_LOADS if c in out]
    if any(c in units for c in given):
        return {k: v for k, v in out.items() if k not in NUMERIC_LOADS or k in units}, ""
    low, high = model.envelope.conditions[units[0]]
    trained = f"{units[0]} {low:g}-{high:g} {UNITS[units[0]]}"
    if not given:
        if any(c in model.condition_inputs for c in NUMERIC_LOADS) or _per_torque(model):
            raise MissingConditionError(
                f"conditions: the model needs the load as {units[0]} (it was trained on {trained})",
                (units[0],),
            )
        return out, ""
    source = given[0]
    value = float(out.pop(source))
    rated = rated_torque_nm if rated_torque_nm is not None else model_rated_torque_nm(model)
    if rated is None or not (math.isfinite(rated) and rated > 0):
        raise InputError(
            f"{_said(source)} = {value:g} {UNITS[source]}: the model was trained with the load as "
            f"{trained}, and nothing here gives the rated torque that converts one into the other (a "
            f"machine file's rated_torque_nm, --gearbox FILE); give the load as {units[0]} "
            f"({option(units[0])}), in {UNITS[units[0]]}"
        )
    converted = value / 100.0 * rated if units[0] == "load_nm" else 100.0 * value / rated
    out[units[0]] = converted
    note = (
        f"{option(source)} {value:g} {UNITS[source]} taken as {units[0]} = {converted:g} "
        f"{UNITS[units[0]]} (rated torque {rated:g} N·m): the model was trained on {trained}"
    )
    return out, note


def _per_torque(model) -> bool:
    from gearml.features.conditioned import ConditionAwareFeatures

    from .walk import find

    return any(step.representation == "per_torque2" for step in find(model.pipeline, ConditionAwareFeatures))


def machine_rated_torque_nm(path) -> float:
    """The rated torque (N·m) of a machine (or gearbox) file; ``InputError`` when it states none."""
    from gearml.physics.machine import load_machine

    rated = load_machine(path).rated_torque_nm
    if not math.isfinite(rated):
        raise InputError(
            f"--gearbox {path}: states no rated_torque_nm, so a load percentage cannot be converted"
        )
    return float(rated)


# -- channels no sensor records as such ----------------------------------------------------------------
#: A channel sitting at its extreme value on more than this share of a record's samples is clipped.
CLIP_FRACTION = 0.01
#: Two channels whose samples correlate this closely (|Pearson r|) carry one signal.
SAME_SIGNAL_R = 1.0 - 1e-6


def faulty_channels(records: np.ndarray, names, vibration) -> pd.DataFrame:
    """Rows (:func:`outside`'s columns) for records of ``records`` (n, channels, samples) whose vibration
    channel is clipped (a saturated sensor or amplifier, or coarse quantization: the extreme value held
    on more than :data:`CLIP_FRACTION` of the samples), or whose two vibration channels carry one signal
    (one sensor wired to two inputs, a column copied: abs(r) above :data:`SAME_SIGNAL_R`). A model
    assesses either confidently and wrongly: a clipped 50 % crack reads as healthy."""
    rows = []
    index = [list(names).index(c) for c in vibration]
    n = records.shape[2]
    for i, name in zip(index, vibration, strict=True):
        x = records[:, i, :]
        top, bottom = x.max(axis=1, keepdims=True), x.min(axis=1, keepdims=True)
        held = np.maximum((x == top).sum(axis=1), (x == bottom).sum(axis=1))
        for r in np.flatnonzero(held > max(3, CLIP_FRACTION * n)):
            value = top[r, 0] if (x[r] == top[r, 0]).sum() == held[r] else bottom[r, 0]
            reason = (
                f"channel {name!r} is clipped: {100 * held[r] / n:.3g} % of its samples sit at its extreme "
                f"value {value:.4g} (a saturated sensor or amplifier, or coarse quantization); check the "
                "sensor, its range and the recorder's resolution"
            )
            rows.append((int(r), name, float(held[r] / n), np.nan, np.nan, reason))
    if len(index) > 1:
        z = records[:, index, :]  # a copy (fancy indexing), centred in place
        z -= z.mean(axis=2, keepdims=True)
        z /= np.maximum(np.linalg.norm(z, axis=2, keepdims=True), np.finfo(float).tiny)
        for a in range(len(index)):
            for b in range(a + 1, len(index)):
                r_ab = np.abs(np.einsum("ij,ij->i", z[:, a], z[:, b]))
                for r in np.flatnonzero(r_ab > SAME_SIGNAL_R):
                    reason = (
                        f"channels {vibration[a]!r} and {vibration[b]!r} carry the same signal (|r| = "
                        f"{r_ab[r]:.6f}): one sensor recorded twice, or a column copied; check the wiring "
                        "and the file's columns"
                    )
                    rows.append((int(r), vibration[a], float(r_ab[r]), np.nan, np.nan, reason))
    return pd.DataFrame(rows, columns=_COLUMNS).sort_values("record", kind="stable", ignore_index=True)


# -- the records against the signal ----------------------------------------------------------------------
def outside(envelope, records: np.ndarray, conditions: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per record the model must not assess as it was told: ``record``, ``what`` (the feature,
    condition or ``channels``), ``value``, ``lowest``/``highest`` (what it may be, NaN where no number
    says it) and ``reason`` (what was seen); the envelope's own rows (:meth:`TrainingEnvelope.outside`)
    first, then the checks of the module docstring. Empty when every record may be assessed."""
    base = envelope.outside(records, conditions)
    base["reason"] = [
        f"{w} = {v:.4g} where the training data allow [{lo:.4g}, {hi:.4g}]"
        for w, v, lo, hi in zip(base["what"], base["value"], base["lowest"], base["highest"], strict=True)
    ]
    signature = envelope.signature
    if signature is None:
        return base[_COLUMNS]
    from gearml.features.training_envelope import measure_spectra

    measures = measure_spectra(
        records,
        envelope.fs_hz,
        envelope.channel_names,
        signature.channels,
        np.asarray(signature.band_edges_hz),
    )
    stated = base["what"].isin(NUMERIC_CONDITIONS)
    first: dict[int, tuple] = {}  # per record, the first check that refuses it, in this order
    for rows in (
        base[~stated][_COLUMNS].itertuples(index=False),  # an indicator (another unit, machine, sensor)
        _swapped(signature, measures, conditions),
        _stated_speed(signature, measures, conditions),
        base[stated][_COLUMNS].itertuples(index=False),  # a stated condition beyond the training range
        _levels(signature, records, envelope, conditions),
        _unstated_speed(envelope, signature, measures, conditions),
        _no_lines(signature, measures, conditions),  # last: a record at another speed says so first
    ):
        for row in rows:
            first.setdefault(int(row[0]), tuple(row))
    return pd.DataFrame([first[r] for r in sorted(first)], columns=_COLUMNS)


def _known(conditions, column: str, n: int) -> np.ndarray:
    if conditions is None or column not in conditions:
        return np.full(n, np.nan)
    return pd.to_numeric(conditions[column], errors="coerce").to_numpy(dtype=float)


def _groups(conditions, n: int) -> list[np.ndarray]:
    """The records of each recording (``recording_id``), or each record alone."""
    if conditions is None or "recording_id" not in conditions or len(conditions) != n:
        return [np.array([r]) for r in range(n)]
    return [np.asarray(v) for v in conditions.groupby("recording_id", sort=False).indices.values()]


def _swapped(signature, measures, conditions):
    """Rows for the records whose channels fit another assignment of the names clearly better."""
    from scipy.optimize import linear_sum_assignment

    names = signature.channels
    if not 2 <= len(names) <= MAX_SWAP_CHANNELS:
        return
    mean = np.column_stack([np.asarray(signature.shape_mean), np.asarray(signature.level_mean)])
    spread = np.column_stack([np.asarray(signature.shape_sd), np.asarray(signature.level_sd)]) + 1.0
    seen = np.concatenate([measures.shape, measures.level[:, :, None]], axis=2)  # (channel, record, value)
    # cost[r, i, j]: record r's channel i against the training channel j
    cost = (((seen[:, :, None, :] - mean[None, None]) / spread[None, None]) ** 2).mean(axis=3)
    cost = cost.transpose(1, 0, 2)
    for group in _groups(conditions, cost.shape[0]):
        mean_cost = cost[group].mean(axis=0)
        rows, cols = linear_sum_assignment(mean_cost)
        stated = np.trace(mean_cost)
        if stated - mean_cost[rows, cols].sum() <= SWAP_MARGIN:
            continue
        moved = [(names[i], names[j]) for i, j in zip(rows, cols, strict=True) if i != j]
        looks = "; ".join(f"the recording's {a} looks like the training {b}" for a, b in moved[:4])
        reason = (
            f"channels {', '.join(a for a, _ in moved)} look swapped: {looks} (level and 1/3-octave spectral "
            f"shape; stated names misfit by {stated:.1f}, the best assignment by "
            f"{mean_cost[rows, cols].sum():.1f}); check the names in the file's header, or map them with "
            "--channel-map"
        )
        for r in group:
            yield (int(r), "channels", math.nan, math.nan, math.nan, reason)


def _stated_speed(signature, measures, conditions):
    """Rows for the records whose stated speed the lines contradict."""
    if signature.template is None:
        return
    stated = _known(conditions, "speed_rpm", measures.level.shape[1])
    given = np.isfinite(stated) & (stated > 0)
    if not given.any():
        return
    low, high = signature.speeds_rpm
    match = signature.speed_match(
        measures.lines[:, given], (min(low, stated[given].min()), max(high, stated[given].max()))
    )
    best, score = match.best()
    at_stated = match.at(stated[given], 0.02)
    for r, s, b, sb, ss in zip(np.flatnonzero(given), stated[given], best, score, at_stated, strict=True):
        off = abs(math.log(b / s)) > math.log1p(SPEED_TOLERANCE)
        if sb >= SPEED_EVIDENCE and off and not (ss >= SPEED_CONTRAST * sb):
            reason = (
                f"the mesh-order lines say {b:.0f} rpm, {_said('speed_rpm')} says {s:g} (the training "
                f"data's lines match at {b:.0f} rpm with r = {sb:.2f}, at {s:g} rpm with r = "
                f"{0.0 if math.isnan(ss) else ss:.2f}); check the speed"
            )
            yield (
                int(r),
                "speed_rpm",
                float(s),
                b / (1 + SPEED_TOLERANCE),
                b * (1 + SPEED_TOLERANCE),
                reason,
            )


def _no_lines(signature, measures, conditions):
    """Rows for the records whose lines match the training lines at no speed (the training and stated
    speeds × / ÷ 4)."""
    if signature.template is None or signature.line_match is None:
        return
    stated = _known(conditions, "speed_rpm", measures.level.shape[1])
    low, high = signature.speeds_rpm
    given = stated[np.isfinite(stated) & (stated > 0)]
    match = signature.speed_match(
        measures.lines, (float(np.min([low, *given])), float(np.max([high, *given])))
    )
    speeds, score = match.best()
    first, last = match.speeds_rpm[0], match.speeds_rpm[-1]
    floor = LINE_SHARE * signature.line_match
    for r in np.flatnonzero(score < floor):
        reason = (
            f"the recording shows none of the machine's spectral lines (its best match with the training "
            f"records' lines is r = {score[r]:.2f}, at {speeds[r]:.0f} rpm, of {first:.0f}-{last:.0f} rpm; "
            f"every training record matched at least {signature.line_match:.2f} at its own speed): "
            "noise, another machine or a loose or disconnected sensor; check the recording"
        )
        yield (int(r), "lines", float(score[r]), floor, math.nan, reason)


def _unstated_speed(envelope, signature, measures, conditions):
    """Rows for the records that no speed was given for and whose lines say one outside the training
    speeds (× / ÷ the condition factor)."""
    if signature.template is None:
        return
    stated = _known(conditions, "speed_rpm", measures.level.shape[1])
    unknown = ~np.isfinite(stated)
    if not unknown.any():
        return
    low, high = signature.speeds_rpm
    factor = envelope.condition_factor
    best, score = signature.speed_match(measures.lines[:, unknown], (low, high)).best()
    for r, b, sb in zip(np.flatnonzero(unknown), best, score, strict=True):
        if sb >= SPEED_EVIDENCE and not (low / factor <= b <= high * factor):
            reason = (
                f"the mesh-order lines say {b:.0f} rpm (r = {sb:.2f}), and the model was trained at "
                f"{low:g}-{high:g} rpm (it assesses {low / factor:.0f}-{high * factor:.0f} rpm)"
            )
            yield (int(r), "speed_rpm", float(b), low / factor, high * factor, reason)


def _levels(signature, records, envelope, conditions):
    """Rows for the records whose channel RMS does not fit the training records at the stated value of a
    numeric condition (between two training values: either's)."""
    if not signature.levels_by_condition or conditions is None:
        return
    names = list(envelope.channel_names)
    n = records.shape[1] // len(names)
    rms = np.stack(
        [records[:, names.index(c) * n : (names.index(c) + 1) * n].std(axis=1) for c in signature.channels],
        axis=1,
    )
    for column, table in signature.levels_by_condition.items():
        stated = _known(conditions, column, len(records))
        values = np.asarray(table["values"])
        low, high = np.asarray(table["low"]) / LEVEL_MARGIN, np.asarray(table["high"]) * LEVEL_MARGIN
        fits = (rms[:, None, :] >= low[None]) & (rms[:, None, :] <= high[None])  # (record, value, channel)
        for r in np.flatnonzero(np.isfinite(stated)):
            x = stated[r]
            if not values[0] <= x <= values[-1]:
                continue  # beyond the training values: the condition's range check
            near = np.flatnonzero(np.isclose(values, x, rtol=1e-9, atol=1e-12))
            if not len(near):
                near = np.array([np.searchsorted(values, x) - 1, np.searchsorted(values, x)])
            lo, hi = low[near].min(axis=0), high[near].max(axis=0)  # per channel: either neighbour's range
            bad = np.flatnonzero((rms[r] < lo) | (rms[r] > hi))
            if not len(bad):
                continue
            c = int(bad[0])
            fitting = values[fits[r].all(axis=1)]
            listed = ", ".join(f"{v:g}" for v in fitting[:4])
            said = f"fit {column} {listed} of the training data" if len(fitting) else "fit no training value"
            at = ", ".join(f"{v:g}" for v in values[near])
            reason = (
                f"the vibration levels {said}, {_said(column)} says {x:g} ({signature.channels[c]} rms = "
                f"{rms[r, c]:.4g}, where the training records at {column} {at} allow "
                f"{lo[c]:.4g}-{hi[c]:.4g}); check the {column.split('_')[0]}"
            )
            yield (int(r), column, float(x), math.nan, math.nan, reason)
