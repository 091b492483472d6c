"""Instructions one ``process_open_file`` takes, counted by callgrind: a measure this shared machine cannot blur.

    python bench/instructions.py msd offset fast     # the whole-rig runs of the last `bench/run.py`
    python bench/instructions.py msd --function overlap_cli.engine:write_back   # one stage of it

Wall time here swings up to 2x within minutes; instruction counts repeat to 4 digits
(with ``PYTHONHASHSEED=0``, which this sets). Each count is the main thread's, in the
second of two runs on a freshly opened file (the first one warms caches and imports).
``fast`` counts the FAST-insert add-on loop (``bench/baselines.py``) on the chains of
the msd run (its first run is overlap's msd, which finds those chains). ``--function module:name`` counts that function's calls instead, summed:
the name where the caller looks it up (``overlap_cli.engine:read_curve``), or a method
(``overlap_cli.curves:Curve.with_keys``); two functions where one calls the other
cannot both be counted (the inner call restarts the count). ``PYTHONPATH=DIR`` counts
the overlap_cli in DIR instead (the child runs in a scratch folder, so this checkout
is not first on its path). Needs ``valgrind`` on PATH and the scene and configs
``bench/run.py`` leaves in ``bench/out/``.

How: the child process calls ``os.getppid()`` right before what is counted and
``os.getpgrp()`` right after; callgrind zeroes its counters at the first
(``--zero-before=getppid``) and writes a part at the second (``--dump-before=getpgrp``).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

CHILD = r'''
import functools, importlib, os, sys
from pathlib import Path
from overlap_cli import allocator
from overlap_cli.commands.apply import process_open_file
from overlap_cli.config import load_config
from overlap_cli.paths import Paths
from overlap_cli.report import new_report
from overlap_cli.stdio import captured_blender_output
import bpy

kind, config, blend, out, *functions = sys.argv[1:]
allocator.keep_freed_memory()  # as every overlap command runs (and the bench worker, for the baselines too)
counting = False
returned = []  # the counted functions in the order their calls returned: one callgrind part each
for spec in functions:
    module, path = spec.split(":")
    owner = importlib.import_module(module)
    *outer, name = path.split(".")  # a method: Class.name
    for attribute in outer:
        owner = getattr(owner, attribute)
    original = getattr(owner, name)
    static = isinstance(vars(owner).get(name), staticmethod)

    def counted(*args, _original=original, _spec=spec, **kwargs):
        if counting:
            os.getppid()
        try:
            return _original(*args, **kwargs)
        finally:
            if counting:
                os.getpgrp()
                returned.append(_spec)

    counted = functools.wraps(original)(counted)
    setattr(owner, name, staticmethod(counted) if static else counted)
cfg = load_config(Path(config))
chains = None
for run in range(2):
    with captured_blender_output():
        bpy.ops.wm.open_mainfile(filepath=blend)
    if kind == "fast":  # the FAST-insert add-on loop on the chains overlap resolved (bench/baselines.py)
        import baselines, worker
        if chains is None:
            report = new_report("apply", "instructions")
            process_open_file(cfg, Paths(Path(blend), Path(out), None), report)
            chains = {name: list(c["bones"]) for name, c in report["chains"].items()}
            frame_range = worker.frame_range_of(cfg, report)
            continue
        fcurves = worker.target_fcurves(cfg)[3]
    counting = run == 1
    if counting and not functions:
        os.getppid()
    if kind == "fast":
        baselines.run_naive(fcurves, chains, cfg.pipeline, frame_range, msd=baselines.msd_fast_insert)
    else:
        process_open_file(cfg, Paths(Path(blend), Path(out), None), new_report("apply", "instructions"))
    if counting and not functions:
        os.getpgrp()
Path("returned.txt").write_text("\n".join(returned))
os._exit(0)  # Blender may crash or hang at interpreter exit
'''


def count(python: str, kind: str, config: Path, blend: Path, functions: list[str]) -> dict[str, tuple[int, int]]:
    """Main-thread instructions of the counted run, or of each function in ``functions``:
    ``{name: (instructions, calls)}``."""
    with tempfile.TemporaryDirectory() as tmp:
        prefix = Path(tmp) / "cg"
        env = {**os.environ, "PYTHONHASHSEED": "0",
               "PYTHONPATH": os.pathsep.join(filter(None, [os.environ.get("PYTHONPATH"), str(HERE)]))}
        subprocess.run(["valgrind", "--tool=callgrind", "--collect-systime=no", "--separate-threads=yes",
                        "--zero-before=getppid", "--dump-before=getpgrp", f"--callgrind-out-file={prefix}",
                        python, "-c", CHILD, kind, str(config), str(blend), str(Path(tmp) / "out.blend"), *functions],
                       env=env, cwd=tmp, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        parts = sorted(Path(tmp).glob("cg.*-01"), key=lambda p: int(p.name.split(".")[1].split("-")[0]))
        counts = [int(re.search(r"^summary: (\d+)", p.read_text(), re.M).group(1)) for p in parts]
        whole = "baselines.run_naive (msd_fast_insert)" if kind == "fast" else "process_open_file"
        names = (Path(tmp) / "returned.txt").read_text().split("\n") if functions else [whole]
    out: dict[str, tuple[int, int]] = {}
    for name, instructions in zip(names, counts, strict=True):
        total, calls = out.get(name, (0, 0))
        out[name] = (total + instructions, calls + 1)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("kinds", nargs="+", choices=("msd", "offset", "fast"),
                        help="whole-rig runs to count (fast: the FAST-insert add-on loop on the msd run's chains)")
    parser.add_argument("--function", action="append", default=[], metavar="MODULE:NAME",
                        help="count this function's calls instead of the whole run, summed (repeatable; "
                             "the functions must not call each other)")
    parser.add_argument("--work", type=Path, default=HERE / "out", help="bench/run.py's work folder")
    args = parser.parse_args(argv)
    if shutil.which("valgrind") is None:
        parser.error("valgrind is not on PATH")
    from overlap_cli.blend import BLENDER_VERSION  # imports bpy: the version names bench/run.py's folders

    tag = BLENDER_VERSION.split()[0]
    blend = args.work / f"data-{tag}" / "rigify.blend"
    for kind in args.kinds:
        config = args.work / f"configs-{tag}" / f"whole_rig_{'msd' if kind == 'fast' else kind}.yaml"
        if not (blend.exists() and config.exists()):
            parser.error(f"{config} or {blend} is missing: run bench/run.py first")
        counted = count(sys.executable, kind, config, blend, args.function)
        print(f"whole_rig_{kind} (Blender {tag}), main-thread instructions:")
        for name, (instructions, calls) in counted.items():
            print(f"  {name}: {instructions / 1e6:.1f} M" + (f" in {calls} calls" if calls > 1 else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
