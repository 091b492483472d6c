"""The commands' work: open a .blend, run the pipeline, write outputs. Talks to Blender only through ``blend/``."""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import hashlib
import json
import resource
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .blend import BLENDER_VERSION, IMPORT_BPY_S, backup, compat, nla, scene
from .blend.fcurves import (
    evaluate_fcurves,
    fcurve_index,
    loop_and_layers,
    read_curve,
    read_field_flat,
    sample_curves,
    write_keys,
)
from .blend.rig import BlenderRig
from .chains import resolve_chain
from .config import Config, Reference
from .curves import channel_id, parse_bone_path, split_flat
from .errors import InputError, OverlapError
from .files import sha256
from .metrics import msdeval
from .paths import Paths
from .pipeline import check_sampling_size, run_pipeline
from .report import chain_summary, file_entry, msdeval_block, new_report, pass_entries, totals, write_report
from .stdio import held_signals


def _open(path: Path, timings: dict) -> dict:
    """Check and load ``path``; returns its report entry (path and sha256)."""
    started = time.perf_counter()
    scene.check_blend_file(path)
    entry = file_entry(path, sha256(path))
    scene.open_blend(path)
    timings["load"] = time.perf_counter() - started
    return entry


@dataclass
class Target:
    """One armature of the config, the action it processes there, and the config's chains on it."""

    armature: object
    action: object
    slot: object
    chains: list[str]
    label: str


def _targets(config: Config) -> list[Target]:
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
    targets, owner = [], {}
    for armature, action, slot, names in groups.values():
        label = scene.label(armature)
        if action.library is not None:
            raise InputError(f"action {action.name!r} is linked from library {action.library.filepath!r} (read-only): "
                             "make it local first", where=str(config.path))
        if action.name in owner and owner[action.name] != label:
            raise InputError(f"armatures {owner[action.name]} and {label} would both process action {action.name!r}: "
                             "give each its own action", where=str(config.path))
        owner[action.name] = label
        targets.append(Target(armature, action, slot, names, label))
    return targets


class RecordedRig:
    """The rig (``BlenderRig``) the pipeline asks, keeping what it was asked and a digest of every answer: what a
    dynamics pass read of the rig as Blender plays it (the bones it follows and collides with, at each step, its
    chains' rest and own pose). ``overlap check`` asks the same again (``replay``): the same answers, the same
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
            raise AttributeError(f"RecordedRig does not record {name!r}: add it (jobs.RecordedRig)")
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

    def evaluate(self, frames, world_bones, chain_bones, still=frozenset()):
        sampled = self._rig.evaluate(frames, world_bones, chain_bones, still)
        self._answer(["evaluate", [float(f) for f in frames], list(world_bones), list(chain_bones), sorted(still)],
                     sampled.world, sampled.basis)
        return sampled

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


def run_inputs(frame_range, fps: float, rig: RecordedRig | None = None, chains: dict | None = None,
               read: list[str] = (), unchanged: list = ()) -> dict:
    """What a run read besides the keys overlap keeps (recorded by apply, compared by ``overlap check``): the
    frame rate, the frame range, each chain's bones as resolved, the channels of their bones its passes work on
    (``read``, channel ids: ``considered``) and the key positions of those it left as they were (``unchanged``:
    their F-Curves), and the rig's answers to a dynamics pass (``RecordedRig``)."""
    out = {"fps": float(fps), "frame_range": [int(f) for f in frame_range], "chains": dict(chains or {}),
           "read": sorted(read), "kept": [channel_id(fc.data_path, fc.array_index) for fc in unchanged],
           "kept_digest": backup.keys_digest(unchanged)}
    if rig is not None and rig.calls:
        out.update(rig_calls=rig.calls, rig_digest=rig.digest())
    return out


def apply(config: Config, paths: Paths, plot_dir: Path | None = None, discard_edits: bool = False) -> dict:
    """Run the config's pipeline on ``paths.input`` and write ``paths.output`` and the report.

    Each armature the config names is processed in turn (``report["armatures"]``); the top-level ``armature``,
    ``action``, ``slot``, ``frame_range`` of the report are the first one's. With ``plot_dir``, also PNGs of the
    changed channels (original, result, reference). A file overlap processed before starts again from its
    originals; if its processed channels were edited since, that is refused (InputError listing them) unless
    ``discard_edits``.
    """
    job_started = time.perf_counter()
    report = new_report("apply", BLENDER_VERSION)
    timings = report["timings_s"]
    timings["import_bpy"] = IMPORT_BPY_S
    report["config"] = config.to_dict()
    report["warnings"] += list(config.warnings)
    report["input"] = _open(paths.input, timings)
    started = time.perf_counter()
    process_open_file(config, paths, report, plot_dir, discard_edits)
    timings["process"] = time.perf_counter() - started - timings.get("msdeval", 0.0) - timings.get("plots", 0.0)

    started = time.perf_counter()
    with held_signals():  # the .blend and its report, both or neither: SIGINT/SIGTERM wait for the report
        scene.save_blend(paths.output)
        timings["save"] = time.perf_counter() - started
        report["output"] = file_entry(paths.output, sha256(paths.output))
        timings["total"] = time.perf_counter() - job_started
        report["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB
        if paths.report:
            write_report(report, paths.report)
    return report


def process_open_file(config: Config, paths: Paths, report: dict, plot_dir: Path | None = None,
                      discard_edits: bool = False) -> None:
    """``apply``'s work on the file open in Blender, between loading and saving (the panel calls it alone).

    Fills ``report``. An OverlapError it raises carries ``file_changed``: True when the open file had already
    changed (an action put back to its originals, or one armature of several processed). A missing library is a
    warning, and an InputError it may have caused starts with it.
    """
    missing = scene.missing_libraries()
    report["warnings"] += missing
    changed, outcomes = False, []
    try:
        targets = _targets(config)
        # every action's hand edits named at once, before any is changed
        _check_edits([t.action for t in targets if backup.is_processed(t.action)], discard_edits, report,
                     str(paths.input), "re-applying")
        for target in targets:
            changed = changed or backup.has_backup(target.action)  # re-applying starts by restoring the originals
            with _collector_paused():
                outcomes.append(_apply_target(config, target, paths, report, plot_dir, discard_edits))
            changed = True
    except OverlapError as exc:
        exc.file_changed = changed
        if not (missing and isinstance(exc, InputError)):
            raise
        caused = InputError(f"{missing[0]}, which may cause: {exc.message}", where=exc.where)
        caused.file_changed = changed
        raise caused from None
    summarise_targets(config, report, targets, outcomes)


@contextlib.contextmanager
def _collector_paused():
    """Python's cycle collector paused for one armature's run: the run makes thousands of short-lived objects (a
    Curve and key arrays per channel), whose collections cost a whole rig ~0.7 ms and find nothing; whatever a
    run leaves cyclic (a caught exception's frames) is collected once the collector resumes."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def summarise_targets(config: Config, report: dict, targets: list[Target], outcomes: list[dict]) -> None:
    """Fill ``report``'s top level from the armatures processed (``_apply_target``'s outcomes, in order): the first
    one's armature/action/slot/frame range, every pass merged, totals, timings and MSDeval over all of them."""
    timings = report["timings_s"]
    first = outcomes[0]
    report.update(armature=targets[0].label, action=targets[0].action.name, slot=first["slot"],
                  frame_range=first["frame_range"], fps=scene.fps())
    report["armatures"] = outcomes
    report["passes"] = _merge_passes([o.pop("passes") for o in outcomes])
    report["totals"] = totals(report["chains"])
    for key in ("channels_changed", "channels_created"):
        report["totals"][key] = sum(o[key] for o in outcomes)
    report["resettable"] = bool(report["totals"]["channels_changed"] or report["totals"]["channels_created"])
    for key in ("read", "sample", "passes", "write_back", "msdeval", "plots"):
        if any(key in o["timings_s"] for o in outcomes):
            timings[key] = sum(o["timings_s"].get(key, 0.0) for o in outcomes)
    if config.reference is not None:
        report["msdeval"] = _merge_msdeval([o.pop("msdeval") for o in outcomes])


def _merge_passes(per_target: list[list[dict]]) -> list[dict]:
    """One entry per pass of the config: each target's chains together, times added, warnings joined."""
    merged = {}
    for entries in per_target:
        for entry in entries:
            into = merged.setdefault(entry["index"], {**entry, "chains": {}, "time_s": 0.0, "warnings": []})
            into["chains"].update(entry["chains"])
            into["time_s"] += entry["time_s"]
            into["warnings"] += entry["warnings"]
    return [merged[i] for i in sorted(merged)]


def _merge_msdeval(blocks: list[dict]) -> dict:
    """The targets' MSDeval blocks as one: channels keyed ``<armature>:<channel>`` once there are several."""
    if len(blocks) == 1:
        return blocks[0]
    out = {"reference": blocks[0]["reference"], "channels": {}, "bones": {}, "chains": {}, "missing_in_reference": []}
    for block, target in zip(blocks, range(len(blocks))):
        for key in ("channels", "bones"):
            out[key].update({f"{target}:{k}": v for k, v in block[key].items()})
        out["chains"].update(block["chains"])
        out["missing_in_reference"] += block["missing_in_reference"]
    values = list(out["channels"].values())
    out["overall"] = sum(values) / len(values) if values else None
    return out


def _apply_target(config: Config, target: Target, paths: Paths, report: dict, plot_dir: Path | None,
                  discard_edits: bool) -> dict:
    """Process one armature's chains through the pipeline; adds its chains and warnings to ``report``.

    Returns its entry of ``report["armatures"]`` (with its ``passes`` and ``msdeval`` for the caller to merge).
    """
    timings: dict[str, float] = {}
    action, slot = target.action, target.slot
    started = time.perf_counter()
    source = backup.copied_from(action)
    if source is not None:  # a copy the animator made: a new animation, whose keys are the input as they are
        backup.forget_copied(action)
        report["warnings"].append(f"action {action.name!r} is a copy of action {source!r}, which overlap processed: "
                                  f"processed as it is, as a new animation (not from {source!r}'s originals)")
    if backup.has_backup(action):
        stored_slot = backup.backup_info(action)["slot"]
        if not compat.same_slot(action, stored_slot, slot):  # a record made before slots names the legacy one
            raise InputError(f"action {action.name!r} was processed on slot {stored_slot!r}, not "
                             f"{compat.slot_identifier(slot)!r}: reset it first", where=str(paths.input))
        backup.restore_backup(action, recreate_missing=discard_edits, where=str(paths.input))
        report["reapplied"] = True
        report["warnings"].append(f"action {action.name!r} was already processed by overlap: started again from "
                                  "the originals")
    originals = backup.copy_originals(action)  # before anything changes: the chains' keys are read from it
    try:
        return _process_target(config, target, paths, report, plot_dir, originals, timings, started)
    except BaseException:
        if not backup.has_backup(action):  # the run stopped before keeping it
            backup.drop_originals(originals)
        raise


def _process_target(config: Config, target: Target, paths: Paths, report: dict, plot_dir: Path | None, originals,
                    timings: dict, started: float) -> dict:
    """``_apply_target`` once the action holds its originals and ``originals`` is their copy."""
    armature, action, slot = target.armature, target.action, target.slot
    fcurves = compat.action_fcurves(action, slot)
    twins = compat.action_fcurves(originals, compat.find_slot(originals, compat.slot_identifier(slot)))
    pipeline = tuple(p for p in (dataclasses.replace(p, chains=tuple(c for c in p.chains if c in target.chains))
                                 for p in config.pipeline) if p.chains)
    frame_range = config.frame_range or scene.playable_frame_range(action, str(paths.input))
    fps = scene.fps()
    if abs(fps - 24) > 0.01 and any(p.name == "msd" and p.params.solver == "per_frame" for p in pipeline):
        report["warnings"].append(
            f"the msd spring is per frame and its presets are tuned at 24 fps: at {fps:g} fps its motion "
            f"is {fps / 24:.3g}x as fast in seconds (solver: time keeps it in seconds)")
    skeleton = scene.skeleton_of(armature)
    keyed_channels = scene.keyed_channels(fcurves, twins)  # counted on the copy: action.copy() keeps the order
    keyed = {bone for _fc, _twin, (_path, bone, _prop), _count in keyed_channels}
    simulated = {c for p in pipeline if p.name == "dynamics" for c in p.chains}  # need no keys of their own
    chains = {name: resolve_chain(config.chains[name], skeleton,
                                  set(skeleton.bones) if name in simulated else keyed, target.label)
              for name in target.chains}
    _check_disjoint(pipeline, chains)
    _check_world_inputs(config, pipeline, chains, skeleton)
    rig = RecordedRig(BlenderRig(armature, action, slot))
    report["warnings"] += rig.warnings(list(chains), chains, target.label)
    report["warnings"] += scene.playing_warnings(armature, action, target.label)
    chain_bones = {b for bones in chains.values() for b in bones}
    chain_channels = [c for c in keyed_channels if c[2][1] in chain_bones]  # only the chains' channels are read
    counts_read = [c[3] for c in chain_channels]
    every_co = read_field_flat([c[1] for c in chain_channels], "co", counts_read)  # one array: checked at once
    by_id = {}
    counts = {}  # channel id -> its key count as read
    fcurve_of = {}
    twin_of = {}  # channel id -> its F-Curve in the copy of the originals (its keys are read from there)
    loops_itself = {}  # channel id -> its F-Curve loops by its own Cycles modifier (``is_cyclic``)
    layered = {}  # channel id -> the modifiers acting on top of its keys
    for (fc, twin, bone_path, count), co in zip(chain_channels, split_flat(every_co, counts_read, 1)):
        own, layers = loop_and_layers(fc)
        curve = read_curve(fc, source=twin, bone_path=bone_path, cyclic=config.cyclic or own, known={"co": co})
        cid = curve.channel_id
        by_id[cid], counts[cid], fcurve_of[cid], twin_of[cid], loops_itself[cid], layered[cid] = (
            curve, count, fc, twin, own, layers)
    _check_curves(config, pipeline, action, chains, by_id, every_co)
    keys_before = nla.key_range(action, slot, frozenset(c[0] for c in chain_channels), every_co[:, 0]) if (
        nla.strips_of(armature, action) or config.frame_range) else None
    if config.frame_range and keys_before and (frame_range[0] < keys_before[0] - 1e-6
                                               or frame_range[1] > keys_before[1] + 1e-6):
        report["warnings"].append(f"frame_range [{frame_range[0]}, {frame_range[1]}] reaches beyond the keys of "
                                  f"action {action.name!r} ({keys_before[0]:g}-{keys_before[1]:g}): the passes "
                                  "that key every frame (msd, dynamics) add flat keys there")
    timings["read"] = time.perf_counter() - started

    started = time.perf_counter()
    timings["sample"] = 0.0
    report["warnings"] += [f"{cid} has F-Curve modifiers ({', '.join(types)}): the passes work on its keys and the "
                           "modifiers keep acting on the result" for cid, types in layered.items() if types]

    def timed_sample(curves, start, end):
        """Each curve's keys as Blender plays them, without the modifiers layered on top (README "Modifiers").

        Curves no pass has changed yet, with no such modifier, are sampled from their real F-Curves (one action
        copy, no rewrite); the others from their keys on scratch curves.
        """
        began = time.perf_counter()
        try:
            pristine, changed = [], []
            for i, c in enumerate(curves):  # `cyclic: true` on a curve without a Cycles modifier needs the scratch loop
                cid = c.channel_id
                as_read = by_id.get(cid) is c and c.cyclic == loops_itself[cid] and not layered[cid]
                (pristine if as_read else changed).append(i)
            if not changed:  # a first pass's usual case: no copy of a rig's samples into place
                return evaluate_fcurves([fcurve_of[c.channel_id] for c in curves], start, end)
            out = np.empty((len(curves), end - start + 1))
            if pristine:
                out[pristine] = evaluate_fcurves([fcurve_of[curves[i].channel_id] for i in pristine], start, end)
            if changed:
                out[changed] = sample_curves([curves[i] for i in changed], start, end, action)
            return out
        finally:
            timings["sample"] += time.perf_counter() - began

    new_state, results = run_pipeline(by_id, chains, pipeline, frame_range, timed_sample, fps=fps, rig=rig,
                                      collider_groups=config.colliders, cyclic=config.cyclic)
    timings["passes"] = time.perf_counter() - started  # includes sample

    started = time.perf_counter()
    _check_written(config, action, new_state, [cid for cid in new_state if new_state[cid] is not by_id.get(cid)])
    changed, created, strips = _write_back(action, slot, armature, originals, by_id, new_state, fcurve_of,
                                           keys_before, report)
    if changed or created:
        backup.record_config(action, config.digest(), str(config.path.resolve()))
        read = considered(pipeline, chains, [(cid, c.bone, c.prop) for cid, c in by_id.items()])
        backup.record_inputs(action, run_inputs(frame_range, fps, rig, chains, read,
                                                [fcurve_of[cid] for cid in read if cid not in set(changed)]))
    timings["write_back"] = time.perf_counter() - started

    bone_of = {cid: curve.bone for cid, curve in new_state.items()}
    before = _by_bone(counts, bone_of)
    after = _by_bone({cid: counts[cid] if curve is by_id.get(cid) else curve.key_count  # what write_keys wrote
                      for cid, curve in new_state.items()}, bone_of)
    summary = chain_summary(chains, before, after)
    report["chains"].update(summary)
    report["warnings"] += [w for r in results for w in r.warnings]
    outcome = {"armature": target.label, "action": action.name, "slot": compat.slot_identifier(slot),
               "frame_range": list(frame_range), "chains": list(chains), "channels_changed": len(changed),
               "channels_created": len(created), "nla_strips_widened": strips, "passes": pass_entries(results),
               "timings_s": timings}
    report["nla_strips_widened"] = report.get("nla_strips_widened", []) + strips

    sim, refv = {}, {}
    if config.reference is not None:
        started = time.perf_counter()
        outcome["msdeval"], sim, refv = _msdeval(config.reference, f"{config.path} reference", slot,
                                                 {c: fcurve_of[c] for c in changed + created}, bone_of, chains,
                                                 frame_range)
        for chain, value in outcome["msdeval"]["chains"].items():
            report["chains"][chain]["msdeval"] = value
        timings["msdeval"] = time.perf_counter() - started
    if plot_dir is not None:
        started = time.perf_counter()
        report["plots"] = report.get("plots", []) + _plot(
            plot_dir, paths.output.stem, chains, by_id, {c: fcurve_of[c] for c in changed}, frame_range, sim, refv,
            action)
        timings["plots"] = time.perf_counter() - started
    if backup.has_backup(action):
        started = time.perf_counter()
        # last: the curves read lazily (by_id) may read their originals until here
        backup.trim_originals(action, {twin_of[cid] for cid in changed})
        timings["write_back"] += time.perf_counter() - started
    return outcome


def _write_back(action, slot, armature, originals, by_id: dict, new_state: dict, fcurve_of: dict, keys_before,
                report: dict) -> tuple[list[str], list[str], list[str]]:
    """Keep the originals (``originals``, the action's copy; dropped when nothing changed), write the new keys
    (creating channels), record what was written, widen NLA strips.

    Returns the changed and the created channel ids and the widened strips. ``fcurve_of`` gains the created ones.
    """
    changed = [cid for cid in by_id if new_state[cid] is not by_id[cid]]
    created = [cid for cid in new_state if cid not in by_id]
    if not (changed or created):
        backup.drop_originals(originals)
        return changed, created, []
    groups = compat.channel_groups(action, slot)
    new_groups = sorted({new_state[c].bone for c in created} - groups)
    backup.save_backup(action, slot, originals, [(by_id[c].data_path, by_id[c].array_index) for c in changed],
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
        written.append(write_keys(fcurve_of[cid], new_state[cid].keys, new_state[cid].recalc_handles,
                                  previous=by_id[cid].keys, stored=arrays))
    for cid, arrays in zip(created, stored[len(changed):]):
        curve = new_state[cid]
        fcurve_of[cid] = compat.new_fcurve(action, slot, curve.data_path, curve.array_index, curve.bone)
        written.append(write_keys(fcurve_of[cid], curve.keys, curve.recalc_handles, stored=arrays))
    backup.record_written(action, [(new_state[c].data_path, new_state[c].array_index) for c in ids], keys,
                          [new_state[c].recalc_handles for c in ids], written, positions, stored)
    strips = []
    if nla.strips_of(armature, action):
        keys_after = nla.key_range(action, slot)
        if keys_before and keys_after:
            widened, warnings = nla.follow(armature, action, keys_before, keys_after)
            backup.record_nla(action, widened)
            strips = [f"{s['strip']} (track {s['track']})" for s in widened]
            report["warnings"] += warnings
    return changed, created, strips


def _by_bone(counts: dict[str, int], bone_of: dict[str, str]) -> dict[str, dict[str, int]]:
    """``{channel: keys}`` -> ``{bone: {channel: keys}}``."""
    out: dict[str, dict[str, int]] = {}
    for cid, count in counts.items():
        out.setdefault(bone_of[cid], {})[cid] = count
    return out


def _check_curves(config: Config, pipeline, action, chains: dict[str, list[str]], curves: dict,
                  every_co: np.ndarray) -> None:
    """Every chain a key-based pass uses has keys in the action, and no key or handle holds NaN or infinity, nor
    +-FLT_MAX, what Blender keeps for an infinite value (a pass would spread it; ``every_co``: the keys of
    ``curves``, one array). A chain dynamics simulates needs no keys: the body's motion drives it."""
    keyed = {c.bone for c in curves.values()}
    simulated = {c for p in pipeline if p.name == "dynamics" for c in p.chains}
    for name, bones in chains.items():
        if name not in simulated and not keyed.intersection(bones):
            raise InputError(f"chain {name!r} has no keys in action {action.name!r} (bones: {', '.join(bones)})",
                             where=config.chains[name].where)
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


def _check_written(config: Config, action, new_state: dict, ids: list[str]) -> None:
    """The last guard before anything is written: every key position, and every handle overlap gives, of the
    curves ``ids`` of ``new_state`` is a number Blender stores as a finite float32. An error otherwise (nothing
    written), whatever pass made it."""
    for cid in ids:
        curve = new_state[cid]
        for name in ("co",) if curve.recalc_handles else ("co", "handle_left", "handle_right"):
            bad = not_stored_finite(curve.keys[name])
            if bad.any():
                frames = ", ".join(f"{f:g}" for f in np.asarray(curve.keys["co"])[bad, 0][:5])
                raise InputError(f"the pipeline gave channel {cid} of bone {curve.bone!r} a value Blender cannot store "
                                 f"as a finite number ({name} of the keys at frames {frames}; |x| >= {STORED_INFINITE:g} is "
                                 "infinite to it): the parameters are too extreme for this shot; nothing was "
                                 "written", where=f"{config.path} action {action.name!r}")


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


def _check_edits(actions: list, discard: bool, report: dict, where: str, doing: str) -> None:
    """Refuse to drop hand edits: channels overlap wrote on ``actions`` (each processed by overlap) that changed
    since, every action's named in one error (unless ``discard``: then a warning per action)."""
    edited = [(a, e) for a in actions if (e := backup.edited_channels(a, backup.backup_slot(a), where))]
    if not edited:
        return

    def listing(channels: list[str]) -> str:
        return "; ".join(channels[:8]) + (f"; and {len(channels) - 8} more" if len(channels) > 8 else "")

    if not discard:
        found = "; ".join(f"action {a.name!r}: {len(e)} processed channel(s) edited since overlap wrote them: "
                          f"{listing(e)}" for a, e in edited)
        raise InputError(f"{found}. {doing} would discard the edits: keep them (e.g. copy the action) "
                         "or pass --discard-edits", where=where)
    for action, channels in edited:
        report["warnings"].append(f"action {action.name!r}: discarded hand edits (--discard-edits): "
                                  f"{listing(channels)}")
        report["discarded_edits"] = report.get("discarded_edits", []) + channels


def _check_world_inputs(config: Config, pipeline, chains: dict[str, list[str]], skeleton) -> None:
    """A dynamics pass simulates the rig as the file plays it: no earlier pass may change a bone it depends on
    (its chains, the colliders' bones, and every bone above them)."""
    for spec in pipeline:
        if spec.name != "dynamics":
            continue
        needs = set()
        for bone in [b for c in spec.chains for b in chains[c]] + [
                s.bone for g in spec.params.colliders for s in config.colliders[g]]:
            while bone is not None and bone not in needs:
                needs.add(bone)
                bone = skeleton.parents.get(bone)
        for earlier in [p for p in pipeline if p.index < spec.index]:
            touched = sorted(needs.intersection(b for c in earlier.chains for b in chains[c]))
            if touched:
                raise InputError(f"this dynamics pass follows the rig as the file plays it, but pipeline"
                                 f"[{earlier.index}] ({earlier.name}) first changes bone {touched[0]!r} it depends on: "
                                 "put the dynamics pass before it", where=spec.where)


def _msdeval(ref: Reference, where: str, slot, processed: dict, bone_of: dict[str, str],
             chains: dict[str, list[str]], frame_range: tuple[int, int]) -> tuple[dict, dict, dict]:
    """MSDeval of each processed channel (``{channel id: fcurve}``) against the same channel of the reference.

    Both are evaluated from their curves at every whole frame of ``frame_range``.
    Returns the report block and the evaluated values ``{channel id: array}`` of
    the processed and the reference channels (for pictures).
    """
    start, end = frame_range
    sim, refv, missing = {}, {}, []
    with scene.reference_action(ref.action, ref.file, f"{where}.action") as ref_action:
        ref_slot = compat.find_slot(ref_action, compat.slot_identifier(slot))
        if ref_slot is None and compat.LAYERED and len(ref_action.slots):
            ref_slot = ref_action.slots[0]
        ref_curves = fcurve_index(compat.action_fcurves(ref_action, ref_slot))
        ids = sorted(processed)
        present = [c for c in ids if _key(processed[c]) in ref_curves]
        missing = [c for c in ids if c not in present]
        check_sampling_size(len(present) * 2, frame_range, where)
        if present:
            sim = dict(zip(present, evaluate_fcurves([processed[c] for c in present], start, end)))
            refv = dict(zip(present, evaluate_fcurves([ref_curves[_key(processed[c])] for c in present], start, end)))
    values = {c: float(v) for c, v in zip(sim, msdeval(list(sim.values()), list(refv.values())))} if sim else {}
    block = msdeval_block(values, bone_of, chains, missing,
                          {"action": ref.action, "file": str(ref.file) if ref.file else None, "frames": end - start + 1})
    return block, sim, refv


def _plot(folder: Path, stem: str, chains: dict[str, list[str]], originals: dict, written: dict,
          frame_range: tuple[int, int], sim: dict, refv: dict, source) -> list[str]:
    """One PNG per chain and channel (e.g. rotation_euler[0]): a panel per bone, original / result / reference.
    ``source``: the action the channels are in."""
    from .plot import plot_chain

    start, end = frame_range
    frames = range(start, end + 1)
    ids = sorted(written)
    before = dict(zip(ids, sample_curves([originals[c] for c in ids], start, end, source)))
    after = {c: sim[c] for c in ids if c in sim}
    rest = [c for c in ids if c not in after]
    after.update(zip(rest, evaluate_fcurves([written[c] for c in rest], start, end)))
    pictures = []
    for chain, bones in chains.items():
        channels = sorted({(originals[c].prop, originals[c].array_index) for c in ids if originals[c].bone in bones})
        for prop, index in channels:
            panels = {}
            for bone in bones:
                cid = next((c for c in ids if originals[c].bone == bone and (originals[c].prop, originals[c].array_index)
                            == (prop, index)), None)
                if cid is not None:
                    panels[bone] = {"original": before[cid], "result": after[cid]} | (
                        {"reference": refv[cid]} if cid in refv else {})
            path = folder / f"{stem}.{chain}.{prop}[{index}].png"
            plot_chain(path, f"{stem}: chain {chain}, {prop}[{index}]", frames, panels)
            pictures.append(str(path))
    return pictures


def _key(fcurve) -> tuple[str, int]:
    return fcurve.data_path, fcurve.array_index


def evaluate(path: Path, reference: Reference, armature_name: str | None, action_name: str | None,
             frame_range: tuple[int, int] | None) -> dict:
    """MSDeval of a file against a reference action, without changing the file.

    Scores the channels overlap processed (from its backup) or, in a file overlap
    never touched, every bone channel of the action.
    """
    report = new_report("eval", BLENDER_VERSION)
    report["input"] = _open(path, report["timings_s"])
    where = str(path)
    armature = scene.find_armature(armature_name, f"{where} --armature")
    action, slot = scene.find_action(armature, action_name, f"{where} --action")
    evaluate_open_file(report, armature, action, slot, reference, frame_range, "--reference-action")
    return report


def evaluate_open_file(report: dict, armature, action, slot, reference: Reference,
                       frame_range: tuple[int, int] | None, reference_where: str) -> None:
    """``evaluate``'s work on the file open in Blender (the panel calls it alone): fills ``report`` with the MSDeval
    of ``armature``'s ``action`` against ``reference`` (named ``reference_where`` in errors)."""
    stored = backup.stored_channels(action)
    chosen = {}
    for fc in compat.action_fcurves(action, slot):
        parsed = parse_bone_path(fc.data_path)
        if parsed and len(fc.keyframe_points) and (stored is None or _key(fc) in stored):
            chosen[channel_id(fc.data_path, fc.array_index)] = fc
    bone_of = {cid: parse_bone_path(fc.data_path)[0] for cid, fc in chosen.items()}
    frame_range = frame_range or scene.action_frame_range(action)
    report.update(armature=armature.name, action=action.name, slot=compat.slot_identifier(slot),
                  frame_range=list(frame_range), fps=scene.fps())
    report["msdeval"] = _msdeval(reference, reference_where, slot, chosen, bone_of, {}, frame_range)[0]


def actions_to_reset(action_name: str | None, discard_edits: bool, report: dict, where: str) -> list:
    """The actions overlap processed in the open file (or only ``action_name``), their hand edits checked
    (``_check_edits``); none is an InputError."""
    named = [a for a in scene.actions() if backup.has_backup(a) and (action_name is None or a.name == action_name)]
    actions = [a for a in named if backup.is_processed(a)]  # never a copy the animator made of one
    if not actions:
        copied = [(a.name, backup.copied_from(a)) for a in named]
        what = f"action {action_name!r}" if action_name else "any action in it"
        why = (f" ({copied[0][0]!r} is a copy of action {copied[0][1]!r}: its overlap data came with the copy)"
               if action_name and copied else "")
        raise InputError(f"nothing to reset: overlap has not processed {what}{why}", where=where)
    _check_edits(actions, discard_edits, report, where, "resetting")
    return actions


def reset(path: Path, output: Path, action_name: str | None, discard_edits: bool = False) -> dict:
    """Restore the originals of every action overlap processed (or only ``action_name``) and write ``output``.

    Processed channels edited since overlap wrote them are refused (InputError) unless ``discard_edits``.
    """
    report = new_report("reset", BLENDER_VERSION)
    timings = report["timings_s"]
    report["input"] = _open(path, timings)
    started = time.perf_counter()
    actions = actions_to_reset(action_name, discard_edits, report, str(path))
    report["restored"] = {a.name: backup.restore_backup(a, recreate_missing=discard_edits, where=str(path))
                          for a in actions}
    timings["process"] = time.perf_counter() - started
    started = time.perf_counter()
    scene.save_blend(output)
    timings["save"] = time.perf_counter() - started
    report["output"] = file_entry(output, sha256(output))
    return report


def inspect(path: Path) -> dict:
    """What is in the file: armatures, actions (slots), bones, candidate chains, keyed channels, overlap state."""
    scene.open_blend(path)
    out = {"schema": "overlap.inspect/1", "file": str(path), "blender": BLENDER_VERSION, "fps": scene.fps(),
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

