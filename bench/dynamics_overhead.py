"""Dynamics pass overhead, before/after a change of its code, in one process (issue 23 item 2).

    python bench/dynamics_overhead.py --before /tmp/old_dynamics.py [--rounds 7] [--work /tmp/dyn-overhead]

``--before``: a copy of ``overlap_cli/passes/dynamics.py`` as it was (``git show main:overlap_cli/passes/dynamics.py``);
its ``simulate`` stands in for this tree's in the *before* rows (everything else is this tree's). The shot is
``bench/dynamics.py``'s rigify one (six unkeyed 4-bone strands, 250 frames at 24 fps, its preset), built once into
``--work``. Each round: the bare ``frame_set`` loop, then ``overlap apply`` with the defaults and with ``evaluate:
frames``, before and after alternating first. Prints medians (s) and ratios to the floor, and whether the keys the
two sides wrote (every F-Curve's points and handles) are bit-identical; then ``simulate`` alone, before and after,
on the inputs of the defaults' run (the spring without Blender's evaluations around it).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "examples"), str(ROOT / "bench")]

import bpy  # noqa: E402
import dynamics as bench  # noqa: E402
import numpy as np  # noqa: E402

from overlap_cli.blend import compat  # noqa: E402
from overlap_cli.passes import dynamics  # noqa: E402

VARIANTS = {"default": {}, "frames": {"evaluate": "frames"}}
PRESET = {"stiffness": 0.5, "drag": 0.1, "gravity": 0.3}  # bench/dynamics.py's
FRAMES = (1, 250)
SPRING_REPEATS = 15


def written_keys(path: Path) -> dict:
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    out = {}
    for action in bpy.data.actions:
        for fc in compat.all_fcurves(action):
            arrays = []
            for prop in ("co", "handle_left", "handle_right"):
                values = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
                fc.keyframe_points.foreach_get(prop, values)
                arrays.append(values)
            out[(action.name, fc.data_path, fc.array_index)] = arrays
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", type=Path, required=True)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--work", type=Path, default=Path("/tmp/overlap-dynamics-overhead"))
    args = parser.parse_args()
    spec = importlib.util.spec_from_file_location("overlap_cli.passes._before", args.before)
    before = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = before
    spec.loader.exec_module(before)
    simulate = {"before": before.simulate, "after": dynamics.simulate}
    args.work.mkdir(parents=True, exist_ok=True)
    blend, listed = args.work / "rigify_strands.blend", args.work / "chains.json"
    if not (blend.exists() and listed.exists()):
        listed.write_text(json.dumps(bench.build_scene(blend, FRAMES[1])))
    chains = json.loads(listed.read_text())
    configs = {side: bench.write_configs(args.work, side, blend, chains, FRAMES, PRESET, VARIANTS) for side in simulate}

    def run(side: str, variant: str) -> dict:
        dynamics.simulate = simulate[side]  # (run_pass calls the module's)
        return bench.overlap(configs[side][variant])

    captured, after = {}, simulate["after"]

    def capturing(*call, **options):  # the shot's own simulate() call, for the spring's rows
        captured["call"] = call, options
        return after(*call, **options)

    run("before", "default")  # warm-up
    simulate["after"] = capturing
    run("after", "default")
    simulate["after"] = after
    rows: dict = {"floor": [], **{(s, v): [] for v in VARIANTS for s in simulate}}
    for r in range(args.rounds):
        rows["floor"].append(bench.floor(blend, FRAMES))
        for variant in VARIANTS:
            for side in ("before", "after") if r % 2 == 0 else ("after", "before"):
                rows[(side, variant)].append(run(side, variant))
    dynamics.simulate = simulate["after"]
    floor = statistics.median(rows["floor"])
    print(f"Blender {bpy.app.version_string}, {args.rounds} rounds; floor (250 frame_set) {floor:.3f} s")
    for variant in VARIANTS:
        for side in simulate:
            m = {k: statistics.median(x[k] for x in rows[(side, variant)]) for k in ("process", "evaluate", "simulate")}
            print(f"{variant:8s} {side:6s} process {m['process']:.3f} ({m['process'] / floor:.2f}x the floor)  "
                  f"evaluate {m['evaluate']:.3f}  simulate {m['simulate']:.3f}  "
                  f"evaluated frames {rows[(side, variant)][0]['evaluated_frames']}")
        a, b = (written_keys(args.work / f"{side}-{variant}.blend") for side in simulate)
        same = a.keys() == b.keys() and all(all(np.array_equal(x, y) for x, y in zip(a[k], b[k])) for k in a)
        print(f"{variant}: keys written before and after bit-identical: {same} ({len(a)} F-Curves)")
    call, options = captured["call"]
    spring: dict = {side: [] for side in simulate}
    for _ in range(SPRING_REPEATS):  # the spring alone, on the defaults' inputs, interleaved
        for side, function in simulate.items():
            began = time.perf_counter()
            function(*call, **options)
            spring[side].append(time.perf_counter() - began)
    b, a = (statistics.median(spring[side]) for side in simulate)
    print(f"simulate() alone on the defaults' inputs, median of {SPRING_REPEATS}: before {b:.4f} s, after {a:.4f} s "
          f"({a / b:.3f}x)")
    sys.stdout.flush()
    os._exit(0)  # Blender may crash or hang at interpreter exit after rigify


if __name__ == "__main__":
    main()
