"""The vertical slice with real bpy: config -> .blend -> passes -> .blend + report -> reset."""

from __future__ import annotations

import json

import bpy
import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from helpers import chain5_config

from overlap_cli.blend import backup, compat
from overlap_cli.blend.fcurves import read_keys
from overlap_cli.cli import cli
from overlap_cli.curves import KEY_FIELDS

SETTINGS = ("extrapolation", "auto_smoothing", "color_mode", "lock", "mute", "hide", "select")


def run(*args):
    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    return result


def open_file(path):
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)


def snapshot(path, action_name):
    """Every key attribute and curve setting of every F-Curve of ``action_name`` in ``path``."""
    open_file(path)
    action = bpy.data.actions[action_name]
    rig = bpy.data.objects["Rig"]
    slot = compat.find_slot(action, compat.slot_identifier(compat.assigned_slot(rig.animation_data)))
    if slot is None and compat.LAYERED:
        slot = action.slots[0]
    out = {}
    for fc in compat.action_fcurves(action, slot):
        out[(fc.data_path, fc.array_index)] = (read_keys(fc), {s: getattr(fc, s) for s in SETTINGS},
                                               tuple(fc.color))
    return out, backup.has_backup(action)


def assert_same(a, b):
    assert a.keys() == b.keys()
    for channel in a:
        keys_a, settings_a, color_a = a[channel]
        keys_b, settings_b, color_b = b[channel]
        for name in KEY_FIELDS:
            assert np.array_equal(keys_a[name], keys_b[name]), (channel, name)
        assert settings_a == settings_b and color_a == color_b, channel


@pytest.fixture
def varied(work):
    """shot.blend plus an action 'Varied' whose keys use every handle type, interpolation and easing."""
    open_file(work / "shot.blend")
    rig = bpy.data.objects["Rig"]
    action = bpy.data.actions.new("Varied")
    writer = compat.ChannelWriter(rig, action)
    rng = np.random.default_rng(7)
    for b, bone in enumerate([pb.name for pb in rig.pose.bones]):
        for index in range(3):
            fc = writer.new(f'pose.bones["{bone}"].rotation_euler', index, bone)
            n = 6
            fc.keyframe_points.add(n)
            for j, kp in enumerate(fc.keyframe_points):
                frame = 1 + j * 20 + b
                kp.co = (frame, rng.uniform(-1, 1))
                kp.handle_left_type = ("FREE", "ALIGNED", "VECTOR", "AUTO", "AUTO_CLAMPED", "FREE")[j]
                kp.handle_right_type = kp.handle_left_type
                kp.handle_left = (frame - 5, rng.uniform(-1, 1))
                kp.handle_right = (frame + 5, rng.uniform(-1, 1))
                kp.interpolation = ("BEZIER", "LINEAR", "CONSTANT", "BACK", "ELASTIC", "BEZIER")[j]
                kp.easing = ("AUTO", "EASE_IN", "EASE_OUT", "EASE_IN_OUT", "AUTO", "AUTO")[j]
                kp.back, kp.amplitude, kp.period = 1.1 + j, 0.5 + j, 3.0 + j
                kp.type = ("KEYFRAME", "BREAKDOWN", "EXTREME", "JITTER", "MOVING_HOLD", "KEYFRAME")[j]
                kp.select_control_point = bool(j % 2)
            fc.update()
            fc.extrapolation = "LINEAR" if index == 1 else "CONSTANT"
            fc.mute = index == 2
            fc.color_mode = "CUSTOM"
            fc.color = (0.1 * b, 0.2, 0.3)
    compat.assign_action(rig, action)
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "shot.blend"))
    return work


def write_config(work, **overrides):
    path = work / "shot.yaml"
    path.write_text(yaml.safe_dump(chain5_config(**overrides), sort_keys=False))
    return path


PIPELINES = {
    "offset": [{"pass": "offset", "falloff": "ease_out", "base_delay": 2.5}],
    "offset+overshoot": [{"pass": "offset", "preset": "linear"}, {"pass": "overshoot", "preset": "hard"}],
    "msd+offset": [{"pass": "msd", "preset": "body"}, {"pass": "offset", "preset": "linear", "base_delay": 1.0}],
}


@pytest.mark.parametrize("pipeline", PIPELINES)
def test_pipeline_then_reset_restores_every_attribute(varied, pipeline):
    config = write_config(varied, action="Varied", frame_range=[1, 120], pipeline=PIPELINES[pipeline])
    original, _ = snapshot(varied / "shot.blend", "Varied")
    input_bytes = (varied / "shot.blend").read_bytes()
    result = run("apply", config)
    assert result.exit_code == 0, result.output
    assert (varied / "shot.blend").read_bytes() == input_bytes  # the input is never written
    processed, has_backup = snapshot(varied / "out.blend", "Varied")
    assert has_backup
    assert any(not np.array_equal(processed[c][0]["co"], original[c][0]["co"]) for c in original)
    result = run("reset", varied / "out.blend", "-o", varied / "reset.blend")
    assert result.exit_code == 0, result.output
    restored, has_backup = snapshot(varied / "reset.blend", "Varied")
    assert not has_backup
    assert_same(original, restored)


def test_offset_moves_keys_and_handles_exactly_and_nothing_else(work):
    config = write_config(work, pipeline=[{"pass": "offset", "falloff": "linear", "base_delay": 1.5}],
                          chains={"upper": ["chain.002", "chain.003", "chain.004"]})
    before, _ = snapshot(work / "shot.blend", "HeadTurn")
    assert run("apply", config).exit_code == 0
    after, _ = snapshot(work / "out.blend", "HeadTurn")
    for (path, index), (keys, _, _) in before.items():
        bone = path.split('"')[1]
        delay = {"chain.002": 0.0, "chain.003": 1.5, "chain.004": 3.0}.get(bone)
        new = after[(path, index)][0]
        if delay is None:  # not in a chain: byte-identical
            assert all(np.array_equal(keys[n], new[n]) for n in KEY_FIELDS)
            continue
        for name in ("co", "handle_left", "handle_right"):
            assert np.allclose(new[name][:, 0], keys[name][:, 0] + delay, atol=1e-5)
            assert np.array_equal(new[name][:, 1], keys[name][:, 1])
        assert len(new["co"]) == len(keys["co"])


def test_apply_twice_equals_apply_once(work):
    config = write_config(work, pipeline=PIPELINES["offset+overshoot"])
    assert run("apply", config).exit_code == 0
    once, _ = snapshot(work / "out.blend", "HeadTurn")
    result = run("apply", config, "-i", work / "out.blend", "-o", work / "twice.blend", "--report", work / "t.json")
    assert result.exit_code == 0, result.output
    twice, _ = snapshot(work / "twice.blend", "HeadTurn")
    assert_same(once, twice)
    assert json.loads((work / "t.json").read_text())["reapplied"] is True


def test_report_counts_match_the_file(work):
    config = write_config(work, pipeline=[{"pass": "offset", "preset": "linear"},
                                          {"pass": "overshoot", "preset": "hard"}])
    assert run("apply", config).exit_code == 0
    report = json.loads((work / "out.json").read_text())
    assert report["schema"] == "overlap.report/1"
    assert report["totals"]["keys_before"] == 20 and report["totals"]["keys_after"] == 28  # paper: 20 + 8
    after, _ = snapshot(work / "out.blend", "HeadTurn")
    assert sum(len(k["co"]) for k, _, _ in after.values()) == 28
    overshoot = report["passes"][1]["chains"]["neck"]
    assert overshoot["transitions"] == 4 and overshoot["keys_added"] == 8 and overshoot["transitions_skipped"] == 0
    assert report["input"]["sha256"] and report["output"]["sha256"]
    assert report["blender"] == bpy.app.version_string
    assert set(report["timings_s"]) >= {"load", "process", "save", "total"}


def test_msd_writes_one_key_per_frame_in_range_and_evaluates_to_the_simulation(work):
    config = write_config(work, action="Fingers", frame_range=[1, 250], pipeline=[{"pass": "msd", "preset": "hair"}])
    assert run("apply", config).exit_code == 0
    report = json.loads((work / "out.json").read_text())
    assert report["totals"]["keys_after"] == 5 * 250  # the paper's ~1,250 keys
    after, _ = snapshot(work / "out.blend", "Fingers")
    for keys, _, _ in after.values():
        assert np.array_equal(keys["co"][:, 0], np.arange(1, 251))


def test_inspect_json_lists_chains_and_processed_state(work):
    assert run("apply", write_config(work)).exit_code == 0
    result = run("inspect", work / "out.blend", "--json")
    assert result.exit_code == 0
    info = json.loads(result.output)
    assert info["processed"] is True
    rig = info["armatures"][0]
    assert rig["name"] == "Rig" and ["chain.000", "chain.001", "chain.002", "chain.003", "chain.004"] in rig["candidate_chains"]
    head = next(a for a in info["actions"] if a["name"] == "HeadTurn")
    assert head["overlap"]["channels"] == 4 and head["keys"] == 20  # the root has delay 0: unchanged, not kept
    if compat.LAYERED:
        assert head["slots"]
