"""The commands on the file open in Blender, for the operators: ``overlap apply``, ``reset``, ``eval`` and ``fit`` as the
CLI runs them (``commands/``), with ``in_memory=True``: nothing is loaded or saved.

So a config gives the operator exactly the keys it gives ``overlap apply``. An error raised after the file in
memory changed (a re-applied action put back to its originals, one armature of several processed) carries
``file_changed = True``: the operator then keeps an undo step, so the change can be undone.
"""

from __future__ import annotations

import functools
from pathlib import Path

import bpy

from ..blend.fcurves import purge_discarded
from ..commands import apply as apply_command
from ..commands import evaluate as evaluate_command
from ..commands import fit as fit_command
from ..commands import reset as reset_command
from ..config import Config, Reference
from ..paths import Paths


def _purging(command):
    """Remove the temporary actions overlap discarded (``fcurves.discard_action``) when ``command`` ends: the
    session stays open, and they would sit among its orphan data until the file is saved and reopened."""
    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        finally:
            purge_discarded()
    return wrapper


def open_file() -> Path:
    """The open file's path, as errors and reports name it."""
    return Path(bpy.data.filepath or "unsaved file")


@_purging
def apply(config: Config, discard_edits: bool = False) -> dict:
    """Run the config's pipeline on the open file; returns the report (``input`` and ``output`` are the open file,
    with no sha256: nothing is read from or written to disk)."""
    here = open_file()
    return apply_command.apply(config, Paths(here, here, None), discard_edits=discard_edits, in_memory=True)


@_purging
def reset(action_name: str | None, discard_edits: bool = False) -> dict:
    """Restore the originals of every action overlap processed in the open file (or only ``action_name``)."""
    here = open_file()
    return reset_command.reset(here, here, action=action_name, discard_edits=discard_edits, in_memory=True)


@_purging
def evaluate(armature, reference: Reference, action_name: str | None,
             frame_range: tuple[int, int] | None) -> dict:
    """MSDeval of ``armature``'s action (default: its active one) against ``reference``, as ``overlap eval``:
    the channels overlap processed, or every bone channel of an action it never touched."""
    return evaluate_command.evaluate(open_file(), reference, armature=armature, action=action_name,
                                     frame_range=frame_range, in_memory=True)


@_purging
def fit(config: Config, reference: Reference, names: list[str] | None, budget_s: float,
        max_evaluations: int) -> dict:
    """``overlap fit`` of the config on the open file, which it leaves as it was; returns the report."""
    return fit_command.fit_files(config, [open_file()], reference, names=names, budget_s=budget_s,
                                 max_evaluations=max_evaluations, where_reference="reference action", in_memory=True)
