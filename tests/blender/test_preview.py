"""Previews on real bpy: the trail's joints are where Blender plays them (before: the input file, after: the
output), in metres; ``--preview`` never changes the .blend output; ``overlap preview`` and the batch make them."""

from __future__ import annotations

import hashlib
import json
import shutil

import bpy
import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from helpers import chain5_config, file_curves, run_overlap

from overlap_cli.blend import compat
from overlap_cli.blend.preview import processed_targets, sample_trails
from overlap_cli.cli import cli

pytest.importorskip("matplotlib")

CHAIN = [f"chain.{i:03d}" for i in range(5)]


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def played_joints(path, action_name: str, bones: list[str], frames) -> np.ndarray:
    """(frames, joints, 3) world metres, one ``frame_set`` per frame: each bone's head, then the last one's tail."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene = bpy.context.scene
    rig = bpy.data.objects["Rig"]
    action = bpy.data.actions[action_name]
    rig.animation_data.action = action
    if compat.LAYERED:
        rig.animation_data.action_slot = action.slots[0]
    out = []
    for frame in frames:
        scene.frame_set(frame)
        pbs = [rig.pose.bones[b] for b in bones]
        out.append([tuple(rig.matrix_world @ pb.head) for pb in pbs] + [tuple(rig.matrix_world @ pbs[-1].tail)])
    return np.array(out) * scene.unit_settings.scale_length


@pytest.fixture
def centimetre_shot(work):
    """chain5 (HeadTurn) with Unit Scale 0.01 (a Blender unit is a centimetre) and a config processing it."""
    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    bpy.context.scene.unit_settings.scale_length = 0.01
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "shot.blend"))
    config = work / "shot.yaml"
    config.write_text(yaml.safe_dump(chain5_config(pipeline=[{"pass": "offset", "preset": "linear"},
                                                             {"pass": "overshoot", "preset": "hard"}])))
    return config


def test_trails_are_the_joints_as_played_before_and_after(work, centimetre_shot):
    assert run("apply", centimetre_shot, "-q").exit_code == 0
    bpy.ops.wm.open_mainfile(filepath=str(work / "out.blend"), load_ui=False)
    targets = processed_targets(str(work / "out.blend"))
    assert [(t.label, t.action.name, t.frame_range) for t in targets] == [("Rig", "HeadTurn", (1, 128))]  # the offset widened it
    processed = targets[0].chains
    bones = [b for names in processed.values() for b in names]
    assert set(bones) <= set(CHAIN) and len(processed) == 1
    (trails,) = sample_trails(targets)
    frames = range(1, 129)
    np.testing.assert_allclose(trails.frames, list(frames))
    expected_after = played_joints(work / "out.blend", "HeadTurn", bones, frames)
    expected_before = played_joints(work / "shot.blend", "HeadTurn", bones, frames)
    np.testing.assert_allclose(trails.after, expected_after, atol=1e-6)
    np.testing.assert_allclose(trails.before, expected_before, atol=1e-6)
    assert trails.moved_m().max() > 0.005  # the offset moved the tip (metres: the chain is a few centimetres)
    assert trails.moved_m().max() < 1.0


def test_a_frame_step_keeps_the_last_frame(work, centimetre_shot):
    assert run("apply", centimetre_shot, "-q").exit_code == 0
    bpy.ops.wm.open_mainfile(filepath=str(work / "out.blend"), load_ui=False)
    (trails,) = sample_trails(processed_targets("out.blend"), step=25)
    assert list(trails.frames) == [1, 26, 51, 76, 101, 126, 128]


def _saved_state(path) -> tuple:
    """What the .blend at ``path`` holds, as Blender reads it: every key of every action and each action's overlap
    record. (Its bytes differ from one run to the next: a .blend stores memory addresses.)"""
    curves = file_curves(path)
    records = {a.name: json.dumps(a["overlap"].to_dict(), sort_keys=True, default=lambda v: getattr(v, "name", v))
               if "overlap" in a.keys() else None for a in bpy.data.actions}
    return curves, records


def test_preview_does_not_change_the_output(work, centimetre_shot):
    assert run("apply", centimetre_shot, "-q").exit_code == 0
    plain = _saved_state(work / "out.blend")
    result = run("apply", centimetre_shot, "--preview", work / "prev", "--json")
    assert result.exit_code == 0, result.output
    report = json.loads((work / "out.json").read_text())
    assert report == json.loads(result.output)
    # the file on disk is the one saved before the previews were made (its sha256 is taken at the save) ...
    assert hashlib.sha256((work / "out.blend").read_bytes()).hexdigest() == report["output"]["sha256"]
    # ... and holds what a run without --preview writes
    with_preview = _saved_state(work / "out.blend")
    assert with_preview[1] == plain[1] and with_preview[0].keys() == plain[0].keys()
    for key, keys in plain[0].items():
        for field, values in keys.items():
            np.testing.assert_array_equal(with_preview[0][key][field], values, err_msg=f"{key} {field}")
    (entry,) = report["previews"]
    assert entry["trail"] == str(work / "prev" / "out.Rig.trail.png")
    assert (work / "prev" / "out.Rig.trail.png").stat().st_size > 10_000
    assert entry["moved_m"]["neck"] > 0.005 and report["timings_s"]["preview"] > 0


def test_preview_command_draws_a_processed_file_and_leaves_it(work, centimetre_shot):
    assert run("apply", centimetre_shot, "-q").exit_code == 0
    before = (work / "out.blend").read_bytes()
    result = run_overlap("preview", work / "out.blend", "-o", work / "p", "--json")
    assert result.returncode == 0, result.stderr
    (entry,) = json.loads(result.stdout)["previews"]
    assert entry["armature"] == "Rig" and (work / "p" / "out.Rig.trail.png").is_file()
    assert (work / "out.blend").read_bytes() == before
    untouched = run_overlap("preview", work / "shot.blend", "-o", work / "q")
    assert untouched.returncode == 1 and untouched.stderr.count("\n") == 1
    assert "nothing to preview" in untouched.stderr and not list((work / "q").iterdir())


def test_batch_carries_the_preview_folder(tmp_path, shots):
    config, paths = shots(2)
    result = run_overlap("apply", config, *paths, "--output-dir", tmp_path / "out", "--preview", tmp_path / "prev",
                         "--json", "-j", "1")
    assert result.returncode == 0, result.stderr
    records = [json.loads(line) for line in result.stdout.splitlines()]
    for record, path in zip(records, paths):
        (entry,) = record["previews"]
        assert entry["trail"] == str(tmp_path / "prev" / f"{path.stem}.overlap.Rig.trail.png")
        assert (tmp_path / "prev" / f"{path.stem}.overlap.Rig.trail.png").is_file()
    shutil.rmtree(tmp_path / "prev")
