"""``python -m overlap_cli`` and the ``overlap`` console script."""

import os
import signal
import sys

from .errors import EXIT_INTERRUPTED
from .stdio import SIGNALS, Interrupted, held_signals, raise_interrupted

# First thing: from here to the exit, SIGINT and SIGTERM end the run with 130 (README "Exit codes"), also while
# the CLI is still being imported (tens of ms, before a command installs its own handler) and after it returned.
# Until main() is inside its ``try`` a signal is only noted: raised between the console script's call and that
# ``try``, it would end the run in a traceback (exit 1).
_early: list[int] = []
for _signum in SIGNALS:
    signal.signal(_signum, lambda s, _f: _early.append(s))


def main() -> None:
    try:
        for signum in SIGNALS:
            signal.signal(signum, raise_interrupted)
        if _early:
            signal.raise_signal(_early[0])
        code = _run()
    except (Interrupted, KeyboardInterrupt):  # a second signal while the first was being reported
        code = EXIT_INTERRUPTED
    late: list[int] = []  # a signal from here on is noted, and still makes the exit code 130
    for signum in SIGNALS:
        signal.signal(signum, lambda s, _f: late.append(s))
    sys.stdout.flush()
    sys.stderr.flush()
    if late and code != EXIT_INTERRUPTED:
        sys.stderr.write(f"overlap: interrupted ({signal.Signals(late[0]).name}) as it ended: its outputs are "
                         "complete\n")
        sys.stderr.flush()
    # Blender 4.2 can segfault and 4.5 hang while the interpreter shuts down (after
    # rigify, among others): leave without running its exit handlers.
    os._exit(EXIT_INTERRUPTED if late else code)


def _run() -> int:
    try:
        with held_signals():  # C extensions turn an exception raised in their import into an ImportError (cli.py)
            from .cli import cli

        # A farm's log capture reads a pipe: each file's line must reach it when that file is done, not at exit.
        sys.stdout.reconfigure(line_buffering=True)
        sys.stderr.reconfigure(line_buffering=True)
        cli.main(prog_name="overlap")
        return 0
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except (Interrupted, KeyboardInterrupt) as exc:  # before a command began or after it ended: nothing was
        sys.stderr.write(f"overlap: interrupted ({exc or 'SIGINT'})\n")  # being written
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    main()
