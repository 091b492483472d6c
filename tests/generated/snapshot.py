"""A whole-file snapshot read straight from bpy's RNA, sharing nothing with overlap's readers.

``snapshot()`` reads the open file: every action (every layer, strip, channelbag and slot, or the old
``Action.fcurves``) with every F-Curve's keys, key attributes, sampled points, curve settings and modifiers; every object with
its RNA properties, pose bones, constraints, modifiers, vertex groups, animation data and NLA; armatures' bones;
meshes' vertices; the scene's frame settings, rate and units. Values are plain tuples, so two snapshots compare
with ``==`` and ``diff()`` names what differs.
"""

from __future__ import annotations

import math

import bpy

LAYERED = "slots" in bpy.types.Action.bl_rna.properties
KEY_ATTRS = ("co", "handle_left", "handle_right", "interpolation", "handle_left_type", "handle_right_type",
             "easing", "back", "amplitude", "period", "type", "select_control_point", "select_left_handle",
             "select_right_handle")
# Evaluation results, not data: what a frame change or a depsgraph update writes.
VOLATILE = {"matrix_world", "matrix_local", "matrix_basis", "matrix_parent_inverse", "matrix", "matrix_channel",
            "head", "tail", "location", "rotation_euler", "rotation_quaternion", "rotation_axis_angle", "scale",
            "delta_location", "is_evaluated", "session_uid", "users", "is_runtime_data", "original", "bound_box",
            "dimensions", "mode", "is_in_void", "is_active", "is_valid", "length", "x_axis", "y_axis", "z_axis",
            "is_missing", "name_full", "id_type", "tag", "is_library_indirect", "is_embedded_data",
            "use_extra_user", "is_editmode", "is_override_data", "use_fake_user_"}


def _value(v):
    if isinstance(v, float):
        return v if math.isfinite(v) else repr(v)
    if isinstance(v, (int, str, bool)) or v is None:
        return v
    if isinstance(v, bpy.types.ID):
        return ("ID", type(v).__name__, v.name)
    if hasattr(v, "__len__") and not isinstance(v, bpy.types.bpy_struct):
        try:
            return tuple(_value(x) for x in v)
        except TypeError:
            return repr(v)
    if isinstance(v, set):
        return tuple(sorted(v))
    return None  # a nested struct: read explicitly where it matters


def rna(struct, skip: set[str] = frozenset(), volatile: bool = True) -> dict:
    """Every plain property (numbers, strings, enums, flags, arrays, ID pointers) of ``struct``."""
    out = {}
    for prop in struct.bl_rna.properties:
        name = prop.identifier
        if name == "rna_type" or name in skip or (volatile and name in VOLATILE) or prop.type == "COLLECTION":
            continue
        if prop.type == "POINTER":
            value = getattr(struct, name, None)
            if isinstance(value, bpy.types.ID):
                out[name] = ("ID", type(value).__name__, value.name)
            continue
        try:
            out[name] = _value(getattr(struct, name))
        except (AttributeError, RuntimeError, TypeError):
            continue
    return out


def _plain(value):
    if hasattr(value, "to_dict"):
        value = value.to_dict()
    elif hasattr(value, "to_list"):
        value = value.to_list()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return tuple(_plain(v) for v in value)
    return _value(value)


def idprops(idblock) -> dict:
    """ID properties as plain values (a pointer to a datablock as ("ID", type, name))."""
    return {key: _plain(idblock[key]) for key in idblock.keys()}


def keys(fc) -> dict:
    points = fc.keyframe_points
    out = {}
    for attr in KEY_ATTRS:
        out[attr] = tuple(_value(getattr(kp, attr)) for kp in points)
    return out


def fcurve(fc) -> dict:
    return {
        "keys": keys(fc),
        "settings": {s: _value(getattr(fc, s)) for s in ("extrapolation", "mute", "hide", "lock", "select",
                                                          "color_mode", "color", "auto_smoothing", "is_valid")
                     if hasattr(fc, s)},
        "samples": tuple(tuple(p.co) for p in fc.sampled_points),  # a baked curve's (it has no keys)
        "group": fc.group.name if fc.group is not None else None,
        "modifiers": tuple((m.type, tuple(sorted(rna(m, {"active", "show_expanded"}).items()))) for m in fc.modifiers),
    }


def action_curves(action) -> dict:
    """``{(slot identifier or None, data_path, index): fcurve()}`` over every layer, strip and channelbag."""
    out = {}
    if not LAYERED:
        for fc in action.fcurves:
            out[(None, fc.data_path, fc.array_index)] = fcurve(fc)
        return out
    for layer in action.layers:
        for strip in layer.strips:
            for bag in strip.channelbags:
                slot = bag.slot.identifier if bag.slot is not None else None
                for fc in bag.fcurves:
                    out[(slot, fc.data_path, fc.array_index)] = fcurve(fc)
    return out


def action(a) -> dict:
    out = {"curves": action_curves(a), "fake_user": a.use_fake_user, "idprops": idprops(a),
           "frame_range": tuple(a.frame_range), "use_frame_range": a.use_frame_range}
    if LAYERED:
        out["slots"] = tuple((s.identifier, s.target_id_type) for s in a.slots)
        out["layers"] = tuple((tuple(sorted(rna(layer).items())), len(layer.strips)) for layer in a.layers)
        out["groups"] = tuple(sorted((bag.slot.identifier if bag.slot else None, g.name)
                                     for layer in a.layers for strip in layer.strips
                                     for bag in strip.channelbags for g in bag.groups))
    else:
        out["groups"] = tuple(sorted(g.name for g in a.groups))
    return out


def anim_data(ad) -> dict | None:
    if ad is None:
        return None
    out = {"action": ad.action.name if ad.action is not None else None,
           "settings": rna(ad, {"action_slot", "last_slot_identifier", "action_slot_handle"})}
    if LAYERED:
        out["slot"] = ad.action_slot.identifier if ad.action_slot is not None else None
    out["nla"] = tuple((t.name, t.mute, t.is_solo, t.lock,
                        tuple((s.name, s.action.name if s.action else None,
                               tuple(sorted((k, v) for k, v in rna(s, {"select", "active", "frame_start_ui",
                                                                       "frame_end_ui"}).items())))
                              for s in t.strips))
                       for t in ad.nla_tracks)
    out["drivers"] = tuple((d.data_path, d.array_index) for d in ad.drivers)
    return out


def obj(o) -> dict:
    out = {"rna": rna(o), "idprops": idprops(o), "anim": anim_data(o.animation_data),
           "modifiers": tuple((m.name, m.type, tuple(sorted(rna(m, {"is_override_data", "show_expanded"}).items())))
                              for m in o.modifiers),
           "constraints": tuple((c.name, c.type, tuple(sorted(rna(c).items()))) for c in o.constraints),
           "vertex_groups": tuple(g.name for g in o.vertex_groups),
           "transform": tuple(tuple(getattr(o, n)) for n in ("location", "rotation_euler", "scale"))}
    if o.pose is not None:
        out["pose"] = {pb.name: {"rna": rna(pb),
                                 "constraints": tuple((c.name, c.type, tuple(sorted(rna(c).items())))
                                                      for c in pb.constraints)}
                       for pb in o.pose.bones}
        # the pose's own values: data for a bone nothing animates (the test keeps those), else the last evaluation
        out["pose_values"] = {pb.name: tuple(tuple(getattr(pb, n)) for n in ("location", "rotation_quaternion",
                                                                          "rotation_euler", "rotation_axis_angle",
                                                                          "scale"))
                              for pb in o.pose.bones}
    return out


def snapshot() -> dict:
    """The open file (see the module docstring)."""
    scene = bpy.context.scene
    return {
        "actions": {a.name: action(a) for a in bpy.data.actions},
        "objects": {o.name: obj(o) for o in bpy.data.objects},
        "armatures": {a.name: {b.name: (tuple(b.head_local), tuple(b.tail_local), b.parent.name if b.parent else None,
                                        b.use_connect, b.use_inherit_rotation, b.inherit_scale, b.use_deform)
                               for b in a.bones} for a in bpy.data.armatures},
        "meshes": {m.name: tuple(tuple(v.co) for v in m.vertices) for m in bpy.data.meshes},
        "scene": {"fps": (scene.render.fps, scene.render.fps_base), "unit_scale": scene.unit_settings.scale_length,
                  "frames": (scene.frame_start, scene.frame_end, scene.frame_current),
                  "objects": tuple(sorted(o.name for o in scene.objects))},
    }


def open_snapshot(path) -> dict:
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    return snapshot()


def diff(a, b, path=(), out=None, limit: int = 40) -> list[str]:
    """Where two snapshots differ (at most ``limit`` places)."""
    out = [] if out is None else out
    if len(out) >= limit:
        return out
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            if k not in a:
                out.append(f"{'/'.join(map(str, path + (k,)))}: added")
            elif k not in b:
                out.append(f"{'/'.join(map(str, path + (k,)))}: removed")
            else:
                diff(a[k], b[k], path + (k,), out, limit)
    elif a != b:
        out.append(f"{'/'.join(map(str, path))}: {str(a)[:200]} -> {str(b)[:200]}")
    return out
