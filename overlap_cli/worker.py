"""A long-lived Blender worker for batches: one job per line on stdin, one JSON result per line back.

A job's ``kind`` is ``apply`` (``commands.apply.apply``, a batch record back) or ``check``
(``commands.check.check_file``, its check record back).

Started by ``batch.py`` as ``python -m overlap_cli.worker``. Results go to the
original stdout, after a first ``{"ready": true}`` once bpy is imported;
everything else that would reach stdout (Blender's messages) is sent to stderr,
which the parent keeps in a log file. The worker ignores SIGINT (the parent
decides) and stops cleanly on SIGTERM: the temporary file of the output being
written is removed by ``save_blend``, a .blend and its report are written both
or neither (``commands.apply.apply``), and a job whose report was written when
the signal came still sends its ok record before the worker exits.

Fault injection, for the batch tests: ``OVERLAP_FAULT_CRASH=<name>`` makes the
worker abort, ``OVERLAP_FAULT_HANG=<name>`` hang, on the input whose file name is
exactly ``<name>`` (``sh001.blend``); ``OVERLAP_FAULT_HANG_AFTER=<name>`` hang once
that file's output and report are written, before its record is sent. Any other value, empty included, does nothing,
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


def _inject_fault(path: str, after: bool = False) -> None:
    """A real crash (or hang) of this worker on the file the test names exactly (see the module docstring)."""
    name = Path(path).name
    if after:
        if os.environ.get("OVERLAP_FAULT_HANG_AFTER") == name:
            time.sleep(3600)
        return
    if os.environ.get("OVERLAP_FAULT_CRASH") == name:
        os.abort()
    if os.environ.get("OVERLAP_FAULT_HANG") == name:
        time.sleep(3600)


def main() -> None:
    protocol = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_term)
    try:
        _serve(protocol)
    except Stop:
        pass
    protocol.flush()
    sys.stderr.flush()
    os._exit(0)  # never run Blender's exit handlers (they may crash or hang)


def _send(protocol, record: dict) -> None:
    """One line to the parent, whole: a SIGTERM meanwhile waits for the end of the line."""
    from .stdio import held_signals

    with held_signals():
        protocol.write(json.dumps(record) + "\n")
        protocol.flush()


def _identity(path: str) -> tuple[int, int] | None:
    """Which file is at ``path`` (device, inode): each write of a report is a new file renamed into place."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _finished_report(job: dict, before: tuple[int, int] | None) -> dict | None:
    """The report this job wrote, if it got that far (the report is written last, after the .blend)."""
    if job["kind"] != "apply" or _identity(job["report"]) in (None, before):
        return None
    try:
        with open(job["report"], encoding="utf-8") as handle:
            return json.load(handle)
    except (OSError, ValueError):
        return None


def _serve(protocol) -> None:
    from .allocator import keep_freed_memory

    keep_freed_memory()
    from .batch import failed_check, failed_result, ok_result
    from .commands.apply import apply
    from .commands.check import check_file
    from .config import load_config
    from .errors import EXIT_BUG, OverlapError
    from .paths import Paths
    from .preview import PreviewOptions

    _send(protocol, {"ready": True})  # bpy is imported: the parent's --timeout counts from each job on
    configs = {}
    for line in sys.stdin:
        job = json.loads(line)
        started = time.perf_counter()
        report_before = _identity(job["report"]) if job["kind"] == "apply" else None
        try:
            _inject_fault(job["input"])
            key = (job["config"], tuple(job["preset_dirs"]))
            if key not in configs:
                configs[key] = load_config(Path(job["config"]), tuple(Path(p) for p in job["preset_dirs"]))
            if job["kind"] == "check":
                result = {**check_file(configs[key], Path(job["input"])), "seconds": time.perf_counter() - started}
            else:
                preview = job.get("preview")
                report = apply(configs[key], Paths(Path(job["input"]), Path(job["output"]), Path(job["report"])),
                               discard_edits=job.get("discard_edits", False),
                               preview=PreviewOptions.from_dict(preview) if preview else None)
                _inject_fault(job["input"], after=True)
                result = ok_result(job, report, time.perf_counter() - started)
        except Stop:  # stopped (--timeout or an interruption): say so only if the output was complete by then
            report = _finished_report(job, report_before)
            if report is not None:
                _send(protocol, ok_result(job, report, time.perf_counter() - started))
            raise
        except Exception as exc:  # an OverlapError is the file's; anything else a bug (traceback in the log)
            code, message = (exc.exit_code, str(exc)) if isinstance(exc, OverlapError) else (
                EXIT_BUG, f"internal error (a bug in overlap): {exc!r}")
            if not isinstance(exc, OverlapError):
                traceback.print_exc()
            failed = failed_check if job["kind"] == "check" else failed_result
            result = failed(job, code, message, time.perf_counter() - started)
        _send(protocol, result)


if __name__ == "__main__":
    main()
