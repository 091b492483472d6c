"""What previews cost (issue 25): ``overlap preview`` on processed shots, the still alone and with the MP4.

    python bench/preview.py                  # writes bench/preview-<blender>.json and bench/preview.md, prints rows
    python bench/preview.py --quick          # smoke run: the 5-bone chain's 128 frames only, one size

Shots: the paper's 5-bone chain playing Fingers (250 frames, msd hair: a skeleton-only rig, so the movie draws its
bones) and the glTF Fox with dynamics on its tail (29 frames, a deformed mesh). Each is applied once, then
``overlap preview`` runs as a user runs it (a subprocess) with ``--frames 0`` (the trail still alone), then with
the MP4 at the default frame cap and at two sizes. Per run: the wall time of the command, the CPU time of the
process (user + system), and the report's ``timings_s.preview``. The machine is shared (2 cores): wall times
swing with the load, which is recorded beside them; CPU time less.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "examples"))

SHOTS = {
    "chain5 Fingers, 250 frames": ("chain5", {"armature": "Rig", "action": "Fingers", "frame_range": [1, 250],
                                               "chains": {"chain": {"root": "chain.000"}},
                                               "pipeline": [{"pass": "msd", "preset": "hair"}]}),
    "Fox tail dynamics, 29 frames": ("fox", {"armature": "root", "action": "Run",
                                             "chains": {"tail": {"root": "b_Tail01_012"}},
                                             "pipeline": [{"pass": "dynamics", "preset": "tail", "cyclic": True}]}),
}
QUICK = {"chain5 HeadTurn, 128 frames": ("chain5", {"armature": "Rig", "action": "HeadTurn",
                                                    "chains": {"neck": {"root": "chain.000"}},
                                                    "pipeline": [{"pass": "offset", "preset": "linear"}]})}
RUNS = [("trail still only", ["--frames", "0"]), ("MP4 480x270 (default)", []), ("MP4 640x360", ["--size", "640x360"])]


def _overlap(*args) -> tuple[float, float, dict | None]:
    """Wall and CPU seconds of ``python -m overlap_cli ARGS``, and its JSON output."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "overlap_cli", *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"overlap {' '.join(map(str, args))} failed:\n{done.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, json.loads(done.stdout) if "--json" in args else None


def _build(kind: str, folder: Path) -> Path:
    code = ("import os, sys; sys.path.insert(0, sys.argv[1]); import scenes; from pathlib import Path; "
            f"scenes.{'build_chain5' if kind == 'chain5' else 'build_fox_untailed'}(Path(sys.argv[2])); "
            "sys.stdout.flush(); os._exit(0)")
    path = folder / f"{kind}.blend"
    subprocess.run([sys.executable, "-c", code, str(ROOT / "examples"), str(path)], check=True, capture_output=True)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--results", type=Path, default=ROOT / "bench")
    args = parser.parse_args()
    import yaml

    shots, runs = (QUICK, RUNS[:2]) if args.quick else (SHOTS, RUNS)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        built = {}
        for name, (kind, config) in shots.items():
            if kind not in built:
                built[kind] = _build(kind, tmp)
            path = tmp / f"{kind}-{len(rows)}.yaml"
            path.write_text(yaml.safe_dump({"version": 1, "input": str(built[kind]),
                                            "output": str(tmp / f"{path.stem}.out.blend"),
                                            "report": str(tmp / f"{path.stem}.json"), **config}))
            _overlap("apply", path, "-q")
            for label, extra in runs:
                load = os.getloadavg()[0]
                wall, cpu, out = _overlap("preview", tmp / f"{path.stem}.out.blend", "-o", tmp / "prev", "--json",
                                          *extra)
                (entry,) = out["previews"]
                first, last = entry["frame_range"]
                rows.append({"shot": name, "run": label, "frames": last - first + 1, "wall_s": round(wall, 2),
                             "cpu_s": round(cpu, 2), "preview_s": round(out["timings_s"]["preview"], 2),
                             "load_average": round(load, 2)})
                print(json.dumps(rows[-1]))
    import bpy  # noqa: F401  (the version below; imported last: the runs above are subprocesses)

    blender = ".".join(map(str, bpy.app.version))
    result = {"schema": "overlap.bench/1", "bench": "preview", "blender": blender, "python": platform.python_version(),
              "cpu_count": os.cpu_count(), "quick": args.quick, "rows": rows}
    args.results.mkdir(parents=True, exist_ok=True)
    (args.results / f"preview-{blender}.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = [f"# Preview cost (bench/preview.py, Blender {blender}, {os.cpu_count()} shared cores)", "",
             "| shot | run | frames | wall s | CPU s | timings_s.preview | load average |", "|---|---|---|---|---|---|---|"]
    lines += [f"| {r['shot']} | {r['run']} | {r['frames']} | {r['wall_s']} | {r['cpu_s']} | {r['preview_s']} | "
              f"{r['load_average']} |" for r in rows]
    (args.results / "preview.md").write_text("\n".join(lines) + "\n")
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
