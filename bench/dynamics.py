"""Dynamics speed, accuracy and frame-rate independence (issues 9, 23), each number beside its target.

    python bench/dynamics.py                 # writes bench/dynamics.{json,md}
    python bench/dynamics.py --quick --results /tmp/d    # smoke run: short shots, 1 round
    python bench/dynamics.py --table         # bench/dynamics.md again from bench/dynamics.json

Three shots, each measured in rounds that alternate its rows, in one process (medians of the rounds; ratios
are of medians of the same run: the machine is shared, absolute times swing between runs, ratios less); the
rigify files are built in a child process first (``build_shots``: rigify's generation slows later evaluations):

- *rigify*: the rigify rig (examples/rigify_scene.py) with six unkeyed 4-bone strands
  added (four hair strands on ``head``, two tails on ``hips``), 250 frames at 24 fps;
- *chain5*: the paper's 5-bone chain (examples/scenes.py ``build_chain5``, action
  ``ArmSwing``, 120 frames), dynamics on its last four bones under the keyed first;
- *production*: the rigify shot plus two skinned, subdivided meshes with driven shape
  keys on the rig (``heavy_mesh.add_meshes``, ~100k evaluated vertices), and a second
  character (a copy of the rig and its meshes beside it), 100 frames; dynamics on the
  first character's strands. *Without meshes* is the same file with the four meshes deleted.

Rows:

- *floor*: ``scene.frame_set(f)`` once per frame over the range: the bare cost of
  Blender evaluating the shot, which any world-space method pays (on the production
  shot, with and without the meshes);
- *overlap*: ``commands.apply.apply`` with one dynamics pass on the chains (its
  ``timings_s.process``: read, evaluate, simulate, write-back): the defaults
  (``step_hz: 60``, ``evaluate: adaptive``: Blender at whole frames, and at the steps
  between them where interpolating could be off by more than 1 mm), the same with
  ``evaluate_tolerance: 2e-4``, ``evaluate: steps`` (Blender at every step: exact),
  ``evaluate: frames`` and ``step_hz: 24``;
- *peers' way* (what the Blender wiggle add-ons do, Wiggle 2 among them): per frame
  ``frame_set`` over the whole scene, a Python spring per bone (mathutils, the VRM
  update), the rotations applied in a ``frame_change_post`` handler, then ``nla.bake``
  with visual keying of the chain bones.

Accuracy: the defaults against ``evaluate: steps``, every chain bone's tail (world, m) at every whole frame as
Blender plays the two outputs. Frame-rate independence: the swing-tail scene (examples/scenes.py) built at 24,
30, 60 and 120 fps, the same motion in seconds, default ``step_hz``; tail positions as Blender plays the
results, compared at common times (every 1/6 s) with 120 fps.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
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

from overlap_cli.blend import compat  # noqa: E402
from overlap_cli.blend.scene import save_blend  # noqa: E402
from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

STRANDS = {"hair.L": "head", "hair.R": "head", "hair.B": "head", "hair.F": "head", "tail.A": "hips", "tail.B": "hips"}
BONES_PER_STRAND = 4
TARGET_SPEEDUP = 5.0  # overlap at least this many times faster than the peers' way
TARGET_FLOOR_RATIO = 1.3  # overlap's processing at most this many times the bare frame_set loop
TARGET_RMS_M = 1e-3  # frame-rate independence
TARGET_EXACT_RMS_M, TARGET_EXACT_MAX_M = 5e-4, 1e-3  # the defaults against exact evaluation (evaluate: steps)
# overlap's configurations: the defaults (adaptive), adaptive to 0.2 mm, Blender at every 60 Hz step, at whole frames
# only, one step a frame
VARIANTS = {"default": {}, "tight": {"evaluate_tolerance": 2e-4}, "steps": {"evaluate": "steps"},
            "frames": {"evaluate": "frames"}, "step24": {"step_hz": 24}}
CHAIN5_ACTION, CHAIN5_FRAMES = "ArmSwing", (1, 120)
SECOND = "Rig.001"  # the production shot's second character (a copy of 'Rig')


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
            "evaluated_subframes": split.get("evaluated_subframes", 0),
            "interpolation_error_m": max(c.get("interpolation_error_m", 0.0)
                                         for c in report["passes"][0]["chains"].values()),
            "keys": report["totals"]["keys_after"]}


def played_tails(path: Path, armature: str, bones: list[str], frames: tuple[int, int]) -> np.ndarray:
    """Each bone's tail (world) at every whole frame as Blender plays ``path``: (F, B, 3)."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects[armature]
    out = []
    for f in range(frames[0], frames[1] + 1):
        bpy.context.scene.frame_set(f)
        out.append([tuple(rig.matrix_world @ rig.pose.bones[b].tail) for b in bones])
    return np.array(out)


def tip_distance(a: Path, b: Path, armature: str, chains: dict, frames: tuple[int, int]) -> dict:
    """RMS and max (m) of the distance between the chain bones' tails as ``a`` and ``b`` play."""
    bones = [x for c in chains.values() for x in c]
    d = np.linalg.norm(played_tails(a, armature, bones, frames) - played_tails(b, armature, bones, frames), axis=-1)
    return {"rms_m": float(np.sqrt(np.mean(d**2))), "max_m": float(d.max())}


def build_chain5(path: Path) -> dict[str, list[str]]:
    """The 5-bone chain playing ``CHAIN5_ACTION``; returns the chain (its last four bones)."""
    scenes.build_chain5(path)
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects["Rig"]
    compat.assign_action(rig, bpy.data.actions[CHAIN5_ACTION])
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = CHAIN5_FRAMES
    save_blend(path)
    return {"chain": list(scenes.CHAIN5[1:])}


def build_production(work: Path, frames: int) -> tuple[Path, Path, dict, int]:
    """The production shot (see the module's docstring) and the same without its meshes: (heavy, light,
    chains, evaluated vertices with the meshes)."""
    from heavy_mesh import MESHES, add_meshes

    heavy, light = work / "production.blend", work / "production_light.blend"
    chains = build_scene(heavy, frames)
    bpy.ops.wm.open_mainfile(filepath=str(heavy), load_ui=False)
    rig = bpy.data.objects[rigify_scene.RIG]
    add_meshes(rig)
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj == rig or obj.name in MESHES)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.duplicate()  # the copies' parent, modifiers and drivers point at the copied rig
    second = bpy.context.view_layer.objects.active
    second.name = SECOND
    second.location.x += 1.5
    depsgraph = bpy.context.evaluated_depsgraph_get()
    vertices = sum(len(o.evaluated_get(depsgraph).data.vertices) for o in bpy.data.objects
                   if o.type == "MESH" and o.name.split(".")[0] in MESHES)
    save_blend(heavy)
    for obj in [o for o in bpy.data.objects if o.type == "MESH" and o.name.split(".")[0] in MESHES]:
        bpy.data.objects.remove(obj, do_unlink=True)
    save_blend(light)
    return heavy, light, chains, vertices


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


def medians(runs: list[dict]) -> dict:
    return {k: statistics.median(r[k] for r in runs) for k in runs[0] if isinstance(runs[0][k], (int, float))}


def write_configs(work: Path, stem: str, blend: Path, chains: dict, frames: tuple[int, int], params: dict,
                  variants: dict, armature: str = rigify_scene.RIG, **top) -> dict[str, Path]:
    out = {}
    for variant, extra in variants.items():
        out[variant] = work / f"{stem}-{variant}.yaml"
        out[variant].write_text(yaml.safe_dump({
            "input": str(blend), "output": str(work / f"{stem}-{variant}.blend"), "armature": armature,
            "frame_range": list(frames), "chains": chains, **top,
            "pipeline": [{"pass": "dynamics", **params, **extra}]}))
    return out


def build_shots(work: Path, frames: int, production_frames: int | None) -> dict:
    """The rigify shot's file (``rigify_strands.blend``) and the production shot's (None: none), built in a child
    process: generating a rigify rig leaves this process evaluating it about a third slower per frame afterwards
    (the floor and overlap alike, not evenly), so the rounds run where the files were only opened, as a user's
    ``overlap apply`` is. Returns the chains and the production shot's evaluated vertices."""
    listed = work / "built.json"
    command = [sys.executable, str(Path(__file__).resolve()), "--build-into", str(work), "--frames", str(frames)]
    command += ["--production-frames", str(production_frames)] if production_frames else ["--no-production"]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return json.loads(listed.read_text())


def _build_into(work: Path, frames: int, production_frames: int | None) -> None:
    built = {"rigify": build_scene(work / "rigify_strands.blend", frames)}
    if production_frames:
        _, _, chains, vertices = build_production(work, production_frames)
        built["production"] = {"chains": chains, "vertices": vertices}
    (work / "built.json").write_text(json.dumps(built))


def rigify_shot(work: Path, frames: int, rounds: int, params: dict, chains: dict) -> dict:
    blend = work / "rigify_strands.blend"
    span = (1, frames)
    configs = write_configs(work, "rigify", blend, chains, span, params, VARIANTS)
    runs: dict[str, list] = {"floor": [], "peers": [], **{v: [] for v in VARIANTS}}
    overlap(configs["default"])  # warm-up (first-call costs: imports, probes)
    for _ in range(rounds):
        runs["floor"].append({"s": floor(blend, span)})
        for variant in VARIANTS:
            runs[variant].append(overlap(configs[variant]))
        runs["peers"].append(peers_way(blend, chains, span, params))
    accuracy = {v: tip_distance(work / f"rigify-{v}.blend", work / "rigify-steps.blend", rigify_scene.RIG, chains,
                                span) for v in ("default", "tight", "frames")}
    return {"frames": span, "chains": chains, "runs": runs, "medians": {k: medians(v) for k, v in runs.items()},
            "vs_steps": accuracy}


def chain5_shot(work: Path, rounds: int, params: dict) -> dict:
    blend = work / "chain5.blend"
    chains = build_chain5(blend)
    variants = {k: VARIANTS[k] for k in ("default", "steps")}
    configs = write_configs(work, "chain5", blend, chains, CHAIN5_FRAMES, params, variants, armature="Rig",
                            action=CHAIN5_ACTION)
    runs: dict[str, list] = {"floor": [], **{v: [] for v in variants}}
    overlap(configs["default"])
    for _ in range(rounds):
        runs["floor"].append({"s": floor(blend, CHAIN5_FRAMES)})
        for variant in variants:
            runs[variant].append(overlap(configs[variant]))
    accuracy = {"default": tip_distance(work / "chain5-default.blend", work / "chain5-steps.blend", "Rig", chains,
                                        CHAIN5_FRAMES)}
    return {"frames": CHAIN5_FRAMES, "chains": chains, "runs": runs,
            "medians": {k: medians(v) for k, v in runs.items()}, "vs_steps": accuracy}


def production_shot(work: Path, frames: int, rounds: int, params: dict, built: dict) -> dict:
    heavy, light = work / "production.blend", work / "production_light.blend"
    chains, vertices = built["chains"], built["vertices"]
    span = (1, frames)
    configs = {name: write_configs(work, f"production_{name}", blend, chains, span, params,
                                   {"default": {}})["default"] for name, blend in (("heavy", heavy), ("light", light))}
    runs: dict[str, list] = {"floor_light": [], "floor_heavy": [], "overlap_light": [], "overlap_heavy": [],
                             "peers_heavy": []}
    overlap(configs["heavy"])
    for _ in range(rounds):
        runs["floor_light"].append({"s": floor(light, span)})
        runs["floor_heavy"].append({"s": floor(heavy, span)})
        runs["overlap_light"].append(overlap(configs["light"]))
        runs["overlap_heavy"].append(overlap(configs["heavy"]))
        runs["peers_heavy"].append(peers_way(heavy, chains, span, params))
    return {"frames": span, "chains": chains, "evaluated_vertices": vertices, "runs": runs,
            "medians": {k: medians(v) for k, v in runs.items()}}


def target(what: str, limit: str, measured: float, met: bool, unit: str = "x") -> dict:
    shown = f"{measured:.2f}x" if unit == "x" else f"{measured * 1e3:.3g} mm"
    return {"what": what, "target": limit, "measured": shown, "met": bool(met),
            "status": "met" if met else f"missed: {shown}"}


def targets_of(rigify: dict, chain5: dict, production: dict | None, rms: dict) -> list[dict]:
    out = []
    m = rigify["medians"]
    floor_s = m["floor"]["s"]
    for variant, extra in VARIANTS.items():
        label = ", ".join(f"{k}: {v}" for k, v in extra.items()) or "defaults: step_hz 60, evaluate adaptive"
        out.append(target(f"rigify: processing / bare frame_set loop ({label})", f"<= {TARGET_FLOOR_RATIO:g}x",
                          m[variant]["process"] / floor_s, m[variant]["process"] / floor_s <= TARGET_FLOOR_RATIO))
        speedup = m["peers"]["total"] / m[variant]["process"]
        out.append(target(f"rigify: speed-up over the peers' way ({label})", f">= {TARGET_SPEEDUP:g}x", speedup,
                          speedup >= TARGET_SPEEDUP))
    for name, shot in (("rigify", rigify), ("chain5", chain5)):
        acc = shot["vs_steps"]["default"]
        out.append(target(f"{name}: defaults vs exact (evaluate: steps), tail RMS as played",
                          f"<= {TARGET_EXACT_RMS_M * 1e3:g} mm", acc["rms_m"], acc["rms_m"] <= TARGET_EXACT_RMS_M, "m"))
        out.append(target(f"{name}: defaults vs exact (evaluate: steps), tail max as played",
                          f"<= {TARGET_EXACT_MAX_M * 1e3:g} mm", acc["max_m"], acc["max_m"] <= TARGET_EXACT_MAX_M, "m"))
    c = chain5["medians"]
    ratio = c["default"]["process"] / c["floor"]["s"]
    out.append(target("chain5: processing / bare frame_set loop (defaults)", f"<= {TARGET_FLOOR_RATIO:g}x", ratio,
                      ratio <= TARGET_FLOOR_RATIO))
    if production is not None:
        p = production["medians"]
        for what, value in (
                ("production: overlap / bare frame_set loop without the meshes (defaults)",
                 p["overlap_heavy"]["process"] / p["floor_light"]["s"]),
                ("production: overlap with the meshes / without them (defaults)",
                 p["overlap_heavy"]["process"] / p["overlap_light"]["process"])):
            out.append(target(what, f"<= {TARGET_FLOOR_RATIO:g}x", value, value <= TARGET_FLOOR_RATIO))
        speedup = p["peers_heavy"]["total"] / p["overlap_heavy"]["process"]
        out.append(target("production: speed-up over the peers' way (defaults)", f">= {TARGET_SPEEDUP:g}x", speedup,
                          speedup >= TARGET_SPEEDUP))
    for fps, value in rms.items():
        out.append(target(f"tail RMS {fps} vs 120 fps (default step_hz)", f"<= {TARGET_RMS_M * 1e3:g} mm", value,
                          value <= TARGET_RMS_M, "m"))
    return out


def markdown(results: dict) -> str:
    r, c, p = results["rigify"], results["chain5"], results["production"]
    lines = [f"# Dynamics bench (Blender {results['blender']}, medians of {results['runs']} interleaved rounds)", "",
             "Generated by `bench/dynamics.py`; see its docstring for what runs. Ratios are of medians of the same "
             "run (the machine is shared: compare ratios, not seconds across runs).", "",
             "| what | target | measured | status |", "|---|---|---|---|"]
    lines += [f"| {t['what']} | {t['target']} | {t['measured']} | {t['status']} |" for t in results["targets"]]
    m = r["medians"]
    lines += ["", f"Rigify, {r['frames'][1]} frames at 24 fps, 6 chains x {BONES_PER_STRAND} bones (s, median):", "",
              "| row | process | evaluate | simulate | evaluated frames | of which between frames | estimated "
              "interpolation error (m) | tails vs `evaluate: steps` as played, RMS / max (mm) |",
              "|---|---|---|---|---|---|---|---|",
              f"| floor: `frame_set` per frame | {m['floor']['s']:.3f} | | | {r['frames'][1]} | | | |"]
    for variant, extra in VARIANTS.items():
        v = m[variant]
        label = ", ".join(f"{k}: {x}" for k, x in extra.items()) or "**defaults** (adaptive)"
        acc = r["vs_steps"].get(variant)
        shown = f"{acc['rms_m'] * 1e3:.3f} / {acc['max_m'] * 1e3:.3f}" if acc else ""
        lines.append(f"| overlap, {label} | {v['process']:.3f} | {v['evaluate']:.3f} | {v['simulate']:.3f} | "
                     f"{v['evaluated_frames']:.0f} | {v['evaluated_subframes']:.0f} | {v['interpolation_error_m']:.2g} | "
                     f"{shown} |")
    lines.append(f"| peers' way (per-frame spring, then `nla.bake`) | {m['peers']['total']:.3f} | | | | | | |")
    d, frames = m["default"], r["frames"][1]
    lines += ["", f"Where the defaults' {d['process']:.3f} s go: Blender's {d['evaluated_frames']:.0f} evaluations "
              f"{d['evaluate']:.3f} s ({d['evaluate'] / d['evaluated_frames'] * 1e3:.2f} ms each, with the scratch "
              f"scene's set-up; the floor: {m['floor']['s'] / frames * 1e3:.2f} ms a frame), the spring, blending and "
              f"keys {d['simulate']:.3f} s ({d['simulate'] / m['floor']['s']:.2f}x the floor by itself), reading and "
              f"writing the rest."]
    cm = c["medians"]
    lines += ["", f"5-bone chain, {c['frames'][1]} frames, dynamics on 4 keyed bones under the keyed root (s, median):",
              "", "| row | process | evaluate | simulate | evaluated frames | of which between frames |",
              "|---|---|---|---|---|---|",
              f"| floor: `frame_set` per frame | {cm['floor']['s']:.4f} | | | {c['frames'][1]} | |"]
    for variant in ("default", "steps"):
        v = cm[variant]
        lines.append(f"| overlap, {'**defaults**' if variant == 'default' else 'evaluate: steps'} | "
                     f"{v['process']:.4f} | {v['evaluate']:.4f} | {v['simulate']:.4f} | {v['evaluated_frames']:.0f} | "
                     f"{v['evaluated_subframes']:.0f} |")
    if p is not None:
        pm = p["medians"]
        per100 = 100.0 / p["frames"][1]
        lines += ["", f"Production shot, {p['frames'][1]} frames: rigify character with two skinned, subdivided, "
                  f"shape-keyed meshes and a second such character ({p['evaluated_vertices']:,} evaluated vertices in "
                  "all); dynamics on the first character's six strands:", "",
                  "| row | without the meshes (s) | with the meshes (s) | with, s per 100 frames |", "|---|---|---|---|",
                  f"| floor: `frame_set` per frame, whole scene | {pm['floor_light']['s']:.3f} | "
                  f"{pm['floor_heavy']['s']:.3f} | {pm['floor_heavy']['s'] * per100:.2f} |",
                  f"| **overlap dynamics** (defaults) | {pm['overlap_light']['process']:.3f} | "
                  f"{pm['overlap_heavy']['process']:.3f} | {pm['overlap_heavy']['process'] * per100:.2f} |",
                  f"| peers' way (per-frame `frame_set` over the whole scene, spring, `nla.bake`) | | "
                  f"{pm['peers_heavy']['total']:.3f} | {pm['peers_heavy']['total'] * per100:.2f} |"]
    return "\n".join(lines) + "\n"


NOTES = "\n## Pass overhead"  # a section of dynamics.md written by hand (bench/dynamics_overhead.py's numbers)


def kept_notes(path: Path) -> str:
    """The hand-written sections at the end of ``path`` (from ``NOTES`` on), kept when the tables are rewritten."""
    text = path.read_text() if path.exists() else ""
    return text[text.index(NOTES):] if NOTES in text else ""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=5, help="interleaved rounds per shot")
    parser.add_argument("--frames", type=int, default=250, help="the rigify shot's frames")
    parser.add_argument("--production-frames", type=int, default=100)
    parser.add_argument("--no-production", action="store_true")
    parser.add_argument("--quick", action="store_true", help="40 frames (production 20), 1 round")
    parser.add_argument("--results", type=Path, default=ROOT / "bench")
    parser.add_argument("--table", action="store_true", help="only write dynamics.md again from dynamics.json")
    parser.add_argument("--build-into", type=Path, help=argparse.SUPPRESS)  # (build_shots' child process)
    args = parser.parse_args()
    if args.build_into:
        _build_into(args.build_into, args.frames, None if args.no_production else args.production_frames)
        sys.stdout.flush()
        os._exit(0)  # Blender may crash or hang at interpreter exit after rigify
    if args.table:
        results = json.loads((args.results / "dynamics.json").read_text())
        results["targets"] = targets_of(results["rigify"], results["chain5"], results["production"],
                                        results["fps_rms_m"])
        (args.results / "dynamics.md").write_text(markdown(results) + kept_notes(args.results / "dynamics.md"))
        return
    if args.quick:
        args.runs, args.frames, args.production_frames = 1, 40, 20
    args.results.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="overlap-dyn-"))
    preset = {"stiffness": 0.5, "drag": 0.1, "gravity": 0.3}  # one value per joint: the peers' spring has no ramps
    built = build_shots(work, args.frames, None if args.no_production else args.production_frames)
    rigify = rigify_shot(work, args.frames, args.runs, preset, built["rigify"])
    chain5 = chain5_shot(work, args.runs, preset)
    production = None if args.no_production else production_shot(work, args.production_frames, args.runs, preset,
                                                                  built["production"])
    rms = fps_rms(work)
    results = {"schema": "overlap.bench.dynamics/2", "blender": bpy.app.version_string, "runs": args.runs,
               "params": preset, "rigify": rigify, "chain5": chain5, "production": production, "fps_rms_m": rms,
               "targets": targets_of(rigify, chain5, production, rms), "quick": args.quick}
    (args.results / "dynamics.json").write_text(json.dumps(results, indent=1) + "\n")
    text = markdown(results) + kept_notes(args.results / "dynamics.md")
    (args.results / "dynamics.md").write_text(text)
    print(text)
    sys.stdout.flush()
    os._exit(0)  # Blender may crash or hang at interpreter exit after rigify


if __name__ == "__main__":
    main()
