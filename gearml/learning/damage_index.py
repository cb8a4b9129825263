"""The damage index: how far a record moved from its machine's healthy baseline, per component and overall.

Built on the z of every component signature against the machine's healthy reference records at the
record's own condition, in units of their pooled spread (:mod:`gearml.features.healthy_distance`,
:meth:`gearml.features.conditioned.ConditionAwareFeatures.healthy_z`):

1. the signatures of the :class:`IndexDesign`'s families (default: a gear's local and modulation
   signatures, bearing lines, the machine's statistics; ``gearml.features.components.SIGNATURE_GROUPS``),
   every channel; those a fault can only raise clipped at z ≥ 0 (a drop is the machine's build, not damage);
2. component index C_k = RMS of its signatures' z; machine index D = RMS of the C_k ("machine" counts as
   one component);
3. both divided by the 95th percentile of the machine's own healthy null (each reference record scored
   against the other references of its condition, :meth:`~ConditionAwareFeatures.reference_null_z`), so
   the index reads in "healthy widths" on any machine: D ≤ T is the healthy band.

T (``healthy_band``) and the severity threshold (``advanced``: early vs advanced damage) are fitted on the
machines we have and on simulation, never on the machine assessed, and shipped in
``gearml/learning/index_thresholds.json`` (:func:`shipped_thresholds`); regenerate with
``python benchmarks/bench_assessment.py --index-only --fit-thresholds`` (it writes the file from the
machines' indices).

A component is *outside its band* when its own C_k exceeds T; gears whose lines coincide in their TSA
(``gearml.features.components.inseparable_groups``: two gears on one shaft whose mesh orders are
multiples) are named as one group. :func:`damage_index` gives a :class:`DamageIndex` (``to_dataframe()``,
``plot()``) and refuses a baseline of fewer than :data:`MIN_REFERENCES` usable reference records;
:func:`index_from_z` is the arithmetic alone (the benchmark's LOMO study calls it).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from gearml.errors import InputError

THRESHOLDS_FILE = Path(__file__).with_name("index_thresholds.json")
#: The fewest healthy reference records (at conditions holding two or more) :func:`damage_index` takes:
#: the healthy spread and the null's 95th percentile come from them, and from two records at one
#: condition both are a single difference per feature (a healthy record of the PHM 2009 gearbox read
#: D = 8.8 against two references of its own recording, 0.76 against ten over five speeds).
MIN_REFERENCES = 6
#: Families of the label-free index (``gearml.features.components.SIGNATURE_GROUPS``).
INDEX_GROUPS = ("local", "modulation", "bearing", "machine_stats")
SEVERITIES = ("healthy", "early", "advanced")

__all__ = [
    "DamageIndex",
    "IndexDesign",
    "IndexThresholds",
    "damage_index",
    "feature_table",
    "index_features_step",
    "index_from_z",
    "shipped_thresholds",
]


@dataclass(frozen=True)
class IndexThresholds:
    """The healthy band (D ≤ ``healthy_band``) and the severity threshold (D > ``advanced``: advanced
    damage; between the two: early), with where they come from."""

    healthy_band: float
    advanced: float | None = None
    fitted_on: tuple[str, ...] = ()
    command: str = ""

    def severity(self, index) -> np.ndarray:
        index = np.asarray(index, dtype=float)
        out = np.where(index > self.healthy_band, "early", "healthy").astype(object)
        if self.advanced is not None:
            out[index > self.advanced] = "advanced"
        return out


def shipped_thresholds(path: str | Path | None = None) -> IndexThresholds:
    """The thresholds shipped with gearml (``index_thresholds.json``, module docstring)."""
    data = json.loads(Path(path or THRESHOLDS_FILE).read_text())
    return IndexThresholds(
        float(data["healthy_band"]),
        None if data.get("advanced") is None else float(data["advanced"]),
        tuple(data.get("fitted_on", ())),
        str(data.get("command", "")),
    )


@dataclass(frozen=True)
class IndexDesign:
    """Which signature families enter the index, how C_k and D aggregate (``"rms"`` or ``"max"``) and
    the null quantile that scales them."""

    groups: tuple[str, ...] = INDEX_GROUPS
    component_aggregation: str = "rms"
    machine_aggregation: str = "rms"
    null_quantile: float = 0.95


def index_features_step(model):
    """The :class:`~gearml.features.conditioned.ConditionAwareFeatures` of a fitted model (pipeline,
    assessment model) whose features are distances from the healthy baseline with component
    signatures, or None."""
    from gearml.features.conditioned import Z_REPRESENTATIONS, ConditionAwareFeatures

    from .walk import find

    pipeline = getattr(model, "pipeline", model)
    for step in find(pipeline, ConditionAwareFeatures):
        if getattr(step, "representation", None) in Z_REPRESENTATIONS and hasattr(step, "extractor_"):
            if (feature_table(step)["component"] != "").any():
                return step
    return None


def feature_table(step) -> pd.DataFrame:
    """One row per feature of the fitted extractor of ``step`` (or an extractor): ``feature``,
    ``channel``, ``component``, ``kind``, ``signature``, ``group``, ``raised_by_damage`` (features of other
    families: component "" and their family as the group)."""
    extractor = getattr(step, "extractor_", step)
    rows = []
    for channel, families in extractor.families_.items():
        for family in families:
            if hasattr(family, "signature_table"):
                part = family.signature_table()
            else:
                part = pd.DataFrame(
                    {
                        "feature": [str(f) for f in family.feature_names_out_],
                        "component": "",
                        "kind": "",
                        "signature": [str(f) for f in family.feature_names_out_],
                        "group": family.name,
                        "raised_by_damage": False,
                    }
                )
            part = part.assign(channel=channel, feature=channel + "__" + part["feature"])
            rows.append(part)
    table = pd.concat(rows, ignore_index=True).set_index("feature")
    names = [str(n) for n in extractor.get_feature_names_out()]
    return table.loc[names].reset_index()


def _aggregate(Z: np.ndarray, how: str) -> np.ndarray:
    if how == "rms":
        return np.sqrt(np.nanmean(Z * Z, axis=1))
    if how == "max":
        return np.nanmax(np.abs(Z), axis=1)
    raise InputError(f"aggregation must be 'rms' or 'max', got {how!r}")


def index_from_z(Z, Z_null, table: pd.DataFrame, design: IndexDesign = IndexDesign()):
    """(D (n,), C (DataFrame n × components), D of the null (m,)) from the z of records (n, p) and of
    the healthy null (n_ref, p; rows with NaN left out), ``table`` = :func:`feature_table` (module
    docstring, steps 1-3)."""
    use = table["group"].isin(design.groups).to_numpy() & (table["component"] != "").to_numpy()
    if not use.any():
        raise InputError(f"no signature of the families {list(design.groups)} among the features")
    raised = table["raised_by_damage"].to_numpy(dtype=bool)[use]
    components = table["component"].to_numpy()[use]
    names = list(dict.fromkeys(components))

    def components_of(z):
        z = np.array(z[:, use], dtype=float)
        z[:, raised] = np.clip(z[:, raised], 0.0, None)
        return np.column_stack(
            [_aggregate(z[:, components == k], design.component_aggregation) for k in names]
        )

    null = np.asarray(Z_null, dtype=float)
    null = null[np.isfinite(null[:, use]).all(axis=1)]
    if len(null) < 2:
        raise InputError(
            "the damage index needs a healthy null of at least two reference records (two or more healthy "
            "references at some condition)"
        )
    C, C_null = components_of(np.asarray(Z, dtype=float)), components_of(null)
    D, D_null = _aggregate(C, design.machine_aggregation), _aggregate(C_null, design.machine_aggregation)
    q = design.null_quantile
    c_scale = np.maximum(np.quantile(C_null, q, axis=0), 1e-12)
    d_scale = max(float(np.quantile(D_null, q)), 1e-12)
    return D / d_scale, pd.DataFrame(C / c_scale, columns=names), D_null / d_scale


@dataclass
class DamageIndex:
    """The damage index of records (module docstring): ``index`` (n,) D in healthy widths,
    ``components`` (n × components, each C_k in its own healthy widths), the ``thresholds``, how each
    record's baseline was found (``baseline``: ``"same"`` condition or ``"interpolated"``), the healthy
    null (``null``: D of the reference records) and the inseparable gear ``groups``."""

    index: np.ndarray
    components: pd.DataFrame
    thresholds: IndexThresholds
    baseline: np.ndarray
    null: np.ndarray
    groups: dict[str, str] = field(default_factory=dict)

    @property
    def healthy_band(self) -> float:
        return self.thresholds.healthy_band

    def states(self) -> np.ndarray:
        """``"healthy"`` (D inside the band) or ``"damaged"`` per record."""
        return np.where(self.index > self.healthy_band, "damaged", "healthy").astype(object)

    def grouped_components(self) -> pd.DataFrame:
        """C_k with inseparable gears merged into their group (the larger of their indices)."""
        names = [self.groups.get(c, c) for c in self.components.columns]
        return self.components.T.groupby(names, sort=False).max().T

    def moved(self) -> list[list[tuple[str, float]]]:
        """Per record outside the healthy band (D > T), every component (group) outside its own band,
        largest first: [(name, C_k), ...]; [] for a record inside (a component alone at the edge of its
        band is the healthy spread: with several components one of them often is)."""
        grouped = self.grouped_components()
        out = []
        for (_, row), d in zip(grouped.iterrows(), self.index, strict=True):
            above = (
                row[row > self.healthy_band].sort_values(ascending=False)
                if d > self.healthy_band
                else row[:0]
            )
            out.append([(str(k), float(v)) for k, v in above.items()])
        return out

    def top_components(self) -> np.ndarray:
        """Per record outside the healthy band, the gear (group), bearing or shaft with the largest index
        (the machine-level signatures aside: they say that, not where), or "" (inside the band, or no
        component outside its own)."""
        from gearml.features.components import MACHINE

        physical = self.grouped_components().drop(columns=[MACHINE], errors="ignore")
        if physical.shape[1] == 0:
            return np.full(len(self.index), "", dtype=object)
        top = physical.idxmax(axis=1).to_numpy(dtype=object)
        top[(physical.max(axis=1).to_numpy() <= self.healthy_band) | (self.index <= self.healthy_band)] = ""
        return top

    def to_dataframe(self) -> pd.DataFrame:
        """One row per record: ``damage_index``, ``healthy_band``, ``index_state``, ``severity``,
        ``damaged_component`` (:meth:`top_components`), ``moved_components`` ("name (C_k), ..." outside
        their bands, largest first, the machine's broadband signatures among them), ``baseline``."""
        moved = self.moved()
        return pd.DataFrame(
            {
                "damage_index": self.index,
                "healthy_band": self.healthy_band,
                "index_state": self.states(),
                "severity": self.thresholds.severity(self.index),
                "damaged_component": self.top_components(),
                "moved_components": [", ".join(f"{k} ({v:.1f})" for k, v in m) for m in moved],
                "baseline": self.baseline,
            }
        )

    def plot(self, ax=None, labels=None):
        """The index of every record against the healthy band (log axis), coloured by ``labels``."""
        from .index_figures import plot_index

        return plot_index(self.index, self.thresholds, labels=labels, null=self.null, ax=ax)


def damage_index(
    model, X, conditions=None, reference=None, thresholds: IndexThresholds | None = None, design=IndexDesign()
) -> DamageIndex:
    """The :class:`DamageIndex` of records X (raw records, the model's layout) of a fitted model (an
    assessment model or pipeline) whose features step measures the healthy distance with component
    signatures (:func:`index_features_step`), against ``reference`` (the machine's healthy records);
    ``thresholds`` default :func:`shipped_thresholds`."""
    step = index_features_step(model)
    if step is None:
        raise InputError(
            "the model has no damage index: its features are not component signatures against the healthy "
            'baseline (features set with "component_signatures", representation "z" or "z_direction")'
        )
    Z_null = step.reference_null_z(reference)
    usable = int(np.isfinite(np.asarray(Z_null, dtype=float)).any(axis=1).sum())
    if usable < MIN_REFERENCES:
        raise InputError(
            f"the damage index needs at least {MIN_REFERENCES} healthy reference records, two or more at "
            f"each condition they cover, for the healthy spread (the baseline gives {usable}): give more "
            "healthy records, e.g. healthy recordings at several speeds or loads"
        )
    Z, how, _ = step.healthy_z(X, conditions, reference)
    table = feature_table(step)
    D, C, D_null = index_from_z(Z, Z_null, table, design)
    from gearml.features.components import inseparable_groups
    from gearml.physics.gearbox import gearbox_from_dict

    groups = inseparable_groups(gearbox_from_dict(step.extractor_.gearbox_table_, "gearbox"))
    return DamageIndex(D, C, thresholds or shipped_thresholds(), np.asarray(how), D_null, groups)
