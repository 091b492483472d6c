"""The originals of every channel overlap changed, kept inside the .blend, and reset.

The originals are a copy of the action made before anything changes it (``copy_originals``: one C call, however
big the rig), named ``.overlap.<action>`` (a leading dot hides it from Blender's action menus), with a fake user,
and trimmed to the changed channels once the run is done. The action's ID property ``overlap`` points at it and
says what was changed, created and written. Schema 1 (``overlap.backup/1``, written before overlap kept an action
copy) held the key arrays themselves in that property, concatenated per attribute; it is still restored.

Copies. Blender's ``action.copy()`` (the action editor's duplicate, Shift+D with actions duplicated) copies the ID
property too, so a copy the animator made of a processed action holds overlap's data about another action. Only
the action overlap wrote is ever reset or restored (``is_processed``); a copy is a new animation, its keys the
input as they are. What tells them apart is the copy of originals' ``ORIGINALS_OF``: an ID pointer back to the
action it was made for. A copy of the action duplicates the action's pointer to the originals but not that
pointer back (which is not the copy's own: Blender remaps an ID's pointers to itself in a copy, not those of
another ID), and the pointer follows renames and survives saving and loading (``copied_from``). Resetting the
action removes the overlap data its copies carry, so nothing of overlap stays in the file: a copy's keys are never
touched. Not told apart: a schema 1
backup, and a copy whose originals were removed from a session (the panel's ``purge_discarded``): both count as
the action's own, not a copy.
"""

from __future__ import annotations

import functools
import hashlib
import json
import operator

import numpy as np

from .. import __version__
from ..curves import KEY_FIELDS, channel_id, is_shared, parse_bone_path
from ..errors import InputError
from . import compat, nla
from .fcurves import discard_action, fcurve_index, read_field, read_keys, write_keys

PROP = "overlap"
SCHEMA = "overlap.backup/2"
SCHEMA_ARRAYS = "overlap.backup/1"
SCHEMAS = (SCHEMA, SCHEMA_ARRAYS)  # what this overlap restores
ORIGINALS_OF = "overlap_originals_of"  # ID property of a copy of originals: its action (before: its name)
STRING_SETTINGS = ("extrapolation", "auto_smoothing", "color_mode")
BOOL_SETTINGS = ("lock", "mute", "hide", "select")


def has_backup(action) -> bool:
    """``action`` holds overlap's data: its own, or a copy's (``is_processed`` tells them apart)."""
    return PROP in action.keys()


def copied_from(action) -> str | None:
    """The name of the action overlap processed whose overlap data ``action`` holds as a copy of it (Blender's
    ``action.copy()``, "duplicate" in its menus: ID properties are duplicated), or None when it holds none or its own.

    How a copy is told (the module's docstring, "Copies"): the hidden copy of originals points back at the
    action it was made for (an ID pointer, ``ORIGINALS_OF``): a copy of the action duplicates the action's data,
    pointer to the originals included, but not the originals' pointer back, which survives renaming, saving and
    loading. A backup from before that pointer (its name in ``ORIGINALS_OF``) is a copy's when another action of
    that name points at the same originals; a schema 1 backup (no originals) and one whose originals were deleted
    cannot tell a copy and count as the action's own.
    """
    if not has_backup(action):
        return None
    data = action[PROP]
    originals = data.get("originals") if data.get("schema") != SCHEMA_ARRAYS else None
    if originals is None or ORIGINALS_OF not in originals.keys():
        return None
    owner = originals[ORIGINALS_OF]
    if isinstance(owner, str):  # written before the pointer: the owner's name then
        if owner == action.name:
            return None
        import bpy

        named = bpy.data.actions.get(owner)
        same = named is not None and PROP in named.keys() and named[PROP].get("originals") == originals
        return owner if same else None
    if owner is None:  # the action overlap processed was deleted: this is a copy of it
        return originals.name.removeprefix(".overlap.")
    return None if owner == action else owner.name


def is_processed(action) -> bool:
    """``action`` holds overlap's data about itself: overlap processed it (not a copy of an action it processed)."""
    return has_backup(action) and copied_from(action) is None


def forget_copied(action) -> None:
    """Remove the overlap data a copy of a processed action came with (``copied_from``): it is not the copy's."""
    compat.delete_id_property(action, PROP)


def backup_info(action) -> dict | None:
    """What overlap recorded about ``action`` (None when it did not process it: no data, or a copy's)."""
    if not is_processed(action):
        return None
    data = action[PROP]
    return {"schema": data.get("schema"), "tool_version": data.get("tool_version"), "slot": data.get("slot") or None,
            "channels": len(data["indices"]), "created_channels": len(_created(data)),
            "originals": data["originals"].name if data.get("originals") is not None else None,
            "config_digest": data.get("config_digest"), "config_path": data.get("config_path")}


def backup_slot(action):
    """The slot the backup of ``action`` belongs to (None before Blender 4.4)."""
    return compat.find_slot(action, action[PROP].get("slot") or None)


def stored_channels(action) -> set[tuple[str, int]] | None:
    """(data_path, array_index) of every channel overlap changed or created; None when it did not process
    ``action`` (no backup, or a copy's)."""
    if not is_processed(action):
        return None
    data = action[PROP]
    return set(zip(data["paths"].split("\n"), data["indices"])) | set(_created(data))


def _created(data) -> list[tuple[str, int]]:
    paths = data.get("created_paths", "")
    return list(zip(paths.split("\n"), data["created_indices"])) if paths else []


def copy_originals(action):
    """A hidden copy of ``action`` as it is now, the source of its originals (keep it with ``save_backup`` or
    drop it with ``drop_originals``)."""
    copy = action.copy()
    copy.name = f".overlap.{action.name}"
    copy.use_fake_user = True  # nothing plays it: kept in the file all the same
    copy[ORIGINALS_OF] = action  # a pointer: follows renames, and a copy of the action does not change it
    compat.delete_id_property(copy, PROP)
    return copy


def is_originals(action) -> bool:
    """``action`` is overlap's copy of another action's originals."""
    return ORIGINALS_OF in action.keys()


def drop_originals(copy) -> None:
    """Give up a copy of originals that is not needed (nothing changed, the run failed, or reset)."""
    copy.name = ".overlap-dropped"  # frees ``.overlap.<action>`` for the next copy
    discard_action(copy)


def save_backup(action, slot, originals, channels: list[tuple[str, int]], created: list = (),
                created_groups: list[str] = (), owner=None) -> None:
    """Keep ``originals`` (``copy_originals(action)``, made before anything changed) as the originals of the
    ``channels`` (data_path, index) overlap changes in ``slot`` of ``action``.

    ``created``: (data_path, index) of channels overlap adds, and ``created_groups`` the channel groups it adds
    for them: reset deletes both, and puts back the values their properties have now on ``owner`` (the object
    playing ``action``). ``trim_originals`` then drops what the copy need not keep.
    """
    action[PROP] = {
        "schema": SCHEMA,
        "tool_version": __version__,
        "slot": compat.slot_identifier(slot) or "",
        "originals": originals,
        "paths": "\n".join(path for path, _ in channels),
        "indices": [index for _, index in channels],
        "created_paths": "\n".join(path for path, _ in created),
        "created_indices": [index for _, index in created],
        "created_groups": "\n".join(created_groups),
        # the value each created channel's property had (an unanimated bone's pose): once Blender has played the
        # new keys the pose holds their value, and removing the channels alone would leave the bone there
        "created_values": [_still_value(owner, path, index) for path, index in created],
    }


def _still_value(owner, path: str, index: int) -> float:
    """The value the property of a channel about to be created has on ``owner`` now (nothing animates it yet)."""
    try:
        return float(owner.path_resolve(path)[index])
    except (ValueError, TypeError, IndexError, AttributeError):  # AttributeError: no owner
        return 0.0


def trim_originals(action, kept) -> None:
    """Remove from the copy of originals of ``action`` every F-Curve but ``kept`` (the copy's F-Curves of the
    channels overlap changed, which the caller read the keys from): keeps the file small.

    Call it when nothing reads the originals of unchanged channels any more (end of a run)."""
    copy = action[PROP]["originals"]
    for slot_id in compat.action_slots(copy) or [None]:
        slot = compat.find_slot(copy, slot_id)
        compat.remove_fcurves(copy, slot, [fc for fc in compat.action_fcurves(copy, slot) if fc not in kept])


def restore_backup(action, recreate_missing: bool = False, where: str = "") -> list[str]:
    """Write the stored originals back exactly and remove the backup. Returns the channel ids restored.

    A processed channel deleted since is an InputError, or with ``recreate_missing`` made again from the originals.
    """
    data = action[PROP]
    slot = compat.find_slot(action, data.get("slot") or None)
    existing = fcurve_index(compat.action_fcurves(action, slot))
    copy = _originals_copy(action, where)
    restored = []
    for path, index, keys, settings in (_from_copy(data, copy) if copy is not None else _from_arrays(data)):
        fcurve = existing.get((path, index))
        if fcurve is None:
            if not recreate_missing:
                raise InputError(f"channel {channel_id(path, index)}, processed by overlap, was deleted from action "
                                 f"{action.name!r}: pass --discard-edits to restore it from the originals",
                                 where=where)
            parsed = parse_bone_path(path)
            fcurve = compat.new_fcurve(action, slot, path, index, parsed[0] if parsed else "overlap")
        # Settings first: setting some of them (extrapolation) makes Blender recompute
        # handles, which would nudge the restored aligned handles.
        for name, value in settings.items():
            setattr(fcurve, name, value)
        write_keys(fcurve, keys, recalc_handles=False)
        restored.append(channel_id(path, index))
    created = [(channel_id(path, index), existing.get((path, index))) for path, index in _created(data)]
    compat.remove_fcurves(action, slot, [fc for _cid, fc in created if fc is not None],  # None: deleted by hand
                          frozenset(filter(None, data.get("created_groups", "").split("\n"))))
    restored += [cid for cid, _fc in created]
    _restore_still_values(action, _created(data), list(data.get("created_values", [])))
    nla.restore(json.loads(data.get("nla", "[]")))
    compat.delete_id_property(action, PROP)
    if copy is not None:
        for other in _copies_holding(copy):  # their overlap data describes this action, now reset: it goes, and
            forget_copied(other)  # with it their hold on the originals (their keys are not touched)
        drop_originals(copy)
    return restored


def _copies_holding(originals) -> list:
    """The actions whose overlap data (copied with them from a processed action) points at ``originals``."""
    import bpy

    return [a for a in bpy.data.actions if PROP in a.keys() and a[PROP].get("originals") == originals]


def _restore_still_values(action, created: list[tuple[str, int]], values: list[float]) -> None:
    """Put the properties of the channels overlap created back to the values they had (``created_values``) on
    every object that plays ``action``: nothing animates them any more, so their value is the bone's pose."""
    if len(values) != len(created):  # recorded by an overlap that did not keep them
        return
    import bpy

    for obj in bpy.data.objects:
        anim = obj.animation_data
        if anim is None or not (anim.action == action or any(s.action == action for t in anim.nla_tracks
                                                                for s in t.strips)):
            continue
        for (path, index), value in zip(created, values):
            try:
                obj.path_resolve(path)[index] = value
            except (ValueError, TypeError, IndexError, AttributeError):
                continue  # the bone is gone from this object


def _originals_copy(action, where: str):
    """The copy of originals of ``action`` (None for a schema 1 backup, which holds them itself)."""
    data = action[PROP]
    if data.get("schema") == SCHEMA_ARRAYS:
        return None
    copy = data.get("originals")
    if copy is None:
        raise InputError(f"the originals of action {action.name!r} (hidden action '.overlap.{action.name}') were "
                         "deleted from the file: it cannot be reset", where=where)
    return copy


def _copy_fcurves(data, copy) -> dict:
    return fcurve_index(compat.action_fcurves(copy, compat.find_slot(copy, data.get("slot") or None)))


def _from_copy(data, copy):
    """(data_path, index, key arrays, curve settings) of each changed channel, from the copy of originals."""
    twins = _copy_fcurves(data, copy)
    for path, index in zip(data["paths"].split("\n") if data["paths"] else [], data["indices"]):
        twin = twins[(path, index)]
        settings = {name: getattr(twin, name) for name in STRING_SETTINGS + BOOL_SETTINGS}
        settings["color"] = tuple(twin.color)
        yield path, index, read_keys(twin), settings


def _from_arrays(data):
    """The same from a schema 1 backup: key arrays concatenated per attribute, settings as lists."""
    counts = np.asarray(list(data["counts"]), dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)])
    arrays = {name: _array(data["keys"][name]) for name in KEY_FIELDS}
    strings = {name: data[name].split("\n") for name in STRING_SETTINGS}
    colors = np.asarray(list(data["color"]), dtype=np.float64).reshape(-1, 3)
    for i, (path, index) in enumerate(zip(data["paths"].split("\n"), data["indices"])):
        keys = {}
        for name, (width, dtype) in KEY_FIELDS.items():
            chunk = arrays[name][starts[i] * width: starts[i + 1] * width].astype(dtype)
            keys[name] = chunk.reshape(-1, width) if width > 1 else chunk
        settings = {name: strings[name][i] for name in STRING_SETTINGS}
        settings.update({name: bool(data[name][i]) for name in BOOL_SETTINGS})
        settings["color"] = colors[i]
        yield path, index, keys, settings


# What an edit changes: a key's position, interpolation, handle types, easing and key type, and where overlap set
# them itself (not left to Blender's auto handles) its handle positions. Dragging an auto handle in Blender makes
# it aligned or free, so a changed type stands for a moved handle.
FINGERPRINT_FIELDS = ("co", "interpolation", "handle_left_type", "handle_right_type", "easing", "type")
HANDLE_FIELDS = ("handle_left", "handle_right")


@functools.cache
def _fingerprinted(with_handles: bool, mask: int | None = None) -> tuple[str, ...]:
    """The attributes a fingerprint covers: FINGERPRINT_FIELDS (+ the handles), only those in ``mask``
    (``_mask``) when given."""
    names = FINGERPRINT_FIELDS + (HANDLE_FIELDS if with_handles else ())
    return names if mask is None else tuple(n for n in names if mask >> _FIELD_BIT[n] & 1)


_FIELD_BIT = {name: bit for bit, name in enumerate(KEY_FIELDS)}


@functools.cache
def _mask(names: frozenset[str]) -> int:
    return sum(1 << _FIELD_BIT[n] for n in names)


_CO_BIT = _mask(frozenset(["co"]))  # positions are kept as written (written_co), not fingerprinted


def _digest(arrays, names: tuple[str, ...], per_field: bool = True, stored: dict | None = None) -> str:
    """Fingerprint of attributes ``names`` of ``arrays`` as Blender stores them: a digest of each attribute's
    digest (so the shared default arrays of new keys are hashed once per run, ``_field_digest``; a fingerprint
    made of such arrays only, once); with ``per_field`` False, schema 1's digest of the attributes' bytes one
    after the other. ``stored``: attributes already flat and contiguous as stored (hashed as they are)."""
    parts = [arrays[name] for name in names]
    memo = (per_field, names)
    hit = _digests.get(memo)
    if hit is not None and all(map(operator.is_, hit[0], parts)):  # kept alive, so these are still those arrays
        return hit[1]
    digest = hashlib.sha1(str(len(arrays["co"])).encode())
    for name, values in zip(names, parts):
        if stored and name in stored and per_field:
            digest.update(hashlib.sha1(stored[name]).digest())
        else:
            digest.update(_field_digest(values, name) if per_field else _stored_bytes(values, name))
    if parts and all(map(is_shared, parts)):  # a shared array has one length: the key count is the same too
        _digests[memo] = (parts, digest.hexdigest())
    return digest.hexdigest()


# (per_field, names) -> the shared arrays last fingerprinted with them, and their fingerprint
_digests: dict[tuple, tuple[list, str]] = {}


def _stored_bytes(values: np.ndarray, name: str) -> bytes:
    dtype = np.float32 if KEY_FIELDS[name][1] == np.float64 else KEY_FIELDS[name][1]
    return np.ascontiguousarray(values, dtype=dtype).tobytes()


_field_digests: dict[int, tuple[np.ndarray, bytes]] = {}


def _field_digest(values: np.ndarray, name: str) -> bytes:
    """sha1 of one attribute's stored bytes, remembered for shared arrays (``curves.is_shared``)."""
    if not is_shared(values):
        return hashlib.sha1(_stored_bytes(values, name)).digest()
    hit = _field_digests.get(id(values))
    if hit is None or hit[0] is not values:  # keeping the array alive keeps its id valid
        hit = _field_digests[id(values)] = (values, hashlib.sha1(_stored_bytes(values, name)).digest())
    return hit[1]


def record_config(action, digest: str, path: str) -> None:
    """Remember which config processed ``action`` (``Config.digest``, and its path as given), for ``overlap check``."""
    action[PROP]["config_digest"] = digest
    action[PROP]["config_path"] = path


def record_inputs(action, inputs: dict) -> None:
    """Remember what the run read besides the keys it keeps (``engine.run_inputs``), for ``overlap check``."""
    action[PROP]["inputs"] = json.dumps(inputs)


def recorded_inputs(action) -> dict | None:
    """``record_inputs``' record of ``action`` (None before overlap recorded it)."""
    text = action[PROP].get("inputs") if has_backup(action) else None
    return json.loads(text) if text else None


def keys_digest(fcurves) -> str:
    """A digest of the key positions of ``fcurves`` as Blender stores them, one curve after another: the
    channels a run read and left as they were (``engine.run_inputs``), for ``overlap check``."""
    digest = hashlib.sha1()
    for fc in fcurves:
        digest.update(_stored_bytes(read_field(fc, "co"), "co"))
    return digest.hexdigest()


def created_ids(action) -> set[str]:
    """``<data_path>[<index>]`` of the channels overlap created on ``action`` (none without a backup)."""
    return {channel_id(path, index) for path, index in _created(action[PROP])} if has_backup(action) else set()


def frame_range_before(action) -> tuple[int, int] | None:
    """``action``'s frame range as it was before overlap changed it (``scene.action_frame_range`` of the action
    reset), without resetting it: its first and last key (or a baked curve's sample) over every F-Curve, the
    originals' for the channels overlap changed, none for those it created. None when that cannot be told so (a
    schema 1 backup, or an action whose range Blender does not give that way now: the same reckoning on the action
    as it is is checked against Blender's own ``frame_range`` first)."""
    data = action[PROP]
    if action.use_frame_range:  # set by hand: keys do not move it
        return tuple(int(round(f)) for f in action.frame_range)
    if data.get("schema") == SCHEMA_ARRAYS or data.get("originals") is None:
        return None
    changed = set(zip(data["paths"].split("\n") if data["paths"] else [], data["indices"]))
    created = set(_created(data))
    own_slot = data.get("slot") or None
    twins = _copy_fcurves(data, data["originals"])
    now, before = [np.inf, -np.inf], [np.inf, -np.inf]
    for slot_id in compat.action_slots(action) or [None]:
        ours = not compat.LAYERED or compat.same_slot(action, own_slot, compat.find_slot(action, slot_id))
        for fc in compat.action_fcurves(action, compat.find_slot(action, slot_id)):
            key = (fc.data_path, fc.array_index)
            was = twins.get(key) if ours and key in changed else None if ours and key in created else fc
            for span, curve in ((now, fc), (before, was)):
                # a baked curve's samples count as keys do (Blender's frame_range spans both)
                for points in (curve.keyframe_points, curve.sampled_points) if curve is not None else ():
                    if len(points):
                        span[0], span[1] = min(span[0], points[0].co[0]), max(span[1], points[-1].co[0])
    if not now[0] <= now[1] or not before[0] <= before[1]:
        return None
    now[1] = now[1] if now[1] > now[0] else now[0] + 1.0  # Blender makes an action at least a frame long
    if not np.allclose(now, tuple(action.frame_range), rtol=0.0, atol=1e-4):
        return None
    before[1] = before[1] if before[1] > before[0] else before[0] + 1.0
    return int(round(before[0])), int(round(before[1]))


def record_nla(action, changes: list[dict]) -> None:
    """Remember the NLA strips overlap widened for ``action`` (``nla.follow``), for reset."""
    action[PROP]["nla"] = json.dumps(changes)


def stored_flat(arrays: list[np.ndarray]) -> np.ndarray:
    """Float attribute arrays (e.g. each curve's positions) one after the other, flat, as Blender stores them
    (float32)."""
    if not arrays:
        return np.empty(0, dtype=np.float32)
    return np.concatenate([a.ravel() for a in arrays], dtype=np.float32, casting="same_kind")  # one pass


def record_written(action, channels: list[tuple[str, int]], keys: list, computed_handles: list[bool],
                   written: list[frozenset[str]], positions: np.ndarray, stored: list[dict]) -> None:
    """Remember what overlap wrote on the ``channels`` (data_path, index), so a later run can tell a hand edit:
    their F-Curves hold ``keys`` as written; ``computed_handles``: written with Blender recomputing handles, so
    their positions are Blender's; ``written``: the attributes each now holds from ``keys`` (``write_keys``'s
    answer; the others are the originals'); ``positions``: ``stored_flat`` of their positions, as written;
    ``stored``: per curve, attributes already flat as stored (``write_keys``'s ``stored``).
    Nothing is read back from Blender."""
    data = action[PROP]
    data["written_paths"] = "\n".join(path for path, _ in channels)
    data["written_indices"] = [index for _, index in channels]
    data["written_handles"] = [int(not c) for c in computed_handles]
    data["written_fields"] = [_mask(w) for w in written]
    data["written_digests"] = "\n".join(_digest(k, _fingerprinted(not c, _mask(w) & ~_CO_BIT), stored=s)
                                        for k, c, w, s in zip(keys, computed_handles, written, stored))
    data["written_counts"] = [len(k["co"]) for k in keys]
    data["written_co"] = positions


def edited_channels(action, slot, where: str = "") -> list[str]:
    """The channels overlap wrote that changed since, each as ``"<channel> (<what changed>)"``.

    What overlap wrote is checked against its fingerprint, the attributes it kept against the originals
    (deleted originals are an InputError at ``where``).
    Empty for a backup from before overlap recorded what it wrote.
    """
    data = action[PROP]
    if "written_paths" not in data or not data["written_paths"]:
        return []
    existing = fcurve_index(compat.action_fcurves(action, slot))
    copy = _originals_copy(action, where)
    twins = _copy_fcurves(data, copy) if copy is not None else {}
    counts = np.asarray(list(data["written_counts"]), dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)]) * 2
    co = _array(data["written_co"]).astype(np.float32)
    handles = list(data["written_handles"])
    masks = list(data["written_fields"]) if "written_fields" in data else [None] * len(handles)
    edited = []
    for i, (path, index, digest) in enumerate(zip(data["written_paths"].split("\n"), data["written_indices"],
                                                  data["written_digests"].split("\n"))):
        fcurve = existing.get((path, index))
        if fcurve is None:
            edited.append(f"{channel_id(path, index)} (deleted)")
            continue
        written = _fingerprinted(bool(handles[i]), masks[i])
        kept = tuple(n for n in _fingerprinted(bool(handles[i])) if n not in written)
        current = {name: read_field(fcurve, name) for name in written + kept}
        was = co[starts[i]:starts[i + 1]].reshape(-1, 2)
        now_co = current["co"]
        if copy is None:  # schema 1: the digest covers the keys' positions too
            same = _digest(current, written, per_field=False) == digest
        else:  # the positions as written are kept exactly (written_co)
            same = np.array_equal(was, now_co) and _digest(current, tuple(n for n in written if n != "co")) == digest
        if same and kept:
            original = {name: read_field(twins[(path, index)], name) for name in kept}
            same = all(np.array_equal(current[n], original[n]) for n in kept)
        if same:
            continue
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
        edited.append(f"{channel_id(path, index)} ({what})")
    return edited


def _array(prop) -> np.ndarray:
    """An ID property array as numpy (one copy through the buffer protocol), or a list-like one value by value."""
    try:
        return np.array(memoryview(prop))
    except TypeError:
        return np.asarray(prop.to_list() if hasattr(prop, "to_list") else list(prop))
