"""Physics inputs that used to be answered without a word: modal analysis of a gear set with no meshes
or with overlapping planets, options that are NaN or negative, a speed at which the gears barely turn,
``simulate --max-frequency-hz -1``; and a Ctrl-C during a command's start-up."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys

import pytest

from gearml.errors import InputError
from gearml.physics.gearset import gearset_from_dict
from gearml.physics.modal import modal_analysis
from gearml.physics.presets import paper_gearset
from gearml.physics.simulate import OperatingCondition, SimulationOptions, check_speed, simulate


def lin_parker(n_planets: int, meshes: bool = True) -> dict:
    """Lin & Parker's single stage (experiments/gearsets/lin_parker_1999_3p.toml) with ``n_planets``
    evenly spaced planets."""
    body = {"mass_kg": 0.66, "inertia_over_r2_kg": 0.61, "radius_m": 0.05015, "orbit_radius_m": 0.0884}
    planets = [
        {"name": f"planet{i}", "kind": "planet", "angle_deg": 360.0 * i / n_planets, **body}
        for i in range(n_planets)
    ]
    central = [
        {"name": "sun", "kind": "sun", "mass_kg": 0.4, "inertia_over_r2_kg": 0.39, "radius_m": 0.0387},
        {"name": "ring", "kind": "ring", "mass_kg": 2.35, "inertia_over_r2_kg": 3.0, "radius_m": 0.1375},
        {
            "name": "carrier",
            "kind": "carrier",
            "mass_kg": 5.43,
            "inertia_over_r2_kg": 6.29,
            "radius_m": 0.0884,
        },
    ]
    supports = [{"body": b["name"], "kind": "radial", "stiffness_n_per_m": 1e8} for b in central + planets]
    supports.append({"body": "ring", "kind": "torsional", "stiffness_n_per_m": 1e9})
    mesh = {"pressure_angle_deg": 24.6, "stiffness_n_per_m": 5e8}
    pairs = [
        m
        for p in planets
        for m in (
            {
                "name": f"sun-{p['name']}",
                "body_a": "sun",
                "body_b": p["name"],
                "kind": "external",
                "flank": 1,
            },
            {
                "name": f"ring-{p['name']}",
                "body_a": "ring",
                "body_b": p["name"],
                "kind": "internal",
                "flank": -1,
            },
        )
    ]
    return {
        "name": f"lp-{n_planets}",
        "bodies": central + planets,
        "supports": supports,
        "meshes": [{**m, **mesh} for m in pairs] if meshes else [],
    }


def test_modal_refuses_a_gear_set_without_meshes_or_with_overlapping_planets(capsys, tmp_path):
    assert len(modal_analysis(gearset_from_dict(lin_parker(3))).groups) > 5  # the real one
    with pytest.raises(InputError, match="has no meshes: its bodies are coupled by supports only"):
        modal_analysis(gearset_from_dict(lin_parker(3, meshes=False)))
    with pytest.raises(
        ValueError,
        match=r"'planet0' and 'planet1' overlap: their centres are 1.378 mm apart, inside the 50.15 mm base",
    ):
        gearset_from_dict(lin_parker(403))
    import yaml

    from gearml.cli import main

    (tmp_path / "crowded.yaml").write_text(yaml.safe_dump(lin_parker(403)))  # a gear-set file may be YAML
    assert main(["modal", str(tmp_path / "crowded.yaml")]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "overlap" in err and "403 planets on the carrier" in err


@pytest.mark.parametrize("rel_tol", [math.nan, -1.0, 0.0, 2.0])
def test_modal_refuses_a_tolerance_that_merges_no_repeated_root_or_all(capsys, rel_tol):
    """Lin & Parker's three planets have doubly repeated roots: a NaN or negative tolerance would call
    them distinct, 2 would merge different frequencies; each is refused, naming the option."""
    gearset = gearset_from_dict(lin_parker(3))
    assert {g.multiplicity for g in modal_analysis(gearset).groups} == {1, 2}
    with pytest.raises(InputError, match="rel_tol must be a fraction in \\(0, 1\\)"):
        modal_analysis(gearset, rel_tol=rel_tol)
    from gearml.cli import main

    assert main(["modal", "--preset", "lin-parker-1999", "--rel-tol", str(rel_tol)]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--rel-tol must be a fraction in (0, 1)" in err


@pytest.mark.parametrize(
    "options, message",
    [
        ({"sensor_direction_rad": math.nan}, "sensor_direction_rad must be a finite angle"),
        ({"blowup_limit_m": -1.0}, "blowup_limit_m must be a positive finite length"),
        ({"blowup_limit_m": math.inf}, "blowup_limit_m must be a positive finite length"),
        ({"mesh_harmonics": math.nan}, "mesh_harmonics must be a positive integer"),
        ({"substeps": math.nan}, "substeps must be a positive integer or None"),
        ({"seed": -1}, "seed must be an integer >= 0 or None"),
        ({"transient_s": -0.1}, "transient_s must be >= 0 s"),
        ({"fs_hz": "5120"}, "fs_hz must be a number"),
        ({"allow_aliasing": "no"}, "allow_aliasing must be true or false"),
        ({"random_mesh_phase": 3}, "random_mesh_phase must be true, false or None"),
    ],
)
def test_simulation_options_refuse_nan_and_negative_values(options, message):
    with pytest.raises(InputError, match=message):
        SimulationOptions(**options)


def test_a_speed_at_which_the_gears_barely_turn_is_refused():
    """1e-9 rpm: the fastest mesh of the paper set turns 5.2e-10 cycles in 2 s (was: 2 s of round-off)."""
    gearset = paper_gearset()
    with pytest.raises(
        InputError, match=r"speed_rpm=1e-09: the fastest mesh .* runs at 2.6e-10 Hz, 5.2e-10 cycles"
    ):
        simulate(gearset, OperatingCondition(1e-9, 500.0), SimulationOptions())
    check_speed(gearset, OperatingCondition(5.0, 500.0), SimulationOptions())  # 2.6 cycles: fine
    with pytest.raises(InputError, match="give a speed of at least 1.92 rpm"):
        check_speed(gearset, OperatingCondition(1.0, 500.0), SimulationOptions())


def test_simulate_refuses_a_negative_plot_range_before_any_simulation(capsys, tmp_path):
    from gearml.cli import main

    assert main(["simulate", "--max-frequency-hz", "-1", "--out", str(tmp_path / "sim")]) == 1
    err = capsys.readouterr().err
    assert "--max-frequency-hz must be a positive frequency in Hz, got -1" in err
    assert not (tmp_path / "sim").exists()
    assert main(["simulate", "--speed-rpm", "1e-9", "--out", str(tmp_path / "sim")]) == 1
    assert "the gears barely turn" in capsys.readouterr().err and not (tmp_path / "sim").exists()


def test_ctrl_c_during_start_up_is_one_line_and_exit_130(tmp_path):
    """A Ctrl-C while a command's modules are imported (before its own handling): the interpreter's
    last word is gearml's one line, exit 130, no KeyboardInterrupt traceback."""
    code = "import os, signal, gearml.cli; os.kill(os.getpid(), signal.SIGINT); import time; time.sleep(5)"
    done = subprocess.run([sys.executable, "-c", code, "predict"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 130 and done.stderr.strip() == "gearml predict: interrupted", done.stderr
    # and inside run_command: the command's module import
    from gearml import cli

    original = cli.importlib.import_module

    def interrupted(name, *args):
        if name.startswith("gearml.commands."):
            raise KeyboardInterrupt
        return original(name, *args)

    cli.importlib.import_module = interrupted
    try:
        assert cli.run_command("predict", ["x"]) == cli.EXIT_INTERRUPTED
    finally:
        cli.importlib.import_module = original
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert os.environ.get("GEARML_DEBUG") is None
