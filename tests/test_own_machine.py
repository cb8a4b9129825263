"""The README's "Your own gearbox" steps, run as written: its machine file, dataset and training configs
are read from README.md itself and its commands go through the command line (modal -> simulate ->
dataset generate -> train -> predict) in an empty folder; then the same steps with a four-planet set
written here (not shipped: other tooth counts, planets in sequential phase, a ring crack and a missing
planet tooth). Sizes are cut (fewer repeats) to keep the test short; nothing else is changed."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest

from gearml.cli import main

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_steps() -> tuple[list[str], list[list[str]]]:
    """The README section's TOML blocks (machine, dataset config, training config) and its commands."""
    text = README.read_text()
    section = text[text.index("## Your own gearbox") :]
    section = section[: section.index("\n## ", 3)]
    blocks = re.findall(r"```(\w+)\n(.*?)```", section, flags=re.S)
    tomls = [body for kind, body in blocks if kind == "toml"]
    (bash,) = [body for kind, body in blocks if kind == "bash"]
    commands = [shlex.split(line, comments=True) for line in bash.replace("\\\n", " ").splitlines()]
    return tomls, [c for c in commands if c]


def run_steps(folder: Path, files: dict[str, str], commands: list[list[str]], monkeypatch, capsys):
    for name, text in files.items():
        (folder / name).write_text(text)
    monkeypatch.chdir(folder)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.delenv("GEARML_DATASETS_DIR", raising=False)
    outputs = []
    for command in commands:
        assert command[0] == "gearml"
        args = command[1:] + (["--json"] if command[1] == "predict" else [])
        code = main(args)
        out = capsys.readouterr()
        assert code == 0, f"{' '.join(command)}: {out.err[-2000:]}"
        outputs.append(out.out)
    return outputs


def predicted_labels(out: str) -> dict[str, list[str]]:
    rows = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    labels: dict[str, list[str]] = {}
    for row in rows:
        labels.setdefault(Path(row["file"]).name, []).append(row["label"])
    return labels


def fewer_repeats(dataset_config: str, repeats: int = 2) -> str:
    changed = re.sub(r"(?m)^repeats = \d+", f"repeats = {repeats}", dataset_config)
    assert changed != dataset_config
    return changed


def test_the_readme_steps_run_as_written(tmp_path, monkeypatch, capsys):
    tomls, commands = readme_steps()
    assert [c[1] for c in commands] == ["modal", "simulate", "dataset", "train", "predict"]
    machine, dataset, train = tomls
    files = {"mybox.toml": machine, "mybox_dataset.toml": fewer_repeats(dataset), "mybox_train.toml": train}
    outputs = run_steps(tmp_path, files, commands, monkeypatch, capsys)
    assert "mybox: 21 DOF" in outputs[0]  # 3 central members + carrier... 7 bodies x 3 DOF
    assert (tmp_path / "datasets" / "mybox" / "signals.h5").is_file()
    assert (tmp_path / "mlruns" / "mlflow.db").is_file()
    labels = predicted_labels(outputs[-1])
    assert len(labels) == 3 and all(len(v) == 4 for v in labels.values())  # 2 s recordings, 0.5 s records
    assert labels["sim_healthy_100nm_1500rpm.csv"].count("healthy") >= 3
    assert labels["sim_ps_planet_1-chip50_100nm_1500rpm.csv"].count("healthy") <= 1


EPI4 = """\
name = "epi4"
input_shaft = "sun"
load_shaft = "carrier"
speed_min_rpm = 900.0
speed_max_rpm = 2400.0

[defaults]
module_m = 2.5e-3
face_width_m = 0.03
mesh_damping_s = 3e-6
backlash_m = 1e-4
bearing_damping_s = 1e-5

[motor]
stiffness_nm_per_rad = 5000.0
damping_ratio = 0.1

[[shafts]]
name = "sun"
[[shafts]]
name = "ring"
held = true
torsional_stiffness_nm_per_rad = 2e7
[[shafts]]
name = "carrier"
mass_kg = 4.0
inertia_kg_m2 = 0.03

[[planetary]]
name = "epi"
sun_teeth = 21
ring_teeth = 79
planet_teeth = [29]
n_planets = 4
fixed = "ring"
sun_shaft = "sun"
ring_shaft = "ring"
carrier_shaft = "carrier"
planet_bearing_stiffness_n_per_m = 2e8

[[bearings]]
name = "sun_bearing"
shaft = "sun"
radial_stiffness_n_per_m = 2e8
[[bearings]]
name = "carrier_bearing"
shaft = "carrier"
radial_stiffness_n_per_m = 2e8

[[sensors]]
name = "ring_accel"
body = "ring"
[[sensors]]
name = "carrier_torsional_accel"
body = "carrier"
kind = "torsional"
"""


def test_a_four_planet_set_written_by_hand_goes_through_the_same_steps(tmp_path, monkeypatch, capsys):
    tomls, commands = readme_steps()
    _, dataset, train = tomls
    swap = {
        "mybox": "epi4",
        "ps_sun:crack=0.4": "epi_ring:crack=0.3",
        "ps_planet_1:chip=0.5": "epi_planet_2:missing",
        "1500": "1200",
        "loads_nm = [50, 100, 150]": "loads_nm = [80, 160]",
        "--load-nm 100": "--load-nm 120",
    }

    def swapped(text: str) -> str:
        for old, new in swap.items():
            text = text.replace(old, new)
        return text

    files = {
        "epi4.toml": EPI4,
        "epi4_dataset.toml": fewer_repeats(swapped(dataset)),
        "epi4_train.toml": swapped(train),
    }
    commands = [shlex.split(swapped(shlex.join(command))) for command in commands]
    outputs = run_steps(tmp_path, files, commands, monkeypatch, capsys)
    assert "epi4: 21 DOF" in outputs[0]
    labels = predicted_labels(outputs[-1])
    assert sorted(labels) == [
        "sim_epi_planet_2-missing_120nm_1200rpm.csv", "sim_epi_ring-crack30_120nm_1200rpm.csv",
        "sim_healthy_120nm_1200rpm.csv",
    ]  # fmt: skip
    assert labels["sim_epi_planet_2-missing_120nm_1200rpm.csv"].count("epi_planet_2-missing") >= 3


@pytest.mark.parametrize("step", ["simulate", "dataset"])
def test_a_gear_the_machine_lacks_is_refused_in_one_line(tmp_path, monkeypatch, capsys, step):
    tomls, commands = readme_steps()
    machine, dataset, _ = tomls
    (tmp_path / "mybox.toml").write_text(machine)
    (tmp_path / "mybox_dataset.toml").write_text(dataset.replace("ps_sun:crack", "ps_son:crack"))
    monkeypatch.chdir(tmp_path)
    command = next(c for c in commands if c[1] == step)
    command = [part.replace("ps_sun:crack", "ps_son:crack") for part in command]
    assert main(command[1:]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no gear 'ps_son'" in err[0] and "ps_sun" in err[0]
    assert not (tmp_path / "datasets").exists() or not any((tmp_path / "datasets").iterdir())
