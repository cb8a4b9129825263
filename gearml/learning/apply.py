"""Assess new recordings with an assessment model: read, map channels, cut into records, predict.

:func:`assess_recordings` reads every recording (:func:`gearml.datasets.read_recording`), takes the
model's channels from it **by name**, or by position only with an explicit ``channel_map`` (or when the
model's channels are unnamed, ``ch0, ch1, ...``), cuts it into records of the model's record length
(:func:`gearml.datasets.segment_channels`) and classifies every record with the model loaded once.
The operating condition of the recordings (:data:`gearml.conditions.OPERATING_CONDITIONS`) goes with
every record as the model's ``conditions``; in baseline mode the healthy
``baseline`` recordings of the same machine are read the same way and passed as the ``reference``.
Returns an :class:`Assessment` (``to_dataframe()``, ``summary()``, ``to_records()``, ``plot()``). A
model with a damage index (:mod:`gearml.learning.damage_index`) adds its columns per record, the
recordings' ``trend()`` (:mod:`gearml.learning.index_report`; ordered by ``order_by``) and, with
``report_dir``, the report's figures and page.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from gearml.conditions import NUMERIC_CONDITIONS, OPERATING_CONDITIONS
from gearml.errors import (
    InputError,
    MissingSamplingRateError,
    RecordsError,
    SamplingRateError,
    UndefinedRecordsError,
    UnreadConditionError,
    quoted,
)


@dataclass
class Assessment:
    """Per-record predictions of several recordings: ``table`` has ``file``, ``record``, ``start_s``,
    ``label``, ``damage_level`` and ``proba_<label>`` columns; ``channel_notes`` says per file how its
    channels were mapped to the model's."""

    class_names: list[str]
    table: pd.DataFrame
    channel_notes: dict[str, str] = field(default_factory=dict)
    model_uri: str = ""
    index: object = None
    """The records' :class:`~gearml.learning.damage_index.DamageIndex` (a model with one), else None."""
    order: dict = field(default_factory=dict)
    """A sortable key per file (:func:`gearml.learning.index_report.order_keys`)."""
    report: Path | None = None
    """The report page written (``report_dir``), else None."""

    def trend(self) -> pd.DataFrame:
        """One row per recording in order (:func:`gearml.learning.index_report.trend`); needs the index."""
        from .index_report import trend

        if self.index is None:
            raise InputError(
                "the trend is the damage index's: the model has none, or no --baseline was given"
            )
        return trend(self.table, self.order)

    def to_dataframe(self) -> pd.DataFrame:
        return self.table.copy()

    def to_records(self) -> list[dict]:
        """One object per record (the ``--json`` lines): file, record, start_s, label, level, probability."""
        return [
            {
                "file": str(row["file"]),
                "record": int(row["record"]),
                "start_s": float(row["start_s"]),
                "label": str(row["label"]),
                "damage_level": int(row["damage_level"]),
                "probabilities": {c: float(row[f"proba_{c}"]) for c in self.class_names},
                **(
                    {"in_training_range": bool(row["in_training_range"])}
                    if "in_training_range" in row
                    else {}
                ),
                **_index_record(row),
            }
            for _, row in self.table.iterrows()
        ]

    def summary(self) -> pd.DataFrame:
        """One row per recording: records, majority label, mean probability of every class."""
        rows = []
        for file, part in self.table.groupby("file", sort=False):
            row = {"file": file, "records": len(part), "majority_label": str(part["label"].mode().iloc[0])}
            row.update({f"mean_p_{c}": float(part[f"proba_{c}"].mean()) for c in self.class_names})
            if "in_training_range" in part:
                row["records_out_of_range"] = int((~part["in_training_range"]).sum())
            rows.append(row)
        return pd.DataFrame(rows)

    def plot(self, ax=None):
        """Predicted damage level along every recording (one line per file)."""
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 3)) if ax is None else (ax.figure, ax)
        for file, part in self.table.groupby("file", sort=False):
            ax.plot(part["start_s"], part["damage_level"], "o-", ms=3, label=Path(str(file)).name)
        ax.set_yticks(range(len(self.class_names)), self.class_names)
        ax.set_xlabel("record start (s)")
        ax.set_ylabel("predicted damage level")
        ax.legend(fontsize=7)
        fig.tight_layout()
        return fig


def _index_record(row) -> dict:
    """The damage index's fields of one record (the ``--json`` objects), if the table has them."""
    if "damage_index" not in row:
        return {}
    return {
        "damage_index": float(row["damage_index"]),
        "healthy_band": float(row["healthy_band"]),
        "index_state": str(row["index_state"]),
        "severity": str(row["severity"]),
        "damaged_component": str(row["damaged_component"]),
        "moved_components": str(row["moved_components"]),
        "baseline": str(row["baseline"]),
    }


def recording_files(sources: Sequence[str | os.PathLike]) -> list[Path]:
    """The files of ``sources``: files, folders (every supported recording in them) or globs, in order."""
    from gearml.datasets.importing import find_recordings

    files: list[Path] = []
    for source in sources:
        files.extend(find_recordings(source))
    if not files:
        raise FileNotFoundError("no recordings given")
    return list(dict.fromkeys(files))


def parse_channel_map(text: str | None) -> dict[str, str | int] | None:
    """``"model_channel=column,..."`` (a column name or a 0-based index) -> dict; None for None."""
    if text is None:
        return None
    out: dict[str, str | int] = {}
    for item in (t.strip() for t in text.split(",") if t.strip()):
        name, sep, column = item.partition("=")
        if not sep or not name.strip() or not column.strip():
            raise InputError(f"--channel-map: {item!r} is not model_channel=column")
        column = column.strip()
        if name.strip() in out:
            raise InputError(f"--channel-map: {name.strip()!r} is given twice")
        out[name.strip()] = int(column) if column.isdigit() else column
    if not out:
        raise InputError("--channel-map is empty")
    return out


def _unnamed(channels: Sequence[str]) -> bool:
    return list(channels) == [f"ch{i}" for i in range(len(channels))]


def map_channels(
    signals: Mapping[str, np.ndarray], expected: Sequence[str], source: str, channel_map=None
) -> tuple[dict[str, np.ndarray], str]:
    """The model's channels from a recording's ``signals`` and a note on how they were found: by name;
    by an explicit ``channel_map`` (model channel -> column name or index); or by position when the model's
    channels are unnamed. Anything else is an ``InputError`` naming both channel lists."""
    from gearml.datasets.readers import select_channels

    names = list(signals)
    if channel_map is not None:
        unknown = sorted(set(channel_map) - set(expected))
        missing = [c for c in expected if c not in channel_map]
        if unknown or missing:
            raise InputError(
                f"--channel-map must name every model channel {list(expected)} once; "
                f"unknown {unknown}, missing {missing}"
            )
        chosen = [channel_map[c] for c in expected]
        as_names = [names[c] if isinstance(c, int) and 0 <= c < len(names) else c for c in chosen]
        repeated = sorted({str(c) for c in as_names if as_names.count(c) > 1})
        if repeated:
            raise InputError(
                f"--channel-map: column(s) {repeated} of {source} are mapped to two model channels; "
                "each model channel needs its own column"
            )
        columns = select_channels(source, dict(signals), chosen)
        out = dict(zip(expected, columns.values(), strict=True))
        pairs = ", ".join(f"{c}<-{channel_map[c]}" for c in expected)
        return out, f"channels mapped by --channel-map ({pairs})"
    if all(c in signals for c in expected):
        return {c: signals[c] for c in expected}, "channels matched by name"
    if _unnamed(expected) and len(names) == len(expected):
        return dict(zip(expected, (signals[n] for n in names), strict=True)), (
            f"the model's channels are unnamed: taken by position ({', '.join(names)})"
        )
    raise InputError(
        f"{source}: the recording has channels {quoted(names)}, the model expects {list(expected)} by name; "
        "rename the columns or give --channel-map model_channel=column,..."
    )


def condition_table(n: int, recording_id: str, conditions: Mapping[str, object] | None) -> pd.DataFrame:
    """The ``conditions`` rows of ``n`` records of one recording (unknown values NaN / "")."""
    conditions = dict(conditions or {})
    unknown = sorted(set(conditions) - set(OPERATING_CONDITIONS))
    if unknown:
        raise InputError(f"conditions: unknown {unknown}; allowed: {list(OPERATING_CONDITIONS)}")
    table = {"recording_id": [recording_id] * n}
    for name in OPERATING_CONDITIONS:
        value = conditions.get(name)
        if name not in NUMERIC_CONDITIONS:  # a category (load_class)
            table[name] = [str(value) if value is not None else ""] * n
            continue
        value = math.nan if value is None else float(value)
        if not (math.isnan(value) or (math.isfinite(value) and value >= 0)):
            raise InputError(f"{name} must be a finite number >= 0, got {value!r}")
        table[name] = np.full(n, value)
    return pd.DataFrame(table)


def _named(exc: RecordsError, files: Sequence[str], first: np.ndarray, role: str = "") -> RecordsError:
    """``exc`` naming the file and record of each record (not its row among every file's records)."""
    where = [f"{role}{files[r]} record {r - first[r]}" for r in exc.records[:3]]
    if isinstance(exc, UndefinedRecordsError):
        why = "check the sensor and the recording (a disconnected or saturated channel, a wrong column)"
    elif "; check " in exc.reason:  # the stated conditions against the signal: the reason says what to check
        why = "or assess anyway with --allow-out-of-range"
    elif exc.what in NUMERIC_CONDITIONS:
        why = "an operating condition far outside the training data's (a unit mix-up in the option, or a "
        why += "condition the model has not seen); check it, or assess anyway with --allow-out-of-range"
    else:
        why = "the model was not trained on anything like it (another unit, machine or a broken sensor, or "
        why += "damage beyond the training data's); check the recording, or assess it anyway with "
        why += "--allow-out-of-range"
    return type(exc)(
        f"{'; '.join(where)}{' and more' if len(exc.records) > 3 else ''}: {exc.reason}; {why}",
        exc.records,
        exc.what,
        exc.reason,
    )


def _starts(blocks: Sequence[np.ndarray]) -> np.ndarray:
    """Per row of the concatenated ``blocks``: the row where its block starts."""
    sizes = [len(b) for b in blocks]
    return np.repeat(np.cumsum([0] + sizes[:-1]), sizes)


def check_conditions_read(model, conditions: Mapping[str, object] | None) -> None:
    """:class:`UnreadConditionError` for a given condition (not None) that no step of ``model`` reads: it
    would not change the answer, so the user would believe in a dependence the model does not have."""
    given = [n for n, v in dict(conditions or {}).items() if v is not None and n in OPERATING_CONDITIONS]
    read = model.conditions_read()
    unread = tuple(name for name in given if name not in read)
    if unread:
        reads = f"it reads {', '.join(read)}" if read else "it reads no operating condition"
        raise UnreadConditionError(
            f"conditions: the model does not read {', '.join(unread)} ({reads}); leave "
            f"{'it' if len(unread) == 1 else 'them'} out",
            unread,
            read,
        )


def read_records(
    path, model, *, fs_hz=None, overlap=0.0, channel_map=None, conditions=None, sample_scale=None, budget=None
):
    """Records (n, n_channels * record_length), their start times (s), conditions and the channel note
    of one recording for ``model`` (an :class:`~gearml.learning.assessment.AssessmentModel`);
    ``sample_scale``: the physical value of one count of integer samples; ``budget``: the run's memory
    budget (:mod:`gearml.datasets.budget`), charged with the samples and the records before they are cut."""
    from gearml.datasets.budget import array_bytes, budget_of
    from gearml.datasets.readers import read_recording
    from gearml.datasets.segment import segment_channels, segment_starts

    model.check_fs(fs_hz)  # before reading: a wrong rate is an error, not a prediction
    budget = budget_of(budget)
    try:
        recording = read_recording(path, fs_hz=fs_hz, sample_scale=sample_scale, budget=budget)
    except MissingSamplingRateError as exc:  # never assumed to be the model's: a wrong guess still predicts
        raise MissingSamplingRateError(
            f"{path}: the file states no sampling rate; give it with --fs-hz (fs_hz=...): the model takes "
            f"records at {model.fs_hz:g} Hz"
        ) from exc
    if fs_hz is None:  # the file's own rate
        try:
            model.check_fs(recording.fs_hz)
        except InputError as exc:
            raise SamplingRateError(
                f"{path}: the file says fs = {recording.fs_hz:g} Hz, and the model takes records at "
                f"{model.fs_hz:g} Hz; resample the recording to that rate or use a model trained at the "
                "file's rate",
                recording.fs_hz,
                model.fs_hz,
            ) from exc
    chosen, note = map_channels(recording.signals, model.channel_names, str(path), channel_map)
    held = budget.charge(array_bytes(recording.n_samples, len(chosen)), f"{path}: its samples")
    n_records = len(segment_starts(recording.n_samples, model.record_length, overlap, name=str(path)))
    budget.charge(  # the records, and their share of every file's records concatenated for the model
        2 * array_bytes(n_records, len(chosen), model.record_length),
        f"{path}: {n_records} records of {model.record_length} samples × {len(chosen)} channel(s) "
        f"(overlap {overlap:.10g}) and their copy for the assessment",
    )
    cut, starts = segment_channels(chosen, model.record_length, overlap=overlap, name=str(path))
    budget.release(held)
    records = np.concatenate([cut[c] for c in model.channel_names], axis=1)
    table = condition_table(len(records), recording.recording_id, conditions)
    return records, starts / recording.fs_hz, table, note


def assess_recordings(
    paths: Sequence[str | os.PathLike],
    model,
    *,
    fs_hz: float | None = None,
    overlap: float = 0.0,
    conditions: Mapping[str, object] | None = None,
    baseline: Sequence[str | os.PathLike] | None = None,
    channel_map: Mapping[str, str | int] | None = None,
    allow_out_of_range: bool = False,
    sample_scale: float | str | None = None,
    budget=None,
    rated_torque_nm: float | None = None,
    interpolate_baseline: bool = False,
    order_by: str = "name",
    manifest: str | os.PathLike | None = None,
    report_dir: str | os.PathLike | None = None,
) -> Assessment:
    """Classify every record of every recording in ``paths`` (files, folders, globs) with ``model``.

    ``conditions``: the operating condition of the recordings (names of
    :data:`gearml.conditions.OPERATING_CONDITIONS`), the same for all; ``baseline``: healthy recordings
    of the same machine (baseline-mode models need them), read with the same channels and conditions;
    ``allow_out_of_range``: assess records outside the model's training envelope too (marked
    ``in_training_range`` False) instead of refusing them; ``sample_scale``: the physical value of one
    count of integer samples; ``budget``: the run's memory budget (default: 4 GiB or
    ``$GEARML_MAX_MEMORY_GB``); ``rated_torque_nm``: the machine's rated torque, which converts a load in
    another unit than the model's (:func:`gearml.learning.condition_checks.resolve_conditions`);
    ``interpolate_baseline``: a record whose condition has no healthy reference is compared with an
    interpolated one (marked) instead of being refused (a damage-index model). ``order_by`` /
    ``manifest``: the recordings' order in the trend (:func:`gearml.learning.index_report.order_keys`);
    ``report_dir``: write the report there (a model with a damage index). See the module docstring.
    """
    from gearml.datasets.budget import budget_of
    from gearml.features.conditioned import ReferenceRecords

    from .condition_checks import resolve_conditions

    conditions, _ = resolve_conditions(model, conditions, rated_torque_nm)  # a load in the model's unit
    check_conditions_read(model, conditions)
    io = {"sample_scale": sample_scale, "budget": budget_of(budget)}  # one budget for the whole run
    files = recording_files(paths)
    reference = None
    if model.baseline != "none":
        if not baseline:
            raise InputError(
                "the model compares every record with healthy baseline recordings of the same machine: "
                "give them with --baseline HEALTHY_RECORDINGS"
            )
        healthy = recording_files(baseline)
        parts = [
            read_records(
                p, model, fs_hz=fs_hz, overlap=overlap, channel_map=channel_map, conditions=conditions, **io
            )
            for p in healthy
        ]
        reference = ReferenceRecords(
            np.concatenate([r for r, *_ in parts]), pd.concat([t for _, _, t, _ in parts], ignore_index=True)
        )
        rows = [str(p) for p, (r, *_) in zip(healthy, parts, strict=True) for _ in r]
        try:  # a baseline unlike the training data shifts every change feature: the same checks
            model.screen(reference.records, reference.conditions, allow_out_of_range)
        except RecordsError as exc:
            raise _named(exc, rows, _starts([r for r, *_ in parts]), "--baseline ") from exc
    elif baseline:
        raise InputError("--baseline: the model does not use a baseline (it was trained without one)")
    blocks, starts, tables, notes = [], [], [], {}
    for path in files:
        records, start_s, table, note = read_records(
            path, model, fs_hz=fs_hz, overlap=overlap, channel_map=channel_map, conditions=conditions, **io
        )
        blocks.append(records)
        starts.append(start_s)
        tables.append(table.assign(file=str(path)))
        notes[str(path)] = note
    records = np.concatenate(blocks)
    table = pd.concat(tables, ignore_index=True)
    first = _starts(blocks)
    try:
        predicted = model.predict(
            records,
            conditions=table.drop(columns="file"),
            reference=reference,
            fs_hz=fs_hz,
            allow_out_of_range=allow_out_of_range,
            interpolate_baseline=interpolate_baseline,
            index=False,  # _add_index computes it once, with the trend and report
        )
    except RecordsError as exc:
        raise _named(exc, table["file"].tolist(), first) from exc
    out = pd.concat(
        [
            pd.DataFrame(
                {
                    "file": table["file"],
                    "record": np.concatenate([np.arange(len(b)) for b in blocks]),
                    "start_s": np.concatenate(starts),
                }
            ),
            predicted.reset_index(drop=True),
        ],
        axis=1,
    )
    result = Assessment(class_names=list(model.class_names), table=out, channel_notes=notes)
    if reference is not None and model.has_damage_index():
        _add_index(
            result,
            model,
            records,
            table.drop(columns="file"),
            reference,
            files,
            order_by,
            manifest,
            report_dir,
            interpolate_baseline,
        )
    elif report_dir is not None:
        raise InputError(
            "--report: the report is the damage index's; the model has none (its features are not "
            "component signatures against the healthy baseline)"
        )
    return result


def _add_index(
    result, model, records, conditions, reference, files, order_by, manifest, report_dir, interpolate
):
    """The damage index of the assessed records (its rows are remembered: no signature is computed twice),
    the recordings' order and, with ``report_dir``, the report."""
    from .index_report import order_keys, worst_recording_panels, write_report

    result.order = order_keys(files, order_by, manifest)
    result.index = model.damage_index(
        records, conditions=conditions, reference=reference, interpolate_baseline=interpolate
    )
    result.table = pd.concat([result.table, result.index.to_dataframe()], axis=1)
    if report_dir is not None:
        components, spectrum = worst_recording_panels(
            model, records, conditions, reference, result.table, result.index
        )
        result.report = write_report(
            report_dir, result.table, result.index, result.order, spectrum, components
        )
