"""How ``BlenderRig.evaluate`` reads what Blender evaluated, and what it leaves of the scene (issue 23 item 2's
fixed costs): a few bones' matrices read one by one give the floats a whole-pose read gives, the raw read of a
matrix property the floats of its mathutils Matrix; and evaluating in the scratch scene leaves the file's data as
evaluating the whole scene does, also when the action changed in memory since the scene was last evaluated (the
scene is evaluated at its frame before the scratch scene now, not after)."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
import scenes  # noqa: E402

from overlap_cli.blend import compat  # noqa: E402
from overlap_cli.blend import rig as blend_rig  # noqa: E402

FRAMES = np.array([1.0, 3.5, 7.25, 12.0, 30.0])


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    """The swing tail with keys on a tail bone too (its basis moves) and the scene left at frame 5.5."""
    path = scenes.build_swing_tail(tmp_path_factory.mktemp("reads") / "tail.blend", 24)
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects["Rig"]
    pb = rig.pose.bones["tail.001"]
    for frame, angle in ((1, 0.0), (10, 0.6), (30, -0.4)):
        pb.rotation_euler[0] = angle
        pb.keyframe_insert("rotation_euler", index=0, frame=frame, group="tail.001")
    bpy.context.scene.frame_set(5, subframe=0.5)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def _open(path):
    """The rig, and a BlenderRig of it playing the action and slot it plays (as ``overlap apply`` asks)."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects["Rig"]
    return rig, blend_rig.BlenderRig(rig, bpy.data.actions["Swing"], compat.assigned_slot(rig.animation_data))


@pytest.mark.parametrize("prop", ["matrix", "matrix_basis"])
def test_bones_read_one_by_one_are_the_whole_pose_read(shot, monkeypatch, prop):
    rig, _ = _open(shot)
    names = [pb.name for pb in rig.pose.bones]
    rows = [names.index("tail.003"), names.index("body"), names.index("tail.001")]
    monkeypatch.setattr(blend_rig, "_BONE_READS_PER_POSE_READ", 0)
    one_by_one = blend_rig._PoseMatrices(prop, rows, names)
    monkeypatch.setattr(blend_rig, "_BONE_READS_PER_POSE_READ", 10 ** 6)
    whole = blend_rig._PoseMatrices(prop, rows, names)
    assert one_by_one.bones is not None and whole.bones is None
    for frame in (1, 8, 17):
        bpy.context.scene.frame_set(frame, subframe=0.3)
        pose = rig.pose.bones
        expected = np.array([np.array(getattr(pose[names[r]], prop), dtype=np.float64) for r in rows])
        assert np.array_equal(one_by_one(pose), expected) and np.array_equal(whole(pose), expected)


def test_a_raw_matrix_read_is_the_matrix(shot):
    rig, _ = _open(shot)
    bpy.context.scene.frame_set(9, subframe=0.7)
    out = np.empty((4, 4))
    blend_rig._read_matrix(rig, "matrix_world", out)
    assert np.array_equal(out, np.array(rig.matrix_world, dtype=np.float64))
    blend_rig._read_matrix(rig.pose.bones["tail.002"], "matrix", out)
    assert np.array_equal(out, np.array(rig.pose.bones["tail.002"].matrix, dtype=np.float64))


def test_evaluate_reads_the_same_either_way(shot, monkeypatch):
    world, chain = [None, "body", "tail.000"], scenes.TAIL4
    answers = []
    for reads in (0, 10 ** 6):
        monkeypatch.setattr(blend_rig, "_BONE_READS_PER_POSE_READ", reads)
        _, rig = _open(shot)
        samples = rig.evaluate(FRAMES, world, chain, frozenset({"tail.002"}))
        assert rig.evaluation["way"] == "dependencies"
        answers.append(samples)
    a, b = answers
    assert np.array_equal(a.world, b.world) and np.array_equal(a.basis, b.basis) and np.array_equal(a.obj, b.obj)


def _file_data(rig) -> dict:
    """What the saved file holds of the rig's pose: every bone's matrices and animated values, the object's."""
    return {pb.name: (tuple(map(tuple, pb.matrix)), tuple(pb.location), tuple(pb.rotation_euler),
                      tuple(pb.rotation_quaternion)) for pb in rig.pose.bones} | {
        "object": tuple(map(tuple, rig.matrix_world))}


def test_the_file_data_after_evaluating_as_after_evaluating_the_whole_scene(shot, monkeypatch):
    """The action's keys are changed in memory first (as a re-apply puts a processed action back to its originals),
    so what the scene last evaluated is out of date: both ways leave the scene evaluated at its frame again, and
    answer the same floats."""
    data, answers = {}, {}
    for way in ("dependencies", "scene"):
        if way == "scene":
            monkeypatch.setattr(blend_rig._DependencyScene, "unsuitable", staticmethod(lambda obj, scene: "forced"))
        rig, blender_rig = _open(shot)
        curve = next(fc for fc in compat.all_fcurves(bpy.data.actions["Swing"]) if fc.data_path.endswith("location"))
        for point in curve.keyframe_points:
            point.co[1] += 0.25
            point.handle_left[1] += 0.25
            point.handle_right[1] += 0.25
        stale = _file_data(rig)
        answers[way] = blender_rig.evaluate(FRAMES, [None, "body"], scenes.TAIL4)
        assert blender_rig.evaluation["way"] == way
        assert bpy.context.scene.frame_current == 5 and bpy.context.scene.frame_subframe == pytest.approx(0.5)
        data[way] = _file_data(rig)
        assert data[way] != stale  # (the key change shows: the test can tell an unevaluated scene)
    assert data["dependencies"] == data["scene"]
    a, b = answers["dependencies"], answers["scene"]
    assert np.array_equal(a.world, b.world) and np.array_equal(a.basis, b.basis)
