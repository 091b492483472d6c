"""A production-shaped shot (examples/shot_scene.py): library + override, NLA, two characters, missing library."""

from __future__ import annotations

import json

import bpy
import pytest
import yaml
from click.testing import CliRunner

from overlap_cli.cli import cli


def _run(shot, config: dict, *args):
    path = shot.parent / "cfg.yaml"
    path.write_text(yaml.safe_dump({"input": shot.name, "output": "out.blend", "report": "out.json", **config}))
    result = CliRunner().invoke(cli, ["apply", str(path), *args], catch_exceptions=False)
    report = json.loads((shot.parent / "out.json").read_text()) if (shot.parent / "out.json").exists() else None
    return result, report


RIG = {"armature": "Rig", "action": "Shot", "chains": {"neck": {"root": "chain.000"}}}


def _strip(path):
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = next(o for o in bpy.data.objects if o.name == "Rig" and o.library is None)
    return rig, rig.animation_data.nla_tracks["Anim"].strips["Shot"]


def _tip_curve():
    action = bpy.data.actions["Shot"]
    fcurves = action.fcurves if not hasattr(action, "slots") else action.layers[0].strips[0].channelbag(
        action.slots[0]).fcurves
    return next(fc for fc in fcurves if fc.data_path == 'pose.bones["chain.004"].rotation_euler')


def test_added_frames_play_through_the_nla_strip_and_reset_puts_it_back(shot):
    _rig, _strip_ = _strip(shot)
    _tip_curve().keyframe_points[-1].co.y = 0.0  # the tip swings back on its last segment, so late frames move
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))
    result, report = _run(shot, {**RIG, "pipeline": [{"pass": "offset", "base_delay": 3.0}]})
    assert result.exit_code == 0, result.output
    assert report["nla_strips_widened"] == ["Shot (track Anim)"]
    rig, strip = _strip(shot.parent / "out.blend")
    assert (strip.action_frame_end, strip.frame_end) == (132.0, 132.0)  # the tip's last key moved 4 x 3 frames
    tip, curve = rig.pose.bones["chain.004"], _tip_curve()
    bpy.context.scene.frame_set(126)  # played through the strip: the shifted keys, not a hold at frame 120
    assert tip.rotation_euler[0] == pytest.approx(curve.evaluate(126), abs=1e-5)
    assert curve.evaluate(126) != pytest.approx(curve.evaluate(120), abs=1e-3)
    reset = shot.parent / "reset.blend"
    assert CliRunner().invoke(cli, ["reset", str(shot.parent / "out.blend"), "-o", str(reset)]).exit_code == 0
    _rig, strip = _strip(reset)
    assert (strip.action_frame_start, strip.action_frame_end, strip.frame_start, strip.frame_end) == (1, 120, 1, 120)


def test_a_clipped_strip_stays_clipped_and_says_so(shot):
    _rig, strip = _strip(shot)
    strip.action_frame_end = 100.0  # the animator uses only part of the action
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))
    result, report = _run(shot, {**RIG, "pipeline": [{"pass": "offset", "base_delay": 3.0}]})
    assert result.exit_code == 0, result.output
    assert report["nla_strips_widened"] == []
    assert any("NLA strip 'Shot' (track 'Anim' of 'Rig') plays action frames 1-100" in w for w in report["warnings"])
    _rig, strip = _strip(shot.parent / "out.blend")
    assert strip.action_frame_end == 100.0
