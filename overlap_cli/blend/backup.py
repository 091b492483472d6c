"""The originals of every channel overlap changed, kept inside the .blend, and reset.

Stored as one ID property ``overlap`` on the action: the channels' key arrays
concatenated per attribute (a handful of bulk arrays rather than one property
per key, which is what makes it fast on a whole rig) plus each curve's settings.
Floats are stored as doubles, so float32 key data round-trips exactly.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

from .. import __version__
from ..curves import KEY_FIELDS, parse_bone_path
from ..errors import InputError
from . import compat, nla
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
            "channels": len(data["indices"]), "created_channels": len(_created(data)),
            "config_digest": data.get("config_digest"), "config_path": data.get("config_path")}


def backup_slot(action):
    """The slot the backup of ``action`` belongs to (None before Blender 4.4)."""
    return compat.find_slot(action, action[PROP].get("slot") or None)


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


def restore_backup(action, recreate_missing: bool = False, where: str = "") -> list[str]:
    """Write the stored originals back exactly and remove the backup. Returns the channel ids restored.

    A processed channel deleted since is an InputError, or with ``recreate_missing`` made again from the originals.
    """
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
            if not recreate_missing:
                raise InputError(f"channel {path}[{index}], processed by overlap, was deleted from action "
                                 f"{action.name!r}: pass --discard-edits to restore it from the originals",
                                 where=where)
            parsed = parse_bone_path(path)
            fcurve = compat.new_fcurve(action, slot, path, index, parsed[0] if parsed else "overlap")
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
    nla.restore(json.loads(data.get("nla", "[]")))
    del action[PROP]
    return restored


# What an edit changes: a key's position, interpolation, handle types, easing and key type, and where overlap set
# them itself (not left to Blender's auto handles) its handle positions. Dragging an auto handle in Blender makes
# it aligned or free, so a changed type stands for a moved handle.
FINGERPRINT_FIELDS = ("co", "interpolation", "handle_left_type", "handle_right_type", "easing", "type")
HANDLE_FIELDS = ("handle_left", "handle_right")


def _digest(arrays: dict[str, np.ndarray], with_handles: bool) -> str:
    digest = hashlib.sha1(str(len(arrays["co"])).encode())
    for name in FINGERPRINT_FIELDS + (HANDLE_FIELDS if with_handles else ()):
        dtype = np.float32 if KEY_FIELDS[name][1] == np.float64 else KEY_FIELDS[name][1]
        digest.update(np.ascontiguousarray(arrays[name], dtype=dtype).tobytes())
    return digest.hexdigest()


def _read_fingerprinted(fcurve, with_handles: bool) -> dict[str, np.ndarray]:
    points = fcurve.keyframe_points
    out = {}
    for name in FINGERPRINT_FIELDS + (HANDLE_FIELDS if with_handles else ()):
        width, dtype = KEY_FIELDS[name]
        flat = np.empty(len(points) * width, dtype=np.float32 if dtype == np.float64 else dtype)
        points.foreach_get(name, flat)
        out[name] = flat.reshape(-1, width) if width > 1 else flat
    return out


def record_config(action, digest: str, path: str) -> None:
    """Remember which config processed ``action`` (``Config.digest``, and its path as given), for ``overlap check``."""
    action[PROP]["config_digest"] = digest
    action[PROP]["config_path"] = path


def record_nla(action, changes: list[dict]) -> None:
    """Remember the NLA strips overlap widened for ``action`` (``nla.follow``), for reset."""
    action[PROP]["nla"] = json.dumps(changes)


def record_written(action, fcurves: list, keys: list[dict], computed_handles: list[bool]) -> None:
    """Remember what overlap wrote on ``fcurves`` (their ``keys`` as written; ``computed_handles``: written with
    Blender recomputing handles, so their positions are Blender's), so a later run can tell a hand edit. Nothing
    is read back from Blender."""
    data = action[PROP]
    data["written_paths"] = "\n".join(fc.data_path for fc in fcurves)
    data["written_indices"] = [fc.array_index for fc in fcurves]
    data["written_handles"] = [int(not c) for c in computed_handles]
    data["written_digests"] = "\n".join(_digest(k, not c) for k, c in zip(keys, computed_handles))
    data["written_counts"] = [len(k["co"]) for k in keys]
    data["written_co"] = (np.concatenate([np.asarray(k["co"], dtype=np.float32).ravel() for k in keys])
                          if keys else np.empty(0, dtype=np.float32))


def edited_channels(action, slot) -> list[str]:
    """The channels overlap wrote that changed since, each as ``"<channel> (<what changed>)"``.

    Empty for a backup from before overlap recorded what it wrote.
    """
    data = action[PROP]
    if "written_paths" not in data or not data["written_paths"]:
        return []
    existing = fcurve_index(compat.action_fcurves(action, slot))
    counts = np.asarray(list(data["written_counts"]), dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)]) * 2
    co = _array(data["written_co"]).astype(np.float32)
    handles = list(data["written_handles"])
    edited = []
    for i, (path, index, digest) in enumerate(zip(data["written_paths"].split("\n"), data["written_indices"],
                                                  data["written_digests"].split("\n"))):
        fcurve = existing.get((path, index))
        if fcurve is None:
            edited.append(f"{path}[{index}] (deleted)")
            continue
        current = _read_fingerprinted(fcurve, bool(handles[i]))
        if _digest(current, bool(handles[i])) == digest:
            continue
        was = co[starts[i]:starts[i + 1]].reshape(-1, 2)
        now_co = current["co"]
        if len(was) == len(now_co):
            moved = np.flatnonzero((was != now_co).any(axis=1))
            frames = now_co[moved, 0] if len(moved) else now_co[:, 0]
            what = "keys at frames " + ", ".join(f"{f:g}" for f in frames[:5]) + (" ..." if len(frames) > 5 else "")
            if not len(moved):
                what = "handles or interpolation"
        else:
            gone = sorted(set(was[:, 0].tolist()) ^ set(now_co[:, 0].tolist()))
            what = f"{len(was)} keys -> {len(now_co)}, frames " + ", ".join(f"{f:g}" for f in gone[:5]) + (
                " ..." if len(gone) > 5 else "")
        edited.append(f"{path}[{index}] ({what})")
    return edited


def _array(prop) -> np.ndarray:
    """An ID property array as numpy (one copy through the buffer protocol), or a list-like one value by value."""
    try:
        return np.array(memoryview(prop))
    except TypeError:
        return np.asarray(prop.to_list() if hasattr(prop, "to_list") else list(prop))
