"""Change-percentage sensitivity of features to damage (the paper's Eq. 7, Fig. 7 and Fig. 11).

``change_percentage(damaged, healthy)`` is Eq. 7 as a *fraction* (0.3 = 30 %);
``sensitivity_analysis(frame)`` turns a feature frame (``gearml.features.feature_frame``) into
per-level change fractions against the healthy state of the same condition and a sensitivity
ranking (``SensitivityResult`` with ``to_dataframe()``, ``plot()``, ``plot_boxes()``).
``paper_section3_sweep()`` is the documented simulated crack sweep behind the paper's Section 3
conclusions, ``section3_conclusions(change)`` checks those conclusions on a change table.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

__all__ = [
    "change_percentage",
    "sensitivity_analysis",
    "SensitivityResult",
    "CONDITION_COLUMNS",
    "FIG11_FEATURES",
    "CrackSweep",
    "paper_section3_sweep",
    "section3_conclusions",
    "SECTION3_CHANNEL",
    "SECTION3_LOAD_NM",
    "SECTION3_SPEED_RPM",
    "SECTION3_LEVELS",
]

#: Metadata columns that define an operating condition (the healthy baseline is taken per condition).
CONDITION_COLUMNS = ("load_nm", "load_percent", "speed_rpm", "snr_db")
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
            raise ValueError("no feature columns (named '<channel>__<feature>') in the frame; pass features=")
        return cols
    cols = []
    for f in features:
        if f in frame.columns:
            cols.append(f)
        else:
            hits = [c for c in frame.columns if str(c).endswith(f"__{f}")]
            if not hits:
                raise KeyError(f"feature {f!r} not in the frame; columns: {list(frame.columns)}")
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

    def plot(self, features=None, ax=None):
        """The paper's Fig. 7: change percentage of each feature against the damage (crack) level."""
        import matplotlib.pyplot as plt

        table = self.mean_change()
        cols = list(table.columns) if features is None else _feature_columns(table, features)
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
        ax.set_title("Change percentage against the healthy state (paper Eq. 7, Fig. 7)")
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
        level_column = (
            "crack_level" if "crack_level" in frame and frame["crack_level"].notna().all() else "damage_level"
        )
    if level_column not in frame:
        raise KeyError(f"level column {level_column!r} not in the frame")
    if condition_columns is None:
        condition_columns = tuple(c for c in CONDITION_COLUMNS if c in frame and frame[c].notna().any())
    condition_columns = tuple(condition_columns)
    levels = np.sort(frame[level_column].dropna().unique())
    if len(levels) < 2:
        raise ValueError(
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
            raise ValueError(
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


# ------------------------------------------------------------------ the paper's Section 3 on the simulator
#: Channel, load and speed that correspond to the paper's Section 3 analysis in our model (lead's
#: decision, docs/features.md): the sun-2 rotational response (the fixed-frame sun translations of the
#: in-phase planets cancel for a healthy set), mid-range load, the paper's 700 rpm, no added noise.
SECTION3_CHANNEL = "sun2_torsional_accel"
SECTION3_LOAD_NM = 600.0
SECTION3_SPEED_RPM = 700.0
SECTION3_LEVELS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)

#: Operationalisation of the conclusions (fixed before looking at the simulated numbers).
SHAPE_MAX_CHANGE = 0.10  # "hardly responds": |change| < 10 % at every level
RMS_STD_MAX_CHANGE_AT_70 = 0.30  # "RMS and σ change less than 30 % at 70 %"
STEADY_TOLERANCE = 0.01  # "rise steadily": no step down by more than 1 percentage point; > 0 at 70 %
SHARP_RATIO = 3.0  # "sharply from 50 %": mean step 50->70 % >= 3 x |mean step 0->50 %| ...
SHARP_MIN_RISE = 0.10  # ... and the change rises by >= 10 percentage points from 50 to 70 %
EARLY_LEVELS = (0.1, 0.2, 0.3)  # "impulse most sensitive for 0-30 %": largest |mean change| at 10-30 %


@dataclass
class CrackSweep:
    """A simulated crack sweep: feature frame, its sensitivity analysis and how it was made.

    frame: ``<channel>__<feature>`` columns + dataset-contract metadata (one row per simulation and
    noise realisation); result: ``sensitivity_analysis(frame)``; change: mean change fraction per
    crack level (rows) and bare feature name (columns) of the first channel.
    """

    frame: pd.DataFrame
    result: SensitivityResult
    channels: tuple[str, ...]
    load_torque_nm: float
    input_speed_rpm: float
    snr_db: float | None
    seeds: tuple[int, ...]
    simulation_stats: dict

    @property
    def change(self) -> pd.DataFrame:
        return self.change_of(self.channels[0])

    def change_of(self, channel: str) -> pd.DataFrame:
        """Mean change fraction per crack level and feature of one channel (bare feature names)."""
        table = self.result.mean_change()
        cols = [c for c in table.columns if str(c).startswith(f"{channel}__")]
        if not cols:
            raise KeyError(f"channel {channel!r} not in the sweep; channels: {list(self.channels)}")
        return table[cols].rename(columns=lambda c: c.split("__", 1)[1])

    def to_dataframe(self) -> pd.DataFrame:
        """Change fractions per crack level (rows) and ``<channel>__<feature>`` (columns)."""
        return self.result.mean_change()

    def conclusions(self, channel: str | None = None) -> pd.DataFrame:
        """``section3_conclusions`` of one channel (default the first)."""
        return section3_conclusions(self.change_of(channel or self.channels[0]))

    def plot(self, features=None, ax=None):
        """The paper's Fig. 7 for this sweep."""
        return self.result.plot(features=features, ax=ax)


def paper_section3_sweep(
    levels=SECTION3_LEVELS,
    seeds=(1, 2),
    *,
    channels=(SECTION3_CHANNEL,),
    load_torque_nm: float = SECTION3_LOAD_NM,
    input_speed_rpm: float = SECTION3_SPEED_RPM,
    snr_db: float | None = None,
    noise_color: str = "white",
    noise_seed: int = 0,
    duration_s: float = 2.0,
    progress: bool = False,
) -> CrackSweep:
    """Simulate the paper preset at each crack level and analyse the paper's 11 indicators (Section 3).

    One ``simulate(paper_gearset(level), OperatingCondition(input_speed_rpm, load_torque_nm),
    SimulationOptions(seed=s, duration_s=duration_s))`` per level and seed (the seed draws the mesh
    phase, i.e. where the cracked tooth starts), channels as in ``SimulationResult.sensors``, 5120 Hz.
    ``snr_db``: None for the noise-free responses of the paper's Section 3, else white (or
    ``noise_color``) noise at that SNR added per record by ``gearml.signals.noise.add_noise``.
    Defaults: the lead's correspondence to the paper (``SECTION3_*``: sun-2 rotational acceleration,
    600 N·m, 700 rpm, noise-free). About 1.5 s per simulation.
    """
    from tqdm.auto import tqdm

    from gearml.datasets.generation import crack_label
    from gearml.physics.presets import paper_gearset
    from gearml.physics.simulate import OperatingCondition, SimulationOptions, simulate
    from gearml.signals.noise import add_noise

    from .transformer import FeatureExtractor

    levels = tuple(float(v) for v in levels)
    seeds = tuple(int(s) for s in seeds)
    channels = (channels,) if isinstance(channels, str) else tuple(channels)
    if len(levels) < 2 or min(levels) != 0.0:
        raise ValueError(f"levels must include the healthy level 0.0 and one crack level, got {levels}")
    if not seeds:
        raise ValueError("seeds must name at least one simulation seed")
    if snr_db is not None and not np.isfinite(snr_db):
        raise ValueError(f"snr_db must be a finite SNR in dB or None (noise-free), got {snr_db!r}")
    condition = OperatingCondition(input_speed_rpm, load_torque_nm)
    rng = np.random.default_rng(noise_seed)
    rows, meta, wall = [], [], 0.0
    fs_hz = None
    for i, level in enumerate(tqdm(levels, desc="crack sweep", disable=not progress)):
        for seed in seeds:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # tooth-separation notices at low load
                sim = simulate(
                    paper_gearset(crack_level=level),
                    condition,
                    SimulationOptions(seed=seed, duration_s=duration_s),
                )
            missing = [c for c in channels if c not in sim.sensors]
            if missing:
                raise KeyError(f"channels {missing} not simulated; sensors: {list(sim.sensors)}")
            fs_hz, wall = sim.fs_hz, wall + sim.stats.get("total_s", 0.0)
            x = [sim.sensors[c] for c in channels]
            if snr_db is not None:
                x = [add_noise(xc, snr_db, noise_color, rng) for xc in x]
            rows.append(np.concatenate(x))
            meta.append(
                {
                    "record_id": len(meta),
                    "recording_id": f"section3-c{level:.2f}-s{seed}",
                    "label": crack_label(level),
                    "damage_level": i,
                    "crack_level": level,
                    "load_nm": float(load_torque_nm),
                    "speed_rpm": float(input_speed_rpm),
                    "snr_db": np.nan if snr_db is None else float(snr_db),
                    "repeat": seed,
                    "source": "simulated",
                }
            )
    ext = FeatureExtractor(fs_hz=fs_hz, n_channels=len(channels), channel_names=channels)
    feats = pd.DataFrame(ext.fit_transform(np.vstack(rows)), columns=ext.get_feature_names_out())
    frame = pd.concat([feats, pd.DataFrame(meta)], axis=1)
    return CrackSweep(
        frame,
        sensitivity_analysis(frame),
        channels,
        float(load_torque_nm),
        float(input_speed_rpm),
        snr_db,
        seeds,
        {"simulations": len(rows), "wall_time_s": wall},
    )


def section3_conclusions(change: pd.DataFrame) -> pd.DataFrame:
    """Check the paper's Section 3 conclusions on a change table (crack level rows, bare feature columns).

    ``change`` as ``CrackSweep.change``: mean change fractions (Eq. 7) with index 0.0, 0.1, ..., 0.7
    and the 11 paper indicators as columns. Operationalisation (constants of this module):

    - shape: "hardly responds": |change| < ``SHAPE_MAX_CHANGE`` (10 %) at every level;
    - rms_std: |change| of RMS and σ at 70 % < ``RMS_STD_MAX_CHANGE_AT_70`` (30 %);
    - crest, clearance, impulse: "rise steadily": no step between consecutive levels goes down by
      more than ``STEADY_TOLERANCE`` (1 percentage point) and the change at 70 % is > 0;
    - kurtosis, skewness: "rise sharply from 50 %": the mean step per 10 % from 50 to 70 % is at least
      ``SHARP_RATIO`` (3) times |the mean step per 10 % from 0 to 50 %| and the rise from 50 to 70 % is
      at least ``SHARP_MIN_RISE`` (10 percentage points);
    - impulse_early: "impulse most sensitive for 0-30 %": of the 11, impulse has the largest |mean
      change| over the levels ``EARLY_LEVELS`` (10, 20, 30 %).

    Returns one row per conclusion: ``holds`` (bool), ``value`` (the deciding number) and ``detail``
    (the measured numbers, in %).
    """
    need = {0.0, 0.5, 0.7, *EARLY_LEVELS}
    idx = np.round(change.index.to_numpy(dtype=float), 6)
    if not need <= set(idx.tolist()):
        raise ValueError(f"change needs the crack levels {sorted(need)}, got {idx.tolist()}")
    c = change.set_axis(idx)
    pct = lambda v: f"{100 * v:+.1f} %"  # noqa: E731
    rows = []
    shape = c["shape"].abs().max()
    rows.append(
        ("shape", bool(shape < SHAPE_MAX_CHANGE), shape, f"max |change| {100 * shape:.1f} % (limit 10 %)")
    )
    rms, std = c.loc[0.7, "rms"], c.loc[0.7, "std"]
    rows.append(
        (
            "rms_std",
            bool(abs(rms) < RMS_STD_MAX_CHANGE_AT_70 and abs(std) < RMS_STD_MAX_CHANGE_AT_70),
            max(abs(rms), abs(std)),
            f"at 70 %: RMS {pct(rms)}, σ {pct(std)} (limit ±30 %)",
        )
    )
    for f in ("crest", "clearance", "impulse"):
        y = c[f].to_numpy(dtype=float)
        worst = float(np.min(np.diff(y)))
        steps = ", ".join(f"{100 * v:+.1f}" for v in y)
        rows.append(
            (
                f,
                bool(worst >= -STEADY_TOLERANCE and y[-1] > 0),
                worst,
                f"changes {steps} %; smallest step {100 * worst:+.1f} pp",
            )
        )
    for f in ("kurtosis", "skewness"):
        early = (c.loc[0.5, f] - c.loc[0.0, f]) / 5
        late = (c.loc[0.7, f] - c.loc[0.5, f]) / 2
        rows.append(
            (
                f,
                bool(late >= SHARP_RATIO * abs(early) and late * 2 >= SHARP_MIN_RISE),
                late / abs(early) if early != 0 else np.inf,
                f"mean step 0-50 % {100 * early:+.1f} pp, 50-70 % {100 * late:+.1f} pp; "
                f"change at 50/60/70 %: {pct(c.loc[0.5, f])}, {pct(c.loc[0.6, f])}, {pct(c.loc[0.7, f])}",
            )
        )
    early_mean = c.loc[list(EARLY_LEVELS)].mean().abs().sort_values(ascending=False)
    rows.append(
        (
            "impulse_early",
            bool(early_mean.index[0] == "impulse"),
            early_mean["impulse"],
            f"|mean change| at 10-30 %: impulse {100 * early_mean['impulse']:.2f} %, largest "
            f"{early_mean.index[0]} {100 * early_mean.iloc[0]:.2f} %, rank of impulse "
            f"{list(early_mean.index).index('impulse') + 1}/{len(early_mean)}",
        )
    )
    return pd.DataFrame(rows, columns=["conclusion", "holds", "value", "detail"]).set_index("conclusion")
