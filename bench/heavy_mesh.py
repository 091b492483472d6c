"""Dynamics on a shot with heavy character meshes (issue 23, item 1): with the meshes and without, side by side.

    python bench/heavy_mesh.py                       # writes bench/heavy_mesh-<blender>.json, prints the rows
    python bench/heavy_mesh.py --table               # bench/heavy_mesh.md from every heavy_mesh-*.json there
    python bench/heavy_mesh.py --quick --results /tmp/h   # smoke run

The shot: the rigify rig with six unkeyed 4-bone strands (bench/dynamics.py ``build_scene``), 100 frames at
24 fps, plus two meshes skinned to it (each vertex to its nearest deform bone, Armature modifier, Subdivision
Surface level 1 in the viewport, two shape keys driven by bone rotations): ``MESH_VERTICES`` evaluated vertices
in all. The light shot is the same file with those meshes deleted. In one process, alternating run by run:

- *floor*: ``scene.frame_set(f)`` over the range (what a per-frame add-on pays; with the meshes, the whole scene);
- *overlap*: ``commands.apply.apply`` with one dynamics pass on the six chains, defaults (``timings_s.process``), as it
  evaluates (only what the armature depends on) and, for comparison, forced to evaluate the whole scene at every
  step as before issue 23 (``_DependencyScene.unsuitable`` patched).

Ratios are heavy / light of the same row's medians, in the same run (the machine is shared: absolute times
swing between runs, ratios less).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "examples"), str(ROOT / "bench")]

import bpy  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402
from dynamics import build_scene, floor  # noqa: E402

from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.blend import rig as blend_rig  # noqa: E402
from overlap_cli.blend.scene import save_blend  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

TARGET_RATIO = 1.3  # dynamics processing with the meshes at most this many times without them
SEGMENTS, RINGS = 160, 80  # each UV sphere: 12,642 vertices, ~50.5k after one subdivision level
MESHES = ("Body", "Clothes")


def add_meshes(rig, segments: int = SEGMENTS, rings: int = RINGS) -> int:
    """The skinned, subdivided, shape-keyed meshes; returns their evaluated vertex count."""
    deform = [b for b in rig.data.bones if b.use_deform]
    heads = np.array([tuple(rig.matrix_world @ b.head_local) for b in deform])
    for k, name in enumerate(MESHES):
        bpy.ops.mesh.primitive_uv_sphere_add(segments=segments, ring_count=rings, radius=0.35 + 0.05 * k,
                                             location=(0.0, 0.0, 1.0))
        mesh = bpy.context.active_object
        mesh.name = name
        mesh.scale.z = 2.2
        bpy.ops.object.transform_apply(location=False, rotation=False, scale=True)
        co = np.empty(len(mesh.data.vertices) * 3)
        mesh.data.vertices.foreach_get("co", co)
        world = co.reshape(-1, 3) + np.array(mesh.location)
        nearest = np.argmin(((world[:, None, :] - heads[None]) ** 2).sum(-1), axis=1)
        for i in np.unique(nearest):
            mesh.vertex_groups.new(name=deform[i].name).add(np.flatnonzero(nearest == i).tolist(), 1.0, "REPLACE")
        mesh.shape_key_add(name="Basis")
        for s in range(2):
            key = mesh.shape_key_add(name=f"corrective.{s}")
            key.data.foreach_set("co", (co * (1.0 + 0.02 * (s + 1))).tolist())
            fc = key.driver_add("value")
            var = fc.driver.variables.new()
            var.type = "TRANSFORMS"
            var.targets[0].id = rig
            var.targets[0].bone_target = deform[(7 * s + 3 * k) % len(deform)].name
            var.targets[0].transform_type = "ROT_X"
            fc.driver.expression = f"abs({var.name})"
        mesh.parent = rig
        mesh.modifiers.new("Armature", "ARMATURE").object = rig
        mesh.modifiers.new("Subdivision", "SUBSURF").levels = 1
    depsgraph = bpy.context.evaluated_depsgraph_get()
    return sum(len(bpy.data.objects[n].evaluated_get(depsgraph).data.vertices) for n in MESHES)


def build(work: Path, frames: int, segments: int, rings: int) -> tuple[Path, Path, dict, int]:
    light = work / "light.blend"
    chains = build_scene(light, frames)
    bpy.ops.wm.open_mainfile(filepath=str(light), load_ui=False)
    vertices = add_meshes(bpy.data.objects["Rig"], segments, rings)
    heavy = work / "heavy.blend"
    save_blend(heavy)
    return light, heavy, chains, vertices


def overlap(config: Path, whole_scene: bool) -> dict:
    cfg = load_config(config)
    kept = blend_rig._DependencyScene.unsuitable
    if whole_scene:
        blend_rig._DependencyScene.unsuitable = staticmethod(lambda obj, scene: "forced by the bench")
    try:
        report = apply(cfg, Paths(cfg.input, cfg.output, None))
    finally:
        blend_rig._DependencyScene.unsuitable = kept
    split = report["passes"][0]["timings_s"]
    return {"process": report["timings_s"]["process"], "evaluate": split["evaluate"],
            "evaluated_frames": split["evaluated_frames"]}


def run(args) -> dict:
    work = Path(tempfile.mkdtemp(prefix="heavy_mesh_"))
    light, heavy, chains, vertices = build(work, args.frames, args.segments, args.rings)
    frames = (1, args.frames)
    configs = {}
    for name, blend in (("light", light), ("heavy", heavy)):
        configs[name] = work / f"{name}.yaml"
        configs[name].write_text(yaml.safe_dump({
            "input": str(blend), "output": str(work / f"{name}.out.blend"), "chains": chains,
            "frame_range": list(frames), "pipeline": [{"pass": "dynamics", "chains": list(chains)}]}))
    rows = {f"{what} {name}": [] for what in ("floor", "overlap", "overlap_whole_scene") for name in configs}
    split = {}
    for _ in range(args.runs):
        for name, blend in (("light", light), ("heavy", heavy)):
            rows[f"floor {name}"].append(floor(blend, frames))
            got = overlap(configs[name], whole_scene=False)
            rows[f"overlap {name}"].append(got["process"])
            split[name] = got
            if not args.skip_whole:
                rows[f"overlap_whole_scene {name}"].append(overlap(configs[name], whole_scene=True)["process"])
    medians = {k: statistics.median(v) for k, v in rows.items() if v}
    ratios = {what: medians[f"{what} heavy"] / medians[f"{what} light"]
              for what in ("floor", "overlap", "overlap_whole_scene") if f"{what} heavy" in medians}
    return {"blender": bpy.app.version_string, "frames": args.frames, "runs": args.runs,
            "evaluated_vertices": vertices, "evaluated_frames": split["heavy"]["evaluated_frames"],
            "runs_s": rows, "median_s": medians, "ratio_heavy_light": ratios,
            "target_ratio": TARGET_RATIO, "met": ratios["overlap"] <= TARGET_RATIO}


def table(folder: Path) -> str:
    lines = ["# Dynamics with heavy character meshes (issue 23, item 1)", "",
             "Generated by `bench/heavy_mesh.py --table` from `heavy_mesh-*.json` (see the script's docstring for "
             "the shot). Seconds for the shot's frames, medians of the runs, same run; ratio: with the meshes /"
             " without. The machine is shared (2 cores): compare ratios, not seconds across rows of different runs.",
             "", "| Blender | frames x runs | evaluated vertices | row | without meshes (s) | with meshes (s) | ratio |"
             " target |", "|---|---|---|---|---|---|---|---|"]
    for path in sorted(folder.glob("heavy_mesh-*.json")):
        r = json.loads(path.read_text())
        m = r["median_s"]
        for what, label in (("floor", "floor: `frame_set` per frame, whole scene"),
                            ("overlap", "**overlap dynamics** (evaluates the armature's dependencies)"),
                            ("overlap_whole_scene", "overlap dynamics, whole scene at every step (before)")):
            if f"{what} heavy" not in m:
                continue
            ratio = r["ratio_heavy_light"][what]
            target = (f"≤ {r['target_ratio']}: {'met' if ratio <= r['target_ratio'] else 'NOT met'}"
                      if what == "overlap" else "")
            lines.append(f"| {r['blender']} | {r['frames']} x {r['runs']} | {r['evaluated_vertices']:,} | {label} | {m[what + ' light']:.3f} | "
                         f"{m[what + ' heavy']:.3f} | {ratio:.2f}x | {target} |")
    lines += ["", "Notes: the runs' spread on this machine is about +-30 % (4.5 and 5.2 ran beside other workers): a "
              "ratio below 1 is noise, the meshes cost nothing measurable to a dynamics pass any more. The 4.2 rows "
              "are 40 frames (its whole-scene floor costs ~0.1 s a frame with the meshes); its whole-scene dynamics "
              "row was measured once (`--runs 1`, a run of its own: 12 s a run). On 4.5 and 5.2 the meshes cost a whole-scene evaluation far "
              "less than on 4.2 (1.5-1.8x the floor, 1.15x a dynamics pass), so the gain there is smaller.", ""]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--segments", type=int, default=SEGMENTS)
    parser.add_argument("--rings", type=int, default=RINGS)
    parser.add_argument("--skip-whole", action="store_true", help="without the whole-scene rows (slow on 4.2)")
    parser.add_argument("--quick", action="store_true", help="20 frames, 1 run, small meshes")
    parser.add_argument("--table", action="store_true", help="write heavy_mesh.md from the JSON files")
    parser.add_argument("--results", type=Path, default=ROOT / "bench")
    args = parser.parse_args()
    if args.table:
        (args.results / "heavy_mesh.md").write_text(table(args.results))
        return
    if args.quick:
        args.frames, args.runs, args.segments, args.rings = 20, 1, 32, 16
    result = run(args)
    args.results.mkdir(parents=True, exist_ok=True)
    out = args.results / f"heavy_mesh-{bpy.app.version_string.split()[0]}.json"
    out.write_text(json.dumps(result, indent=1))
    print(json.dumps({k: result[k] for k in ("blender", "evaluated_vertices", "median_s", "ratio_heavy_light",
                                             "met")}, indent=1))


if __name__ == "__main__":
    main()
