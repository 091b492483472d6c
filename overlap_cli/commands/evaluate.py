"""``overlap eval``: MSDeval of a file's action against a reference action, the file unchanged; and ``score``,
the MSDeval of the channels a run wrote (``overlap apply`` with ``reference:``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .. import engine
from ..blend import BLENDER_VERSION, backup, compat, scene
from ..blend.fcurves import evaluate_fcurves, fcurve_index
from ..config import Reference
from ..curves import channel_id, parse_bone_path
from ..metrics import msdeval
from ..pipeline import check_sampling_size
from ..report import file_entry, msdeval_block, new_report


def evaluate(path: Path, reference: Reference, *, armature=None, action: str | None = None,
             frame_range: tuple[int, int] | None = None, in_memory: bool = False) -> dict:
    """The report of MSDeval of ``armature``'s ``action`` (default: its active one) in ``path`` against
    ``reference``, over ``frame_range`` (default: the action's), without changing the file.

    Scores the channels overlap processed (from its backup) or, in a file overlap never touched, every bone
    channel of the action. ``armature``: its name (None: the file's only one) or, ``in_memory``, the armature
    object. ``in_memory``: the file open in Blender (the panel): nothing loaded, no sha256, errors name the
    panel's fields rather than the command's options.
    """
    report = new_report("eval", BLENDER_VERSION)
    where = str(path)
    if in_memory:
        report["input"] = file_entry(path, None)
        options = {"action": f"{where} action", "reference": "reference action"}
    else:
        report["input"] = engine.open_file(path, report["timings_s"])
        armature = scene.find_armature(armature, f"{where} --armature")
        options = {"action": f"{where} --action", "reference": "--reference-action"}
    found, slot = scene.find_action(armature, action, options["action"])
    stored = backup.stored_channels(found)
    chosen = {}
    for fc in compat.action_fcurves(found, slot):
        parsed = parse_bone_path(fc.data_path)
        if parsed and len(fc.keyframe_points) and (stored is None or _key(fc) in stored):
            chosen[channel_id(fc.data_path, fc.array_index)] = fc
    bone_of = {cid: parse_bone_path(fc.data_path)[0] for cid, fc in chosen.items()}
    frame_range = frame_range or scene.action_frame_range(found)
    report.update(armature=armature.name, action=found.name, slot=compat.slot_identifier(slot),
                  frame_range=list(frame_range), fps=scene.fps())
    report["msdeval"] = score(reference, where=options["reference"], slot=slot, processed=chosen, bone_of=bone_of,
                              chains={}, frame_range=frame_range).block
    return report


@dataclass
class Score:
    """MSDeval of processed channels: the report ``block``, and the values at every whole frame
    ``{channel id: array}`` of the processed (``values``) and the reference (``reference``) channels, for
    pictures."""

    block: dict
    values: dict
    reference: dict


def score(reference: Reference, *, where: str, slot, processed: dict, bone_of: dict[str, str],
          chains: dict[str, list[str]], frame_range: tuple[int, int]) -> Score:
    """MSDeval of each processed channel (``{channel id: fcurve}``, on ``slot``) against the same channel of the
    ``reference`` (named ``where`` in errors), both evaluated from their curves at every whole frame of
    ``frame_range``; per bone (``bone_of``: channel id -> bone) and per chain of ``chains``."""
    start, end = frame_range
    sim, refv, missing = {}, {}, []
    with scene.reference_action(reference.action, reference.file, f"{where}.action") as ref_action:
        ref_slot = compat.find_slot(ref_action, compat.slot_identifier(slot))
        if ref_slot is None and compat.LAYERED and len(ref_action.slots):
            ref_slot = ref_action.slots[0]
        ref_curves = fcurve_index(compat.action_fcurves(ref_action, ref_slot))
        ids = sorted(processed)
        present = [c for c in ids if _key(processed[c]) in ref_curves]
        missing = [c for c in ids if c not in present]
        check_sampling_size(len(present) * 2, frame_range, where)
        if present:
            sim = dict(zip(present, evaluate_fcurves([processed[c] for c in present], start, end)))
            refv = dict(zip(present, evaluate_fcurves([ref_curves[_key(processed[c])] for c in present], start, end)))
    values = {c: float(v) for c, v in zip(sim, msdeval(list(sim.values()), list(refv.values())))} if sim else {}
    block = msdeval_block(values, bone_of, chains, missing,
                          {"action": reference.action, "file": str(reference.file) if reference.file else None,
                           "frames": end - start + 1})
    return Score(block, sim, refv)


def _key(fcurve) -> tuple[str, int]:
    return fcurve.data_path, fcurve.array_index
