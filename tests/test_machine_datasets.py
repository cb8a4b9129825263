"""Datasets of any machine: ``machine = ...`` configs with a damage grid over named gears (labels, levels,
metadata), every key checked before work, the scatter over every coupling the builder makes, the
simulated tachometer (a pulse train the tachometer processing reads back at the simulated speed), and
the classical indicators of a machine's gears at every record's speed."""

from __future__ import annotations

import json
import math
import shutil
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gearml.datasets.config import (
    PAPER_CHANNELS,
    config_from_dict,
    damage_states,
    load_config,
    n_units,
)
from gearml.datasets.generation import perturb_gearset, run_generation, work_units
from gearml.errors import InputError
from gearml.features import FeatureExtractor
from gearml.physics.machine import load_machine, machine_from_dict
from gearml.physics.simulate import OperatingCondition, SimulationOptions, simulate
from gearml.signals.tachometer import ShaftAngle, pulse_times

ROOT = Path(__file__).resolve().parents[1]
PHM = ROOT / "experiments" / "machines" / "phm09_spur.toml"
PAPER = ROOT / "experiments" / "machines" / "paper.toml"
LIN_PARKER = ROOT / "experiments" / "machines" / "lin_parker_1999.toml"
KINEMATIC = ROOT / "experiments" / "gearboxes" / "phm09_spur.toml"
PHM_GRID = {
    "name": "phm_small",
    "seed": 5,
    "machine": str(PHM),
    "grid": {
        "damage": ["healthy", "input_32t:chip=0.5", "output_80t:missing"],
        "labels": ["healthy", "chipped", "broken"],
        "loads_nm": [40],
        "speeds_rpm": [1800, 2700],
        "snr_db": [30],
        "repeats": 1,
    },
    "recording": {"fs_hz": 20000.0, "duration_s": 1.0, "record_duration_s": 0.5, "transient_s": 0.1},
}


def machine_config(**changes):
    data = json.loads(json.dumps(PHM_GRID))
    for section, value in changes.items():
        if isinstance(value, dict):
            data.setdefault(section, {}).update(value)
        else:
            data[section] = value
    return config_from_dict({k: v for k, v in data.items() if v is not None})


@pytest.fixture(scope="module")
def phm_small(tmp_path_factory):
    root = tmp_path_factory.mktemp("datasets")
    return run_generation(machine_config(), datasets_dir=root, workers=1, progress=False).dataset


# --- the config: damage states, labels, levels, channels -----------------------------------------------


def test_damage_grid_gives_ordered_levels_labels_and_the_machines_channels():
    cfg = machine_config()
    states = damage_states(cfg)
    assert [(s.label, s.level) for s in states] == [("healthy", 0), ("chipped", 1), ("broken", 2)]
    assert states[0].crack_level == 0.0 and math.isnan(states[1].crack_level)
    assert cfg.recording.channels == ("input_accel", "output_accel", "tach")  # sensors, then the tachometer
    assert n_units(cfg) == 3 * 2 == len(work_units(cfg))
    ids = [u.recording_id for u in work_units(cfg)]
    assert ids[0] == "sim00000_healthy_l40_s1800_r0" and ids[-1] == "sim00005_broken_l40_s2700_r0"
    # default labels name the damage; entries sharing a label share a level (severities of one class)
    cfg = machine_config(grid={"damage": ["healthy", "input_32t:chip=0.3", "input_32t:chip=0.6",
                                          "output_80t:crack=0.4"], "labels": None})  # fmt: skip
    assert [s.label for s in damage_states(cfg)] == [
        "healthy", "input_32t-chip30", "input_32t-chip60", "output_80t-crack40"
    ]  # fmt: skip
    assert damage_states(cfg)[3].crack_level == 0.4
    cfg = machine_config(grid={"damage": ["healthy", "input_32t:chip=0.3", "input_32t:chip=0.6"],
                               "labels": ["ok", "chipped", "chipped"]})  # fmt: skip
    assert [s.level for s in damage_states(cfg)] == [0, 1, 1]


def test_a_paper_config_keeps_its_keys_and_a_machine_is_hashed_by_its_content(tmp_path):
    default = load_config(ROOT / "experiments" / "datasets" / "default.toml")
    content = default.to_dict()
    assert "machine" not in content and set(content["grid"]) == {
        "crack_levels", "loads_nm", "speeds_rpm", "snr_db", "noise_colors", "repeats"
    }  # fmt: skip
    assert config_from_dict({"name": "x"}).recording.channels == PAPER_CHANNELS
    copy = tmp_path / "copy.toml"
    shutil.copy(PHM, copy)
    assert machine_config().config_hash() == machine_config(machine=str(copy)).config_hash()
    copy.write_text(PHM.read_text().replace("face_width_m = 0.02 ", "face_width_m = 0.021 "))
    assert machine_config().config_hash() != machine_config(machine=str(copy)).config_hash()


def test_a_relative_machine_path_resolves_against_the_repository_or_the_configs_folder(tmp_path):
    inside = tmp_path / "experiments" / "datasets"
    inside.mkdir(parents=True)
    (tmp_path / "experiments" / "machines").mkdir()
    shutil.copy(PHM, tmp_path / "experiments" / "machines" / "m.toml")
    text = 'name = "r"\nmachine = "experiments/machines/m.toml"\n[grid]\ndamage = ["healthy"]\n'
    (inside / "r.toml").write_text(text)
    assert load_config(inside / "r.toml").machine == str((tmp_path / "experiments/machines/m.toml").resolve())
    alone = tmp_path / "mine"
    alone.mkdir()
    shutil.copy(PHM, alone / "box.toml")
    (alone / "d.toml").write_text(text.replace("experiments/machines/m.toml", "box.toml"))
    assert load_config(alone / "d.toml").machine == str((alone / "box.toml").resolve())


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"machine": "/nonexistent/box.toml"}, r"machine = '/nonexistent/box.toml': no such machine file"),
        ({"grid": {"damage": ["healthy", "input_33t:chip=0.5"], "labels": None}},
         r"grid.damage\[1\] 'input_33t:chip=0.5': .*machine 'phm09_spur' has no gear 'input_33t'; gears are"),
        ({"grid": {"damage": ["healthy", "input_32t:dent=0.5"], "labels": None}},
         r"grid.damage\[1\].*kind must be one of"),
        ({"grid": {"damage": ["input_32t:chip=0.5", "healthy"], "labels": None}},
         r"the healthy state \(label 'healthy'\) must come first"),
        ({"grid": {"damage": ["healthy", "input_32t:chip=0.50", "input_32t:chip=0.5"], "labels": None}},
         r"grid.damage repeats the damage state\(s\) \['input_32t:chip=0.5'\]"),
        ({"grid": {"labels": ["healthy", "chipped"]}}, r"grid.labels must give one label per grid.damage"),
        ({"grid": {"labels": ["healthy", "chip ped", "broken"]}}, r"grid.labels: 'chip ped' is not a label"),
        ({"grid": {"labels": ["ok", "ok", "broken"]}}, r"'ok' labels both the healthy state and a damage"),
        ({"grid": {"crack_levels": [0.0, 0.3]}}, r"grid.crack_levels is the paper preset's sun-2 crack"),
        ({"grid": {"damage": []}}, r"grid.damage must be a non-empty list of damage states"),
        ({"gearset": {"module_m": 0.004}}, r"\[gearset\] \['module_m'\] overrides the paper preset"),
        ({"recording": {"channels": ["input_accel", "sun2_accel"]}},
         r"recording.channels: \['sun2_accel'\] are not channels of machine 'phm09_spur'"),
        ({"machine": None, "grid": {"damage": ["healthy"]}}, r"grid.damage sweeps damage on the gears of a"),
        ({"machine": str(LIN_PARKER), "grid": {"damage": ["healthy"], "labels": None}},
         r"machine 'lin_parker_1999' has no \[\[sensors\]\]: a simulation records nothing"),
    ],
)  # fmt: skip
def test_machine_config_errors_name_the_key(changes, message):
    with pytest.raises(InputError, match=message):
        machine_config(**changes)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"machine": str(KINEMATIC)}, r"has no \[motor\]: it can be analysed .* but not simulated"),
        ({"grid": {"speeds_rpm": [1000]}}, r"config grid.speeds_rpm .*outside gearbox 'phm09_spur' range"),
        ({"grid": {"damage": ["healthy", "output_80t:crack=0.95"], "labels": None}},
         r"config grid.damage\[1\] 'output_80t:crack=0.95' .*leaves no material .*crack levels up to"),
        ({"recording": {"fs_hz": 2000.0}}, r"config recording.fs_hz: fs_hz=2000 Hz is below 2 x the highest"),
    ],
)  # fmt: skip
def test_machine_configs_are_checked_with_the_physics_before_any_work(tmp_path, changes, message):
    cfg = machine_config(**changes)
    start = time.perf_counter()
    with pytest.raises(InputError, match=message):
        run_generation(cfg, datasets_dir=tmp_path, workers=1, progress=False)
    assert time.perf_counter() - start < 10.0
    assert not list(tmp_path.iterdir())  # no work folder, no dataset


def test_a_machine_without_a_load_and_damage_on_a_constant_stiffness_mesh_are_refused_before_work(tmp_path):
    free = tmp_path / "free.toml"  # Lin & Parker's benchmark with a sensor: no drive, no load
    free.write_text(LIN_PARKER.read_text() + '\n[[sensors]]\nname = "ring_accel"\nbody = "ring"\n')
    cfg = machine_config(machine=str(free), grid={"damage": ["healthy"], "labels": None, "speeds_rpm": [700]})
    with pytest.raises(InputError, match=r"has no \[motor\]: it can be analysed \(gearml modal\) but not"):
        run_generation(cfg, datasets_dir=tmp_path / "ds", workers=1, progress=False)
    constant = tmp_path / "constant.toml"
    constant.write_text(
        PHM.read_text().replace('name = "stage1"', 'name = "stage1"\nstiffness_n_per_m = 5e8')
    )
    cfg = machine_config(
        machine=str(constant), grid={"damage": ["healthy", "input_32t:chip=0.2"], "labels": None}
    )
    with pytest.raises(InputError, match=r"grid.damage\[1\].*constant stiffness: its damage cannot be"):
        run_generation(cfg, datasets_dir=tmp_path / "ds", workers=1, progress=False)
    assert not (tmp_path / "ds").exists() or not list((tmp_path / "ds").iterdir())


# --- the dataset: channels, tachometer, metadata ---------------------------------------------------------


def test_machine_dataset_holds_the_damage_grid_and_a_clean_tachometer_channel(phm_small):
    ds = phm_small
    assert ds.channels == ("input_accel", "output_accel", "tach") and ds.tachometer_channel == "tach"
    assert ds.manifest["units"]["tach"] == "V" and ds.manifest["units"]["input_accel"] == "m/s^2"
    meta = ds.metadata
    assert list(meta.groupby("damage_level")["label"].first()) == ["healthy", "chipped", "broken"]
    first = meta.groupby("label").first()
    assert first.loc["chipped", ["damage", "damage_gear", "damage_kind"]].tolist() == [
        "input_32t:chip=0.5", "input_32t", "chip"
    ]  # fmt: skip
    assert first.loc["broken", "damage_severity"] == 1.0 and first.loc["healthy", "damage_severity"] == 0.0
    assert first.loc["broken", "damage_kind"] == "missing" and np.isnan(first.loc["broken", "crack_level"])
    tach = ds.signals("tach")
    assert tach.min() >= 0.0 and tach.max() <= 5.0  # no noise on the pulses (between 0 V and 5 V)
    assert np.mean(tach) == pytest.approx(2.5, abs=0.05)  # a 50 % duty
    for row, record in zip(meta.itertuples(), tach, strict=True):  # the pulses give the simulated speed
        pulses = pulse_times(record, ds.fs_hz)
        speed_rpm = 60.0 / (10 * np.mean(np.diff(pulses)))
        assert speed_rpm == pytest.approx(row.speed_actual_rpm, rel=2e-4)


def test_the_tachometer_follows_the_speed_fluctuation():
    """The pulse train is the nominal motion the mesh phases follow: with a 1 % ripple at 2 Hz the
    tachometer processing reads the analytic speed profile back within 0.05 %."""
    gs = load_machine(PHM).gearset()
    condition = OperatingCondition(2400.0, 40.0, speed_fluctuation=0.01, speed_fluctuation_hz=2.0)
    result = simulate(gs, condition, SimulationOptions(fs_hz=20000.0, duration_s=1.0, store_dofs=False))
    assert result.tachometer_channel == "tach" and set(result.sensors) == {
        "input_accel",
        "output_accel",
        "tach",
    }
    angle = ShaftAngle(pulse_times(result.sensors["tach"], result.fs_hz), 10, smoothing_rev=1.0)
    t = np.arange(2000, 18000) / result.fs_hz
    expected = 40.0 * (1.0 + 0.01 * np.cos(2 * np.pi * 2.0 * (t + result.options.transient_s)))
    measured = angle.speed_hz(t)
    assert np.max(np.abs(measured / expected - 1.0)) < 5e-4
    on_output = machine_from_dict(
        {**_toml(PHM), "tachometer": {"shaft": "output", "pulses_per_rev": 1, "channel": "key"}}, "out"
    ).gearset()  # a once-per-turn key on the output shaft: 0.2 of the input's speed
    out = simulate(
        on_output, OperatingCondition(3000.0, 40.0), SimulationOptions(20000.0, 2.0, store_dofs=False)
    )
    assert len(pulse_times(out.sensors["key"], 20000.0)) in (19, 20)  # 10 Hz for 2 s


def _toml(path):
    from gearml.configfile import read_file

    return read_file(path)


def test_the_scatter_scales_every_coupling_and_a_set_without_couplings_draws_as_before():
    gs = load_machine(PHM).gearset()
    assert gs.couplings  # the bearings in the housing
    rng = np.random.default_rng(0)
    scattered = perturb_gearset(gs, rng, 0.05)
    ratios = [a.stiffness / b.stiffness for a, b in zip(scattered.couplings, gs.couplings, strict=True)]
    ratios += [
        a.damping / b.damping for a, b in zip(scattered.couplings, gs.couplings, strict=True) if b.damping
    ]
    assert all(0.85 <= r <= 1.15 for r in ratios) and len(set(ratios)) == len(ratios)
    paper = load_machine(PAPER).gearset()
    assert not paper.couplings
    draws = sum(2 for _ in paper.bodies) + 2 * len(paper.supports) + len(paper.meshes)
    a, b = np.random.default_rng(1), np.random.default_rng(1)
    perturb_gearset(paper, a, 0.01)
    b.standard_normal(draws)
    assert a.standard_normal() == b.standard_normal()  # the noise drawn after it is what it was


# --- the classical indicators of a machine's gears -------------------------------------------------------


def test_classical_indicators_of_every_gear_at_every_records_speed(phm_small):
    ds = phm_small
    X, meta = ds.records(list(ds.channels)), ds.metadata
    ext = FeatureExtractor(
        fs_hz=ds.fs_hz, n_channels=3, channel_names=ds.channels, features="classical",
        gearbox=str(PHM), tachometer_channel="tach",
    )  # fmt: skip
    ext.fit(X, meta["damage_level"].to_numpy(), conditions=meta)
    names = list(ext.get_feature_names_out())
    assert names[0] == "input_accel__input_32t__fm0" and len(names) == 2 * 4 * 9
    assert ext.conditions_read() == ()  # the speed comes from the tachometer
    frame = pd.DataFrame(ext.transform(X, conditions=meta), columns=names).groupby(meta["label"]).mean()
    level = frame.filter(regex=r"^output_accel__.*__sideband_level$")
    # the chip on the 32-tooth gear raises its own sidebands (at its shaft order around its mesh), not the
    # other gears'; the missing 80T tooth's impacts dominate its own TSA's kurtosis
    chip = level.loc["chipped"] / level.loc["healthy"]
    assert chip["output_accel__input_32t__sideband_level"] > 5.0
    assert all(0.5 < chip[f"output_accel__{g}__sideband_level"] < 2.0 for g in ("idler_96t", "output_80t"))
    fm4 = frame.filter(regex=r"^output_accel__.*__fm4$")
    assert fm4.loc["broken", "output_accel__output_80t__fm4"] > 5.0 * fm4.loc["healthy"].max()
    one = FeatureExtractor(fs_hz=ds.fs_hz, n_channels=3, channel_names=ds.channels, features="classical",
                           gear=["output_80t"], gearbox=str(PHM), tachometer_channel="tach")  # fmt: skip
    assert one.fit(X, conditions=meta).get_feature_names_out()[0] == "input_accel__output_80t__fm0"
    with pytest.raises(InputError, match=r"gearbox 'phm09_spur' has no gear\(s\) \['output_81t'\]"):
        FeatureExtractor(features="classical", gear="output_81t", gearbox=str(PHM)).check_params()
    with pytest.raises(InputError, match=r"as gear names it needs their gearbox"):
        FeatureExtractor(features="classical", gear="output_80t").check_params()
    speedless = FeatureExtractor(features="classical", gearbox=str(PHM))
    assert speedless.conditions_read() == ("speed_rpm",)  # without a tachometer: the records' speed
