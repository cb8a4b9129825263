"""The damage index under leave-one-machine-out (LOMO): the rows ``benchmarks/bench_assessment.py`` adds.

Machines: the simulated planetary set (experiments/default_index.toml, its loads as conditions), SpectraQuest
channel a4 (experiments/spectraquest.toml, the gearbox as its healthy spectra show it), the PHM 2009
spur gearbox run 1 (experiments/phm09.toml) and run 2 (the same experiment on ../shared/data/phm09-run2).
Each machine's healthy baseline: the first half of every healthy recording (``reference_fraction``); the
other records are scored.

Per machine (:func:`machine_tables`, stored in the results file so that ``--only`` recomputes one
machine and reuses the others'):

- (a) the damage index of every scored record for each design of :data:`VARIANTS` (a small stated
  candidate set: the families of the index), its components (gear groups merged) and the healthy null;
- (b) the index classifier (the experiment's index model: component signatures and band levels against
  the healthy baseline, representation chosen inside every training fold, shrinkage LDA) scored on the
  machine's conditions it was not trained on (PHM: across load and speed; SpectraQuest: across load;
  simulation: across load, the loaded folds and the 0 N·m fold apart);
- PHM: the within-condition ceiling (trained on run 1 at a condition, speed and load, tested on run 2 at
  the same condition against run 2's own baseline, z direction + shrinkage LDA), the same at one load
  (every speed of it) and across acquisitions (the index classifier on all of run 1 -> run 2).

LOMO (:func:`lomo_rows`): for every held-out machine, on the *other* machines: the design among
:data:`VARIANTS` with the best mean of (balanced accuracy at their threshold, pair order), the threshold T
maximising their mean balanced accuracy (each machine weighs the same) and the severity threshold
(early vs advanced damage) likewise; then scored on the held-out machine: label-free accuracy healthy vs
damaged, balanced accuracy, recall per state, pair order (all pairs; within a condition), the damaged
component named (the largest component of a damaged record among the damaged ones, and every damaged
component outside its band), the index's medians per crack level (simulation: monotone?). The shipped
thresholds (:func:`fit_thresholds`) are the same fit on all four machines with the shipped design.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import replace

import numpy as np
import pandas as pd

from gearml.learning.damage_index import INDEX_GROUPS, IndexDesign, feature_table, index_from_z
from gearml.learning.label_free import (
    advanced_threshold,
    balanced_accuracy,
    best_threshold,  # noqa: F401  (re-exported: the tests call it here)
    healthy_band_threshold,
    pair_order,
)

VARIANTS = {
    "shipped: local+modulation+bearing+machine stats": IndexDesign(),
    "+ broadband level (machine hf)": IndexDesign(groups=(*INDEX_GROUPS, "machine_hf")),
    "gears and bearings only": IndexDesign(groups=("local", "modulation", "bearing")),
}
SHIPPED = next(iter(VARIANTS))
#: What each machine's damaged states damaged (the published fault tables; the simulation's crack).
DAMAGED = {
    "simulation": {level: ("stage2_sun",) for level in range(1, 8)},
    "phm09": {1: ("input_32t", "idler_48t"), 2: ("idler_48t", "output_80t", "bearing_output")},
    "phm09_run2": {1: ("input_32t", "idler_48t"), 2: ("idler_48t", "output_80t", "bearing_output")},
    "spectraquest_a4": {},
}
#: Damage levels counted as early (the rest of the damaged ones: advanced) for the severity threshold.
EARLY = {"simulation": (1, 2, 3), "phm09": (1,), "phm09_run2": (1,)}
MACHINES = {
    "simulation": dict(
        config="experiments/default_index.toml", model="index_assessment", schemes=("leave_one_load_out",)
    ),
    "spectraquest_a4": dict(
        config="experiments/spectraquest.toml",
        model="index_assessment",
        channels=("a4",),
        schemes=("leave_one_load_out",),
    ),
    "phm09": dict(
        config="experiments/phm09.toml",
        model="assessment_baseline",
        schemes=("leave_one_load_out", "leave_one_speed_out"),
    ),
    "phm09_run2": dict(
        config="experiments/phm09.toml",
        model="assessment_baseline",
        schemes=("leave_one_load_out", "leave_one_speed_out"),
        dataset=("phm09_run2", "../shared/data/phm09-run2"),
    ),
}


def _setup(name, repo, datasets_dir=None):
    from gearml.datasets.provision import provide_dataset
    from gearml.features.transformer import record_channels
    from gearml.learning.schema import load_experiment

    spec = MACHINES[name]
    config = load_experiment(repo / spec["config"], datasets_dir=datasets_dir)
    if "channels" in spec:
        config = replace(config, dataset=replace(config.dataset, channels=tuple(spec["channels"])))
    if "dataset" in spec:
        ds_name, path = spec["dataset"]
        config = replace(
            config,
            dataset=replace(config.dataset, name=ds_name, import_={**config.dataset.import_, "path": path}),
        )
    dataset = provide_dataset(
        config.dataset,
        base_dir=config.base_dir,
        source=config.source,
        datasets_dir=datasets_dir,
        progress=False,
    )
    channels = record_channels(dataset.channels, dataset.tachometer_channel, config.dataset.channels)
    model = next(m for m in config.models if m.label == spec["model"])
    return config, model, dataset, channels


def _condition_keys(meta: pd.DataFrame):
    load = meta["load_class"].astype(str)
    for c in ("load_nm", "load_percent"):
        if meta[c].notna().all():
            load = meta[c].map(lambda v: f"{v:g}")
    speed = meta["speed_rpm"].map(lambda v: f"{v:g}")
    return load.to_numpy(), speed.to_numpy()


def machine_tables(name, repo, datasets_dir=None) -> dict:
    """What LOMO needs of one machine (module docstring), as plain lists (stored in the results file)."""
    import sklearn

    from gearml.features.conditioned import ReferenceRecords
    from gearml.learning.evaluation import evaluate
    from gearml.learning.pipelines import build_pipeline, features_step
    from gearml.learning.splits import reference_mask, scheme_splits
    from gearml.physics.gearbox import gearbox_from_dict

    start = time.perf_counter()
    config, spec, dataset, channels = _setup(name, repo, datasets_dir)
    meta = dataset.metadata.reset_index(drop=True)
    X = dataset.records(list(channels))
    y = meta["damage_level"].to_numpy()
    ref = reference_mask(meta, config.evaluation.reference_fraction)
    refs = ReferenceRecords(X[ref], meta[ref].reset_index(drop=True))
    step = features_step(
        config, config.model_features(spec), dataset.fs_hz, channels, dataset.tachometer_channel
    )
    scored = np.flatnonzero(~ref)
    with warnings.catch_warnings(), sklearn.config_context(enable_metadata_routing=True):
        warnings.simplefilter("ignore")
        step.fit(X[scored], y[scored], conditions=meta.iloc[scored].reset_index(drop=True), reference=refs)
        Z, _, _ = step.healthy_z(X[scored], meta.iloc[scored].reset_index(drop=True), refs)
        Z_null = step.reference_null_z(refs)
    table = feature_table(step)
    from gearml.features.components import inseparable_groups

    groups = inseparable_groups(gearbox_from_dict(step.extractor_.gearbox_table_, "gearbox"))
    load, speed = _condition_keys(meta.iloc[scored])
    out = {
        "state": y[scored].tolist(),
        "load": list(load),
        "speed": list(speed),
        "class_names": meta.drop_duplicates("damage_level")
        .sort_values("damage_level")["label"]
        .astype(str)
        .tolist(),
        "variants": {},
    }
    for variant, design in VARIANTS.items():
        D, C, D_null = index_from_z(Z, Z_null, table, design)
        C = C.T.groupby([groups.get(c, c) for c in C.columns], sort=False).max().T
        out["variants"][variant] = {
            "D": np.round(D, 5).tolist(),
            "null": np.round(D_null, 5).tolist(),
            "C": {c: np.round(C[c].to_numpy(), 4).tolist() for c in C.columns},
        }
    out["index_seconds"] = time.perf_counter() - start
    folds = []
    pipeline = build_pipeline(config, spec, dataset.fs_hz, channels, dataset.tachometer_channel)
    for scheme in MACHINES[name]["schemes"]:
        from gearml.learning.pipelines import set_inner

        set_inner(pipeline, spec, scheme)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = evaluate(
                pipeline, X, y, scheme_splits(scheme, meta), scheme=scheme, conditions=meta, reference=ref
            )
        for fold in result.folds:
            folds.append(
                {
                    "scheme": scheme,
                    "fold": fold.name,
                    "accuracy": fold.accuracy,
                    "mae_levels": fold.mae_levels,
                    "recall": [None if np.isnan(r) else float(r) for r in fold.recall],
                }
            )
    out["classifier"] = folds
    out["seconds"] = time.perf_counter() - start
    return out


def phm_cross_run(repo, datasets_dir=None) -> dict:
    """Run 1 -> run 2 of the PHM 2009 gearbox: the within-condition ceiling (z direction + shrinkage LDA
    fitted on run 1 at each condition, tested on run 2 at it against run 2's baseline) and the experiment's
    index model trained on all of run 1, tested on run 2."""
    import sklearn

    from gearml.features.conditioned import ReferenceRecords
    from gearml.learning import make_model
    from gearml.learning.pipelines import build_pipeline, features_step
    from gearml.learning.splits import reference_mask

    parts = []
    for name in ("phm09", "phm09_run2"):
        config, spec, dataset, channels = _setup(name, repo, datasets_dir)
        meta = dataset.metadata.reset_index(drop=True)
        parts.append(
            (
                config,
                spec,
                dataset,
                channels,
                meta,
                dataset.records(list(channels)),
                reference_mask(meta, 0.5),
            )
        )
    (c1, spec, d1, ch, m1, X1, r1), (_, _, _, _, m2, X2, r2) = parts
    key1 = m1["speed_rpm"].astype(str) + "_" + m1["load_class"].astype(str)
    key2 = m2["speed_rpm"].astype(str) + "_" + m2["load_class"].astype(str)

    def fit_predict(pipeline, rows1, rows2):
        fit, test = rows1 & ~r1, rows2 & ~r2
        ref1 = ReferenceRecords(X1[rows1 & r1], m1[rows1 & r1].reset_index(drop=True))
        ref2 = ReferenceRecords(X2[rows2 & r2], m2[rows2 & r2].reset_index(drop=True))
        with warnings.catch_warnings(), sklearn.config_context(enable_metadata_routing=True):
            warnings.simplefilter("ignore")
            pipeline.fit(
                X1[fit],
                m1["damage_level"][fit].to_numpy(),
                conditions=m1[fit].reset_index(drop=True),
                reference=ref1,
            )
            pred = pipeline.predict(X2[test], conditions=m2[test].reset_index(drop=True), reference=ref2)
        return pred, m2["damage_level"][test].to_numpy()

    fspec = replace(c1.model_features(spec), representation="z_direction")
    correct = total = 0
    for key in sorted(set(key1)):
        pipeline = make_model("slda", features=features_step(c1, fspec, d1.fs_hz, ch, d1.tachometer_channel))
        pred, truth = fit_predict(pipeline, (key1 == key).to_numpy(), (key2 == key).to_numpy())
        correct += int(np.sum(pred == truth))
        total += len(truth)
    load_correct = load_total = 0
    for load in sorted(set(m1["load_class"].astype(str))):
        pipeline = make_model("slda", features=features_step(c1, fspec, d1.fs_hz, ch, d1.tachometer_channel))
        pred, truth = fit_predict(
            pipeline,
            (m1["load_class"].astype(str) == load).to_numpy(),
            (m2["load_class"].astype(str) == load).to_numpy(),
        )
        load_correct += int(np.sum(pred == truth))
        load_total += len(truth)
    pred, truth = fit_predict(
        build_pipeline(c1, spec, d1.fs_hz, ch, d1.tachometer_channel),
        np.ones(len(m1), bool),
        np.ones(len(m2), bool),
    )
    return {
        "within_condition": correct / total,
        "within_condition_records": total,
        "within_load": load_correct / load_total,
        "all_run1_to_run2": float(np.mean(pred == truth)),
    }


# -- LOMO ------------------------------------------------------------------------------------------------
_bacc = balanced_accuracy  # the procedure lives in gearml.learning.label_free (one fit for every user)


def _levels(machine: dict) -> np.ndarray:
    return np.asarray(machine["state"])


def _threshold(machines: dict, names, variant) -> float:
    return healthy_band_threshold(
        [machines[n]["variants"][variant]["D"] for n in names], [_levels(machines[n]) for n in names]
    )


def _advanced(machines: dict, names, variant) -> float | None:
    names = [n for n in names if n in EARLY]
    if not names:
        return None
    return advanced_threshold(
        [machines[n]["variants"][variant]["D"] for n in names],
        [_levels(machines[n]) for n in names],
        [EARLY[n] for n in names],
    )


def select_variant(machines: dict, names) -> tuple[str, float]:
    """The variant with the best mean over ``names`` of (balanced accuracy at their threshold + pair
    order) / 2."""
    best = None
    for variant in VARIANTS:
        T = _threshold(machines, names, variant)
        score = np.mean(
            [
                0.5
                * (
                    _bacc(_levels(machines[n]) > 0, np.asarray(machines[n]["variants"][variant]["D"]) > T)
                    + pair_order(machines[n]["variants"][variant]["D"], _levels(machines[n]))
                )
                for n in names
            ]
        )
        if best is None or score > best[1] + 1e-12:
            best = (variant, float(score))
    return best


def fit_thresholds(machines: dict) -> dict:
    """The shipped thresholds: the shipped design's T and severity threshold fitted on every machine."""
    names = list(machines)
    return {
        "healthy_band": round(_threshold(machines, names, SHIPPED), 4),
        "advanced": None
        if _advanced(machines, names, SHIPPED) is None
        else round(_advanced(machines, names, SHIPPED), 4),
        "fitted_on": names,
        "design": SHIPPED,
        "command": "python benchmarks/bench_assessment.py --index-only --fit-thresholds",
    }


def _named(machine: dict, name: str, variant: str, T: float) -> dict:
    """Per damaged state: the share of its records whose largest component (outside its band) is one of
    the damaged ones, the share with every damaged one outside its band, and the ranking of the median
    component indices."""
    C = pd.DataFrame(machine["variants"][variant]["C"])
    D = np.asarray(machine["variants"][variant]["D"])
    lv = _levels(machine)
    physical = C.drop(columns=["machine"], errors="ignore")
    out = {}
    for level, damaged in DAMAGED.get(name, {}).items():
        sel = (lv == level) & (D > T)
        if not (lv == level).any():
            continue
        cols = {c for c in physical.columns for d in damaged if d in c.split("/")}
        top = physical[sel].idxmax(axis=1) if sel.any() else pd.Series(dtype=str)
        every = (physical.loc[lv == level, sorted(cols)] > T).all(axis=1).mean() if cols else float("nan")
        medians = physical[lv == level].median().sort_values(ascending=False)
        label = machine["class_names"][level]
        out[label] = {
            "top_is_damaged": float(top.isin(cols).mean()) if len(top) else 0.0,
            "every_damaged_outside": float(every),
            "ranking": [f"{c} {v:.2f}" for c, v in medians.items()],
        }
    return out


def lomo_rows(machines: dict) -> list[dict]:
    """One row per held-out machine (module docstring)."""
    rows = []
    for held in machines:
        others = [n for n in machines if n != held]
        variant, train_score = select_variant(machines, others)
        T = _threshold(machines, others, variant)
        T_adv = _advanced(machines, others, variant)
        m = machines[held]
        D, lv = np.asarray(m["variants"][variant]["D"]), _levels(m)
        called = D > T
        load, speed = np.asarray(m["load"]), np.asarray(m["speed"])
        row = {
            "data": held,
            "scheme": "LOMO (a) label-free",
            "mode": "baseline",
            "model": f"damage index [{variant}]",
            "fold": "held-out machine",
            "threshold": T,
            "advanced_threshold": T_adv,
            "selection_score": train_score,
            "accuracy": float(np.mean(called == (lv > 0))),
            "balanced_accuracy": _bacc(lv > 0, called),
            "recall": {
                m["class_names"][k]: float(np.mean(called[lv == k] == (k > 0))) for k in np.unique(lv)
            },
            "pair_order": pair_order(D, lv),
            "pair_order_within_condition": pair_order(D, lv, np.char.add(load, speed)),
            "healthy_null_inside": float(np.mean(np.asarray(m["variants"][variant]["null"]) <= T)),
            "named": _named(m, held, variant, T),
        }
        if T_adv is not None and held in EARLY:
            dmg = lv > 0
            row["severity_accuracy"] = float(np.mean((D[dmg] > T_adv) == ~np.isin(lv[dmg], EARLY[held])))
        if held == "simulation":
            loaded = load != "0"
            row["accuracy_loaded"] = float(np.mean(called[loaded] == (lv[loaded] > 0)))
            row["accuracy_0Nm"] = float(np.mean(called[~loaded] == (lv[~loaded] > 0)))
            row["pair_order_loaded"] = pair_order(D[loaded], lv[loaded])
            medians = [float(np.median(D[loaded & (lv == k)])) for k in range(8)]
            row["median_index_by_crack_loaded"] = medians
            row["monotone_loaded"] = bool(np.all(np.diff(medians) > 0))
            row["detected_by_crack_loaded"] = [float(np.mean(called[loaded & (lv == k)])) for k in range(8)]
        rows.append(row)
    return rows


def classifier_rows(machines: dict, cross_run: dict | None) -> list[dict]:
    """(b): the index classifier at the conditions it was not trained on, per machine and scheme."""
    rows = []
    for name, m in machines.items():
        folds = pd.DataFrame(m["classifier"])
        for scheme, part in folds.groupby("scheme", sort=False):
            groups = [("all folds", part)]
            if name == "simulation":
                groups = [
                    ("loaded folds", part[part["fold"] != "load=0"]),
                    ("0 N·m fold", part[part["fold"] == "load=0"]),
                ]
            for label, sel in groups:
                rows.append(
                    {
                        "data": name,
                        "scheme": f"(b) {scheme}",
                        "mode": "baseline",
                        "model": "index classifier",
                        "fold": label,
                        "accuracy": float(sel["accuracy"].mean()),
                        "mae_levels": float(sel["mae_levels"].mean()),
                        "folds": {f: round(a, 4) for f, a in zip(sel["fold"], sel["accuracy"], strict=True)},
                        "recall": np.nanmean(
                            np.array([[np.nan if r is None else r for r in rec] for rec in sel["recall"]]),
                            axis=0,
                        )
                        .round(3)
                        .tolist(),
                    }
                )
    if cross_run is not None:
        rows.append(
            {
                "data": "phm09 run 1 -> run 2",
                "scheme": "(c) within-condition ceiling",
                "mode": "baseline",
                "model": "z direction + shrinkage LDA",
                "fold": "each condition",
                "accuracy": cross_run["within_condition"],
            }
        )
        if "within_load" in cross_run:
            rows.append(
                {
                    "data": "phm09 run 1 -> run 2",
                    "scheme": "(c) within-load ceiling",
                    "mode": "baseline",
                    "model": "z direction + shrinkage LDA",
                    "fold": "each load, every speed",
                    "accuracy": cross_run["within_load"],
                }
            )
        rows.append(
            {
                "data": "phm09 run 1 -> run 2",
                "scheme": "(c) across acquisitions",
                "mode": "baseline",
                "model": "index classifier",
                "fold": "all of run 1",
                "accuracy": cross_run["all_run1_to_run2"],
            }
        )
    return rows
