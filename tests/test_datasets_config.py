"""Sweep configs, work units, noise models: the parts of generation that need no simulation."""

from __future__ import annotations

import itertools
import math
from collections import Counter

import numpy as np
import pytest

from gearml.datasets.config import GenerationConfig, config_from_dict, load_config
from gearml.datasets.generation import crack_label, default_config_path, work_units
from gearml.physics.paper_design import PAPER_CRACK_LEVELS, paper_design
from gearml.signals.noise import add_noise, coloured_noise


def test_default_config_sweeps_the_papers_crack_levels_in_a_full_grid_for_grouped_cv():
    cfg = load_config(default_config_path("default"))
    g = cfg.grid
    # the paper's crack levels at the paper's drive speed (published values, not a copy of the file)
    assert g.crack_levels == pytest.approx(PAPER_CRACK_LEVELS)
    assert g.speeds_rpm == (paper_design().speed_rpm,)
    # the full grid, each point `repeats` times as runs 0..repeats-1, labelled from its crack level
    units = work_units(cfg)
    point = lambda u: (u.crack_level, u.load_nm, u.speed_rpm, u.snr_db, u.noise_color)  # noqa: E731
    grid = itertools.product(g.crack_levels, g.loads_nm, g.speeds_rpm, g.snr_db, g.noise_colors)
    assert Counter(point(u) for u in units) == dict.fromkeys(grid, g.repeats)
    assert len({(point(u), u.run) for u in units}) == len(units)  # each point's runs are distinct ...
    assert {u.run for u in units} == set(range(g.repeats))  # ... and numbered 0..repeats-1
    assert all(u.label == crack_label(u.crack_level) for u in units)
    assert all(u.damage_level == sorted(g.crack_levels).index(u.crack_level) for u in units)
    # grouped CV: several recordings per (crack, load) and several records per recording
    assert g.repeats >= 2 and cfg.recording.duration_s // cfg.recording.record_duration_s >= 2


def test_work_units_order_and_ids():
    cfg = config_from_dict(
        {
            "name": "t",
            "grid": {
                "crack_levels": [0.3, 0.0],
                "loads_nm": [0, 1000],
                "snr_db": [10, math.inf],
                "repeats": 2,
            },
        }
    )
    units = work_units(cfg)
    assert len(units) == 2 * 2 * 2 * 2
    assert [u.index for u in units] == list(range(16))
    assert units[0].crack_level == 0.0 and units[-1].crack_level == 0.3  # sorted crack levels
    assert units[-1].damage_level == 1 and crack_label(0.3) == "crack_30"
    assert len({u.recording_id for u in units}) == 16
    rnd = config_from_dict(
        {
            "name": "r",
            "design": "random",
            "n_points": 5,
            "seed": 3,
            "grid": {"speeds_rpm": [600, 800], "snr_db": [0, 20], "repeats": 1},
        }
    )
    a, b = work_units(rnd), work_units(rnd)
    assert a == b and len(a) == 5
    assert all(600 <= u.speed_rpm <= 800 and 0 <= u.snr_db <= 20 for u in a)


def test_config_errors_name_the_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('name = "x"\n[grid]\ncrack_level = [0.1]\n')
    with pytest.raises(ValueError, match=r"bad.toml: unknown config key\(s\) \['grid.crack_level'\]"):
        load_config(path)
    path.write_text('name = "x"\nsedd = 1\n')
    with pytest.raises(ValueError, match=r"bad.toml: unknown config key\(s\) \['sedd'\]"):
        load_config(path)
    path.write_text('name = "x"\n[grid]\ncrack_levels = [0.1, 1.5]\n')
    with pytest.raises(ValueError, match=r"grid.crack_levels must be fractions in \[0, 1\), got 1\.5"):
        load_config(path)
    path.write_text('name = "x"\n[grid]\nnoise_colors = ["blue"]\n')
    with pytest.raises(ValueError, match="noise_colors.*blue"):
        load_config(path)
    path.write_text('name = "x"\n[recording]\nduration_s = 1.0\nrecord_duration_s = 2.0\n')
    with pytest.raises(ValueError, match="record_duration_s"):
        load_config(path)
    path.write_text("name = [\n")
    with pytest.raises(ValueError, match="bad.toml: invalid TOML"):
        load_config(path)
    yaml_path = tmp_path / "ok.yaml"
    yaml_path.write_text("name: y\nseed: 4\ngrid:\n  loads_nm: [0, 200]\n")
    assert load_config(yaml_path).grid.loads_nm == (0.0, 200.0)


def test_config_hash_ignores_description_only():
    a = GenerationConfig(name="h", seed=1)
    assert a.config_hash() == GenerationConfig(name="h", seed=1, description="other words").config_hash()
    assert a.config_hash() != GenerationConfig(name="h", seed=2).config_hash()


def test_noise_colours_have_their_spectral_slopes():
    rng = np.random.default_rng(0)
    n = 2**16
    f = np.fft.rfftfreq(n)
    band = (f > 1e-3) & (f < 1e-1)
    for color, slope in (("white", 0.0), ("pink", -1.0), ("brown", -2.0)):
        x = coloured_noise(rng, n, color)
        assert x.std() == pytest.approx(1.0, rel=0.02)
        psd = np.abs(np.fft.rfft(x)) ** 2
        fitted = np.polyfit(np.log(f[band]), np.log(psd[band]), 1)[0]
        assert fitted == pytest.approx(slope, abs=0.1), color


def test_add_noise_reaches_the_snr():
    rng = np.random.default_rng(1)
    t = np.arange(20000) / 5120
    clean = 3.0 * np.sin(2 * np.pi * 182 * t)
    for snr, color in ((20.0, "pink"), (0.0, "brown"), (10.0, "white")):
        noise = add_noise(clean, snr, color, rng) - clean
        measured = 10 * np.log10(np.mean(clean**2) / np.var(noise))
        assert measured == pytest.approx(snr, abs=0.1)
    np.testing.assert_array_equal(add_noise(clean, math.inf, "white", rng), clean)
