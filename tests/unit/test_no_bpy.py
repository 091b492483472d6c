"""The maths never needs Blender: every pure module imports with bpy blocked (STYLE habit 1)."""

import subprocess
import sys

from helpers import BLOCK_BPY

PURE = ["overlap_cli.errors", "overlap_cli.curves", "overlap_cli.config", "overlap_cli.chains",
        "overlap_cli.pipeline", "overlap_cli.metrics", "overlap_cli.report", "overlap_cli.files", "overlap_cli.stdio", "overlap_cli.paths", "overlap_cli.batch",
        "overlap_cli.passes.offset", "overlap_cli.passes.overshoot", "overlap_cli.passes.msd",
        "overlap_cli.passes.solvers", "overlap_cli.passes.sparse", "overlap_cli.cli",
        "overlap_cli.shard", "overlap_cli.junit", "overlap_cli.schemas"]


def test_pure_modules_import_without_bpy():
    code = BLOCK_BPY + (
        f"for m in {PURE!r}:\n"
        "    __import__(m)\n"
        "assert 'bpy' not in sys.modules\n"
        "print('ok')\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"
