"""``overlap reset``: put back the originals of the actions overlap processed, and remove overlap's data."""

from __future__ import annotations

import time
from pathlib import Path

from .. import engine
from ..blend import BLENDER_VERSION, backup, scene
from ..errors import InputError, OverlapError
from ..report import file_entry, new_report


def reset(path: Path, output: Path, *, action: str | None = None, discard_edits: bool = False,
          in_memory: bool = False) -> dict:
    """Restore the originals of every action overlap processed in ``path`` (or only ``action``) and write
    ``output``; returns the report.

    Processed channels edited since overlap wrote them are refused (InputError) unless ``discard_edits``. An
    OverlapError raised once an action was restored carries ``file_changed = True``. ``in_memory``: the file open
    in Blender (the panel): nothing is loaded or saved, the report names ``path`` with no sha256.
    """
    report = new_report("reset", BLENDER_VERSION)
    timings = report["timings_s"]
    where = str(path)
    report["input"] = file_entry(path, None) if in_memory else engine.open_file(path, timings)
    started = time.perf_counter()
    actions = _actions_to_reset(action, discard_edits=discard_edits, report=report, where=where)
    report["restored"] = {}
    try:
        for each in actions:
            report["restored"][each.name] = backup.restore_backup(each, recreate_missing=discard_edits, where=where)
    except OverlapError as exc:
        exc.file_changed = bool(report["restored"])
        raise
    timings["process"] = time.perf_counter() - started
    if in_memory:
        report["output"] = file_entry(path, None)
    else:
        engine.save(report, output)
    return report


def _actions_to_reset(action_name: str | None, *, discard_edits: bool, report: dict, where: str) -> list:
    """The actions overlap processed in the open file (or only ``action_name``), their hand edits checked
    (``engine.check_edits``); none is an InputError."""
    named = [a for a in scene.actions() if backup.has_backup(a) and (action_name is None or a.name == action_name)]
    actions = [a for a in named if backup.is_processed(a)]  # never a copy the animator made of one
    if not actions:
        copied = [(a.name, backup.copied_from(a)) for a in named]
        what = f"action {action_name!r}" if action_name else "any action in it"
        why = (f" ({copied[0][0]!r} is a copy of action {copied[0][1]!r}: its overlap data came with the copy)"
               if action_name and copied else "")
        raise InputError(f"nothing to reset: overlap has not processed {what}{why}", where=where)
    engine.check_edits(actions, discard=discard_edits, report=report, where=where, doing="resetting")
    return actions
