"""``overlap fit``: the config's parameters that bring its result closest to a reference action, over one or
several shots; writes a config with the fitted values and returns the report (schema ``overlap.fit/1``).

Each shot is opened and read as apply reads it (``engine.read_target``), its curves sampled through Blender once
(the pipeline run at the config's values, every sample kept, and a dynamics pass's evaluation of the rig kept:
``fit.CachedRig``) and the reference evaluated there; the search
(``fit.fit``) then runs the real pipeline on those samples, with no Blender. At the end, each shot is read again
and run for real at the fitted values, sampled by Blender, so that the MSDeval reported is what ``overlap apply``
would give; the input files are never written.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import yaml

from .. import __version__, engine, fit
from ..blend import BLENDER_VERSION, backup, compat, scene
from ..blend.fcurves import evaluate_fcurves, fcurve_index
from ..config import Config, Reference
from ..curves import KEY_FIELDS
from ..errors import InputError, OutputError, UsageError
from ..files import write_text_atomic
from ..metrics import msdeval
from ..passes import PASSES
from ..passes.registry import describe
from ..pipeline import run_pipeline
from ..report import file_entry, write_report
from ..stdio import held_signals

SCHEMA = "overlap.fit/1"
AGREEMENT = 1e-6  # relative: the search's MSDeval and Blender's at the fitted values differ by more, a warning


def check_output(config: Config, output: Path | None) -> None:
    """Refuse, before anything is opened, an output that is not a new YAML file beside an existing folder."""
    if output is None:
        return
    if output.suffix not in (".yaml", ".yml"):
        raise UsageError("the fitted config must be a .yaml or .yml file", where=str(output))
    if output.resolve() == config.path.resolve():
        raise UsageError("would overwrite the config being fitted: give another output", where=str(output))
    if output.is_dir() or not output.parent.is_dir():
        raise UsageError("not a file in an existing folder", where=str(output))


def fit_files(config: Config, inputs: list[Path], reference: Reference, *, names: list[str] | None = None,
              budget_s: float = 60.0, max_evaluations: int = 2000, seed: int = 0, starts: int = 4,
              output: Path | None = None, report_path: Path | None = None,
              where_reference: str = "--reference-action", in_memory: bool = False) -> dict:
    """Fit ``config``'s pipeline (its free parameters: ``names``, ``fit.free_parameters``) to ``reference`` over
    the shots ``inputs``; write the fitted config to ``output`` and the report to ``report_path``, each
    atomically and both or neither (a signal waits for the second); return the report. ``in_memory``: the one
    input is the file open in Blender (the panel), neither loaded nor hashed."""
    started = time.perf_counter()
    fit.require_scipy()
    free = fit.free_parameters(config.pipeline, names)
    for f in free:
        spec = next(p for p in config.pipeline if p.index == f.index)
        if next(p for p in describe(PASSES[f.pass_name].params) if p.name == f.name).steers_evaluation:
            raise UsageError(f"{f.label} decides where Blender evaluates the rig, which overlap fit evaluates once: "
                             "leave it out of --params (it stays as the config gives it)", where=spec.where)
    check_output(config, output)
    if report_path is not None and (report_path.is_dir() or not report_path.parent.is_dir()):
        raise UsageError("not a file in an existing folder", where=str(report_path))
    if not inputs:
        raise UsageError("no input .blend: give -i FILE or FILE…")
    report = _new_report(config, reference, output)
    timings = report["timings_s"]
    shots = []
    for path in inputs:
        shot, entry = _read_shot(config, path, reference, where_reference, report, in_memory)
        shots.append(shot)
        report["shots"].append(entry)
    timings["read"] = time.perf_counter() - started
    searched = time.perf_counter()
    result = fit.fit(shots, config.pipeline, free, seed=seed, starts=starts, max_evaluations=max_evaluations,
                     budget_s=budget_s)
    timings["search"] = time.perf_counter() - searched
    verified = time.perf_counter()
    result.values = _rounded(result.values, free)  # what the config says: the values verified and reported
    result.per_shot = fit.score(shots, config.pipeline, free, result.values)
    result.msdeval = float(np.mean(result.per_shot))
    fitted = fit.with_values(config.pipeline, free, result.values)
    for path, shot, entry, search_value, start_value in zip(inputs, shots, report["shots"], result.per_shot,
                                                             result.start_per_shot):
        entry["msdeval_start"] = start_value
        entry["msdeval_search"] = search_value
        entry["msdeval"] = _blender_msdeval(config, fitted, path, shot, in_memory)
        if abs(entry["msdeval"] - search_value) > AGREEMENT * max(entry["msdeval"], 1e-12):
            report["warnings"].append(f"{path}: the search's MSDeval at the fitted values, {search_value:.6g}, is "
                                      f"not Blender's, {entry['msdeval']:.6g} (curves Blender plays differently)")
    timings["verify"] = time.perf_counter() - verified
    report.update(_results(result, [s["msdeval"] for s in report["shots"]]))
    timings["total"] = time.perf_counter() - started
    with held_signals():
        if output is not None:
            try:
                write_text_atomic(output, fitted_config_text(config, free, result, report))
            except OSError as exc:
                raise OutputError(f"cannot write the fitted config: {exc.strerror}", where=str(output)) from None
        if report_path is not None:
            try:
                write_report(report, report_path)
            except OutputError:
                if output is not None:
                    output.unlink(missing_ok=True)
                raise
    return report


def _new_report(config: Config, reference: Reference, output: Path | None) -> dict:
    import platform

    return {"schema": SCHEMA, "command": "fit", "status": "ok", "tool": {"name": "overlap", "version": __version__},
            "python": platform.python_version(), "blender": BLENDER_VERSION, "config": str(config.path),
            "output": str(output) if output is not None else None,
            "reference": {"action": reference.action, "file": str(reference.file) if reference.file else None},
            "optimiser": "scipy.optimize.minimize(method='Powell', bounds), multi-start", "shots": [],
            "timings_s": {}, "warnings": []}


def _read_shot(config: Config, path: Path, reference: Reference, where_reference: str, report: dict,
               in_memory: bool = False):
    """Open ``path`` and read its one target as a ``fit.Shot`` (keys in memory, its curves as read sampled by
    Blender over every window the pipeline samples, the reference evaluated at every frame); and its report
    entry."""
    entry = {"input": file_entry(path, None) if in_memory else engine.open_file(path, {})}
    run = _read_target(config, path, report)
    run.timings["sample"] = 0.0
    samples = {}

    def recording(curves, start, end):
        out = run.sample(curves, start, end)
        for curve, row in zip(curves, out):
            if run.curves.get(curve.channel_id) is curve:
                samples[(curve.channel_id, start, end)] = row.copy()
        return out

    rig = fit.CachedRig(run.rig)  # a dynamics pass's evaluation of the body, kept for every candidate
    run_pipeline(run.curves, run.chains, run.pipeline, run.frame_range, recording, fps=run.fps, rig=rig,
                 collider_groups=run.colliders, cyclic=config.cyclic)
    rig.freeze()
    start, end = run.frame_range
    probe = fit.Shot(str(path), run.curves, run.chains, run.frame_range, reference={c: None for c in run.curves})
    wanted = fit.scored_channels(probe, run.pipeline)
    refs, missing = _reference_values(run, wanted, reference, where_reference)
    played = dict(zip(refs, run.sample([run.curves[c] for c in refs], start, end))) if refs else {}
    curves = {cid: c.with_keys({n: np.array(c.keys[n]) for n in KEY_FIELDS}) for cid, c in run.curves.items()}
    shot = fit.Shot(str(path), curves, run.chains, run.frame_range, refs, fps=run.fps, cyclic=config.cyclic,
                    samples=samples, played=played, rig=rig, colliders=run.colliders)
    entry.update(armature=run.target.armature.name, action=run.target.action.name, frame_range=[start, end],
                 fps=run.fps, channels=len(refs), missing_in_reference=missing)
    backup.drop_originals(run.originals)
    return shot, entry


def _read_target(config: Config, path: Path, report: dict) -> engine.TargetRun:
    """The config's one target in the open file, read as apply reads it (a processed action refused: the fit
    is of the animation as keyed)."""
    targets = engine.targets(config)
    if len(targets) != 1:
        raise InputError(f"the config processes {len(targets)} armatures or actions here: overlap fit fits one",
                         where=str(config.path))
    target = targets[0]
    if backup.is_processed(target.action):
        raise InputError(f"action {target.action.name!r} was processed by overlap: fit the animation as keyed "
                         "(overlap reset the file first)", where=str(path))
    originals = backup.copy_originals(target.action)
    scratch = {"warnings": []}
    run = engine.read_target(config, target, where=str(path), originals=originals, report=scratch)
    report["warnings"] += [f"{path}: {w}" for w in dict.fromkeys(scratch["warnings"])]
    return run


def _reference_values(run: engine.TargetRun, wanted: list[str], reference: Reference, where: str):
    """The reference's values at every frame of the run's range for the ``wanted`` channels it has
    ({channel id: array}), and the ids it lacks."""
    start, end = run.frame_range
    with scene.reference_action(reference.action, reference.file, where) as ref_action:
        slot = compat.find_slot(ref_action, compat.slot_identifier(run.target.slot))
        if slot is None and compat.LAYERED and len(ref_action.slots):
            slot = ref_action.slots[0]
        index = fcurve_index(compat.action_fcurves(ref_action, slot))
        keys = {cid: (run.curves[cid].data_path, run.curves[cid].array_index) for cid in wanted}
        present = [cid for cid in wanted if keys[cid] in index]
        values = evaluate_fcurves([index[keys[c]] for c in present], start, end) if present else []
    return dict(zip(present, values)), [c for c in wanted if c not in present]


def _blender_msdeval(config: Config, fitted, path: Path, shot: fit.Shot, in_memory: bool = False) -> float:
    """MSDeval of ``path`` run for real at the fitted pipeline, its result played by Blender (the file read
    again, unless ``in_memory``: the search's curves are its copies)."""
    if not in_memory:
        engine.open_file(path, {})
    run = _read_target(config, path, {"warnings": []})
    run.timings["sample"] = 0.0
    pipeline = tuple(p for p in fitted if p.index in {q.index for q in run.pipeline})
    state, _ = run_pipeline(run.curves, run.chains, pipeline, run.frame_range, run.sample, fps=run.fps,
                            rig=run.rig, collider_groups=run.colliders, cyclic=config.cyclic)
    ids = sorted(shot.reference)
    start, end = run.frame_range
    values = run.sample([state[c] for c in ids], start, end)
    backup.drop_originals(run.originals)
    return float(np.mean(msdeval(values, np.array([shot.reference[c] for c in ids]))))


def _results(result: fit.FitResult, blender: list[float]) -> dict:
    """The report's figures of the search."""
    return {
        "msdeval_start": result.start_msdeval,
        "msdeval": float(np.mean(blender)),
        "msdeval_search": result.msdeval,
        "params": [{"name": f.label, "pass": f.pass_name, "index": f.index, "param": f.name,
                    "start": start, "value": value, "range": None if f.choices else [f.low, f.high],
                    "choices": list(f.choices), "sensitivity": sensitivity}
                   for f, start, value, sensitivity in zip(result.free, result.start_values, result.values,
                                                           result.sensitivity)],
        "evaluations": result.evaluations,
        "rejected": result.rejected,
        "starts": result.starts,
        "converged": result.converged,
        "search_s": result.seconds,
    }


def fitted_config_text(config: Config, free: list[fit.Free], result: fit.FitResult, report: dict) -> str:
    """The config file as written, with the fitted values set in its pipeline entries and its relative paths
    rewritten for ``output``'s folder; comments say what was fitted and the MSDeval before and after."""
    data = yaml.safe_load(config.path.read_text(encoding="utf-8")) or {}
    here, there = config.path.resolve().parent, Path(report["output"]).resolve().parent
    for key in ("input", "output", "report"):
        if isinstance(data.get(key), str):
            data[key] = _moved(data[key], here, there)
    if isinstance(data.get("presets"), (str, list)):
        items = [data["presets"]] if isinstance(data["presets"], str) else data["presets"]
        data["presets"] = [_moved(p, here, there) for p in items]
    if isinstance(data.get("reference"), dict) and isinstance(data["reference"].get("file"), str):
        data["reference"]["file"] = _moved(data["reference"]["file"], here, there)
    fitted = {s.index: s for s in fit.with_values(config.pipeline, free, result.values)}
    for f, value in zip(free, result.values):
        entry = data["pipeline"][f.index]
        if f.part is not None:  # the pair as fitted, both its numbers
            value = [float(v) for v in getattr(fitted[f.index].params, f.name)]
        (entry["params"] if isinstance(entry.get("params"), dict) else entry)[f.name] = value
    shots = ", ".join(s["input"]["path"] for s in report["shots"])
    lines = [f"# Fitted by overlap fit {__version__} from {config.path.name} to reference action "
             f"{report['reference']['action']!r} on {len(report['shots'])} shot(s): {shots}",
             f"# Fitted: {', '.join(f'{f.label} {s} -> {v}' for f, s, v in zip(free, result.start_values, result.values))}",
             f"# MSDeval before: {result.start_msdeval:.6g}, after: {report['msdeval']:.6g} "
             f"(mean over the shots; Blender's, at the fitted values)"]
    return "\n".join(lines) + "\n" + yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


def _rounded(values, free):
    """Numbers to 6 significant digits, as the fitted config writes them."""
    return [v if f.choices else float(f"{v:.6g}") for f, v in zip(free, values)]


def _moved(value: str, here: Path, there: Path) -> str:
    """A path relative to ``here`` said relative to ``there`` (absolute paths as they are)."""
    if os.path.isabs(value):
        return value
    return os.path.relpath((here / value).resolve(), there)
