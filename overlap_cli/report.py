"""The JSON report (schema ``overlap.report/1``). Pure (no bpy). Every field is documented in README "Report"."""

from __future__ import annotations

import json
import platform
from pathlib import Path

from . import __version__
from .errors import OutputError
from .files import write_text_atomic
from .metrics import mean_or_none
from .passes.registry import params_dict

SCHEMA = "overlap.report/1"


def new_report(command: str, blender_version: str | None) -> dict:
    return {
        "schema": SCHEMA,
        "command": command,
        "status": "ok",
        "tool": {"name": "overlap", "version": __version__},
        "python": platform.python_version(),
        "blender": blender_version,
        "input": None,
        "output": None,
        "config": None,
        "armature": None,
        "action": None,
        "slot": None,
        "frame_range": None,
        "fps": None,
        "reapplied": False,
        "resettable": None,
        "passes": [],
        "chains": {},
        "totals": {},
        "msdeval": {"reference": None, "overall": None, "channels": {}, "bones": {}, "chains": {},
                    "missing_in_reference": []},
        "timings_s": {},
        "warnings": [],
    }


def file_entry(path: Path, digest: str | None) -> dict:
    return {"path": str(path), "sha256": digest}


def pass_entries(results) -> list[dict]:
    return [
        {
            "index": r.spec.index,
            "pass": r.spec.name,
            "preset": r.spec.preset,
            "params": params_dict(r.spec.params),
            "channels": list(r.spec.channels),
            "chains": r.chains,
            "time_s": r.seconds,
            "timings_s": r.timings,
            "warnings": r.warnings,
        }
        for r in results
    ]


def chain_summary(chains: dict[str, list[str]], before: dict[str, dict[str, int]], after: dict[str, dict[str, int]]) -> dict:
    """Per chain and bone: keys before the pipeline and after it. ``before[bone][channel_id]`` = key count."""
    out = {}
    for chain, bones in chains.items():
        bone_rows = {
            b: {"channels": len(before.get(b, {})), "keys_before": sum(before.get(b, {}).values()),
                "keys_after": sum(after.get(b, {}).values())}
            for b in bones
        }
        out[chain] = {
            "bones": bone_rows,
            "keys_before": sum(r["keys_before"] for r in bone_rows.values()),
            "keys_after": sum(r["keys_after"] for r in bone_rows.values()),
            "msdeval": None,
        }
    return out


def totals(chain_rows: dict) -> dict:
    bones = {b: r for c in chain_rows.values() for b, r in c["bones"].items()}
    return {
        "chains": len(chain_rows),
        "bones": len(bones),
        "channels": sum(r["channels"] for r in bones.values()),
        "keys_before": sum(r["keys_before"] for r in bones.values()),
        "keys_after": sum(r["keys_after"] for r in bones.values()),
    }


def msdeval_block(per_channel: dict[str, float], channel_bone: dict[str, str], chains: dict[str, list[str]],
                  missing: list[str], reference: dict) -> dict:
    """Aggregate MSDeval: per bone and chain the mean over their channels; overall the mean over all channels."""
    bones = {}
    for bone in {channel_bone[c] for c in per_channel}:
        bones[bone] = mean_or_none([v for c, v in per_channel.items() if channel_bone[c] == bone])
    chain_rows = {}
    for chain, members in chains.items():
        chain_rows[chain] = mean_or_none([v for c, v in per_channel.items() if channel_bone[c] in members])
    return {"reference": reference, "overall": mean_or_none(list(per_channel.values())), "channels": per_channel,
            "bones": bones, "chains": chain_rows, "missing_in_reference": missing}


def write_report(report: dict, path: Path) -> None:
    try:
        write_text_atomic(path, json.dumps(report, indent=2, sort_keys=False) + "\n")
    except OSError as exc:
        raise OutputError(f"cannot write the report: {exc.strerror}", where=str(path)) from None
