"""Accuracy against noise: by the records' own SNR, and with white noise added to the test records."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from sklearn import config_context

from gearml.errors import InputError

from .evaluation import EvaluationResult
from .models import routed_kwargs
from .splits import format_value


@dataclass
class NoiseCurve:
    """Accuracy and MAE (levels) of out-of-fold predictions per signal-to-noise ratio (dB)."""

    scheme: str
    table: pd.DataFrame

    def to_dataframe(self) -> pd.DataFrame:
        return self.table.copy()

    def metrics(self) -> dict[str, float]:
        """``<scheme>_accuracy_snr_<x>db`` per SNR (``_snr_clean`` for no noise / no added noise)."""
        out = {}
        for r in self.table.itertuples():
            tag = (
                f"{format_value(r.snr_db).replace('.', 'p').replace('-', 'm')}db"
                if np.isfinite(r.snr_db)
                else "clean"
            )
            out[f"{self.scheme}_accuracy_snr_{tag}"] = float(r.accuracy)
        return out

    def plot(self, ax=None):
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3.8)) if ax is None else (ax.figure, ax)
        t = self.table[np.isfinite(self.table["snr_db"])]
        accuracy_color, mae_color = "tab:blue", "tab:red"
        ax.plot(t["snr_db"], t["accuracy"], "o-", color=accuracy_color, label="accuracy")
        clean = self.table[~np.isfinite(self.table["snr_db"])]
        if len(clean):
            ax.axhline(
                float(clean["accuracy"].iloc[0]), color=accuracy_color, ls=":", lw=1,
                label="accuracy, no added noise",
            )  # fmt: skip
        ax.set_xlabel("signal-to-noise ratio of the test records (dB)")
        ax.set_ylabel("accuracy", color=accuracy_color)
        ax.tick_params(axis="y", colors=accuracy_color)
        ax.set_ylim(0, 1.02)
        ax2 = ax.twinx()
        ax2.plot(t["snr_db"], t["mae_levels"], "s--", color=mae_color, label="MAE (damage levels)")
        ax2.set_ylabel("MAE (damage levels)", color=mae_color)
        ax2.tick_params(axis="y", colors=mae_color)
        ax2.set_ylim(bottom=0)
        lines = ax.get_lines() + ax2.get_lines()
        ax.legend(lines, [line.get_label() for line in lines], fontsize=8, loc="center right")
        scheme = self.scheme.removesuffix("_added_noise").replace("_", "-")
        what = "white noise added to the test records" if self.scheme.endswith("_added_noise") else "by SNR"
        ax.set_title(f"{scheme}: accuracy and MAE, {what}", fontsize=10)
        fig.tight_layout()
        return fig


def accuracy_by_noise(result: EvaluationResult, snr_db) -> NoiseCurve:
    """Accuracy and MAE of ``result``'s out-of-fold predictions grouped by the record's SNR (dB).

    ``snr_db``: one value per record of the evaluated table (NaN/inf = noise-free, shown as inf).
    """
    snr = np.asarray(snr_db, dtype=float)
    pred = result.predictions()
    pred["snr_db"] = np.where(np.isfinite(snr[pred["record"]]), snr[pred["record"]], np.inf)
    pred["correct"] = pred["y_true"] == pred["y_pred"]
    pred["abs_error"] = (pred["y_true"] - pred["y_pred"]).abs()
    table = (
        pred.groupby("snr_db")
        .agg(n_records=("record", "size"), accuracy=("correct", "mean"), mae_levels=("abs_error", "mean"))
        .reset_index()
        .sort_values("snr_db")
        .reset_index(drop=True)
    )
    return NoiseCurve(scheme=result.scheme, table=table)


def add_white_noise(records, n_channels: int, snr_db: float, rng: np.random.Generator) -> np.ndarray:
    """``records`` (n, n_channels * n_samples, channel-major) plus white noise at ``snr_db`` (dB) against
    each record's own power per channel: :func:`gearml.signals.noise.add_noise` on the
    (n, n_channels, n_samples) blocks, i.e. ``P_signal = mean(x²)`` of one record of one channel."""
    from gearml.signals.noise import add_noise

    x = np.asarray(records, dtype=float)
    if x.ndim != 2 or n_channels < 1 or x.shape[1] % n_channels:
        raise InputError(
            f"records must be 2-D with a width divisible by n_channels={n_channels}, got shape {x.shape}"
        )
    blocks = x.reshape(x.shape[0], n_channels, -1)
    return add_noise(blocks, snr_db, "white", rng).reshape(x.shape)


def noise_robustness(
    result: EvaluationResult,
    records,
    y,
    snr_db_levels: Sequence[float],
    *,
    n_channels: int,
    conditions: pd.DataFrame | None = None,
    reference: np.ndarray | None = None,
    seed: int = 0,
) -> NoiseCurve:
    """Accuracy against added noise: every fold's fitted pipeline of ``result`` (trained on clean
    records) predicts its test records with white noise added at each SNR (dB) by :func:`add_white_noise`
    (``gearml.signals.noise.add_noise``, as in the generated datasets: per record and channel,
    ``P_signal = mean(x²)``). ``conditions`` and the baseline ``reference`` mask as in :func:`evaluate`
    (reference records stay clean: the baseline taken at commissioning). ``snr_db`` inf = no added noise.
    """
    from gearml.features.conditioned import ReferenceRecords

    rng = np.random.default_rng(seed)
    y = np.asarray(y)
    records = np.asarray(records)
    conditions = None if conditions is None else conditions.reset_index(drop=True)
    ref = None if reference is None else np.asarray(reference, dtype=bool)
    out = []
    for snr in [np.inf, *[float(s) for s in snr_db_levels]]:
        correct, abs_error, n = 0, 0.0, 0
        for fold in result.folds:
            if fold.model is None:
                raise InputError(f"fold {fold.name!r} kept no fitted model")
            test = fold.test_index
            x = (
                records[test]
                if not np.isfinite(snr)
                else add_white_noise(records[test], n_channels, snr, rng)
            )
            kwargs = routed_kwargs(conditions, None, test, estimator=fold.model, method="predict")
            if ref is not None:
                test_ref = fold.test_reference_index
                if test_ref is None:
                    raise InputError(
                        f"fold {fold.name!r} of {result.scheme} was not evaluated in baseline mode"
                    )
                kwargs["reference"] = ReferenceRecords(records[test_ref], conditions.iloc[test_ref])
            with config_context(enable_metadata_routing=True):
                pred = np.asarray(fold.model.predict(x, **kwargs))
            truth = y[test]
            correct += int(np.sum(pred == truth))
            abs_error += float(np.sum(np.abs(pred.astype(float) - truth)))
            n += len(truth)
        out.append({"snr_db": snr, "n_records": n, "accuracy": correct / n, "mae_levels": abs_error / n})
    return NoiseCurve(scheme=f"{result.scheme}_added_noise", table=pd.DataFrame(out))
