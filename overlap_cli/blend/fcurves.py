"""F-Curves <-> Curve arrays, in bulk (foreach_get/foreach_set), and sampling at whole frames."""

from __future__ import annotations

import numpy as np

from ..curves import KEY_FIELDS, Curve, parse_bone_path
from . import compat


def read_keys(fcurve) -> dict[str, np.ndarray]:
    """Every key attribute of ``fcurve`` as arrays (see curves.KEY_FIELDS)."""
    points = fcurve.keyframe_points
    count = len(points)
    keys = {}
    for name, (width, dtype) in KEY_FIELDS.items():
        flat = np.empty(count * width, dtype=dtype)
        points.foreach_get(name, flat)
        keys[name] = flat.reshape(count, width) if width > 1 else flat
    return keys


def read_curve(fcurve) -> Curve | None:
    parsed = parse_bone_path(fcurve.data_path)
    if parsed is None:
        return None
    bone, prop = parsed
    return Curve(fcurve.data_path, fcurve.array_index, bone, prop, read_keys(fcurve),
                 extrapolation=fcurve.extrapolation, cyclic=is_cyclic(fcurve))


def is_cyclic(fcurve) -> bool:
    """Blender's BKE_fcurve_is_cyclic, plain repeat only: first modifier an unmuted, valid, unrestricted Cycles.

    "Repeat with offset" is deliberately not a loop: its ends do not meet.
    """
    mods = fcurve.modifiers
    if not len(mods) or mods[0].type != "CYCLES":
        return False
    m = mods[0]
    return (m.is_valid and not m.mute and not m.use_restricted_range and not m.use_influence
            and m.mode_before == m.mode_after == "REPEAT" and m.cycles_before == m.cycles_after == 0)


def write_keys(fcurve, keys: dict[str, np.ndarray], recalc_handles: bool) -> None:
    """Replace all keys of ``fcurve`` with ``keys``.

    With ``recalc_handles`` Blender recomputes auto/vector handles (new keys);
    without it the arrays are written exactly as given (reset, pure time shifts).
    """
    points = fcurve.keyframe_points
    count = len(keys["co"])
    if len(points) != count:
        points.clear()
        points.add(count)
    for name in KEY_FIELDS:
        points.foreach_set(name, np.ascontiguousarray(keys[name]).ravel())
    if recalc_handles:
        fcurve.update()


def fcurve_index(fcurves) -> dict[tuple[str, int], object]:
    return {(fc.data_path, fc.array_index): fc for fc in fcurves}


def sample_curves(curves: list[Curve], start: int, end: int) -> np.ndarray:
    """Evaluate each curve at whole frames ``start..end`` the way Blender plays it back.

    The arrays are written to scratch F-Curves (so handles are computed by Blender
    exactly as they will be in the file), sampled in C with convert_to_samples, and
    the scratch action is removed again.
    """
    frames = end - start + 1
    out = np.empty((len(curves), frames), dtype=np.float64)
    if not curves:
        return out
    action, fcurves = compat.new_scratch_fcurves("overlap-scratch")
    try:
        flat = np.empty(frames * 2, dtype=np.float64)
        for i, curve in enumerate(curves):
            fc = fcurves.new(curve.data_path, index=curve.array_index)
            fc.extrapolation = curve.extrapolation
            if curve.cyclic:  # so Blender computes the loop's end handles the way the real curve gets them
                fc.modifiers.new("CYCLES")
            write_keys(fc, curve.keys, curve.recalc_handles)
            sample_fcurve(fc, start, end, flat)
            out[i] = flat[1::2]
            fcurves.remove(fc)  # two curves may share a data path
    finally:
        import bpy

        bpy.data.actions.remove(action)
    return out


def sample_fcurve(fcurve, start: int, end: int, flat: np.ndarray) -> None:
    """Sample a real F-Curve in place into ``flat`` (frame, value pairs). Destroys its keys: scratch curves only."""
    fcurve.convert_to_samples(start, end + 1)  # the end frame is exclusive
    fcurve.sampled_points.foreach_get("co", flat)


def evaluate_fcurves(fcurves: list, start: int, end: int) -> np.ndarray:
    """Values of real F-Curves at whole frames start..end, without changing them."""
    curves = [Curve(fc.data_path, fc.array_index, "", "", read_keys(fc), extrapolation=fc.extrapolation,
                    cyclic=is_cyclic(fc))
              for fc in fcurves]
    return sample_curves(curves, start, end)
