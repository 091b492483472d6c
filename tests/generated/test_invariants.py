"""Invariants over generated shots (issue 21, "What" 2): real bpy scenes, overlap run as a user runs it.

For every generated shot and config (shots.py), ``overlap apply`` (click's CliRunner, in this process) and then,
for every chain the config names:
- it changed as its pass says (offset: keys shifted by the spec's delay; overshoot: the keys it says it added;
  msd/dynamics dense: a key at every frame of the range), or the report has a warning naming it;
- nothing else in the file changed (snapshot.py reads every datablock from RNA, not through overlap);
- every written value is finite and every written key lies in the range the report states;
- the report's counts equal a recount from the written file;
- what plays (the pose after ``frame_set``, through the active action or its NLA strip) is what overlap wrote;
  ``keys: sparse`` keeps its tolerance as played (against the same config with dense keys); a dynamics chain plays
  no deeper inside its colliders (its armature's bones, another armature's, an object's transform, a mesh by its
  bounds, capsules fitted from the skin) than the report's ``max_penetration_played_m``, and with
  ``collision: swept`` not inside beyond the skin at any whole frame unless the report warns of it;
- dynamics writes unit quaternions; its limits and pins win at every whole frame: no bone plays farther from its
  animated direction than its ``angle_limit``, and a joint pinned with weight 1 plays its animated direction;
- a pass that would write a baked channel (samples, no keys) is refused in one line, nothing written;
- ``reset`` gives the input back exactly and touches no other action (not a copy the animator made of a processed
  one); apply -> reset -> apply and apply -> apply are the same as apply;
- ``check`` says up to date right after apply, and not after a change to a chain's inputs (its keys; for a
  dynamics chain, the body that drives it).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import time
from pathlib import Path

import bpy
import shots
import snapshot
import yaml
from click.testing import CliRunner
from hypothesis import given
from hypothesis import strategies as st
from profiles import PROFILE

from overlap_cli.cli import cli
from overlap_cli.passes import PASSES

ROT_PROPS = ("rotation_euler", "rotation_quaternion", "rotation_axis_angle")
TRANSFORM_PROPS = ("location",) + ROT_PROPS + ("scale",)
EPS_FRAME = 1e-3


def run(*args) -> tuple[int, str]:
    result = CliRunner().invoke(cli, [str(a) for a in args])
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        import traceback
        raise AssertionError("".join(traceback.format_exception(result.exception))[-4000:])
    return result.exit_code, result.output


def bone_prop(data_path: str) -> tuple[str, str] | None:
    if not data_path.startswith('pose.bones["'):
        return None
    bone, _, rest = data_path[len('pose.bones["'):].partition('"]')
    return bone, rest.lstrip(".")


# ----------------------------------------------------------------------------------------------- what may change
class Plan:
    """What the config asks of each chain, read from the shot and the config (not from overlap)."""

    def __init__(self, shot: shots.Shot, cfg: dict):
        self.shot, self.cfg = shot, cfg
        self.chains = {c.name: (_target(a, cfg["chains"][c.name]), c) for a in shot.armatures for c in a.chains
                       if c.name in cfg["chains"]}
        self.passes: dict[str, list[dict]] = {name: [] for name in self.chains}
        for p in cfg["pipeline"]:
            for name in p.get("chains", list(self.chains)):
                self.passes[name].append(p)
        self.actions = {a.action for a, _ in self.chains.values()}

    def props(self, chain: shots.Chain, bone: str) -> set[str]:
        """The properties of ``bone`` some pass of its chain may write."""
        mode = chain.modes[chain.bones.index(bone)]
        out = set()
        for p in self.passes[chain.name]:
            kind = p["pass"]
            if kind == "dynamics":
                out.add(shots.rotation_prop(mode)[0])
                if _stretches(p):
                    out.add("scale")  # a stretch may be written as Y-scale keys (README "stretch")
            elif "channels" in p:
                out |= set(p["channels"])
            else:
                out |= set(TRANSFORM_PROPS if kind == "offset" else ROT_PROPS)
        return out

    def writable(self) -> dict[str, dict[str, set[str]]]:
        """action -> bone -> props overlap may write."""
        out: dict[str, dict[str, set[str]]] = {}
        for arm, chain in self.chains.values():
            for bone in chain.bones:
                out.setdefault(arm.action, {})[bone] = self.props(chain, bone)
        return out


def _target(arm: shots.Armature, entry) -> shots.Armature:
    """``arm`` as the chain ``entry`` processes it: on the copy of its action an NLA track below plays (a second
    target on the armature; what plays is the action above it: ``play`` "base"), or as it is."""
    if isinstance(entry, dict) and entry.get("action") == shots.base_action(arm):
        return dataclasses.replace(arm, action=shots.base_action(arm), play="base")
    return arm


def _may_change(plan: Plan, action: str, data_path: str) -> bool:
    bp = bone_prop(data_path)
    return bp is not None and bp[1] in plan.writable().get(action, {}).get(bp[0], ())


def still_pose(snap: dict, shot: shots.Shot, leave_out: set[str] = frozenset()) -> dict:
    """``snap`` with the pose values of only the bones nothing animates (the unkeyed chains), but ``leave_out``:
    the others' values are the last evaluation, not data."""
    snap = copy.deepcopy(snap)
    unkeyed = {arm.object_name: {b for c in arm.chains if not c.keyed for b in c.bones} for arm in shot.armatures}
    for name, ob in snap["objects"].items():
        if "pose_values" in ob:
            keep = unkeyed.get(name, set()) - leave_out
            ob["pose_values"] = {b: v for b, v in ob["pose_values"].items() if b in keep}
    return snap


def masked(snap: dict, plan: Plan) -> dict:
    """``snap`` without what overlap may change: the keys of writable channels, channels it may create, the
    processed actions' overlap data and key range, its hidden backups, the frames of strips playing them, the
    pose of the chains it keys."""
    snap = still_pose(snap, plan.shot, {b for _, c in plan.chains.values() for b in c.bones})
    for name in list(snap["actions"]):
        if name.startswith(".overlap."):
            del snap["actions"][name]
            continue
        if name not in plan.actions:
            continue
        act = snap["actions"][name]
        act["idprops"].pop("overlap", None)
        act.pop("frame_range")
        act["groups"] = tuple(g for g in act["groups"] if not _is_chain_group(plan, name, g))
        for key in list(act["curves"]):
            if _may_change(plan, name, key[1]):
                act["curves"][key] = {k: v for k, v in act["curves"][key].items() if k not in ("keys", "samples")}
                if _created_ok(plan, name, key[1]):
                    del act["curves"][key]
    for ob in snap["objects"].values():
        anim = ob["anim"]
        if anim is None:
            continue
        anim["nla"] = tuple((t[0], t[1], t[2], t[3],
                             tuple((s[0], s[1], tuple(kv for kv in s[2] if "frame" not in kv[0]) if s[1] in plan.actions
                                    else s[2]) for s in t[4])) for t in anim["nla"])
    return snap


def _is_chain_group(plan: Plan, action: str, group) -> bool:
    name = group[1] if isinstance(group, tuple) else group
    return name in plan.writable().get(action, {})


def _created_ok(plan: Plan, action: str, data_path: str) -> bool:
    """Dynamics may create the rotation channels of its bones' own rotation mode (and, stretching, their scale)."""
    bone, prop = bone_prop(data_path)
    for arm, chain in plan.chains.values():
        if arm.action == action and bone in chain.bones:
            mode = chain.modes[chain.bones.index(bone)]
            return any(p["pass"] == "dynamics" and (prop == shots.rotation_prop(mode)[0]
                                                    or prop == "scale" and _stretches(p))
                       for p in plan.passes[chain.name])
    return False


def _stretches(p: dict) -> bool:
    """A dynamics pass some joint of which may lengthen (``stretch`` above 0, its preset's or its own)."""
    return any(per_joint(effective(p).get("stretch"), 0.0, 2))


def same(a: dict, b: dict, what: str) -> None:
    d = snapshot.diff(a, b)
    assert not d, f"{what}:\n  " + "\n  ".join(d)


def curves_of(snap: dict, action: str) -> dict:
    return {(k[1], k[2]): v for k, v in snap["actions"][action]["curves"].items()}


# ------------------------------------------------------------------------------------------------- the invariants
def check_changes(plan: Plan, report: dict, before: dict, after: dict) -> None:
    warnings = list(report["warnings"]) + [w for p in report["passes"] for w in p["warnings"]]
    for name, (arm, chain) in plan.chains.items():
        old, new = curves_of(before, arm.action), curves_of(after, arm.action)
        mine = {k for k in set(old) | set(new) if (bp := bone_prop(k[0])) and bp[0] in chain.bones
                and bp[1] in plan.props(chain, bp[0])}
        changed = [k for k in mine if k not in old or k not in new or old[k]["keys"] != new[k]["keys"]]
        for k in mine:
            assert k in new, f"chain {name}: channel {k} removed"
            co = new[k]["keys"]["co"] + new[k]["keys"]["handle_left"] + new[k]["keys"]["handle_right"]
            assert all(isinstance(x, float) for xy in co for x in xy), f"{k}: non-finite key {co}"
        passes = plan.passes[name]
        if not changed:
            says_nothing = all(_identity(p, chain) for p in passes)
            assert says_nothing or any(name in w or any(b in w for b in chain.bones) for w in warnings), \
                f"chain {name}: nothing changed and no warning says why ({[p['pass'] for p in passes]})"
            continue
        if len(passes) != 1:
            continue
        p, = passes
        stats = next(e for e in report["passes"] if e["pass"] == p["pass"] and name in e["chains"])["chains"][name]
        frame_range = _range_of(report, arm)
        for k in mine:
            keys_old = old.get(k, {"keys": {"co": ()}})["keys"]["co"]
            keys_new = new[k]["keys"]["co"]
            bone = bone_prop(k[0])[0]
            looping = _loops(plan, chain, old.get(k))
            if p["pass"] == "offset" and not looping:
                delay = stats["delay_frames"][bone]
                i, n = chain.bones.index(bone), len(chain.bones)
                assert math.isclose(delay, _spec_delay(p, i, n), abs_tol=1e-9), (name, bone, delay)
                assert len(keys_new) == len(keys_old), (k, keys_old, keys_new)
                for (f0, v0), (f1, v1) in zip(keys_old, keys_new):
                    assert abs(f1 - (f0 + delay)) < EPS_FRAME and v1 == v0, (k, keys_old, keys_new, delay)
            elif p["pass"] in ("msd", "dynamics") and p.get("keys", "dense") == "dense" and not looping:
                frames = {round(f, 3) for f, _ in keys_new}
                lo, hi = frame_range
                missing = [f for f in range(int(lo), int(hi) + 1) if f not in frames]
                assert not missing, f"{k}: {p['pass']} left frames {missing[:5]} of {frame_range} unkeyed"
            if p["pass"] in ("msd", "dynamics"):
                added = [f for f, _ in keys_new if (f, None) not in {(f0, None) for f0, _ in keys_old}]
                outside = [f for f in added if not frame_range[0] - EPS_FRAME <= f <= frame_range[1] + EPS_FRAME]
                assert not outside, f"{k}: keys written at {outside[:5]} outside the range {frame_range}"
        if p["pass"] == "overshoot":
            n_old = sum(len(old[k]["keys"]["co"]) for k in mine if k in old)
            n_new = sum(len(new[k]["keys"]["co"]) for k in mine)
            assert n_new - n_old == stats["keys_added"], (name, n_old, n_new, stats["keys_added"])


def check_quaternions(plan: Plan, report: dict, after: dict) -> None:
    """Dynamics writes rotations: a quaternion bone's four written curves (dense: a key at the same frames) make a
    unit quaternion at every key, within float32's rounding (where no other pass changes the chain: offset, msd
    and overshoot treat each channel on its own)."""
    for p in plan.cfg["pipeline"]:
        if p["pass"] != "dynamics" or effective(p).get("keys", "dense") != "dense":
            continue
        for name in p.get("chains", list(plan.chains)):
            arm, chain = plan.chains[name]
            if len(plan.passes[name]) > 1:
                continue
            new = curves_of(after, arm.action)
            for bone, mode in zip(chain.bones, chain.modes):
                path = f'pose.bones["{bone}"].rotation_quaternion'
                rows = [new[(path, i)]["keys"]["co"] for i in range(4) if (path, i) in new]
                if mode != "QUATERNION" or len(rows) != 4 or len({len(r) for r in rows}) != 1:
                    continue
                for k in range(len(rows[0])):
                    norm = math.sqrt(sum(r[k][1] ** 2 for r in rows))
                    assert abs(norm - 1.0) < 1e-4, f"chain {name}: {bone} written as a quaternion of length " \
                        f"{norm:.6g} at frame {rows[0][k][0]:g}: {[r[k][1] for r in rows]}"


def _identity(p: dict, chain: shots.Chain) -> bool:
    """A pass whose parameters say it changes nothing on this chain."""
    if p["pass"] == "offset":
        return all(_spec_delay(p, i, len(chain.bones)) == 0 for i in range(len(chain.bones)))
    if p["pass"] == "overshoot":
        return p.get("strength", 1) == 0 or p.get("preset") is None and p.get("strength") == 0
    return False


def _spec_delay(p: dict, i: int, n: int) -> float:
    """docs/SPEC.md's offset delay (the preset's falloff where the pass does not give one)."""
    base = p.get("base_delay", 2.0)
    falloff = p.get("falloff", p.get("preset", "linear"))
    t = i / (n - 1) if n > 1 else 0.0
    return {"linear": base * i, "ease_in": base * i * t * t, "ease_out": base * i * (1 - (1 - t) ** 2)}[falloff]


def _loops(plan: Plan, chain: shots.Chain, curve: dict | None) -> bool:
    if plan.cfg.get("cyclic") or any(p.get("cyclic") for p in plan.passes[chain.name]):
        return True
    return curve is not None and bool(curve["modifiers"]) and curve["modifiers"][0][0] == "CYCLES"


def _range_of(report: dict, arm: shots.Armature) -> tuple[float, float]:
    entry = next(a for a in report["armatures"] if a["action"] == arm.action)
    return tuple(entry["frame_range"])


def check_counts(plan: Plan, report: dict, before: dict, after: dict) -> None:
    """The report's counts against a recount of the files (every F-Curve of a chain bone, whole pipeline)."""
    totals = {"keys_before": 0, "keys_after": 0, "channels": 0, "channels_changed": 0, "channels_created": 0}
    for name, (arm, chain) in plan.chains.items():
        old, new = curves_of(before, arm.action), curves_of(after, arm.action)
        entry = report["chains"][name]
        sums = {"keys_before": 0, "keys_after": 0}
        for bone in chain.bones:
            mine_old = [v for k, v in old.items() if bone_prop(k[0]) and bone_prop(k[0])[0] == bone]
            mine_new = [v for k, v in new.items() if bone_prop(k[0]) and bone_prop(k[0])[0] == bone]
            got = entry["bones"][bone]
            recount = {"channels": len(mine_old), "keys_before": sum(len(v["keys"]["co"]) for v in mine_old),
                       "keys_after": sum(len(v["keys"]["co"]) for v in mine_new)}
            assert {k: got[k] for k in recount} == recount, (name, bone, got, recount)
            sums["keys_before"] += recount["keys_before"]
            sums["keys_after"] += recount["keys_after"]
            totals["channels"] += recount["channels"]
            keys = {k for k in set(old) | set(new) if bone_prop(k[0]) and bone_prop(k[0])[0] == bone}
            totals["channels_created"] += sum(1 for k in keys if k not in old)
            totals["channels_changed"] += sum(1 for k in keys if k in old and old[k]["keys"] != new[k]["keys"])
        assert entry["keys_before"] == sums["keys_before"] and entry["keys_after"] == sums["keys_after"], \
            (name, entry, sums)
        totals["keys_before"] += sums["keys_before"]
        totals["keys_after"] += sums["keys_after"]
    got = {k: report["totals"][k] for k in totals}
    assert got == totals, f"report totals {got} != recount {totals}"
    assert report["totals"]["chains"] == len(plan.chains)


def check_plays(plan: Plan, report: dict, path: Path) -> None:
    """At every frame of each armature's range, the pose Blender evaluates is what overlap wrote: the processed
    action's F-Curves (modifiers included) at that frame, through the active action or the widened strip."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene = bpy.context.scene
    for arm in {(a.name, a.action): a for a, _ in plan.chains.values() if a.play != "base"}.values():
        ob = bpy.data.objects[arm.object_name]
        action = bpy.data.actions[arm.action]
        slot = ob.animation_data.action_slot if shots.LAYERED and ob.animation_data.action is not None else None
        fcurves = _fcurves(action, slot, ob)
        lo, hi = _range_of(report, arm)
        strip = None
        if arm.play == "nla":
            strip = next(s for t in ob.animation_data.nla_tracks for s in t.strips if s.action == action)
            assert strip.frame_start - strip.action_frame_start == arm.nla_shift, \
                "the strip must keep every key's scene time"
        names = plan.writable()[arm.action]
        for frame in range(int(lo), int(hi) + 1):
            if strip is not None and not strip.frame_start <= scene_frame(arm, frame) <= strip.frame_end:
                continue
            scene.frame_set(scene_frame(arm, frame))
            for fc in fcurves:
                bp = bone_prop(fc.data_path)
                if bp is None or bp[0] not in names or bp[1] not in names[bp[0]] or fc.mute:
                    continue
                played = getattr(ob.pose.bones[bp[0]], bp[1])[fc.array_index]
                want = fc.evaluate(frame)
                assert abs(played - want) <= 1e-4 * max(1.0, abs(want)), \
                    f"frame {frame}: {fc.data_path}[{fc.array_index}] plays {played}, its F-Curve says {want}"


def scene_frame(arm: shots.Armature, frame: float) -> float:
    """The scene frame at which ``arm`` plays its action's ``frame`` (an NLA strip may play it later)."""
    return frame + (arm.nla_shift if arm.play == "nla" else 0)


def _fcurves(action, slot, ob) -> list:
    if not shots.LAYERED:
        return list(action.fcurves)
    if slot is None:  # played through NLA: the strip's slot
        strip = next(s for t in ob.animation_data.nla_tracks for s in t.strips if s.action == action)
        slot = strip.action_slot
    return [fc for layer in action.layers for s in layer.strips for bag in s.channelbags if bag.slot == slot
            for fc in bag.fcurves]


def check_sparse(plan: Plan, work: Path, config_dense: Path, report: dict) -> None:
    """``keys: sparse`` keeps its tolerance as Blender plays it: against the same config with dense keys, msd's
    channels at every frame (channel units), dynamics' bones' world directions at every frame (degrees)."""
    sparse = {name: p for name, ps in plan.passes.items() if len(ps) == 1 and (p := ps[0]).get("keys") == "sparse"}
    if not sparse:
        return
    dense_cfg = copy.deepcopy(plan.cfg)
    for p in dense_cfg["pipeline"]:
        p.pop("keys", None)
    config_dense.write_text(yaml.safe_dump(dense_cfg, sort_keys=False))
    code, out = run("apply", config_dense, "-i", work / "in.blend", "-o", work / "dense.blend", "--report",
                    work / "dense.json", "-q")
    assert code == 0, out
    played = {}
    for which in ("dense", "out"):
        bpy.ops.wm.open_mainfile(filepath=str(work / f"{which}.blend"), load_ui=False)
        played[which] = _played(plan, sparse, report)
    for (name, kind, what, frame), value in played["out"].items():
        dense = played["dense"][(name, kind, what, frame)]
        p = sparse[name]
        if kind == "msd":
            tolerance = p.get("tolerance", 0.001)
            error = abs(value - dense)
        else:
            tolerance = p.get("tolerance", 0.5)
            error = math.degrees(math.acos(max(-1.0, min(1.0, sum(a * b for a, b in zip(value, dense))))))
        assert error <= tolerance * 1.001 + 1e-5, \
            f"chain {name} ({kind}, keys: sparse, tolerance {tolerance}): {what} at frame {frame} is {error:.6g} off"


def _played(plan: Plan, sparse: dict, report: dict) -> dict:
    """What plays at every frame of the range: msd channels' values, dynamics bones' world directions."""
    out = {}
    scene = bpy.context.scene
    for name, p in sparse.items():
        arm, chain = plan.chains[name]
        if chain.constraint or chain.modifier not in ("none", "cycles") or arm.play == "base":
            continue  # a constraint or a modifier acts on what the keys say (the report warns: README "Modifiers");
            # the action above a copy in the NLA is what plays
        ob = bpy.data.objects[arm.object_name]
        action = bpy.data.actions[arm.action]
        lo, hi = _range_of(report, arm)
        curves = [fc for fc in _all_fcurves(action) if (bp := bone_prop(fc.data_path)) and bp[0] in chain.bones
                  and bp[1] in plan.props(chain, bp[0])]
        for frame in range(int(lo), int(hi) + 1):
            if p["pass"] == "msd":
                for fc in curves:
                    out[(name, "msd", f"{fc.data_path}[{fc.array_index}]", frame)] = fc.evaluate(frame)
            else:
                scene.frame_set(scene_frame(arm, frame))
                for bone in chain.bones:
                    m = ob.matrix_world @ ob.pose.bones[bone].matrix
                    axis = (m.col[1].x, m.col[1].y, m.col[1].z)
                    norm = math.sqrt(sum(a * a for a in axis))
                    out[(name, "dynamics", bone, frame)] = tuple(a / norm for a in axis)
    return out


PRESETS = Path(__file__).resolve().parents[2] / "presets"
SKIN_M = 1e-5  # collision: swept leaves a joint 1e-6 of its length outside; float32 keys play it a little off that


def effective(p: dict) -> dict:
    """A pass's parameters as the run takes them: dynamics' ``collision`` default (the pass declares it), its
    preset's (read from the preset file), then its own."""
    out = {}
    if p["pass"] == "dynamics":
        out["collision"] = next(f.default for f in dataclasses.fields(PASSES["dynamics"].params)
                                if f.name == "collision")
    if "preset" in p:
        out.update(yaml.safe_load((PRESETS / p["pass"] / f"{p['preset']}.yaml").read_text())["params"])
    out.update({k: v for k, v in p.items() if k not in ("pass", "preset", "chains")})
    return out


def per_joint(value, default: float, n: int) -> list[float]:
    """A number or ``[root, tip]`` (linear over bone index / (n - 1)) for each of ``n`` joints."""
    if value is None:
        return [default] * n
    if isinstance(value, (list, tuple)):
        return [value[0] + (value[1] - value[0]) * i / (n - 1) for i in range(n)] if n > 1 else [value[0]] * n
    return [float(value)] * n


def _meets_others_retimed(plan: Plan, cfg: dict) -> bool:
    """A dynamics pass colliding with another object (an empty, a mesh, another armature's bone) on a chain whose
    action plays only through an NLA strip later than its keys: refused (README "Colliders")."""
    for p in cfg["pipeline"]:
        if p["pass"] != "dynamics":
            continue
        for name in p.get("chains", list(plan.chains)):
            arm, _chain = plan.chains[name]
            if not (arm.play == "nla" and arm.nla_shift):
                continue
            for group in p.get("colliders", []):
                entries = cfg.get("colliders", {}).get(group)
                if not _is_auto(entries) and any(
                        "object" in e or e.get("armature", arm.object_name) != arm.object_name for e in entries or ()):
                    return True
    return False


def _is_auto(spec) -> bool:
    return spec == "auto" or isinstance(spec, dict)


def _bounds_shape(ob) -> dict:
    """A mesh object's collider by its bounds, in its local units (README "Colliders"): along the longest side of
    the vertices' box a capsule, its radius half the larger other side, its ends a radius in; a ball for a cube."""
    from mathutils import Vector

    xs = [[v.co[i] for v in ob.data.vertices] for i in range(3)]
    low, high = Vector([min(x) for x in xs]), Vector([max(x) for x in xs])
    size, centre = high - low, (low + high) / 2
    axis = max(range(3), key=lambda i: size[i])
    radius = max(size[i] for i in range(3) if i != axis) / 2
    half = size[axis] / 2 - radius
    if half <= 1e-9 * size[axis]:
        return {"offset": centre, "radius": max(size) / 2}
    along = Vector([half if i == axis else 0.0 for i in range(3)])
    return {"offset": centre - along, "tail": centre + along, "radius": radius}


def collider_shapes(plan: Plan, report: dict, p: dict, arm: shots.Armature) -> list[tuple]:
    """``(object, bone or None, shape in that object's or bone's local units)`` for every collider of pass ``p``
    acting on ``arm``'s chains, read from the config and the open file (a fitted group: from the report's
    ``colliders_fitted``, the capsules it says it used)."""
    from mathutils import Vector

    unit = bpy.context.scene.unit_settings.scale_length
    out = []
    for group in p["colliders"]:
        spec = plan.cfg["colliders"][group]
        if _is_auto(spec):
            fitted = next(e for e in report["colliders_fitted"] if e["group"] == group
                          and e["armature"] == arm.object_name)
            spec = [{k: v for k, v in c.items() if v is not None and k != "vertices"} for c in fitted["colliders"]]
        for c in spec:
            if "object" in c:
                source, bone = bpy.data.objects[c["object"]], None
            else:
                source, bone = bpy.data.objects[c.get("armature", arm.object_name)], c["bone"]
            if "object" in c and not {"offset", "radius", "tail", "normal"} & set(c):
                shape = _bounds_shape(source)
            else:
                shape = {k: Vector(c[k]) / unit for k in ("offset", "tail") if k in c}
                if "normal" in c:
                    shape["normal"] = Vector(c["normal"])
                else:
                    shape["radius"] = c["radius"] / unit
            out.append((source, bone, shape))
    return out


def depth_inside(shape: dict, m, point) -> float:
    """How deep ``point`` (world) is inside ``shape`` placed by the world matrix ``m`` (negative: outside); world
    units. A radius follows the matrix's scale (the cube root of its volume scale)."""
    a = m @ shape["offset"]
    if "normal" in shape:
        return -(point - a).dot((m.to_3x3() @ shape["normal"]).normalized())
    b = m @ shape["tail"] if "tail" in shape else a
    ab = b - a
    t = 0.0 if ab.length == 0 else max(0.0, min(1.0, (point - a).dot(ab) / ab.dot(ab)))
    return shape["radius"] * abs(m.to_3x3().determinant()) ** (1 / 3) - (point - (a + ab * t)).length


def _warned_inside(report: dict, index: int, chain: shots.Chain) -> bool:
    entry = next(e for e in report["passes"] if e["index"] == index)
    return any("inside" in w and any(b in w for b in chain.bones) for w in entry["warnings"] + report["warnings"])


def check_contacts(plan: Plan, report: dict, path: Path) -> None:
    """Collider contact as played: how deep a chain bone's tail is inside a collider of its pass (Blender's pose
    after ``frame_set``, the collider on its bone's pose or its object's transform, a mesh's by its bounds, a
    fitted group as the report lists it) is at most the report's ``max_penetration_played_m``; with
    ``collision: swept`` (dense keys, no limit or pin to win over it) no tail is inside beyond the skin at any
    whole frame, unless the report warns of it (a collider no pose at the bone's length clears). One-sided (the
    joints' ``hit_radius`` is left out, which only makes a contact shallower)."""
    passes = [(i, p) for i, p in enumerate(plan.cfg["pipeline"]) if p["pass"] == "dynamics" and p.get("colliders")]
    if not passes:
        return
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene = bpy.context.scene
    unit = scene.unit_settings.scale_length
    for index, p in passes:
        entry = next(e for e in report["passes"] if e["index"] == index)
        params = effective(p)
        for name in p.get("chains", list(plan.chains)):
            arm, chain = plan.chains[name]
            if (chain.constraint or arm.parent_empty or chain.modifier not in ("none", "cycles") or arm.play == "base"
                    or len(plan.passes[name]) > 1):
                # a constraint or a modifier acts on what the keys say, which is what the report measures as played
                # (it warns of the modifiers: README "Modifiers"); an animated parent's matrix is not the rig's own;
                # the action above a copy in the NLA is what plays; a later pass changes what dynamics measured
                continue
            ob = bpy.data.objects[arm.object_name]
            scale = ob.matrix_world.to_scale()[0]
            shapes = collider_shapes(plan, report, p, arm)
            lo, hi = _range_of(report, arm)
            deepest, where = 0.0, None
            for frame in range(int(lo), int(hi) + 1):
                scene.frame_set(scene_frame(arm, frame))
                for source, bone, shape in shapes:
                    m = source.matrix_world @ source.pose.bones[bone].matrix if bone else source.matrix_world
                    for b in chain.bones:
                        depth = depth_inside(shape, m, ob.matrix_world @ ob.pose.bones[b].tail) / scale * unit
                        if depth > deepest:
                            deepest, where = depth, (frame, b, source.name, bone)
            stated = entry["chains"][name]["max_penetration_played_m"]
            assert deepest <= stated + 1e-4, \
                f"chain {name}: plays {deepest:.4g} m inside a collider ({where}), the report says {stated:.4g} m"
            n = len(chain.bones)
            free = (all(a >= 180.0 for a in per_joint(params.get("angle_limit"), 180.0, n))
                    and not any(per_joint(params.get("pin"), 0.0, n)))
            if params.get("collision") == "swept" and params.get("keys", "dense") == "dense" and free:
                assert deepest <= SKIN_M or _warned_inside(report, index, chain), \
                    f"chain {name} (collision: swept): plays {deepest:.4g} m inside a collider ({where})"


def check_limits(plan: Plan, report: dict, inp: Path, out: Path) -> None:
    """Limits and pins as played (docs/SPEC.md Pass 4, "limits", "pins": they win over the collision, at every whole
    frame): each dynamics bone's world direction is within its ``angle_limit`` of its animated direction, and a
    joint pinned with weight 1 plays its animated direction. The animated direction is the +Y of (the parent as
    played) x (the bone's rest offset from it) x (the bone's own pose in the input at that frame; a loop's last frame
    is its first: README "cyclic"; with the top-level ``cyclic: true`` only frames within the chain's keys, which
    it makes loops the input does not play). Dense keys only
    (sparse keys are within ``tolerance`` of them), chains no constraint or modifier acts on."""
    todo, spans = [], {}
    for p in plan.cfg["pipeline"]:
        if p["pass"] != "dynamics":
            continue
        params = effective(p)
        if params.get("keys", "dense") != "dense" or ("angle_limit" not in params and "pin" not in params):
            continue
        for name in p.get("chains", list(plan.chains)):
            arm, chain = plan.chains[name]
            if (chain.constraint or chain.modifier not in ("none", "cycles") or arm.play == "base"
                    or len(plan.passes[name]) > 1):
                continue
            n = len(chain.bones)
            limits = [0.0 if pin >= 1.0 else limit for limit, pin in
                      zip(per_joint(params.get("angle_limit"), 180.0, n), per_joint(params.get("pin"), 0.0, n))]
            if min(limits) < 180.0:
                todo.append((name, arm, chain, limits, bool(params.get("cyclic") or plan.cfg.get("cyclic"))))
                # the top-level ``cyclic: true`` makes each of the chain's curves a loop over its keys, which the
                # input does not play outside them: only frames within the keys are the input's animated pose
                keys = [f for chs in chain.channels.values() for c in chs for f in c.frames]
                spans[name] = (min(keys), max(keys)) if plan.cfg.get("cyclic") and keys else (-math.inf, math.inf)
    if not todo:
        return
    bpy.ops.wm.open_mainfile(filepath=str(inp), load_ui=False)
    scene = bpy.context.scene
    animated = {}
    for name, arm, chain, _, _ in todo:
        ob = bpy.data.objects[arm.object_name]
        lo, hi = _range_of(report, arm)
        for frame in range(int(lo), int(hi) + 1):
            scene.frame_set(scene_frame(arm, frame))
            for b in chain.bones:
                animated[(name, b, frame)] = ob.pose.bones[b].matrix_basis.copy()
    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False)
    scene = bpy.context.scene
    for name, arm, chain, limits, loop in todo:
        ob = bpy.data.objects[arm.object_name]
        lo, hi = _range_of(report, arm)
        for frame in range(int(lo), int(hi) + 1):
            scene.frame_set(scene_frame(arm, frame))
            own = lo if loop and frame == hi else frame  # a loop's last frame is its first again (the seam)
            if not spans[name][0] <= own <= spans[name][1]:
                continue
            for b, limit in zip(chain.bones, limits):
                pb = ob.pose.bones[b]
                parent = pb.parent
                rest = parent.bone.matrix_local.inverted() @ pb.bone.matrix_local
                axis = (ob.matrix_world @ parent.matrix @ rest @ animated[(name, b, int(own))]).to_3x3().col[1]
                played = (ob.matrix_world @ pb.matrix).to_3x3().col[1]
                angle = math.degrees(axis.angle(played, 0.0))
                assert angle <= limit + 1e-3, \
                    f"chain {name}: {b} at frame {frame} plays {angle:.5g} deg from its animated direction, " \
                    f"its limit is {limit:g} deg"


def edit(path: Path, out: Path, plan: Plan, which: int) -> str:
    """Change one input of a chain in ``path``, save as ``out``: a written key of a keyed chain, or for a
    dynamics chain the body's (root bone's) keys or the motion of an empty it collides with. Returns what was
    changed."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    names = [n for n in plan.chains if plan.passes[n]]
    if not names:
        return ""
    arm, chain = plan.chains[names[which % len(names)]]
    dynamic = any(p["pass"] == "dynamics" for p in plan.passes[chain.name])
    action = bpy.data.actions[arm.action]
    curves = [fc for fc in _all_fcurves(action)]
    props = [c["object"] for p in plan.passes[chain.name] for g in p.get("colliders", ())
             if not _is_auto(spec := plan.cfg["colliders"][g]) for c in spec
             if "radius" in c and "object" in c and bpy.data.objects[c["object"]].animation_data]
    if dynamic and props and which % 2:
        target = _own_fcurves(bpy.data.objects[props[0]])
        what = f"the motion of {props[0]}, a collider of dynamics chain {chain.name}"
    elif dynamic:
        target = [fc for fc in curves if fc.data_path.startswith(f'pose.bones["{arm.root}"]')]
        what = f"the body {arm.root} of dynamics chain {chain.name}"
    else:
        target = [fc for fc in curves if (bp := bone_prop(fc.data_path)) and bp[0] in chain.bones
                  and bp[1] in plan.props(chain, bp[0])]
        what = f"a key of chain {chain.name}"
    if not target:  # e.g. a pass limited to channels the chain has no keys on
        return ""
    fc = target[0]
    # a written key; the body's whole curve (one key of it may lie outside the range, or behind a constant key)
    for kp in fc.keyframe_points if dynamic else fc.keyframe_points[len(fc.keyframe_points) // 2:][:1]:
        kp.co.y += 0.25
        kp.handle_left.y += 0.25
        kp.handle_right.y += 0.25
    for point in fc.sampled_points:  # a baked body curve: its samples
        point.co.y += 0.25
    fc.update()
    bpy.ops.wm.save_as_mainfile(filepath=str(out))
    return what + f" ({fc.data_path}[{fc.array_index}])"


def _own_fcurves(ob) -> list:
    """The F-Curves animating ``ob``: its action's, on Blender >= 4.4 those of its slot."""
    action = ob.animation_data.action
    if not shots.LAYERED:
        return list(action.fcurves)
    return [fc for layer in action.layers for s in layer.strips for bag in s.channelbags
            if bag.slot == ob.animation_data.action_slot for fc in bag.fcurves]


def _all_fcurves(action) -> list:
    if not shots.LAYERED:
        return list(action.fcurves)
    return [fc for layer in action.layers for s in layer.strips for bag in s.channelbags for fc in bag.fcurves]


def copy_processed(path: Path, out: Path, plan: Plan) -> dict[str, str]:
    """What an animator does to keep a result: copy each processed action (copy -> original name)."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    copies = {}
    for name in sorted(plan.actions):
        dup = bpy.data.actions[name].copy()
        dup.name = name + ".mine"
        dup.use_fake_user = True
        copies[dup.name] = name
    bpy.ops.wm.save_as_mainfile(filepath=str(out))
    return copies


# ---------------------------------------------------------------------------------------------------------- test
_counter = [0]


@PROFILE
@given(data=st.data())
def test_invariants_over_generated_shots(tmp_path, data):
    shot = data.draw(shots.shots(), label="shot")
    cfg = data.draw(shots.configs(shot), label="config")
    _counter[0] += 1
    work = tmp_path / f"ex{_counter[0]:03d}"
    work.mkdir()
    started = time.perf_counter()
    check_shot(work, shot, cfg, data.draw(st.integers(0, 3), label="edit"))
    if os.environ.get("GENERATED_TIMES"):  # a file to append each example's seconds and shape to
        with open(os.environ["GENERATED_TIMES"], "a") as log:
            log.write(f"{time.perf_counter() - started:.1f}s {len(shot.armatures)} armatures, "
                      f"{[p['pass'] + '/' + str(p.get('step_hz', '')) for p in cfg['pipeline']]}\n")
            if os.environ.get("GENERATED_TIMES_FULL"):
                log.write(f"  config: {json.dumps(cfg)}\n  shot: {shot!r}\n")


def check_shot(work: Path, shot: shots.Shot, cfg: dict, which_edit: int) -> None:
    """Every invariant of the module docstring for one shot and config, in the folder ``work``."""
    shots.build(shot, work / "in.blend")
    config = work / "shot.yaml"
    config.write_text(yaml.safe_dump(cfg, sort_keys=False))
    plan = Plan(shot, cfg)

    before = snapshot.open_snapshot(work / "in.blend")
    code, out = run("apply", config, "-i", work / "in.blend", "-o", work / "out.blend", "--report", work / "out.json",
                    "-q")
    baked = any(chain.baked for _, chain in plan.chains.values())  # (a chain no pass takes must have keys too)
    unfit = any(_is_auto(g) for g in cfg.get("colliders", {}).values()) and "fits no capsule" in out
    retimed = _meets_others_retimed(plan, cfg)
    if baked or unfit or retimed:
        # a pass would write a baked channel (samples, no keys), or a fitted group got no capsule (the skin too
        # close to the chains for their hit_radius, say at Unit Scale 0.01), or dynamics would meet another object
        # at the action's frames where a later NLA strip plays it: refused in one line, nothing written
        assert code == 1 and len(out.strip().splitlines()) == 1, out
        assert unfit or any(s in out for s in ("is baked", "has no keys", "no keyed bones", "NLA strip")), out
        assert not (work / "out.blend").exists() and not (work / "out.json").exists()
        same(before, snapshot.open_snapshot(work / "in.blend"), "a refused apply changed its input")
        return
    assert code == 0, out
    report = json.loads((work / "out.json").read_text())
    assert report["reapplied"] is False, report["warnings"]
    after = snapshot.open_snapshot(work / "out.blend")
    same(masked(before, plan), masked(after, plan), "apply changed what the config does not name")
    check_changes(plan, report, before, after)
    check_counts(plan, report, before, after)
    check_quaternions(plan, report, after)
    check_plays(plan, report, work / "out.blend")
    check_sparse(plan, work, work / "dense.yaml", report)
    check_contacts(plan, report, work / "out.blend")
    check_limits(plan, report, work / "in.blend", work / "out.blend")

    code, out = run("check", config, work / "out.blend")  # also where apply changed nothing: nothing to re-apply
    assert code == 0 and out.startswith("up to date"), out

    if not report["resettable"]:  # nothing changed: nothing to reset, and re-applying changes nothing either
        code, out = run("reset", work / "out.blend", "-o", work / "reset.blend")
        assert code == 1 and "nothing to reset" in out, out
        same(still_pose(before, shot), still_pose(after, shot), "apply changed a file it reports unchanged")
        return
    # reset gives the input back, and not a copy the animator made of a processed action
    copies = copy_processed(work / "out.blend", work / "kept.blend", plan)
    kept = snapshot.open_snapshot(work / "kept.blend")
    code, out = run("reset", work / "kept.blend", "-o", work / "reset.blend")
    assert code == 0, out
    restored = snapshot.open_snapshot(work / "reset.blend")
    for name in copies:
        same(kept["actions"][name]["curves"], restored["actions"][name]["curves"], f"reset changed the copy {name}")
        del restored["actions"][name]
    same(still_pose(before, shot), still_pose(restored, shot), "reset did not give the input back")

    # apply -> reset -> apply, and apply -> apply, are apply
    code, out = run("apply", config, "-i", work / "reset.blend", "-o", work / "again.blend", "--report",
                    work / "again.json", "-q")
    assert code == 0, out
    again = snapshot.open_snapshot(work / "again.blend")
    for name in copies:
        del again["actions"][name]
    same(_no_ids(after, shot), _no_ids(again, shot), "apply -> reset -> apply != apply")
    code, out = run("apply", config, "-i", work / "out.blend", "-o", work / "twice.blend", "--report",
                    work / "twice.json", "-q")
    assert code == 0, out
    same(_no_ids(after, shot), _no_ids(snapshot.open_snapshot(work / "twice.blend"), shot), "apply -> apply != apply")

    # check notices a changed input
    what = edit(work / "out.blend", work / "edited.blend", plan, which_edit)
    if what:
        code, out = run("check", config, work / "edited.blend")
        assert code == 1 and not out.startswith("up to date"), f"check after changing {what}: {out}"


def _no_ids(snap: dict, shot: shots.Shot) -> dict:
    """Without overlap's own bookkeeping (its ID property holds timings and digests of the run)."""
    snap = still_pose(snap, shot)
    for act in snap["actions"].values():
        act["idprops"].pop("overlap", None)
    return snap
