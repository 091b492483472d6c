"""Instructions one ``process_open_file`` takes, counted by callgrind: a measure this shared machine cannot blur.

    python bench/instructions.py msd offset          # the whole-rig runs of the last `bench/run.py`
    python bench/instructions.py msd --function overlap_cli.jobs:_write_back   # one stage of it

Wall time here swings up to 2x within minutes; instruction counts repeat to 4 digits
(with ``PYTHONHASHSEED=0``, which this sets). Each count is the main thread's, in the
second of two runs on a freshly opened file (the first one warms caches and imports).
``--function module:name`` counts each call of that function instead (a stage called
once per run: nested ones split the outer one's count). ``PYTHONPATH=DIR`` counts the
overlap_cli in DIR instead (the child runs in a scratch folder, so this checkout is
not first on its path). Needs ``valgrind`` on PATH and the scene and configs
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
from overlap_cli import allocator, jobs
from overlap_cli.config import load_config
from overlap_cli.paths import Paths
from overlap_cli.report import new_report
from overlap_cli.stdio import captured_blender_output
import bpy

config, blend, out, *functions = sys.argv[1:]
allocator.keep_freed_memory()  # as every overlap command runs
counting = False
for spec in functions:
    module, name = spec.split(":")
    owner = importlib.import_module(module)
    original = getattr(owner, name)

    def counted(*args, _original=original, **kwargs):
        if counting:
            os.getppid()
        try:
            return _original(*args, **kwargs)
        finally:
            if counting:
                os.getpgrp()

    setattr(owner, name, functools.wraps(original)(counted))
cfg = load_config(Path(config))
for run in range(2):
    with captured_blender_output():
        bpy.ops.wm.open_mainfile(filepath=blend)
    counting = run == 1
    if counting and not functions:
        os.getppid()
    jobs.process_open_file(cfg, Paths(Path(blend), Path(out), None), new_report("apply", "instructions"))
    if counting and not functions:
        os.getpgrp()
os._exit(0)  # Blender may crash or hang at interpreter exit
'''


def count(python: str, config: Path, blend: Path, functions: list[str]) -> list[int]:
    """Main-thread instructions of each counted part, in order."""
    with tempfile.TemporaryDirectory() as tmp:
        prefix = Path(tmp) / "cg"
        env = {**os.environ, "PYTHONHASHSEED": "0"}
        subprocess.run(["valgrind", "--tool=callgrind", "--collect-systime=no", "--separate-threads=yes",
                        "--zero-before=getppid", "--dump-before=getpgrp", f"--callgrind-out-file={prefix}",
                        python, "-c", CHILD, str(config), str(blend), str(Path(tmp) / "out.blend"), *functions],
                       env=env, cwd=tmp, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        parts = sorted(Path(tmp).glob("cg.*-01"), key=lambda p: int(p.name.split(".")[1].split("-")[0]))
        return [int(re.search(r"^summary: (\d+)", p.read_text(), re.M).group(1)) for p in parts]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("kinds", nargs="+", choices=("msd", "offset"), help="whole-rig runs to count")
    parser.add_argument("--function", action="append", default=[], metavar="MODULE:NAME",
                        help="count each call of this function instead of the whole run (repeatable)")
    parser.add_argument("--work", type=Path, default=HERE / "out", help="bench/run.py's work folder")
    args = parser.parse_args(argv)
    if shutil.which("valgrind") is None:
        parser.error("valgrind is not on PATH")
    from overlap_cli.blend import BLENDER_VERSION  # imports bpy: the version names bench/run.py's folders

    tag = BLENDER_VERSION.split()[0]
    blend = args.work / f"data-{tag}" / "rigify.blend"
    for kind in args.kinds:
        config = args.work / f"configs-{tag}" / f"whole_rig_{kind}.yaml"
        if not (blend.exists() and config.exists()):
            parser.error(f"{config} or {blend} is missing: run bench/run.py first")
        parts = count(sys.executable, config, blend, args.function)
        print(f"whole_rig_{kind} (Blender {tag}), main-thread instructions:")
        if len(parts) == 1:
            print(f"  {args.function[0] if args.function else 'process_open_file'}: {parts[0] / 1e6:.1f} M")
        else:  # several functions or calls: each part ends where a counted call returns
            for i, instructions in enumerate(parts, 1):
                print(f"  part {i} (in the order the counted calls return): {instructions / 1e6:.1f} M")
    return 0


if __name__ == "__main__":
    sys.exit(main())
