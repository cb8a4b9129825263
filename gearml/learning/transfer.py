"""Transfer evaluation: train on one dataset, assess another one: ``run_transfer(config, test)``.

The experiment ``config`` runs on its own dataset A as always (:func:`~gearml.learning.experiment.
run_experiment`: its schemes score every model on A, the champion is chosen on A alone); every model
fitted on all of A (the exported pipeline) then assesses dataset B, e.g. the real recordings of the
machine a simulation A describes. B is held to A's layout (sampling rate, channels, record length,
tachometer channel) and its labels to A's (matched by name, so B's levels are A's). In baseline mode
B's healthy reference records are its own: the first ``reference_fraction`` of every healthy recording
of B (:func:`~gearml.learning.splits.reference_mask`), given as ``reference=`` and never scored; every
model scores the same records of B (all others). Nothing of B is fitted or chosen on.

Results (:class:`TransferResult`): per model the accuracy over B's damage states, the healthy-vs-damaged
accuracy (a level above 0 against 0), the recall of every state and the confusion matrix; per model with
a damage index (component signatures against the healthy baseline, :mod:`gearml.learning.damage_index`)
its label-free assessment of B (:class:`IndexTransfer`): the index's thresholds, the healthy band and the
severity split (early vs advanced damage), fitted on A alone (A's damage index of its scored records
against A's own healthy references, :func:`~gearml.learning.label_free.fit_thresholds`: the procedure of
the shipped thresholds), then applied to B's index against B's own references; and
:func:`signatures`, per feature the damage effect of every state in A and in B, each relative to its
own healthy spread: which signatures carry from A to B (the same sign) and which do not.
"""

from __future__ import annotations

import math
import os
import time
import warnings
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from gearml.errors import InputError

from .damage_index import IndexThresholds
from .evaluation import confusion
from .schema import ExperimentConfig, FeatureSpec

#: |effect| (in healthy standard deviations) from which a signature counts as shown (:func:`signatures`).
SHOWN_EFFECT = 1.0
#: Relative tolerance on the two datasets' sampling rates.
RATE_RTOL = 1e-6


@dataclass
class TransferModel:
    """One model fitted on A and applied to B's scored records: true and predicted levels (A's levels),
    ``mode`` (``baseline`` / ``no_baseline``), the model's score on A's primary scheme."""

    label: str
    mode: str
    levels: list[int]
    class_names: list[str]
    y_true: np.ndarray
    y_pred: np.ndarray
    train_accuracy: float
    seconds: float

    @property
    def accuracy(self) -> float:
        return float(np.mean(self.y_true == self.y_pred))

    @property
    def damage_accuracy(self) -> float:
        """Healthy vs damaged: a record is right when both levels are 0 or both above 0."""
        return float(np.mean((self.y_true > 0) == (self.y_pred > 0)))

    def recall(self) -> dict[str, float]:
        """The share of each state's records given their own level (NaN for a state B lacks)."""
        out = {}
        for level, name in zip(self.levels, self.class_names, strict=True):
            rows = self.y_true == level
            out[name] = float(np.mean(self.y_pred[rows] == level)) if rows.any() else math.nan
        return out

    def confusion(self) -> np.ndarray:
        """Counts, rows = true level, columns = predicted level (A's levels)."""
        return confusion(self.y_true, self.y_pred, self.levels)

    def metrics(self) -> dict[str, Any]:
        return {
            "accuracy": self.accuracy,
            "damage_accuracy": self.damage_accuracy,
            "recall": self.recall(),
            "confusion": self.confusion().tolist(),
            "train_accuracy": self.train_accuracy,
            "seconds": self.seconds,
        }


@dataclass
class IndexTransfer:
    """The label-free assessment of B by one model's damage index (module docstring): the ``thresholds``
    fitted on A alone, the ``early`` levels of the severity split (A's first damaged state when A holds
    three or more, the rest advanced), A's scored records' index and levels (``index_train``,
    ``levels_train``: what the thresholds were fitted on), B's :class:`~gearml.learning.label_free.
    LabelFreeResult` (``test``) and A's read with the fitted thresholds (``train``). States read from
    the index: healthy (D ≤ T), early (T < D ≤ advanced), advanced (D > advanced)."""

    label: str
    thresholds: IndexThresholds
    early: tuple[int, ...]
    class_names: list[str]
    index_train: np.ndarray
    levels_train: np.ndarray
    test: Any
    train: Any = None

    def _severity_true(self, levels) -> np.ndarray:
        levels = np.asarray(levels)
        if self.thresholds.advanced is None:  # no severity split: healthy or damaged
            return (levels > 0).astype(np.int64)
        return np.where(levels == 0, 0, np.where(np.isin(levels, list(self.early)), 1, 2))

    def _severity_called(self, index) -> np.ndarray:
        index = np.asarray(index, dtype=float)
        called = (index > self.thresholds.healthy_band).astype(np.int64)
        if self.thresholds.advanced is not None:
            called[index > self.thresholds.advanced] = 2
        return called

    @property
    def y_true(self) -> np.ndarray:
        """B's scored records as healthy 0 / early 1 / advanced 2."""
        return self._severity_true(self.test.table["damage_level"])

    @property
    def y_pred(self) -> np.ndarray:
        return self._severity_called(self.test.table["damage_index"])

    @property
    def accuracy(self) -> float:
        """Healthy / early / advanced right (with B's three states healthy, chipped, broken: the 3-state
        accuracy)."""
        return float(np.mean(self.y_true == self.y_pred))

    @property
    def damage_accuracy(self) -> float:
        return float(np.mean((self.y_true > 0) == (self.y_pred > 0)))

    def recall(self) -> dict[str, float]:
        """Per state of B, the share of its records given their own severity (healthy, early, advanced)."""
        levels = self.test.table["damage_level"].to_numpy()
        right = self.y_true == self.y_pred
        return {
            name: float(np.mean(right[levels == level])) if (levels == level).any() else math.nan
            for level, name in enumerate(self.class_names)
        }

    def named(self, result=None) -> dict[str, dict[str, Any]]:
        """Per damaged state of B (``result``: of another :class:`~gearml.learning.label_free.
        LabelFreeResult`, e.g. ``train``): the component most often the largest (and in which share of its
        records), the components outside their band in most records, the median component indices."""
        frame = (self.test if result is None else result).named()
        out = {}
        for state, part in frame.groupby("state", sort=False) if not frame.empty else []:
            physical = part[part["component"] != "machine"].sort_values("top", ascending=False)
            out[state] = {
                "largest": str(physical["component"].iloc[0]) if len(physical) else "",
                "largest_share": float(physical["top"].iloc[0]) if len(physical) else math.nan,
                "outside_in_most": part.loc[part["outside"] >= 0.5, "component"].tolist(),
                "median_index": {
                    r.component: round(r.median_index, 3)
                    for r in part.sort_values("median_index", ascending=False).itertuples()
                },
            }
        return out

    def metrics(self) -> dict[str, Any]:
        train_called = self._severity_called(self.index_train)
        train_true = self._severity_true(self.levels_train)
        test = self.test.metrics()
        return {
            "accuracy": self.accuracy,
            "damage_accuracy": self.damage_accuracy,
            "balanced_accuracy": test.get("label_free_balanced_accuracy", math.nan),
            "pair_order": test["label_free_pair_order"],
            "recall": self.recall(),
            "confusion": confusion(self.y_true, self.y_pred, [0, 1, 2]).tolist(),
            "healthy_band": self.thresholds.healthy_band,
            "advanced": self.thresholds.advanced,
            "fitted_on": list(self.thresholds.fitted_on),
            "early_states": [self.class_names[k] for k in self.early],
            "train_accuracy": float(np.mean(train_called == train_true)),
            "train_damage_accuracy": float(np.mean((train_called > 0) == (train_true > 0))),
            "median_index_train": _medians(self.index_train, self.levels_train, self.class_names),
            "median_index_test": _medians(
                self.test.table["damage_index"], self.test.table["damage_level"], self.class_names
            ),
            "named": self.named(),
            "named_train": {} if self.train is None else self.named(self.train),
        }


def _medians(index, levels, class_names) -> dict[str, float]:
    """The median damage index of every state present."""
    index, levels = np.asarray(index, dtype=float), np.asarray(levels)
    return {
        name: float(np.median(index[levels == level]))
        for level, name in enumerate(class_names)
        if (levels == level).any()
    }


@dataclass
class TransferResult:
    """Outcome of :func:`run_transfer`: the two datasets, the scored and reference records of B, every
    model's :class:`TransferModel`, the champion (chosen on A) and the experiment on A."""

    train_name: str
    test_name: str
    primary: str
    n_train: int
    n_test_scored: int
    n_test_reference: int
    class_names: list[str]
    models: list[TransferModel]
    champion: str
    experiment: Any = field(default=None, repr=False)
    indices: list[IndexTransfer] = field(default_factory=list)

    def to_dataframe(self) -> pd.DataFrame:
        """One row per model: mode, A's primary-scheme accuracy, B's accuracy, healthy-vs-damaged
        accuracy and the recall of every state, the champion flagged."""
        rows = []
        for m in self.models:
            row = {"model": m.label, "mode": m.mode, f"train_{self.primary}_accuracy": m.train_accuracy}
            row |= {"accuracy": m.accuracy, "damage_accuracy": m.damage_accuracy}
            row |= {f"recall_{k}": v for k, v in m.recall().items()}
            row["champion"] = m.label == self.champion
            rows.append(row)
        for m in self.indices:
            row = {"model": f"{m.label} index", "mode": "label_free",
                   f"train_{self.primary}_accuracy": m.metrics()["train_accuracy"]}  # fmt: skip
            row |= {"accuracy": m.accuracy, "damage_accuracy": m.damage_accuracy}
            row |= {f"recall_{k}": v for k, v in m.recall().items()}
            row["champion"] = False
            rows.append(row)
        return pd.DataFrame(rows)

    def to_dict(self) -> dict[str, Any]:
        return {
            "train": self.train_name,
            "test": self.test_name,
            "primary": self.primary,
            "n_train": self.n_train,
            "n_test_scored": self.n_test_scored,
            "n_test_reference": self.n_test_reference,
            "class_names": self.class_names,
            "champion": self.champion,
            "models": {m.label: {"mode": m.mode, **m.metrics()} for m in self.models},
            "index": {m.label: m.metrics() for m in self.indices},
        }


def _check_layout(a, b, channels: tuple[str, ...]) -> None:
    """B holds A's channels (the ones read), rate, record length and tachometer channel."""
    where = f"transfer from {a.name!r} to {b.name!r}"
    if not math.isclose(float(a.fs_hz), float(b.fs_hz), rel_tol=RATE_RTOL):
        raise InputError(f"{where}: sampling rates differ ({a.fs_hz:g} Hz, {b.fs_hz:g} Hz)")
    if int(a.n_samples) != int(b.n_samples):
        raise InputError(f"{where}: records of {a.n_samples} and {b.n_samples} samples; one length is needed")
    missing = [c for c in channels if c not in b.channels]
    if missing:
        raise InputError(
            f"{where}: channels {missing} of the model are not in {b.name!r} ({list(b.channels)})"
        )
    if a.tachometer_channel != b.tachometer_channel:
        raise InputError(
            f"{where}: tachometer channels {a.tachometer_channel!r} and {b.tachometer_channel!r} differ"
        )


def _levels_of(test_meta: pd.DataFrame, class_names: list[str], levels: list[int], where: str) -> np.ndarray:
    """B's labels as A's levels (by name)."""
    level_of = dict(zip(class_names, levels, strict=True))
    unknown = sorted(set(test_meta["label"].astype(str)) - set(level_of))
    if unknown:
        raise InputError(f"{where}: labels {unknown} are not among the training labels {class_names}")
    return test_meta["label"].astype(str).map(level_of).to_numpy(dtype=np.int64)


def run_transfer(
    config: ExperimentConfig,
    test,
    *,
    datasets_dir: str | os.PathLike | None = None,
    data_dir: str | os.PathLike | None = None,
    models: list[str] | None = None,
    test_scale: dict[str, float] | None = None,
    early_states: tuple[str, ...] | None = None,
    workers: int | None = None,
    progress: bool = True,
) -> TransferResult:
    """Run ``config`` on its dataset A and assess dataset B (``test``, a
    :class:`~gearml.datasets.provision.DatasetSpec`, e.g. another experiment's ``[dataset]``) with every
    model (see the module docstring). ``data_dir``: B's recordings folder (replaces its import path);
    ``test_scale``: channel -> factor applied to B's records (its recorder unit into A's, e.g. V into
    m/s²); ``models``: only these run names; ``early_states``: A's damaged states counted as early damage
    for the index's severity split (default A's first damaged state when A holds three states or more,
    else none: no severity threshold). Checked before any work: A's config
    (:func:`~gearml.learning.pipelines.check_experiment`) and B's request
    (:func:`~gearml.datasets.provision.dataset_facts`: a rate or record length unlike A's refused)."""
    from sklearn import config_context

    from gearml.datasets import load
    from gearml.datasets.provision import dataset_facts, provide_dataset
    from gearml.features.conditioned import ReferenceRecords
    from gearml.features.transformer import record_channels

    from .experiment import run_experiment
    from .models import routed_kwargs
    from .pipelines import check_experiment
    from .splits import reference_mask

    facts_a = check_experiment(config, datasets_dir=datasets_dir)
    where = f"{config.source}: transfer to {test.name!r}"
    facts_b = dataset_facts(
        test, base_dir=config.base_dir, source=where, datasets_dir=datasets_dir, data_dir=data_dir
    )
    for key in ("fs_hz", "record_samples"):
        va, vb = getattr(facts_a, key), getattr(facts_b, key)
        if va is not None and vb is not None and not math.isclose(va, vb, rel_tol=RATE_RTOL):
            raise InputError(
                f"{where}: {key} {vb:g} of {test.name!r} differs from {va:g} of {facts_a.name!r}"
            )
    experiment = run_experiment(
        config, datasets_dir=datasets_dir, models=models, workers=workers, progress=progress
    )

    a = load(experiment.dataset_path)
    b = provide_dataset(
        test, base_dir=config.base_dir, source=where, datasets_dir=datasets_dir, data_dir=data_dir,
        progress=progress,
    )  # fmt: skip
    channels = record_channels(a.channels, a.tachometer_channel, config.dataset.channels)
    _check_layout(a, b, channels)
    meta = b.metadata.reset_index(drop=True)
    X = b.records(list(channels))
    for channel, factor in (test_scale or {}).items():
        if channel not in channels:
            raise InputError(f"{where}: test_scale names {channel!r}, not a channel read ({list(channels)})")
        i = channels.index(channel)
        X[:, i * b.n_samples : (i + 1) * b.n_samples] *= float(factor)
    y = _levels_of(meta, experiment.class_names, experiment.levels, where)
    mask = reference_mask(meta.assign(damage_level=y), config.evaluation.reference_fraction)
    scored = np.flatnonzero(~mask)
    reference = ReferenceRecords(X[mask], meta.iloc[np.flatnonzero(mask)])
    out = []
    for model in experiment.models:
        start = time.perf_counter()
        pipeline = model.exported
        kwargs = routed_kwargs(meta, reference if model.features.baseline != "none" else None, scored,
                               estimator=pipeline, method="predict")  # fmt: skip
        with warnings.catch_warnings(), config_context(enable_metadata_routing=True):
            warnings.simplefilter("ignore", UserWarning)
            try:
                y_pred = np.asarray(pipeline.predict(X[scored], **kwargs), dtype=np.int64)
            except InputError as exc:
                raise InputError(f"{where}: [[models]] {model.label}: {exc}") from exc
        out.append(TransferModel(
            model.label, model.mode, list(experiment.levels), list(experiment.class_names), y[scored], y_pred,
            float(model.metrics().get(f"{config.primary}_accuracy", math.nan)), time.perf_counter() - start,
        ))  # fmt: skip
    early = _early_levels(experiment.class_names, experiment.levels, early_states, where)
    indices = [
        _index_transfer(model, a.name, X, meta.assign(damage_level=y), mask, experiment.class_names, early)
        for model in experiment.models
        if model.label_free is not None
    ]
    return TransferResult(
        a.name, b.name, config.primary, experiment.n_records, len(scored), int(mask.sum()),
        list(experiment.class_names), out, experiment.champion.label, experiment, indices,
    )  # fmt: skip


def _early_levels(class_names, levels, early_states, where) -> tuple[int, ...] | None:
    """The levels of the early damaged states (``run_transfer``'s ``early_states``)."""
    level_of = dict(zip(class_names, levels, strict=True))
    if early_states is None:
        return (int(levels[1]),) if len(levels) >= 3 else None
    unknown = [s for s in early_states if s not in level_of or level_of[s] == levels[0]]
    if unknown:
        raise InputError(f"{where}: early_states {unknown} are not damaged states of {list(class_names)}")
    return tuple(int(level_of[s]) for s in early_states)


def _index_transfer(model, train_name, X, meta, mask, class_names, early) -> IndexTransfer:
    """The index's thresholds fitted on A's scored records (the experiment's label-free assessment of A,
    against A's own references) and B assessed with them against B's references (module docstring)."""
    from .label_free import fit_thresholds, label_free_assessment

    table = model.label_free.table
    D, levels = table["damage_index"].to_numpy(dtype=float), table["damage_level"].to_numpy()
    thresholds = fit_thresholds(
        [D], [levels], [early], fitted_on=(train_name,),
        command="run_transfer: fitted on the training dataset's index alone",
    )  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        test = label_free_assessment(model.exported, X, meta, mask, class_names, thresholds)
    train = replace(model.label_free, thresholds=thresholds)
    return IndexTransfer(model.label, thresholds, early or (), list(class_names), D, levels, test, train)


def _scored(config: ExperimentConfig, dataset, channels, levels, class_names, scale):
    """A dataset's records (``scale``: channel -> factor), levels (A's, by name), scored rows and
    healthy reference records (the first ``reference_fraction`` of every healthy recording)."""
    from gearml.features.conditioned import ReferenceRecords

    from .splits import reference_mask

    meta = dataset.metadata.reset_index(drop=True)
    X = dataset.records(list(channels))
    for channel, factor in (scale or {}).items():
        i = channels.index(channel)
        X[:, i * dataset.n_samples : (i + 1) * dataset.n_samples] *= float(factor)
    y = _levels_of(meta, class_names, levels, f"signatures of {dataset.name!r}")
    mask = reference_mask(meta.assign(damage_level=y), config.evaluation.reference_fraction)
    scored = np.flatnonzero(~mask)
    return X, y, meta, scored, ReferenceRecords(X[mask], meta.iloc[np.flatnonzero(mask)])


def signatures(
    config: ExperimentConfig,
    train,
    test,
    fspec: FeatureSpec | None = None,
    *,
    test_scale: dict[str, float] | None = None,
) -> pd.DataFrame:
    """Which damage signatures carry from dataset ``train`` (A) to ``test`` (B): for every feature of
    ``fspec`` (default the experiment's ``[features]``) in baseline mode, against each dataset's own
    healthy references, and every damaged state, the effect in A and in B, (mean of the state − mean of
    the healthy scored records) / their standard deviation; ``carries`` when both effects are at least
    :data:`SHOWN_EFFECT` and of the same sign, ``opposite`` when both are shown with opposite signs,
    ``train_only`` / ``test_only`` when only one shows it (``neither`` below). The features are fitted on
    A's scored records (as the models are) and computed for B's against B's own references. Columns:
    feature, state, effect_train, effect_test, verdict."""
    from sklearn import config_context

    from gearml.features.transformer import record_channels

    from .pipelines import features_step

    fspec = config.features if fspec is None else fspec
    channels = record_channels(train.channels, train.tachometer_channel, config.dataset.channels)
    names = train.metadata.drop_duplicates("damage_level").set_index("damage_level")["label"].astype(str)
    levels = sorted(names.index.tolist())
    class_names = [names[v] for v in levels]
    parts = {
        key: _scored(config, dataset, channels, levels, class_names, scale)
        for key, dataset, scale in (("train", train, None), ("test", test, test_scale))
    }
    step = features_step(config, replace(fspec, baseline="change"), float(train.fs_hz), channels,
                         train.tachometer_channel)  # fmt: skip
    effects = {}
    with warnings.catch_warnings(), config_context(enable_metadata_routing=True):
        warnings.simplefilter("ignore")
        X, y, meta, scored, reference = parts["train"]  # fitted on A only, as the models are
        step.fit(X[scored], y[scored], conditions=meta.iloc[scored], reference=reference)
        tables = {}
        for key, (X, y, meta, scored, reference) in parts.items():
            values = step.transform(X[scored], conditions=meta.iloc[scored], reference=reference)
            tables[key] = (pd.DataFrame(values, columns=step.get_feature_names_out()), y[scored])
    for key, (table, y) in tables.items():
        healthy = table[y == levels[0]]
        spread = healthy.std(ddof=1).replace(0.0, np.nan)
        effects[key] = {
            name: (table[y == level].mean() - healthy.mean()) / spread
            for level, name in zip(levels[1:], class_names[1:], strict=True)
            if (y == level).any()
        }
    rows = []
    for state in effects["train"]:
        if state not in effects["test"]:
            continue
        for feature, e_a in effects["train"][state].items():
            e_b = effects["test"][state][feature]
            shown_a, shown_b = abs(e_a) >= SHOWN_EFFECT, abs(e_b) >= SHOWN_EFFECT
            if shown_a and shown_b:
                verdict = "carries" if np.sign(e_a) == np.sign(e_b) else "opposite"
            else:
                verdict = "train_only" if shown_a else ("test_only" if shown_b else "neither")
            rows.append({"feature": feature, "state": state, "effect_train": float(e_a),
                         "effect_test": float(e_b), "verdict": verdict})  # fmt: skip
    return pd.DataFrame(rows)
