"""Keep Blender's C-level output off our stdout, and SIGINT/SIGTERM out of Blender's hands. Pure (no bpy)."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading

_LIBC = ctypes.CDLL(None)

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived (raised by ``raise_interrupted``; the CLI exits 130 on it).

    A BaseException, not KeyboardInterrupt: click turns a KeyboardInterrupt into "Aborted!" and exit 1.
    """


def raise_interrupted(signum, _frame):
    """The CLI's SIGINT/SIGTERM handler, from ``overlap_cli.__main__``'s first lines to its exit."""
    raise Interrupted(signal.Signals(signum).name)


@contextlib.contextmanager
def held_signals():
    """SIGINT and SIGTERM held for the block, then delivered to the handlers there were.

    For code during which a handler that raises must not run: Blender calling Python (``import bpy`` runs
    Blender's start-up scripts, loading and saving run handlers) prints the exception and goes on, so the
    interruption would be lost; and a commit of several files (a .blend and its report) is all or nothing.
    Only handlers installed from Python, in the main thread, are held: a C handler (Blender's own, inside a
    Blender session) or the default action is left as it is.
    """
    held: dict[int, object] = {}
    pending: list[int] = []
    if threading.current_thread() is threading.main_thread():
        for signum in SIGNALS:
            handler = signal.getsignal(signum)
            if callable(handler):
                held[signum] = signal.signal(signum, lambda s, _f: pending.append(s))
    try:
        yield
    finally:
        for signum, handler in held.items():
            signal.signal(signum, handler)
        if pending:
            signal.raise_signal(pending[0])  # the handler there was runs here (and raises, for the CLI's)


@contextlib.contextmanager
def captured_blender_output():
    """Keep Blender's C-level chatter ("Read blend: ...", "Info: Saved ...") off stdout/stderr.

    stdout stays clean for ``--json`` and pipes; the text is kept (``.text``) so a
    failure can quote what Blender said. SIGINT/SIGTERM are held meanwhile (``held_signals``): Blender runs
    Python of its own in there, and would swallow the interruption.
    """
    with held_signals(), _captured() as capture:
        yield capture


@contextlib.contextmanager
def _captured():
    import tempfile  # here: only the commands that run Blender need it (it and random: a few ms at start-up)

    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with tempfile.TemporaryFile(mode="w+b") as sink:
        capture = type("Captured", (), {"text": ""})()
        python_streams = sys.stdout, sys.stderr
        text_sink = open(sink.fileno(), "w", closefd=False)  # noqa: SIM115  (closed below)
        try:
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            sys.stdout = sys.stderr = text_sink  # operator reports ("Warning: ...") go through sys.stdout
            yield capture
        finally:
            text_sink.flush()
            sys.stdout, sys.stderr = python_streams
            text_sink.close()
            _LIBC.fflush(None)  # Blender writes through C stdio: empty its buffers into the sink
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            sink.seek(0)
            capture.text = sink.read().decode("utf-8", "replace")
