"""How many keys the swept pass puts between whole frames, and how deep the tail then plays there, by
``subframe_tolerance``, on tests/blender/test_dynamics_fast_motion.py's spin and jump with a step at every quarter
frame (its ``QUARTERS``: step_hz 96 on 24 fps, every step evaluated).

    python bench/subframe_tolerance.py [--work /tmp/overlap-subframe-tolerance] [--rounds 3]

Prints per tolerance the report's ``subframe_keys`` and ``max_penetration_played_subframes_m``, the deepest the
tail is inside a collider (grown by the joint radius) as Blender plays the saved file at the quarter frames
(``played_between``: mathutils, no overlap code), and the median of the pass's ``simulate`` time.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "examples"), str(ROOT / "tests" / "blender"), str(ROOT / "tests")]

import bpy  # noqa: E402
import test_dynamics_fast_motion as fast  # noqa: E402
import yaml  # noqa: E402

from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

TOLERANCES = (0.0, 1e-5, 1e-4, 1e-3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--work", type=Path, default=Path("/tmp/overlap-subframe-tolerance"))
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    blend = fast.build_spin_and_jump(args.work / "spin.blend")
    print(f"Blender {bpy.app.version_string}; spin and jump, step_hz 96")
    print("| subframe_tolerance (m) | subframe_keys | max_penetration_played_subframes_m | Blender at quarter frames: "
          "deepest (m) | pass simulate (s) |")
    for tolerance in TOLERANCES:
        out = args.work / f"tolerance-{tolerance:g}.blend"
        config = {"input": str(blend), "output": str(out), "chains": {"tail": fast.TAIL},
                  "colliders": {name: [shape] for name, shape in fast.SHAPES.items()},
                  "pipeline": [{"pass": "dynamics", **fast.QUARTERS, "colliders": list(fast.SHAPES),
                                "subframe_tolerance": tolerance}]}
        path = out.with_suffix(".yaml")
        path.write_text(yaml.safe_dump(config))
        seconds = []
        for _ in range(args.rounds):
            cfg = load_config(path)
            report = apply(cfg, Paths(cfg.input, cfg.output, None))["passes"][0]
            seconds.append(report["timings_s"]["simulate"])
        stats = report["chains"]["tail"]
        deepest = max(fast.played_between(out, 4)["depth"].values())
        print(f"| {tolerance:g} | {stats['subframe_keys']} | {stats['max_penetration_played_subframes_m']:.3g} | "
              f"{deepest:.3g} | {statistics.median(seconds):.3f} |")
    sys.stdout.flush()
    os._exit(0)  # (as the other benches: Blender may hang at interpreter exit)


if __name__ == "__main__":
    main()
