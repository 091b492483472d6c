"""What swept collision costs against the spec's push, with and without its broad phase, in one process.

    python bench/swept_cost.py [--rounds 7] [--work /tmp/overlap-swept-cost] [--shots TEXT]

Shots: tests/blender/test_dynamics_fast_motion.py's spin and jump (a tail on the floor, a sphere and a capsule
on the spinning body; 49 frames, 60 Hz steps), the same with its colliders 3 m away (nothing near), the same at
96 Hz (a step at every quarter frame, each evaluated: the test's ``QUARTERS``, where most steps between frames
play the curves), and tests/blender/test_dynamics.py's conformance tail (a hips sphere, 60 fps); ``--shots``
runs those whose name holds TEXT. Each round runs ``overlap apply`` on each shot with ``collision: vrm``,
``swept`` with the broad phase, ``swept`` with every collider swept at every step (``simulate(broad_phase=False)``),
``swept`` keying every step between frames that plays past the skin (``subframe_tolerance: 0``), and the same with
the auto handles' smoothing solved as a dense matrix by ``np.linalg.solve`` (``play._tridiagonal`` as it was before
its O(n) solve), in turn (the order rotating); prints the medians of the pass's ``simulate`` time (the spring,
the frames' collision and key building) and of ``simulate()`` alone on the shot's inputs, the keys each pass put
between whole frames (``subframe_keys``), and whether the keys the two swept runs with and without the broad phase
wrote (every F-Curve's points and handles) are bit-identical.
"""

from __future__ import annotations

import argparse
import functools
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "examples"), str(ROOT / "bench"), str(ROOT / "tests" / "blender"), str(ROOT / "tests")]

import bpy  # noqa: E402
import scenes  # noqa: E402
import test_dynamics as conformance  # noqa: E402
import test_dynamics_fast_motion as fast  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402
from dynamics_overhead import written_keys  # noqa: E402

from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli import play  # noqa: E402
from overlap_cli.passes import dynamics  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

SIDES = ("vrm", "swept", "swept, no broad phase", "swept, subframe_tolerance 0", "swept, tolerance 0, dense solve")
SPRING_REPEATS = 9


def dense_tridiagonal(a, b, c, d, cyclic: bool):
    """``play._tridiagonal`` as a dense matrix solved by numpy (what it was before its O(n) solve)."""
    n = len(b)
    m = np.zeros((n, n))
    for i in range(n):
        m[i, i] += b[i]
        if i > 0 or cyclic:
            m[i, (i - 1) % n] += a[i]
        if i < n - 1 or cyclic:
            m[i, (i + 1) % n] += c[i]
    try:
        return np.linalg.solve(m, d)
    except np.linalg.LinAlgError:
        return None


def shots(work: Path) -> dict[str, dict]:
    """Each shot's config (without ``collision``) by name."""
    spin = fast.build_spin_and_jump(work / "spin.blend")
    tail = scenes.build_swing_tail(work / "tail60.blend", 60)
    far = {name: {**shape, **{end: [*shape[end][:2], shape[end][2] + (-3.0 if name == "floor" else 3.0)]
                              for end in ("offset", "tail") if end in shape}}
           for name, shape in fast.SHAPES.items()}  # 3 m above the body, on its spin's axis; the floor 3 m down
    out = {}
    for name, blend, chain, shapes, params in (
            ("spin and jump", spin, fast.TAIL, fast.SHAPES, fast.PARAMS),
            ("spin and jump, colliders 3 m away", spin, fast.TAIL, far, fast.PARAMS),
            ("spin and jump, 96 Hz steps", spin, fast.TAIL, fast.SHAPES, fast.QUARTERS),
            ("conformance tail, 60 fps", tail, scenes.TAIL4, {"hips": conformance.SPHERE}, conformance.PARAMS)):
        out[name] = {"input": str(blend), "chains": {"tail": chain},
                     "colliders": {group: [shape] for group, shape in shapes.items()},
                     "pipeline": [{"pass": "dynamics", **params, "colliders": list(shapes)}]}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--work", type=Path, default=Path("/tmp/overlap-swept-cost"))
    parser.add_argument("--shots", default="", help="run the shots whose name holds this")
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    simulate = dynamics.simulate
    functions = {side: simulate for side in SIDES}
    functions["swept, no broad phase"] = functools.partial(simulate, broad_phase=False)
    configs, captured, keyed = {}, {}, {}
    chosen = {name: config for name, config in shots(args.work).items() if args.shots in name}
    for s, (name, config) in enumerate(chosen.items()):
        for side in SIDES:
            path = args.work / f"{s}-{side.replace(', ', '-').replace(' ', '_')}.yaml"
            out = path.with_suffix(".blend")
            step = {**config["pipeline"][0], "collision": "vrm" if side == "vrm" else "swept"}
            if "tolerance 0" in side:
                step["subframe_tolerance"] = 0.0
            path.write_text(yaml.safe_dump({**config, "output": str(out), "pipeline": [step]}))
            configs[(name, side)] = path

    def run(name: str, side: str) -> float:
        def capturing(*call, **options):
            captured[(name, side)] = call, options
            return functions[side](*call, **options)

        dynamics.simulate = capturing  # (run_pass calls the module's)
        solve = play._tridiagonal
        if "dense" in side:
            play._tridiagonal = dense_tridiagonal
        try:
            cfg = load_config(configs[(name, side)])
            report = apply(cfg, Paths(cfg.input, cfg.output, None))
        finally:
            dynamics.simulate, play._tridiagonal = simulate, solve
        keyed[(name, side)] = report["passes"][0]["chains"]["tail"]["subframe_keys"]
        return report["passes"][0]["timings_s"]["simulate"]

    names = list(dict.fromkeys(name for name, _ in configs))
    for name in names:  # warm-up
        for side in SIDES:
            run(name, side)
    rows = {key: [] for key in configs}
    for r in range(args.rounds):
        for name in names:
            order = SIDES[r % len(SIDES):] + SIDES[:r % len(SIDES)]
            for side in order:
                rows[(name, side)].append(run(name, side))
    print(f"Blender {bpy.app.version_string}, numpy {dynamics.np.__version__}, {args.rounds} rounds (medians, s)")
    for name in names:
        alone = {}
        for side in SIDES:  # simulate() alone, on the shot's own inputs, interleaved
            alone[side] = []
        for _ in range(SPRING_REPEATS):
            for side in SIDES:
                call, options = captured[(name, side)]
                began = time.perf_counter()
                functions[side](*call, **options)
                alone[side].append(time.perf_counter() - began)
        pass_s = {side: statistics.median(rows[(name, side)]) for side in SIDES}
        alone_s = {side: statistics.median(alone[side]) for side in SIDES}
        print(f"{name}:")
        for side in SIDES:
            print(f"  {side:32s} pass simulate {pass_s[side]:.4f} ({pass_s[side] / pass_s['vrm']:.2f}x vrm)  "
                  f"simulate() {alone_s[side]:.4f} ({alone_s[side] / alone_s['vrm']:.2f}x vrm)")
        a, b = (written_keys(configs[(name, side)].with_suffix(".blend")) for side in SIDES[1:3])
        same = a.keys() == b.keys() and all(all(dynamics.np.array_equal(x, y) for x, y in zip(a[k], b[k])) for k in a)
        print(f"  keys between whole frames (subframe_keys): {[keyed[(name, side)] for side in SIDES]}")
        print(f"  swept keys with and without the broad phase bit-identical: {same} ({len(a)} F-Curves)")
    sys.stdout.flush()
    os._exit(0)  # (as the other benches: Blender may hang at interpreter exit)


if __name__ == "__main__":
    main()
