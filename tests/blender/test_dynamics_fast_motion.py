"""Swept collision at speed (issue 24 item 1) on a real .blend: a body that spins two turns in half a second and
jumps, its colliders moving at over 5 m/s, a tail hanging from it. With ``collision: vrm`` (the spec's discrete
push) the tail plays inside the sphere, the capsule and the floor; with ``collision: swept`` it plays inside none
of them at any whole frame, and the report says no step ends inside either. What plays is measured by Blender
playing the written file, with mathutils, sharing no code with overlap."""

from __future__ import annotations

import math

import pytest

bpy = pytest.importorskip("bpy")
import scenes  # noqa: E402
from mathutils import Vector  # noqa: E402

from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

TAIL = [f"tail.{i:03d}" for i in range(4)]
FPS = 24
# (in the body's space: the tail lies on the floor 0.43 m below it, its tip whipping round at 9 to 14 m/s)
SPHERE = {"bone": "body", "offset": [-0.245, -0.07, -0.42], "radius": 0.12}
CAPSULE = {"bone": "body", "offset": [-0.07, -0.42, -0.2], "tail": [-0.07, -0.42, -0.5], "radius": 0.07}
FLOOR = {"bone": "root", "offset": [0.0, 0.0, 0.55], "normal": [0.0, 0.0, 1.0]}
SHAPES = {"sphere": SPHERE, "capsule": CAPSULE, "floor": FLOOR}
PARAMS = {"stiffness": [0.6, 0.3], "drag": 0.1, "gravity": 3.0, "hit_radius": 0.02, "step_hz": 60}
HIT = 0.02


def build_spin_and_jump(path):
    """Armature 'Rig': a still 'root', a 'body' 1 m up that spins two turns about Z in half a second, stops dead,
    jumps 0.35 m and lands, and turns back; an unkeyed 4-bone tail (0.25 m bones) along -Y behind it."""
    scenes.reset_scene()
    scene = bpy.context.scene
    scene.render.fps = FPS
    data = bpy.data.armatures.new("Rig")
    rig = bpy.data.objects.new("Rig", data)
    scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    root = data.edit_bones.new("root")
    root.head, root.tail = (0.0, 0.0, 0.0), (0.0, 0.3, 0.0)
    body = data.edit_bones.new("body")
    body.head, body.tail, body.parent = (0.0, 0.0, 1.0), (0.0, 0.3, 1.0), root
    parent = body
    for i, name in enumerate(TAIL):
        eb = data.edit_bones.new(name)
        eb.head, eb.tail = (0.0, -0.25 * i, 1.0), (0.0, -0.25 * (i + 1), 1.0)
        eb.parent, eb.use_connect = parent, i > 0
        parent = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    for pb in rig.pose.bones:
        pb.rotation_mode = "XYZ"
    turn = [1, 13, 25, 37, 49]
    jump = [1, 25, 31, 37, 49]
    scenes.key_channels(rig, "SpinJump", [
        ("body", "rotation_euler", 2, turn, [0.0, 4.0 * math.pi, 4.0 * math.pi, 3.0 * math.pi, 3.0 * math.pi]),
        ("body", "location", 2, jump, [0.0, 0.0, 0.35, 0.0, 0.0])])
    scene.frame_start, scene.frame_end = 1, 49
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.fixture(scope="module")
def spin_blend(tmp_path_factory):
    return build_spin_and_jump(tmp_path_factory.mktemp("fast") / "spin.blend")


def _apply(make_config, blend, out, collision):
    cfg_path = make_config({
        "input": str(blend), "output": str(out), "report": str(out.with_suffix(".json")),
        "chains": {"tail": TAIL},
        "colliders": {name: [shape] for name, shape in SHAPES.items()},
        "pipeline": [{"pass": "dynamics", **PARAMS, "collision": collision, "colliders": list(SHAPES)}],
    }, name=f"{out.stem}.yaml")
    cfg = load_config(cfg_path)
    return apply(cfg, Paths(cfg.input, cfg.output, cfg.report))["passes"][0]


def _distance(shape: dict, local: Vector) -> float:
    """Signed distance of a point in the shape's bone space to the shape (metres; negative inside)."""
    offset = Vector(shape["offset"])
    if "normal" in shape:
        return (local - offset).dot(Vector(shape["normal"]).normalized())
    if "tail" in shape:
        seg = Vector(shape["tail"]) - offset
        t = min(max((local - offset).dot(seg) / seg.length_squared, 0.0), 1.0)
        return (local - (offset + t * seg)).length - shape["radius"]
    return (local - offset).length - shape["radius"]


def played(path) -> dict:
    """Blender plays ``path``: per shape, the deepest a tail is inside it (grown by the joint radius) and the
    frames a tail touches it (within 1e-5 m), and the fastest each shape's origin moves (m/s)."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene = bpy.context.scene
    rig = bpy.data.objects["Rig"]
    depth = dict.fromkeys(SHAPES, -math.inf)
    touching = {name: 0 for name in SHAPES}
    speed, last = dict.fromkeys(SHAPES, 0.0), {}
    for frame in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(frame)
        tails = [rig.matrix_world @ rig.pose.bones[b].tail for b in TAIL]
        for name, shape in SHAPES.items():
            world = rig.matrix_world @ rig.pose.bones[shape["bone"]].matrix
            centre = world @ Vector(shape["offset"])
            if name in last:
                speed[name] = max(speed[name], (centre - last[name]).length * FPS)
            last[name] = centre
            inside = max(HIT - _distance(shape, world.inverted() @ t) for t in tails)
            depth[name] = max(depth[name], inside)
            touching[name] += inside > -1e-5
    return {"depth": depth, "touching": touching, "speed": speed}


def test_a_spinning_jumping_body_never_plays_through_a_swept_tail(spin_blend, tmp_path, make_config):
    old = _apply(make_config, spin_blend, tmp_path / "vrm.blend", "vrm")
    before = played(tmp_path / "vrm.blend")
    assert min(before["speed"]["sphere"], before["speed"]["capsule"]) > 5.0, before["speed"]  # the body is fast
    for name in SHAPES:  # the spec's discrete steps let the tail into each collider
        assert before["depth"][name] > 0.01, (name, before["depth"])
    assert old["chains"]["tail"]["max_penetration_m"] > 0.01

    new = _apply(make_config, spin_blend, tmp_path / "swept.blend", "swept")
    stats = new["chains"]["tail"]
    after = played(tmp_path / "swept.blend")
    for name in SHAPES:
        assert after["depth"][name] < 1e-5, (name, after["depth"])  # at every played frame
        assert stats["contacts"][name] > 0 and after["touching"][name] > 0, (name, stats["contacts"], after)
    assert stats["max_penetration_m"] < 1e-6  # at every step
    assert stats["max_penetration_played_m"] == pytest.approx(max(max(after["depth"].values()), 0.0), abs=1e-5)
    assert stats["contacts_played"] == after["touching"]
    assert new["warnings"] == []  # none plays inside, and no floating-point trouble on the way


def played_between(path, steps_per_frame: int) -> dict:
    """Blender plays ``path`` at the steps between whole frames (``frame_set(f, subframe=j / steps_per_frame)``):
    per shape, the deepest a tail is inside it (grown by the joint radius) and the steps a tail touches it."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene = bpy.context.scene
    rig = bpy.data.objects["Rig"]
    depth = dict.fromkeys(SHAPES, -math.inf)
    touching = {name: 0 for name in SHAPES}
    for frame in range(scene.frame_start, scene.frame_end):
        for j in range(1, steps_per_frame):
            scene.frame_set(frame, subframe=j / steps_per_frame)
            tails = [rig.matrix_world @ rig.pose.bones[b].tail for b in TAIL]
            for name, shape in SHAPES.items():
                world = rig.matrix_world @ rig.pose.bones[shape["bone"]].matrix
                inside = max(HIT - _distance(shape, world.inverted() @ t) for t in tails)
                depth[name] = max(depth[name], inside)
                touching[name] += inside > -1e-5
    return {"depth": depth, "touching": touching}


QUARTERS = {**PARAMS, "step_hz": 4 * FPS, "evaluate": "steps"}  # a step at every quarter frame, each evaluated


def _apply_quarters(make_config, blend, out, **overrides):
    cfg_path = make_config({
        "input": str(blend), "output": str(out), "report": str(out.with_suffix(".json")),
        "chains": {"tail": TAIL},
        "colliders": {name: [shape] for name, shape in SHAPES.items()},
        "pipeline": [{"pass": "dynamics", **QUARTERS, "colliders": list(SHAPES), **overrides}],
    }, name=f"{out.stem}.yaml")
    cfg = load_config(cfg_path)
    return apply(cfg, Paths(cfg.input, cfg.output, cfg.report))["passes"][0]


def test_the_swept_keys_play_outside_every_collider_at_the_steps_between_frames(spin_blend, tmp_path, make_config):
    """Steps at quarter frames, ``subframe_tolerance: 0``: Blender playing the written file at every quarter frame
    finds no tail inside a collider deeper than the skin, and the report's depths and contacts between frames are
    what it finds; the spec's push (vrm, whose keys are the spec's and not added to) plays centimetres inside
    there."""
    old = _apply_quarters(make_config, spin_blend, tmp_path / "vrm.blend", collision="vrm")
    before = played_between(tmp_path / "vrm.blend", 4)
    assert max(before["depth"].values()) > 0.01 and old["chains"]["tail"]["subframe_keys"] == 0
    assert old["chains"]["tail"]["max_penetration_played_subframes_m"] == pytest.approx(
        max(before["depth"].values()), abs=1e-4)

    new = _apply_quarters(make_config, spin_blend, tmp_path / "swept.blend", subframe_tolerance=0.0)
    stats = new["chains"]["tail"]
    after = played_between(tmp_path / "swept.blend", 4)
    for name in SHAPES:
        assert after["depth"][name] < 1e-5, (name, after["depth"])  # (the skin: 2.5e-7 m; float32 keys)
        assert after["touching"][name] > 0, after
    assert stats["subframe_keys"] > 0
    assert stats["max_penetration_played_subframes_m"] == pytest.approx(max(max(after["depth"].values()), 0.0),
                                                                        abs=1e-5)
    assert stats["contacts_played_subframes"] == after["touching"]
    assert max(played(tmp_path / "swept.blend")["depth"].values()) < 1e-5  # and at the whole frames still
    assert new["warnings"] == []


def test_keys_between_frames_go_where_the_keys_play_deeper_than_the_tolerance(spin_blend, tmp_path, make_config):
    """The default ``subframe_tolerance`` (1e-4 m): Blender playing the file at the quarter frames finds the tail no
    deeper than that inside any collider, but deeper than the skin somewhere (the dips the tolerance lets stand),
    with fewer keys between frames than at 0 (measured: 107 against 127 of 144 steps; the deepest 8.4e-5 m)."""
    tolerance = 1e-4
    strict = _apply_quarters(make_config, spin_blend, tmp_path / "strict.blend", subframe_tolerance=0.0)
    loose = _apply_quarters(make_config, spin_blend, tmp_path / "loose.blend")
    stats = loose["chains"]["tail"]
    deepest = max(played_between(tmp_path / "loose.blend", 4)["depth"].values())
    assert 1e-5 < deepest <= tolerance + 1e-6, deepest  # (float32 keys)
    assert stats["max_penetration_played_subframes_m"] <= tolerance
    assert stats["max_penetration_played_subframes_m"] == pytest.approx(deepest, abs=1e-5)
    assert 0 < stats["subframe_keys"] < strict["chains"]["tail"]["subframe_keys"]
    assert loose["warnings"] == []


def _directions(path) -> list:
    """Each tail bone's world direction at each whole frame as Blender plays ``path``."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene, rig = bpy.context.scene, bpy.data.objects["Rig"]
    out = []
    for frame in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(frame)
        out.append([(rig.matrix_world.to_3x3() @ (rig.pose.bones[b].tail - rig.pose.bones[b].head)).normalized()
                    for b in TAIL])
    return out


def test_sparse_keys_are_not_added_to_between_frames_so_they_keep_their_tolerance(spin_blend, tmp_path, make_config):
    """``keys: sparse`` fits few keys to the dense result within its tolerance; a key added between two of them
    where the chain dips into a collider (as dense keys get) would move the curve elsewhere past that tolerance,
    while the report still gave the fit's error (0.77 deg played against 0.2 reported, found by the generated
    shots). Sparse keys are left as fitted: the report's error is what Blender plays against the dense keys."""
    dense = _apply_quarters(make_config, spin_blend, tmp_path / "dense.blend", subframe_tolerance=0.0)
    assert dense["chains"]["tail"]["subframe_keys"] > 0
    sparse = _apply_quarters(make_config, spin_blend, tmp_path / "sparse.blend", keys="sparse", tolerance=0.2,
                             subframe_tolerance=0.0)
    stats = sparse["chains"]["tail"]
    assert stats["subframe_keys"] == 0
    worst = max(math.degrees(a.angle(b)) for fa, fb in zip(_directions(tmp_path / "dense.blend"),
                                                          _directions(tmp_path / "sparse.blend"))
                for a, b in zip(fa, fb))
    assert worst <= 0.2 + 1e-3, worst
    assert stats["sparse_max_direction_error_deg"] == pytest.approx(worst, abs=1e-3)
