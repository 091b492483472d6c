"""Previews on real bpy: the trail's joints are where Blender plays them (before: the input file, after: the
output), in metres; ``--preview`` never changes the .blend output; ``overlap preview`` and the batch make them."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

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


def played_joints(path, action_name: str, bones: list[str], frames, armature: str = "Rig") -> np.ndarray:
    """(frames, joints, 3) world metres, one ``frame_set`` per frame: each bone's head, then the last one's tail."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene = bpy.context.scene
    rig = bpy.data.objects[armature]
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


def test_dynamics_trails_on_an_action_that_is_not_the_active_one(tmp_path, fox_untailed_blend):
    """The Fox (Unit Scale 0.01) plays 'Survey'; dynamics processed 'Run', creating the tail's rotation channels:
    before is the input as it plays, the tail riding on the hips."""
    shutil.copy(fox_untailed_blend, tmp_path / "fox.blend")
    config = tmp_path / "fox.yaml"
    config.write_text(yaml.safe_dump({"version": 1, "input": "fox.blend", "output": "out.blend", "report": "out.json",
                                      "armature": "root", "action": "Run",
                                      "chains": {"tail": {"root": "b_Tail01_012"}},
                                      "pipeline": [{"pass": "dynamics", "preset": "tail", "cyclic": True}]}))
    assert run("apply", config, "-q").exit_code == 0
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "out.blend"), load_ui=False)
    assert bpy.data.objects["root"].animation_data.action.name != "Run"
    targets = processed_targets("out.blend")
    assert [(t.label, t.action.name) for t in targets] == [("root", "Run")]
    bones = [b for names in targets[0].chains.values() for b in names]
    assert bones == ["b_Tail01_012", "b_Tail02_013", "b_Tail03_014"]
    (trails,) = sample_trails(targets)
    frames = [int(f) for f in trails.frames]
    np.testing.assert_allclose(trails.before, played_joints(tmp_path / "fox.blend", "Run", bones, frames, "root"),
                               atol=1e-6)
    np.testing.assert_allclose(trails.after, played_joints(tmp_path / "out.blend", "Run", bones, frames, "root"),
                               atol=1e-6)
    assert 0.05 < trails.moved_m()[-1] < 1.0  # the tip swings by centimetres (metres, not the file's units)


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
    result = run("apply", centimetre_shot, "--preview", work / "prev", "--preview-frames", "3", "--preview-size",
                 "32x18", "--json")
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
    result = run_overlap("preview", work / "out.blend", "-o", work / "p", "--frames", "0", "--json")
    assert result.returncode == 0, result.stderr
    (entry,) = json.loads(result.stdout)["previews"]
    assert entry["armature"] == "Rig" and (work / "p" / "out.Rig.trail.png").is_file() and entry["video"] is None
    assert (work / "out.blend").read_bytes() == before
    untouched = run_overlap("preview", work / "shot.blend", "-o", work / "q", "--frames", "0")
    assert untouched.returncode == 1 and untouched.stderr.count("\n") == 1
    assert "nothing to preview" in untouched.stderr and not list((work / "q").iterdir())


def test_batch_carries_the_preview_folder(tmp_path, shots):
    config, paths = shots(2)
    result = run_overlap("apply", config, *paths, "--output-dir", tmp_path / "out", "--preview", tmp_path / "prev",
                         "--preview-frames", "2", "--preview-size", "32x18", "--json", "-j", "1")
    assert result.returncode == 0, result.stderr
    records = [json.loads(line) for line in result.stdout.splitlines()]
    for record, path in zip(records, paths):
        (entry,) = record["previews"]
        assert entry["trail"] == str(tmp_path / "prev" / f"{path.stem}.overlap.Rig.trail.png")
        assert (tmp_path / "prev" / f"{path.stem}.overlap.Rig.trail.png").is_file()
        assert entry["video"] == str(tmp_path / "prev" / f"{path.stem}.overlap.Rig.preview.mp4")
        assert (tmp_path / "prev" / f"{path.stem}.overlap.Rig.preview.mp4").stat().st_size > 0
    shutil.rmtree(tmp_path / "prev")


def decoded_frames(movie) -> np.ndarray:
    """(frames, height, width, rgb) of an MP4, decoded by Blender's own FFmpeg (a movie strip rendered frame by
    frame), in a new empty file."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    editor = scene.sequence_editor_create()
    strips = editor.strips if hasattr(editor, "strips") else editor.sequences
    strip = strips.new_movie("movie", str(movie), 1, 1, fit_method="ORIGINAL")
    scene.render.resolution_x, scene.render.resolution_y = strip.elements[0].orig_width, strip.elements[0].orig_height
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    from matplotlib.image import imread

    out = []
    length = strip.duration if hasattr(strip, "duration") else strip.frame_duration  # (5.x renamed it)
    for frame in range(1, length + 1):
        scene.frame_set(frame)
        scene.render.filepath = str(movie.with_name(f"decoded_{frame}.png"))
        bpy.ops.render.render(write_still=True)
        out.append(imread(scene.render.filepath)[..., :3])
    return np.array(out)


def test_the_animated_preview_shows_before_and_after_side_by_side(work, centimetre_shot):
    result = run("apply", centimetre_shot, "--preview", work / "prev", "--preview-frames", "6",
                 "--preview-size", "160x90", "--json")
    assert result.exit_code == 0, result.output
    (entry,) = json.loads(result.output)["previews"]
    assert entry["video"] == str(work / "prev" / "out.Rig.preview.mp4")
    assert not [p for p in (work / "prev").iterdir() if p.name.startswith(".")]  # its frames were removed
    bpy.ops.wm.open_mainfile(filepath=str(work / "out.blend"), load_ui=False)
    assert [o.name for o in bpy.data.objects] == ["Rig"] and len(bpy.data.scenes) == 1  # nothing temporary saved
    (trails,) = sample_trails(processed_targets("out.blend"), step=22)  # 128 frames, at most 6 rendered: step 22
    assert list(trails.frames) == [1, 23, 45, 67, 89, 111, 128]
    frames = decoded_frames(Path(entry["video"]))
    assert frames.shape == (7, 90, 320, 3)
    picture = frames[:, 20:, :]  # below the stamp's "before"/"after" note; the frame numbers are the same
    before, after = picture[:, :, :160], picture[:, :, 160:]
    changed = np.linalg.norm(trails.after - trails.before, axis=2).max(axis=1)  # per frame, metres

    def share_differing(a, b):  # the share of pixels that differ visibly (H.264 blurs edges a little)
        return (np.abs(a - b).max(axis=-1) > 0.2).mean()

    assert share_differing(after[0], after[-2]) > 0.01  # the chain moves
    for moved, b, a in zip(changed, before, after):
        if moved == 0:
            assert share_differing(b, a) < 0.001  # the same picture
        elif moved > 0.001:  # a millimetre: the 160-pixel picture spans a few centimetres
            assert share_differing(b, a) > 0.003
    assert (changed == 0).any() and (changed > 0.01).any()


def test_the_files_camera_or_a_clear_error_before_anything_is_written(work, centimetre_shot):
    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    camera = bpy.data.objects.new("ShotCam", bpy.data.cameras.new("ShotCam"))
    bpy.context.scene.collection.objects.link(camera)
    camera.location, camera.rotation_euler = (3.0, 0.0, 0.0), (np.pi / 2, 0.0, np.pi / 2)
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "shot.blend"))
    missing = run_overlap("apply", centimetre_shot, "--preview", work / "prev", "--preview-camera", "ShotCma")
    assert missing.returncode == 1 and missing.stderr.count("\n") == 1
    assert "no camera 'ShotCma' in the file (did you mean 'ShotCam'?)" in missing.stderr
    assert not (work / "out.blend").exists() and not (work / "out.json").exists()
    result = run("apply", centimetre_shot, "--preview", work / "prev", "--preview-camera", "ShotCam",
                 "--preview-frames", "2", "--preview-size", "32x18", "--json")
    assert result.exit_code == 0, result.output
    (entry,) = json.loads(result.output)["previews"]
    assert Path(entry["video"]).stat().st_size > 0
    bpy.ops.wm.open_mainfile(filepath=str(work / "out.blend"), load_ui=False)
    assert sorted(o.name for o in bpy.data.objects) == ["Rig", "ShotCam"]


@pytest.mark.parametrize("option, value, says", [("--preview-size", "641x360", "even"),
                                                 ("--preview-size", "big", "WIDTHxHEIGHT"),
                                                 ("--preview-frames", "-1", "-1")])
def test_bad_preview_options_are_usage_errors_before_anything_runs(work, centimetre_shot, option, value, says):
    result = run_overlap("apply", centimetre_shot, "--preview", work / "prev", option, value)
    assert result.returncode == 2 and says in result.stderr and not (work / "out.blend").exists()
