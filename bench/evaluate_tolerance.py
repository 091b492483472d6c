"""Dynamics ``evaluate_tolerance`` against cost and accuracy (issue 23 item 2): can a looser default tolerance reach
the 1.3x floor target without leaving 0.5 mm RMS / 1 mm max of exact evaluation?

    python bench/evaluate_tolerance.py [--rounds 5] [--frames 250] [--work DIR]

One process (the rigify file is built in a child process first, as bench/dynamics.py does). Rows: ``evaluate:
adaptive`` at each of ``TOLERANCES``, ``evaluate: frames``, against ``evaluate: steps`` (exact: Blender at every
step).

- *rigify*: bench/dynamics.py's rigify shot (six unkeyed 4-bone strands, 250 frames at 24 fps, its spring
  parameters). Rounds alternate the bare ``frame_set`` floor and every row (every other round the rows in reverse
  order); cost is the median of ``timings_s.process`` over the floor's median, same run.
- *small shots*: tests/blender/test_adaptive_evaluation.py's (still, steady, kinked, stepped, spin, paddle: the
  fast collider), its parameters; evaluations and accuracy only (their floor is about a millisecond: a ratio to
  it measures fixed costs, not evaluations).

Accuracy, per row against ``evaluate: steps``: every chain joint's tail (world, m) at every simulated step (what
``passes.dynamics.simulate`` returned, recorded), and at every whole frame as Blender plays the saved outputs;
RMS and max of the distances. Prints a markdown table; ``--json FILE`` keeps the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "bench"), str(ROOT / "tests" / "blender"), str(ROOT / "tests"), str(ROOT / "examples")]

import bpy  # noqa: E402
import dynamics as bench  # noqa: E402  (bench/dynamics.py)
import numpy as np  # noqa: E402
import rigify_scene  # noqa: E402
import test_adaptive_evaluation as small  # noqa: E402
import yaml  # noqa: E402

from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.passes import dynamics  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

TOLERANCES = (1e-3, 2e-3, 3e-3, 5e-3, 1e-2)
ROWS: dict[str, dict] = {}  # row name -> the pass's options (``rows``)
SIMULATED: dict = {}  # the last simulate() call's tails (S, C, N, 3)
_real_simulate = dynamics.simulate


def rows(tolerances) -> dict[str, dict]:
    """Exact evaluation first (the reference), then adaptive at each tolerance (m), then whole frames only."""
    return {"steps": {"evaluate": "steps"}, **{f"adaptive {t:g}": {"evaluate_tolerance": t} for t in tolerances},
            "frames": {"evaluate": "frames"}}


def _recording(*args, **options):
    result = _real_simulate(*args, **options)
    SIMULATED["tail"] = result.tail
    return result


def run(config: Path) -> tuple[dict, np.ndarray]:
    """(the dynamics pass's report with the process time, the simulated tails (S, C, N, 3))."""
    cfg = load_config(config)
    report = apply(cfg, Paths(cfg.input, cfg.output, None))
    out = dict(report["passes"][0])
    out["process"] = report["timings_s"]["process"]
    return out, np.array(SIMULATED["tail"])


def distance(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    d = np.linalg.norm(a - b, axis=-1)
    return float(np.sqrt(np.mean(d**2))), float(d.max())


def rigify(work: Path, frames: int, rounds: int) -> dict:
    chains = bench.build_shots(work, frames, None)["rigify"]
    blend, span = work / "rigify_strands.blend", (1, frames)
    params = {"stiffness": 0.5, "drag": 0.1, "gravity": 0.3}  # bench/dynamics.py's
    configs = bench.write_configs(work, "rigify", blend, chains, span, params,
                                  {name: extra for name, extra in ROWS.items()})
    first = {name: run(configs[name]) for name in ROWS}  # warm-up, and the simulated tails (deterministic)
    times: dict[str, list] = {"floor": [], **{name: [] for name in ROWS}}
    for k in range(rounds):  # every other round in reverse order: no row always runs after the same one
        times["floor"].append(bench.floor(blend, span))
        for name in list(ROWS)[::-1 if k % 2 else 1]:
            times[name].append(run(configs[name])[0]["process"])
    floor_s = statistics.median(times["floor"])
    bones = [b for c in chains.values() for b in c]
    exact_played = bench.played_tails(work / "rigify-steps.blend", rigify_scene.RIG, bones, span)
    out = {"floor_s": floor_s, "rounds": rounds, "times_s": times, "rows": {}}
    for name in ROWS:
        report, tails = first[name]
        played = bench.played_tails(work / f"rigify-{name}.blend", rigify_scene.RIG, bones, span)
        out["rows"][name] = {
            "evaluations": report["timings_s"]["evaluated_frames"],
            "subframes": report["timings_s"].get("evaluated_subframes", 0),
            "process_s": statistics.median(times[name]), "x_floor": statistics.median(times[name]) / floor_s,
            "estimate_m": max(c.get("interpolation_error_m", 0.0) for c in report["chains"].values()),
            "steps_rms_max_m": distance(tails, first["steps"][1]),
            "played_rms_max_m": distance(played, exact_played)}
    return out


def small_shots(work: Path) -> dict:
    out = {}
    for shot, (channels, interpolation) in small.SHOTS.items():
        blend = small.build(work / f"{shot}.blend", channels, interpolation)
        rows = {}
        for name, extra in ROWS.items():
            result = work / f"{shot}-{name.replace(' ', '-')}.blend"
            config = result.with_suffix(".yaml")
            config.write_text(yaml.safe_dump({
                "input": str(blend), "output": str(result), "frame_range": list(small.FRAMES),
                "chains": {"tail": small.TAIL}, "colliders": {"paddle": [small.SPHERE]},
                "pipeline": [{"pass": "dynamics", **small.PARAMS, "evaluate": "adaptive",
                              "colliders": ["paddle"] if shot == "paddle" else [], **extra}]}))
            report, tails = run(config)
            rows[name] = {"report": report, "tails": tails, "played": small.played(result)}
        exact = rows["steps"]
        out[shot] = {name: {"evaluations": r["report"]["timings_s"]["evaluated_frames"],
                            "subframes": r["report"]["timings_s"].get("evaluated_subframes", 0),
                            "estimate_m": r["report"]["chains"]["tail"].get("interpolation_error_m", 0.0),
                            "steps_rms_max_m": distance(r["tails"], exact["tails"]),
                            "played_rms_max_m": distance(r["played"], exact["played"])}
                     for name, r in rows.items()}
    return out


def mm(pair) -> str:
    return f"{pair[0] * 1e3:.3f} / {pair[1] * 1e3:.3f}"


def markdown(results: dict) -> str:
    r = results["rigify"]
    lines = [f"Blender {results['blender']}; rigify {results['frames']} frames, medians of {r['rounds']} interleaved "
             f"rounds, floor {r['floor_s']:.3f} s", "",
             "| row | rigify: evaluations (between frames) | rigify: cost / floor | rigify: estimate (mm) | rigify: "
             "tails vs steps, every step, RMS / max (mm) | as played | "
             + " | ".join(f"{shot}: evaluations, every step RMS / max (mm), as played max" for shot in results["small"])
             + " |", "|---" * (6 + len(results["small"])) + "|"]
    for name in ROWS:
        x = r["rows"][name]
        cells = [name, f"{x['evaluations']} ({x['subframes']})", f"{x['x_floor']:.2f}x", f"{x['estimate_m'] * 1e3:.2f}",
                 mm(x["steps_rms_max_m"]), mm(x["played_rms_max_m"])]
        for rows in results["small"].values():
            s = rows[name]
            cells.append(f"{s['evaluations']} ({s['subframes']}), {mm(s['steps_rms_max_m'])}, "
                         f"{s['played_rms_max_m'][1] * 1e3:.3f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--frames", type=int, default=250)
    parser.add_argument("--work", type=Path)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--tolerances", type=lambda s: [float(x) for x in s.split(",")], default=list(TOLERANCES),
                        help="comma-separated, metres")
    args = parser.parse_args()
    ROWS.update(rows(args.tolerances))
    work = args.work or Path(tempfile.mkdtemp(prefix="overlap-tolerance-"))
    work.mkdir(parents=True, exist_ok=True)
    dynamics.simulate = _recording
    results = {"blender": bpy.app.version_string, "frames": args.frames,
               "rigify": rigify(work, args.frames, args.rounds), "small": small_shots(work)}
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n")
    print(markdown(results))
    sys.stdout.flush()
    os._exit(0)  # (as the other benches: Blender may hang at interpreter exit)


if __name__ == "__main__":
    main()
