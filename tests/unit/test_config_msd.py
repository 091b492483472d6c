"""Config for the msd options beyond the paper: solver, frequency_hz, damping_ratio, mode, keys, tolerance; cyclic."""

import pytest

from overlap_cli.config import load_config, load_presets
from overlap_cli.errors import ConfigError
from overlap_cli.passes.solvers import time_constants

BASE = """\
version: 1
input: shot.blend
chains:
  tail: [tail.001, tail.002]
pipeline:
  - pass: msd
    preset: hair
"""


def msd(make_config, extra: str):
    return load_config(make_config(BASE + "".join(f"    {line}\n" for line in extra.splitlines()))).pipeline[0]


def error_of(make_config, extra: str) -> str:
    with pytest.raises(ConfigError) as info:
        msd(make_config, extra)
    assert "\n" not in str(info.value)
    return str(info.value)


def test_defaults_are_the_papers_pass(make_config):
    params = msd(make_config, "").params
    assert (params.solver, params.mode, params.keys) == ("per_frame", "independent", "dense")
    assert params.frequency_hz is None and params.damping_ratio is None


def test_time_solver_with_a_paper_preset_gets_its_frequency_and_damping(make_config):
    params = msd(make_config, "solver: time").params
    assert (params.frequency_hz, params.damping_ratio) == time_constants(0.20, 0.5, 0.15)
    assert params.frequency_hz == pytest.approx(2.5623, rel=1e-4)


def test_given_values_win_and_overriding_k_moves_the_frequency(make_config):
    params = msd(make_config, "solver: time\ndamping_ratio: 0.3").params
    assert params.damping_ratio == 0.3 and params.frequency_hz == pytest.approx(2.5623, rel=1e-4)
    stiffer = msd(make_config, "solver: time\nk: 0.3").params
    assert stiffer.frequency_hz == pytest.approx(time_constants(0.3, 0.5, 0.15)[0])


def test_all_options_together(make_config):
    params = msd(make_config, "solver: time\nfrequency_hz: 3\ndamping_ratio: 0.5\nmode: cascade\nkeys: sparse\n"
                              "tolerance: 0.002").params
    assert (params.frequency_hz, params.damping_ratio, params.mode, params.keys, params.tolerance) == (
        3.0, 0.5, "cascade", "sparse", 0.002)


@pytest.mark.parametrize("extra, expected", [
    ("solver: tiem", "shot.yaml:8 pipeline[0].solver: 'tiem' is not one of per_frame, time (did you mean 'time'?)"),
    ("mode: cascde", "shot.yaml:8 pipeline[0].mode: 'cascde' is not one of independent, cascade (did you mean 'cascade'?)"),
    ("keys: spares", "shot.yaml:8 pipeline[0].keys: 'spares' is not one of dense, sparse (did you mean 'sparse'?)"),
    ("frequency_hz: 2", "shot.yaml:8 pipeline[0].frequency_hz: is only used by solver: time (this pass uses solver: per_frame)"),
    ("solver: time\nfrequency_hz: 0", "shot.yaml:9 pipeline[0].frequency_hz: must be > 0 Hz (got 0.0)"),
    ("solver: time\ndamping_ratio: -1", "shot.yaml:9 pipeline[0].damping_ratio: must be between 0 and 100 (got -1.0)"),
    ("keys: sparse\ntolerance: 0", "shot.yaml:9 pipeline[0].tolerance: must be > 0 channel units (got 0.0)"),
    ("solver: time\nfrequncy_hz: 2", "shot.yaml:9 pipeline[0].frequncy_hz: unknown key 'frequncy_hz' (did you mean 'frequency_hz'?)"),
    ("solver: time\nd: 1.0", "shot.yaml:6 pipeline[0]: k=0.2, m=0.5, d=1.0 have no time-domain equivalent"),
])
def test_errors_name_line_and_path(make_config, extra, expected):
    assert expected in error_of(make_config, extra)


def test_null_means_not_given(make_config):
    params = msd(make_config, "solver: time\nfrequency_hz: null").params
    assert params.frequency_hz == pytest.approx(2.5623, rel=1e-4)


def test_time_solver_without_damping_warns(make_config):
    config = load_config(make_config(BASE + "    solver: time\n    damping_ratio: 0\n"))
    assert any("damping_ratio = 0" in w for w in config.warnings)


def test_presets_list_only_what_they_set(tmp_path):
    folder = tmp_path / "mine" / "msd"
    folder.mkdir(parents=True)
    (folder / "jelly.yaml").write_text("params: {solver: time, frequency_hz: 4.0, damping_ratio: 0.2}\n")
    presets = load_presets((tmp_path / "mine",))
    assert presets[("msd", "hair")].params == {"k": 0.20, "m": 0.5, "d": 0.15}
    assert presets[("msd", "jelly")].params == {"k": 0.15, "m": 1.0, "d": 0.25, "solver": "time",
                                                "frequency_hz": 4.0, "damping_ratio": 0.2}


def test_report_shows_every_option(make_config):
    config = load_config(make_config(BASE + "    solver: time\n"))
    params = config.to_dict()["pipeline"][0]["params"]
    assert params["solver"] == "time" and params["frequency_hz"] > 0 and params["keys"] == "dense"
    assert config.to_dict()["cyclic"] is False


def test_cyclic(make_config):
    assert load_config(make_config(BASE + "cyclic: true\n")).cyclic is True
    with pytest.raises(ConfigError, match=r"shot.yaml:8 cyclic: expected true or false, got str 'yes please'"):
        load_config(make_config(BASE + "cyclic: yes please\n"))
