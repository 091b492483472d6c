"""Issue 21 (cases 6, 9, 11), the config side: every number has a range checked at load time, YAML numbers and
booleans follow YAML 1.2, a key given twice is an error, and an output template names a .blend file. Pure (no bpy).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from overlap_cli.config import PassSpec, load_config
from overlap_cli.curves import Curve, new_keys
from overlap_cli.errors import EXIT_USAGE, ConfigError, InputError, UsageError
from overlap_cli.passes import PASSES
from overlap_cli.passes.registry import FRAME_MAX, FRAME_MIN, MAX_VALUES, PassInfo, describe, number_text, param
from overlap_cli.paths import plan_batch
from overlap_cli.pipeline import check_sampling_size, run_pipeline
from overlap_cli.rotations import normalize as unit_direction

HEAD = """\
version: 1
input: shot.blend
chains:
  tail: [tail.000, tail.001]
pipeline:
"""


def config_of(make_config, text: str):
    return load_config(make_config(HEAD + text))


def error_of(make_config, text: str) -> str:
    with pytest.raises(ConfigError) as info:
        config_of(make_config, text)
    assert info.value.exit_code == EXIT_USAGE
    message = str(info.value)
    assert "\n" not in message and "shot.yaml:" in message
    return message


# --------------------------------------------------------------------------- every number has a range
def test_every_numeric_parameter_has_both_bounds():
    for info in PASSES.values():
        for p in describe(info.params):
            if p.kind in ("number", "pair"):
                assert p.low is not None and p.high is not None, f"{info.name}.{p.name} has no range"
                assert p.bounds, (info.name, p.name)


@pytest.mark.parametrize("text, expected", [
    # case 6: a delay of 1e300 frames wrote 50 keys at frame inf
    ("  - {pass: offset, base_delay: 1.0e+300}",
     "shot.yaml:6 pipeline[0].base_delay: must be between -1000 and 1000 frames (got 1e+300)"),
    ("  - {pass: offset, base_delay: -5000}", "pipeline[0].base_delay: must be between -1000 and 1000 frames"),
    # case 9: step_hz of 1e-9 (a frame_set traceback) and 1e9 (killed for memory)
    ("  - {pass: dynamics, step_hz: 1.0e-9}",
     "shot.yaml:6 pipeline[0].step_hz: must be between 1 and 10000 Hz (got 1e-09)"),
    ("  - {pass: dynamics, step_hz: 1.0e+9}", "pipeline[0].step_hz: must be between 1 and 10000 Hz (got 1000000000.0)"),
    ("  - {pass: dynamics, stiffness: 1.0e+300}", "pipeline[0].stiffness: must be between 0 and 1000 m/s (got 1e+300)"),
    ("  - {pass: dynamics, gravity: [0, 1.0e+200]}", "pipeline[0].gravity[1]: must be between 0 and 1000 m/s"),
    ("  - {pass: dynamics, wind: {strength: 1, seed: 4294967296}}",
     "pipeline[0].wind.seed: must be between 0 and 4294967295 (got 4294967296)"),
    ("  - {pass: dynamics, wind: {strength: 1.0e+300}}", "pipeline[0].wind.strength: must be between 0 and 1000 m/s"),
    ("  - {pass: dynamics, wind: {strength: 1, turbulence: 1.0e+10}}", "pipeline[0].wind.turbulence: must be between 0 and 10"),
    ("  - {pass: overshoot, strength: 1.0e+300}", "pipeline[0].strength: must be between 0 and 10 (got 1e+300)"),
    ("  - {pass: overshoot, frames: 1.0e+9}", "pipeline[0].frames: must be <= 1000 frames (got 1000000000.0); range > 0, <= 1000 frames"),
    ("  - {pass: msd, k: 1.0e+300, m: 1.0e+300}", "pipeline[0].k: must be between 0 and 1000 (got 1e+300)"),
    ("  - {pass: msd, solver: time, frequency_hz: 1.0e+12}", "pipeline[0].frequency_hz: must be <= 1000 Hz"),
    ("  - {pass: offset, base_delay: " + "9" * 400 + "}", "pipeline[0].base_delay: expected a finite number"),
])
def test_numbers_out_of_range_are_refused_with_the_range(make_config, text, expected):
    assert expected in error_of(make_config, text)


def test_a_range_open_below_says_both_ends(make_config):
    message = error_of(make_config, "  - {pass: overshoot, frames: 0}")
    assert "pipeline[0].frames: must be > 0 frames (got 0.0); range > 0, <= 1000 frames" in message


def test_colliders_have_ranges(make_config):
    text = "  - {pass: dynamics, colliders: [c]}\ncolliders:\n  c: [{bone: b, offset: [0, 1.0e+300, 0], radius: 0.1}]\n"
    assert "colliders.c[0].offset[1]: must be between -1000 and 1000 m (got 1e+300)" in error_of(make_config, text)
    text = "  - {pass: dynamics, colliders: [c]}\ncolliders:\n  c: [{bone: b, radius: 5000}]\n"
    assert "colliders.c[0].radius: must be between 0 and 1000 m (got 5000.0)" in error_of(make_config, text)


@pytest.mark.parametrize("frames, expected", [
    ("[1, 100000000]", "frame_range[1]: must be between -1048574 and 1048574 (Blender's frame limits), got 100000000"),
    ("[-2000000, 10]", "frame_range[0]: must be between -1048574 and 1048574"),
])
def test_frame_range_within_blenders_limits(make_config, frames, expected):
    assert expected in error_of(make_config, f"  - {{pass: offset}}\nframe_range: {frames}\n")


def test_the_listing_shows_the_ranges():
    bounds = {p.name: p.bounds for p in describe(PASSES["dynamics"].params)}
    assert bounds["drag"] == "0..1" and bounds["step_hz"] == "1..10000" and bounds["tolerance"] == "> 0, <= 180"


# --------------------------------------------------------------------------- case 6: gravity_dir is a direction
def test_gravity_dir_is_normalised_and_zero_is_refused(make_config):
    assert np.array_equal(unit_direction((2.0, 0.0, 0.0)), [1.0, 0.0, 0.0])
    assert np.array_equal(unit_direction((0.0, 0.0, -1.0)), [0.0, 0.0, -1.0])  # a unit vector keeps its bits
    assert np.allclose(unit_direction((1e300, 1e300, 0.0)), [math.sqrt(0.5), math.sqrt(0.5), 0.0])
    assert np.allclose(unit_direction((1e-320, 0.0, 0.0)), [1.0, 0.0, 0.0])
    assert "pipeline[0].gravity_dir: must not be the zero vector" in error_of(
        make_config, "  - {pass: dynamics, gravity_dir: [0, 0, 0]}")


# --------------------------------------------------------------------------- case 11: YAML 1.2
@pytest.mark.parametrize("spelling, value", [("1e-6", 1e-6), ("1E+3", 1000.0), (".5", 0.5), ("5.", 5.0),
                                             ("2e-3", 2e-3), ("012", 12.0), ("0x10", 16.0), ("+3", 3.0)])
def test_yaml_12_numbers(make_config, spelling, value):
    params = config_of(make_config, f"  - pass: overshoot\n    threshold: {spelling}\n").pipeline[0].params
    assert params.threshold == value and isinstance(params.threshold, float)


@pytest.mark.parametrize("word", ["yes", "no", "on", "off"])
def test_yaml_12_booleans_are_only_true_and_false(make_config, word):
    message = error_of(make_config, f"  - {{pass: offset}}\ncyclic: {word}\n")
    assert f"cyclic: expected true or false, got str '{word}' (YAML 1.2: only true and false are booleans)" in message
    assert config_of(make_config, "  - {pass: offset}\ncyclic: True\n").cyclic is True


def test_yaml_12_names_that_1_1_misread(make_config):
    """A chain named ``no`` or a bone ``on`` stays a name (YAML 1.1 made them booleans)."""
    config = load_config(make_config("chains:\n  no: [on, off]\npipeline:\n  - {pass: offset}\n"))
    assert list(config.chains) == ["no"] and config.chains["no"].bones == ("on", "off")


@pytest.mark.parametrize("text, expected", [
    ("  - pass: offset\n    base_delay: 2\n    base_delay: 3\n",
     "shot.yaml:8 pipeline[0].base_delay: duplicate key 'base_delay' (first on line 7)"),
    ("  - {pass: offset}\nchains: {a: [b]}\n", "shot.yaml:7 chains: duplicate key 'chains' (first on line 3)"),
    ("  - {pass: offset, falloff: linear, falloff: ease_in}\n",
     "shot.yaml:6 pipeline[0].falloff: duplicate key 'falloff' (first on line 6)"),
])
def test_duplicate_keys_are_an_error(make_config, text, expected):
    assert expected in error_of(make_config, text)


def test_merge_keys_may_override(make_config):
    text = ("  - <<: &base {pass: offset, base_delay: 2}\n    base_delay: 3\n"
            "  - <<: *base\n")
    offset, again = config_of(make_config, text).pipeline
    assert offset.params.base_delay == 3.0 and again.params.base_delay == 2.0


# --------------------------------------------------------------------------- case 11: output templates
@pytest.mark.parametrize("template, expected", [
    ("../{stem}.x.blend", "is not a file name: it may not name a folder"),
    ("sub/{stem}.blend", "is not a file name"),
    ("/tmp/{stem}.blend", "is not a file name"),
    ("..", "is not a file name"),
    ("{stem}", "does not give a name ending in .blend"),
    ("{name}.x", "does not give a name ending in .blend"),
])
def test_output_template_names_a_blend_file(tmp_path, template, expected):
    (tmp_path / "out").mkdir()
    with pytest.raises(UsageError) as info:
        plan_batch([tmp_path / "sh010.blend"], tmp_path / "out", template, in_place=False)
    assert expected in str(info.value) and str(info.value).startswith("--output-template:")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_good_templates_still_plan(tmp_path):
    for template, name in (("{stem}.overlap.blend", "sh010.overlap.blend"), ("{name}", "sh010.blend"),
                           ("v2_{stem}.blend", "v2_sh010.blend")):
        (plan,) = plan_batch([tmp_path / "in" / "sh010.blend"], tmp_path, template, in_place=False)
        assert plan.output == tmp_path / name


# --------------------------------------------------------------------------- case 9: numpy warnings, non-finite results
@dataclass(frozen=True)
class _Params:
    write_inf: bool = param(False, kind="bool")
    factor: float = param(1.0, low=0.0, high=1e300)


def _overflowing(spec, ctx):
    """A pass whose arithmetic overflows (as huge stiffness did): it keeps what is finite, or writes the inf."""
    for ids in ctx.selected["c"]:
        for cid in ids:
            curve = ctx.state[cid]
            values = curve.values * np.float64(1e200) * np.float64(1e200)
            if not spec.params.write_inf:
                values = np.where(np.isfinite(values), values, curve.values) * spec.params.factor
            ctx.state[cid] = curve.with_keys(new_keys(curve.times, values), recalc_handles=True)
    return {}


def _run(monkeypatch, params=_Params(), size=None):
    info = PassInfo("fake", _Params, ("location",), _overflowing, "a test pass")
    if size is not None:
        info = dataclasses.replace(info, size=size)
    monkeypatch.setitem(PASSES, "fake", info)
    curve = Curve('pose.bones["a"].location', 0, "a", "location", new_keys(np.array([1.0, 5.0]), np.array([0.0, 1.0])))
    spec = PassSpec(0, "fake", params, ("c",), ("location",), where="shot.yaml:6 pipeline[0]")
    return run_pipeline({curve.channel_id: curve}, {"c": ["a"]}, (spec,), (1, 5), lambda c, s, e: None)


def test_numpy_overflow_is_a_report_warning_not_a_stray_line(monkeypatch, recwarn):
    warnings.simplefilter("always")
    _state, (result,) = _run(monkeypatch)
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    (line,) = result.warnings
    assert line.startswith("shot.yaml:6 pipeline[0] (fake): the computation overflowed") and "overflow" in line


def test_a_non_finite_result_is_an_error_and_not_written(monkeypatch, recwarn):
    warnings.simplefilter("always")
    with pytest.raises(InputError) as info:
        _run(monkeypatch, _Params(write_inf=True))
    assert "not finite" in str(info.value) and str(info.value).startswith("shot.yaml:6 pipeline[0]:")
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


def test_a_value_float32_cannot_hold_is_an_error(monkeypatch):
    """1e39 is finite in float64 but plays as inf once Blender stores it as a float32 key."""
    with pytest.raises(InputError) as info:
        _run(monkeypatch, _Params(factor=1e39))
    assert "beyond a key's float32" in str(info.value)


def test_sizes_are_bounded_before_a_pass_runs(monkeypatch):
    with pytest.raises(InputError) as info:
        _run(monkeypatch, _Params(write_inf=True), size=lambda p, frames, seconds, channels, bones: frames * 10**9)
    assert "frame range [1, 5] (5 frames) on 1 bones is too much for fake" in str(info.value)  # not "not finite"


def test_a_range_beyond_blenders_frames_is_refused_for_a_pass_that_evaluates_every_frame(monkeypatch):
    """The action's own range (no frame_range in the config) may lie past Blender's last frame: Blender's sampling
    would stop there (a traceback), so such a pass is refused first."""
    info = PassInfo("fake", _Params, ("location",), _overflowing, "a test pass", size=lambda *args: 1)
    monkeypatch.setitem(PASSES, "fake", info)
    curve = Curve('pose.bones["a"].location', 0, "a", "location", new_keys(np.array([1.0, 5.0]), np.array([0.0, 1.0])))
    spec = PassSpec(0, "fake", _Params(), ("c",), ("location",), where="shot.yaml:6 pipeline[0]")
    with pytest.raises(InputError) as info:
        run_pipeline({curve.channel_id: curve}, {"c": ["a"]}, (spec,), (2_000_000, 2_000_100), lambda c, s, e: None)
    assert "frame range [2000000, 2000100] reaches beyond Blender's frame limits" in str(info.value)


def test_dynamics_and_msd_sizes_grow_with_the_range():
    dyn, msd = PASSES["dynamics"], PASSES["msd"]
    assert dyn.size(dyn.params(), 49, 2.0, 16, 4) < dyn.size(dyn.params(step_hz=10000.0), 49, 2.0, 16, 4)
    assert dyn.size(dyn.params(), 1_000_000, 41666.0, 16, 4) > MAX_VALUES  # 2.5 million steps
    assert 0 < msd.size(msd.params(), 250, 10.0, 500, 100) < MAX_VALUES  # a whole rig
    assert PASSES["offset"].size(PASSES["offset"].params(), 10**6, 1.0, 5, 5) == 0


def test_evaluating_a_rig_over_blenders_whole_frame_range_is_refused():
    check_sampling_size(10, (1, 250), "shot.yaml reference")  # a shot
    with pytest.raises(InputError) as info:
        check_sampling_size(500, (FRAME_MIN, FRAME_MAX), "shot.yaml reference")
    assert "(2097149 frames) on 500 curves is too much to evaluate" in str(info.value)


def _readme_range(low, high, low_open) -> str:
    """A range as the README writes it: ``0–1000``, ``> 0 and ≤ 1000``, ``−1000–1000``."""
    def num(x):
        text = number_text(x) if abs(x) < 1e5 else f"{x:.0e}".replace("e+0", "e").replace("e+", "e")
        return text.replace("-", "−")
    return f"> {num(low)} and ≤ {num(high)}" if low_open else f"{num(low)}–{num(high)}"


def test_the_readme_states_the_ranges_of_the_pass_table():
    """The README's ranges are the pass table's (passes/registry.param is the one place they are set)."""
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    paragraph = " ".join(readme.split("**Ranges.**", 1)[1].split("\n\n", 1)[0].split())
    table = {line.split("|")[1].strip(" `"): line.split("|")[3] for line in readme.splitlines()
             if line.startswith("| `") and line.count("|") >= 5}
    for name, info in PASSES.items():
        for p in describe(info.params):
            if p.kind not in ("number", "pair"):
                continue
            text = _readme_range(p.low, p.high, p.low_open)
            if name == "dynamics":
                assert text in table[p.name], (p.name, text, table[p.name])
            else:
                assert f"`{p.name}` {text}" in paragraph, (name, p.name, text)
