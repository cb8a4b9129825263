"""The paper's Section 3 on the simulator: the documented crack sweep and its conclusions.

``paper_section3_sweep()`` generates the sweep of ``experiments/datasets/section3.toml`` through the one
generation loop (``gearml.datasets.generation``: cached, parallel, resumable; metadata from the one
metadata builder) and analyses the paper's 11 indicators with
:func:`gearml.features.sensitivity.sensitivity_analysis`; ``section3_conclusions(change)`` checks the
paper's Section 3 conclusions on a change table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from gearml.errors import InputError

from .sensitivity import SensitivityResult, sensitivity_analysis

__all__ = [
    "CrackSweep",
    "paper_section3_sweep",
    "section3_config",
    "section3_conclusions",
    "SECTION3_CHANNEL",
    "SECTION3_LOAD_NM",
    "SECTION3_SPEED_RPM",
    "SECTION3_LEVELS",
]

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

    frame: ``<channel>__<feature>`` columns + the dataset's metadata (one row per record, from the one
    metadata builder ``gearml.datasets.metadata``); result: ``sensitivity_analysis(frame)``; change:
    mean change fraction per crack level (rows) and bare feature name (columns) of the first channel;
    dataset: the generated (cached) dataset the frame was computed from.
    """

    frame: pd.DataFrame
    result: SensitivityResult
    channels: tuple[str, ...]
    load_nm: float
    speed_rpm: float
    snr_db: float | None
    runs: int
    dataset: object
    simulation_stats: dict

    @property
    def change(self) -> pd.DataFrame:
        return self.change_of(self.channels[0])

    def change_of(self, channel: str) -> pd.DataFrame:
        """Mean change fraction per crack level and feature of one channel (bare feature names)."""
        table = self.result.mean_change()
        cols = [c for c in table.columns if str(c).startswith(f"{channel}__")]
        if not cols:
            raise InputError(f"channel {channel!r} not in the sweep; channels: {list(self.channels)}")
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


SECTION3_CONFIG = "section3"
"""``experiments/datasets/section3.toml``: the sweep as a dataset config (generated and cached like any)."""


def section3_config(
    levels=SECTION3_LEVELS,
    runs: int = 2,
    *,
    channels=(SECTION3_CHANNEL,),
    load_nm: float = SECTION3_LOAD_NM,
    speed_rpm: float = SECTION3_SPEED_RPM,
    snr_db: float | None = None,
    noise_color: str = "white",
    duration_s: float = 2.0,
):
    """The generation config of a Section 3 sweep: ``experiments/datasets/section3.toml`` with the given
    changes (a changed sweep gets its own dataset name, ``section3-<hash>``, so each is cached apart)."""
    import dataclasses

    from gearml.datasets.config import load_config
    from gearml.datasets.generation import default_config_path

    levels = tuple(float(v) for v in levels)
    channels = (channels,) if isinstance(channels, str) else tuple(channels)
    if len(levels) < 2 or min(levels) != 0.0:
        raise InputError(f"levels must include the healthy level 0.0 and one crack level, got {levels}")
    if int(runs) != runs or runs < 1:
        raise InputError(f"runs must be a whole number >= 1 (simulations per level), got {runs!r}")
    if snr_db is not None and not np.isfinite(snr_db):
        raise InputError(f"snr_db must be a finite SNR in dB or None (noise-free), got {snr_db!r}")
    base = load_config(default_config_path(SECTION3_CONFIG))
    config = dataclasses.replace(
        base,
        grid=dataclasses.replace(
            base.grid,
            crack_levels=levels,
            loads_nm=(float(load_nm),),
            speeds_rpm=(float(speed_rpm),),
            snr_db=(np.inf if snr_db is None else float(snr_db),),
            noise_colors=(noise_color,),
            repeats=int(runs),
        ),
        recording=dataclasses.replace(
            base.recording,
            duration_s=float(duration_s),
            record_duration_s=float(duration_s),
            channels=channels,
        ),
    )
    if config != base:
        config = dataclasses.replace(config, name=f"{base.name}-{config.config_hash()[:10]}")
    return config


def paper_section3_sweep(
    levels=SECTION3_LEVELS,
    runs: int = 2,
    *,
    channels=(SECTION3_CHANNEL,),
    load_nm: float = SECTION3_LOAD_NM,
    speed_rpm: float = SECTION3_SPEED_RPM,
    snr_db: float | None = None,
    noise_color: str = "white",
    duration_s: float = 2.0,
    datasets_dir=None,
    workers: int | None = None,
    progress: bool = False,
) -> CrackSweep:
    """The paper's Section 3 sweep: the dataset of :func:`section3_config` (``gearml.datasets.generate``:
    cached in ``datasets/``, generated on first use) and the paper's 11 indicators per record, analysed
    with :func:`gearml.features.sensitivity.sensitivity_analysis`.

    Defaults: the lead's correspondence to the paper (``SECTION3_*``: sun-2 rotational acceleration,
    600 N·m, 700 rpm, noise-free, 2 runs of 2 s per level differing in where the cracked tooth starts).
    ``snr_db``: None for the noise-free responses of the paper's Section 3, else ``noise_color`` noise at
    that SNR added per record by the generator.
    """
    from gearml.datasets.generation import run_generation

    from .transformer import feature_frame

    config = section3_config(
        levels, runs, channels=channels, load_nm=load_nm, speed_rpm=speed_rpm, snr_db=snr_db,
        noise_color=noise_color, duration_s=duration_s,
    )  # fmt: skip
    # a derived cache like ``datasets.ensure``: regenerated when the config or the generator changed
    report = run_generation(
        config, datasets_dir=datasets_dir, workers=workers, progress=progress, overwrite=True
    )
    frame = feature_frame(report.dataset, config.recording.channels, features="paper")
    return CrackSweep(
        frame,
        sensitivity_analysis(frame),
        config.recording.channels,
        float(load_nm),
        float(speed_rpm),
        snr_db,
        int(runs),
        report.dataset,
        {
            "simulations": report.n_units,
            "cache_hit": report.cache_hit,
            "wall_time_s": report.wall_time_s,
            "simulation_wall_time_s_total": report.dataset.manifest.get("simulation_wall_time_s_total"),
        },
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
        raise InputError(f"change needs the crack levels {sorted(need)}, got {idx.tolist()}")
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
