"""The baselines overlap is compared with, on real F-Curves in bpy.

1. The paper's code as published: Listing 1 (offset: a Python loop over every key,
   moving ``co`` and both handles, then ``fc.update()``) and Listing 2 (MSD: one
   ``fc.evaluate`` per frame, then one ``keyframe_points.insert`` per frame; its
   spring loop is ``listing2_spring``, so the FAST variant shares it). The
   paper prints no listing for overshoot; ``overshoot_naive`` is written in the
   same style (read each key through the Python API, one ``insert`` per new key)
   and follows overlap's rules (SPEC pass 2) so both give the same keys.
   Channels are found the way an add-on does it: by scanning the action's
   F-Curves for each bone's data path.
2. The FAST-insert add-on loop (``msd_fast_insert``): Listing 2 as a careful add-on
   author writes it, the same ``fc.evaluate`` targets and spring (``listing2_spring``,
   shared), keys inserted with ``options={'FAST'}`` and one ``fc.update()`` per curve.
3. A conventional bake: ``bpy.ops.nla.bake`` with visual keying, every frame, of the
   same bones, as an animator would bake a simulation to keys (destructive: a new
   action, one key per frame and channel).
"""

from __future__ import annotations

import math
import statistics
import time

import bpy

from overlap_cli.blend import compat

FALLOFF_NAMES = {"linear": "LINEAR", "ease_in": "EASE_IN", "ease_out": "EASE_OUT"}


# ----------------------------------------------------------------------------- Listing 1 (verbatim)
def calculate_delay(index, total, base_delay, falloff_type):
    t = index / (total - 1) if total > 1 else 0
    if falloff_type == 'LINEAR': return base_delay * index  # noqa: E701
    elif falloff_type == 'EASE_IN': return base_delay * index * (t * t)  # noqa: E701
    elif falloff_type == 'EASE_OUT':
        return base_delay * index * (1 - (1 - t) * (1 - t))


def bone_fcurves(fcurves, bone: str, props) -> list:
    """The F-Curves of ``bone`` whose property is in ``props``, found by scanning the action (as an add-on does)."""
    prefix = f'pose.bones["{bone}"].'
    return [fc for fc in fcurves if fc.data_path.startswith(prefix) and fc.data_path[len(prefix):] in props]


def offset_listing1(fcurves, chain: list[str], base_delay: float, falloff: str, props) -> None:
    total = len(chain)
    for index, bone in enumerate(chain):
        delay = calculate_delay(index, total, base_delay, FALLOFF_NAMES[falloff])
        for fc in bone_fcurves(fcurves, bone, props):
            for kf in fc.keyframe_points:
                kf.co.x += delay
                kf.handle_left.x += delay
                kf.handle_right.x += delay
            fc.update()  # perbarui kurva tanpa baking


# ----------------------------------------------------------------------------- overshoot, same style
def overshoot_naive(fc, strength: float, frames: float, decay: float, threshold: float) -> None:
    points = fc.keyframe_points
    keys = [(kf.co.x, kf.co.y) for kf in points]
    new = []
    for j in range(1, len(keys)):
        delta = keys[j][1] - keys[j - 1][1]
        if not abs(delta) > threshold:
            continue
        t_b, b = keys[j]
        t_over, t_rebound = t_b + frames, t_b + 2.0 * frames
        if j + 1 < len(keys):
            gap = keys[j + 1][0] - t_b
            if gap < 2.0:
                continue
            if t_rebound >= keys[j + 1][0]:
                t_over, t_rebound = t_b + gap / 3.0, t_b + 2.0 * gap / 3.0
        new.append((t_over, b + strength * delta))
        new.append((t_rebound, b - strength * (1.0 - decay) * delta))
    for frame, value in new:
        points.insert(frame, value, keyframe_type='BREAKDOWN')
    fc.update()


# ----------------------------------------------------------------------------- Listing 2 (its statements; the spring loop shared)
def listing2_spring(target_values, k, m, d):
    """Listing 2's spring loop, the paper's statements: per-frame targets -> per-frame positions (same units)."""
    pos = target_values[0]; vel = 0.0; simulated = []  # noqa: E702
    for target in target_values:
        acc = (target - pos) * k / m # gaya pegas  # noqa: E261
        vel = vel * (1.0 - d) + acc # integrasi kecepatan  # noqa: E261
        pos = pos + vel # integrasi posisi  # noqa: E261
        simulated.append(pos)
    return simulated


def msd_simulate_FCurve(fc, k, m, d, frame_start, frame_end):  # noqa: N802 (the paper's name)
    target_values = [fc.evaluate(f) for f in range(frame_start, frame_end+1)]
    simulated = listing2_spring(target_values, k, m, d)
    for f, v in zip(range(frame_start, frame_end+1), simulated):
        fc.keyframe_points.insert(f, v)
    fc.update()


# ----------------------------------------------------------------------------- Listing 2, FAST insert
def msd_fast_insert(fc, k, m, d, frame_start, frame_end):
    """What a careful add-on author writes for Listing 2: the same targets and spring, keys inserted with
    ``options={'FAST'}`` (no handle recalculation per insert) and one ``fc.update()`` per curve at the end.

    Listing 2's plain ``insert`` recalculates the handles of the whole curve on every call (Blender's
    ``insert_vert_fcurve`` calls ``BKE_fcurve_handles_recalc`` unless the flag is FAST), so n inserts cost
    O(n^2); here the one ``update()`` recalculates them once.
    """
    frames = range(frame_start, frame_end + 1)
    simulated = listing2_spring([fc.evaluate(f) for f in frames], k, m, d)
    insert, fast = fc.keyframe_points.insert, {'FAST'}
    for f, v in zip(frames, simulated):
        insert(f, v, options=fast)
    fc.update()


def insert_scaling(counts=(250, 1000), repeats: int = 5) -> list[dict]:
    """Seconds to key frames 1..n of an empty F-Curve, median of ``repeats``: ``plain_s`` with one ``insert`` per
    key (Listing 2's way), ``fast_s`` with ``insert(options={'FAST'})`` per key; both end with one ``update()``."""
    out = []
    for n in counts:
        runs = {"plain_s": [], "fast_s": []}
        for _ in range(repeats):
            for key, options in (("plain_s", set()), ("fast_s", {'FAST'})):
                action, fcurves = compat.new_scratch_fcurves("bench_insert_scaling")
                fc = fcurves.new("location", index=0)
                started = time.perf_counter()
                for f in range(1, n + 1):
                    fc.keyframe_points.insert(f, math.sin(0.1 * f), options=options)
                fc.update()
                runs[key].append(time.perf_counter() - started)
                bpy.data.actions.remove(action)
        out.append({"keys": n, **{k: statistics.median(v) for k, v in runs.items()}})
    return out


# ----------------------------------------------------------------------------- a config's pipeline, naively
def run_naive(fcurves, chains: dict[str, list[str]], pipeline, frame_range: tuple[int, int],
              msd=msd_simulate_FCurve) -> None:
    """Apply ``pipeline`` (overlap's PassSpecs, presets resolved) to the chains' F-Curves with the listings above;
    ``msd`` is the per-F-Curve MSD function (Listing 2, or ``msd_fast_insert``)."""
    start, end = frame_range
    for spec in pipeline:
        p = spec.params
        for chain in spec.chains:
            bones = chains[chain]
            if spec.name == "offset":
                offset_listing1(fcurves, bones, p.base_delay, p.falloff, spec.channels)
            elif spec.name == "overshoot":
                for bone in bones:
                    for fc in bone_fcurves(fcurves, bone, spec.channels):
                        overshoot_naive(fc, p.strength, p.frames, p.decay, p.threshold)
            elif spec.name == "msd":
                for bone in bones:
                    for fc in bone_fcurves(fcurves, bone, spec.channels):
                        msd(fc, p.k, p.m, p.d, start, end)
            else:
                raise ValueError(spec.name)


# ----------------------------------------------------------------------------- conventional bake
def select_for_bake(rig, bones: list[str]) -> list:
    """Make ``rig`` the only selected object, active, in pose mode, with exactly ``bones`` selected.

    Bone selection lives on ``Bone.select`` up to Blender 4.x and on ``PoseBone.select``
    from 5.0; set whichever exists. Returns the selected pose bones.
    """
    view_layer = bpy.context.view_layer
    for ob in view_layer.objects:
        ob.select_set(ob == rig)
    view_layer.objects.active = rig
    if rig.mode != "POSE":
        bpy.ops.object.mode_set(mode="POSE")
    wanted = set(bones)
    for pb in rig.pose.bones:
        selected = pb.name in wanted
        if hasattr(pb, "select"):
            pb.select = selected
        if hasattr(pb.bone, "select"):
            pb.bone.select = selected
    return [rig.pose.bones[b] for b in bones]


def bake(rig, action, bones: list[str], frame_range: tuple[int, int]) -> dict:
    """``nla.bake`` of ``bones`` playing ``action``: visual keying, every frame, into a new action. Timed.

    Headless ``bpy`` has no window, so the context the operator reads
    (``selected_pose_bones``, the active object) is given with ``temp_override``.
    """
    compat.assign_action(rig, action)
    selected = select_for_bake(rig, bones)
    start, end = frame_range
    context = dict(active_object=rig, object=rig, pose_object=rig, selected_pose_bones=selected,
                   selected_objects=[rig], selected_editable_objects=[rig])
    started = time.perf_counter()
    with bpy.context.temp_override(**context):
        result = bpy.ops.nla.bake(frame_start=start, frame_end=end, step=1, only_selected=True, visual_keying=True,
                                  clear_constraints=False, clear_parents=False, use_current_action=False,
                                  clean_curves=False, bake_types={"POSE"})
    seconds = time.perf_counter() - started
    anim = rig.animation_data
    baked = anim.action
    if result != {"FINISHED"} or baked is None or baked == action:
        raise RuntimeError(f"nla.bake did not bake ({result})")
    fcurves = compat.action_fcurves(baked, compat.assigned_slot(anim))
    return {"seconds": seconds, "fcurves": len(fcurves), "keys": sum(len(fc.keyframe_points) for fc in fcurves),
            "action": baked.name}
