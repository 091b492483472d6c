"""Open and save .blend files safely; find the armature, its action and its bones."""

from __future__ import annotations

import os
import resource
from contextlib import contextmanager
from pathlib import Path

import bpy

from ..curves import parse_bone_path
from ..errors import InputError, OutputError, suggest
from ..files import blend_is_complete, commit, temp_path_for
from ..model import Skeleton
from ..stdio import captured_blender_output
from . import backup, compat
from .fcurves import DISCARDED

# First bytes of a .blend: plain, zstd-compressed (Blender >= 3.0), gzip-compressed (older).
BLEND_MAGICS = (b"BLENDER", b"\x28\xb5\x2f\xfd", b"\x1f\x8b")


def check_blend_file(path: Path) -> None:
    """Refuse what Blender cannot open, before Blender tries (it may print noise or crash on junk)."""
    if not path.exists():
        raise InputError("file not found", where=str(path))
    if path.is_dir():
        raise InputError("is a directory, not a .blend file", where=str(path))
    try:
        with open(path, "rb") as handle:
            head = handle.read(8)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", where=str(path)) from None
    if not head:
        raise InputError("empty file (0 bytes), not a .blend", where=str(path))
    if not head.startswith(BLEND_MAGICS):
        raise InputError("not a .blend file (unknown header)", where=str(path))
    if blend_is_complete(path) is False:
        raise InputError("truncated .blend (it ends before Blender's end marker): the file is incomplete",
                         where=str(path))


def _last_error(text: str) -> str:
    """The most telling line Blender printed: the last one that mentions an error or warning."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    telling = [ln for ln in lines if "error" in ln.lower() or "warning" in ln.lower() or "cannot" in ln.lower()]
    return (telling or lines or [""])[-1]


def open_blend(path: Path) -> None:
    """Load ``path`` as the current Blender file (read only: the file on disk is never written)."""
    check_blend_file(path)
    failure = None
    with captured_blender_output() as said:
        try:
            bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
        except RuntimeError as exc:
            failure = str(exc)
    if failure is not None:
        _refuse_newer(path, header_version(path))
        message = _last_error(failure) or _last_error(said.text) or "Blender could not read it"
        raise InputError(f"Blender cannot open it: {message}", where=str(path))
    # Blender loads some newer files but drops what it does not know: writing one back would lose data.
    _refuse_newer(path, tuple(bpy.data.version[:2]))


def _refuse_newer(path: Path, saved_by: tuple[int, int] | None) -> None:
    running = tuple(bpy.app.version[:2])
    if saved_by and saved_by > running:
        raise InputError(f"saved by Blender {saved_by[0]}.{saved_by[1]}, newer than this Blender "
                         f"{running[0]}.{running[1]}: process it with Blender {saved_by[0]}.{saved_by[1]} or newer",
                         where=str(path))


def header_version(path: Path) -> tuple[int, int] | None:
    """The Blender version in an uncompressed .blend header (``BLENDER-v402``, ``BLENDER17-01v0500``), if readable."""
    with open(path, "rb") as handle:
        head = handle.read(17)
    if not head.startswith(b"BLENDER"):
        return None
    digits = head[7:].split(b"v", 1)[-1] if b"v" in head[7:] else head[9:12]
    digits = bytes(c for c in digits if 48 <= c <= 57)
    if len(digits) == 3:  # 402 -> 4.2
        return int(digits[:1]), int(digits[1:])
    if len(digits) == 4:  # 0500 -> 5.0
        return int(digits[:2]), int(digits[2:])
    return None


def save_blend(target: Path) -> None:
    """Write the current file to ``target`` atomically: temp file beside it, fsync, rename.

    Blender's own save renames files around and never fsyncs; on failure it may
    say "Error: Success". Here a failure leaves the target as it was and no
    temporary file behind.
    """
    temp = temp_path_for(target, ".blend")
    try:
        failure = None
        with captured_blender_output():
            try:
                bpy.ops.wm.save_as_mainfile(filepath=str(temp), copy=True, check_existing=False)
            except RuntimeError as exc:
                failure = exc
        if failure is not None:
            raise OutputError(f"Blender could not write the file: {_real_cause(target, failure)}", where=str(target))
        if not temp.exists() or temp.stat().st_size == 0:
            raise OutputError(f"Blender wrote nothing: {_real_cause(target, None)}", where=str(target))
        if blend_is_complete(temp) is False:
            raise OutputError(f"the write was cut short at {temp.stat().st_size} bytes: {_real_cause(target, None)}",
                              where=str(target))
        try:
            commit(temp, target)
        except OSError as exc:
            raise OutputError(f"cannot write: {exc.strerror}", where=str(target)) from None
    finally:
        temp.unlink(missing_ok=True)
        Path(str(temp) + "@").unlink(missing_ok=True)  # Blender's own intermediate name


def _real_cause(target: Path, exc: Exception | None) -> str:
    """Blender reports a full disk as "Error: Success"; say what is really wrong."""
    folder = target.parent
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if limit != resource.RLIM_INFINITY:
        return f"the file-size limit (ulimit -f) of {limit} bytes was reached"
    if not os.access(folder, os.W_OK):
        return "the output folder is not writable"
    try:
        free = os.statvfs(folder)
        if free.f_bavail * free.f_frsize < 1 << 20:
            return "the disk is full"
    except OSError:
        pass
    text = str(exc).strip() if exc else ""
    return text.splitlines()[-1] if text else "unknown reason (disk full or file-size limit?)"


def fps() -> float:
    """The scene's frame rate in frames per second."""
    render = bpy.context.scene.render
    return render.fps / render.fps_base


def actions() -> list:
    """The file's actions, without overlap's own: copies of originals (``backup.copy_originals``) and discarded
    temporary actions."""
    return [a for a in bpy.data.actions if not backup.is_originals(a) and DISCARDED not in a.keys()]


def armatures() -> list:
    return [ob for ob in bpy.data.objects if ob.type == "ARMATURE"]


@contextmanager
def reference_action(name: str, file: Path | None, where: str):
    """The action ``name``: from this file, or appended from ``file`` for the ``with`` block (then removed)."""
    if file is None:
        action = bpy.data.actions.get(name)
        if action is None:
            raise InputError(f"no reference action {name!r}{suggest(name, [a.name for a in bpy.data.actions])}",
                             where=where)
        yield action
        return
    check_blend_file(file)
    with bpy.data.libraries.load(str(file), link=False) as (source, target):
        if name not in source.actions:
            raise InputError(f"no action {name!r} in the reference file{suggest(name, list(source.actions))}",
                             where=str(file))
        target.actions = [name]
    appended = target.actions[0]
    try:
        yield appended
    finally:
        bpy.data.actions.remove(appended)


def label(ob) -> str:
    """An object's name, saying where it comes from when that is not this file: ``Rig (override of Rig from
    //../lib/char.blend)``, ``Rig (linked from //lib.blend)``."""
    override = ob.override_library
    if ob.library is None and override is not None and override.reference is not None:
        reference = override.reference
        source = f" from {reference.library.filepath}" if reference.library else ""
        return f"{ob.name} (override of {reference.name}{source})"
    if ob.library is not None:
        return f"{ob.name} (linked from {ob.library.filepath})"
    return ob.name


def missing_libraries() -> list[str]:
    """One line per library the file links that Blender could not find."""
    return [f"library {lib.filepath} is missing (looked for at "
            f"{os.path.normpath(bpy.path.abspath(lib.filepath, library=lib.library))})"
            for lib in bpy.data.libraries if lib.is_missing]


def find_armature(name: str | None, where: str):
    """The named armature object of this file (an override rather than its linked original), or its only one.

    ``where`` names the config key. A linked armature cannot be processed: that is an error naming its library.
    """
    local = [ob for ob in armatures() if ob.library is None]
    if name is None:
        if len(local) != 1:
            names = ", ".join(label(a) for a in local) or "none"
            raise InputError(f"{_blend_name()} has {len(local)} armatures ({names}): name one with 'armature:'",
                             where=where)
        return local[0]
    ob = next((o for o in bpy.data.objects if o.name == name and o.library is None), None)
    if ob is None:
        linked = next((o for o in bpy.data.objects if o.name == name), None)
        if linked is not None:
            raise InputError(f"{label(linked)} is read-only: make a library override of it first", where=where)
        raise InputError(f"no object {name!r} in {_blend_name()}{suggest(name, [a.name for a in local])}",
                         where=where)
    if ob.type != "ARMATURE":
        raise InputError(f"object {name!r} is a {ob.type.lower()}, not an armature", where=where)
    return ob


def playing_warnings(armature, action, name: str) -> list[str]:
    """A warning when ``armature`` plays ``action`` neither as its active action nor in an NLA strip."""
    anim = armature.animation_data
    if anim is None or anim.action == action:
        return []
    if any(strip.action == action for track in anim.nla_tracks for strip in track.strips):
        return []
    active = f"its active action is {anim.action.name!r}" if anim.action else "it has no active action"
    return [f"armature {name} does not play action {action.name!r} ({active} and no NLA strip plays it): "
            "the result shows once the action is assigned"]


def find_action(armature, name: str | None, where: str):
    """The named action, or the armature's active one. Returns (action, slot-or-None)."""
    anim = armature.animation_data
    if name is None:
        if anim is None or anim.action is None:
            raise InputError(f"armature {armature.name!r} has no active action: name one with 'action:'", where=where)
        return anim.action, compat.assigned_slot(anim)
    action = bpy.data.actions.get(name)
    if action is None:
        raise InputError(f"no action {name!r} in {_blend_name()}{suggest(name, [a.name for a in bpy.data.actions])}",
                         where=where)
    slot = compat.assigned_slot(anim) if anim is not None and anim.action == action else None
    if slot is None and compat.LAYERED:
        slot = next((s for s in action.slots if s.target_id_type == "OBJECT"), None) or compat.legacy_slot(action)
    return action, slot  # legacy_slot: a 4.2 action nothing ever played (a script's) has one slot of no ID type


def _blend_name() -> str:
    return Path(bpy.data.filepath).name or "the file"


def skeleton_of(armature) -> Skeleton:
    parents = {}
    for bone in armature.data.bones:  # one pass: a production rig has ~700 bones, each attribute an RNA read
        parent = bone.parent
        parents[bone.name] = parent.name if parent else None
    return Skeleton(tuple(parents), parents)


def keyed_channels(fcurves, counted=None) -> list[tuple[object, object, tuple[str, str, str], int]]:
    """The bone channels of ``fcurves`` that have keys: (F-Curve, its twin in ``counted``, (data path, bone,
    property), key count), the keys counted on ``counted`` (F-Curves in the same order, e.g. a copy of the action;
    default ``fcurves`` itself)."""
    out = []
    for fc, twin in zip(fcurves, fcurves if counted is None else counted, strict=True):
        path = fc.data_path
        parsed = parse_bone_path(path)
        count = len(twin.keyframe_points) if parsed is not None else 0
        if count:
            out.append((fc, twin, (path, *parsed), count))
    return out


def keyed_bones(fcurves) -> set[str]:
    """Bones with at least one key in ``fcurves``."""
    return {bone for _fc, _twin, (_path, bone, _prop), _count in keyed_channels(fcurves)}


def action_frame_range(action) -> tuple[int, int]:
    """The frames ``action``'s keys span, as Blender gives them (clamped to its frame limits: keys past the last
    frame give a reversed range, which ``playable_frame_range`` refuses)."""
    start, end = action.frame_range
    return int(round(start)), int(round(end))


def playable_frame_range(action, where: str) -> tuple[int, int]:
    """``action_frame_range``, refused (InputError) when Blender cannot play it: keys past its last frame."""
    start, end = action_frame_range(action)
    if start > end:
        raise InputError(f"action {action.name!r} is keyed from frame {start}, past Blender's last frame ({end}): "
                         "Blender cannot play it; move its keys into range or give a frame_range", where=where)
    return start, end
