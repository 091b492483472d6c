"""Dynamics (SPEC pass 4) on real .blend files: the VRMC_springBone update, frame-rate independence, what changes.

The reference below is written from the spec's pseudocode (VRMC_springBone 1.0,
"SpringBone Algorithm"), one joint and one frame at a time with mathutils, and
shares no code with overlap's numpy implementation. Blender plays the file
overlap wrote; the tails it shows are compared with the reference's.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
import scenes  # noqa: E402
from helpers import file_curves  # noqa: E402
from mathutils import Vector  # noqa: E402

from overlap_cli.blend import compat  # noqa: E402
from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.commands.reset import reset as reset_file  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

SPHERE = {"bone": "body", "offset": [0.0, -0.12, -0.45], "radius": 0.12}
PARAMS = {"stiffness": [0.8, 0.4], "drag": 0.15, "gravity": 1.5, "hit_radius": 0.03}


@pytest.fixture(scope="module")
def tail_blends(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tail")
    return {fps: scenes.build_swing_tail(folder / f"tail{fps}.blend", fps) for fps in (24, 60, 120)}


def _config(make_config, blend, out, params=PARAMS, **overrides):
    return make_config({
        "input": str(blend), "output": str(out), "report": str(out.with_suffix(".json")),
        "chains": {"tail": scenes.TAIL4},
        "colliders": {"hips": [SPHERE]},
        "pipeline": [{"pass": "dynamics", **params, "colliders": ["hips"], **overrides}],
    }, name=f"{out.stem}.yaml")


def _apply(config_path):
    cfg = load_config(config_path)
    return apply(cfg, Paths(cfg.input, cfg.output, cfg.report))


def _played(path, frames) -> tuple[np.ndarray, np.ndarray]:
    """World tail and world +Y of every tail bone at each frame, as Blender plays ``path``: (frames, bones, 3) each."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects["Rig"]
    tails, directions = np.empty((2, len(frames), len(scenes.TAIL4), 3))
    for f, frame in enumerate(frames):
        bpy.context.scene.frame_set(int(frame))
        for b, name in enumerate(scenes.TAIL4):
            pb = rig.pose.bones[name]
            tails[f, b] = rig.matrix_world @ pb.tail
            directions[f, b] = (rig.matrix_world.to_3x3() @ (pb.tail - pb.head)).normalized()
    return tails, directions


def _played_tails(path, frames) -> np.ndarray:
    return _played(path, frames)[0]


def _along(value, i, n):
    return value[0] + (value[1] - value[0]) * i / (n - 1) if isinstance(value, list) else value


def vrm_reference(path, first: int, last: int, params: dict, sphere: dict) -> tuple[np.ndarray, float]:
    """Tails per frame by the spec's update with delta = 1/fps, reset to the animated pose at ``first``, and the
    deepest a tail is left inside the sphere (the spec renormalises the length after the push, which can pull
    it back in)."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene = bpy.context.scene
    rig = bpy.data.objects["Rig"]
    dt = 1.0 / scene.render.fps
    bones = [rig.data.bones[n] for n in scenes.TAIL4]
    n = len(bones)
    # the node's local matrix in the rest pose: parent's rest frame -> own rest frame (an unkeyed tail keeps it)
    initial_local = [b.parent.matrix_local.inverted() @ b.matrix_local for b in bones]
    axis = Vector((0.0, 1.0, 0.0))  # boneAxis: the child (the bone's tail) lies along the bone's +Y
    gravity_dir = Vector((0.0, 0.0, -1.0))
    tails = []
    state = []
    deepest = 0.0
    for frame in range(first, last + 1):
        scene.frame_set(frame)
        parent_world = rig.matrix_world @ rig.pose.bones["body"].matrix  # Blender's evaluation of the body
        centre = parent_world @ Vector(sphere["offset"])
        row = []
        for i, bone in enumerate(bones):
            node_rest_world = parent_world @ initial_local[i]
            world_position = node_rest_world.translation
            if frame == first:  # initialisation: current = previous = the animated tail
                tail = node_rest_world @ (axis * bone.length)
                state.append({"prev": tail.copy(), "current": tail.copy(), "length": (tail - world_position).length})
                parent_world = node_rest_world
                row.append(tail)
                continue
            s = state[i]
            drag, stiffness = _along(params["drag"], i, n), _along(params["stiffness"], i, n)
            gravity, hit = _along(params["gravity"], i, n), _along(params["hit_radius"], i, n)
            inertia = (s["current"] - s["prev"]) * (1.0 - drag)
            stiff = dt * (node_rest_world.to_quaternion() @ axis) * stiffness  # parentWorldRotation * localRotation
            external = dt * gravity_dir * gravity
            next_tail = s["current"] + inertia + stiff + external
            next_tail = world_position + (next_tail - world_position).normalized() * s["length"]
            offset = next_tail - centre
            dist = offset.length - (sphere["radius"] + hit)
            if dist < 0.0:
                next_tail = next_tail - offset.normalized() * dist
                next_tail = world_position + (next_tail - world_position).normalized() * s["length"]
            deepest = max(deepest, sphere["radius"] + hit - (next_tail - centre).length)
            s["prev"], s["current"] = s["current"], next_tail
            to = (node_rest_world.inverted() @ next_tail).normalized()
            rotation = axis.rotation_difference(to)  # initialLocalRotation (rest) * fromTo(boneAxis, to)
            parent_world = node_rest_world @ rotation.to_matrix().to_4x4()
            row.append(next_tail)
        tails.append([tuple(t) for t in row])
    return np.array(tails), deepest


def test_an_unkeyed_chain_follows_the_body_as_the_vrm_spec_says(tail_blends, tmp_path, make_config):
    out = tmp_path / "out.blend"
    report = _apply(_config(make_config, tail_blends[60], out, step_hz=60, collision="vrm"))  # (the spec's push)
    first, last = report["frame_range"]
    expected, deepest = vrm_reference(tail_blends[60], first, last, PARAMS, SPHERE)
    played = _played_tails(out, range(first, last + 1))
    error = np.linalg.norm(played - expected, axis=-1)
    assert error.max() < 1e-4, f"max {error.max():.3g} m at frame {first + np.unravel_index(error.argmax(), error.shape)[0]}"
    stats = report["passes"][0]["chains"]["tail"]
    assert stats["contacts"]["hips"] > 0  # the collider is part of what was compared
    assert max(b["max"] for b in stats["deviation_deg"].values()) > 5.0  # and the tail really moved
    assert stats["max_penetration_m"] == pytest.approx(deepest, abs=1e-6)


def test_the_same_motion_in_seconds_at_24_60_and_120_fps_gives_the_same_tail(tail_blends, tmp_path, make_config):
    tails = {}
    for fps, blend in tail_blends.items():
        out = tmp_path / f"out{fps}.blend"
        report = _apply(_config(make_config, blend, out))  # default step_hz
        frames = np.arange(report["frame_range"][0], report["frame_range"][1] + 1, fps // 12)  # every 1/12 s
        tails[fps] = _played_tails(out, frames)
    for fps in (24, 120):
        rms = np.sqrt(np.mean(np.sum((tails[fps] - tails[60]) ** 2, axis=-1)))
        assert rms <= 1e-3, f"{fps} fps vs 60 fps: RMS {rms:.3g} m"
    assert np.linalg.norm(tails[24] - tails[120], axis=-1).max() > 0  # not trivially identical


def _curves(path) -> tuple[dict, dict]:
    """Every F-Curve of the file (``helpers.file_curves``) and the rig's rotation modes."""
    curves = file_curves(path)
    return curves, {pb.name: pb.rotation_mode for pb in bpy.data.objects["Rig"].pose.bones}


def test_only_the_chain_changes_in_its_own_rotation_modes_and_reset_takes_it_back(tail_blends, tmp_path,
                                                                                  make_config):
    shot = tmp_path / "shot.blend"
    shutil.copy(tail_blends[24], shot)
    out = tmp_path / "out.blend"
    _apply(_config(make_config, shot, out))
    before, modes_before = _curves(shot)
    after, modes_after = _curves(out)
    assert modes_after == modes_before
    for key, keys in before.items():  # the body's curves are exactly as they were
        assert all(np.array_equal(keys[n], after[key][n]) for n in keys), key
    added = set(after) - set(before)
    expected = set()
    for name, mode in zip(scenes.TAIL4, scenes.TAIL4_MODES):
        prop, width = {"QUATERNION": ("rotation_quaternion", 4), "AXIS_ANGLE": ("rotation_axis_angle", 4)}.get(
            mode, ("rotation_euler", 3))
        expected |= {("Swing", f'pose.bones["{name}"].{prop}', j) for j in range(width)}
    assert added == expected

    again = tmp_path / "again.blend"  # re-applying starts from the originals: the same keys, not stacked
    _apply(_config(make_config, out, again))
    assert all(np.array_equal(after[k]["co"], _curves(again)[0][k]["co"]) for k in after)

    reset = tmp_path / "reset.blend"
    reset_file(out, reset)
    restored, _ = _curves(reset)
    assert set(restored) == set(before)
    for key, keys in before.items():
        assert all(np.array_equal(keys[n], restored[key][n]) for n in keys), key


def test_the_named_action_drives_the_simulation_whichever_action_is_active(tail_blends, tmp_path, make_config):
    """The body's motion comes from the action the config names, even when the file plays another one."""
    active = tmp_path / "active.blend"
    _apply(_config(make_config, tail_blends[24], active))
    bpy.ops.wm.open_mainfile(filepath=str(tail_blends[24]), load_ui=False)
    idle = bpy.data.actions.new("Idle")
    compat.assign_action(bpy.data.objects["Rig"], idle)
    other = tmp_path / "other.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(other))
    named = tmp_path / "named.blend"
    cfg = _config(make_config, other, named)
    text = cfg.read_text()
    cfg.write_text("action: Swing\n" + text)
    _apply(cfg)
    expected, _ = _curves(active)
    got, _ = _curves(named)
    assert bpy.data.objects["Rig"].animation_data.action.name == "Idle"  # the file still plays what it played
    for key, keys in expected.items():
        assert np.array_equal(keys["co"], got[key]["co"]), key


def test_a_keyed_chain_keeps_its_own_twist(tail_blends, tmp_path, make_config):
    """Corrections are swings (no turn about the bone's own axis): the animator's twist plays as keyed."""
    shot = tmp_path / "twist.blend"
    bpy.ops.wm.open_mainfile(filepath=str(tail_blends[24]), load_ui=False)
    rig = bpy.data.objects["Rig"]
    writer = compat.ChannelWriter(rig, bpy.data.actions["Swing"])
    from overlap_cli.blend.fcurves import write_keys
    from overlap_cli.curves import new_keys
    fc = writer.new('pose.bones["tail.001"].rotation_euler', 1, "tail.001")  # a twist about the bone's own +Y
    write_keys(fc, new_keys([1, 25, 49], [0.0, 0.8, -0.4]), recalc_handles=True)
    fc = writer.new('pose.bones["tail.001"].rotation_euler', 0, "tail.001")  # and a bend, so the order matters
    write_keys(fc, new_keys([1, 25, 49], [0.0, 0.5, 0.2]), recalc_handles=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))
    out = tmp_path / "twist.out.blend"
    _apply(_config(make_config, shot, out))
    animated, processed = [], []
    for path, rows in ((shot, animated), (out, processed)):
        bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
        pb = bpy.data.objects["Rig"].pose.bones["tail.001"]
        for frame in range(1, 50):
            bpy.context.scene.frame_set(frame)
            rows.append(pb.matrix_basis.to_quaternion())
    twists = [abs((a.inverted() @ b).y) for a, b in zip(animated, processed)]
    turns = [(a.inverted() @ b).angle for a, b in zip(animated, processed)]
    assert max(twists) < 1e-5 and max(turns) > 0.05


def test_evaluating_at_whole_frames_stays_close_to_evaluating_every_step(tail_blends, tmp_path, make_config):
    """``evaluate: frames`` (Blender at whole frames, steps between them interpolated) against the exact default."""
    tails = {}
    for mode in ("steps", "frames"):
        out = tmp_path / f"{mode}.blend"
        report = _apply(_config(make_config, tail_blends[24], out, evaluate=mode))
        tails[mode] = _played_tails(out, range(report["frame_range"][0], report["frame_range"][1] + 1))
        evaluated = report["passes"][0]["timings_s"]["evaluated_frames"]
        # 2 s: 120 steps + 1 and the 24 whole frames between steps (what plays is measured there), or 49 frames and
        # one either side
        assert evaluated == (121 + 24 if mode == "steps" else 51)
    rms = np.sqrt(np.mean(np.sum((tails["frames"] - tails["steps"]) ** 2, axis=-1)))
    assert 0 < rms <= 1e-3, f"RMS {rms:.3g} m"


def test_sparse_keys_are_few_and_play_within_the_tolerance(tail_blends, tmp_path, make_config):
    dense_out, sparse_out = tmp_path / "dense.blend", tmp_path / "sparse.blend"
    tail = {"preset": "tail"}
    dense = _apply(_config(make_config, tail_blends[24], dense_out, tail))
    sparse = _apply(_config(make_config, tail_blends[24], sparse_out, tail, keys="sparse", tolerance=0.5))
    frames = range(dense["frame_range"][0], dense["frame_range"][1] + 1)
    a, b = _played(dense_out, frames)[1], _played(sparse_out, frames)[1]
    # bone directions in the local frame differ from world ones by the parent's error: compare the root bone's,
    # whose parent (the body) is the same in both, and bound the rest by the chain's accumulated tolerance
    angles = np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1, 1)))
    assert angles[:, 0].max() <= 0.5 + 1e-3, angles[:, 0].max()
    assert angles.max() <= 0.5 * len(scenes.TAIL4) + 1e-3
    stats = sparse["passes"][0]["chains"]["tail"]
    assert stats["sparse_max_direction_error_deg"] <= 0.5
    assert sparse["totals"]["keys_after"] <= 0.5 * dense["totals"]["keys_after"], (  # 44 % measured: a whippy tail
        sparse["totals"]["keys_after"], dense["totals"]["keys_after"])


def test_wind_moves_the_tail_the_same_way_every_run(tail_blends, tmp_path, make_config):
    wind = {"dir": [1, 0, 0], "strength": 1.0, "turbulence": 0.5, "seed": 3}
    runs = []
    for n in range(2):
        out = tmp_path / f"wind{n}.blend"
        _apply(_config(make_config, tail_blends[24], out, wind=wind))
        runs.append(_curves(out)[0])
    calm = tmp_path / "calm.blend"
    _apply(_config(make_config, tail_blends[24], calm))
    still = _curves(calm)[0]
    assert all(np.array_equal(runs[0][k]["co"], runs[1][k]["co"]) for k in runs[0])
    assert any(runs[0][k]["co"].shape != still[k]["co"].shape or not np.allclose(runs[0][k]["co"], still[k]["co"])
               for k in still)  # (keys between frames, where a collider is touched, may differ in number)
