"""The originals of every channel overlap changed, kept inside the .blend, and reset.

Stored as one ID property ``overlap`` on the action: the channels' key arrays
concatenated per attribute (a handful of bulk arrays rather than one property
per key, which is what makes it fast on a whole rig) plus each curve's settings.
Floats are stored as doubles, so float32 key data round-trips exactly.
"""

from __future__ import annotations

import numpy as np

from .. import __version__
from ..curves import KEY_FIELDS
from . import compat
from .fcurves import fcurve_index, read_keys, write_keys

PROP = "overlap"
SCHEMA = "overlap.backup/1"
STRING_SETTINGS = ("extrapolation", "auto_smoothing", "color_mode")
BOOL_SETTINGS = ("lock", "mute", "hide", "select")


def has_backup(action) -> bool:
    return PROP in action.keys()


def backup_info(action) -> dict | None:
    if not has_backup(action):
        return None
    data = action[PROP]
    return {"schema": data.get("schema"), "tool_version": data.get("tool_version"), "slot": data.get("slot") or None,
            "channels": len(data["indices"]), "created_channels": len(_created(data))}


def stored_channels(action) -> set[tuple[str, int]] | None:
    """(data_path, array_index) of every channel overlap changed or created; None when there is no backup."""
    if not has_backup(action):
        return None
    data = action[PROP]
    return set(zip(data["paths"].split("\n"), data["indices"])) | set(_created(data))


def _created(data) -> list[tuple[str, int]]:
    paths = data.get("created_paths", "")
    return list(zip(paths.split("\n"), data["created_indices"])) if paths else []


def save_backup(action, slot, fcurves: list, keys: list[dict] | None = None, created: list = (),
                created_groups: list[str] = ()) -> None:
    """Keep the current state of ``fcurves`` (all of one slot of ``action``) as the originals.

    ``keys``: their key arrays when the caller has just read them (``read_keys``), so they are not read twice.
    ``created``: (data_path, index) of channels overlap adds, and ``created_groups`` the channel groups it adds
    for them: reset deletes both.
    """
    keys = keys if keys is not None else [read_keys(fc) for fc in fcurves]
    data = {
        "schema": SCHEMA,
        "tool_version": __version__,
        "slot": compat.slot_identifier(slot) or "",
        "paths": "\n".join(fc.data_path for fc in fcurves),
        "indices": [fc.array_index for fc in fcurves],
        "counts": [len(k["co"]) for k in keys],
        "color": np.array([tuple(fc.color) for fc in fcurves], dtype=np.float64).ravel().tolist(),
        "keys": {},
        "created_paths": "\n".join(path for path, _ in created),
        "created_indices": [index for _, index in created],
        "created_groups": "\n".join(created_groups),
    }
    for name in STRING_SETTINGS:
        data[name] = "\n".join(getattr(fc, name) for fc in fcurves)
    for name in BOOL_SETTINGS:
        data[name] = [int(getattr(fc, name)) for fc in fcurves]
    for name, (_width, dtype) in KEY_FIELDS.items():
        joined = np.concatenate([k[name].ravel() for k in keys]) if keys else np.empty(0)
        # numpy arrays become ID property arrays in one copy (doubles 'd', ints 'i': as lists of them would)
        data["keys"][name] = np.ascontiguousarray(joined, dtype=np.float64 if dtype == np.float64 else np.int32)
    action[PROP] = data


def restore_backup(action) -> list[str]:
    """Write the stored originals back exactly and remove the backup. Returns the channel ids restored."""
    data = action[PROP]
    slot = compat.find_slot(action, data.get("slot") or None)
    existing = fcurve_index(compat.action_fcurves(action, slot))
    paths = data["paths"].split("\n")
    indices = list(data["indices"])
    counts = np.asarray(list(data["counts"]), dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)])
    arrays = {name: _array(data["keys"][name]) for name in KEY_FIELDS}
    settings = {name: data[name].split("\n") for name in STRING_SETTINGS}
    bools = {name: list(data[name]) for name in BOOL_SETTINGS}
    colors = np.asarray(list(data["color"]), dtype=np.float64).reshape(-1, 3)
    restored = []
    for i, (path, index) in enumerate(zip(paths, indices)):
        fcurve = existing.get((path, index))
        if fcurve is None:
            raise RuntimeError(f"channel {path}[{index}] of the backup is gone from action {action.name!r}")
        keys = {}
        for name, (width, dtype) in KEY_FIELDS.items():
            chunk = arrays[name][starts[i] * width: starts[i + 1] * width].astype(dtype)
            keys[name] = chunk.reshape(-1, width) if width > 1 else chunk
        # Settings first: setting some of them (extrapolation) makes Blender recompute
        # handles, which would nudge the restored aligned handles.
        for name in STRING_SETTINGS:
            setattr(fcurve, name, settings[name][i])
        for name in BOOL_SETTINGS:
            setattr(fcurve, name, bool(bools[name][i]))
        fcurve.color = colors[i]
        write_keys(fcurve, keys, recalc_handles=False)
        restored.append(f"{path}[{index}]")
    groups = set(filter(None, data.get("created_groups", "").split("\n")))
    for path, index in _created(data):
        fcurve = existing.get((path, index))
        if fcurve is not None:  # deleted by hand since: nothing to take back
            compat.remove_fcurve(action, slot, fcurve, drop_group=fcurve.group is not None and fcurve.group.name in groups)
        restored.append(f"{path}[{index}]")
    del action[PROP]
    return restored


def _array(prop) -> np.ndarray:
    """An ID property array as numpy (one copy through the buffer protocol), or a list-like one value by value."""
    try:
        return np.array(memoryview(prop))
    except TypeError:
        return np.asarray(prop.to_list() if hasattr(prop, "to_list") else list(prop))
