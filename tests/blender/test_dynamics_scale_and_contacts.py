"""Issue 21, cases 4 and 5: dynamics on a scaled armature object, and the penetration of what plays.

Case 4: every length of a dynamics pass (stiffness, gravity, wind, hit_radius, the
colliders' offsets, tails and radii) is in the armature's own space, so a rig whose
object is scaled in the scene moves as the same rig unscaled, scaled; a
non-uniformly scaled armature object is refused.
Case 5: the report measures contacts and penetration also over the played frames (the
written keys as Blender plays them at each frame), and warns when they cut a collider.

The rigs are built here with bpy, written to .blend and read back; the played
measurements are taken by Blender playing the written file, with mathutils, sharing
no code with overlap.
"""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
import scenes  # noqa: E402
from helpers import file_curves  # noqa: E402
from mathutils import Matrix, Vector  # noqa: E402

from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.errors import InputError  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

TAIL = [f"tail.{i:03d}" for i in range(4)]
FLOOR = {"bone": "root", "offset": [0.0, 0.0, 0.62], "normal": [0.0, 0.0, 1.0]}  # in root's space: world z = 0.62
BALL = {"bone": "body", "offset": [0.0, -0.35, -0.3], "radius": 0.2}
# The body in seconds: (time s, location x, location z, rotation z) -- a turn and a dip, then back.
MOTION = [(0.0, 0.0, 0.0, 0.0), (0.4, 0.4, -0.15, 1.1), (0.8, 0.6, 0.05, -0.8), (1.2, 0.2, -0.1, 0.6),
          (1.6, 0.0, 0.0, 0.0)]


def build_floor_tail(path, scale=(1.0, 1.0, 1.0), fps=24, unit_scale=1.0, turn=0.0, place=(0.0, 0.0, 0.0)):
    """Armature 'Rig' (object scale ``scale``, turned ``turn`` about Z, at ``place``): a still 'root' at the
    origin, a keyed 'body' (1 m up, along +Y) turning, sliding and dipping, and an unkeyed 4-bone tail hanging
    back along -Y (0.25 m bones); the armature modelled in units of ``unit_scale`` m (Unit Scale)."""
    u = 1.0 / unit_scale
    scenes.reset_scene()
    scene = bpy.context.scene
    scene.render.fps = fps
    scene.unit_settings.scale_length = unit_scale
    data = bpy.data.armatures.new("Rig")
    rig = bpy.data.objects.new("Rig", data)
    scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    root = data.edit_bones.new("root")
    root.head, root.tail = (0.0, 0.0, 0.0), (0.0, 0.3 * u, 0.0)
    body = data.edit_bones.new("body")
    body.head, body.tail, body.parent = (0.0, 0.0, u), (0.0, 0.3 * u, u), root
    parent = body
    for i, name in enumerate(TAIL):
        eb = data.edit_bones.new(name)
        eb.head, eb.tail = (0.0, -0.25 * i * u, u), (0.0, -0.25 * (i + 1) * u, u)
        eb.parent, eb.use_connect = parent, i > 0
        parent = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    for pb in rig.pose.bones:
        pb.rotation_mode = "XYZ"
    rig.pose.bones[TAIL[0]].rotation_mode = "QUATERNION"
    rig.scale, rig.rotation_euler[2], rig.location = scale, turn, place
    frames = [1 + t * fps for t, *_ in MOTION]
    scenes.key_channels(rig, "Swing", [("body", "location", 0, frames, [m[1] * u for m in MOTION]),
                                       ("body", "location", 1, frames, [m[2] * u for m in MOTION]),
                                       ("body", "rotation_euler", 2, frames, [m[3] for m in MOTION])])
    scene.frame_start, scene.frame_end = 1, int(frames[-1])
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def _apply(make_config, blend, out, colliders, params):
    cfg_path = make_config({
        "input": str(blend), "output": str(out), "report": str(out.with_suffix(".json")),
        "chains": {"tail": TAIL},
        "colliders": colliders,
        "pipeline": [{"pass": "dynamics", **params, "colliders": list(colliders)}],
    }, name=f"{out.stem}.yaml")
    cfg = load_config(cfg_path)
    return apply(cfg, Paths(cfg.input, cfg.output, cfg.report))


def played(path, shapes: list[dict], hit_radius, unit: float = 1.0) -> dict:
    """Blender plays ``path``: world tails (frames, bones, 3), the object's scale (``size``) and, per shape, the
    deepest a tail is inside it and the frames with a tail on or inside it (within 1e-5 m), lengths in metres of
    the armature's space (world lengths divided by the object's scale, times ``unit``, metres per unit: what a
    length of the config means). ``hit_radius``: a number or ``[root, tip]``."""
    hits = [hit_radius[0] + (hit_radius[1] - hit_radius[0]) * i / (len(TAIL) - 1) if isinstance(hit_radius, list)
            else hit_radius for i in range(len(TAIL))]
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene = bpy.context.scene
    rig = bpy.data.objects["Rig"]
    size = rig.matrix_world.to_scale()[0]
    tails, depth, touching = [], [0.0] * len(shapes), [set() for _ in shapes]
    for frame in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(frame)
        row = [rig.matrix_world @ rig.pose.bones[b].tail for b in TAIL]
        tails.append([tuple(t) for t in row])
        for k, shape in enumerate(shapes):
            world = rig.matrix_world @ rig.pose.bones[shape["bone"]].matrix
            inside = []
            for t, hit in zip(row, hits):
                local = (world.inverted() @ t) * unit  # the shape's space in metres: where the config's lengths are
                if "normal" in shape:
                    d = (local - Vector(shape["offset"])).dot(Vector(shape["normal"]).normalized())
                else:
                    d = (local - Vector(shape["offset"])).length - shape["radius"]
                inside.append(hit - d)
            depth[k] = max(depth[k], max(inside))
            if max(inside) > -1e-5:
                touching[k].add(frame)
    return {"tails": np.array(tails), "size": size, "depth": depth, "touching": [len(t) for t in touching],
            "touching_frames": touching}


def _rotation_keys(path) -> dict:
    """Every written key value of the tail's rotation channels: (data path, index) -> values."""
    return {(k[1], k[2]): v["co"][:, 1] for k, v in file_curves(path).items() if "tail." in k[1]}


def _stats(report) -> dict:
    return report["passes"][0]["chains"]["tail"]


CAPSULE = {"bone": "body", "offset": [0.25, -0.2, -0.1], "tail": [0.25, -0.7, -0.2], "radius": 0.06}
SCALE_PARAMS = {"stiffness": [0.5, 0.2], "drag": 0.2, "gravity": 4.0, "hit_radius": [0.01, 0.03], "step_hz": 60}


@pytest.mark.parametrize("variant", ["scaled", "scaled, turned, moved", "scaled, unit scale", "looping"])
def test_a_scaled_armature_moves_as_the_same_rig_unscaled(variant, tmp_path, make_config):
    """Object scale 0.01: every length of the pass (stiffness, gravity, wind, hit_radius, the colliders' offsets,
    tails and radii, the loop's settle tolerance) is in the armature's space, so the same keys are written, the
    same contacts counted and, as Blender plays it, the same motion relative to the rig's size."""
    turn = 0.7 if "turned" in variant else 0.0
    unit = 0.01 if "unit scale" in variant else 1.0  # the rig modelled in centimetres: Unit Scale 0.01
    wind_dir = [float(np.cos(turn)), float(np.sin(turn)), 0.0]  # world x, turned with the object
    gusts = 0.0 if turn else 0.5  # (gusts are along the world's axes: not the same once the rig is turned)
    params = {**SCALE_PARAMS, "wind": {"dir": [1.0, 0.0, 0.0], "strength": 0.6, "turbulence": gusts, "seed": 4}}
    if variant == "looping":
        params["cyclic"] = True
    colliders = {"floor": [FLOOR], "body": [BALL, CAPSULE]}
    shapes = [FLOOR, BALL, CAPSULE]
    plain = build_floor_tail(tmp_path / "plain.blend")
    reference = _apply(make_config, plain, tmp_path / "plain.out.blend", colliders, params)
    seen = played(tmp_path / "plain.out.blend", shapes, SCALE_PARAMS["hit_radius"])

    place = (3.0, -2.0, 0.5) if turn or unit != 1.0 else (0.0, 0.0, 0.0)
    scaled = build_floor_tail(tmp_path / "scaled.blend", scale=(0.01,) * 3, unit_scale=unit, turn=turn, place=place)
    params["wind"]["dir"] = wind_dir
    report = _apply(make_config, scaled, tmp_path / "scaled.out.blend", colliders, params)
    got = played(tmp_path / "scaled.out.blend", shapes, SCALE_PARAMS["hit_radius"], unit)

    a, b = _stats(reference), _stats(report)
    assert b["contacts"] == a["contacts"] and a["contacts"]["floor"] > 10 and a["contacts"]["body"] > 0
    assert b["max_penetration_m"] == pytest.approx(a["max_penetration_m"], rel=1e-5, abs=1e-9)
    if variant == "looping":
        assert b["warmup_cycles"] == a["warmup_cycles"]
        assert b["start_state_change_m"] == pytest.approx(a["start_state_change_m"], rel=1e-3, abs=1e-12)
        assert b["seam_error_m"] == pytest.approx(a["seam_error_m"], rel=1e-3, abs=1e-9)
    keys_a, keys_b = _rotation_keys(tmp_path / "plain.out.blend"), _rotation_keys(tmp_path / "scaled.out.blend")
    assert keys_a.keys() == keys_b.keys() and keys_a
    worst = max(float(np.abs(keys_a[k] - keys_b[k]).max()) for k in keys_a)
    assert worst < 1e-5, worst  # the same rotations (float32 keys)
    # as Blender plays both: the same tails relative to the rig's size, the same contacts, nothing through the floor
    turn_back = Matrix.Rotation(-turn, 3, "Z")
    relative = np.array([[turn_back @ (Vector(t) - Vector(place)) for t in row] for row in got["tails"]]) / got[
        "size"] * unit
    assert np.abs(relative - seen["tails"]).max() < (1e-4 if any(place) else 1e-5)  # float32 world positions
    assert got["touching"] == seen["touching"] and seen["touching"][0] > 10
    assert got["depth"] == pytest.approx(seen["depth"], abs=1e-5)
    assert b["max_penetration_played_m"] == pytest.approx(max(got["depth"]), abs=1e-5)
    body = got["touching_frames"][1] | got["touching_frames"][2]  # the group: a frame touching either shape
    assert b["contacts_played"] == {"floor": got["touching"][0], "body": len(body)}
    assert a["contacts_played"] == b["contacts_played"]


def test_an_unevenly_scaled_armature_object_is_refused(tmp_path, make_config):
    blend = build_floor_tail(tmp_path / "uneven.blend", scale=(0.01, 0.01, 0.02))
    with pytest.raises(InputError, match=r"scaled unevenly \(0\.01, 0\.01, 0\.02\) at frame 1.*Apply > Scale"):
        _apply(make_config, blend, tmp_path / "uneven.out.blend", {"floor": [FLOOR]}, SCALE_PARAMS)


def _through_ball(make_config, tmp_path, blend, params):
    """A small sphere on the still root where the whipping tail's tip passes at a frame between two steps
    (60 Hz steps on 24 fps: every other frame), a little off the tip's path: at the steps the tip is well clear
    of it, at the frame it plays inside."""
    free = tmp_path / "free.out.blend"
    _apply(make_config, blend, free, {}, params)
    tails = played(free, [], 0.0)["tails"]
    tip, head = tails[:, 3], tails[:, 2]
    speed = np.linalg.norm(tip[2:] - tip[:-2], axis=1)
    i = max(range(1, len(tip) - 1, 2), key=lambda f: speed[f - 1])  # index = frame - 1: odd, between steps
    across = np.cross(tip[i] - head[i], tip[i + 1] - tip[i - 1])
    centre = tip[i] + 0.015 * across / np.linalg.norm(across)
    return {"bone": "root", "offset": [float(x) for x in centre], "radius": 0.03}, i + 1


THROUGH_PARAMS = {"stiffness": 0.5, "drag": 0.2, "gravity": 1.0, "hit_radius": 0.0, "step_hz": 60,
                  "collision": "vrm"}  # (the spec's steps: swept finds the contact on the way between them)


def test_the_report_says_what_plays_and_a_frame_between_steps_plays_out_of_the_collider(tmp_path, make_config):
    blend = build_floor_tail(tmp_path / "through.blend")
    ball, frame = _through_ball(make_config, tmp_path, blend, THROUGH_PARAMS)
    out = tmp_path / "through.out.blend"
    report = _apply(make_config, blend, out, {"ball": [ball]}, THROUGH_PARAMS)
    stats = _stats(report)
    assert stats["contacts"] == {"ball": 0} and stats["max_penetration_m"] == 0.0  # the steps never touch it
    got = played(out, [ball], 0.0)
    assert got["touching"][0] >= 1  # the frame between the steps was pushed out: it touches the sphere
    assert got["depth"][0] < 1e-4, f"plays {got['depth'][0]:.4f} m inside the sphere at frame {frame}"
    assert stats["contacts_played"] == {"ball": got["touching"][0]}
    assert stats["max_penetration_played_m"] == pytest.approx(max(got["depth"][0], 0.0), abs=1e-5)


@pytest.mark.parametrize("keys", ["dense", "sparse"])
def test_a_chain_that_plays_inside_a_collider_is_reported_as_played_and_warned(keys, tmp_path, make_config):
    """The steps' push-then-keep-the-length (the spec's) leaves the tail inside the floor and the ball: the report
    gives the depth Blender plays, the frames that touch, and a warning."""
    blend = build_floor_tail(tmp_path / "inside.blend")
    params = {"stiffness": 0.3, "drag": 0.2, "gravity": 4.0, "hit_radius": 0.02, "step_hz": 60, "keys": keys,
              "collision": "vrm"}
    out = tmp_path / "inside.out.blend"
    report = _apply(make_config, blend, out, {"floor": [FLOOR], "ball": [BALL]}, params)
    got = played(out, [FLOOR, BALL], 0.02)
    stats = _stats(report)
    assert stats["contacts_played"] == {"floor": got["touching"][0], "ball": got["touching"][1]}
    assert got["touching"][0] > 10
    assert stats["max_penetration_played_m"] == pytest.approx(max(got["depth"]), abs=1e-5)
    assert max(got["depth"]) > 1e-2
    group = "floor" if got["depth"][0] >= got["depth"][1] else "ball"
    warned = [w for w in report["passes"][0]["warnings"] if "plays inside collider" in w and "between frames" not in w]
    assert len(warned) == 1 and f"group {group!r}" in warned[0], report["passes"][0]["warnings"]
    assert f"{max(got['depth']):.3g} m deep" in warned[0]
