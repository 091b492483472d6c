"""``overlap fit`` speed (issue 26): a 3-parameter msd fit (k, m, d) on the paper's fingers scene, target < 10 s.

    python bench/fit.py                  # writes bench/fit.json; the figure goes in bench/README.md "Fitting"
    python bench/fit.py --runs 1 --results /tmp/f     # smoke run

The scene is examples/scenes.py's chain5 playing ``Fingers`` (5 bones, 250 frames, reference ``Fingers_ref``),
built once; the config is examples/paper/fingers_msd_hair.yaml as it is (msd hair). Each run is the real command,
``python -m overlap_cli fit CONFIG --reference-action Fingers_ref --params k,m,d --report R`` in a fresh process,
timed from outside (wall clock: Python and bpy start-up, loading, sampling, the search, Blender's verification),
with the report's split (``timings_s``) and result beside it. The search's defaults: 4 starts, 2000 evaluations,
60 s budget. The target is met when the median run is under it (the machine's load average is recorded: the
bench machine's 2 cores are shared).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TARGET_S = 10.0


def build(folder: Path) -> Path:
    """The chain5 scene and its Fingers copy in ``folder`` (in a fresh Python: bpy's open file stays its own)."""
    code = ("import os, sys; sys.path.insert(0, sys.argv[1]); import scenes; from pathlib import Path; "
            "scenes.played_copies(scenes.build_chain5(Path(sys.argv[2]) / 'chain5.blend'), Path(sys.argv[2])); "
            "sys.stdout.flush(); os._exit(0)")
    subprocess.run([sys.executable, "-c", code, str(ROOT / "examples"), str(folder)], check=True,
                   capture_output=True, text=True, timeout=600)
    return folder / "chain5_fingers.blend"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--results", type=Path, default=ROOT / "bench")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="overlap-fit-bench-"))
    try:
        (work / "data").mkdir()
        build(work / "data")
        (work / "paper").mkdir()
        config = work / "paper" / "fingers_msd_hair.yaml"
        shutil.copy(ROOT / "examples" / "paper" / "fingers_msd_hair.yaml", config)
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
        runs = []
        for i in range(args.runs):
            report_path = work / f"fit{i}.json"
            began = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", "overlap_cli", "fit", str(config), "--reference-action",
                                   "Fingers_ref", "--params", "k,m,d", "--report", str(report_path)],
                                  capture_output=True, text=True, env=env, timeout=600)
            wall = time.perf_counter() - began
            if done.returncode != 0:
                sys.exit(done.stderr)
            report = json.loads(report_path.read_text())
            runs.append({"wall_s": wall, "timings_s": report["timings_s"], "search_s": report["search_s"],
                         "evaluations": report["evaluations"], "converged": report["converged"],
                         "msdeval_start": report["msdeval_start"], "msdeval": report["msdeval"],
                         "params": {p["param"]: p["value"] for p in report["params"]}})
            print(f"run {i}: {wall:.2f} s wall, search {report['search_s']:.2f} s, {report['evaluations']} "
                  f"evaluations, MSDeval {report['msdeval_start']:.4g} -> {report['msdeval']:.4g}", flush=True)
        walls = [r["wall_s"] for r in runs]
        summary = {"target_s": TARGET_S, "median_wall_s": statistics.median(walls), "max_wall_s": max(walls),
                   "median_search_s": statistics.median(r["search_s"] for r in runs),
                   "met": statistics.median(walls) < TARGET_S, "python": sys.version.split()[0],
                   "load_average": os.getloadavg(),
                   "blender": _blender_version(env), "cpus": os.cpu_count(), "runs": runs}
        args.results.mkdir(parents=True, exist_ok=True)
        (args.results / "fit.json").write_text(json.dumps(summary, indent=2) + "\n")
        print(f"median {summary['median_wall_s']:.2f} s, max {summary['max_wall_s']:.2f} s (target < {TARGET_S} s): "
              f"{'met' if summary['met'] else 'missed'}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _blender_version(env) -> str:
    code = "import bpy, os, sys; print(bpy.app.version_string); sys.stdout.flush(); os._exit(0)"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env).stdout.strip()


if __name__ == "__main__":
    main()
