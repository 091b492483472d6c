"""A production-shaped shot, built in code: a character linked from a library and overridden, NLA, two characters.

    python examples/shot_scene.py OUT_FOLDER      # writes OUT_FOLDER/lib/char.blend and OUT_FOLDER/shots/sh010.blend

- ``lib/char.blend``: armature ``Rig`` (the 5-bone chain of ``scenes.build_chain5``) in collection ``Char``.
- ``shots/sh010.blend``: ``Char`` linked from ``//../lib/char.blend`` (a relative path) and made a library
  override; the override ``Rig`` plays the local action ``Shot`` (the head turn of chain5) through an NLA strip
  on track ``Anim``, with no active action; a second, local character ``Fox`` (3-bone tail ``tail.000``..)
  plays its action ``FoxWag`` as its active action.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).resolve().parent))

import scenes  # noqa: E402

from overlap_cli.blend import compat  # noqa: E402

FOX_TAIL = [f"tail.{i:03d}" for i in range(3)]


def build_library(path: Path) -> Path:
    scenes.reset_scene()
    rig = scenes.new_chain_armature("Rig", scenes.CHAIN5)
    collection = bpy.data.collections.new("Char")
    bpy.context.scene.collection.children.link(collection)
    collection.objects.link(rig)
    bpy.context.scene.collection.objects.unlink(rig)
    path.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def build_shot(folder: Path) -> Path:
    """Write the library and the shot under ``folder``; returns the shot's path."""
    library = build_library(folder / "lib" / "char.blend")
    shot = folder / "shots" / "sh010.blend"
    shot.parent.mkdir(parents=True, exist_ok=True)
    scenes.reset_scene()
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))  # saved first, so the library path can be relative
    with bpy.data.libraries.load(str(library), link=True, relative=True) as (_source, target):
        target.collections = ["Char"]
    linked = target.collections[0]
    scene = bpy.context.scene
    scene.collection.children.link(linked)
    linked.override_hierarchy_create(scene, bpy.context.view_layer, do_fully_editable=True)
    rig = next(o for o in bpy.data.objects if o.name == "Rig" and o.library is None)
    frames, rows = scenes.SCENARIOS["HeadTurn"]
    action = scenes.key_channels(rig, "Shot", [(bone, "rotation_euler", 0, frames, row)
                                               for bone, row in zip(scenes.CHAIN5, rows)])
    anim = rig.animation_data
    track = anim.nla_tracks.new()
    track.name = "Anim"
    strip = track.strips.new("Shot", 1, action)
    strip.name = "Shot"
    anim.action = None
    fox = scenes.new_chain_armature("Fox", FOX_TAIL, length=0.2)
    fox.location.x = 2.0
    scenes.key_channels(fox, "FoxWag", [(bone, "rotation_euler", 2, [1, 20, 40, 60], [0.0, 0.6, -0.6, 0.0])
                                        for bone in FOX_TAIL])
    compat.assign_action(fox, bpy.data.actions["FoxWag"])
    scene.frame_start, scene.frame_end = 1, 120
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))
    return shot


if __name__ == "__main__":
    print(build_shot(Path(sys.argv[1]).resolve()))
    sys.stdout.flush()
    os._exit(0)  # Blender may crash or hang at interpreter exit
