"""``overlap apply``: run a config's pipeline on a .blend and write the result and its report.

Each target (``engine.targets``: an armature and the action it processes) is processed in turn, in one loop
(``process_open_file``): started again from its originals if overlap processed it before, read, run through the
pipeline, written back (``engine``), then reported, scored against the config's reference and plotted.
"""

from __future__ import annotations

import time
from pathlib import Path

from .. import engine
from ..blend import BLENDER_VERSION, IMPORT_BPY_S, backup, compat, scene
from ..blend.fcurves import evaluate_fcurves, sample_curves
from ..config import Config
from ..errors import InputError, OverlapError
from ..paths import Paths
from ..report import chain_summary, file_entry, new_report, pass_entries, totals, write_report
from ..stdio import held_signals
from .evaluate import Score, score


def apply(config: Config, paths: Paths, *, plot_dir: Path | None = None, discard_edits: bool = False,
          in_memory: bool = False, preview=None) -> dict:
    """Run the config's pipeline on ``paths.input`` and write ``paths.output`` and the report (``paths.report``);
    returns the report.

    Each armature the config names is processed in turn (``report["armatures"]``); the top-level ``armature``,
    ``action``, ``slot``, ``frame_range`` of the report are the first one's. With ``plot_dir``, also PNGs of the
    changed channels (original, result, reference). A file overlap processed before starts again from its
    originals; if its processed channels were edited since, that is refused (InputError listing them) unless
    ``discard_edits``. ``in_memory``: the file open in Blender (the panel): nothing is loaded or saved, and the
    report names ``paths.input`` as input and output, with no sha256. With ``preview`` (``preview.PreviewOptions``),
    once the output and its report are written, the previews (``commands.preview``: ``report["previews"]``) are
    made and the report is written again with them; the output .blend is the same with or without.
    """
    job_started = time.perf_counter()
    report = new_report("apply", BLENDER_VERSION)
    timings = report["timings_s"]
    timings["import_bpy"] = IMPORT_BPY_S
    report["config"] = config.to_dict()
    report["warnings"] += list(config.warnings)
    if in_memory:
        report["input"] = file_entry(paths.input, None)
        timings["load"] = 0.0
    else:
        report["input"] = engine.open_file(paths.input, timings)
        if preview is not None:  # a camera the file lacks is refused before anything is written
            from .preview import check_camera

            check_camera(preview, f"{paths.input} --preview-camera")
    started = time.perf_counter()
    process_open_file(config, paths, report, plot_dir=plot_dir, discard_edits=discard_edits)
    timings["process"] = time.perf_counter() - started - timings.get("msdeval", 0.0) - timings.get("plots", 0.0)
    if in_memory:
        report["output"] = file_entry(paths.input, None)
        _finish(report, job_started)
        return report
    with held_signals():  # the .blend and its report, both or neither: SIGINT/SIGTERM wait for the report
        engine.save(report, paths.output)
        _finish(report, job_started)
        if paths.report:
            write_report(report, paths.report)
    if preview is not None:  # after the save: sampling the originals changes the open file
        from .preview import preview_applied

        report["previews"] = preview_applied(config, report, preview, paths.output.stem)
        if paths.report:
            write_report(report, paths.report)
    return report


def _finish(report: dict, job_started: float) -> None:
    report["timings_s"]["total"] = time.perf_counter() - job_started
    report["peak_rss_mb"] = engine.peak_rss_mb()


def process_open_file(config: Config, paths: Paths, report: dict, *, plot_dir: Path | None = None,
                      discard_edits: bool = False) -> None:
    """``apply``'s work on the file open in Blender, between loading and saving (``overlap check`` calls it alone).

    Fills ``report``. An OverlapError it raises carries ``file_changed``: True when the open file had already
    changed (an action put back to its originals, or one armature of several processed). A missing library is a
    warning, and an InputError it may have caused starts with it.
    """
    missing = scene.missing_libraries()
    report["warnings"] += missing
    changed, outcomes = False, []
    try:
        targets = engine.targets(config)
        # every action's hand edits named at once, before any is changed
        engine.check_edits([t.action for t in targets if backup.is_processed(t.action)], discard=discard_edits,
                           report=report, where=str(paths.input), doing="re-applying")
        for target in targets:
            changed = changed or backup.has_backup(target.action)  # re-applying starts by restoring the originals
            with engine.collector_paused():
                outcomes.append(_apply_target(config, target, paths=paths, report=report, plot_dir=plot_dir,
                                              discard_edits=discard_edits))
            changed = True
    except OverlapError as exc:
        exc.file_changed = changed
        if not (missing and isinstance(exc, InputError)):
            raise
        caused = engine.blame_missing_library(exc, missing)
        caused.file_changed = changed
        raise caused from None
    _summarise(config, report, targets=targets, outcomes=outcomes)


def _apply_target(config: Config, target: engine.Target, *, paths: Paths, report: dict, plot_dir: Path | None,
                  discard_edits: bool) -> dict:
    """Process one armature's chains through the pipeline; adds its chains and warnings to ``report``.

    Returns its entry of ``report["armatures"]`` (with its ``passes`` and ``msdeval`` for the caller to merge).
    """
    started = time.perf_counter()
    action, where = target.action, str(paths.input)
    _start_from_originals(target, report, where=where, discard_edits=discard_edits)
    originals = backup.copy_originals(action)  # before anything changes: the chains' keys are read from it
    try:
        run = engine.read_target(config, target, where=where, originals=originals, report=report)
        run.timings["read"] = time.perf_counter() - started
        new_state, results = engine.run_passes(run, report)
        written = engine.write_back(run, new_state, report)
        bone_of = {cid: curve.bone for cid, curve in new_state.items()}
        outcome = _outcome(run, new_state, results, written=written, report=report, bone_of=bone_of)
        scored = None
        if config.reference is not None:
            scored = _score(run, written=written, outcome=outcome, report=report, bone_of=bone_of)
        if plot_dir is not None:
            plots_started = time.perf_counter()
            report["plots"] = report.get("plots", []) + _plot(run, changed=written.changed, scored=scored,
                                                              folder=plot_dir, stem=paths.output.stem)
            run.timings["plots"] = time.perf_counter() - plots_started
        if backup.has_backup(action):
            trim_started = time.perf_counter()
            # last: the curves read lazily (run.curves) may read their originals until here
            backup.trim_originals(action, {run.twin_of[cid] for cid in written.changed})
            run.timings["write_back"] += time.perf_counter() - trim_started
        return outcome
    except BaseException:
        if not backup.has_backup(action):  # the run stopped before keeping it
            backup.drop_originals(originals)
        raise


def _start_from_originals(target: engine.Target, report: dict, *, where: str, discard_edits: bool) -> None:
    """Make ``target``'s action the input of a new run: a copy the animator made of a processed action is a new
    animation as it is; an action overlap processed is put back to its originals (with ``discard_edits``, the
    channels the edits deleted made again)."""
    action, slot = target.action, target.slot
    source = backup.copied_from(action)
    if source is not None:  # a copy the animator made: a new animation, whose keys are the input as they are
        backup.forget_copied(action)
        report["warnings"].append(f"action {action.name!r} is a copy of action {source!r}, which overlap processed: "
                                  f"processed as it is, as a new animation (not from {source!r}'s originals)")
    if backup.has_backup(action):
        stored_slot = backup.backup_info(action)["slot"]
        if not compat.same_slot(action, stored_slot, slot):  # a record made before slots names the legacy one
            raise InputError(f"action {action.name!r} was processed on slot {stored_slot!r}, not "
                             f"{compat.slot_identifier(slot)!r}: reset it first", where=where)
        backup.restore_backup(action, recreate_missing=discard_edits, where=where)
        report["reapplied"] = True
        report["warnings"].append(f"action {action.name!r} was already processed by overlap: started again from "
                                  "the originals")


def _outcome(run: engine.TargetRun, new_state: dict, results: list, *, written: engine.Written, report: dict,
             bone_of: dict[str, str]) -> dict:
    """Add the target's chains, warnings and widened strips to ``report``; returns its ``armatures`` entry."""
    before = _by_bone(run.counts, bone_of)
    after = _by_bone({cid: run.counts[cid] if curve is run.curves.get(cid) else curve.key_count  # what was written
                      for cid, curve in new_state.items()}, bone_of)
    report["chains"].update(chain_summary(run.chains, before, after))
    report["warnings"] += [w for r in results for w in r.warnings]
    report["nla_strips_widened"] = report.get("nla_strips_widened", []) + written.strips
    target = run.target
    return {"armature": target.label, "action": target.action.name, "slot": compat.slot_identifier(target.slot),
            "frame_range": list(run.frame_range), "chains": list(run.chains),
            "channels_changed": len(written.changed), "channels_created": len(written.created),
            "nla_strips_widened": written.strips, "passes": pass_entries(results), "timings_s": run.timings}


def _score(run: engine.TargetRun, *, written: engine.Written, outcome: dict, report: dict,
           bone_of: dict[str, str]) -> Score:
    """MSDeval of the channels the run wrote against the config's reference: ``outcome["msdeval"]`` and each
    chain's in ``report``."""
    started = time.perf_counter()
    config = run.config
    scored = score(config.reference, where=f"{config.path} reference", slot=run.target.slot,
                   processed={c: run.fcurve_of[c] for c in written.changed + written.created}, bone_of=bone_of,
                   chains=run.chains, frame_range=run.frame_range)
    outcome["msdeval"] = scored.block
    for chain, value in scored.block["chains"].items():
        report["chains"][chain]["msdeval"] = value
    run.timings["msdeval"] = time.perf_counter() - started
    return scored


def _by_bone(counts: dict[str, int], bone_of: dict[str, str]) -> dict[str, dict[str, int]]:
    """``{channel: keys}`` -> ``{bone: {channel: keys}}``."""
    out: dict[str, dict[str, int]] = {}
    for cid, count in counts.items():
        out.setdefault(bone_of[cid], {})[cid] = count
    return out


def _plot(run: engine.TargetRun, *, changed: list[str], scored: Score | None, folder: Path, stem: str) -> list[str]:
    """One PNG per chain and channel (e.g. rotation_euler[0]) of the ``changed`` channels: a panel per bone,
    original / result / reference (``scored``, when there is one). Returns their paths."""
    from ..plot import plot_chain

    start, end = run.frame_range
    frames = range(start, end + 1)
    originals = run.curves
    sim, refv = (scored.values, scored.reference) if scored is not None else ({}, {})
    ids = sorted(changed)
    before = dict(zip(ids, sample_curves([originals[c] for c in ids], start, end, run.target.action)))
    after = {c: sim[c] for c in ids if c in sim}
    rest = [c for c in ids if c not in after]
    after.update(zip(rest, evaluate_fcurves([run.fcurve_of[c] for c in rest], start, end)))
    pictures = []
    for chain, bones in run.chains.items():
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


def _summarise(config: Config, report: dict, *, targets: list[engine.Target], outcomes: list[dict]) -> None:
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
    for target, block in enumerate(blocks):
        for key in ("channels", "bones"):
            out[key].update({f"{target}:{k}": v for k, v in block[key].items()})
        out["chains"].update(block["chains"])
        out["missing_in_reference"] += block["missing_in_reference"]
    values = list(out["channels"].values())
    out["overall"] = sum(values) / len(values) if values else None
    return out
