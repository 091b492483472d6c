"""A production-rig test scene: the bundled rigify human rig, generated in code and keyed on ~150 controls.

``build_rigify(path)`` makes it headless with pip ``bpy`` (4.2 ... 5.2):

- an empty factory scene (``scenes.reset_scene``), the bundled rigify add-on
  enabled, the human metarig added and generated, the metarig deleted; the
  generated armature object (and its data) is called ``Rig``;
- one action ``Perform`` on ``Rig`` with smooth, deterministic motion (no random
  numbers: every value follows from the bone's index): a few sine-like keys on
  the rotation channels of every control bone in its own rotation mode (all
  four quaternion components, or the three Euler ones; axes the rig locks are
  keyed flat at rest, as Blender's own keying would), and on location for a
  handful of bones. Mechanism and deform bones (``ORG-``, ``DEF-``, ``MCH-``)
  are never keyed, so chains of controls have unkeyed bones between them, as
  in any production rig.

Run directly: ``python examples/rigify_scene.py [OUT.blend] [--frames N]``.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import bpy

from overlap_cli.blend.scene import save_blend

try:
    from scenes import key_channels, reset_scene
except ImportError:  # imported as a file from somewhere else: scenes.py sits beside this file
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from scenes import key_channels, reset_scene

RIG = "Rig"
ACTION = "Perform"
MECHANISM_PREFIXES = ("ORG-", "DEF-", "MCH-")
# Face detail controls left unkeyed (a body-animation pass: the face is animated elsewhere).
_FACE_DETAIL = re.compile(r"^(cheek|lip|nose|brow|chin|jaw\.|tongue\.)")
# Bones that also get location keys (the rig's "handful" of translated controls). The two finger
# tips are rotation-locked: they carry location keys only.
LOCATION_BONES = ("torso", "hips", "chest", "head", "hand_ik.L", "hand_ik.R", "foot_ik.L", "foot_ik.R",
                  "forearm_fk.L", "forearm_fk.R", "f_index.01.L.001", "f_index.01.R.001")


def _rotation_locked(pb) -> bool:
    if pb.rotation_mode == "QUATERNION" or pb.rotation_mode == "AXIS_ANGLE":
        return all(pb.lock_rotation) and pb.lock_rotation_w
    return all(pb.lock_rotation)


def is_control(name: str) -> bool:
    return not name.startswith(MECHANISM_PREFIXES)


def keyed_control_bones(rig) -> tuple[list[str], list[str]]:
    """(bones keyed on rotation, bones keyed on location), in the armature's bone order."""
    rotation, location = [], []
    for pb in rig.pose.bones:
        name = pb.name
        if not is_control(name) or name.startswith("VIS_"):
            continue
        if not _rotation_locked(pb) and not _FACE_DETAIL.match(name):
            rotation.append(name)
        if name in LOCATION_BONES:
            location.append(name)
    return rotation, location


def _key_frames(index: int, frames: int) -> list[float]:
    """A key every 16, 20 or 24 frames (by bone), always one on the first and the last frame."""
    step = 16 + 4 * (index % 3)
    times = list(range(1, frames + 1, step))
    if times[-1] != frames:
        times.append(frames)
    return [float(t) for t in times]


def _wave(index: int, channel: int, times: list[float], amplitude: float) -> list[float]:
    """A smooth, deterministic sine of the bone index and channel, sampled at ``times``."""
    period = 60.0 + 15.0 * ((index + channel) % 5)
    phase = 0.61 * index + 1.1 * channel
    scale = amplitude * (0.5 + 0.5 * ((index * 37 + channel * 11) % 10) / 10.0)
    return [scale * math.sin(2.0 * math.pi * (t - 1.0) / period + phase) for t in times]


def _quaternion_keys(index: int, times: list[float]) -> list[list[float]]:
    """Unit quaternions (w, x, y, z) at ``times``: a rotation about a fixed per-bone axis by a sine angle."""
    axis = (math.sin(1.3 * index + 0.2), math.cos(0.7 * index), math.sin(2.1 * index + 1.0))
    norm = math.sqrt(sum(c * c for c in axis)) or 1.0
    axis = tuple(c / norm for c in axis)
    angles = _wave(index, 0, times, 0.6)
    comps: list[list[float]] = [[], [], [], []]
    for angle in angles:
        half = 0.5 * angle
        comps[0].append(math.cos(half))
        for j in range(3):
            comps[j + 1].append(math.sin(half) * axis[j])
    return comps


def perform_channels(rig, frames: int) -> list[tuple[str, str, int, list[float], list[float]]]:
    """The channels of the ``Perform`` action: (bone, prop, index, frames, values)."""
    rotation, location = keyed_control_bones(rig)
    order = {pb.name: i for i, pb in enumerate(rig.pose.bones)}
    channels = []
    for bone in sorted(set(rotation) | set(location), key=order.__getitem__):
        pb = rig.pose.bones[bone]
        i = order[bone]
        times = _key_frames(i, frames)
        if bone in rotation:
            mode = pb.rotation_mode
            if mode == "QUATERNION":
                for j, values in enumerate(_quaternion_keys(i, times)):
                    channels.append((bone, "rotation_quaternion", j, times, values))
            elif mode == "AXIS_ANGLE":  # not used by rigify, kept for other rigs
                channels.append((bone, "rotation_axis_angle", 0, times, _wave(i, 0, times, 0.6)))
                for j in range(1, 4):
                    channels.append((bone, "rotation_axis_angle", j, times, [1.0 if j == 3 else 0.0] * len(times)))
            else:
                for j in range(3):
                    values = [0.0] * len(times) if pb.lock_rotation[j] else _wave(i, j + 1, times, 0.5)
                    channels.append((bone, "rotation_euler", j, times, values))
        if bone in location:
            for j in range(3):
                values = [0.0] * len(times) if pb.lock_location[j] else _wave(i, j + 4, times, 0.05)
                channels.append((bone, "location", j, times, values))
    return channels


def generate_rig():
    """Enable rigify, add and generate the human metarig, delete the metarig; returns the rig object ``Rig``."""
    import addon_utils

    addon_utils.enable("rigify", default_set=True)
    if not hasattr(bpy.ops.pose, "rigify_generate"):
        raise RuntimeError("the bundled rigify add-on could not be enabled")
    bpy.ops.object.armature_human_metarig_add()
    metarig = bpy.context.view_layer.objects.active
    if bpy.context.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    before = {ob.name for ob in bpy.data.objects}
    result = bpy.ops.pose.rigify_generate()
    if result != {"FINISHED"}:
        raise RuntimeError(f"rigify_generate returned {result}")
    if bpy.context.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    new = [ob for ob in bpy.data.objects if ob.type == "ARMATURE" and ob.name not in before]
    if len(new) != 1:
        raise RuntimeError(f"rigify generated {len(new)} armatures, expected 1")
    rig = new[0]
    meta_data = metarig.data
    bpy.data.objects.remove(metarig, do_unlink=True)
    if meta_data.users == 0:
        bpy.data.armatures.remove(meta_data)
    rig.name = RIG
    rig.data.name = RIG
    bpy.context.view_layer.objects.active = rig
    return rig


def build_rigify(path: Path, frames: int = 250) -> Path:
    """The rigify human rig ``Rig`` with action ``Perform`` over frames 1..``frames``, saved to ``path``."""
    if frames < 2:
        raise ValueError(f"frames must be >= 2 (got {frames})")
    reset_scene()
    rig = generate_rig()
    key_channels(rig, ACTION, perform_channels(rig, frames))
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frames
    save_blend(Path(path))
    return Path(path)


def main() -> None:
    import argparse
    import os
    import time

    parser = argparse.ArgumentParser(description="Write the rigify test scene.")
    parser.add_argument("out", type=Path, nargs="?", default=Path(__file__).resolve().parent / "data" / "rigify.blend")
    parser.add_argument("--frames", type=int, default=250)
    args = parser.parse_args()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    build_rigify(args.out, args.frames)
    print(f"{args.out} ({time.perf_counter() - started:.1f} s)")
    sys.stdout.flush()
    os._exit(0)  # Blender may crash or hang at interpreter exit after rigify


if __name__ == "__main__":
    main()
