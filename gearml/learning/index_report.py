"""The damage index of assessed recordings over time (a trend) and the report a person looks at.

:func:`order_keys` orders the recordings: by file modification time (``"mtime"``), by name (``"name"``,
numbers in names compared as numbers: ``run_2`` before ``run_10``) or by a column of a manifest CSV
(``--manifest FILE``: a ``file`` column naming the recordings and the column given). :func:`trend` is one
row per recording in that order: its records, the median, lowest and highest damage index, the share of
its records outside the healthy band, its state (median inside or outside), its most often named
component, the classifier's majority label. :func:`write_report` writes, to a folder,

- ``index.png``: the index of every record against the healthy band (recordings in trend order);
- ``trend.png``: the median index per recording (several recordings);
- ``components.png``: the components' indices of the recording with the highest median index;
- ``spectrum.png``: the spectrum around that recording's most moved component against the baseline;
- ``report.html`` and ``report.md``: the figures with the trend table and what each column means.

Files are written to a temporary name and moved into place, so a report is never half-written.
"""

from __future__ import annotations

import html
import os
import re
import tempfile
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd

from gearml.errors import InputError

__all__ = ["ORDER_BY", "order_keys", "trend", "write_report"]

#: How recordings may be ordered in a trend (or a manifest column).
ORDER_BY = ("mtime", "name")


def _natural(name: str) -> tuple:
    return tuple(int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name))


def order_keys(files, order_by: str = "name", manifest: str | os.PathLike | None = None) -> dict[str, object]:
    """A sortable key per file (module docstring); ``InputError`` for an unknown ``order_by`` or a file
    the manifest does not list."""
    files = [str(f) for f in files]
    if order_by == "mtime":
        return {
            f: datetime.fromtimestamp(Path(f).stat().st_mtime, tz=UTC).strftime("%Y-%m-%d %H:%M:%S")
            for f in files
        }
    if order_by == "name" and manifest is None:
        return {f: Path(f).name for f in files}
    if manifest is None:
        raise InputError(f"--order-by {order_by!r}: one of {list(ORDER_BY)}, or a column of --manifest FILE")
    table = pd.read_csv(manifest, dtype=str, keep_default_na=False, nrows=100_000)
    if "file" not in table or order_by not in table:
        raise InputError(
            f"--manifest {manifest}: needs the columns 'file' and {order_by!r}, has {list(table.columns)}"
        )
    by_name = dict(zip(table["file"].map(lambda v: Path(v).name), table[order_by], strict=True))
    missing = [Path(f).name for f in files if Path(f).name not in by_name]
    if missing:
        raise InputError(
            f"--manifest {manifest}: no row for {missing[:3]} (its 'file' column names the recordings)"
        )
    values = {f: by_name[Path(f).name] for f in files}
    numeric = pd.to_numeric(pd.Series(values), errors="coerce")
    return numeric.to_dict() if numeric.notna().all() else values


def _sort_key(value):
    if isinstance(value, int | float | np.number):
        return (0, float(value), ())
    return (1, 0.0, _natural(str(value)))


def trend(table: pd.DataFrame, keys: dict[str, object]) -> pd.DataFrame:
    """One row per recording of an assessment ``table`` (with the damage index columns), ordered by
    ``keys`` (module docstring)."""
    rows = []
    for file, part in table.groupby("file", sort=False):
        index = part["damage_index"].to_numpy(dtype=float)
        band = float(part["healthy_band"].iloc[0])
        named = part.loc[part["damaged_component"].astype(str) != "", "damaged_component"]
        key = keys.get(str(file), Path(str(file)).name)
        rows.append(
            {
                "file": file,
                "order_key": key,
                "records": len(part),
                "median_index": float(np.median(index)),
                "min_index": float(index.min()),
                "max_index": float(index.max()),
                "outside_band": float(np.mean(index > band)),
                "index_state": "damaged" if np.median(index) > band else "healthy",
                "damaged_component": str(named.mode().iloc[0]) if len(named) else "",
                "majority_label": str(part["label"].mode().iloc[0]) if "label" in part else "",
            }
        )
    out = pd.DataFrame(rows)
    order = sorted(
        range(len(out)),
        key=lambda i: (_sort_key(out["order_key"].iloc[i]), _natural(str(out["file"].iloc[i]))),
    )
    return out.iloc[order].reset_index(drop=True)


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.remove(tmp)


def _write_text(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=path.parent)
    with os.fdopen(fd, "w", encoding="utf-8") as out:
        out.write(text)
    os.replace(tmp, path)


COLUMNS = {
    "order_key": "what the recordings are ordered by",
    "records": "records of the recording",
    "median_index": "median damage index D of its records (healthy widths)",
    "outside_band": "share of its records with D above the healthy band",
    "index_state": "healthy: median D inside the band; damaged: outside",
    "damaged_component": "the gear (group), bearing or shaft most often the largest outside its band",
    "majority_label": "the classifier's most frequent state",
}


def write_report(
    directory,
    table: pd.DataFrame,
    index,
    keys,
    spectrum=None,
    components=None,
    title="gearml damage index report",
    order_by="name",
) -> Path:
    """Write the report (module docstring) of an assessment ``table`` (one row per record with the damage
    index columns), its :class:`~gearml.learning.damage_index.DamageIndex` ``index``, the recordings' order
    ``keys`` (``order_by``: what they are), the
    :class:`~gearml.learning.index_spectrum.ComponentSpectrum` ``spectrum`` (None: none) and the
    ``components`` row (a Series) to draw; returns the HTML page's path."""
    from .index_figures import plot_components, plot_index, plot_trend

    folder = Path(directory)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"--report {folder}: not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    rows = trend(table, keys)
    position = {f: i for i, f in enumerate(rows["file"])}
    order = np.argsort([position[f] for f in table["file"]], kind="stable")
    labels = table["index_state"].to_numpy()[order]
    figures = []
    _save(
        plot_index(
            table["damage_index"].to_numpy()[order],
            index.thresholds,
            labels=labels,
            null=index.null,
            xlabel=f"record (recordings ordered by {order_by})",
            groups=[Path(str(f)).name for f in table["file"].to_numpy()[order]],
        ),
        folder / "index.png",
    )
    figures.append(
        (
            "index.png",
            "The damage index of every record against the machine's healthy band (grey: the healthy "
            "references, each against the others).",
        )
    )
    if len(rows) > 1:
        _save(
            plot_trend(rows, index.thresholds, xlabel=f"recording (ordered by {order_by})"),
            folder / "trend.png",
        )
        figures.append(
            ("trend.png", "Median index per recording in order, whiskers the range of its records.")
        )
    if components is not None:
        _save(
            plot_components(components, index.thresholds, title=f"components of {components.name}"),
            folder / "components.png",
        )
        figures.append(
            (
                "components.png",
                "Each component's index (its own healthy widths) in the recording with the highest median "
                "index; red: outside its band.",
            )
        )
    if spectrum is not None:
        _save(spectrum.plot(), folder / "spectrum.png")
        figures.append(
            (
                "spectrum.png",
                "The spectrum around the most moved component's lines: the recording (red) against its "
                "healthy baseline at the same condition (grey).",
            )
        )
    shown = rows.drop(columns=["min_index", "max_index"])
    _write_text(folder / "report.md", _markdown(title, index, shown, figures))
    page = folder / "report.html"
    _write_text(page, _html(title, index, shown, figures))
    return page


def _fmt(v):
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _markdown(title, index, rows, figures) -> str:
    lines = [f"# {title}", "", _verdict(index, rows), ""]
    lines += ["| " + " | ".join(rows.columns) + " |", "| " + " | ".join("---" for _ in rows.columns) + " |"]
    lines += ["| " + " | ".join(_fmt(v) for v in r) + " |" for r in rows.itertuples(index=False)]
    lines += ["", *[f"- `{c}`: {d}" for c, d in COLUMNS.items()], ""]
    for name, caption in figures:
        lines += [f"![{name}]({name})", "", caption, ""]
    return "\n".join(lines)


def _verdict(index, rows) -> str:
    damaged = rows[rows["index_state"] == "damaged"]
    t = index.thresholds
    text = (
        f"{len(rows)} recording(s); healthy band D ≤ {t.healthy_band:.2f} (fitted on the machines: "
        f"{', '.join(t.fitted_on) or 'shipped'}). "
    )
    if damaged.empty:
        return text + "Every recording's median index lies inside the healthy band."
    names = ", ".join(
        f"{Path(str(f)).name} ({c or 'no single component'})"
        for f, c in zip(damaged["file"], damaged["damaged_component"], strict=True)
    )
    return text + f"Outside the band: {names}."


def _html(title, index, rows, figures) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in rows.columns)
    body = "".join(
        "<tr class='{}'>".format("bad" if r.index_state == "damaged" else "ok")
        + "".join(f"<td>{html.escape(_fmt(v))}</td>" for v in r)
        + "</tr>"
        for r in rows.itertuples(index=False)
    )
    legend = "".join(f"<li><code>{html.escape(c)}</code>: {html.escape(d)}</li>" for c, d in COLUMNS.items())
    figs = "".join(
        f"<figure><img src='{html.escape(n)}' alt='{html.escape(n)}'>"
        f"<figcaption>{html.escape(c)}</figcaption></figure>"
        for n, c in figures
    )
    style = (
        "body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}"
        "table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;padding:3px 7px}"
        "tr.bad td{background:#fde8e8}tr.ok td{background:#eef8ee}img{max-width:100%}"
        "figcaption{font-size:13px;color:#555;margin-bottom:1.5em}"
    )
    return (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{style}</style></head><body><h1>{html.escape(title)}</h1>"
        f"<p>{html.escape(_verdict(index, rows))}</p><table><tr>{head}</tr>{body}</table>"
        f"<ul>{legend}</ul>{figs}"
        "</body></html>"
    )


def worst_recording_panels(model, X, conditions: pd.DataFrame, reference, table: pd.DataFrame, index):
    """(components Series, ComponentSpectrum or None) of the recording with the highest median index: its
    records' median component indices and the spectrum around its most often named component (else the
    machine's) on the channel where it moved most, against the references at its condition."""
    from .damage_index import index_features_step
    from .index_spectrum import component_spectrum
    from .label_free import _channel_of

    step = index_features_step(model)
    medians = table.groupby("file", sort=False)["damage_index"].median()
    worst = medians.idxmax()
    rows = np.flatnonzero(table["file"].to_numpy() == worst)
    components = index.grouped_components().iloc[rows].median()
    components.name = Path(str(worst)).name
    named = table["damaged_component"].iloc[rows]
    named = named[named.astype(str) != ""]
    group = str(named.mode().iloc[0]) if len(named) else "machine"
    component = group.split("/")[0]
    baseline = step.healthy_baseline(reference)
    at = baseline.match(
        step._with_measured_speed(conditions.iloc[rows[:1]], X[rows[:1]]).reset_index(drop=True)
    )[0]
    refs = np.flatnonzero(baseline.groups == at) if at >= 0 else np.arange(len(reference.records))
    ref_conditions = reference.conditions.iloc[refs].reset_index(drop=True)
    try:
        channel = _channel_of(
            step, X[rows], conditions.iloc[rows], reference.records[refs], ref_conditions, component
        )
        spectrum = component_spectrum(
            step, X[rows], conditions.iloc[rows], reference.records[refs], ref_conditions, component, channel
        )
        shown = f" (shown: {component})" if group != component else ""
        spectrum.title = f"{components.name}: {group}{shown}: {spectrum.title.split(': ', 1)[-1]}"
    except InputError:
        spectrum = None
    return components, spectrum
