"""The leave-one-machine-out procedure of ``benchmarks/index_lomo.py`` on small hand-made machine tables:
the held-out machine's threshold and design come from the other machines only (changing its indices
changes its scores, never its threshold), the threshold is the centre of the best plateau, the pair order
is a multi-level AUC, and the shipped thresholds are the same fit on every machine."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import index_lomo  # noqa: E402

from gearml.learning.label_free import pair_order  # noqa: E402

PHM = ("healthy", "chipped", "broken")


def _machine(healthy, damaged, levels=None, names=("healthy", "damaged")):
    D = list(healthy) + list(damaged)
    state = [0] * len(healthy) + (list(levels) if levels is not None else [1] * len(damaged))
    variant = {"D": D, "null": list(healthy), "C": {"gear": D}}
    return {
        "state": state,
        "load": ["a"] * len(D),
        "speed": ["1"] * len(D),
        "class_names": list(names),
        "variants": {v: variant for v in index_lomo.VARIANTS},
    }


@pytest.fixture
def machines():
    return {
        "phm09": _machine([0.5, 0.6, 0.8], [2.0, 3.0, 4.0], [1, 2, 2], PHM),  # separable in [0.8, 2.0)
        "phm09_run2": _machine([0.4, 0.7, 0.9], [1.5, 2.5, 5.0], [1, 1, 2], PHM),  # in [0.9, 1.5)
        "spectraquest_a4": _machine([0.2, 0.3], [0.25, 0.35]),  # not separable
    }


def test_pair_order_is_the_share_of_ordered_pairs_ties_half():
    assert pair_order([1, 2, 3], [0, 1, 2]) == 1.0
    assert pair_order([3, 2, 1], [0, 1, 2]) == 0.0
    assert pair_order([1, 1, 2], [0, 1, 1]) == pytest.approx((0.5 + 1) / 2)
    # within a key: only the pairs sharing it (here one ordered pair and one reversed)
    assert pair_order([1, 2, 5, 4], [0, 1, 0, 1], within=["x", "x", "y", "y"]) == 0.5


def test_the_threshold_is_the_geometric_centre_of_the_best_plateau():
    T = index_lomo.best_threshold([[0.5, 0.8, 2.0, 3.0]], [[False, False, True, True]])
    # every grid point in [0.8, 2.0) separates: the centre of that plateau's grid points
    assert 0.8 <= T < 2.0
    assert index_lomo._bacc([False, False, True, True], np.array([0.5, 0.8, 2.0, 3.0]) > T) == 1.0


def test_the_held_out_machine_never_sets_its_own_threshold(machines):
    rows = {r["data"]: r for r in index_lomo.lomo_rows(machines)}
    T = rows["phm09"]["threshold"]
    assert T == pytest.approx(
        index_lomo._threshold(machines, ["phm09_run2", "spectraquest_a4"], index_lomo.SHIPPED)
    )
    assert rows["phm09"]["accuracy"] == 1.0 and rows["phm09"]["pair_order"] == 1.0
    # the held-out machine's indices move its scores, not its threshold
    D = np.array([0.5, 0.6, 0.8, 1.0, 1.1, 1.6])
    moved = dict(machines, phm09=_machine(D[:3], D[3:], [1, 2, 2], PHM))
    again = {r["data"]: r for r in index_lomo.lomo_rows(moved)}["phm09"]
    assert again["threshold"] == T
    assert again["accuracy"] == pytest.approx(
        np.mean((D > T) == np.r_[False, False, False, True, True, True])
    )
    assert again["accuracy"] < 1.0  # T >= 0.9 (from run 2) leaves 1.0 or 1.1 on the healthy side
    # SpectraQuest's threshold comes from the two PHM runs: it separates both of them
    T_sq = rows["spectraquest_a4"]["threshold"]
    assert 0.9 <= T_sq < 1.5
    assert rows["spectraquest_a4"]["balanced_accuracy"] == 0.5


def test_shipped_thresholds_are_the_same_fit_on_every_machine(machines):
    fitted = index_lomo.fit_thresholds(machines)
    names = list(machines)
    assert fitted["fitted_on"] == names and fitted["design"] == index_lomo.SHIPPED
    assert fitted["healthy_band"] == round(index_lomo._threshold(machines, names, index_lomo.SHIPPED), 4)
    assert "--fit-thresholds" in fitted["command"]


def test_the_shipped_thresholds_are_the_benchmarks_fit_on_its_stored_tables():
    """gearml/learning/index_thresholds.json is what ``bench_assessment.py --fit-thresholds`` fits on the
    index tables benchmarks/results/assessment.json holds (regenerate both together)."""
    import json

    from gearml.learning.damage_index import THRESHOLDS_FILE, shipped_thresholds

    stored = json.loads(
        (Path(__file__).resolve().parents[1] / "benchmarks/results/assessment.json").read_text()
    )
    machines = {n: stored["index_machines"][n] for n in index_lomo.MACHINES}
    fitted = index_lomo.fit_thresholds(machines)
    assert json.loads(THRESHOLDS_FILE.read_text()) == fitted
    shipped = shipped_thresholds()
    assert shipped.healthy_band == fitted["healthy_band"] and shipped.advanced == fitted["advanced"]
    assert shipped.fitted_on == tuple(index_lomo.MACHINES)
