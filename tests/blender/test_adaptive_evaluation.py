"""Dynamics ``evaluate: adaptive`` (the default) against exact evaluation (``evaluate: steps``) on real bpy.

Small built shots, a 4-bone tail behind a keyed 'body' bone, 36 frames at 24 fps, the default 60 Hz steps: a
still body, one at constant velocity, a kinked one (held, then moving at once, with linear keys, one kink
between two frames), one stepping (constant keys), a fast spin and jump (Bezier), and a still chain next to a
fast-swinging bone that carries a collider. Each tail's joints (their tails, world space, metres) must stay
within 0.5 mm RMS and 1 mm of exact evaluation, at every simulated step and at every whole frame as Blender
plays the written keys; the report's ``interpolation_error_m`` of ``evaluate: frames`` (every step between
frames interpolated) must not be under the interpolation error measured on what the simulation was given.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

bpy = pytest.importorskip("bpy")
import scenes  # noqa: E402

from overlap_cli.blend import compat  # noqa: E402
from overlap_cli.blend.scene import save_blend  # noqa: E402
from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.passes import dynamics  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

TAIL = [f"tail.{i:03d}" for i in range(4)]
FRAMES = (1, 36)
PARAMS = {"stiffness": 1.0, "drag": 0.2, "gravity": 1.0, "hit_radius": 0.02}
SPHERE = {"bone": "paddle", "offset": [0.0, 0.3, 0.0], "radius": 0.1}
RMS_M, MAX_M = 5e-4, 1e-3

# shot -> (channels (bone, property, index, frames, values), interpolation of every key or None: Bezier)
SHOTS = {
    "still": ([("body", "location", 0, [1, 36], [0.0, 0.0])], None),
    "steady": ([("body", "location", 1, [-10, 60], [-0.3, 1.1])], "LINEAR"),  # 0.02 m a frame, no kink in range
    "kinked": ([("body", "location", 0, [1, 12, 20, 36], [0.0, 0.0, 0.8, 0.8]),  # held, 0.1 m a frame, held
                ("body", "rotation_euler", 2, [1, 16.5, 28], [0.0, 0.0, 1.5])], "LINEAR"),  # a turn from 16.5 on
    "stepped": ([("body", "location", 0, [1, 10, 20, 36], [0.0, 0.05, 0.15, 0.15])], "CONSTANT"),
    "spin": ([("body", "rotation_euler", 2, [1, 6, 14, 36], [0.0, 0.0, 2 * math.pi, 2 * math.pi]),
              ("body", "location", 2, [1, 10, 18, 26, 36], [0.0, 0.0, 0.6, 0.0, 0.0])], None),
    "paddle": ([("paddle", "rotation_euler", 2, [1, 4, 7, 10, 13, 16, 19, 22, 25, 28, 31, 34, 36],
                 [0.0, 1.2, -1.2, 1.2, -1.2, 1.2, -1.2, 1.2, -1.2, 1.2, -1.2, 1.2, 0.0])], None),
}


def build(path, channels, interpolation):
    """Armature 'Rig': 'body' (keyed) along +Y at 1 m, the unkeyed tail behind it along -Y (0.25 m bones), and
    'paddle', unparented, reaching from x 0.32 m to the tail's third bone."""
    scenes.reset_scene()
    data = bpy.data.armatures.new("Rig")
    rig = bpy.data.objects.new("Rig", data)
    bpy.context.scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    body = data.edit_bones.new("body")
    body.head, body.tail = (0.0, 0.0, 1.0), (0.0, 0.3, 1.0)
    parent = body
    for i, name in enumerate(TAIL):
        bone = data.edit_bones.new(name)
        bone.head, bone.tail = (0.0, -0.25 * i, 1.0), (0.0, -0.25 * (i + 1), 1.0)
        bone.parent, bone.use_connect = parent, i > 0
        parent = bone
    paddle = data.edit_bones.new("paddle")
    paddle.head, paddle.tail = (0.32, -0.62, 1.0), (0.02, -0.62, 1.0)
    bpy.ops.object.mode_set(mode="OBJECT")
    for name in ("body", "paddle"):
        rig.pose.bones[name].rotation_mode = "XYZ"
    action = scenes.key_channels(rig, "Move", channels)
    if interpolation:
        for fc in compat.action_fcurves(action, compat.assigned_slot(rig.animation_data)):
            for point in fc.keyframe_points:
                point.interpolation = interpolation
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = FRAMES
    save_blend(path)
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """``runs(shot, mode)``: (report, what the simulation was given and gave, tails as played), run once."""
    folder = tmp_path_factory.mktemp("adaptive")
    blends, done = {}, {}

    def run(shot: str, mode: str, **extra):
        key = (shot, mode, repr(sorted(extra.items())))
        if key in done:
            return done[key]
        if shot not in blends:
            blends[shot] = build(folder / f"{shot}.blend", *SHOTS[shot])
        out = folder / f"{shot}-{mode}-{len(done)}.blend"
        config = folder / f"{out.stem}.yaml"
        colliders = ["paddle"] if shot == "paddle" else []
        config.write_text(yaml.safe_dump({
            "input": str(blends[shot]), "output": str(out), "frame_range": list(FRAMES),
            "chains": {"tail": TAIL}, "colliders": {"paddle": [SPHERE]},
            "pipeline": [{"pass": "dynamics", **PARAMS, "colliders": colliders, "evaluate": mode, **extra}]}))
        given = {}
        real = dynamics.simulate

        def recording(parent_world, rest, basis, length, *args, **options):  # the real simulation, inputs kept
            result = real(parent_world, rest, basis, length, *args, **options)
            given.update(parent=parent_world, rest=rest, basis=basis, length=length, colliders=args[8],
                         tail=result.tail)
            return result

        dynamics.simulate = recording
        try:
            cfg = load_config(config)
            report = apply(cfg, Paths(cfg.input, cfg.output, None))
        finally:
            dynamics.simulate = real
        done[key] = report["passes"][0], given, played(out)
        return done[key]

    return run


def played(path) -> np.ndarray:
    """Every tail bone's tail (world, m) at every whole frame as Blender plays ``path``: (F, 4, 3)."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects["Rig"]
    out = []
    for frame in range(FRAMES[0], FRAMES[1] + 1):
        bpy.context.scene.frame_set(frame)
        out.append([tuple(rig.matrix_world @ rig.pose.bones[b].tail) for b in TAIL])
    return np.array(out)


def distance(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """RMS and max of the distances between matching points (..., 3)."""
    d = np.linalg.norm(a - b, axis=-1)
    return float(np.sqrt(np.mean(d**2))), float(d.max())


def animated_tails(given) -> np.ndarray:
    """The tail joints as animated (forward kinematics, no spring) from what the simulation was given: (S, N, 3)."""
    world = given["parent"][:, 0]
    out = []
    for j in range(given["rest"].shape[1]):
        world = world @ given["rest"][0, j] @ given["basis"][:, 0, j]
        out.append((world @ np.array([0.0, given["length"][0, j], 0.0, 1.0]))[:, :3])
    return np.stack(out, axis=1)


@pytest.mark.parametrize("shot", list(SHOTS))
def test_adaptive_stays_within_half_a_millimetre_of_exact_evaluation(runs, shot):
    exact_pass, exact, exact_played = runs(shot, "steps")
    pass_, got, got_played = runs(shot, "adaptive")
    assert exact["tail"].shape == got["tail"].shape
    rms, most = distance(got["tail"][:, 0], exact["tail"][:, 0])
    assert rms <= RMS_M and most <= MAX_M, f"{shot}, simulated steps: RMS {rms:.3g} m, max {most:.3g} m"
    rms, most = distance(got_played, exact_played)
    assert rms <= RMS_M and most <= MAX_M, f"{shot}, as played: RMS {rms:.3g} m, max {most:.3g} m"
    moved = np.linalg.norm(exact_played - exact_played[0], axis=-1).max()
    assert shot == "still" or moved > 0.02  # the shot moves the tail: there was something to get wrong


@pytest.mark.parametrize("shot", ["still", "steady"])
def test_a_still_body_or_one_at_constant_velocity_needs_no_step_evaluated(runs, shot):
    pass_, _, _ = runs(shot, "adaptive")
    assert pass_["timings_s"]["evaluated_subframes"] == 0
    assert pass_["chains"]["tail"]["interpolation_error_m"] < 1e-6  # (float32 matrices)


@pytest.mark.parametrize("shot", ["kinked", "stepped", "spin", "paddle"])
def test_a_body_whose_motion_changes_at_once_gets_steps_evaluated(runs, shot):
    pass_, _, _ = runs(shot, "adaptive")
    evaluated = pass_["timings_s"]["evaluated_subframes"]
    steps = pass_["chains"]["tail"]["steps"]
    assert evaluated > 0
    if shot in ("kinked", "stepped"):
        assert evaluated < steps / 2  # only around the changes
    tolerance = dynamics.DynamicsParams().evaluate_tolerance
    assert pass_["chains"]["tail"]["interpolation_error_m"] <= tolerance  # the estimate where it interpolated


@pytest.mark.parametrize("shot", list(SHOTS))
def test_the_reported_estimate_is_not_under_the_measured_interpolation_error(runs, shot):
    """``evaluate: frames`` interpolates every step between frames: what it gave the simulation against what
    exact evaluation did, at the tail joints as animated and at the collider's centre (to 1e-6 m: Blender's
    matrices are float32)."""
    _, exact, _ = runs(shot, "steps")
    pass_, interpolated, _ = runs(shot, "frames")
    estimate = pass_["chains"]["tail"]["interpolation_error_m"]
    measured = np.linalg.norm(animated_tails(interpolated) - animated_tails(exact), axis=-1).max()
    if shot == "paddle":
        centre = np.array([*SPHERE["offset"], 1.0])
        off = np.linalg.norm((interpolated["colliders"] @ centre - exact["colliders"] @ centre)[..., :3], axis=-1)
        measured = max(measured, off.max())
        assert off.max() > 1e-3  # the collider is what moves fast here
    assert estimate >= measured - 1e-6, f"{shot}: estimate {estimate:.3g} m < measured {measured:.3g} m"
    assert shot in ("still", "steady") or measured > 2e-4  # a shot where interpolating is off


def test_interpolating_every_step_of_the_kinked_shot_is_off_by_more_than_adaptive_keeps(runs):
    _, exact, exact_played = runs("kinked", "steps")
    _, frames, frames_played = runs("kinked", "frames")
    _, adaptive, adaptive_played = runs("kinked", "adaptive")
    off = distance(frames["tail"][:, 0], exact["tail"][:, 0])[1]
    kept = distance(adaptive["tail"][:, 0], exact["tail"][:, 0])[1]
    assert off > MAX_M and off > 5 * kept, (off, kept)


def test_a_collider_on_a_fast_bone_is_followed_exactly(runs):
    """A still chain beside a fast paddle: the steps evaluated are for the collider, and the tail touches it."""
    pass_, _, _ = runs("paddle", "adaptive")
    assert pass_["chains"]["tail"]["contacts"]["paddle"] > 0
    assert pass_["timings_s"]["evaluated_subframes"] > 0
    none, _, _ = runs("paddle", "adaptive", colliders=[])  # the same shot, the collider left out
    assert none["timings_s"]["evaluated_subframes"] == 0
