"""Batch throughput: files per second for --jobs 1 and --jobs 2, against one process per file.

    python bench/batch_throughput.py [--files 40] [--runs 3]

Writes bench/batch_results.json and prints a markdown table. Medians of --runs
runs; all variants measured in the same run on the same files (the machine is shared).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONFIG = """\
version: 1
armature: Rig
action: HeadTurn
chains: {neck: {root: chain.000}}
pipeline:
  - {pass: offset, preset: linear}
  - {pass: overshoot, preset: hard}
"""


def overlap(*args) -> float:
    started = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", "overlap_cli", *map(str, args)], capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(f"overlap failed: {result.stderr}")
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--files", type=int, default=40)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "batch_results.json")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        subprocess.run([sys.executable, str(ROOT / "examples" / "build_scenes.py"), "--out", str(tmp)], check=True,
                       capture_output=True)
        shots = []
        for i in range(args.files):
            shots.append(tmp / f"sh{i:03d}.blend")
            shutil.copy(tmp / "chain5.blend", shots[-1])
        config = tmp / "batch.yaml"
        config.write_text(CONFIG)
        out = tmp / "out"
        out.mkdir()
        variants = {
            "jobs 1": lambda: overlap("apply", config, *shots, "--output-dir", out, "--jobs", 1, "-q"),
            "jobs 2": lambda: overlap("apply", config, *shots, "--output-dir", out, "--jobs", 2, "-q"),
            "one process per file": lambda: sum(
                overlap("apply", config, "-i", s, "-o", out / f"{s.stem}.single.blend", "-q") for s in shots),
        }
        times = {name: [] for name in variants}
        for _ in range(args.runs):
            for name, run in variants.items():  # interleaved so load spikes hit every variant alike
                times[name].append(run())
    rows = {name: {"median_s": statistics.median(t), "files_per_s": args.files / statistics.median(t), "runs_s": t}
            for name, t in times.items()}
    base = rows["one process per file"]["median_s"]
    for row in rows.values():
        row["speedup_vs_one_process_per_file"] = base / row["median_s"]
    result = {"files": args.files, "runs": args.runs, "cores": os.cpu_count(), "python": platform.python_version(),
              "variants": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"| variant ({args.files} files, median of {args.runs}) | wall s | files/s | x vs one process per file |")
    print("|---|---|---|---|")
    for name, row in rows.items():
        print(f"| {name} | {row['median_s']:.2f} | {row['files_per_s']:.1f} | {row['speedup_vs_one_process_per_file']:.1f} |")


if __name__ == "__main__":
    main()
