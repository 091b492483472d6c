"""``blender -c overlap ...``: the pip CLI's commands, options, outputs and exit codes inside a Blender binary.

Registered with ``bpy.utils.register_cli_command``. The handler runs the same click group as ``overlap``; only a
batch's workers start differently: a Blender binary's own Python cannot import bpy, so each worker is Blender
itself (``--quiet`` first, so that Blender prints nothing on the stdout the worker answers on), running the
worker of this copy of ``overlap_cli`` with the extension's bundled packages on ``sys.path``.
"""

import os
import sys
from pathlib import Path

import bpy

COMMAND = "overlap"
PROG = "blender -c overlap"
# The packages a worker imports besides overlap_cli and bpy (the extension's wheels): where they are found here.
DEPENDENCIES = ("click", "yaml", "rich", "markdown_it", "mdurl", "pygments")

_handle = None


def engine_root() -> Path:
    """The folder holding this copy of ``overlap_cli``: the extension's root (or a checkout)."""
    return Path(__file__).resolve().parents[2]


def _dependency_dirs() -> list[str]:
    import importlib.util

    dirs = []
    for name in DEPENDENCIES:
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.origin:
            folder = str(Path(spec.origin).resolve().parents[1])
            if folder not in dirs:
                dirs.append(folder)
    return dirs


STDIN = "if sys.stdin is None: sys.stdin = open(0, closefd=False)"  # Blender sets it to None unless --debug


def worker_code() -> str:
    """Python source that runs a batch worker of this copy of overlap_cli (``python -m overlap_cli.worker``)."""
    paths = [str(engine_root()), *_dependency_dirs()]
    return f"import sys; sys.path[:0] = {paths!r}\n{STDIN}\nfrom overlap_cli.worker import main; main()"


def worker_command() -> list[str]:
    """How a batch worker starts here: Blender itself in a Blender binary, this Python under pip bpy."""
    if bpy.app.binary_path:  # empty in pip bpy
        return [bpy.app.binary_path, "--quiet", "--background", "--factory-startup", "--python-expr", worker_code()]
    return [sys.executable, "-c", worker_code()]


def run(argv: list[str]) -> int:
    """Run ``overlap <argv>``; returns its exit code (README "Exit codes")."""
    from .. import batch
    from ..cli import cli

    kept = batch.WORKER_COMMAND
    batch.WORKER_COMMAND = worker_command()
    if sys.stdin is None:  # (see STDIN) --inputs-from - reads it
        sys.stdin = open(0, closefd=False)  # noqa: SIM115  (fd 0 stays Blender's)
    for stream in (sys.stdout, sys.stderr):  # as overlap's: a farm's log sees each file's line when it is done
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(line_buffering=True)
    try:
        cli.main(args=list(argv), prog_name=PROG)
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    finally:
        batch.WORKER_COMMAND = kept
        sys.stdout.flush()
        sys.stderr.flush()
    return code


def execute(argv: list[str]) -> int:
    """The registered handler. In a Blender binary it leaves with ``os._exit`` as the pip CLI does (Blender 4.2 can
    crash and 4.5 hang in its exit handlers after some add-ons), so the exit code is always the command's."""
    code = run(argv)
    if bpy.app.binary_path:
        os._exit(code)
    return code


def register() -> None:
    global _handle
    _handle = bpy.utils.register_cli_command(COMMAND, execute)


def unregister() -> None:
    global _handle
    if _handle is not None:
        bpy.utils.unregister_cli_command(_handle)
        _handle = None
