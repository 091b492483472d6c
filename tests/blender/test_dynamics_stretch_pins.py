"""Stretch written to the file and pins by frames (issue 24 item 4) on real .blend files.

Stretch: Blender plays the saved file, and every joint of the tail (each bone's head and tail, read from the pose
with mathutils) is where ``simulate()`` puts it, run here on the scene as Blender evaluates it; the lengthening is
Y-scale keys, and ``overlap reset`` takes them away with the rest. Pins: at a pinned frame the key written is
the animated pose; a frame outside the shot is a one-line error naming the entry, with nothing written.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
import scenes  # noqa: E402
from helpers import file_curves  # noqa: E402

from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.commands.reset import reset as reset_file  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.errors import InputError  # noqa: E402
from overlap_cli.passes.dynamics import simulate  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

TAIL = scenes.TAIL4
STRETCHY = {"stiffness": 0.6, "drag": 0.1, "gravity": 3.0, "stretch": [0.2, 0.6]}
FPS = 24


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    return scenes.build_swing_tail(tmp_path_factory.mktemp("stretch") / "tail.blend", FPS)


def _apply(make_config, blend, out, **params):
    cfg_path = make_config({
        "input": str(blend), "output": str(out), "report": str(out.with_suffix(".json")),
        "chains": {"tail": TAIL},
        "pipeline": [{"pass": "dynamics", **params}],
    }, name=f"{out.stem}.yaml")
    cfg = load_config(cfg_path)
    return apply(cfg, Paths(cfg.input, cfg.output, cfg.report))


def _simulated(path, step_hz: float, params: dict) -> tuple[np.ndarray, np.ndarray]:
    """simulate() on the scene as Blender evaluates it at each step (the body's world matrix and the tail bones'
    local matrices at the step's subframe): the steps' frames and the tails ``(S, 4, 3)``."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene = bpy.context.scene
    rig = bpy.data.objects["Rig"]
    frames = scene.frame_start + np.arange(int((scene.frame_end - scene.frame_start) * step_hz / FPS) + 1) \
        * FPS / step_hz
    parent = np.empty((len(frames), 1, 4, 4))
    basis = np.empty((len(frames), 1, len(TAIL), 4, 4))
    for s, frame in enumerate(frames):
        whole = int(np.floor(frame + 1e-9))
        scene.frame_set(whole, subframe=float(frame - whole))
        parent[s, 0] = np.array(rig.matrix_world @ rig.pose.bones["body"].matrix)
        basis[s, 0] = [np.array(rig.pose.bones[b].matrix_basis) for b in TAIL]
    bones = [rig.data.bones[n] for n in TAIL]
    rest = np.array([[np.array(b.parent.matrix_local.inverted() @ b.matrix_local) for b in bones]])
    n = len(bones)
    ramp = np.arange(n) / (n - 1)

    def along(v):
        return (v[0] + (v[1] - v[0]) * ramp if isinstance(v, list) else np.full(n, float(v)))[None]

    result = simulate(parent, rest, basis, np.array([[b.length for b in bones]]), along(params["stiffness"]),
                      along(params["drag"]), along(params["gravity"]), along(0.0), (0.0, 0.0, -1.0),
                      np.zeros((len(frames), 3)), 1.0 / step_hz, [], np.zeros((len(frames), 0, 4, 4)),
                      np.zeros(0, dtype=int), np.ones((1, 0), dtype=bool), stretch=along(params["stretch"]))
    return frames, result.tail[:, 0]


def _played_joints(path) -> tuple[np.ndarray, np.ndarray]:
    """World heads and tails ``(F, 4, 3)`` of the tail bones at every frame, as Blender plays ``path``."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene = bpy.context.scene
    rig = bpy.data.objects["Rig"]
    heads, tails = [], []
    for frame in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(frame)
        heads.append([tuple(rig.matrix_world @ rig.pose.bones[b].head) for b in TAIL])
        tails.append([tuple(rig.matrix_world @ rig.pose.bones[b].tail) for b in TAIL])
    return np.array(heads), np.array(tails)


@pytest.mark.parametrize("step_hz", [24, 48])
def test_blender_plays_the_simulated_joints_of_a_stretching_tail(shot, tmp_path, make_config, step_hz):
    out = tmp_path / "out.blend"
    report = _apply(make_config, shot, out, **STRETCHY, step_hz=step_hz, evaluate="steps")
    frames, simulated = _simulated(shot, step_hz, STRETCHY)
    heads, tails = _played_joints(out)
    whole = np.arange(1, len(tails) + 1, dtype=float)
    at_frames = simulated[np.searchsorted(frames, whole - 1e-9)]  # (every frame is a step)
    assert np.allclose(frames[np.searchsorted(frames, whole - 1e-9)], whole)
    assert np.abs(tails - at_frames).max() < 1e-5
    assert np.abs(heads[:, 1:] - at_frames[:, :-1]).max() < 1e-5  # each head is its parent's stretched tail
    rest = np.linalg.norm(tails[0] - heads[0], axis=-1)
    grown = np.linalg.norm(tails - heads, axis=-1) / rest
    assert grown.max() > 1.02 and grown.min() > 1.0 - 1e-5  # it does lengthen, and never shortens
    assert grown[:, 0].max() < 1.0 + 0.2 + 1e-5
    assert report["passes"][0]["chains"]["tail"]["stretch_scale_max"] > 1.02


def test_the_stretch_is_y_scale_keys_that_reset_takes_away(shot, tmp_path, make_config):
    source = tmp_path / "shot.blend"
    shutil.copy(shot, source)
    out, plain, reset = tmp_path / "out.blend", tmp_path / "plain.blend", tmp_path / "reset.blend"
    _apply(make_config, source, out, **STRETCHY)
    _apply(make_config, source, plain, **{**STRETCHY, "stretch": 0.0})
    before, after = file_curves(source), file_curves(out)
    scales = {key for key in after if key[1].endswith(".scale")}
    assert scales == {("Swing", f'pose.bones["{b}"].scale', 1) for b in TAIL}  # from the first stretched bone on
    assert not any(key[1].endswith(".scale") for key in file_curves(plain))  # stretch 0: no scale keys
    reset_file(out, reset)
    restored = file_curves(reset)
    assert set(restored) == set(before)
    for key, keys in before.items():
        assert all(np.array_equal(keys[n], restored[key][n]) for n in keys), key


def _rotations(path, frames) -> dict[str, np.ndarray]:
    """Each tail bone's local rotation (quaternion ``(F, 4)``) as Blender plays ``path`` at ``frames``."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene = bpy.context.scene
    bones = bpy.data.objects["Rig"].pose.bones
    out = {b: [] for b in TAIL}
    for frame in frames:
        scene.frame_set(int(frame))
        for b in TAIL:
            out[b].append(tuple(bones[b].matrix_basis.to_quaternion()))
    return {b: np.array(q) for b, q in out.items()}


def test_at_pinned_frames_the_keys_are_the_animated_pose(shot, tmp_path, make_config):
    """The tail is unkeyed: its animated pose is the rest pose. Pinned at 10 and 30-34 (fade 3), every bone plays
    exactly it there and swings elsewhere; the free run swings at those frames too."""
    pinned, out, free = [10, 30, 31, 32, 33, 34], tmp_path / "pinned.blend", tmp_path / "free.blend"
    _apply(make_config, shot, out, **STRETCHY, pin_frames=[10, "30-34"], pin_fade=3)
    _apply(make_config, shot, free, **STRETCHY)
    frames = np.arange(1, 50)
    held_all, loose_all = _rotations(out, frames), _rotations(free, frames)
    for bone in TAIL:
        held, loose = held_all[bone], loose_all[bone]
        angle = 2.0 * np.degrees(np.arccos(np.clip(np.abs(held[:, 0]), 0.0, 1.0)))
        assert np.abs(angle[np.isin(frames, pinned)]).max() < 1e-4, bone
        free_angle = 2.0 * np.degrees(np.arccos(np.clip(np.abs(loose[:, 0]), 0.0, 1.0)))
        assert free_angle[np.isin(frames, pinned)].max() > 1.0, bone
        assert angle[frames > 40].max() > 1.0, bone  # free again past the fade
    heads, tails = _played_joints(out)
    lengths = np.linalg.norm(tails - heads, axis=-1)
    assert np.abs(lengths[np.isin(frames, pinned)] - lengths[0]).max() < 1e-5  # and at its rest length


def test_keyed_pins_each_bone_at_its_own_keys(shot, tmp_path, make_config):
    """tail.001 keyed at frames 12 and 36 (a bend): pinned there it plays its keys exactly; tail.000, unkeyed,
    is not pinned."""
    keyed = tmp_path / "keyed.blend"
    bpy.ops.wm.open_mainfile(filepath=str(shot), load_ui=False)
    pb = bpy.data.objects["Rig"].pose.bones["tail.001"]
    for frame, bend in ((12, 0.3), (36, -0.2)):
        pb.rotation_euler = (bend, 0.0, 0.1)
        pb.keyframe_insert("rotation_euler", frame=frame, group="tail.001")
    bpy.ops.wm.save_as_mainfile(filepath=str(keyed))
    out = tmp_path / "out.blend"
    report = _apply(make_config, keyed, out, **STRETCHY, pin_frames="keyed", pin_fade=2)
    assert not any("nothing is pinned" in w for w in report.get("warnings", []))
    animated = _rotations(keyed, [12, 36])["tail.001"]
    played = _rotations(out, [12, 36])
    assert np.abs(np.abs(np.sum(animated * played["tail.001"], axis=1)) - 1.0).max() < 1e-7
    assert np.abs(played["tail.000"][:, 0]).min() < 1.0 - 1e-6  # the unkeyed root swings there


def test_a_pinned_frame_outside_the_shot_is_an_error_naming_the_entry(shot, tmp_path, make_config):
    out = tmp_path / "out.blend"
    with pytest.raises(InputError) as caught:
        _apply(make_config, shot, out, **STRETCHY, pin_frames=[10, "40-90"])
    assert "pipeline[0].pin_frames[1]" in caught.value.where and "\n" not in str(caught.value)
    assert "frames 40-90 outside the shot's frame range 1..49" in str(caught.value)
    assert not out.exists()


SPHERE = {"bone": "body", "offset": [0.0, -0.12, -0.45], "radius": 0.12}


def test_with_colliders_the_played_depths_are_the_stretched_chain_s_and_check_is_up_to_date(shot, tmp_path,
                                                                                             make_config):
    """At 60 Hz on 24 fps (whole frames blended between steps and pushed out of the sphere with the stretch in),
    swept: the depth the report gives is the depth Blender plays, the stretched tail staying outside the ball;
    overlap check finds the file up to date."""
    from mathutils import Vector

    from overlap_cli.commands import check as checks

    out = tmp_path / "out.blend"
    params = {**STRETCHY, "hit_radius": 0.03, "collision": "swept", "colliders": ["hips"]}
    cfg_path = make_config({"input": str(shot), "output": str(out), "report": str(out.with_suffix(".json")),
                            "chains": {"tail": TAIL}, "colliders": {"hips": [SPHERE]},
                            "pipeline": [{"pass": "dynamics", **params}]}, name="hips.yaml")
    cfg = load_config(cfg_path)
    stats = apply(cfg, Paths(cfg.input, cfg.output, cfg.report))["passes"][0]["chains"]["tail"]
    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False)
    scene, rig = bpy.context.scene, bpy.data.objects["Rig"]
    deepest, lengths = 0.0, []
    for frame in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(frame)
        centre = rig.matrix_world @ rig.pose.bones["body"].matrix @ Vector(SPHERE["offset"])
        for b in TAIL:
            pb = rig.pose.bones[b]
            deepest = max(deepest, SPHERE["radius"] + 0.03 - ((rig.matrix_world @ pb.tail) - centre).length)
            lengths.append((pb.tail - pb.head).length / rig.data.bones[b].length)
    assert stats["contacts_played"]["hips"] > 0 and max(lengths) > 1.02  # it touches, stretched
    assert stats["max_penetration_played_m"] == pytest.approx(max(deepest, 0.0), abs=1e-5)
    assert deepest < 1e-5
    assert checks.check_file(cfg, out)["status"] == checks.UP_TO_DATE


def test_a_bone_with_scale_keys_of_its_own_plays_them_times_its_stretch_and_reset_restores_them(shot, tmp_path,
                                                                                                make_config):
    """tail.002 keyed to grow 1 -> 1.3 along its Y (its world length is taken at the first frame, as the spec's
    rigid length): the joints still play where simulate() puts them, its scale curve is replaced over the range
    and reset gives back the animator's keys exactly."""
    keyed, out, reset = tmp_path / "scaled.blend", tmp_path / "out.blend", tmp_path / "reset.blend"
    bpy.ops.wm.open_mainfile(filepath=str(shot), load_ui=False)
    pb = bpy.data.objects["Rig"].pose.bones["tail.002"]
    for frame, y in ((1, 1.0), (49, 1.3)):
        pb.scale = (1.0, y, 1.0)
        pb.keyframe_insert("scale", frame=frame, group="tail.002")
    bpy.ops.wm.save_as_mainfile(filepath=str(keyed))
    report = _apply(make_config, keyed, out, **STRETCHY, step_hz=24, evaluate="steps")
    assert any("tail.002" in w and "scaled" in w for w in report["warnings"])
    frames, simulated = _simulated(keyed, 24, STRETCHY)
    heads, tails = _played_joints(out)
    assert np.abs(tails - simulated).max() < 1e-5 and np.abs(heads[:, 1:] - simulated[:, :-1]).max() < 1e-5
    before, after = file_curves(keyed), file_curves(out)
    y = ("Swing", 'pose.bones["tail.002"].scale', 1)
    assert len(after[y]["co"]) == 49 and not np.array_equal(after[y]["co"], before[y]["co"])
    reset_file(out, reset)
    restored = file_curves(reset)
    assert set(restored) == set(before)
    for key, keys in before.items():
        assert all(np.array_equal(keys[n], restored[key][n]) for n in keys), key
