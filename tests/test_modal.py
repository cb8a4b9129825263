"""Modal analysis against Lin & Parker (1999) (physics.md section 4), the golden modal tables
(tests/golden/modal.json: ``python tests/golden/regenerate.py --only modal``) and `gearml modal`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gearml.cli import main
from gearml.physics.gearset import load_gearset
from gearml.physics.modal import modal_analysis
from gearml.physics.presets import lin_parker_1999, paper_gearset
from tests.conftest import REPO_ROOT
from tests.golden import regenerate as golden

# Lin & Parker (1999), 3 planets (Hz), as published (physics.md section 4): one decimal
LP_ROTATIONAL = [0.0, 1475.7, 1930.3, 2658.3, 7462.8, 11775.3]
LP_TRANSLATIONAL = [743.2, 1102.4, 1896.0, 2276.4, 6986.3, 9647.9]
LP_ATOL_HZ = 0.1  # README / docs/physics.md: every published frequency within 0.1 Hz
LP_RTOL = 5e-3  # the acceptance (0.5 %), implied by the 0.1 Hz above 20 Hz
# Golden tables: symmetric eigenproblems of <= 39 DOF (LAPACK), the same bits run to run; other BLAS
# builds move the roots by ~1e-12 relative. 1e-6 is 10x tighter than the rel_tol 1e-5 that merges
# repeated roots (a change of multiplicity is caught exactly, separately); the rigid-body root is 0 Hz.
GOLDEN_RTOL, GOLDEN_ATOL_HZ = 1e-6, 1e-6
GOLDEN_TABLES = tuple(golden.load("modal")["tables"])


@pytest.fixture(scope="module")
def modal_tables():
    return golden.modal_tables()


def test_golden_modal_file_holds_every_table(modal_tables):
    assert sorted(GOLDEN_TABLES) == sorted(modal_tables), golden.mismatch(
        "modal", "the list of gear sets", f"computed {sorted(modal_tables)}, golden {sorted(GOLDEN_TABLES)}"
    )


@pytest.mark.parametrize("name", GOLDEN_TABLES)
def test_modal_table_matches_the_golden_file(modal_tables, name):
    expected = golden.load("modal")["tables"][name]
    actual = modal_tables[name]
    structure = [(r["kind"], r["multiplicity"]) for r in actual]
    expected_structure = [(r["kind"], r["multiplicity"]) for r in expected]
    assert structure == expected_structure, golden.mismatch(
        "modal", f"{name}: (kind, multiplicity) of the distinct roots", f"{structure} vs {expected_structure}"
    )
    golden.assert_close(
        "modal",
        f"{name}: natural frequencies (Hz)",
        [r["frequency_hz"] for r in actual],
        [r["frequency_hz"] for r in expected],
        [f"root {i} ({r['kind']})" for i, r in enumerate(expected)],
        rtol=GOLDEN_RTOL,
        atol=GOLDEN_ATOL_HZ,
    )


def test_lin_parker_three_planets_matches_published_frequencies():
    result = modal_analysis(lin_parker_1999(3))
    rot = result.frequencies_of("rotational")
    trans = result.frequencies_of("translational")
    assert len(rot) == len(LP_ROTATIONAL) and len(trans) == len(LP_TRANSLATIONAL)
    assert rot[0] == 0.0  # rigid-body rotation (sun and carrier have no torsional support)
    np.testing.assert_allclose(rot[1:], LP_ROTATIONAL[1:], rtol=0, atol=LP_ATOL_HZ)
    np.testing.assert_allclose(trans, LP_TRANSLATIONAL, rtol=0, atol=LP_ATOL_HZ)
    np.testing.assert_allclose(rot[1:], LP_ROTATIONAL[1:], rtol=LP_RTOL)
    np.testing.assert_allclose(trans, LP_TRANSLATIONAL, rtol=LP_RTOL)
    assert all(g.multiplicity == 2 for g in result.groups if g.kind == "translational")
    assert all(g.multiplicity == 1 for g in result.groups if g.kind == "rotational")
    assert not result.frequencies_of("planet").size  # N - 3 = 0 planet modes
    assert sum(g.multiplicity for g in result.groups) == 18


@pytest.mark.parametrize("n_planets", [3, 4, 5])
def test_lin_parker_multiplicity_structure(n_planets):
    result = modal_analysis(lin_parker_1999(n_planets))
    kinds = {g.kind for g in result.groups}
    assert kinds <= {"rotational", "translational", "planet"}
    for g in result.groups:
        expected = {"rotational": 1, "translational": 2, "planet": n_planets - 3}[g.kind]
        assert g.multiplicity == expected, g
    assert len(result.frequencies_of("rotational")) == 6
    assert len(result.frequencies_of("translational")) == 6
    assert len(result.frequencies_of("planet")) == (3 if n_planets > 3 else 0)
    assert sum(g.multiplicity for g in result.groups) == 3 * (3 + n_planets)


def test_planet_mode_frequencies_do_not_depend_on_planet_count():
    f4 = modal_analysis(lin_parker_1999(4)).frequencies_of("planet")
    f5 = modal_analysis(lin_parker_1999(5)).frequencies_of("planet")
    f6 = modal_analysis(lin_parker_1999(6)).frequencies_of("planet")
    np.testing.assert_allclose(f4, f5, rtol=1e-9)
    np.testing.assert_allclose(f4, f6, rtol=1e-9)


def test_toml_example_reproduces_the_preset():
    from_file = modal_analysis(load_gearset(REPO_ROOT / "experiments/gearsets/lin_parker_1999_3p.toml"))
    preset = modal_analysis(lin_parker_1999(3))
    assert [g.multiplicity for g in from_file.groups] == [g.multiplicity for g in preset.groups]
    np.testing.assert_allclose(
        [g.frequency_hz for g in from_file.groups], [g.frequency_hz for g in preset.groups], rtol=1e-3
    )


def test_paper_preset_modes_are_positive_and_keep_drive_line_below_mesh_frequencies():
    result = modal_analysis(paper_gearset(0.0))
    freqs = result.frequencies_hz
    assert freqs.min() > 0  # the motor shaft and the ring support hold every rigid-body motion
    assert freqs.min() < 168.0 * 0.7  # drive-line (coupling) mode well below f1
    assert sum(g.multiplicity for g in result.groups) == 39
    # cyclic symmetry of the 3-planet stages: translational modes come in pairs
    assert all(g.multiplicity == 2 for g in result.groups if g.kind == "translational")


def test_modal_cli_json_prints_only_the_list(capsys):
    assert main(["modal", "--preset", "lin-parker-1999", "--planets", "4", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert isinstance(data, list)
    assert set(data[0]) == {"frequency_hz", "multiplicity", "kind"}
    assert data[0]["frequency_hz"] == 0.0 and data[0]["kind"] == "rotational"
    planet = [d for d in data if d["kind"] == "planet"]
    assert [d["multiplicity"] for d in planet] == [1, 1, 1]
    np.testing.assert_allclose(
        sorted(d["frequency_hz"] for d in planet),
        modal_analysis(lin_parker_1999(5)).frequencies_of("planet"),
        rtol=1e-9,
    )


def _published(kind):
    return {"rotational": LP_ROTATIONAL, "translational": LP_TRANSLATIONAL}[kind]


def test_modal_cli_json_of_the_file_matches_published_frequencies(capsys):
    path = REPO_ROOT / "experiments/gearsets/lin_parker_1999_3p.toml"
    assert main(["modal", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for kind, mult in (("rotational", 1), ("translational", 2)):
        rows = sorted((d for d in data if d["kind"] == kind), key=lambda d: d["frequency_hz"])
        assert [d["multiplicity"] for d in rows] == [mult] * 6
        np.testing.assert_allclose(
            [d["frequency_hz"] for d in rows], _published(kind), rtol=0, atol=LP_ATOL_HZ
        )
    assert {d["kind"] for d in data} == {"rotational", "translational"}


def test_modal_cli_table_and_file(capsys):
    path = REPO_ROOT / "experiments/gearsets/lin_parker_1999_3p.toml"
    assert main(["modal", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [line.split() for line in lines[2:]]  # header: summary line, column titles
    assert all(len(r) == 3 for r in rows)
    for kind in ("rotational", "translational"):
        freqs = sorted(float(r[0]) for r in rows if r[2] == kind)
        # the table prints two decimals: allow its rounding on top of the 0.1 Hz
        np.testing.assert_allclose(freqs, _published(kind), rtol=0, atol=LP_ATOL_HZ + 0.005)
    assert main(["modal"]) == 2  # neither preset nor file
    capsys.readouterr()
    for argv, unused in (
        ([str(path), "--planets", "5"], "--planets does not apply to a gear-set file"),
        (["--preset", "paper", "--planets", "5"], "--planets does not apply to --preset paper"),
        (["--preset", "lin-parker-1999", "--crack-level", "0.3"], "--crack-level does not apply"),
    ):
        assert main(["modal", *argv]) == 2
        assert unused in capsys.readouterr().err


def test_modal_cli_takes_a_machine_file_and_its_damage(capsys):
    """The machine file of Lin & Parker (1999) gives their published frequencies through the CLI; a damaged
    machine's modes move (a missing tooth of 80 lowers the mesh's mean stiffness by about 1 %: the
    mesh-dominated modes by up to 0.6 %); --damage needs tooth geometry."""
    path = REPO_ROOT / "experiments" / "machines" / "lin_parker_1999.toml"
    assert main(["modal", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    rotational = sorted(d["frequency_hz"] for d in data if d["kind"] == "rotational")
    np.testing.assert_allclose(rotational, LP_ROTATIONAL, rtol=0, atol=LP_ATOL_HZ)
    phm = str(REPO_ROOT / "experiments" / "machines" / "phm09_spur.toml")
    assert main(["modal", phm, "--json"]) == 0
    healthy = [d["frequency_hz"] for d in json.loads(capsys.readouterr().out)]
    assert main(["modal", phm, "--damage", "output_80t:missing", "--json"]) == 0
    missing = [d["frequency_hz"] for d in json.loads(capsys.readouterr().out)]
    assert len(missing) == len(healthy) and min(m / h for m, h in zip(missing, healthy, strict=True)) < 0.999
    lumped = str(REPO_ROOT / "experiments/gearsets/lin_parker_1999_3p.toml")
    assert main(["modal", lumped, "--damage", "sun:crack=0.1"]) == 2
    assert "--damage needs a machine file" in capsys.readouterr().err
    assert main(["modal", phm, "--damage", "moon:missing"]) == 1
    assert "has no gear 'moon'" in capsys.readouterr().err
