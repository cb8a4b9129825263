"""Change-percentage sensitivity of features to damage (the paper's Eq. 7, Fig. 7 and Fig. 11).

``change_percentage(damaged, healthy)`` is Eq. 7 as a *fraction* (0.3 = 30 %);
``sensitivity_analysis(frame)`` turns a feature frame (``gearml.features.feature_frame``) into
per-level change fractions against the healthy state of the same condition and a sensitivity
ranking (``SensitivityResult`` with ``to_dataframe()``, ``plot()``, ``plot_boxes()``).
The paper's Section 3 sweep and its conclusions are in :mod:`gearml.features.section3`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from gearml.conditions import LOAD_CONDITIONS
from gearml.datasets.metadata import known
from gearml.errors import InputError

__all__ = [
    "change_percentage",
    "sensitivity_analysis",
    "SensitivityResult",
    "CONDITION_COLUMNS",
    "FIG11_FEATURES",
]

#: Metadata columns that define an operating condition (the healthy state is taken per condition).
CONDITION_COLUMNS = (*LOAD_CONDITIONS, "speed_rpm", "snr_db")
#: The four indicators of the paper's Fig. 11.
FIG11_FEATURES = ("kurtosis", "crest", "clearance", "impulse")


def change_percentage(damaged, healthy):
    """Paper Eq. 7, ``(I_damage - I_healthy) / I_healthy``, as a fraction (multiply by 100 for %).

    Broadcasts like numpy (e.g. ``damaged`` (n_levels, n_features) against ``healthy``
    (n_features,)); pandas inputs keep their index/columns. Where ``healthy`` is 0 the change is
    undefined: NaN is returned there with a ``RuntimeWarning`` naming the positions (never inf).
    """
    if isinstance(damaged, pd.Series | pd.DataFrame) or isinstance(healthy, pd.Series | pd.DataFrame):
        zero = healthy == 0
        if np.any(np.asarray(zero)):
            where = list(zero[zero].index) if isinstance(zero, pd.Series) else "some columns"
            warnings.warn(
                f"change_percentage: healthy value is 0 at {where}; change set to NaN",
                RuntimeWarning,
                stacklevel=2,
            )
            healthy = healthy.where(~zero)
        return (damaged - healthy) / healthy
    d = np.asarray(damaged, dtype=float)
    h = np.asarray(healthy, dtype=float)
    zero = h == 0
    if np.any(zero):
        where = np.argwhere(np.broadcast_to(zero, np.broadcast_shapes(d.shape, h.shape)))
        warnings.warn(
            f"change_percentage: healthy value is 0 at index {where[:10].tolist()}"
            f"{' ...' if len(where) > 10 else ''}; change set to NaN",
            RuntimeWarning,
            stacklevel=2,
        )
        h = np.where(zero, np.nan, h)
    out = (d - h) / h
    return out.item() if out.ndim == 0 else out


def _feature_columns(frame: pd.DataFrame, features) -> list[str]:
    if features is None:
        cols = [c for c in frame.columns if "__" in str(c)]
        if not cols:
            raise InputError("no feature columns (named '<channel>__<feature>') in the frame; pass features=")
        return cols
    cols = []
    for f in features:
        if f in frame.columns:
            cols.append(f)
        else:
            hits = [c for c in frame.columns if str(c).endswith(f"__{f}")]
            if not hits:
                raise InputError(f"feature {f!r} not in the frame; columns: {list(frame.columns)}")
            cols.extend(hits)
    return cols


@dataclass
class SensitivityResult:
    """Change fractions of features against the healthy state of the same condition.

    changes: long table, one row per (condition, level, feature): ``mean`` (feature mean over the
        records), ``healthy_mean`` and ``change`` (Eq. 7, fraction).
    samples: per-record change fractions (wide, feature columns) with the condition/level/label
        columns: the material of the Fig. 11 box plots.
    ranking: one row per feature, see ``sensitivity_analysis``.
    """

    changes: pd.DataFrame
    samples: pd.DataFrame
    ranking: pd.DataFrame
    features: tuple[str, ...]
    level_column: str
    condition_columns: tuple[str, ...]
    early_max_level: float

    def to_dataframe(self) -> pd.DataFrame:
        """Wide table: index (condition columns..., level), one column per feature, change fractions."""
        return self.changes.pivot_table(
            index=[*self.condition_columns, self.level_column],
            columns="feature",
            values="change",
            dropna=False,
        )[list(self.features)]

    def mean_change(self) -> pd.DataFrame:
        """Change fraction per level (rows) and feature (columns), averaged over the conditions."""
        return (
            self.changes.groupby([self.level_column, "feature"])["change"]
            .mean()
            .unstack()[list(self.features)]
        )

    def plot(self, features=None, ax=None, max_features: int = 12):
        """The paper's Fig. 7: change percentage of each feature against the damage (crack) level.
        ``features=None``: every feature, or the ``max_features`` that change most at the highest level
        when there are more (a band bank: 64 bands), named in the title."""
        import matplotlib.pyplot as plt

        table = self.mean_change()
        cols = list(table.columns) if features is None else _feature_columns(table, features)
        subset = ""
        if features is None and len(cols) > max_features:
            at_top = table[cols].iloc[-1].abs().sort_values(ascending=False, na_position="last")
            subset = f"\nthe {max_features} of {len(cols)} features that change most at the highest level"
            cols = list(at_top.index[:max_features])
        if ax is None:
            fig, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
        else:
            fig = ax.figure
        scale = 100.0 if self.level_column == "crack_level" else 1.0
        markers = "osd^v<>ph*x+"
        for i, c in enumerate(cols):
            ax.plot(
                table.index.to_numpy() * scale,
                100.0 * table[c].to_numpy(),
                marker=markers[i % len(markers)],
                label=short_names(cols)[c],
            )
        ax.axhline(0.0, color="0.6", lw=0.8)
        if np.nanmax(np.abs(100.0 * table[cols].to_numpy())) > 500.0:
            ax.set_yscale("symlog", linthresh=100.0)  # near-zero healthy skewness explodes Eq. 7
        ax.set_xlabel("crack level (%)" if self.level_column == "crack_level" else self.level_column)
        ax.set_ylabel("change percentage (%)")
        ax.set_title(
            f"Change percentage against the healthy state (paper Eq. 7, Fig. 7){subset}", fontsize=10
        )
        if len(cols) > 11:  # beside the axes, not over the curves
            ax.legend(fontsize="x-small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
        else:
            ax.legend(ncol=2, fontsize="small")
        ax.grid(alpha=0.3)
        return fig

    def plot_boxes(self, features=FIG11_FEATURES, by: str | None = None):
        """The paper's Fig. 11: per-record change percentages per damage case, grouped by ``by``
        (default: the first condition column, e.g. the load)."""
        import matplotlib.pyplot as plt

        cols = _feature_columns(self.samples, features)
        by = by or (self.condition_columns[0] if self.condition_columns else None)
        cases = (
            self.samples[[self.level_column, "label"]].drop_duplicates().sort_values(self.level_column)
            if "label" in self.samples
            else self.samples[[self.level_column]]
            .drop_duplicates()
            .sort_values(self.level_column)
            .assign(label=lambda d: d[self.level_column].astype(str))
        )
        groups = sorted(self.samples[by].dropna().unique()) if by else [None]
        n = len(cols)
        ncol = 2 if n > 1 else 1
        fig, axes = plt.subplots(
            (n + ncol - 1) // ncol,
            ncol,
            figsize=(6 * ncol, 3.8 * ((n + ncol - 1) // ncol)),
            constrained_layout=True,
            squeeze=False,
        )
        colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        width = len(cases) + 1
        for ax, col in zip(axes.flat, cols, strict=False):
            for g, group in enumerate(groups):
                rows = self.samples if group is None else self.samples[self.samples[by] == group]
                for k, level in enumerate(cases[self.level_column]):
                    data = 100.0 * rows.loc[rows[self.level_column] == level, col].dropna().to_numpy()
                    if len(data):
                        bp = ax.boxplot(data, positions=[g * width + k], widths=0.7, patch_artist=True)
                        bp["boxes"][0].set_facecolor(colours[k % len(colours)])
            ax.set_xticks([g * width + (len(cases) - 1) / 2 for g in range(len(groups))])
            ax.set_xticklabels([f"{group:g}" if by else "" for group in groups])
            ax.set_xlabel(by or "")
            ax.set_ylabel("change percentage (%)")
            ax.set_title(short_names(cols)[col])
            ax.grid(alpha=0.3, axis="y")
        for ax in list(axes.flat)[n:]:
            ax.set_visible(False)
        handles = [plt.Rectangle((0, 0), 1, 1, color=colours[k % len(colours)]) for k in range(len(cases))]
        fig.legend(handles, list(cases["label"]), loc="outside lower center", ncol=len(cases))
        return fig


def short_names(columns) -> dict[str, str]:
    """Column -> display name: the bare feature name when all columns are of one channel."""
    columns = [str(c) for c in columns]
    channels = {c.split("__", 1)[0] for c in columns if "__" in c}
    if len(channels) <= 1:
        return {c: c.split("__", 1)[-1] for c in columns}
    return {c: c for c in columns}


def sensitivity_analysis(
    frame: pd.DataFrame,
    features=None,
    *,
    level_column: str | None = None,
    condition_columns=None,
    early_max_level: float | None = None,
) -> SensitivityResult:
    """Change fractions per damage level against the healthy state of the same condition, and ranking.

    frame: a ``feature_frame`` (feature columns ``<channel>__<feature>`` + metadata). features:
    feature column names or bare feature names (default: every ``__`` column). level_column:
    ``crack_level`` when it is defined on every record, else ``damage_level``; the lowest level is
    the healthy state. condition_columns: default the columns of ``CONDITION_COLUMNS`` present.

    Ranking columns (per feature, computed on the change fraction averaged over conditions):
    ``change_at_max`` (at the highest level), ``slope`` (least-squares change per unit of level,
    through all levels; for crack levels 1.0 = 1 % change per 1 % crack), ``spearman`` (rank
    correlation of level and change: monotonic trend), ``spearman_records`` (of level and the
    per-record values), ``early_slope`` (change at the largest level <= ``early_max_level``, default
    0.3 for crack levels / 1 for damage levels, divided by that level), ``severe_slope`` (change
    from there to the highest level per unit of level), and ``rank``/``early_rank``/``severe_rank``
    (1 = largest absolute value of slope / early_slope / severe_slope).
    """
    cols = _feature_columns(frame, features)
    if level_column is None:
        level_column = default_level_column(frame)
    if level_column not in frame:
        raise InputError(f"level column {level_column!r} not in the frame")
    if condition_columns is None:
        condition_columns = tuple(c for c in CONDITION_COLUMNS if c in frame and known(frame[c]).any())
    condition_columns = tuple(condition_columns)
    levels = np.sort(frame[level_column].dropna().unique())
    if len(levels) < 2:
        raise InputError(
            f"{level_column} needs at least two levels (healthy + damaged), got {levels.tolist()}"
        )
    healthy_level = levels[0]
    if early_max_level is None:
        early_max_level = 0.3 if level_column == "crack_level" else 1.0
    keys = [*condition_columns, level_column]
    means = frame.groupby(keys, dropna=False)[cols].mean()
    changes, samples = [], []
    groups = frame.groupby(list(condition_columns), dropna=False) if condition_columns else [((), frame)]
    for cond, part in groups:
        cond = cond if isinstance(cond, tuple) else (cond,)
        healthy = part.loc[part[level_column] == healthy_level, cols]
        if healthy.empty:
            raise InputError(
                f"no healthy ({level_column} = {healthy_level}) records for condition "
                f"{dict(zip(condition_columns, cond, strict=True))}"
            )
        h = healthy.mean()
        m = means.loc[cond] if condition_columns else means
        ch = change_percentage(m, h)
        long = ch.stack(future_stack=True).rename("change").reset_index()
        long.columns = [level_column, "feature", "change"]
        long["mean"] = m.stack(future_stack=True).to_numpy()
        long["healthy_mean"] = long["feature"].map(h)
        for c, v in zip(condition_columns, cond, strict=True):
            long[c] = v
        changes.append(long)
        s = change_percentage(part[cols], h)
        extra = [
            c for c in (*condition_columns, level_column, "label", "damage_level", "record_id") if c in part
        ]
        samples.append(pd.concat([part[list(dict.fromkeys(extra))], s], axis=1))
    changes = pd.concat(changes, ignore_index=True)[[*keys, "feature", "mean", "healthy_mean", "change"]]
    samples = pd.concat(samples).sort_index()
    result = SensitivityResult(
        changes, samples, pd.DataFrame(), tuple(cols), level_column, condition_columns, float(early_max_level)
    )
    result.ranking = _ranking(result, frame)
    return result


def default_level_column(frame: pd.DataFrame) -> str:
    """``crack_level`` when it is known on every record (simulations), else ``damage_level``."""
    return "crack_level" if "crack_level" in frame and frame["crack_level"].notna().all() else "damage_level"


def _spearman(x, y) -> float:
    """Spearman rank correlation; NaN (no warning) for fewer than 3 points or a constant input."""
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(spearmanr(x, y).statistic)


def _ranking(result: SensitivityResult, frame: pd.DataFrame) -> pd.DataFrame:
    table = result.mean_change()
    lv = table.index.to_numpy(dtype=float)
    early_levels = lv[(lv > lv[0]) & (lv <= result.early_max_level + 1e-12)]
    early = early_levels.max() if len(early_levels) else lv[1]
    rows = []
    for c in table.columns:
        y = table[c].to_numpy(dtype=float)
        ok = np.isfinite(y)
        slope = np.polyfit(lv[ok] - lv[0], y[ok], 1)[0] if ok.sum() >= 2 else np.nan
        y_early = table.loc[early, c]
        severe = (y[-1] - y_early) / (lv[-1] - early) if lv[-1] > early else np.nan
        rec = frame[[result.level_column, c]].dropna()
        rows.append(
            {
                "feature": c,
                "change_at_max": y[-1],
                "slope": slope,
                "spearman": _spearman(lv[ok], y[ok]),
                "spearman_records": _spearman(rec[result.level_column].to_numpy(), rec[c].to_numpy()),
                "early_level": early,
                "change_at_early": y_early,
                "early_slope": y_early / (early - lv[0]),
                "severe_slope": severe,
            }
        )
    rank = pd.DataFrame(rows).set_index("feature")
    for name, col in (("rank", "slope"), ("early_rank", "early_slope"), ("severe_rank", "severe_slope")):
        rank[name] = rank[col].abs().rank(ascending=False, method="min").astype("Int64")
    return rank.sort_values("rank")
