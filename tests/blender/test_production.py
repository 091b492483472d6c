"""Follow-through that holds up in production, checked in real Blender files: loops and real mocap."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import bpy
import numpy as np
import yaml
from click.testing import CliRunner

from overlap_cli.blend import compat
from overlap_cli.cli import cli

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def action_fcurves(name):
    action = bpy.data.actions[name]
    return compat.action_fcurves(action, action.slots[0] if compat.LAYERED else None)


def test_walk_loop_stays_seamless_through_offset_and_spring(work):
    config = yaml.safe_load((EXAMPLES / "issue6" / "walk_loop_msd.yaml").read_text())
    config.update(input="shot.blend", output="out.blend", report="out.json")
    (work / "loop.yaml").write_text(yaml.safe_dump(config))
    result = CliRunner().invoke(cli, ["apply", str(work / "loop.yaml")], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    report = json.loads((work / "out.json").read_text())
    assert report["passes"][1]["chains"]["arm"]["seam_error"]["value"] <= 1e-4
    bpy.ops.wm.open_mainfile(filepath=str(work / "out.blend"), load_ui=False)
    for fc in action_fcurves("WalkLoop"):
        assert fc.modifiers[0].type == "CYCLES"  # the loop is kept
        # played back by Blender: the value and the slope across the seam equal those inside the loop
        v = np.array([fc.evaluate(f) for f in (0, 1, 2, 24, 25, 26)])
        assert abs(v[4] - v[1]) <= 1e-4  # frame 25 is frame 1
        assert abs((v[5] - v[4]) - (v[2] - v[1])) <= 1e-4
        assert abs((v[1] - v[0]) - (v[4] - v[3])) <= 1e-4


def test_real_mocap_keeps_rotation_modes_and_never_jumps(tmp_path, mocap_blend):
    shutil.copy(mocap_blend, tmp_path / "mocap.blend")
    config = yaml.safe_load((EXAMPLES / "mocap_arm_time.yaml").read_text())
    config.update(input="mocap.blend", output="out.blend", report="out.json")
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(config))
    bpy.ops.wm.open_mainfile(filepath=str(mocap_blend), load_ui=False)
    modes = {pb.name: pb.rotation_mode for pb in bpy.data.objects["Mocap"].pose.bones}

    def steps(path):
        bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
        out = {}
        for fc in action_fcurves("Hop"):
            if "rotation_euler" in fc.data_path:
                co = np.empty(len(fc.keyframe_points) * 2)
                fc.keyframe_points.foreach_get("co", co)
                out[(fc.data_path, fc.array_index)] = np.abs(np.diff(np.unwrap(co[1::2]))).max()
        return out

    before = steps(mocap_blend)
    result = CliRunner().invoke(cli, ["apply", str(tmp_path / "m.yaml")], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "out.json").read_text())
    assert abs(report["fps"] - 120) < 0.01 and not any("24 fps" in w for w in report["warnings"])  # time solver: no warning
    after = steps(tmp_path / "out.blend")
    assert {pb.name: pb.rotation_mode for pb in bpy.data.objects["Mocap"].pose.bones} == modes
    for channel, step in after.items():
        assert step <= before[channel] + 1e-3, channel  # smoothing never adds a jump, let alone 2 pi
    processed = set(config["chains"]["arm_L"]) | {"lowerback", "Chest", "Chest2", "lowerneck", "Neck", "Head"}
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "out.blend"), load_ui=False)
    for fc in action_fcurves("Hop"):
        if "rotation_euler" in fc.data_path and fc.data_path.split('"')[1] in processed:
            values = np.array([fc.evaluate(f) for f in range(1, 1103, 7)])
            assert np.abs(np.diff(values)).max() < np.pi  # played back: no flip between samples 7 frames apart
