"""Config validation: every error is one line with file, line and YAML path."""

import dataclasses

import pytest

from overlap_cli.config import BUNDLED_PRESETS, load_config, load_presets
from overlap_cli.errors import EXIT_USAGE, ConfigError

GOOD = """\
version: 1
input: shot.blend
armature: Rig
chains:
  tail: [tail.001, tail.002, tail.003]
  spine: {root: spine, end: head, exclude: ["MCH-*"]}
pipeline:
  - pass: offset
    chains: [tail]
    falloff: ease_out
  - pass: msd
    preset: hair
    d: 0.2
"""


def error_of(make_config, text, **kwargs) -> str:
    with pytest.raises(ConfigError) as info:
        load_config(make_config(text), **kwargs)
    assert info.value.exit_code == EXIT_USAGE
    message = str(info.value)
    assert "\n" not in message
    return message


def test_good_config_resolves_presets_and_overrides(make_config):
    config = load_config(make_config(GOOD))
    offset, msd = config.pipeline
    assert offset.params.falloff == "ease_out" and offset.chains == ("tail",)
    assert msd.chains == ("tail", "spine")  # default: all chains
    assert (msd.params.k, msd.params.m, msd.params.d) == (0.20, 0.5, 0.2)  # hair, d overridden
    assert msd.channels == ("rotation_euler", "rotation_quaternion", "rotation_axis_angle")
    assert config.chains["spine"].exclude == ("MCH-*",)
    assert config.input.name == "shot.blend" and config.input.is_absolute()


def test_bad_enum_names_line_and_path(make_config):
    text = GOOD.replace("falloff: ease_out", "falloff: ease-out")
    message = error_of(make_config, text)
    assert message.endswith("shot.yaml:10 pipeline[0].falloff: 'ease-out' is not one of linear, ease_in, ease_out "
                            "(did you mean 'ease_out'?)")


def test_unknown_key_gets_suggestion(make_config):
    message = error_of(make_config, GOOD.replace("armature: Rig", "armatur: Rig"))
    assert "shot.yaml:3 armatur: unknown key 'armatur' (did you mean 'armature'?)" in message


def test_unknown_pass_parameter(make_config):
    message = error_of(make_config, GOOD.replace("d: 0.2", "dampin: 0.2"))
    assert "pipeline[1].dampin: unknown key" in message


def test_unknown_preset_suggests(make_config):
    message = error_of(make_config, GOOD.replace("preset: hair", "preset: hiar"))
    assert "shot.yaml:12 pipeline[1].preset: no msd preset 'hiar' (did you mean 'hair'?)" in message


def test_unstable_spring_shows_the_bound(make_config):
    message = error_of(make_config, GOOD.replace("d: 0.2", "d: 0.2\n    k: 5.0"))
    assert "unstable spring" in message and "4 - 2d = 3.6" in message and "pipeline[1]" in message


def test_marginal_damping_warns(make_config):
    config = load_config(make_config(GOOD.replace("d: 0.2", "d: 0.0")))
    assert any("d = 0" in w for w in config.warnings)


def test_yaml_syntax_error_has_line_and_column(make_config):
    message = error_of(make_config, GOOD.replace("tail: [tail.001,", "tail: [tail.001,,"))
    assert "shot.yaml:5:" in message and "YAML syntax error" in message


@pytest.mark.parametrize("value", ["'two'", "true", ".nan", ".inf"])
def test_wrong_types_and_non_finite_numbers(make_config, value):
    message = error_of(make_config, GOOD.replace("d: 0.2", f"d: {value}"))
    assert "pipeline[1].d:" in message


def test_empty_or_reversed_frame_range(make_config):
    message = error_of(make_config, GOOD + "frame_range: [100, 10]\n")
    assert "frame_range: empty or reversed frame range [100, 10]" in message


def test_unknown_chain_in_pass(make_config):
    message = error_of(make_config, GOOD.replace("chains: [tail]", "chains: [tial]"))
    assert "pipeline[0].chains[0]: no chain named 'tial' (did you mean 'tail'?)" in message


def test_unknown_channel(make_config):
    message = error_of(make_config, GOOD.replace("chains: [tail]", "channels: [rotation]"))
    assert "pipeline[0].channels[0]: 'rotation' is not one of" in message


def test_missing_config_file(tmp_path):
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path / "nope.yaml")


def test_bundled_presets_are_the_papers():
    presets = {(p, n): v.params for (p, n), v in load_presets().items()}
    assert presets[("overshoot", "soft")] | {} == {"strength": 0.08, "frames": 4.0, "decay": 0.30, "threshold": 1e-6}
    assert presets[("overshoot", "medium")]["strength"] == 0.15 and presets[("overshoot", "medium")]["frames"] == 3
    assert presets[("overshoot", "hard")] == {"strength": 0.35, "frames": 2.0, "decay": 0.80, "threshold": 1e-6}
    assert presets[("msd", "hair")] == {"k": 0.20, "m": 0.5, "d": 0.15}
    assert presets[("msd", "cloth")] == {"k": 0.12, "m": 1.5, "d": 0.30}
    assert presets[("msd", "tail")] == {"k": 0.15, "m": 1.0, "d": 0.25}
    assert presets[("msd", "body")] == {"k": 0.08, "m": 2.5, "d": 0.40}
    for falloff in ("linear", "ease_in", "ease_out"):
        assert presets[("offset", falloff)]["falloff"] == falloff
    assert all(v.source.parent.parent == BUNDLED_PRESETS for v in load_presets().values())


def test_user_presets_override_and_extend(make_config, tmp_path):
    folder = tmp_path / "mine" / "msd"
    folder.mkdir(parents=True)
    (folder / "hair.yaml").write_text("pass: msd\nparams: {k: 0.1, m: 1.0, d: 0.5}\n")
    (folder / "jelly.yaml").write_text("params: {k: 0.3, m: 1.0, d: 0.1}\n")
    presets = load_presets((tmp_path / "mine",))
    assert presets[("msd", "hair")].params["k"] == 0.1
    assert presets[("msd", "jelly")].source == folder / "jelly.yaml"
    config = load_config(make_config(GOOD), preset_dirs=(tmp_path / "mine",))
    assert config.pipeline[1].params.k == 0.1


def test_unstable_user_preset_is_refused(tmp_path):
    folder = tmp_path / "mine" / "msd"
    folder.mkdir(parents=True)
    (folder / "wild.yaml").write_text("params: {k: 3.0, m: 1.0, d: 0.9}\n")
    with pytest.raises(ConfigError, match=r"wild.yaml:1 params: unstable spring"):
        load_presets((tmp_path / "mine",))


def test_pass_without_name(make_config):
    message = error_of(make_config, GOOD.replace("  - pass: offset\n    chains: [tail]\n", "  - chains: [tail]\n"))
    assert "pipeline[0]: missing 'pass': one of offset, overshoot, msd" in message


@pytest.mark.parametrize("value", ["true", "1.0", "2", "'1'"])
def test_version_must_be_the_integer_1(make_config, value):
    # YAML true and 1.0 compare equal to 1 in Python: they are still not version 1
    message = error_of(make_config, GOOD.replace("version: 1", f"version: {value}"))
    assert "shot.yaml:1 version: this overlap reads config version 1" in message


OVERSHOOT = GOOD.replace("  - pass: msd\n    preset: hair\n    d: 0.2\n", "  - pass: overshoot\n    preset: soft\n")


def test_overshoot_defaults_load(make_config):
    assert load_config(make_config(OVERSHOOT)).pipeline[1].params.frames == 4.0


@pytest.mark.parametrize("setting, message", [
    ("decay: 1.5", "pipeline[1].decay: must be between 0 and 1 (got 1.5)"),
    ("decay: -0.1", "pipeline[1].decay: must be between 0 and 1 (got -0.1)"),
    ("frames: 0", "pipeline[1].frames: must be > 0 frames (got 0.0)"),
    ("frames: -2", "pipeline[1].frames: must be > 0 frames (got -2.0)"),
])
def test_overshoot_decay_and_frames_ranges(make_config, setting, message):
    text = OVERSHOOT.replace("preset: soft\n", f"preset: soft\n    {setting}\n")
    assert f"shot.yaml:13 {message}" in error_of(make_config, text)


def test_a_config_given_as_data_is_the_config_of_that_file(make_config, tmp_path):
    """``config_from_mapping`` (the panel's way in) checks data as ``load_config`` checks the file holding it:
    the same config (digest, chains, paths relative to the base), and the same refusals, named by ``name``."""
    import yaml

    from overlap_cli.config import config_from_mapping

    data = yaml.safe_load(GOOD)
    from_file = load_config(make_config(GOOD))
    from_data = config_from_mapping(data, name="the panel", base=tmp_path)
    assert from_data.digest() == from_file.digest()
    as_written = {n: dataclasses.replace(c, where="") for n, c in from_file.chains.items()}
    assert {n: dataclasses.replace(c, where="") for n, c in from_data.chains.items()} == as_written
    assert from_data.chains["tail"].where == "the panel chains.tail"
    assert from_data.input == from_file.input == (tmp_path / "shot.blend").resolve()
    assert str(from_data.path) == "the panel"
    data["pipeline"][1]["d"] = (0.2, 0.3)  # a tuple reads as a YAML sequence: refused as the file's list is
    with pytest.raises(ConfigError) as info:
        config_from_mapping(data, name="the panel", base=tmp_path)
    assert str(info.value).startswith("the panel pipeline[1].d: ")
    data["pipeline"][1]["d"] = 0.2
    data["pipeline"][1]["stifness"] = 3
    with pytest.raises(ConfigError) as info:
        config_from_mapping(data, name="the panel", base=tmp_path)
    assert "the panel pipeline[1].stifness: unknown key" in str(info.value)
