"""``python -m overlap_cli`` and the ``overlap`` console script."""

import os
import sys


def main() -> None:
    from .cli import cli

    # A farm's log capture reads a pipe: each file's line must reach it when that file is done, not at exit.
    sys.stdout.reconfigure(line_buffering=True)
    sys.stderr.reconfigure(line_buffering=True)
    try:
        cli.main(prog_name="overlap")
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    sys.stdout.flush()
    sys.stderr.flush()
    # Blender 4.2 can segfault and 4.5 hang while the interpreter shuts down (after
    # rigify, among others): leave without running its exit handlers.
    os._exit(code)


if __name__ == "__main__":
    main()
