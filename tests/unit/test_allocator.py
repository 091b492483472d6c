"""``allocator.keep_freed_memory``: a freed block's pages are reused without page faults (each process fresh)."""

import os
import subprocess
import sys

import pytest

from overlap_cli.allocator import _glibc

pytestmark = pytest.mark.skipif(not (sys.platform == "linux" and _glibc()), reason="glibc's malloc only")

# A run's arrays (five of 2 MB alive at once) made and freed twice, as by two files in one process: the page
# faults of the second run are printed.
PROBE = """
import resource, sys
import numpy as np
if sys.argv[1] == "kept":
    from overlap_cli.allocator import keep_freed_memory
    assert keep_freed_memory()
for run in range(2):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    arrays = [np.ones(1 << 18) for _ in range(5)]
    del arrays
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    return int(out.stdout)


def test_a_freed_block_s_pages_are_reused_without_faults():
    pages = (10 << 20) // os.sysconf("SC_PAGE_SIZE")
    assert _faults("default") > pages // 2  # by default glibc gave the freed pages back
    assert _faults("kept") < pages // 20

