"""Issue 21 cases 6, 9, 11 end to end (real bpy): extreme or mistyped values give one line and the documented exit
code before anything is opened or written; a direction is normalised; YAML 1.2 numbers are read as numbers."""

from __future__ import annotations

import shutil

import pytest
import scenes
import yaml
from click.testing import CliRunner
from helpers import chain5_config, file_curves, run_overlap

from overlap_cli.cli import cli
from overlap_cli.errors import EXIT_FAILED, EXIT_OK, EXIT_USAGE


@pytest.fixture(scope="module")
def tail_blend(tmp_path_factory):
    return scenes.build_swing_tail(tmp_path_factory.mktemp("tail") / "tail.blend", 24)


@pytest.fixture
def tail(tmp_path, tail_blend):
    shutil.copy(tail_blend, tmp_path / "shot.blend")
    return tmp_path


def _tail_config(**pass_changes) -> dict:
    return {"input": "shot.blend", "output": "out.blend", "chains": {"tail": list(scenes.TAIL4)},
            "pipeline": [{"pass": "dynamics", "preset": "tail", **pass_changes}]}


def refused(work, config, code=EXIT_USAGE) -> str:
    """Apply ``config`` (a dict, or YAML text as a user types it): one line, ``code``, input untouched, nothing written."""
    path = work / "shot.yaml"
    path.write_text(config if isinstance(config, str) else yaml.safe_dump(config, sort_keys=False))
    before = (work / "shot.blend").read_bytes()
    listing = sorted(p.name for p in work.rglob("*"))
    result = CliRunner().invoke(cli, ["apply", str(path)], catch_exceptions=False)
    assert (work / "shot.blend").read_bytes() == before
    assert sorted(p.name for p in work.rglob("*")) == listing  # no output, report or temporary file
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert result.exit_code == code and len(lines) == 1, result.output
    assert "Traceback" not in result.output
    return lines[0]


@pytest.mark.parametrize("changes, expected", [
    ({"frame_range": [1, 100000000]}, "frame_range[1]: must be between -1048574 and 1048574"),
    ({"pipeline": [{"pass": "offset", "base_delay": 1.0e300}]},
     "pipeline[0].base_delay: must be between -1000 and 1000 frames (got 1e+300)"),
])
def test_chain5_extremes_are_config_errors(work, changes, expected):
    config = chain5_config(**changes)
    line = refused(work, config)
    assert expected in line and "shot.yaml:" in line, line


@pytest.mark.parametrize("changes, expected", [
    ({"step_hz": 1.0e-9}, "pipeline[0].step_hz: must be between 1 and 10000 Hz (got 1e-09)"),
    ({"step_hz": 1.0e9}, "pipeline[0].step_hz: must be between 1 and 10000 Hz (got 1000000000.0)"),
    ({"wind": {"strength": 1.0, "seed": 2**32}}, "pipeline[0].wind.seed: must be between 0 and 4294967295"),
    ({"stiffness": 1.0e300}, "pipeline[0].stiffness: must be between 0 and 1000 m/s (got 1e+300)"),
    ({"gravity": 1.0e300}, "pipeline[0].gravity: must be between 0 and 1000 m/s (got 1e+300)"),
])
def test_dynamics_extremes_are_config_errors(tail, changes, expected):
    line = refused(tail, _tail_config(**changes))
    assert expected in line and "shot.yaml:" in line, line


def test_a_frame_range_too_long_to_hold_is_refused_before_it_is_simulated(tail):
    """2.5 million steps of 4 bones: refused at once (exit 1, nothing written), not killed for memory."""
    (tail / "shot.yaml").write_text(yaml.safe_dump({**_tail_config(), "frame_range": [1, 1_000_000]}))
    before = (tail / "shot.blend").read_bytes()
    result = run_overlap("apply", tail / "shot.yaml", timeout=120)
    assert result.returncode == EXIT_FAILED, result.stderr
    (line,) = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert "frame range [1, 1000000] (1000000 frames) on 4 bones is too much for dynamics" in line
    assert "shot.yaml:" in line and "lower step_hz" in line
    assert (tail / "shot.blend").read_bytes() == before and not (tail / "out.blend").exists()


def test_extreme_but_valid_dynamics_print_no_numpy_warnings(tail):
    config = _tail_config(stiffness=1000.0, gravity=1000.0, step_hz=1000.0,
                          wind={"strength": 1000.0, "turbulence": 10.0, "seed": 2**32 - 1})
    (tail / "shot.yaml").write_text(yaml.safe_dump(config))
    result = run_overlap("apply", tail / "shot.yaml", "-q", timeout=300)
    assert result.returncode == EXIT_OK, result.stderr
    assert "RuntimeWarning" not in result.stderr and "Warning:" not in result.stderr, result.stderr


def test_gravity_dir_is_a_direction(tail):
    """``gravity_dir: [2, 0, 0]`` is the same gravity as ``[1, 0, 0]`` (normalised, as VRMC_springBone does)."""
    keys = {}
    for direction in ([1, 0, 0], [2, 0, 0]):
        (tail / "shot.yaml").write_text(yaml.safe_dump(_tail_config(gravity=0.5, gravity_dir=direction)))
        result = CliRunner().invoke(cli, ["apply", str(tail / "shot.yaml"), "-q"], catch_exceptions=False)
        assert result.exit_code == EXIT_OK, result.output
        keys[direction[0]] = file_curves(tail / "out.blend")
    assert keys[1].keys() == keys[2].keys()
    for channel in keys[1]:
        for name, value in keys[1][channel].items():
            assert (value == keys[2][channel][name]).all(), (channel, name)


README_SPELLING = """\
input: shot.blend
output: out.blend
armature: Rig
action: HeadTurn
chains: {neck: {root: chain.000}}
pipeline:
  - pass: overshoot
    preset: hard
    threshold: 1e-6
"""


def test_the_readmes_own_spelling_of_a_number_is_a_number(work):
    (work / "shot.yaml").write_text(README_SPELLING)
    result = CliRunner().invoke(cli, ["apply", str(work / "shot.yaml"), "--json"], catch_exceptions=False)
    assert result.exit_code == EXIT_OK, result.output
    assert (work / "out.blend").is_file()


def test_a_duplicate_key_is_a_config_error(work):
    line = refused(work, README_SPELLING.replace("    threshold: 1e-6\n", "    frames: 2\n    frames: 4\n"))
    assert "shot.yaml:10 pipeline[0].frames: duplicate key 'frames' (first on line 9)" in line, line


@pytest.mark.parametrize("template, expected", [
    ("../{stem}.x.blend", "is not a file name"),
    ("{stem}", "does not give a name ending in .blend"),
])
def test_output_template_stays_in_the_output_dir(shots, tmp_path, template, expected):
    config, (shot,) = shots(1)
    out = tmp_path / "out"
    listing = sorted(p.name for p in tmp_path.rglob("*"))
    result = run_overlap("apply", config, shot, "--output-dir", out, "--output-template", template)
    assert result.returncode == EXIT_USAGE, result.stderr
    (line,) = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert line.startswith("overlap: error: --output-template:") and expected in line, line
    assert sorted(p.name for p in tmp_path.rglob("*")) == listing and not out.exists()


def test_eval_frame_range_beyond_blenders_limits_is_a_usage_error(work):
    result = CliRunner().invoke(cli, ["eval", str(work / "shot.blend"), "--reference-action", "HeadTurn_ref",
                                      "--action", "HeadTurn", "--frame-range", "1", "100000000"],
                                catch_exceptions=False)
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert result.exit_code == EXIT_USAGE and len(lines) == 1, result.output
    assert "--frame-range: frame range [1, 100000000] reaches beyond Blender's frame limits" in lines[0]


@pytest.mark.parametrize("pass_", ["msd", "offset"])
def test_a_pass_on_keys_past_blenders_last_frame_is_refused(work, pass_):
    """Keys at frame 2,000,001+ (Blender's action range is then clamped to [2000001, 1048574]): Blender cannot play
    them, so the run stops with one line: msd ended in a traceback, offset reported the reversed range."""
    import bpy

    from overlap_cli.blend import compat

    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    action = bpy.data.actions["HeadTurn"]
    for fc in compat.action_fcurves(action, action.slots[0] if compat.LAYERED else None):
        for key in fc.keyframe_points:
            key.co.x += 2e6
            key.handle_left.x += 2e6
            key.handle_right.x += 2e6
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "shot.blend"))
    preset = {"msd": "hair", "offset": "linear"}[pass_]
    line = refused(work, chain5_config(pipeline=[{"pass": pass_, "preset": preset}]), code=EXIT_FAILED)
    assert "action 'HeadTurn' is keyed from frame 2000001, past Blender's last frame (1048574)" in line, line
