"""A long-lived Blender worker for batches: one job per line on stdin, one JSON result per line back.

A job's ``kind`` is ``apply`` (``jobs.apply``, a batch record back) or ``check`` (``checks.check_file``, its
check record back).

Started by ``batch.py`` as ``python -m overlap_cli.worker``. Results go to the
original stdout; everything else that would reach stdout (Blender's messages)
is sent to stderr, which the parent keeps in a log file. The worker ignores
SIGINT (the parent decides) and stops cleanly on SIGTERM: the temporary file of
the output being written is removed by ``save_blend``.

Fault injection, for the batch tests: ``OVERLAP_FAULT_CRASH=<name>`` makes the
worker abort, ``OVERLAP_FAULT_HANG=<name>`` hang, on the input whose file name is
exactly ``<name>`` (``sh001.blend``). Any other value, empty included, does nothing,
so a stray variable in a farm's environment cannot touch a production run.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
import traceback
from pathlib import Path


class Stop(BaseException):
    """SIGTERM from the parent."""


def _on_term(_signum, _frame):
    raise Stop()


def _inject_fault(path: str) -> None:
    """A real crash (or hang) of this worker on the file the test names exactly (see the module docstring)."""
    name = Path(path).name
    if os.environ.get("OVERLAP_FAULT_CRASH") == name:
        os.abort()
    if os.environ.get("OVERLAP_FAULT_HANG") == name:
        time.sleep(3600)


def main() -> None:
    protocol = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_term)
    from .allocator import keep_freed_memory

    keep_freed_memory()
    from . import jobs
    from .batch import failed_check, failed_result
    from .checks import check_file
    from .config import load_config
    from .errors import EXIT_BUG, OverlapError
    from .paths import Paths

    configs = {}
    try:
        for line in sys.stdin:
            job = json.loads(line)
            started = time.perf_counter()
            try:
                _inject_fault(job["input"])
                key = (job["config"], tuple(job["preset_dirs"]))
                if key not in configs:
                    configs[key] = load_config(Path(job["config"]), tuple(Path(p) for p in job["preset_dirs"]))
                if job["kind"] == "check":
                    result = {**check_file(configs[key], Path(job["input"])), "seconds": time.perf_counter() - started}
                else:
                    report = jobs.apply(configs[key],
                                        Paths(Path(job["input"]), Path(job["output"]), Path(job["report"])),
                                        discard_edits=job.get("discard_edits", False))
                    result = {"input": job["input"], "output": job["output"], "report": job["report"],
                              "status": "ok", "exit_code": 0, "error": None,
                              "keys_before": report["totals"]["keys_before"],
                              "keys_after": report["totals"]["keys_after"], "warnings": report["warnings"],
                              "seconds": time.perf_counter() - started}
            except Exception as exc:  # an OverlapError is the file's; anything else a bug (traceback in the log)
                code, message = (exc.exit_code, str(exc)) if isinstance(exc, OverlapError) else (
                    EXIT_BUG, f"internal error (a bug in overlap): {exc!r}")
                if not isinstance(exc, OverlapError):
                    traceback.print_exc()
                failed = failed_check if job["kind"] == "check" else failed_result
                result = failed(job, code, message, time.perf_counter() - started)
            protocol.write(json.dumps(result) + "\n")
    except Stop:
        pass
    protocol.flush()
    sys.stderr.flush()
    os._exit(0)  # never run Blender's exit handlers (they may crash or hang)


if __name__ == "__main__":
    main()
