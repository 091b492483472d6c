"""Build the benchmark's scenes with this interpreter's bpy: ``python bench/build.py --out DIR [--no-rigify]``.

- ``chain5.blend``: ``examples/scenes.build_chain5`` (the paper's 5-bone chain, one
  action per scenario plus ``<scenario>_ref``).
- ``rigify.blend``: ``examples/rigify_scene.build_rigify`` (rigify human rig ``Rig``,
  action ``Perform``), plus one reference action ``<scenario>_ref`` per Table 3
  scenario, keyed on that scenario's chains the way ``scenes.reference_keys`` keys
  the 5-bone chain's references (each bone dragged 2 frames per chain index, an
  overshoot key after every move).

Writes ``DIR/scenes.json``: per scene its file, bones and parents, keyed bones and
F-Curve/key counts (the whole-rig chains are made from it). Leaves with
``os._exit`` (Blender may crash at interpreter exit after rigify).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "examples"))
sys.path.insert(0, str(HERE))

import bpy  # noqa: E402
import scenarios  # noqa: E402
import scenes  # noqa: E402  (examples/scenes.py)

from overlap_cli.blend import compat  # noqa: E402
from overlap_cli.blend.fcurves import read_keys  # noqa: E402
from overlap_cli.blend.scene import open_blend, save_blend  # noqa: E402
from overlap_cli.curves import parse_bone_path  # noqa: E402


def describe(path: Path, action_name: str | None) -> dict:
    """Bones, parents, keyed bones and counts of the armature 'Rig' in the (open) file ``path``."""
    rig = bpy.data.objects[scenarios.RIG]
    anim = rig.animation_data
    action = bpy.data.actions[action_name] if action_name else anim.action
    fcurves = compat.action_fcurves(action, compat.assigned_slot(anim) if anim.action == action else None)
    keyed, props = set(), {}
    for fc in fcurves:
        parsed = parse_bone_path(fc.data_path)
        if parsed and len(fc.keyframe_points):
            keyed.add(parsed[0])
            props[parsed[1]] = props.get(parsed[1], 0) + 1
    bones = [b.name for b in rig.data.bones]
    return {
        "file": str(path), "armature": rig.name, "bones": bones,
        "parents": {b.name: (b.parent.name if b.parent else None) for b in rig.data.bones},
        "keyed_bones": [b for b in bones if b in keyed], "action": action.name,
        "fcurves": len(fcurves), "fcurves_by_property": props,
        "keys": sum(len(fc.keyframe_points) for fc in fcurves),
        "actions": sorted(a.name for a in bpy.data.actions),
    }


def add_rigify_references(path: Path) -> None:
    open_blend(path)
    rig = bpy.data.objects[scenarios.RIG]
    perform = bpy.data.actions[scenarios.RIG_ACTION]
    slot = compat.assigned_slot(rig.animation_data)
    by_bone: dict[str, list] = {}
    for fc in compat.action_fcurves(perform, slot):
        parsed = parse_bone_path(fc.data_path)
        if parsed:
            by_bone.setdefault(parsed[0], []).append((parsed[1], fc.array_index, read_keys(fc)["co"]))
    for scenario, chains in scenarios.RIGIFY_CHAINS.items():
        channels = []
        for bones in chains.values():
            for index, bone in enumerate(bones):
                for prop, array_index, co in by_bone[bone]:
                    times, values = scenes.reference_keys(list(co[:, 0]), list(co[:, 1]), index)
                    channels.append((bone, prop, array_index, times, values))
        scenes.key_channels(rig, scenarios.REFERENCE_OF[scenario], channels)  # assigns it to the rig ...
    compat.assign_action(rig, perform, compat.slot_identifier(slot))  # ... so give the rig its action back
    save_blend(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--no-rigify", action="store_true")
    parser.add_argument("--frames", type=int, default=scenarios.RIG_FRAMES)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    info = {"blender": bpy.app.version_string, "scenes": {}}
    started = time.perf_counter()
    chain5 = scenes.build_chain5(args.out / "chain5.blend")
    open_blend(chain5)
    info["scenes"]["chain5"] = {**describe(chain5, None), "build_s": time.perf_counter() - started}
    if not args.no_rigify:
        import rigify_scene  # examples/rigify_scene.py

        started = time.perf_counter()
        rig = rigify_scene.build_rigify(args.out / "rigify.blend", args.frames)
        add_rigify_references(rig)
        open_blend(rig)
        info["scenes"]["rigify"] = {**describe(rig, scenarios.RIG_ACTION), "build_s": time.perf_counter() - started}
    (args.out / "scenes.json").write_text(json.dumps(info, indent=1))
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
