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
import time
from collections.abc import Callable
from pathlib import Path

from . import __version__
from .errors import EXIT_FAILED, EXIT_INTERRUPTED
from .paths import Paths

Result = dict  # one file's record: schema, input, output, report, status, exit_code, error, keys_before,
#               keys_after, warnings, seconds (README "Many files")
LINE_SCHEMA = "overlap.batch/1"  # each record's "schema": overlap_cli/schemas/batch-1.json
# a check job's record: overlap_cli/schemas/check-1.json (also commands.check.SCHEMA)
CHECK_SCHEMA = "overlap.check/1"


def ok_result(job: dict, report: dict, seconds: float) -> Result:
    """The record of a file processed: its report's key totals and warnings (and its previews, if it has some)."""
    return {"input": job["input"], "output": job["output"], "report": job["report"], "status": "ok", "exit_code": 0,
            "error": None, "keys_before": report["totals"]["keys_before"],
            "keys_after": report["totals"]["keys_after"], "warnings": report["warnings"], "seconds": seconds} | (
                {"previews": report["previews"]} if "previews" in report else {})


def failed_result(job: dict, exit_code: int, error: str, seconds: float | None) -> Result:
    """The record of a file that failed: every field of an ok one, ``error`` one line starting with the input path.

    A farm log then names the shot even when the error itself names the config or an action.
    """
    if not error.startswith(f"{job['input']}:"):
        error = f"{job['input']}: {error}"
    return {"input": job["input"], "output": job["output"], "report": job["report"], "status": "failed",
            "exit_code": exit_code, "error": error, "keys_before": None, "keys_after": None, "warnings": [],
            "seconds": seconds}


def failed_check(job: dict, exit_code: int, message: str, seconds: float) -> dict:
    """The check record (``commands.check.check_file``'s shape) of a file whose check failed: ``message`` says
    why."""
    return {"schema": CHECK_SCHEMA, "input": job["input"], "config": job["config"],
            "config_digest": job["config_digest"], "tool": __version__, "status": "failed", "exit_code": exit_code,
            "message": message, "actions": [], "seconds": seconds}


def _stopped(job: dict, what: str, seconds: float) -> dict:
    """The record of a job whose worker crashed or was stopped (``what`` happened to it)."""
    if job["kind"] == "check":
        return failed_check(job, EXIT_FAILED, f"checking this file {what}", seconds)
    return failed_result(job, EXIT_FAILED, f"processing this file {what}; the output was not written", None)


def not_done_result(job: dict, status: str) -> Result:
    """The record of an input an interruption left undone: ``interrupted`` (its worker was stopped in the middle
    of it) or ``skipped`` (never started). Its output was not written; rerunning the command processes it."""
    error = ("processing this file was interrupted; the output was not written" if status == "interrupted" else
             "not processed: the run was interrupted before this file was started")
    return {**failed_result(job, EXIT_INTERRUPTED, f"{error}; rerun to process it", None), "status": status}


# How a worker starts: this Python, which imports bpy. Inside a Blender binary (``blender -c overlap``) the
# extension sets it to Blender itself, whose own Python cannot import bpy (overlap_cli/addon/command.py).
WORKER_COMMAND = [sys.executable, "-m", "overlap_cli.worker"]

# With --timeout: how long a worker may take to start (import bpy, ~0.5 s) before it counts as crashed. The
# start-up is not part of --timeout, which is the time one file's work may take (README "Many files").
STARTUP_LIMIT_S = 120.0


class _Worker:
    """One ``python -m overlap_cli.worker`` process (``WORKER_COMMAND``), restarted after a crash.

    The protocol: the worker says ``{"ready": true}`` once it has imported bpy, then answers each job line with
    one record line. Stopped (SIGTERM) in the middle of a job, it answers only if that job's output was
    complete by then (its ok record), and exits.
    """

    def __init__(self):
        self.process: subprocess.Popen | None = None
        self.log = tempfile.TemporaryFile(mode="w+")
        self.lock = threading.Lock()  # between the pool's thread starting a process and the main thread stopping it
        self.closing = False

    def _start(self) -> subprocess.Popen:
        self.log.seek(0)
        self.log.truncate()
        return subprocess.Popen(list(WORKER_COMMAND), stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=self.log, text=True, bufsize=1)

    def _read_line(self, timeout: float | None) -> str | None:
        """The worker's next line ("" at its end), None when none came within ``timeout`` seconds."""
        if timeout is None or select.select([self.process.stdout], [], [], timeout)[0]:
            return self.process.stdout.readline()
        return None

    def run(self, job: dict, timeout: float | None) -> Result | None:
        """Do one job; a crash or a job over ``timeout`` seconds is a failed record (the worker is replaced).

        While the pool is being stopped (an interruption): the job's record if it was finished, else
        ``not_done_result`` (None for a check job: an unfinished check has nothing to say)."""
        started = time.perf_counter()
        with self.lock:
            if self.closing:
                return self._not_done(job, "skipped")
            if self.process is None or self.process.poll() is not None:
                self.process = self._start()
                fresh = True
            else:
                fresh = False
        line, timed_out, sent = "", False, False
        try:
            if fresh:
                ready = self._read_line(STARTUP_LIMIT_S if timeout is not None else None)
                if ready is None:
                    self.stop()
                    self.process = None
                    return _stopped(job, f"was not started: Blender did not start within {STARTUP_LIMIT_S:g} s",
                                    time.perf_counter() - started)
                if not ready:
                    raise BrokenPipeError  # it ended at start-up: reported as a crash below
            started = time.perf_counter()  # --timeout is the job's: from here (the start-up is not counted)
            self.process.stdin.write(json.dumps(job) + "\n")
            self.process.stdin.flush()
            sent = True
            line = self._read_line(timeout)
            if line is None:
                line, timed_out = "", True
        except (BrokenPipeError, OSError, ValueError):  # ValueError: an interruption closed its pipe meanwhile
            pass
        if line:
            return json.loads(line)
        if timed_out:
            self.stop()  # SIGTERM: the worker removes its temporary output; SIGKILL if it does not stop
            line = self._last_words()
            self.process = None
            if line and json.loads(line).get("status") == "ok":  # it finished as it was stopped: its output is whole
                return json.loads(line)
            what = f"took longer than --timeout {timeout:g} s and was stopped"
        elif self.closing:
            self.process = None
            return self._not_done(job, "interrupted" if sent else "skipped")
        else:
            what = f"crashed Blender ({_describe_exit(self.process.wait())}{self._last_log_line()})"
        self.process = None
        return _stopped(job, what, time.perf_counter() - started)

    @staticmethod
    def _not_done(job: dict, status: str) -> Result | None:
        return None if job["kind"] == "check" else not_done_result(job, status)

    def _last_words(self) -> str:
        """What a stopped worker wrote before it ended (its record, if it finished its job)."""
        try:
            lines = [ln for ln in self.process.stdout.read().splitlines() if ln.strip()]
            self.process.stdout.close()
        except (OSError, ValueError):
            return ""
        return lines[-1] if lines else ""

    def _last_log_line(self) -> str:
        self.log.seek(0)
        lines = [ln.strip() for ln in self.log.read().splitlines() if ln.strip()]
        return f"; last message: {lines[-1]}" if lines else ""

    def terminate(self) -> None:
        """Ask the worker to stop (SIGTERM) and start no other: the pool's thread then reads what it says."""
        with self.lock:
            self.closing = True
            if self.process is not None and self.process.poll() is None:
                self.process.send_signal(signal.SIGTERM)

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.stdin.close()
                self.process.wait(timeout=10)
            except (subprocess.TimeoutExpired, OSError):
                self.process.kill()
                self.process.wait()

    def kill(self) -> None:
        process = self.process
        if process is not None and process.poll() is None:
            process.kill()

    def close(self) -> None:
        with self.lock:
            self.closing = True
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
              discard_edits: bool = False, preview=None) -> list[Result]:
    """Process ``plans`` on ``workers`` worker processes; ``on_result`` is called in this thread, in finishing order.

    ``timeout``: seconds one file's work may take before its worker is stopped (None: no limit; the worker's
    start-up is not counted, and a file whose output was complete when it was stopped is ok); ``discard_edits``,
    ``preview`` (``preview.PreviewOptions``): as ``commands.apply.apply`` (an ok record then has ``previews``).

    An interruption (SIGINT/SIGTERM raised in this thread) stops the workers, whose unfinished outputs are
    removed, and propagates once every input has had its record: a file finished meanwhile its own, the files
    being processed ``interrupted``, the others ``skipped`` (``not_done_result``).
    """
    jobs = [{"kind": "apply", "config": str(config), "preset_dirs": [str(p) for p in preset_dirs],
             "input": str(plan.input), "output": str(plan.output), "report": str(plan.report),
             "discard_edits": discard_edits, "preview": preview.to_dict() if preview else None}
            for plan in plans]
    results = []

    def received(result: Result) -> None:
        results.append({"schema": LINE_SCHEMA, **result})
        on_result(results[-1])

    _run(jobs, workers, received, timeout, skipped=lambda job: not_done_result(job, "skipped"))
    return results


def run_checks(config: Path, preset_dirs: tuple[Path, ...], config_digest: str, inputs: list[Path], workers: int,
               on_record: Callable[[int, dict], None]) -> None:
    """``commands.check.check_file`` of each of ``inputs`` on ``workers`` worker processes; ``on_record(i,
    record)`` is called in this thread for input ``i``, in finishing order (``config_digest``: the config's, for
    the record of a file whose worker crashed). An interruption gives no record to the files not checked by then."""
    jobs = [{"kind": "check", "config": str(config), "preset_dirs": [str(p) for p in preset_dirs],
             "config_digest": config_digest, "input": str(path)} for path in inputs]
    by_input: dict[str, list[int]] = {}  # a file given twice is checked twice
    for i, job in enumerate(jobs):
        by_input.setdefault(job["input"], []).append(i)

    def received(record: dict) -> None:
        on_record(by_input[record["input"]].pop(0), record)

    _run(jobs, workers, received, None)


def _run(jobs: list[dict], workers: int, on_result: Callable[[dict], None], timeout: float | None,
         skipped: Callable[[dict], dict | None] = lambda job: None) -> None:
    """Do ``jobs`` on a pool of ``workers`` worker processes; ``on_result`` gets each record in this thread.

    Interrupted, every job still gets its record when it has one (its worker's, ``skipped(job)`` for the ones
    never started) before the interruption propagates."""
    signals = _DeferredSignals()  # from the first worker on: an interruption always stops them (none is left)
    todo: queue.Queue = queue.Queue()
    for job in jobs:
        todo.put(job)
    done: queue.Queue = queue.Queue()  # (job, its record or None)
    stopping = threading.Event()
    pool = [_Worker() for _ in range(max(1, min(workers, len(jobs))))]

    def serve(worker: _Worker) -> None:
        while not stopping.is_set():
            try:
                job = todo.get_nowait()
            except queue.Empty:
                return
            try:
                result = worker.run(job, timeout)
            except Exception:
                if stopping.is_set():  # the batch was interrupted: its workers and their logs are closed
                    return
                raise
            done.put((job, result))

    threads = [threading.Thread(target=serve, args=(w,), daemon=True) for w in pool]
    answered: set[int] = set()  # id() of the jobs whose record was given

    def give(job: dict, result: dict | None) -> None:
        answered.add(id(job))
        if result is not None:
            on_result(result)

    try:
        for t in threads:
            t.start()
        while len(answered) < len(jobs) and not signals.pending:
            try:
                job, result = done.get(timeout=0.2)
            except queue.Empty:
                if not any(t.is_alive() for t in threads) and done.empty():
                    break
                continue
            give(job, result)
    finally:
        stopping.set()
        if signals.pending:  # the records of the jobs in flight: finished, or interrupted
            for w in pool:
                w.terminate()
            _join(threads, 15.0)
            for w in pool:  # a worker that did not stop on SIGTERM
                w.kill()
            _join(threads, 5.0)
            while not done.empty():
                give(*done.get_nowait())
            for job in jobs:
                if id(job) not in answered:
                    give(job, skipped(job))
        signals.restore()
        for w in pool:
            w.close()
        signals.deliver()


def _join(threads: list[threading.Thread], seconds: float) -> None:
    deadline = time.monotonic() + seconds
    for t in threads:
        t.join(max(0.0, deadline - time.monotonic()))


class _DeferredSignals:
    """SIGINT and SIGTERM held while the main thread waits on the pool, then delivered to the handlers there were.

    A handler that raises (the CLI's, Python's KeyboardInterrupt) can fire inside ``Queue.get``, between a lock's
    release and its reacquiring; the waiting loop then ends in "release unlocked lock" instead of the
    interruption. Held, the signal ends the loop at its next poll (<= 0.2 s), the workers are stopped, and the
    handler raises from there. Outside the main thread (where signals cannot be handled) nothing is held.
    """

    NAMES = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.pending: list[int] = []
        self.previous = {}
        if threading.current_thread() is threading.main_thread():
            self.previous = {s: signal.signal(s, self._hold) for s in self.NAMES}

    def _hold(self, signum, _frame) -> None:
        self.pending.append(signum)

    def restore(self) -> None:
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)
        self.previous = {}

    def deliver(self) -> None:
        if self.pending:
            signal.raise_signal(self.pending[0])  # runs the restored handler here
