"""Keep Blender's C-level output off our stdout. Pure (no bpy)."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import tempfile

_LIBC = ctypes.CDLL(None)


@contextlib.contextmanager
def captured_blender_output():
    """Keep Blender's C-level chatter ("Read blend: ...", "Info: Saved ...") off stdout/stderr.

    stdout stays clean for ``--json`` and pipes; the text is kept (``.text``) so a
    failure can quote what Blender said.
    """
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
