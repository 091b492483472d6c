"""``overlap inspect``: what is in a .blend, for writing a config (never changes the file)."""

from __future__ import annotations

from pathlib import Path

from ..blend import BLENDER_VERSION, backup, compat, scene
from ..curves import channel_id

SCHEMA = "overlap.inspect/1"  # overlap_cli/schemas/inspect-1.json


def inspect(path: Path) -> dict:
    """What is in the file: armatures, actions (slots), bones, candidate chains, keyed channels, overlap state."""
    scene.open_blend(path)
    out = {"schema": SCHEMA, "file": str(path), "blender": BLENDER_VERSION, "fps": scene.fps(),
           "armatures": [], "actions": []}
    for action in scene.actions():
        slots = compat.action_slots(action)
        channels = {}
        for slot_id in slots or [None]:
            for fc in compat.action_fcurves(action, compat.find_slot(action, slot_id)):
                channels[channel_id(fc.data_path, fc.array_index)] = len(fc.keyframe_points)
        out["actions"].append({
            "name": action.name, "slots": slots, "frame_range": list(scene.action_frame_range(action)),
            "channels": len(channels), "keys": sum(channels.values()), "keyed_channels": channels,
            "linked": action.library is not None, "overlap": backup.backup_info(action),
        })
    for ob in scene.armatures():
        anim = ob.animation_data
        action = anim.action if anim else None
        skeleton = scene.skeleton_of(ob)
        keyed = scene.keyed_bones(compat.action_fcurves(action, compat.assigned_slot(anim))) if action else set()
        out["armatures"].append({
            "name": ob.name,
            "label": scene.label(ob),  # says which is an override and which its linked original
            "linked": ob.library is not None,
            "bones": len(skeleton.bones),
            "active_action": action.name if action else None,
            "active_slot": compat.slot_identifier(compat.assigned_slot(anim)) if anim else None,
            "hierarchy": {b: skeleton.parents[b] for b in skeleton.bones},
            "keyed_bones": sorted(keyed),
            "candidate_chains": skeleton.unbranched_runs(),
        })
    out["processed"] = any(a["overlap"] for a in out["actions"])
    out["missing_libraries"] = scene.missing_libraries()
    return out
