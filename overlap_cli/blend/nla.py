"""NLA strips that play a processed action: their ranges follow the action's new keys (and reset puts them back)."""

from __future__ import annotations

import math

import bpy

from . import compat

EPS = 1e-4  # frames


def key_range(action, slot, read: frozenset = frozenset(), read_frames=None) -> tuple[float, float] | None:
    """First and last key frame over the F-Curves of ``slot`` of ``action`` (None without keys).

    ``read``: F-Curves whose keys the caller has read, their frames all in the array ``read_frames``: only the
    other F-Curves are asked for their range (a whole rig's curves are one min and max).
    """
    ranges = [fc.range() for fc in compat.action_fcurves(action, slot) if fc not in read and len(fc.keyframe_points)]
    if read_frames is not None and len(read_frames):
        ranges.append((float(read_frames.min()), float(read_frames.max())))
    return (min(r[0] for r in ranges), max(r[1] for r in ranges)) if ranges else None


def strips_of(obj, action) -> list[tuple[object, object]]:
    """(track, strip) of every NLA strip on ``obj`` that plays ``action``."""
    anim = obj.animation_data
    if anim is None:
        return []
    return [(track, strip) for track in anim.nla_tracks for strip in track.strips if strip.action == action]


def follow(obj, action, before: tuple[float, float], after: tuple[float, float]) -> tuple[list[dict], list[str]]:
    """Widen each strip of ``obj`` playing ``action`` from the keys' range ``before`` to ``after`` (frames).

    A strip that played all of ``before`` is widened so it plays all of ``after``, to whole frames
    (its start moved back with it, so every key keeps its time in the scene); a
    strip the animator clipped inside ``before`` is left as it is. Either way a
    processed frame that still does not play is a warning naming the strip.
    Returns what changed (for the backup: ``restore``) and the warnings.
    """
    changes, warnings = [], []
    # Widened to whole frames: a strip starting at a fraction maps scene to action time in float32 a hair early
    # (scene frame 8 played the action at 7.9999995), so a stepped or constant curve played its previous step.
    wide = (math.floor(after[0] + EPS), math.ceil(after[1] - EPS))
    for track, strip in strips_of(obj, action):
        old = {"object": obj.name, "track": track.name, "strip": strip.name,
               "action_frame_start": strip.action_frame_start, "action_frame_end": strip.action_frame_end,
               "frame_start": strip.frame_start, "frame_end": strip.frame_end}
        where = f"NLA strip {strip.name!r} (track {track.name!r} of {obj.name!r})"
        if strip.action_frame_end >= before[1] - EPS and after[1] > strip.action_frame_end + EPS:
            strip.action_frame_end = wide[1]
        if strip.action_frame_start <= before[0] + EPS and after[0] < strip.action_frame_start - EPS:
            shift = (strip.action_frame_start - wide[0]) * strip.scale
            start = strip.frame_start - shift
            strip.frame_start_ui = start  # moves the strip back, keeping its length ...
            strip.action_frame_start = wide[0]  # ... then lengthens it at the front: its end stays
        if any(abs(getattr(strip, k) - v) > EPS for k, v in old.items() if isinstance(v, float)):
            changes.append(old)
        plays = (strip.action_frame_start - EPS, strip.action_frame_end + EPS)
        if after[0] < plays[0] or after[1] > plays[1]:
            warnings.append(f"{where} plays action frames {strip.action_frame_start:g}-{strip.action_frame_end:g}: "
                            f"processed keys at {after[0]:g}-{after[1]:g} outside it do not play")
    return changes, warnings


def restore(changes: list[dict]) -> None:
    """Put strips back as ``follow`` found them."""
    for old in changes:
        obj = bpy.data.objects.get(old["object"])
        track = obj.animation_data.nla_tracks.get(old["track"]) if obj and obj.animation_data else None
        strip = track.strips.get(old["strip"]) if track else None
        if strip is None:
            continue  # removed by hand since: nothing to put back
        strip.action_frame_start, strip.action_frame_end = old["action_frame_start"], old["action_frame_end"]
        strip.frame_start_ui = old["frame_start"]  # (moves it, keeping the length just restored)
