"""Dynamics speed and frame-rate independence (issue 9), each number beside its target.

    python bench/dynamics.py                 # writes bench/dynamics.{json,md}
    python bench/dynamics.py --quick --results /tmp/d    # smoke run: a short rig, 1 run

Speed, on the rigify rig (examples/rigify_scene.py) with six unkeyed 4-bone strands
added (four hair strands on ``head``, two tails on ``hips``), over 250 frames at
24 fps, all in one process, alternating run by run:

- *floor*: ``scene.frame_set(f)`` once per frame over the range: the bare cost of
  Blender evaluating the rig, which any world-space method pays;
- *overlap*: ``commands.apply.apply`` with one dynamics pass on the six chains (its
  ``timings_s.process``: read, evaluate, simulate, write-back) in three
  configurations: the defaults (``step_hz: 60``, Blender evaluates the rig at every
  step: 2.5 evaluations a frame at 24 fps), ``evaluate: frames`` (Blender at whole
  frames only, the steps between interpolated) and ``step_hz: 24`` (= the scene's rate);
- *peers' way* (what the Blender wiggle add-ons do): per frame ``frame_set``, a
  Python spring per bone (mathutils, the VRM update), the rotations applied in a
  ``frame_change_post`` handler, then ``nla.bake`` with visual keying of the
  chain bones.

Frame-rate independence: the swing-tail scene (examples/scenes.py) built at 24, 30,
60 and 120 fps, the same motion in seconds, default ``step_hz``; tail positions as
Blender plays the results, compared at common times (every 1/6 s) with 120 fps.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "examples"), str(ROOT / "bench")]

import bpy  # noqa: E402
import numpy as np  # noqa: E402
import rigify_scene  # noqa: E402
import scenes  # noqa: E402
import yaml  # noqa: E402
from baselines import select_for_bake  # noqa: E402
from mathutils import Vector  # noqa: E402

from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.blend.scene import save_blend  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

STRANDS = {"hair.L": "head", "hair.R": "head", "hair.B": "head", "hair.F": "head", "tail.A": "hips", "tail.B": "hips"}
BONES_PER_STRAND = 4
TARGET_SPEEDUP = 5.0  # overlap at least this many times faster than the peers' way
TARGET_FLOOR_RATIO = 1.3  # overlap's processing at most this many times the bare frame_set loop
TARGET_RMS_M = 1e-3
# overlap's configurations: the defaults (Blender at every 60 Hz step), Blender at whole frames only, one step a frame
VARIANTS = {"default": {}, "frames": {"evaluate": "frames"}, "step24": {"step_hz": 24}}


def build_scene(path: Path, frames: int) -> dict[str, list[str]]:
    """The rigify rig with six unkeyed strands; returns the chains."""
    rigify_scene.build_rigify(path, frames)
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects[rigify_scene.RIG]
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    edit = rig.data.edit_bones
    chains = {}
    for k, (strand, parent_name) in enumerate(STRANDS.items()):
        parent = edit[parent_name]
        start = parent.head + Vector(((k % 3 - 1) * 0.05, 0.08, 0.0))
        previous, names = parent, []
        for i in range(BONES_PER_STRAND):
            bone = edit.new(f"{strand}.{i:03d}")
            bone.head = start + Vector((0.0, 0.06 * i, -0.04 * i))
            bone.tail = start + Vector((0.0, 0.06 * (i + 1), -0.04 * (i + 1)))
            bone.parent = previous
            bone.use_connect = i > 0
            previous = bone
            names.append(bone.name)
        chains[strand] = names
    bpy.ops.object.mode_set(mode="OBJECT")
    save_blend(path)
    return chains


def floor(blend: Path, frames: tuple[int, int]) -> float:
    bpy.ops.wm.open_mainfile(filepath=str(blend), load_ui=False)
    scene = bpy.context.scene
    started = time.perf_counter()
    for f in range(frames[0], frames[1] + 1):
        scene.frame_set(f)
    return time.perf_counter() - started


def overlap(config: Path) -> dict:
    cfg = load_config(config)
    report = apply(cfg, Paths(cfg.input, cfg.output, None))
    t = report["timings_s"]
    split = report["passes"][0]["timings_s"]
    return {"process": t["process"], "evaluate": split["evaluate"], "simulate": split["simulate"],
            "write_back": t["write_back"], "read": t["read"], "evaluated_frames": split["evaluated_frames"],
            "keys": report["totals"]["keys_after"]}


def peers_way(blend: Path, chains: dict[str, list[str]], frames: tuple[int, int], params: dict) -> dict:
    """Per frame frame_set and a Python spring per bone, then nla.bake with visual keying (wiggle add-ons)."""
    bpy.ops.wm.open_mainfile(filepath=str(blend), load_ui=False)
    scene = bpy.context.scene
    rig = bpy.data.objects[rigify_scene.RIG]
    action = rig.animation_data.action
    dt = 1.0 / (scene.render.fps / scene.render.fps_base)
    y = Vector((0.0, 1.0, 0.0))
    down = Vector((0.0, 0.0, -1.0))
    bones = [rig.pose.bones[b] for c in chains.values() for b in c]
    state = {}
    poses = {}
    started = time.perf_counter()
    for f in range(frames[0], frames[1] + 1):
        scene.frame_set(f)
        pose = {}
        for names in chains.values():
            parent_world = rig.matrix_world @ rig.pose.bones[names[0]].parent.matrix
            for name in names:
                pb = rig.pose.bones[name]
                rest = pb.parent.bone.matrix_local.inverted() @ pb.bone.matrix_local
                frame = parent_world @ rest
                head = frame.translation
                if name not in state:
                    tail = frame @ (y * pb.bone.length)
                    state[name] = [tail.copy(), tail.copy(), (tail - head).length]
                    rotation = y.rotation_difference(y)
                else:
                    current, previous, length = state[name]
                    nxt = (current + (current - previous) * (1.0 - params["drag"])
                           + frame.to_quaternion() @ y * params["stiffness"] * dt + down * params["gravity"] * dt)
                    nxt = head + (nxt - head).normalized() * length
                    state[name] = [nxt, current, length]
                    rotation = y.rotation_difference((frame.inverted() @ nxt).normalized())
                pose[name] = rotation.copy()
                parent_world = frame @ rotation.to_matrix().to_4x4()
        poses[f] = pose
    simulate_s = time.perf_counter() - started

    def apply_pose(scene_, *_):
        for name, rotation in poses.get(scene_.frame_current, {}).items():
            rig.pose.bones[name].rotation_quaternion = rotation

    selected = select_for_bake(rig, [pb.name for pb in bones])
    context = dict(active_object=rig, object=rig, pose_object=rig, selected_pose_bones=selected,
                   selected_objects=[rig], selected_editable_objects=[rig])
    bpy.app.handlers.frame_change_post.append(apply_pose)
    try:
        started = time.perf_counter()
        with bpy.context.temp_override(**context):
            result = bpy.ops.nla.bake(frame_start=frames[0], frame_end=frames[1], step=1, only_selected=True,
                                      visual_keying=True, clear_constraints=False, clear_parents=False,
                                      use_current_action=False, clean_curves=False, bake_types={"POSE"})
        bake_s = time.perf_counter() - started
    finally:
        bpy.app.handlers.frame_change_post.remove(apply_pose)
    if result != {"FINISHED"} or rig.animation_data.action == action:
        raise RuntimeError(f"nla.bake did not bake ({result})")
    return {"total": simulate_s + bake_s, "simulate": simulate_s, "bake": bake_s}


def fps_rms(work: Path) -> dict:
    """RMS (m) of tail positions at 24/30/60 fps against 120 fps, every 1/6 s, default step_hz, tail preset."""
    tails = {}
    for fps in (24, 30, 60, 120):
        blend = scenes.build_swing_tail(work / f"tail{fps}.blend", fps)
        out = work / f"tail{fps}.out.blend"
        config = work / f"tail{fps}.yaml"
        config.write_text(yaml.safe_dump({
            "input": str(blend), "output": str(out), "chains": {"tail": list(scenes.TAIL4)},
            "pipeline": [{"pass": "dynamics", "preset": "tail", "gravity": 1.0}]}))
        cfg = load_config(config)
        report = apply(cfg, Paths(cfg.input, cfg.output, None))
        bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False)
        rig = bpy.data.objects["Rig"]
        rows = []
        for frame in range(report["frame_range"][0], report["frame_range"][1] + 1, fps // 6):
            bpy.context.scene.frame_set(frame)
            rows.append([tuple(rig.matrix_world @ rig.pose.bones[b].tail) for b in scenes.TAIL4])
        tails[fps] = np.array(rows)
    return {str(fps): float(np.sqrt(np.mean(np.sum((tails[fps] - tails[120]) ** 2, axis=-1))))
            for fps in (24, 30, 60)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--frames", type=int, default=250)
    parser.add_argument("--quick", action="store_true", help="40 frames, 1 run")
    parser.add_argument("--results", type=Path, default=ROOT / "bench")
    args = parser.parse_args()
    if args.quick:
        args.runs, args.frames = 1, 40
    args.results.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="overlap-dyn-"))
    blend = work / "rigify_strands.blend"
    chains = build_scene(blend, args.frames)
    frames = (1, args.frames)
    preset = {"stiffness": 0.5, "drag": 0.1, "gravity": 0.3}  # one value per joint: the peers' spring has no ramps
    configs = {}
    for variant, extra in VARIANTS.items():
        configs[variant] = work / f"{variant}.yaml"
        configs[variant].write_text(yaml.safe_dump({
            "input": str(blend), "output": str(work / f"{variant}.blend"), "armature": rigify_scene.RIG,
            "chains": chains, "pipeline": [{"pass": "dynamics", **preset, **extra}]}))
    runs: dict[str, list] = {"floor": [], "peers": [], **{v: [] for v in VARIANTS}}
    overlap(configs["default"])  # warm-up (first-call costs: imports, probes)
    for _ in range(args.runs):
        runs["floor"].append(floor(blend, frames))
        for variant in VARIANTS:
            runs[variant].append(overlap(configs[variant]))
        runs["peers"].append(peers_way(blend, chains, frames, preset))
    med = {
        "floor_s": statistics.median(runs["floor"]),
        "peers_s": statistics.median(r["total"] for r in runs["peers"]),
        "peers_bake_s": statistics.median(r["bake"] for r in runs["peers"]),
    }
    for variant in VARIANTS:
        for part in ("process", "evaluate", "simulate", "write_back", "read"):
            med[f"{variant}_{part}_s"] = statistics.median(r[part] for r in runs[variant])
        med[f"{variant}_evaluated_frames"] = runs[variant][0]["evaluated_frames"]
    rms = fps_rms(work)
    targets = []
    for variant, extra in VARIANTS.items():
        speedup = med["peers_s"] / med[f"{variant}_process_s"]
        ratio = med[f"{variant}_process_s"] / med["floor_s"]
        label = ", ".join(f"{k}: {v}" for k, v in extra.items()) or "defaults (step_hz: 60, evaluate: steps)"
        targets.append({"what": f"speed-up over the peers' way ({label})", "target": f">= {TARGET_SPEEDUP:g}x",
                        "measured": f"{speedup:.2f}x", "met": speedup >= TARGET_SPEEDUP})
        targets.append({"what": f"processing / bare frame_set loop ({label})",
                        "target": f"<= {TARGET_FLOOR_RATIO:g}x", "measured": f"{ratio:.2f}x",
                        "met": ratio <= TARGET_FLOOR_RATIO})
    for fps, value in rms.items():
        targets.append({"what": f"tail RMS {fps} vs 120 fps (default step_hz)", "target": f"<= {TARGET_RMS_M:g} m",
                        "measured": f"{value:.2e} m", "met": value <= TARGET_RMS_M})
    results = {"schema": "overlap.bench.dynamics/1", "blender": bpy.app.version_string, "runs": args.runs,
               "frames": args.frames, "chains": chains, "params": preset, "medians": med, "fps_rms_m": rms,
               "raw": runs, "targets": targets, "quick": args.quick}
    (args.results / "dynamics.json").write_text(json.dumps(results, indent=2) + "\n")
    lines = [f"# Dynamics bench (Blender {bpy.app.version_string}, {args.frames} frames at 24 fps, "
             f"6 chains x {BONES_PER_STRAND} bones on the rigify rig, medians of {args.runs} runs)", "",
             "Generated by `bench/dynamics.py`; see its docstring for what runs.", "",
             "| what | target | measured | met |", "|---|---|---|---|"]
    lines += [f"| {t['what']} | {t['target']} | {t['measured']} | {'met' if t['met'] else 'NOT met'} |"
              for t in targets]
    lines += ["", "| time (s, median) | value |", "|---|---|"]
    lines += [f"| {k} | {v:.4g} |" for k, v in med.items()]
    (args.results / "dynamics.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    sys.stdout.flush()
    os._exit(0)  # Blender may crash or hang at interpreter exit after rigify


if __name__ == "__main__":
    main()
