"""One error root for everything a user can get wrong.

The command line (``cli.py``'s ``guarded``) prints ``str(error)`` as one line and exits
with ``error.exit_code``; the batch worker, ``overlap check`` and the panel's operators
turn one into a record or a report line the same way. Elsewhere one is caught only to
add what the raiser could not know (the file, a missing library that may be the cause,
whether the open file had already changed) and raised again. Anything else is a bug
and keeps its traceback.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

# Exit codes (documented in README "Exit codes").
EXIT_OK = 0
EXIT_FAILED = 1  # the file could not be processed (unreadable, does not match the config, write failed)
EXIT_USAGE = 2  # bad command line or config: nothing was processed
EXIT_BUG = 70  # an unexpected exception: a bug in overlap (traceback printed)
EXIT_INTERRUPTED = 130  # SIGINT / SIGTERM


def suggest(word: str, candidates: Iterable[str], limit: int = 3) -> str:
    """Return ``" (did you mean 'a', 'b'?)"`` or ``""`` when nothing is close."""
    matches = difflib.get_close_matches(word, list(candidates), n=limit, cutoff=0.6)
    if not matches:
        return ""
    return " (did you mean " + ", ".join(repr(m) for m in matches) + "?)"


class OverlapError(Exception):
    """A user-facing error: one line, with where it happened."""

    exit_code = EXIT_FAILED

    def __init__(self, message: str, *, where: str = ""):
        self.message = message
        self.where = where
        super().__init__(f"{where}: {message}" if where else message)


class UsageError(OverlapError):
    """Bad command-line arguments (paths, flags)."""

    exit_code = EXIT_USAGE


class ConfigError(OverlapError):
    """The YAML config (or a preset) is invalid. ``where`` is ``file:line path``."""

    exit_code = EXIT_USAGE


class InputError(OverlapError):
    """The .blend cannot be read or does not contain what the config names."""

    exit_code = EXIT_FAILED


class OutputError(OverlapError):
    """The output could not be written; nothing was left at the output path."""

    exit_code = EXIT_FAILED
