"""``overlap check``: is a file up to date with a config? Talks to Blender only through ``blend/``.

A file is up to date when every action the config processes was processed by a compatible overlap, with a
config that does the same thing (``Config.digest``: same chains, passes and parameters with presets expanded,
wherever the config lives), on the same slot, and no channel overlap wrote has changed since. What apply
records in the backup (``backup.backup_info``, ``backup.edited_channels``) is all this reads; the file is
never written.
"""

from __future__ import annotations

from pathlib import Path

from .. import __version__, engine
from ..batch import CHECK_SCHEMA as SCHEMA  # defined where the bpy-free farm side can read it
from ..blend import BLENDER_VERSION, backup, compat, scene
from ..blend.rig import BlenderRig
from ..chains import resolve_chain
from ..config import Config
from ..curves import channel_id, parse_bone_path
from ..errors import EXIT_FAILED, EXIT_OK, InputError, OverlapError
from ..paths import Paths
from ..report import new_report

# File and action states, least to most severe: a file's status is its worst action's.
UP_TO_DATE, EDITED, OTHER_CONFIG, NOT_PROCESSED, INCOMPATIBLE, FAILED = (
    "up_to_date", "edited", "other_config", "not_processed", "incompatible", "failed")
SEVERITY = (UP_TO_DATE, EDITED, OTHER_CONFIG, NOT_PROCESSED, INCOMPATIBLE, FAILED)
NOT_CHECKED = "not_checked"  # no state of the file: an interruption stopped the run before its check ended
LABELS = {UP_TO_DATE: "up to date", EDITED: "edited", OTHER_CONFIG: "other config", NOT_PROCESSED: "not processed",
          INCOMPATIBLE: "incompatible", FAILED: "failed", NOT_CHECKED: "not checked"}


def release_series(version: str) -> tuple[int, ...] | None:
    """The part of a version that must match for the same results: ``0.y`` below 1.0 (semver: a 0.y minor may
    change anything), the major from 1.0 on. None when ``version`` is not ``X.Y[.Z...]``."""
    try:
        parts = tuple(int(p) for p in version.split(".")[:3])
    except (AttributeError, ValueError):
        return None
    if len(parts) < 2:
        return None
    return parts[:2] if parts[0] == 0 else parts[:1]


def incompatibility(recorded: str | None, schema: str | None) -> str | None:
    """Why a backup written by overlap ``recorded`` (with backup ``schema``) cannot be trusted by this overlap,
    or None when it can."""
    if schema not in backup.SCHEMAS:
        return (f"its overlap data is {schema!r}, which this overlap {__version__} does not read "
                f"({', '.join(map(repr, backup.SCHEMAS))})")
    if not recorded:
        return f"it was processed by an overlap that did not record its version (this is {__version__})"
    theirs, ours = release_series(recorded), release_series(__version__)
    if theirs is None:
        return f"it was processed by overlap {recorded!r}, not a version this overlap {__version__} knows"
    if theirs != ours:
        newer = " (newer)" if theirs > ours else ""
        return (f"it was processed by overlap {recorded}{newer}, another release series than this overlap "
                f"{__version__}: results may differ")
    return None


def _action_state(config: Config, digest: str, target) -> dict:
    """One action's state: ``{armature, action, status, reasons, edited_channels, recorded}``."""
    action, slot = target.action, target.slot
    entry = {"armature": target.label, "action": action.name, "status": UP_TO_DATE, "reasons": [],
             "edited_channels": [], "recorded": backup.backup_info(action)}
    info = entry["recorded"]

    def state(status: str, reason: str) -> None:
        entry["reasons"].append(f"action {action.name!r}: {reason}")
        if SEVERITY.index(status) > SEVERITY.index(entry["status"]):
            entry["status"] = status

    if info is None:
        source = backup.copied_from(action)
        state(NOT_PROCESSED, "not processed by overlap" + (
            f" (a copy of action {source!r}, which it processed: the copy's overlap data came with it)"
            if source else ""))
        return entry
    why = incompatibility(info["tool_version"], info["schema"])
    if why is not None:
        state(INCOMPATIBLE, why)
        return entry
    if not compat.same_slot(action, info["slot"], slot):  # a record made before slots names the legacy one
        state(OTHER_CONFIG, f"processed on slot {info['slot']!r}, not {compat.slot_identifier(slot)!r}")
    if info["config_digest"] is None:
        state(OTHER_CONFIG, "processed without a record of its config (before overlap recorded it): re-apply")
    elif info["config_digest"] != digest:
        # the recorded path is as apply was given it (maybe relative): named, not compared
        state(OTHER_CONFIG, f"processed with a config that does something else (then at {info['config_path']})")
    edited = backup.edited_channels(action, backup.backup_slot(action))
    if edited:
        entry["edited_channels"] = edited
        state(EDITED, f"{len(edited)} processed channel(s) edited since overlap wrote them: "
                      f"{engine.edit_listing(edited)}")
    return entry


def _inputs_states(config: Config, targets: list, entries: list[dict]) -> None:
    """Add to each up-to-date action's entry whether what its run read besides the keys overlap keeps is still
    the same (``engine.run_inputs``): the frame rate, the frame range, and what a world-space pass read of the
    rig as Blender plays it (``engine.RecordedRig``: the body it follows, its colliders, whatever moves them).

    Re-applying starts from the originals, so the rig is asked as a re-apply would ask it: the actions put back
    to their originals in memory first (the file is never written), the last armature first, so an armature sees
    the ones before it processed and those after it original, as the apply did. Only a world-space pass needs that:
    the others' frame range is reckoned from the originals without putting them back (``frame_range_before``).
    """
    in_world = engine.world_chains(config.pipeline)
    records = [backup.recorded_inputs(t.action) if backup.is_processed(t.action) else None for t in targets]
    first = next((i for i, r in enumerate(records) if r and r.get("rig_calls")), len(targets))
    for i in reversed(range(len(targets))):
        target, entry, recorded = targets[i], entries[i], records[i]
        action = target.action
        if not backup.is_processed(action):
            continue
        restored = i >= first
        if restored:
            try:
                backup.restore_backup(action, recreate_missing=True)  # in memory: a re-apply's starting point
            except OverlapError:
                continue  # its originals are gone: nothing to compare (apply says so)
        if entry["status"] != UP_TO_DATE:
            continue
        why = _changed_inputs(config, target, recorded=recorded, restored=restored,
                              simulated=sorted(in_world.intersection(target.chains)))
        if why:
            entry["reasons"] += [f"action {action.name!r}: {reason}: re-apply" for reason in why]
            entry["status"] = EDITED


def _changed_inputs(config: Config, target, *, recorded: dict | None, restored: bool,
                    simulated: list[str]) -> list[str]:
    """Why re-applying would read something else than the apply did (``_inputs_states``); ``restored``: the action
    is back to its originals in memory; ``simulated``: its chains a world-space pass simulates
    (``engine.world_chains``)."""
    action, why = target.action, []
    if recorded is None:
        if simulated:
            why.append(f"processed before overlap recorded the motion its dynamics chain(s) {', '.join(simulated)} "
                       "follow, so it cannot tell whether they are still right")
        return why
    fps = scene.fps()
    if abs(fps - recorded["fps"]) > 1e-9:
        why.append(f"the scene's frame rate is {fps:g} fps, it was {recorded['fps']:g} when overlap processed it")
    frame_range = config.frame_range or (None if restored else backup.frame_range_before(action))
    if frame_range is None:
        if not restored:
            backup.restore_backup(action, recreate_missing=True)
        frame_range = scene.action_frame_range(action)
    if list(frame_range) != recorded["frame_range"]:
        why.append(f"its frame range is {frame_range[0]}-{frame_range[1]} now, it was "
                   f"{recorded['frame_range'][0]}-{recorded['frame_range'][1]} when overlap processed it")
    if "read" in recorded:
        why += _changed_channels(config, target, recorded=recorded, restored=restored, simulated=simulated)
    if recorded.get("rig_calls"):
        try:
            same = engine.RecordedRig.replay(BlenderRig(target.armature, action, target.slot),
                                      recorded["rig_calls"]) == recorded["rig_digest"]
        except OverlapError:
            same = False
        if not same:
            why.append(f"the body its dynamics chain(s) {', '.join(simulated) or '?'} follow moves differently "
                       "since overlap simulated them (keys, a constraint, a driver or a parent of the bones they "
                       "hang from or collide with changed)")
    return why


def _changed_channels(config: Config, target, *, recorded: dict, restored: bool, simulated: list[str]) -> list[str]:
    """What changed of the channels a run read (``engine.run_inputs``): its chains' bones as a re-apply resolves
    them, the keyed channels of those bones, the keys of those overlap left as they were."""
    action, why = target.action, []
    created = set() if restored else backup.created_ids(action)  # the action as its run found it: none of these
    channels = {}
    for fc in compat.action_fcurves(action, target.slot):
        cid = channel_id(fc.data_path, fc.array_index)
        parsed = parse_bone_path(fc.data_path)
        if parsed and len(fc.keyframe_points) and cid not in created:
            channels[cid] = (fc, parsed[0], parsed[1])
    skeleton = scene.skeleton_of(target.armature)
    keyed = {bone for _fc, bone, _prop in channels.values()}
    for name, bones in recorded["chains"].items():
        spec = config.chains.get(name)
        if spec is None:  # another config (said already)
            continue
        try:
            now = resolve_chain(spec, skeleton, set(skeleton.bones) if name in simulated else keyed, target.label)
        except OverlapError:
            now = None
        if now != bones:
            why.append(f"chain {name!r} {'is bones ' + ', '.join(now) if now else 'cannot be found'} now, it was "
                       f"{', '.join(bones)} when overlap processed it")
    pipeline = [p for p in config.pipeline if set(p.chains) & set(recorded["chains"])]
    read = engine.considered(pipeline, recorded["chains"], [(cid, bone, prop) for cid, (_fc, bone, prop) in channels.items()])
    if read != recorded["read"]:
        added, gone = sorted(set(read) - set(recorded["read"])), sorted(set(recorded["read"]) - set(read))
        why.append("its chains' bones have other keyed channels now (" + "; ".join(
            filter(None, [f"added {', '.join(added[:5])}" if added else "",
                          f"without keys {', '.join(gone[:5])}" if gone else ""])) + ")")
    elif backup.keys_digest([channels[c][0] for c in recorded["kept"]]) != recorded["kept_digest"]:
        why.append(f"keys of channels its run read and left as they were moved ({', '.join(recorded['kept'][:5])}"
                   f"{' ...' if len(recorded['kept']) > 5 else ''})")
    return why


def _record(config: Config, path: Path, **fields) -> dict:
    """A check record of ``path`` (``check-1.json``): up to date unless ``fields`` say otherwise."""
    return {"schema": SCHEMA, "input": str(path), "config": str(Path(config.path).resolve()),
            "config_digest": config.digest(), "tool": __version__, "status": UP_TO_DATE, "exit_code": EXIT_OK,
            "message": "", "actions": [], **fields}


def not_checked_record(config: Config, path: Path) -> dict:
    """The record of a file an interruption left unchecked (exit code 130, like the run): every input has one."""
    return _record(config, path, status=NOT_CHECKED, exit_code=130, seconds=0.0,
                   message="not checked: the run was interrupted before this file's check ended")


def _nothing_to_change(config: Config, path: Path, *, targets: list, entries: list[dict]) -> None:
    """Make up to date each unprocessed action (not a copy of a processed one) whose apply would change nothing:
    re-applying writes the same, nothing, and apply keeps no record of a run that changed nothing. Found by
    running apply's work on the open file in memory (it is never saved); an apply that would fail or refuse
    leaves the action "not processed"."""
    unprocessed = [e for t, e in zip(targets, entries) if e["status"] == NOT_PROCESSED and e["recorded"] is None
                   and backup.copied_from(t.action) is None]
    if not unprocessed:
        return
    from .apply import process_open_file  # here: checking a processed file needs none of apply's work

    report = new_report("apply", BLENDER_VERSION)
    try:
        process_open_file(config, Paths(path, path, None), report)
    except OverlapError:
        return
    unchanged = {(o["armature"], o["action"]) for o in report["armatures"]
                 if not (o["channels_changed"] or o["channels_created"])}
    for entry in unprocessed:
        if (entry["armature"], entry["action"]) in unchanged:
            entry.update(status=UP_TO_DATE, reasons=[f"action {entry['action']!r}: nothing to change (its passes "
                                                     "leave it as it is)"])


def check_file(config: Config, path: Path) -> dict:
    """The check record of one file (README "overlap check"); a file that cannot be read is a ``failed`` record."""
    record = _record(config, path)
    try:
        scene.open_blend(path)
        missing = scene.missing_libraries()
        try:
            targets = engine.targets(config)  # the same armatures and actions apply would process (and errors)
        except InputError as exc:
            if not missing:
                raise
            raise engine.blame_missing_library(exc, missing) from None
        record["actions"] = [_action_state(config, record["config_digest"], t) for t in targets]
        _inputs_states(config, targets, record["actions"])
        _nothing_to_change(config, path, targets=targets, entries=record["actions"])
    except OverlapError as exc:
        message = str(exc)
        if message.startswith(f"{path}: "):
            message = message[len(f"{path}: "):]
        record.update(status=FAILED, exit_code=EXIT_FAILED, message=message)
        return record
    worst = max((a["status"] for a in record["actions"]), key=SEVERITY.index, default=UP_TO_DATE)
    reasons = [r for a in record["actions"] for r in a["reasons"]]
    record.update(status=worst, exit_code=EXIT_OK if worst == UP_TO_DATE else EXIT_FAILED,
                  message="; ".join(reasons) if reasons else "up to date")
    return record
