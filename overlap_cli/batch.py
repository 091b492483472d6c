"""Many files with one config: a pool of long-lived Blender worker processes. Pure (no bpy here).

One file failing, or crashing its worker (Blender can segfault), is reported and
never stops the others: a crashed worker is replaced and the batch goes on.
"""

from __future__ import annotations

import json
import queue
import select
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

from .errors import EXIT_FAILED
from .paths import Paths

Result = dict  # one file's record: schema, input, output, report, status, exit_code, error, keys_before,
#               keys_after, warnings, seconds (README "Many files")
LINE_SCHEMA = "overlap.batch/1"  # each record's "schema": overlap_cli/schemas/batch-1.json


def failed_result(job: dict, exit_code: int, error: str, seconds: float | None) -> Result:
    """The record of a file that failed: every field of an ok one, ``error`` one line starting with the input path.

    A farm log then names the shot even when the error itself names the config or an action.
    """
    if not error.startswith(f"{job['input']}:"):
        error = f"{job['input']}: {error}"
    return {"input": job["input"], "output": job["output"], "report": job["report"], "status": "failed",
            "exit_code": exit_code, "error": error, "keys_before": None, "keys_after": None, "warnings": [],
            "seconds": seconds}


# How a worker starts: this Python, which imports bpy. Inside a Blender binary (``blender -c overlap``) the
# extension sets it to Blender itself, whose own Python cannot import bpy (overlap_cli/addon/command.py).
WORKER_COMMAND = [sys.executable, "-m", "overlap_cli.worker"]


class _Worker:
    """One ``python -m overlap_cli.worker`` process (``WORKER_COMMAND``), restarted after a crash."""

    def __init__(self):
        self.process: subprocess.Popen | None = None
        self.log = tempfile.TemporaryFile(mode="w+")

    def _start(self) -> subprocess.Popen:
        self.log.seek(0)
        self.log.truncate()
        return subprocess.Popen(list(WORKER_COMMAND), stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=self.log, text=True, bufsize=1)

    def run(self, job: dict, timeout: float | None) -> Result:
        """Process one job; a crash or a job over ``timeout`` seconds is a failed result (the worker is replaced)."""
        if self.process is None or self.process.poll() is not None:
            self.process = self._start()
        line, timed_out = "", False
        try:
            self.process.stdin.write(json.dumps(job) + "\n")
            self.process.stdin.flush()
            if timeout is None or select.select([self.process.stdout], [], [], timeout)[0]:
                line = self.process.stdout.readline()
            else:
                timed_out = True
        except (BrokenPipeError, OSError):
            pass
        if line:
            return json.loads(line)
        if timed_out:
            self.stop()  # SIGTERM: the worker removes its temporary output; SIGKILL if it does not stop
            what = f"took longer than --timeout {timeout:g} s and was stopped"
        else:
            what = f"crashed Blender ({_describe_exit(self.process.wait())}{self._last_log_line()})"
        self.process = None
        return failed_result(job, EXIT_FAILED, f"processing this file {what}; the output was not written", None)

    def _last_log_line(self) -> str:
        self.log.seek(0)
        lines = [ln.strip() for ln in self.log.read().splitlines() if ln.strip()]
        return f"; last message: {lines[-1]}" if lines else ""

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.stdin.close()
                self.process.wait(timeout=10)
            except (subprocess.TimeoutExpired, OSError):
                self.process.kill()
                self.process.wait()

    def close(self) -> None:
        self.stop()
        self.log.close()


def _describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def run_batch(config: Path, preset_dirs: tuple[Path, ...], plans: list[Paths], workers: int,
              on_result: Callable[[Result], None], timeout: float | None = None,
              discard_edits: bool = False) -> list[Result]:
    """Process ``plans`` on ``workers`` worker processes; ``on_result`` is called in this thread, in finishing order.

    ``timeout``: seconds one file may take before its worker is stopped (None: no limit); ``discard_edits``: as
    ``jobs.apply``.

    An interruption (SIGINT/SIGTERM raised in this thread) stops the workers, whose
    unfinished outputs are removed, and propagates.
    """
    todo: queue.Queue = queue.Queue()
    for plan in plans:
        todo.put({"config": str(config), "preset_dirs": [str(p) for p in preset_dirs], "input": str(plan.input),
                  "output": str(plan.output), "report": str(plan.report), "discard_edits": discard_edits})
    done: queue.Queue = queue.Queue()
    stopping = threading.Event()
    pool = [_Worker() for _ in range(max(1, min(workers, len(plans))))]

    def serve(worker: _Worker) -> None:
        while not stopping.is_set():
            try:
                job = todo.get_nowait()
            except queue.Empty:
                return
            done.put({"schema": LINE_SCHEMA, **worker.run(job, timeout)})

    threads = [threading.Thread(target=serve, args=(w,), daemon=True) for w in pool]
    for t in threads:
        t.start()
    results = []
    try:
        while len(results) < len(plans):
            try:
                result = done.get(timeout=0.2)
            except queue.Empty:
                if not any(t.is_alive() for t in threads) and done.empty():
                    break
                continue
            results.append(result)
            on_result(result)
    finally:
        stopping.set()
        for w in pool:
            w.close()
    return results
