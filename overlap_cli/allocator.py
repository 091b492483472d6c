"""How a batch process keeps memory it frees: for reuse, not back to the system (glibc only; elsewhere nothing).

A whole rig's arrays are megabytes each (558 channels x 250 frames of float64 is
1.1 MB), made and dropped several times per file. glibc's malloc serves such sizes
with fresh pages (mmap, or heap growth after it trimmed the top), and the kernel then
faults in every 4 kB page on first touch, over a thousand times per whole-rig msd run
(bench/README.md, "Figures behind the code"). Kept, the pages are reused without a fault.

For processes that run overlap's jobs and exit (the CLI, batch workers, the
benchmark), not a Blender session: there memory would stay with Blender.
"""

from __future__ import annotations

import os
import sys

# mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3
MMAP_THRESHOLD = 32 << 20  # glibc's upper limit: blocks below it come from the heap
TRIM_THRESHOLD = 1 << 30  # never give the heap's top back in practice
TOP_PAD = 64 << 20  # grow the heap in large steps (address space only: pages come when touched)

_applied: bool | None = None


def keep_freed_memory() -> bool:
    """Have malloc keep freed blocks of any size below 32 MB for reuse; idempotent. True when in effect."""
    global _applied
    if _applied is None:
        _applied = False
        if sys.platform == "linux" and _glibc():
            import ctypes

            libc = ctypes.CDLL(None)
            _applied = all(libc.mallopt(param, value) == 1 for param, value in (
                (_M_MMAP_THRESHOLD, MMAP_THRESHOLD), (_M_TRIM_THRESHOLD, TRIM_THRESHOLD), (_M_TOP_PAD, TOP_PAD)))
    return _applied


def _glibc() -> bool:
    try:
        return os.confstr("CS_GNU_LIBC_VERSION").startswith("glibc")
    except (ValueError, OSError):  # not glibc (musl has no such name)
        return False
