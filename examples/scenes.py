"""Build the example and test scenes with bpy (run through build_scenes.py or the test fixtures).

Everything is made in code, so the scenes are reproducible on every Blender version:
- ``build_chain5``: the paper's 5-bone chain, one action per scenario of its
  Table 3, each with a hand-keyed reference action ``<name>_ref``.
"""

from __future__ import annotations

import math
from pathlib import Path

import bpy

from overlap_cli.blend import compat
from overlap_cli.blend.fcurves import write_keys
from overlap_cli.blend.scene import save_blend
from overlap_cli.curves import new_keys
from overlap_cli.stdio import captured_blender_output

CHAIN5 = [f"chain.{i:03d}" for i in range(5)]

# scenario -> (key frames, per-bone values of rotation_euler[0] in radians, one row per bone root-first)
_w = [(i + 1) / 5 for i in range(5)]
SCENARIOS = {
    # walk-cycle arm swing: the whole arm swings back and forth
    "ArmSwing": ([1, 40, 80, 120], [[0.5 * w, -0.5 * w, 0.5 * w, -0.5 * w] for w in _w]),
    # quick bow & rise: the spine bends forward, holds, rises
    "BowRise": ([1, 30, 60, 120], [[0.0, 0.9 * w, 0.9 * w, 0.0] for w in _w]),
    # abrupt head turn: the neck base holds, the upper bones snap round between 24 and 48
    "HeadTurn": ([1, 24, 48, 120], [[0.0, 0.0, 0.0, 0.0]] + [[0.0, 0.0, 1.0, 1.0] for _ in range(4)]),
    # relaxed fingers: slow curl and release over 250 frames
    "Fingers": ([1, 60, 150, 250], [[0.0, 0.7 * w, 0.2 * w, 0.5 * w] for w in _w]),
    # impact reaction: rest, sudden hit at frame 100, recovery
    "Impact": ([1, 100, 106, 250], [[0.0, 0.0, 1.2 * w, 0.3 * w] for w in _w]),
}
# How the reference ("an animator's hand-keyed follow-through") is made: each bone's
# keys drag REF_DRAG_FRAMES * i frames behind the root, and every move of more than
# 0.05 rad gets one overshoot key REF_OVERSHOOT_FRAMES after the arrival at +12 %.
REF_DRAG_FRAMES = 2.0
REF_OVERSHOOT_FRAMES = 4.0
REF_OVERSHOOT = 0.12


def reset_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps = 24
    scene.render.fps_base = 1.0


def new_chain_armature(name: str, bones: list[str], length: float = 0.5):
    """An armature object with ``bones`` connected in a line (root first), Euler XYZ rotation."""
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    parent = None
    for i, bone in enumerate(bones):
        eb = data.edit_bones.new(bone)
        eb.head = (0.0, 0.0, i * length)
        eb.tail = (0.0, 0.0, (i + 1) * length)
        if parent is not None:
            eb.parent = parent
            eb.use_connect = True
        parent = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    for pb in obj.pose.bones:
        pb.rotation_mode = "XYZ"
    return obj


def key_channels(obj, action_name: str, channels: list[tuple[str, str, int, list[float], list[float]]]):
    """Create ``action_name`` on ``obj`` with Bezier/auto-clamped keys: (bone, prop, index, frames, values)."""
    action = bpy.data.actions.new(action_name)
    action.use_fake_user = True
    writer = compat.ChannelWriter(obj, action)
    for bone, prop, index, frames, values in channels:
        fc = writer.new(f'pose.bones["{bone}"].{prop}', index, bone)
        write_keys(fc, new_keys(frames, values), recalc_handles=True)
    return action


def reference_keys(frames: list[float], values: list[float], index: int) -> tuple[list[float], list[float]]:
    """The hand-keyed follow-through of one bone's channel (see REF_* above)."""
    times = [f + REF_DRAG_FRAMES * index for f in frames]
    out_t, out_v = [times[0]], [values[0]]
    for j in range(1, len(times)):
        out_t.append(times[j])
        out_v.append(values[j])
        delta = values[j] - values[j - 1]
        next_t = times[j + 1] if j + 1 < len(times) else math.inf
        if abs(delta) > 0.05 and times[j] + REF_OVERSHOOT_FRAMES < next_t - 1:
            out_t.append(times[j] + REF_OVERSHOOT_FRAMES)
            out_v.append(values[j] + REF_OVERSHOOT * delta)
    order = sorted(range(len(out_t)), key=out_t.__getitem__)
    return [out_t[k] for k in order], [out_v[k] for k in order]


# A seamless 24-frame walk-cycle swing (first key == last key), looped with a Cycles modifier.
WALK_LOOP = ([1, 7, 13, 19, 25], [[0.5 * w, 0.0, -0.5 * w, 0.0, 0.5 * w] for w in _w])


def build_chain5(path: Path) -> Path:
    """The paper's 5-bone chain: armature 'Rig', one action per scenario plus '<scenario>_ref', and 'WalkLoop'."""
    reset_scene()
    rig = new_chain_armature("Rig", CHAIN5)
    for scenario, (frames, rows) in SCENARIOS.items():
        key_channels(rig, f"{scenario}_ref", [
            (bone, "rotation_euler", 0, *reference_keys(frames, row, i)) for i, (bone, row) in enumerate(zip(CHAIN5, rows))
        ])
        key_channels(rig, scenario, [(bone, "rotation_euler", 0, frames, row) for bone, row in zip(CHAIN5, rows)])
    frames, rows = WALK_LOOP
    loop = key_channels(rig, "WalkLoop", [(bone, "rotation_euler", 0, frames, row) for bone, row in zip(CHAIN5, rows)])
    slot = loop.slots[0] if compat.LAYERED else None
    for fc in compat.action_fcurves(loop, slot):
        fc.modifiers.new("CYCLES")
    compat.assign_action(rig, bpy.data.actions["HeadTurn"])
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, 120
    save_blend(path)
    return path


# The chain5 actions the examples process besides the one chain5.blend plays (HeadTurn): each example reads a copy
# of chain5 that plays its action, data/chain5_<action, lower case>.blend (played_copies).
PLAYED_BY_EXAMPLES = ("ArmSwing", "BowRise", "Fingers", "Impact", "WalkLoop")


def played_copies(source: Path, folder: Path) -> list[Path]:
    """``folder/chain5_<action>.blend`` for each of PLAYED_BY_EXAMPLES: ``source`` playing that action."""
    return [playing(source, folder / f"chain5_{action.lower()}.blend", action) for action in PLAYED_BY_EXAMPLES]


def playing(source: Path, path: Path, action: str) -> Path:
    """``source`` saved as ``path`` with its armature 'Rig' playing ``action`` (e.g. chain5 playing 'Fingers'):
    an example that processes that action then gets no "does not play action" warning."""
    with captured_blender_output():  # "Read blend: ..."
        bpy.ops.wm.open_mainfile(filepath=str(source), load_ui=False)
    compat.assign_action(bpy.data.objects["Rig"], bpy.data.actions[action])
    save_blend(path)
    return path


FOX_GLB = Path(__file__).resolve().parent / "data" / "khronos_Fox.glb"


def build_fox(path: Path, glb: Path = FOX_GLB) -> Path:
    """The Khronos glTF Fox (data/CREDITS.md) as a .blend: armature 'root', actions 'Survey', 'Walk', 'Run'.

    The glTF importer names actions differently across Blender versions
    ('Survey_root' in 4.2, 'Survey' in 5.x); they are renamed so one config fits all.
    """
    reset_scene()
    with_output = bpy.ops.import_scene.gltf(filepath=str(glb))
    if "FINISHED" not in with_output:
        raise RuntimeError(f"glTF import of {glb} failed: {with_output}")
    for action in bpy.data.actions:
        action.name = action.name.removesuffix("_root")
        action.use_fake_user = True
    compat.assign_action(bpy.data.objects["root"], bpy.data.actions["Survey"])
    save_blend(path)
    return path


CMU_BVH = Path(__file__).resolve().parent / "data" / "cmu_131_03_start_hop_stop.bvh"


def build_mocap(path: Path, bvh: Path = CMU_BVH) -> Path:
    """CMU mocap subject 131 "start, hop, stop" (data/CREDITS.md): 31 joints, one key per frame at 120 fps.

    The importer sets the scene to the clip's 120 fps and keys Euler rotations in each joint's BVH order.
    """
    reset_scene()
    result = bpy.ops.import_anim.bvh(filepath=str(bvh), update_scene_fps=True, update_scene_duration=True)
    if "FINISHED" not in result:
        raise RuntimeError(f"BVH import of {bvh} failed: {result}")
    rig = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    rig.name = "Mocap"
    rig.animation_data.action.name = "Hop"
    rig.animation_data.action.use_fake_user = True
    save_blend(path)
    return path


TAIL4 = [f"tail.{i:03d}" for i in range(4)]
# The tail bones' rotation modes: one of each kind, so a test sees every conversion.
TAIL4_MODES = ("QUATERNION", "XYZ", "ZXY", "AXIS_ANGLE")
# The body's motion in seconds: (time s, location x m, rotation z rad) -- a turn one way, then the other.
BODY_MOTION = [(0.0, 0.0, 0.0), (0.5, 0.3, 0.9), (1.0, 0.5, -0.6), (1.5, 0.2, 0.4), (2.0, 0.0, 0.0)]


def build_swing_tail(path: Path, fps: int = 60) -> Path:
    """A keyed 'body' bone turning and sliding, with an unkeyed 4-bone tail 'tail.000'..'tail.003' behind it.

    Armature 'Rig', action 'Swing' (keys only on 'body', at BODY_MOTION's seconds * fps),
    bone 'body' lying along +Y at 1 m height, the tail hanging back along -Y
    (0.25 m bones, each parented and connected to the one before, the first to
    'body'), the tail bones' rotation modes TAIL4_MODES. ``fps`` sets the scene
    rate and where the keys fall, so every rate plays the same motion in seconds.
    """
    reset_scene()
    scene = bpy.context.scene
    scene.render.fps = fps
    data = bpy.data.armatures.new("Rig")
    rig = bpy.data.objects.new("Rig", data)
    scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    body = data.edit_bones.new("body")
    body.head, body.tail = (0.0, 0.0, 1.0), (0.0, 0.3, 1.0)
    parent = body
    for i, name in enumerate(TAIL4):
        eb = data.edit_bones.new(name)
        eb.head, eb.tail = (0.0, -0.25 * i, 1.0), (0.0, -0.25 * (i + 1), 1.0)
        eb.parent = parent
        eb.use_connect = i > 0
        parent = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    rig.pose.bones["body"].rotation_mode = "XYZ"
    for name, mode in zip(TAIL4, TAIL4_MODES):
        rig.pose.bones[name].rotation_mode = mode
    frames = [1 + t * fps for t, _, _ in BODY_MOTION]
    key_channels(rig, "Swing", [("body", "location", 0, frames, [x for _, x, _ in BODY_MOTION]),
                                ("body", "rotation_euler", 2, frames, [z for _, _, z in BODY_MOTION])])
    scene.frame_start, scene.frame_end = 1, int(frames[-1])
    save_blend(path)
    return path


FOX_TAIL = ("b_Tail01_012", "b_Tail02_013", "b_Tail03_014")


def build_fox_untailed(path: Path, glb: Path = FOX_GLB) -> Path:
    """The Fox of ``build_fox`` with every key of its three tail bones removed: a tail nobody animated.

    Its Unit Scale is set to 0.01 (the model is in centimetres), so metre-based dynamics settings fit it.
    """
    build_fox(path, glb)
    for action in bpy.data.actions:
        slot = action.slots[0] if compat.LAYERED and len(action.slots) else None
        fcurves = compat.action_fcurves(action, slot)
        for fc in [fc for fc in fcurves if any(f'"{bone}"' in fc.data_path for bone in FOX_TAIL)]:
            fcurves.remove(fc)
    bpy.context.scene.unit_settings.scale_length = 0.01  # the Fox is modelled in centimetres (hips 41 units up)
    rig = bpy.data.objects["root"]
    for bone in FOX_TAIL:  # the rest pose, as an unanimated tail has
        pb = rig.pose.bones[bone]
        pb.rotation_quaternion, pb.location, pb.scale = (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)
    save_blend(path)
    return path
