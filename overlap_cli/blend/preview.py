"""The joints of processed chains as Blender plays them, after overlap and before it, for previews.

After is the file as it is; before is the same file with every processed action put back to its originals
(``backup.restore_backup``, overlap's exact reset) in memory. That changes the open file: call it only once the
file is saved (``overlap apply``) or when it is never saved (``overlap preview``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..curves import parse_bone_path
from ..preview import Trails
from . import backup, scene
from .rig import BlenderRig


@dataclass
class TrailTarget:
    """One armature to sample: its object, the action and slot it processes, ``chains`` (``{name: bones}``, root
    first) and the whole frames ``frame_range`` (first, last)."""

    obj: object
    action: object
    slot: object
    label: str
    chains: dict[str, list[str]]
    frame_range: tuple[int, int]


def processed_targets(where: str) -> list[TrailTarget]:
    """Every action of the open file overlap processed, on the armature that plays it (its active action or an
    NLA strip's; else the only local armature holding the processed bones), with the bones of the channels it
    changed or created grouped into chains (a processed bone whose parent is processed continues its parent's
    chain while that parent has no other processed child), named by their root bone."""
    out = []
    local = [obj for obj in scene.armatures() if obj.library is None]
    for action in scene.actions():
        if not backup.is_processed(action):
            continue
        bones = {parse_bone_path(path)[0] for path, _i in backup.stored_channels(action) if parse_bone_path(path)}
        players = [obj for obj in local if _plays(obj, action)] or [
            obj for obj in local if bones and bones <= set(obj.data.bones.keys())]
        if len(players) != 1 or not bones:
            continue
        obj = players[0]
        out.append(TrailTarget(obj, action, backup.backup_slot(action), scene.label(obj),
                               _chains_of(obj, bones & set(obj.data.bones.keys())), shown_range(action)))
    return out


def shown_range(action, given: tuple[int, int] | None = None) -> tuple[int, int]:
    """The frames a preview of processed ``action`` shows: its keys' range now, widened to its range before
    overlap and to ``given`` (the run's frame range), so a delayed settle or a pass's frames are all in view."""
    ranges = [scene.action_frame_range(action), backup.frame_range_before(action), given]
    ranges = [r for r in ranges if r is not None]
    return min(r[0] for r in ranges), max(r[1] for r in ranges)


def _plays(obj, action) -> bool:
    anim = obj.animation_data
    return anim is not None and (anim.action == action or any(strip.action == action for track in anim.nla_tracks
                                                               for strip in track.strips))


def _chains_of(obj, bones: set[str]) -> dict[str, list[str]]:
    chains = {}
    for bone in obj.data.bones:  # parents before children
        if bone.name not in bones or (bone.parent is not None and bone.parent.name in bones
                                      and _only_processed_child(bone.parent, bones)):
            continue
        run = [bone]
        while True:
            children = [c for c in run[-1].children if c.name in bones]
            if len(children) != 1:
                break
            run.append(children[0])
        chains[bone.name] = [b.name for b in run]
    return chains


def _only_processed_child(parent, bones: set[str]) -> bool:
    return sum(c.name in bones for c in parent.children) == 1


def sample_trails(targets: list[TrailTarget], step: int = 1, phase=None) -> list[Trails]:
    """Each target's joints at every ``step``-th whole frame of its range (its last frame included), after and then
    before: every processed action of ``targets`` is restored to its originals in between (the open file changes;
    see the module docstring). Positions are world metres (Blender units times the scene's Unit Scale).

    ``phase(name)``, if given, is called with ``"after"`` before the originals are restored and with ``"before"``
    after, for work on each state of the file (the animated preview's renders)."""
    frames = [frame_steps(t.frame_range, step) for t in targets]
    after = [_joints(t, f) for t, f in zip(targets, frames)]
    if phase is not None:
        phase("after")
    restored = set()
    for target in targets:
        if target.action.as_pointer() not in restored and backup.is_processed(target.action):
            backup.restore_backup(target.action, recreate_missing=True)  # in memory, never saved
            restored.add(target.action.as_pointer())
    before = [_joints(t, f) for t, f in zip(targets, frames)]
    if phase is not None:
        phase("before")
    return [Trails(t.label, f, tuple((c, n) for c, names in t.chains.items() for n in _joint_names(names)),
                   b, a) for t, f, b, a in zip(targets, frames, before, after)]


def frame_steps(frame_range: tuple[int, int], step: int) -> np.ndarray:
    """Every ``step``-th whole frame from the first of ``frame_range`` (first, last), and the last one."""
    start, end = frame_range
    frames = np.arange(start, end + 1, max(1, step), dtype=np.float64)
    return frames if frames[-1] == end else np.append(frames, float(end))


def _joint_names(bones: list[str]) -> list[str]:
    return [*bones, f"{bones[-1]} tail"]


def _joints(target: TrailTarget, frames: np.ndarray) -> np.ndarray:
    """(frames, joints, 3): per chain, each bone's head, then its last bone's tail, in world metres."""
    rig = BlenderRig(target.obj, target.action, target.slot)
    bones = list(dict.fromkeys(b for names in target.chains.values() for b in names))
    world = rig.evaluate(frames, bones, []).world  # (frames, bones, 4, 4): object world @ pose matrix
    column = {b: i for i, b in enumerate(bones)}
    out = []
    for names in target.chains.values():
        for name in names:
            out.append(world[:, column[name], :3, 3])
        last = names[-1]
        tail = np.array([0.0, target.obj.data.bones[last].length, 0.0, 1.0])  # the tail in the bone's own space
        out.append((world[:, column[last]] @ tail)[:, :3])
    return np.stack(out, axis=1) * rig.metres_per_unit
