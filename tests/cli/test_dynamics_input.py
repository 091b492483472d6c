"""Bad input to the dynamics pass: one clear line, the documented exit code, nothing written; and its warnings."""

from __future__ import annotations

import json
import shutil

import bpy
import pytest
import scenes
import yaml
from click.testing import CliRunner

from overlap_cli.cli import cli
from overlap_cli.errors import EXIT_FAILED, EXIT_USAGE


@pytest.fixture(scope="module")
def tail_blend(tmp_path_factory):
    return scenes.build_swing_tail(tmp_path_factory.mktemp("tail") / "tail.blend", 24)


@pytest.fixture
def work(tmp_path, tail_blend):
    shutil.copy(tail_blend, tmp_path / "shot.blend")
    return tmp_path


def _config(**changes) -> dict:
    config = {
        "input": "shot.blend", "output": "out.blend",
        "chains": {"tail": list(scenes.TAIL4)},
        "colliders": {"hips": [{"bone": "body", "offset": [0, -0.12, -0.45], "radius": 0.12}]},
        "pipeline": [{"pass": "dynamics", "preset": "tail", "colliders": ["hips"]}],
    }
    pass_changes = changes.pop("pass_changes", {})
    config.update(changes)
    config["pipeline"][-1].update(pass_changes)
    return config


def run(work, config: dict):
    (work / "shot.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    before = (work / "shot.blend").read_bytes()
    result = CliRunner().invoke(cli, ["apply", str(work / "shot.yaml")], catch_exceptions=False)
    assert (work / "shot.blend").read_bytes() == before
    assert not (work / "out.blend").exists()
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1, result.output
    return result.exit_code, lines[0]


@pytest.mark.parametrize("changes, expected", [
    ({"pass_changes": {"colliders": ["hip"]}}, "pipeline[0].colliders[0]: no collider group 'hip' (did you mean 'hips'?)"),
    ({"pass_changes": {"drag": 1.5}}, "pipeline[0].drag: must be between 0 and 1 (got 1.5)"),
    ({"pass_changes": {"stiffness": [-1, 0.5]}}, "pipeline[0].stiffness[0]: must be between 0 and 1000 m/s (got -1.0)"),
    ({"pass_changes": {"step_hz": 0}}, "pipeline[0].step_hz: must be between 1 and 10000 Hz (got 0.0)"),
    ({"pass_changes": {"hit_radius": -0.01}}, "pipeline[0].hit_radius: must be between 0 and 100 m (got -0.01)"),
    ({"pass_changes": {"gravity_dir": [0, 0, 0]}}, "pipeline[0].gravity_dir: must not be the zero vector"),
    ({"pass_changes": {"wind": {"strength": 1, "gust": 2}}}, "pipeline[0].wind.gust: unknown key 'gust'"),
    ({"colliders": {"hips": [{"bone": "body", "radius": -0.1}]}}, "colliders.hips[0].radius: must be between 0 and 1000 m (got -0.1)"),
    ({"colliders": {"hips": [{"bone": "body", "offset": [0, 0, 0]}]}}, "colliders.hips[0]: missing 'radius' (m)"),
    ({"colliders": {"hips": [{"bone": "body", "normal": [0, 0, 0]}]}}, "colliders.hips[0].normal: must not be the zero vector"),
])
def test_config_errors(work, changes, expected):
    code, line = run(work, _config(**changes))
    assert code == EXIT_USAGE and expected in line and "shot.yaml:" in line, line


@pytest.mark.parametrize("changes, expected", [
    ({"colliders": {"hips": [{"bone": "bdy", "radius": 0.1}]}}, "no bone 'bdy' in armature 'Rig' (did you mean 'body'?)"),
    ({"chains": {"tail": ["tail.000", "tail.002"]}}, "bone 'tail.002' is not the child of 'tail.000'"),
    ({"colliders": {"hips": [{"bone": "tail.001", "radius": 0.1}]}}, "collider bone 'tail.001' is in a chain"),
    ({"chains": {"tail": list(scenes.TAIL4), "body": ["body"]},
      "pipeline": [{"pass": "offset", "chains": ["body"]}, {"pass": "dynamics", "chains": ["tail"]}]},
     "pipeline[0] (offset) first changes bone 'body' it depends on: put the dynamics pass before it"),
])
def test_input_errors(work, changes, expected):
    code, line = run(work, _config(**changes))
    assert code == EXIT_FAILED and expected in line, line


def test_zero_length_bone(work):
    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    bpy.data.objects["Rig"].pose.bones["tail.001"].scale = (0.0, 0.0, 0.0)
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "shot.blend"))
    code, line = run(work, _config())
    assert code == EXIT_FAILED and "bone 'tail.001' has no length in world space at frame 1" in line, line


def test_constraint_and_scale_warnings(work):
    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    rig = bpy.data.objects["Rig"]
    con = rig.pose.bones["tail.002"].constraints.new("COPY_ROTATION")
    con.name = "Look"
    con.target, con.subtarget = rig, "body"
    rig.pose.bones["tail.001"].scale = (1.0, 1.5, 1.0)
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "shot.blend"))
    (work / "shot.yaml").write_text(yaml.safe_dump(_config(report="out.json"), sort_keys=False))
    result = CliRunner().invoke(cli, ["apply", str(work / "shot.yaml"), "-q"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    warnings = json.loads((work / "out.json").read_text())["warnings"]
    assert any("bone 'tail.002': constraint 'Look' (COPY_ROTATION) overrides its rotation" in w for w in warnings)
    assert sum("'Look'" in w for w in warnings) == 1
    assert any("bone 'tail.001' is scaled (1 to 1.5)" in w and "kept rigid" in w for w in warnings), warnings
