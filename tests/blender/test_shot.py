"""A production-shaped shot (examples/shot_scene.py): library + override, NLA, two characters, missing library."""

from __future__ import annotations

import json

import bpy
import pytest
import yaml
from click.testing import CliRunner

from overlap_cli.cli import cli
from overlap_cli.errors import EXIT_FAILED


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


OVERRIDE = "Rig (override of Rig from //../lib/char.blend)"


def test_two_characters_in_one_config_each_with_its_action(shot):
    config = {"chains": {"neck": {"root": "chain.000", "armature": "Rig", "action": "Shot"},
                         "tail": {"root": "tail.000", "armature": "Fox"}},
              "pipeline": [{"pass": "offset", "base_delay": 2.0}, {"pass": "msd", "preset": "tail"}]}
    result, report = _run(shot, config)
    assert result.exit_code == 0, result.output
    assert [(a["armature"], a["action"], a["chains"]) for a in report["armatures"]] == [
        (OVERRIDE, "Shot", ["neck"]), ("Fox", "FoxWag", ["tail"])]
    assert report["armature"] == OVERRIDE and set(report["chains"]) == {"neck", "tail"}
    assert [sorted(p["chains"]) for p in report["passes"]] == [["neck", "tail"]] * 2
    assert report["totals"]["channels_changed"] == 5 + 3
    reset = shot.parent / "reset.blend"
    result = CliRunner().invoke(cli, ["reset", str(shot.parent / "out.blend"), "-o", str(reset), "--json"])
    assert result.exit_code == 0 and set(json.loads(result.output)["restored"]) == {"Shot", "FoxWag"}


def test_inspect_tells_the_override_from_its_linked_original(shot):
    result = CliRunner().invoke(cli, ["inspect", str(shot), "--json"])
    armatures = {(a["label"], a["linked"]) for a in json.loads(result.output)["armatures"]}
    assert armatures == {("Fox", False), (OVERRIDE, False), ("Rig (linked from //../lib/char.blend)", True)}


def test_a_missing_library_is_named_before_the_errors_it_causes(shot):
    (shot.parent.parent / "lib" / "char.blend").rename(shot.parent.parent / "lib" / "moved.blend")
    result, _ = _run(shot, {**RIG, "pipeline": [{"pass": "offset"}]})
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert result.exit_code == EXIT_FAILED and len(lines) == 1, result.output
    assert "library //../lib/char.blend is missing (looked for at " in lines[0]
    assert str(shot.parent.parent / "lib" / "char.blend") in lines[0]


def test_warnings_that_save_a_shot(work):
    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    rig = bpy.data.objects["Rig"]
    con = rig.pose.bones["chain.002"].constraints.new("DAMPED_TRACK")
    con.name = "Aim"
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "shot.blend"))
    config = {"armature": "Rig", "action": "Fingers", "frame_range": [1, 300],
              "chains": {"neck": {"root": "chain.000"}}, "pipeline": [{"pass": "msd", "preset": "hair"}]}
    result, report = _run(work / "shot.blend", config)
    assert result.exit_code == 0, result.output
    text = "\n".join(report["warnings"])
    assert "bone 'chain.002': constraint 'Aim' (DAMPED_TRACK) overrides its rotation" in text
    assert "frame_range [1, 300] reaches beyond the keys of action 'Fingers' (1-250)" in text
    assert "armature Rig does not play action 'Fingers' (its active action is 'HeadTurn'" in text


def test_on_the_shot_modifiers_play_once_and_edits_are_kept_and_paths_follow_the_output(shot):
    """The other numbered items on the production-shaped shot: modifiers, hand edits, relative paths."""
    bpy.ops.wm.open_mainfile(filepath=str(shot), load_ui=False)
    tip = _tip_curve()
    tip.modifiers.new("NOISE").strength = 0.2
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))
    (shot.parent.parent / "out" / "deeper").mkdir(parents=True)
    config = {**RIG, "output": "../out/deeper/sh010.blend", "pipeline": [{"pass": "msd", "preset": "hair"}]}
    result, report = _run(shot, config)
    assert result.exit_code == 0, result.output
    assert any("has F-Curve modifiers (NOISE)" in w for w in report["warnings"])
    out = shot.parent.parent / "out" / "deeper" / "sh010.blend"
    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False)
    assert [lib.filepath for lib in bpy.data.libraries] == ["//../../lib/char.blend"]  # remapped, and found
    assert not any(lib.is_missing for lib in bpy.data.libraries)
    assert [m.type for m in _tip_curve().modifiers] == ["NOISE"]
    _tip_curve().keyframe_points[10].co.y += 0.3  # an animator's edit on the processed channel
    bpy.ops.wm.save_as_mainfile(filepath=str(out))
    again = out.parent / "again.yaml"
    again.write_text(yaml.safe_dump({**RIG, "input": "sh010.blend", "output": "again.blend",
                                     "pipeline": [{"pass": "msd", "preset": "hair"}]}))
    result = CliRunner().invoke(cli, ["apply", str(again)], catch_exceptions=False)
    assert result.exit_code == EXIT_FAILED and 'pose.bones["chain.004"].rotation_euler[0]' in result.output
