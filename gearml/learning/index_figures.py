"""Figures of the damage index: the index against the healthy band, the components' contributions, a trend.

Every figure shows the healthy band (D ≤ T, shaded) so a reader sees at once which records left it; the
index axis is logarithmic (healthy records sit near 0.5, damaged ones reach tens).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["plot_components", "plot_component_states", "plot_index", "plot_index_by_state", "plot_trend"]

_STATE_COLOURS = {"healthy": "tab:green", "damaged": "tab:red"}


def _band(ax, thresholds, horizontal: bool = True):
    t = thresholds.healthy_band
    if horizontal:
        ax.axhspan(
            ax.get_ylim()[0] if ax.get_yscale() == "log" else 0, t, color="tab:green", alpha=0.08, zorder=0
        )
        ax.axhline(t, color="tab:green", lw=1.2, label=f"healthy band: D ≤ T = {t:.2f}")
        if thresholds.advanced is not None:
            ax.axhline(
                thresholds.advanced,
                color="tab:orange",
                lw=1.0,
                ls="--",
                label=f"advanced damage: D > {thresholds.advanced:.2f}",
            )
    else:
        ax.axvspan(0, t, color="tab:green", alpha=0.08, zorder=0)
        ax.axvline(t, color="tab:green", lw=1.2, label=f"healthy band: C ≤ T = {t:.2f}")


def _plain_log(ax, axis: str = "y") -> None:
    """Log-axis ticks at 1, 2, 5 × 10^k written as plain numbers (0.5, 1, 2, 5, 10)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    target = ax.yaxis if axis == "y" else ax.xaxis
    target.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    target.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    target.set_minor_formatter(NullFormatter())


def _log_limits(ax, values, thresholds):
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    lo = min(v.min() if v.size else 0.1, thresholds.healthy_band) / 1.6
    hi = max(v.max() if v.size else 1.0, thresholds.healthy_band, thresholds.advanced or 0) * 1.6
    ax.set_ylim(lo, hi)
    _plain_log(ax)


def plot_index(
    index, thresholds, labels=None, null=None, x=None, xlabel="record", ax=None, title=None, groups=None
):
    """The index of every record (log axis) against the healthy band; points coloured by ``labels``
    (e.g. the index state); ``null``: the healthy references' own index (grey, left); ``groups``: a name
    per record (its recording), consecutive runs of one name separated and labelled."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.6)) if ax is None else (ax.figure, ax)
    index = np.asarray(index, dtype=float)
    x = np.arange(len(index)) if x is None else np.asarray(x)
    ax.set_yscale("log")
    _log_limits(ax, np.r_[index, [] if null is None else null], thresholds)
    _band(ax, thresholds)
    if null is not None and len(null):
        ax.scatter(
            np.full(len(null), x.min() - 0.08 * max(np.ptp(x), 1)),
            null,
            s=10,
            color="0.6",
            label="healthy references (left out one at a time)",
        )
    labels = np.asarray(["record"] * len(index) if labels is None else labels, dtype=object)
    for label in dict.fromkeys(labels):
        sel = labels == label
        ax.scatter(x[sel], index[sel], s=16, color=_STATE_COLOURS.get(str(label)), label=str(label), zorder=3)
    if groups is not None and len(index):
        groups = [str(g) for g in groups]
        starts = [0] + [i for i in range(1, len(groups)) if groups[i] != groups[i - 1]]
        for k, start in enumerate(starts):
            end = starts[k + 1] if k + 1 < len(starts) else len(groups)
            if start:
                ax.axvline(x[start] - 0.5, color="0.75", lw=0.8)
            if len(starts) <= 12:
                ax.text(
                    (x[start] + x[end - 1]) / 2,
                    ax.get_ylim()[0] * 1.08,
                    groups[start],
                    ha="center",
                    va="bottom",
                    fontsize=6,
                    color="0.35",
                    rotation=0 if len(starts) <= 4 else 20,
                )
    ax.set_xlabel(xlabel)
    ax.set_ylabel("damage index D (healthy widths)")
    ax.set_title(title or "damage index against the machine's healthy band", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.25, which="both")
    fig.tight_layout()
    return fig


def plot_index_by_state(index, states, class_names, thresholds, null=None, title=None, ax=None):
    """The index of labelled records, one column per damage state (jittered), the healthy references'
    null first, against the healthy band: what a label-free assessment of the data looks like."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(1.3 * len(class_names) + 3, 3.8)) if ax is None else (ax.figure, ax)
    index = np.asarray(index, dtype=float)
    states = np.asarray(states)
    ax.set_yscale("log")
    _log_limits(ax, np.r_[index, [] if null is None else null], thresholds)
    _band(ax, thresholds)
    rng = np.random.default_rng(0)
    ticks, names = [], []
    if null is not None and len(null):
        ax.scatter(rng.uniform(-0.25, 0.25, len(null)), null, s=9, color="0.55")
        ticks.append(0)
        names.append("healthy\nreferences")
    for i, name in enumerate(class_names):
        sel = states == i
        if not sel.any():
            continue
        pos = i + 1
        inside = index[sel] <= thresholds.healthy_band
        colour = "tab:green" if i == 0 else "tab:red"
        ax.scatter(pos + rng.uniform(-0.25, 0.25, sel.sum()), index[sel], s=11, color=colour, alpha=0.75)
        ax.text(pos, ax.get_ylim()[1] / 1.25, f"{inside.mean():.0%} in band", ha="center", fontsize=7)
        ticks.append(pos)
        names.append(name)
    ax.set_xticks(ticks, names, fontsize=8)
    ax.set_ylabel("damage index D (healthy widths)")
    ax.set_title(title or "damage index per state (label-free: no damaged record used)", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(axis="y", alpha=0.25, which="both")
    fig.tight_layout()
    return fig


def plot_components(components: pd.Series, thresholds, title=None, ax=None):
    """One record's (or a mean's) component indices as bars against the healthy band; those outside it
    in red, largest first."""
    import matplotlib.pyplot as plt

    values = components.sort_values()
    fig, ax = plt.subplots(figsize=(6.5, 0.28 * len(values) + 1.4)) if ax is None else (ax.figure, ax)
    colours = ["tab:red" if v > thresholds.healthy_band else "tab:green" for v in values]
    ax.barh(range(len(values)), values.to_numpy(), color=colours)
    ax.set_yticks(range(len(values)), [str(k) for k in values.index], fontsize=8)
    ax.set_xscale("log")
    ax.set_xlim(
        min(values.min(), thresholds.healthy_band) / 1.6, max(values.max(), thresholds.healthy_band) * 1.6
    )
    _plain_log(ax, "x")
    _band(ax, thresholds, horizontal=False)
    for i, v in enumerate(values.to_numpy()):
        ax.text(v, i, f" {v:.1f}", va="center", fontsize=7)
    ax.set_xlabel("component index C_k (its own healthy widths)")
    ax.set_title(title or "components' contributions", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def plot_component_states(C: pd.DataFrame, states, class_names, thresholds, title=None, ax=None):
    """Median component index per damage state (rows) and component (columns), cells outside the band
    outlined: where each state's damage shows."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    states = np.asarray(states)
    present = [i for i in range(len(class_names)) if (states == i).any()]
    table = pd.DataFrame([C[states == i].median() for i in present], index=[class_names[i] for i in present])
    fig, ax = (
        plt.subplots(figsize=(0.75 * table.shape[1] + 2.5, 0.5 * table.shape[0] + 1.8))
        if ax is None
        else (ax.figure, ax)
    )
    vmax = max(float(table.to_numpy().max()), 2 * thresholds.healthy_band)
    im = ax.imshow(table.to_numpy(), cmap="Reds", norm=LogNorm(vmin=0.2, vmax=vmax), aspect="auto")
    for i in range(table.shape[0]):
        for j in range(table.shape[1]):
            v = table.iat[i, j]
            ax.text(
                j,
                i,
                f"{v:.1f}",
                ha="center",
                va="center",
                fontsize=7,
                color="white" if v > 0.3 * vmax else "black",
            )
            if v > thresholds.healthy_band:
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, ec="black", lw=1.2))
    ax.set_xticks(range(table.shape[1]), list(table.columns), rotation=40, ha="right", fontsize=8)
    ax.set_yticks(range(table.shape[0]), list(table.index), fontsize=8)
    bar = fig.colorbar(im, ax=ax, fraction=0.04)
    bar.set_label("median C_k (healthy widths)", fontsize=8)
    from matplotlib.ticker import FixedLocator, FuncFormatter

    bar.ax.yaxis.set_major_locator(
        FixedLocator([v for v in (0.2, 0.5, 1, 2, 5, 10, 20, 50, 100) if v <= vmax])
    )
    bar.ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    bar.ax.yaxis.set_minor_locator(FixedLocator([]))
    ax.set_title(
        title or f"components outside their band (C_k > {thresholds.healthy_band:.2f}) are outlined",
        fontsize=9,
    )
    fig.tight_layout()
    return fig


def plot_trend(trend: pd.DataFrame, thresholds, xlabel="recording", title=None, ax=None):
    """Median index per recording (records' range as whiskers) in the order of ``trend`` against the
    healthy band; ``trend`` has ``order_key``, ``median_index``, ``min_index``, ``max_index``,
    ``index_state``."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(max(6, 0.35 * len(trend) + 3), 3.6)) if ax is None else (ax.figure, ax)
    x = np.arange(len(trend))
    ax.set_yscale("log")
    _log_limits(ax, np.r_[trend["min_index"], trend["max_index"]], thresholds)
    _band(ax, thresholds)
    med = trend["median_index"].to_numpy()
    err = np.vstack([med - trend["min_index"].to_numpy(), trend["max_index"].to_numpy() - med])
    ax.errorbar(x, med, yerr=err, color="0.35", lw=0.8, capsize=2, zorder=2)
    colours = [_STATE_COLOURS.get(s, "0.3") for s in trend["index_state"]]
    ax.scatter(x, med, c=colours, s=24, zorder=3)
    ax.set_xticks(x, [str(k) for k in trend["order_key"]], rotation=45, ha="right", fontsize=7)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("median damage index D")
    ax.set_title(title or "damage index over time (green: inside the healthy band, red: outside)", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.25, which="both")
    fig.tight_layout()
    return fig
