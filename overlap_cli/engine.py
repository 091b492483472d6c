"""What every command does with a .blend: open it, find the config's targets, run the pipeline on one target and
write the result back, save. The commands (``commands/``) put these steps together; Blender is reached only
through ``blend/``.

A target's run, in order: ``read_target`` (read its channels and check them), ``run_passes`` (the pipeline,
sampling the curves as Blender plays them), ``write_back`` (keep the originals, write the keys, record what the
run read for ``overlap check``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import hashlib
import json
import resource
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import collider_fit
from .blend import backup, compat, nla, scene, skin
from .blend.fcurves import evaluate_fcurves, loop_and_layers, read_curve, read_field_flat, sample_curves, write_keys
from .blend.rig import BlenderRig
from .chains import resolve_chain
from .config import AutoColliders, Config, PassSpec
from .curves import Curve, channel_id, parse_bone_path, split_flat
from .errors import InputError
from .files import sha256
from .model import Bounds, bounds_shape, mode_channels
from .passes import PASSES
from .passes.registry import collider_params
from .pipeline import PassResult, run_pipeline
from .report import file_entry

# --------------------------------------------------------------------------- files


def open_file(path: Path, timings: dict) -> dict:
    """Check and load ``path`` (``timings["load"]``, seconds); returns its report entry (path and sha256)."""
    started = time.perf_counter()
    scene.check_blend_file(path)
    entry = file_entry(path, sha256(path))
    scene.open_blend(path)
    timings["load"] = time.perf_counter() - started
    return entry


def save(report: dict, output: Path) -> None:
    """Write the open file to ``output`` (whole or not at all: ``scene.save_blend``) and name it in ``report``
    (``output`` with its sha256, ``timings_s.save``)."""
    started = time.perf_counter()
    scene.save_blend(output)
    report["timings_s"]["save"] = time.perf_counter() - started
    report["output"] = file_entry(output, sha256(output))


def peak_rss_mb() -> float:
    """This process's peak resident memory, MiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB


def blame_missing_library(exc: InputError, missing: list[str]) -> InputError:
    """``exc`` said as what the first of the ``missing`` libraries may have caused (a missing library's
    armature or action is not in the file)."""
    return InputError(f"{missing[0]}, which may cause: {exc.message}", where=exc.where)


# --------------------------------------------------------------------------- targets


@dataclass
class Target:
    """One armature of the config, the action it processes there, and the config's chains on it."""

    armature: object
    action: object
    slot: object
    chains: list[str]
    label: str


def targets(config: Config) -> list[Target]:
    """The armatures the config names (per chain, or the top-level ``armature:``), in order of first use.

    Two armatures may not process one action: its backup, keys and reset are one. Chains are grouped by the
    armature and action their names resolve to, not by the names as written: a chain naming the active action
    (or the only armature) and one taking the default are one run on it (two would restore each other's keys).
    """
    groups: dict[tuple, list] = {}
    for name, spec in config.chains.items():
        where = spec.where if spec.armature else f"{config.path} armature"
        armature = scene.find_armature(spec.armature or config.armature, where)
        action, slot = scene.find_action(armature, spec.action or config.action, f"{config.path} action")
        key = (armature.as_pointer(), action.as_pointer(), compat.slot_identifier(slot))
        groups.setdefault(key, [armature, action, slot, []])[3].append(name)
    out, owner = [], {}
    for armature, action, slot, names in groups.values():
        label = scene.label(armature)
        if action.library is not None:
            raise InputError(f"action {action.name!r} is linked from library {action.library.filepath!r} (read-only): "
                             "make it local first", where=str(config.path))
        if action.name in owner and owner[action.name] != label:
            raise InputError(f"armatures {owner[action.name]} and {label} would both process action {action.name!r}: "
                             "give each its own action", where=str(config.path))
        owner[action.name] = label
        out.append(Target(armature, action, slot, names, label))
    return out


def world_chains(pipeline) -> set[str]:
    """The chains of ``pipeline``'s passes that follow the armature as Blender plays it (``PassInfo.reads_world``):
    they need no keys of their own, and are found among every bone, not only the keyed ones."""
    return {c for p in pipeline if PASSES[p.name].reads_world for c in p.chains}


def check_edits(actions: list, *, discard: bool, report: dict, where: str, doing: str) -> None:
    """Refuse to drop hand edits: channels overlap wrote on ``actions`` (each processed by overlap) that changed
    since, every action's named in one error (unless ``discard``: then a warning per action). ``doing``: what
    would drop them, as the error says it ("re-applying")."""
    edited = [(a, e) for a in actions if (e := backup.edited_channels(a, backup.backup_slot(a), where))]
    if not edited:
        return
    if not discard:
        found = "; ".join(f"action {a.name!r}: {len(e)} processed channel(s) edited since overlap wrote them: "
                          f"{edit_listing(e)}" for a, e in edited)
        raise InputError(f"{found}. {doing} would discard the edits: keep them (e.g. copy the action) "
                         "or pass --discard-edits", where=where)
    for action, channels in edited:
        report["warnings"].append(f"action {action.name!r}: discarded hand edits (--discard-edits): "
                                  f"{edit_listing(channels)}")
        report["discarded_edits"] = report.get("discarded_edits", []) + channels


def edit_listing(channels: list[str]) -> str:
    """The first eight edited channels, and how many more."""
    return "; ".join(channels[:8]) + (f"; and {len(channels) - 8} more" if len(channels) > 8 else "")


@contextlib.contextmanager
def collector_paused():
    """Python's cycle collector paused for one armature's run: the run makes thousands of short-lived objects (a
    Curve and key arrays per channel), whose collections take time on a whole rig and find nothing; whatever a
    run leaves cyclic (a caught exception's frames) is collected once the collector resumes."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


# --------------------------------------------------------------------------- what a run read


class RecordedRig:
    """The rig (``BlenderRig``) the pipeline asks, keeping what it was asked and a digest of every answer: what a
    world-space pass read of the rig as Blender plays it (the bones it follows and collides with, at each step,
    its chains' rest and own pose). ``overlap check`` asks the same again (``replay``): the same answers, the same
    simulation. Checked this way, whatever moves the body counts (its keys, a constraint, a driver, a parent),
    without overlap having to know what a rig depends on; it costs a check as many evaluations of the rig as the
    apply made (``timings_s.evaluate``)."""

    def __init__(self, rig):
        self._rig = rig
        self.calls: list[list] = []
        self._digest = hashlib.sha1()

    _PASSED = frozenset({"warnings", "check_bones", "obj", "action", "slot"})  # what feeds no simulation

    def __getattr__(self, name):
        if name not in self._PASSED:  # a new question must be recorded, or check would miss what it reads
            raise AttributeError(f"RecordedRig does not record {name!r}: add it (engine.RecordedRig)")
        return getattr(self._rig, name)

    def _answer(self, call: list, *parts) -> None:
        self.calls.append(call)
        self._digest.update(json.dumps(call).encode())
        for part in parts:
            self._digest.update(part if isinstance(part, bytes) else np.ascontiguousarray(part).tobytes())

    @property
    def metres_per_unit(self) -> float:
        value = self._rig.metres_per_unit
        self._answer(["metres_per_unit"], repr(value).encode())
        return value

    def chain_rest(self, bones: list[str], where: str):
        rest = self._rig.chain_rest(bones, where)
        self._answer(["chain_rest", list(bones)], repr((rest.parent, rest.modes)).encode(), rest.rest, rest.length)
        return rest

    def rotation_value(self, bone: str):
        value = self._rig.rotation_value(bone)
        keyed = self._rig.keyed_rotation_components(bone)  # only the unkeyed components feed a simulation
        self._answer(["rotation_value", bone],
                     np.asarray([0.0 if i in keyed else float(v) for i, v in enumerate(value)], dtype=np.float64))
        return value

    def evaluate(self, frames, world_bones, chain_bones, still=frozenset(), more=None):
        sampled = self._rig.evaluate(frames, world_bones, chain_bones, still, more)
        frames = sampled.frames if more is not None else frames  # (every frame evaluated: replay asks them at once)
        self._answer(["evaluate", [float(f) for f in frames], list(world_bones), list(chain_bones), sorted(still)],
                     sampled.world, sampled.basis)
        return sampled

    def object_bounds(self, name: str, where: str = ""):
        """``BlenderRig.object_bounds``, recorded: a re-apply fits another shape when the mesh changed."""
        low, high = self._rig.object_bounds(name, where)
        self._answer(["object_bounds", name], low, high)
        return low, high

    def fitted_colliders(self, spec: list, chain_bones: list[str], clearance: float):
        """``fit_auto_colliders`` of the group ``spec`` (``[include, exclude, percentile, min_weight]``) on this
        rig's armature, recorded: a re-apply fits other colliders when the body's mesh or weights changed."""
        include, exclude, percentile, min_weight = spec
        fits, meshes = fit_auto_colliders(self._rig.obj, AutoColliders(tuple(include), tuple(exclude), percentile,
                                                                       min_weight),
                                          chain_bones=chain_bones, metres_per_unit=self._rig.metres_per_unit,
                                          clearance=clearance)
        self._answer(["fitted_colliders", list(spec), list(chain_bones), clearance],
                     json.dumps([[f.bone, f.points, f.why, f.capsule and f.capsule.as_dict()] for f in fits]).encode())
        return fits, meshes

    def digest(self) -> str:
        return self._digest.hexdigest()

    @classmethod
    def replay(cls, rig, calls: list[list]) -> str:
        """The digest ``rig`` answers ``calls`` (a ``RecordedRig``'s) with now."""
        again = cls(rig)
        for name, *args in calls:
            if name == "metres_per_unit":
                _ = again.metres_per_unit
            elif name == "evaluate":
                again.evaluate(np.asarray(args[0], dtype=np.float64), args[1], args[2], frozenset(args[3]))
            else:
                getattr(again, name)(*args, *([""] if name == "chain_rest" else []))
        return again.digest()


def considered(pipeline, chains: dict[str, list[str]], channels) -> list[str]:
    """The ids of ``channels`` ((id, bone, property) each) some pass of ``pipeline`` works on: a bone of one of its
    chains, a property of its channel types (``pipeline._select``). A channel none works on has no say in what
    overlap writes, however it changes."""
    wanted = {(b, prop) for p in pipeline for c in p.chains if c in chains for b in chains[c] for prop in p.channels}
    return sorted(cid for cid, bone, prop in channels if (bone, prop) in wanted)


def run_inputs(frame_range, fps: float, *, rig: RecordedRig | None = None, chains: dict | None = None,
               read: list[str] = (), unchanged: list = ()) -> dict:
    """What a run read besides the keys overlap keeps (recorded by apply, compared by ``overlap check``): the
    frame rate, the frame range, each chain's bones as resolved, the channels of their bones its passes work on
    (``read``, channel ids: ``considered``) and the key positions of those it left as they were (``unchanged``:
    their F-Curves), and the rig's answers to a world-space pass (``RecordedRig``)."""
    out = {"fps": float(fps), "frame_range": [int(f) for f in frame_range], "chains": dict(chains or {}),
           "read": sorted(read), "kept": [channel_id(fc.data_path, fc.array_index) for fc in unchanged],
           "kept_digest": backup.keys_digest(unchanged)}
    if rig is not None and rig.calls:
        out.update(rig_calls=rig.calls, rig_digest=rig.digest())
    return out


# --------------------------------------------------------------------------- one target's run


@dataclass
class TargetRun:
    """One target's run: what ``read_target`` read (its channels, by channel id), and its time split."""

    config: Config
    target: Target
    originals: object  # the action's copy holding its originals: the chains' keys are read from it
    pipeline: tuple[PassSpec, ...]  # the config's passes on this target's chains
    frame_range: tuple[int, int]
    fps: float
    chains: dict[str, list[str]]  # chain -> its bones as resolved, root first
    rig: RecordedRig
    curves: dict[str, Curve]  # channel id -> its keys as read
    counts: dict[str, int]  # its key count as read
    fcurve_of: dict  # its F-Curve (``write_back`` adds the created ones)
    twin_of: dict  # its F-Curve in the copy of the originals (its keys are read from there)
    loops_itself: dict[str, bool]  # it loops by its own Cycles modifier
    layered: dict[str, list[str]]  # the modifiers acting on top of its keys
    keys_before: tuple[float, float] | None  # the chains' keys' frame range before the run, when NLA or a
    # frame_range needs it
    timings: dict[str, float] = field(default_factory=dict)
    colliders: dict = field(default_factory=dict)  # the collider groups its passes use, fitted ones concrete

    def sample(self, curves: list[Curve], start: int, end: int) -> np.ndarray:
        """Each curve's keys as Blender plays them, without the modifiers layered on top (README "Modifiers").

        Curves no pass has changed yet, with no such modifier, are sampled from their real F-Curves (one action
        copy, no rewrite); the others from their keys on scratch curves.
        """
        began = time.perf_counter()
        try:
            pristine, changed = [], []
            for i, c in enumerate(curves):  # `cyclic: true` on a curve without a Cycles modifier needs the scratch loop
                cid = c.channel_id
                as_read = self.curves.get(cid) is c and c.cyclic == self.loops_itself[cid] and not self.layered[cid]
                (pristine if as_read else changed).append(i)
            if not changed:  # a first pass's usual case: no copy of a rig's samples into place
                return evaluate_fcurves([self.fcurve_of[c.channel_id] for c in curves], start, end)
            out = np.empty((len(curves), end - start + 1))
            if pristine:
                out[pristine] = evaluate_fcurves([self.fcurve_of[curves[i].channel_id] for i in pristine], start, end)
            if changed:
                out[changed] = sample_curves([curves[i] for i in changed], start, end, self.target.action)
            return out
        finally:
            self.timings["sample"] += time.perf_counter() - began


def read_target(config: Config, target: Target, *, where: str, originals, report: dict) -> TargetRun:
    """Read ``target``'s chains and their channels (the action holding its originals, ``originals`` their copy)
    and check them; adds the warnings of what was read to ``report``. ``where``: the input file."""
    armature, action, slot = target.armature, target.action, target.slot
    fcurves = compat.action_fcurves(action, slot)
    twins = compat.action_fcurves(originals, compat.find_slot(originals, compat.slot_identifier(slot)))
    pipeline = tuple(p for p in (dataclasses.replace(p, chains=tuple(c for c in p.chains if c in target.chains))
                                 for p in config.pipeline) if p.chains)
    frame_range = config.frame_range or scene.playable_frame_range(action, where)
    fps = scene.fps()
    report["warnings"] += list(dict.fromkeys(w for p in pipeline for w in PASSES[p.name].warn_at(p.params, fps)))
    skeleton = scene.skeleton_of(armature)
    keyed_channels = scene.keyed_channels(fcurves, twins)  # counted on the copy: action.copy() keeps the order
    keyed = {bone for _fc, _twin, (_path, bone, _prop), _count in keyed_channels}
    in_world = world_chains(pipeline)
    chains = {name: resolve_chain(config.chains[name], skeleton,
                                  set(skeleton.bones) if name in in_world else keyed, target.label)
              for name in target.chains}
    _check_disjoint(pipeline, chains)
    _check_baked(fcurves, pipeline, chains, armature, action)
    rig = RecordedRig(BlenderRig(armature, action, slot))
    colliders = resolved_colliders(config, pipeline, rig=rig, chains=chains, label=target.label, report=report)
    _check_world_inputs(colliders, pipeline, chains=chains, skeleton=skeleton)
    report["warnings"] += rig.warnings(list(chains), chains, target.label)
    report["warnings"] += scene.playing_warnings(armature, action, target.label)
    chain_bones = {b for bones in chains.values() for b in bones}
    chain_channels = [c for c in keyed_channels if c[2][1] in chain_bones]  # only the chains' channels are read
    counts_read = [c[3] for c in chain_channels]
    every_co = read_field_flat([c[1] for c in chain_channels], "co", counts_read)  # one array: checked at once
    run = TargetRun(config, target, originals, pipeline, frame_range, fps, chains, rig, curves={}, counts={},
                    fcurve_of={}, twin_of={}, loops_itself={}, layered={}, keys_before=None, colliders=colliders)
    for (fc, twin, bone_path, count), co in zip(chain_channels, split_flat(every_co, counts_read, 1)):
        own, layers = loop_and_layers(fc)
        curve = read_curve(fc, source=twin, bone_path=bone_path, cyclic=config.cyclic or own, known={"co": co})
        cid = curve.channel_id
        run.curves[cid], run.counts[cid], run.fcurve_of[cid], run.twin_of[cid] = curve, count, fc, twin
        run.loops_itself[cid], run.layered[cid] = own, layers
    _check_curves(run, in_world, every_co)
    if nla.strips_of(armature, action) or config.frame_range:
        run.keys_before = nla.key_range(action, slot, frozenset(c[0] for c in chain_channels), every_co[:, 0])
    keys_before = run.keys_before
    if config.frame_range and keys_before and (frame_range[0] < keys_before[0] - 1e-6
                                               or frame_range[1] > keys_before[1] + 1e-6):
        report["warnings"].append(f"frame_range [{frame_range[0]}, {frame_range[1]}] reaches beyond the keys of "
                                  f"action {action.name!r} ({keys_before[0]:g}-{keys_before[1]:g}): the passes "
                                  "that key every frame (msd, dynamics) add flat keys there")
    return run


# --------------------------------------------------------------------------- colliders from the body


def fit_auto_colliders(armature, spec: AutoColliders, *, chain_bones=(), metres_per_unit: float = 1.0,
                       clearance: float = 0.0):
    """The fits (``collider_fit.Fit``, one per deform bone ``spec`` selects, the ``chain_bones`` left out: a
    collider may not be simulated) of the meshes ``armature`` deforms, and those meshes' names. A capsule is
    thinned or shortened to keep ``clearance`` (metres, the joints' hit radius) from the rest tail of every chain
    bone (a dynamics joint), skipped where that leaves it nothing (``collider_fit.clear_of``)."""
    chain = list(dict.fromkeys(chain_bones))
    bones = [b for b in collider_fit.selected(skin.deform_bones(armature), spec.include, spec.exclude)
             if b not in set(chain)]
    vertices, meshes = skin.bone_vertices(armature, bones)
    frames = skin.rest_frames(armature, bones + [b for b in chain if b in armature.data.bones])
    # each chain bone's rest tail (a joint): its head, its length along its Y axis
    joints = np.array([frames[b][0][:3, 3] + frames[b][1] * frames[b][0][:3, 1] for b in chain if b in frames])
    joints = joints.reshape(-1, 3)
    fits = []
    for bone in bones:
        rest, length = frames[bone]
        got = vertices.get(bone)
        if got is None:
            fits.append(collider_fit.Fit(bone, None, 0, "no vertex of the armature's meshes is weighted to it"))
            continue
        fit = collider_fit.fit_capsule(bone, got.points, got.weights, rest, length, percentile=spec.percentile,
                                       min_weight=spec.min_weight, metres_per_unit=metres_per_unit)
        fits.append(collider_fit.clear_of(fit, rest, joints, clearance=clearance, metres_per_unit=metres_per_unit))
    return fits, meshes


def resolved_colliders(config: Config, pipeline, *, rig: RecordedRig, chains: dict[str, list[str]], label: str,
                       report: dict) -> dict:
    """The collider groups ``pipeline``'s passes use, each fitted group (``AutoColliders``) made concrete capsules
    on this target's armature (every chain bone left out) and listed in ``report["colliders_fitted"]``. An error
    when a fitted group gets no capsule: a group that collides with nothing is a silent mistake."""
    groups_of = {p.index: [g for name in collider_params(PASSES[p.name]) for g in getattr(p.params, name)]
                 for p in pipeline}
    used = list(dict.fromkeys(g for groups in groups_of.values() for g in groups))
    out = {}
    chain_bones = [b for bones in chains.values() for b in bones]
    for group in used:
        spec = config.colliders[group]
        if not isinstance(spec, AutoColliders):
            out[group] = tuple(bounds_shape(s.object, *rig.object_bounds(s.object, s.where), rig.metres_per_unit,
                                            s.where) if isinstance(s, Bounds) else s for s in spec)
            continue
        clearance = max((PASSES[p.name].joint_radius(p.params) for p in pipeline if group in groups_of[p.index]),
                        default=0.0)
        fits, meshes = rig.fitted_colliders([list(spec.include), list(spec.exclude), spec.percentile,
                                             spec.min_weight], chain_bones, float(clearance))
        capsules = tuple(f.capsule for f in fits if f.capsule is not None)
        if not capsules:
            why = (f"armature {label} deforms no mesh (no Armature modifier uses it)" if not meshes else
                   f"no deform bone of armature {label} matches include {list(spec.include)} and not exclude "
                   f"{list(spec.exclude)}" if not fits else
                   "no bone got a capsule (" + "; ".join(f"{f.bone}: {f.why}" for f in fits[:4]) + ")")
            raise InputError(f"collider group {group!r} (auto) fits no capsule: {why}", where=spec.where)
        report.setdefault("colliders_fitted", []).append({
            "armature": label, "group": group, "meshes": meshes,
            "colliders": [f.capsule.as_dict() | {"vertices": f.points, "axis": f.axis} for f in fits
                          if f.capsule is not None],
            "skipped": [{"bone": f.bone, "why": f.why} for f in fits if f.capsule is None],
            "thinned": [{"bone": f.bone, "why": f.why} for f in fits if f.capsule is not None and f.why]})
        out[group] = capsules
    return out


def run_passes(run: TargetRun, report: dict) -> tuple[dict[str, Curve], list[PassResult]]:
    """The pipeline on ``run``'s curves: the new state of every channel and each pass's result
    (``timings_s.passes``, which includes ``sample``)."""
    started = time.perf_counter()
    run.timings["sample"] = 0.0
    report["warnings"] += [f"{cid} has F-Curve modifiers ({', '.join(types)}): the passes work on its keys and the "
                           "modifiers keep acting on the result (what a pass reports as played is its keys' playback)"
                           for cid, types in run.layered.items() if types]
    new_state, results = run_pipeline(run.curves, run.chains, run.pipeline, run.frame_range, run.sample, fps=run.fps,
                                      rig=run.rig, collider_groups=run.colliders, cyclic=run.config.cyclic)
    run.timings["passes"] = time.perf_counter() - started
    return new_state, results


@dataclass
class Written:
    """What ``write_back`` wrote: the changed and the created channel ids, and the NLA strips it widened."""

    changed: list[str]
    created: list[str]
    strips: list[str]


def write_back(run: TargetRun, new_state: dict[str, Curve], report: dict) -> Written:
    """Write ``new_state`` into the action: keep the originals (dropped when nothing changed), write the new keys
    (creating channels), widen NLA strips, and record the config and what the run read (``run_inputs``)."""
    started = time.perf_counter()
    config, action = run.config, run.target.action
    check_written(new_state, [cid for cid in new_state if new_state[cid] is not run.curves.get(cid)],
                  f"{config.path} action {action.name!r}")
    written = _write_keys(run, new_state, report)
    if written.changed or written.created:
        backup.record_config(action, config.digest(), str(config.path.resolve()))
        read = considered(run.pipeline, run.chains, [(cid, c.bone, c.prop) for cid, c in run.curves.items()])
        kept = set(written.changed)
        backup.record_inputs(action, run_inputs(run.frame_range, run.fps, rig=run.rig, chains=run.chains, read=read,
                                                unchanged=[run.fcurve_of[cid] for cid in read if cid not in kept]))
    run.timings["write_back"] = time.perf_counter() - started
    return written


def _write_keys(run: TargetRun, new_state: dict[str, Curve], report: dict) -> Written:
    """``write_back``'s keys: the originals kept, the changed and created channels written in one conversion per
    attribute, recorded as written; the NLA strips playing the action widened to its new keys."""
    action, slot, armature, by_id = run.target.action, run.target.slot, run.target.armature, run.curves
    changed = [cid for cid in by_id if new_state[cid] is not by_id[cid]]
    created = [cid for cid in new_state if cid not in by_id]
    if not (changed or created):
        backup.drop_originals(run.originals)
        return Written(changed, created, [])
    groups = compat.channel_groups(action, slot)
    new_groups = sorted({new_state[c].bone for c in created} - groups)
    backup.save_backup(action, slot, run.originals, [(by_id[c].data_path, by_id[c].array_index) for c in changed],
                       created=[(new_state[c].data_path, new_state[c].array_index) for c in created],
                       created_groups=new_groups, owner=armature)
    ids = changed + created
    keys = [new_state[c].keys for c in ids]
    counts = [len(k["co"]) for k in keys]
    # One conversion per attribute for all curves, written and recorded as written: the positions, and the
    # handles of the curves whose handles are written as given (Blender computes the others').
    positions = backup.stored_flat([k["co"] for k in keys])
    stored = [{"co": co} for co in split_flat(positions, counts, 2)]
    given = [i for i, cid in enumerate(ids) if not new_state[cid].recalc_handles]
    for name in backup.HANDLE_FIELDS:
        flat = backup.stored_flat([keys[i][name] for i in given])
        for i, part in zip(given, split_flat(flat, [counts[i] for i in given], 2)):
            stored[i][name] = part
    written = []
    for cid, arrays in zip(changed, stored):
        written.append(write_keys(run.fcurve_of[cid], new_state[cid].keys, new_state[cid].recalc_handles,
                                  previous=by_id[cid].keys, stored=arrays))
    for cid, arrays in zip(created, stored[len(changed):]):
        curve = new_state[cid]
        run.fcurve_of[cid] = compat.new_fcurve(action, slot, curve.data_path, curve.array_index, curve.bone)
        written.append(write_keys(run.fcurve_of[cid], curve.keys, curve.recalc_handles, stored=arrays))
    backup.record_written(action, [(new_state[c].data_path, new_state[c].array_index) for c in ids], keys,
                          [new_state[c].recalc_handles for c in ids], written, positions, stored)
    strips = []
    if nla.strips_of(armature, action):
        keys_after = nla.key_range(action, slot)
        if run.keys_before and keys_after:
            widened, warnings = nla.follow(armature, action, run.keys_before, keys_after)
            backup.record_nla(action, widened)
            strips = [f"{s['strip']} (track {s['track']})" for s in widened]
            report["warnings"] += warnings
    return Written(changed, created, strips)


# --------------------------------------------------------------------------- checks of a run


def _check_curves(run: TargetRun, in_world: set[str], every_co: np.ndarray) -> None:
    """Every chain a key-based pass uses has keys in the action, and no key or handle holds NaN or infinity, nor
    +-FLT_MAX, what Blender keeps for an infinite value (a pass would spread it; ``every_co``: the keys of
    ``run.curves``, one array). A chain of ``in_world`` (``world_chains``) needs no keys: the body's motion
    drives it."""
    action, curves = run.target.action, run.curves
    keyed = {c.bone for c in curves.values()}
    for name, bones in run.chains.items():
        if name not in in_world and not keyed.intersection(bones):
            raise InputError(f"chain {name!r} has no keys in action {action.name!r} (bones: {', '.join(bones)})",
                             where=run.config.chains[name].where)
    for cid, curve in curves.items() if not_stored_finite(every_co).any() else ():  # one check for all first
        bad = not_stored_finite(curve.keys["co"])
        if bad.any():
            frames = ", ".join(f"{f:g}" for f in curve.times[bad][:5])
            raise InputError(f"bone {curve.bone!r}: channel {cid} has NaN or infinite keys (at frames {frames}): "
                             "fix the curve in Blender first", where=f"action {action.name!r}")
    handles = [curve.keys[name] for curve in curves.values() for name in ("handle_left", "handle_right")]
    for cid, curve in curves.items() if handles and not_stored_finite(np.concatenate(handles)).any() else ():
        # a handle out at infinity makes its segment play infinite values
        bad = not_stored_finite(curve.keys["handle_left"]) | not_stored_finite(curve.keys["handle_right"])
        if bad.any():
            frames = ", ".join(f"{f:g}" for f in curve.times[bad][:5])
            raise InputError(f"bone {curve.bone!r}: channel {cid} has NaN or infinite handles (of the keys at frames "
                             f"{frames}): fix the curve in Blender first", where=f"action {action.name!r}")


# Blender stores key positions and handles as float32: an infinite value typed in is kept as FLT_MAX
# (3.4028235e38), and a float64 beyond FLT_MAX is written as infinity. From this magnitude on, a value is infinite.
STORED_INFINITE = 3.4e38


def not_stored_finite(points: np.ndarray) -> np.ndarray:
    """Per key of ``points`` ``(keys, 2)`` (positions or handles): NaN, infinite, or so large that Blender holds it
    as infinite (``STORED_INFINITE``)."""
    return ~(np.abs(np.asarray(points, dtype=np.float64)) < STORED_INFINITE).all(axis=-1)


def check_written(state: dict[str, Curve], ids: list[str], where: str) -> None:
    """The last guard before anything is written: every key position, and every handle overlap gives, of the
    curves ``ids`` of ``state`` is a number Blender stores as a finite float32. An error at ``where`` otherwise
    (nothing written), whatever pass made it."""
    for cid in ids:
        curve = state[cid]
        for name in ("co",) if curve.recalc_handles else ("co", "handle_left", "handle_right"):
            bad = not_stored_finite(curve.keys[name])
            if bad.any():
                frames = ", ".join(f"{f:g}" for f in np.asarray(curve.keys["co"])[bad, 0][:5])
                raise InputError(f"the pipeline gave channel {cid} of bone {curve.bone!r} a value Blender cannot store "
                                 f"as a finite number ({name} of the keys at frames {frames}; |x| >= {STORED_INFINITE:g} is "
                                 "infinite to it): the parameters are too extreme for this shot; nothing was "
                                 "written", where=where)


def _check_disjoint(pipeline, chains: dict[str, list[str]]) -> None:
    """A bone may not be in two chains of one pass: it would be processed twice."""
    for spec in pipeline:
        owner: dict[str, str] = {}
        for chain in spec.chains:
            for bone in chains[chain]:
                if bone in owner:
                    raise InputError(f"bone {bone!r} is in chains {owner[bone]!r} and {chain!r} of this pass",
                                     where=spec.where)
                owner[bone] = chain


def _check_baked(fcurves, pipeline, chains: dict[str, list[str]], armature, action) -> None:
    """No pass works on a baked channel (sampled points, no keys: Blender's Bake Curve): the passes read and write
    keys, so a key-based pass would skip it and a pass creating its bones' rotation channels (``reads_world``:
    dynamics, in each bone's rotation mode) would meet it."""
    wanted = {}
    for spec in pipeline:
        for bone in (b for c in spec.chains for b in chains[c]):
            props = set(spec.channels)
            if PASSES[spec.name].reads_world:
                props.add(mode_channels(armature.pose.bones[bone].rotation_mode)[0])
            wanted.update({(bone, prop): spec.name for prop in props})
    for fc in fcurves:
        parsed = parse_bone_path(fc.data_path)
        if parsed is not None and parsed in wanted and not len(fc.keyframe_points) and len(fc.sampled_points):
            raise InputError(f"bone {parsed[0]!r}: channel {fc.data_path}[{fc.array_index}] is baked (sampled points, "
                             f"no keys), which pass {wanted[parsed]} would write: overlap works on keys; convert the "
                             "samples to keys first (the Graph Editor's Samples to Keys)",
                             where=f"action {action.name!r}")


def _check_world_inputs(colliders: dict, pipeline, *, chains: dict[str, list[str]], skeleton) -> None:
    """A pass that follows the rig as the file plays it (``PassInfo.reads_world``): no earlier pass may change a
    bone it depends on (its chains, the bones it names besides them (``PassInfo.world_bones``: a collider's, of
    the concrete ``colliders`` groups), and every bone above them)."""
    for spec in pipeline:
        info = PASSES[spec.name]
        if not info.reads_world:
            continue
        needs = set()
        for bone in [b for c in spec.chains for b in chains[c]] + list(info.world_bones(spec.params, colliders)):
            while bone is not None and bone not in needs:
                needs.add(bone)
                bone = skeleton.parents.get(bone)
        for earlier in [p for p in pipeline if p.index < spec.index]:
            touched = sorted(needs.intersection(b for c in earlier.chains for b in chains[c]))
            if touched:
                raise InputError(f"this {spec.name} pass follows the rig as the file plays it, but pipeline"
                                 f"[{earlier.index}] ({earlier.name}) first changes bone {touched[0]!r} it depends on: "
                                 f"put the {spec.name} pass before it", where=spec.where)
