"""The dynamics defaults' evaluation, before/after a change of ``overlap_cli/blend/rig.py``, in one process (issue 23
item 2).

    python bench/dynamics_fixed_costs.py --before /tmp/old_rig.py [--rounds 7] [--work /tmp/dyn-fixed-costs]

``--before``: a copy of ``overlap_cli/blend/rig.py`` as it was (``git show main:overlap_cli/blend/rig.py``); its
``BlenderRig`` stands in for this tree's in the *before* rows (everything else is this tree's). The shot is
``bench/dynamics.py``'s rigify one (six unkeyed 4-bone strands, 250 frames at 24 fps, its preset), built into
``--work`` by a child process (``dynamics.build_shots``). Each round: the bare ``frame_set`` loop, then ``overlap
apply`` with the defaults, before and after alternating first. Prints medians (s), the ratios to the floor, the
evaluations' split (the scratch scene's ``frame_set`` calls, first and others, and the rest of
``BlenderRig.evaluate``: its fixed costs; and the whole apply's CPU seconds, all threads), and whether the keys the
two sides wrote are bit-identical; writes the rounds to ``--json`` if given.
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
from dynamics_overhead import FRAMES, PRESET, written_keys  # noqa: E402

from overlap_cli import engine  # noqa: E402
from overlap_cli.blend import rig as after_rig  # noqa: E402


def load_before(path: Path):
    """``path`` (an old rig.py) as a module of this tree's ``overlap_cli.blend`` (its relative imports resolve)."""
    spec = importlib.util.spec_from_file_location("overlap_cli.blend._rig_before", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def timed_frame_sets(module, log: list) -> None:
    """Make ``module._DependencyScene.frame_set`` append each call's seconds to ``log`` (a new list per evaluate:
    ``log`` is cleared by the caller)."""
    real = module._DependencyScene.frame_set

    def frame_set(self, frame, subframe):
        began = time.perf_counter()
        try:
            return real(self, frame, subframe)
        finally:
            log.append(time.perf_counter() - began)

    module._DependencyScene.frame_set = frame_set


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", type=Path, required=True)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--work", type=Path, default=Path("/tmp/overlap-dynamics-fixed-costs"))
    parser.add_argument("--json", type=Path, help="write every round's figures here")
    args = parser.parse_args()
    sides = {"before": load_before(args.before), "after": after_rig}
    calls: dict[str, list] = {side: [] for side in sides}
    for side, module in sides.items():
        timed_frame_sets(module, calls[side])
    args.work.mkdir(parents=True, exist_ok=True)
    blend, built = args.work / "rigify_strands.blend", args.work / "built.json"
    chains = (json.loads(built.read_text()) if blend.exists() and built.exists()
              else bench.build_shots(args.work, FRAMES[1], None))["rigify"]
    configs = {side: bench.write_configs(args.work, side, blend, chains, FRAMES, PRESET, {"default": {}})["default"]
               for side in sides}

    def run(side: str) -> dict:
        engine.BlenderRig = sides[side].BlenderRig  # (read_target builds the rig from engine's name)
        calls[side].clear()
        cpu = time.process_time()
        out = bench.overlap(configs[side])
        first, *others = calls[side]
        out.update(first_frame_set=first, frame_sets=sum(others), fixed=out["evaluate"] - first - sum(others),
                   apply_cpu=time.process_time() - cpu)
        return out

    for side in sides:  # warm-up (first-call costs: imports, probes)
        run(side)
    rows: dict = {"floor": [], **{side: [] for side in sides}}
    for r in range(args.rounds):
        rows["floor"].append(bench.floor(blend, FRAMES))
        for side in ("before", "after") if r % 2 == 0 else ("after", "before"):
            rows[side].append(run(side))
    engine.BlenderRig = after_rig.BlenderRig
    floor = statistics.median(rows["floor"])
    print(f"Blender {bpy.app.version_string}, {args.rounds} rounds; floor (250 frame_set) {floor:.3f} s")
    keys = ("process", "evaluate", "first_frame_set", "frame_sets", "fixed", "simulate", "apply_cpu")
    medians = {side: {k: statistics.median(x[k] for x in rows[side]) for k in keys} for side in sides}
    for side, m in medians.items():
        print(f"{side:6s} process {m['process']:.3f} ({m['process'] / floor:.3f}x the floor)  evaluate "
              f"{m['evaluate']:.3f} = first frame_set {m['first_frame_set'] * 1e3:.1f} ms + {rows[side][0]['evaluated_frames'] - 1}"
              f" more {m['frame_sets']:.3f} s + the rest {m['fixed'] * 1e3:.1f} ms;  simulate {m['simulate']:.3f};  "
              f"the whole apply's CPU {m['apply_cpu']:.3f} s")
    a, b = (written_keys(args.work / f"{side}-default.blend") for side in sides)
    same = a.keys() == b.keys() and all(all(np.array_equal(x, y) for x, y in zip(a[k], b[k])) for k in a)
    print(f"keys written before and after bit-identical: {same} ({len(a)} F-Curves)")
    if args.json:
        args.json.write_text(json.dumps({"blender": bpy.app.version_string, "floor": rows["floor"], "rounds": {
            side: rows[side] for side in sides}, "medians": medians, "bit_identical": same}, indent=1))
    sys.stdout.flush()
    os._exit(0)  # Blender may crash or hang at interpreter exit after rigify


if __name__ == "__main__":
    main()
