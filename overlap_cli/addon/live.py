"""The commands' work on the file open in Blender, for the operators: ``jobs.apply``, ``jobs.reset`` and
``jobs.evaluate`` without the load and the save.

The same pieces do the work (``jobs``' targets and per-armature processing, ``blend/``'s backup and scene
functions), so a config gives the operator exactly the keys it gives ``overlap apply``; only opening and writing
files is left out. An error raised after the file in memory changed (a re-applied action put back to its
originals, one armature of several processed) carries ``file_changed = True``: the operator then keeps an undo
step, so the change can be undone.
"""

from __future__ import annotations

import functools
import resource
import time
from pathlib import Path

import bpy

from .. import jobs
from ..blend import BLENDER_VERSION, IMPORT_BPY_S, backup, scene
from ..blend.fcurves import purge_discarded
from ..config import Config, Reference
from ..errors import OverlapError
from ..paths import Paths
from ..report import file_entry, new_report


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


def _raise(exc: OverlapError, changed: bool):
    exc.file_changed = changed
    raise exc


@_purging
def apply(config: Config, discard_edits: bool = False) -> dict:
    """Run the config's pipeline on the open file; returns the report (``input`` and ``output`` are the open file,
    with no sha256: nothing is read from or written to disk)."""
    job_started = time.perf_counter()
    report = new_report("apply", BLENDER_VERSION)
    timings = report["timings_s"]
    timings["import_bpy"] = IMPORT_BPY_S
    report["config"] = config.to_dict()
    report["warnings"] += list(config.warnings)
    here = open_file()
    report["input"] = file_entry(here, None)  # in memory: no file digest
    timings["load"] = 0.0
    jobs.process_open_file(config, Paths(here, here, None), report, None, discard_edits)
    report["output"] = file_entry(here, None)  # the same file, in memory: nothing is written
    timings["total"] = time.perf_counter() - job_started
    report["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB
    return report


@_purging
def reset(action_name: str | None, discard_edits: bool = False) -> dict:
    """Restore the originals of every action overlap processed in the open file (or only ``action_name``)."""
    report = new_report("reset", BLENDER_VERSION)
    where = str(open_file())
    report["input"] = file_entry(open_file(), None)
    started = time.perf_counter()
    actions = jobs.actions_to_reset(action_name, discard_edits, report, where)
    report["restored"] = {}
    try:
        for action in actions:
            report["restored"][action.name] = backup.restore_backup(action, recreate_missing=discard_edits,
                                                                    where=where)
    except OverlapError as exc:
        _raise(exc, bool(report["restored"]))
    report["timings_s"]["process"] = time.perf_counter() - started
    report["output"] = file_entry(open_file(), None)
    return report


@_purging
def evaluate(armature, reference: Reference, action_name: str | None,
             frame_range: tuple[int, int] | None) -> dict:
    """MSDeval of ``armature``'s action (default: its active one) against ``reference``, as ``overlap eval``:
    the channels overlap processed, or every bone channel of an action it never touched."""
    report = new_report("eval", BLENDER_VERSION)
    where = str(open_file())
    report["input"] = file_entry(open_file(), None)
    action, slot = scene.find_action(armature, action_name, f"{where} action")
    jobs.evaluate_open_file(report, armature, action, slot, reference, frame_range, "reference action")
    return report
