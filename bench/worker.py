"""One Blender process of the benchmark: every measurement on one scene. Started by ``run.py``.

``python bench/worker.py JOB.json`` reads a job (scene file, configs, what to run) and
writes its results to the job's ``out``. overlap runs through its real code path:
``overlap_cli.commands.apply.apply`` with a ``Config`` from ``overlap_cli.config.load_config``,
in this process, so load and save are timed apart from the processing (the
report's ``timings_s``). The only addition is a timer around the sampler that
``apply`` hands to the pipeline (``engine.sample_curves``), which splits the
msd pass into sampling and simulation. Like every ``overlap`` command, the process
first has malloc keep the memory it frees (``overlap_cli.allocator``), so ours and the
baselines run under what ``overlap apply`` runs under.

Every configuration is run once untimed first (warm-up), then ours, the naive
listing and (MSD configs) the FAST-insert loop alternate run by run, so machine
noise hits them alike. Before anything else the worker times the warm start-up
(``measure_warm``): the first ``apply`` of the process, then later ones against
a bare in-process open + save.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import math
import os
import resource
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

_STARTED = time.perf_counter()
from overlap_cli import engine  # noqa: E402  (imports bpy; blend.IMPORT_BPY_S times that alone)
from overlap_cli.blend import IMPORT_BPY_S  # noqa: E402
from overlap_cli.commands.apply import apply as overlap_apply  # noqa: E402

IMPORT_JOBS_S = time.perf_counter() - _STARTED

import baselines  # noqa: E402
import bpy  # noqa: E402
import numpy as np  # noqa: E402

from overlap_cli.blend import compat, scene  # noqa: E402
from overlap_cli.blend.fcurves import evaluate_fcurves  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.curves import channel_id, parse_bone_path  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402
from overlap_cli.stdio import captured_blender_output  # noqa: E402


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux


class SampleTimer:
    """Time spent in the sampler ``apply`` passes to the pipeline (msd targets: Blender evaluates the curves)."""

    def __init__(self):
        self.seconds = 0.0
        self.calls = 0
        self.installed = False
        original = getattr(engine, "sample_curves", None)
        if original is None:
            return

        def timed(*args, **kwargs):
            started = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - started
                self.calls += 1

        engine.sample_curves = timed
        self.installed = True

    def reset(self) -> None:
        self.seconds, self.calls = 0.0, 0


TIMER = SampleTimer()


# ----------------------------------------------------------------------------- helpers on the open file
def target_fcurves(cfg):
    rig = scene.find_armature(cfg.armature, "bench")
    action, slot = scene.find_action(rig, cfg.action, "bench")
    return rig, action, slot, compat.action_fcurves(action, slot)


def chain_channels(fcurves, bones: set[str]) -> dict[str, object]:
    """``{channel id: fcurve}`` of every keyed F-Curve of ``bones``."""
    out = {}
    for fc in fcurves:
        parsed = parse_bone_path(fc.data_path)
        if parsed and parsed[0] in bones and len(fc.keyframe_points):
            out[channel_id(fc.data_path, fc.array_index)] = fc
    return out


def evaluate(channels: dict[str, object], frame_range) -> dict[str, np.ndarray]:
    ids = sorted(channels)
    with captured_blender_output():
        values = evaluate_fcurves([channels[c] for c in ids], *frame_range) if ids else np.empty((0, 0))
    return dict(zip(ids, values))


def key_total(channels: dict[str, object]) -> int:
    return sum(len(fc.keyframe_points) for fc in channels.values())


def uses(cfg, name: str) -> bool:
    return any(p.name == name for p in cfg.pipeline)


# ----------------------------------------------------------------------------- one run of each contender
def run_ours(cfg, blend: Path, out: Path) -> tuple[dict, dict]:
    TIMER.reset()
    report = overlap_apply(cfg, Paths(blend, out, None))
    t = {k: v for k, v in report["timings_s"].items() if isinstance(v, (int, float))}
    if not uses(cfg, "msd"):
        t["sample"] = 0.0
    elif "sample" not in t and TIMER.installed and TIMER.calls:  # an older overlap: no timings_s.sample
        t["sample"] = TIMER.seconds
    if "sample" in t and "passes" in t:
        t["simulate"] = t["passes"] - t["sample"]  # the passes without the sampling: the passes' own work
    run = {"timings_s": t, "keys_before": report["totals"].get("keys_before"),
           "keys_after": report["totals"].get("keys_after"), "channels_changed": report["totals"].get("channels_changed"),
           "msdeval": (report.get("msdeval") or {}).get("overall")}
    return run, report


def run_naive(cfg, blend: Path, chains: dict[str, list[str]], frame_range, evaluate_original: bool = False,
              msd=baselines.msd_simulate_FCurve):
    """One baseline run on a freshly opened ``blend``: ``({"load_s", "process_s"}, original values or None)``."""
    started = time.perf_counter()
    scene.open_blend(blend)
    load = time.perf_counter() - started
    original = None
    if evaluate_original:
        _, _, _, fcurves = target_fcurves(cfg)
        original = evaluate(chain_channels(fcurves, {b for c in chains.values() for b in c}), frame_range)
    started = time.perf_counter()
    _, _, _, fcurves = target_fcurves(cfg)
    baselines.run_naive(fcurves, chains, cfg.pipeline, frame_range, msd)
    process = time.perf_counter() - started
    return {"load_s": load, "process_s": process}, original


def key_arrays(channels: dict[str, object]) -> dict[str, np.ndarray]:
    """``{channel id: (keys, 6) array}``: each key's co, handle_left, handle_right (frame, value) as stored."""
    out = {}
    for cid, fc in channels.items():
        points = fc.keyframe_points
        parts = []
        for attr in ("co", "handle_left", "handle_right"):
            buf = np.empty(2 * len(points), dtype=np.float32)
            points.foreach_get(attr, buf)
            parts.append(buf.reshape(-1, 2))
        out[cid] = np.hstack(parts)
    return out


def keys_max_abs(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> float | None:
    """Max |a - b| over every key's co and handles of the channels both have; inf if the key counts differ."""
    common = [c for c in a if c in b]
    if not common:
        return None
    return max(float(np.abs(a[c] - b[c]).max(initial=0.0)) if a[c].shape == b[c].shape else math.inf
               for c in common)


def frame_range_of(cfg, report) -> tuple[int, int]:
    return tuple(report["frame_range"]) if report.get("frame_range") else tuple(cfg.frame_range)


# ----------------------------------------------------------------------------- a configuration
def measure_config(job: dict, item: dict) -> dict:
    """Ours, the naive listings and (MSD configs) the FAST-insert loop, alternating run by run.

    Times are seconds. On the last run: max |ours - naive| of the chains' values at every frame, and max
    |FAST - Listing 2| over every key's co and handles (both write the same keys).
    """
    blend = Path(job["blend"])
    out = Path(job["tmp"]) / "ours.blend"
    cfg = load_config(Path(item["config"]))
    naive = job.get("naive", True)
    fast = naive and uses(cfg, "msd")
    runs = item.get("runs", job["runs"])
    result = {"config": item["config"], "name": item["name"], "ours": [], "naive": [], "fast": []}

    _, report = run_ours(cfg, blend, out)  # warm-up (not reported)
    chains = {name: list(c["bones"]) for name, c in report["chains"].items()}
    bones = {b for c in chains.values() for b in c}
    frame_range = frame_range_of(cfg, report)
    result.update(chains=chains, frame_range=list(frame_range), fcurves=report["totals"].get("channels"),
                  warnings=report.get("warnings", []))
    if naive:
        run_naive(cfg, blend, chains, frame_range)
    if fast:
        run_naive(cfg, blend, chains, frame_range, msd=baselines.msd_fast_insert)
    original = None
    for i in range(runs):
        last = i == runs - 1
        run, report = run_ours(cfg, blend, out)
        result["ours"].append(run)
        if last:  # the file in memory now holds our result
            ours_values = evaluate(chain_channels(target_fcurves(cfg)[3], bones), frame_range)
        if naive:
            timing, original_i = run_naive(cfg, blend, chains, frame_range, evaluate_original=last)
            naive_channels = chain_channels(target_fcurves(cfg)[3], bones)
            timing["keys_after"] = key_total(naive_channels)
            result["naive"].append(timing)
            if last:
                original = original_i
                naive_values = evaluate(naive_channels, frame_range)
                naive_keys = key_arrays(naive_channels)
                diffs = [float(np.max(np.abs(ours_values[c] - naive_values[c]))) for c in ours_values
                         if c in naive_values]
                result["ours_vs_naive_max_abs"] = max(diffs) if diffs else None
        if fast:
            timing, _ = run_naive(cfg, blend, chains, frame_range, msd=baselines.msd_fast_insert)
            fast_channels = chain_channels(target_fcurves(cfg)[3], bones)
            timing["keys_after"] = key_total(fast_channels)
            result["fast"].append(timing)
            if last:
                result["fast_vs_naive_keys_max_abs"] = keys_max_abs(naive_keys, key_arrays(fast_channels))
    result["peak_rss_mb"] = peak_rss_mb()
    if item.get("curves"):
        if original is None:
            scene.open_blend(blend)
            original = evaluate(chain_channels(target_fcurves(cfg)[3], bones), frame_range)
        result["curves"] = curve_data(cfg, chains, frame_range, original, ours_values)
    return result


def curve_data(cfg, chains, frame_range, original: dict, result: dict) -> dict:
    """Per chain bone, the channel that moves most: original, result and (if any) reference, at every frame."""
    reference = {}
    if cfg.reference is not None and cfg.reference.action in bpy.data.actions:
        ref_action = bpy.data.actions[cfg.reference.action]
        ref_slot = compat.find_slot(ref_action, compat.slot_identifier(target_fcurves(cfg)[2]))
        if ref_slot is None and compat.LAYERED and len(ref_action.slots):
            ref_slot = ref_action.slots[0]
        ref_channels = {channel_id(fc.data_path, fc.array_index): fc for fc in compat.action_fcurves(ref_action, ref_slot)}
        reference = evaluate({c: fc for c, fc in ref_channels.items() if c in result}, frame_range)
    panels = {}
    for _chain, bones in chains.items():
        for bone in bones:
            ids = [c for c in result if parse_bone_path(c.rsplit("[", 1)[0])[0] == bone
                   and "rotation" in c and c in original]
            if not ids:
                continue
            best = max(ids, key=lambda c: float(np.ptp(original[c])) + float(np.ptp(result[c])))
            prop = best[best.index("].") + 2:]
            series = {"original": original[best].tolist(), "result": result[best].tolist()}
            if best in reference:
                series["reference"] = reference[best].tolist()
            panels[f"{bone} · {prop}"] = series
        if len(chains) > 1:
            break  # one chain is enough for a picture
    return {"frames": list(range(frame_range[0], frame_range[1] + 1)), "bones": panels}


# ----------------------------------------------------------------------------- bake
def measure_bake(job: dict, item: dict) -> dict:
    blend = Path(job["blend"])
    cfg = load_config(Path(item["config"]))
    frame_range = tuple(item["frame_range"])
    result = {"name": item["name"], "bones": item["bones"], "frame_range": list(frame_range), "runs": []}
    for i in range(item.get("runs", job["runs"]) + 1):
        with captured_blender_output():
            scene.open_blend(blend)
            rig, action, _slot, _ = target_fcurves(cfg)
            run = baselines.bake(rig, action, item["bones"], frame_range)
        if i:  # the first is a warm-up
            result["runs"].append(run)
    result["peak_rss_mb"] = peak_rss_mb()
    return result


# ----------------------------------------------------------------------------- start-up, warm
def measure_warm(job: dict, item: dict) -> dict:
    """``overlap apply``'s work in this process, wall seconds: ``load_config`` + ``apply`` (open, process,
    save, report) the first time in the process, then ``item["runs"]`` later times alternating with a bare
    ``bpy.ops.wm.open_mainfile`` + ``save_as_mainfile`` of the same file. Run before anything else."""
    blend, tmp = Path(job["blend"]), Path(job["tmp"])
    paths = Paths(blend, tmp / "warm.blend", tmp / "warm.report.json")

    def apply() -> float:
        started = time.perf_counter()
        overlap_apply(load_config(Path(item["config"])), paths)
        return time.perf_counter() - started

    def bare() -> float:
        started = time.perf_counter()
        bpy.ops.wm.open_mainfile(filepath=str(blend))
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp / "warm_bare.blend"))
        return time.perf_counter() - started

    result = {"config": item["config"], "first_apply_s": apply(), "apply_s": [], "bare_open_save_s": []}
    for _ in range(item["runs"]):
        result["bare_open_save_s"].append(bare())
        result["apply_s"].append(apply())
    return result


# ----------------------------------------------------------------------------- ours only, round robin
def measure_targets(job: dict, items: list[dict]) -> dict:
    blend = Path(job["blend"])
    out = Path(job["tmp"]) / "target.blend"
    configs = [(item["name"], load_config(Path(item["config"]))) for item in items]
    runs = {name: [] for name, _ in configs}
    for _ in range(job["target_runs"]):
        for name, cfg in configs:
            run, _ = run_ours(cfg, blend, out)
            runs[name].append(run["timings_s"])
    return runs


def main() -> None:
    job = json.loads(Path(sys.argv[1]).read_text())
    allocator = importlib.util.find_spec("overlap_cli.allocator")  # an overlap from before it has none
    kept = bool(allocator) and importlib.import_module("overlap_cli.allocator").keep_freed_memory()
    Path(job["tmp"]).mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    out = {"scene": job["scene"], "blend": job["blend"], "blender": bpy.app.version_string,
           "python": sys.version.split()[0], "overlap_cli": str(Path(engine.__file__).resolve().parent),
           "import_bpy_s": IMPORT_BPY_S, "import_overlap_jobs_s": IMPORT_JOBS_S,
           "sample_timer": TIMER.installed, "keep_freed_memory": kept, "rss_mb": {"after_import": peak_rss_mb()},
           "configs": {}, "bakes": {}, "targets": {}}
    if job.get("warm"):  # first: the first apply of the process
        out["warm"] = measure_warm(job, job["warm"])
        print(f"[{job['scene']}] warm start-up: done", file=sys.stderr, flush=True)
    for item in job.get("configs", []):
        out["configs"][item["name"]] = measure_config(job, item)
        print(f"[{job['scene']}] {item['name']}: done", file=sys.stderr, flush=True)
    out["rss_mb"]["after_configs"] = peak_rss_mb()
    if job.get("insert_scaling"):
        out["insert_scaling"] = baselines.insert_scaling()
    if job.get("target_configs"):
        out["targets"] = measure_targets(job, job["target_configs"])
        print(f"[{job['scene']}] targets: done", file=sys.stderr, flush=True)
    for item in job.get("bakes", []):
        out["bakes"][item["name"]] = measure_bake(job, item)
        print(f"[{job['scene']}] bake {item['name']}: done", file=sys.stderr, flush=True)
    out["rss_mb"]["after_bakes"] = peak_rss_mb()
    out["seconds"] = time.perf_counter() - started
    Path(job["out"]).write_text(json.dumps(out))
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # Blender 4.2 can crash and 4.5 hang at interpreter exit


if __name__ == "__main__":
    main()
