"""Issue 21, case 7: dynamics ``keys: sparse`` keeps every bone's *world* direction, as Blender plays it, within
``tolerance``, in every rotation mode, and reports the true largest error.

The measurement here is Blender's own: both outputs (``keys: dense`` and ``keys: sparse``) are written, read back
and played frame by frame; each tail bone's world direction (its head-to-tail vector from the evaluated pose) in
the sparse file is compared with the dense file's. The chain is keyed with a twist about each bone's own axis and a
bend (written through mathutils in each mode), so a parent's twist error swings its children: the error the old
per-bone, local measure did not see (0.56-1.04 deg played at 0.5 before the fix, 0.42-0.50 reported).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
import scenes  # noqa: E402
from mathutils import Matrix  # noqa: E402

from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

MODES = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX", "QUATERNION", "AXIS_ANGLE")
TOLERANCE = 0.5  # degrees
SPHERE = {"bone": "body", "offset": [0.0, -0.12, -0.45], "radius": 0.12}
# the tail's own animation: (frame, twist about the bone's Y, bend about its X), radians, per bone scaled by (i+1)/4
TAIL_KEYS = [(1, 0.0, 0.0), (13, 0.9, 0.25), (25, -0.7, -0.2), (37, 1.1, 0.3), (49, 0.0, 0.0)]


def _build(path, mode: str):
    """The swing-tail scene (24 fps), every tail bone in ``mode``, keyed with a twist and a bend."""
    scenes.build_swing_tail(path, 24)
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects["Rig"]
    action = rig.animation_data.action
    for i, name in enumerate(scenes.TAIL4):
        pb = rig.pose.bones[name]
        pb.rotation_mode = mode
        w = (i + 1) / len(scenes.TAIL4)
        for frame, twist, bend in TAIL_KEYS:
            rot = (Matrix.Rotation(twist * w, 3, "Y") @ Matrix.Rotation(bend * w, 3, "X"))
            if mode == "QUATERNION":
                pb.rotation_quaternion = rot.to_quaternion()
            elif mode == "AXIS_ANGLE":
                axis, angle = rot.to_quaternion().to_axis_angle()
                pb.rotation_axis_angle = (angle, *axis)
            else:
                pb.rotation_euler = rot.to_euler(mode)
            prop = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(mode, "rotation_euler")
            pb.keyframe_insert(prop, frame=frame, group=name)
    assert rig.animation_data.action == action
    bpy.ops.wm.save_mainfile(filepath=str(path))
    return path


def _apply(make_config, blend, out, keys: str, cyclic: bool = False) -> dict:
    path = make_config({
        "version": 1, "input": str(blend), "output": str(out), "report": str(out.with_suffix(".json")),
        "armature": "Rig", "action": "Swing",
        "chains": {"tail": scenes.TAIL4},
        "colliders": {"hips": [SPHERE]},
        "pipeline": [{"pass": "dynamics", "preset": "tail", "colliders": ["hips"], "keys": keys,
                      "tolerance": TOLERANCE, "cyclic": cyclic}],
    }, name=f"{out.stem}.yaml")
    cfg = load_config(path)
    return apply(cfg, Paths(cfg.input, cfg.output, cfg.report))


def _directions(path, frames) -> np.ndarray:
    """Each tail bone's world direction at each frame as Blender plays ``path`` (float64 from the evaluated pose)."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects["Rig"]
    out = np.empty((len(frames), len(scenes.TAIL4), 3))
    for f, frame in enumerate(frames):
        bpy.context.scene.frame_set(frame)
        for b, name in enumerate(scenes.TAIL4):
            pb = rig.pose.bones[name]
            v = np.array(rig.matrix_world.to_3x3() @ (pb.tail - pb.head), dtype=np.float64)
            out[f, b] = v / np.linalg.norm(v)
    return out


@pytest.mark.parametrize("mode, cyclic", [(m, False) for m in MODES] + [("ZXY", True), ("QUATERNION", True)])
def test_sparse_dynamics_keeps_every_bones_world_direction_within_the_tolerance(mode, cyclic, tmp_path, make_config):
    blend = _build(tmp_path / f"tail_{mode}.blend", mode)
    dense_out, sparse_out = tmp_path / "dense.blend", tmp_path / "sparse.blend"
    dense = _apply(make_config, blend, dense_out, "dense", cyclic)
    sparse = _apply(make_config, blend, sparse_out, "sparse", cyclic)
    frames = list(range(dense["frame_range"][0], dense["frame_range"][1] + 1))
    a, b = _directions(dense_out, frames), _directions(sparse_out, frames)
    angles = np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))  # (F, bones)
    worst = float(angles.max())
    reported = sparse["passes"][0]["chains"]["tail"]["sparse_max_direction_error_deg"]
    per_bone = np.round(angles.max(axis=0), 4).tolist()
    assert worst <= TOLERANCE + 1e-4, f"{mode}: played {worst:.4f} deg (per bone {per_bone}), reported {reported}"
    assert math.isclose(reported, worst, abs_tol=1e-3), f"{mode}: reported {reported}, played {worst:.5f}"
    assert worst > 0.25 * TOLERANCE  # a real fit, not a key on every frame
    assert sparse["totals"]["keys_after"] < 0.8 * dense["totals"]["keys_after"], (
        sparse["totals"]["keys_after"], dense["totals"]["keys_after"])
