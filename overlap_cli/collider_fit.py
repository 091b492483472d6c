"""Colliders from the body: one capsule per deform bone, fitted to the vertices skinned to it. Pure (no bpy): the
Blender side (``blend/skin.py``) reads the points and weights, this fits.

A bone's capsule runs along its rest segment, head to tail; its radius is the ``percentile`` of the distances from
that segment of the vertices weighted ``min_weight`` or more to the bone (the caps count: a vertex beyond an end is
measured to the end). The 90th percentile keeps a few stray vertices (a finger's, a collar's) from swelling the
capsule, where the largest distance would let them; a low one gives a capsule inside the skin.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, replace

import numpy as np

from .model import Capsule

DEFAULT_PERCENTILE = 90.0  # of the distances to the bone segment
DEFAULT_MIN_WEIGHT = 0.5  # a vertex counts for the bones that move it at least this much
MIN_POINTS = 4  # fewer weighted vertices than this fit nothing (a helper bone's stray weights)


def selected(bones, include=("*",), exclude=()) -> list[str]:
    """``bones`` (in their order) matching one ``include`` pattern and no ``exclude`` one (shell-style
    ``fnmatch``, case-sensitive, as the chains' ``exclude``)."""
    def matches(bone, patterns):
        return any(fnmatch.fnmatchcase(bone, p) for p in patterns)
    return [b for b in bones if matches(b, include) and not matches(b, exclude)]


def segment_distances(points: np.ndarray, head: np.ndarray, tail: np.ndarray) -> np.ndarray:
    """Distance of each of ``points (N,3)`` from the segment ``head`` - ``tail`` (a point when they coincide)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    head, tail = np.asarray(head, dtype=np.float64), np.asarray(tail, dtype=np.float64)
    seg = tail - head
    t = np.clip((points - head) @ seg / max(float(seg @ seg), 1e-300), 0.0, 1.0)
    return np.linalg.norm(points - (head + t[:, None] * seg), axis=1)


@dataclass(frozen=True)
class Fit:
    """One bone's outcome: its ``capsule`` (None: skipped, ``why`` says), from ``points`` weighted vertices."""

    bone: str
    capsule: Capsule | None
    points: int
    why: str = ""


def fit_capsule(bone: str, points: np.ndarray, weights: np.ndarray, head, tail, *,
                percentile: float = DEFAULT_PERCENTILE, min_weight: float = DEFAULT_MIN_WEIGHT,
                metres_per_unit: float = 1.0) -> Fit:
    """The capsule of ``bone`` from the vertices ``points (N,3)`` with their ``weights (N,)`` for it, ``head`` and
    ``tail`` the bone's rest segment, all in one space whose rotation and translation are the bone's rest frame's
    (the armature's, in its units). The capsule is in the bone's own space, in metres as a config's colliders are:
    from its head ``(0, 0, 0)`` to its tail ``(0, length, 0)`` (a bone points along its local Y), the radius the
    ``percentile`` (0-100, linear between ranks, numpy's default) of the kept vertices' distances to the
    segment, every length times ``metres_per_unit``."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    kept = points[np.asarray(weights, dtype=np.float64) >= min_weight]
    length = float(np.linalg.norm(np.asarray(tail, dtype=np.float64) - np.asarray(head, dtype=np.float64)))
    if len(kept) < MIN_POINTS:
        return Fit(bone, None, len(kept), f"{len(kept)} vertices weighted {min_weight:g} or more (fewer than "
                                          f"{MIN_POINTS})")
    radius = float(np.percentile(segment_distances(kept, head, tail), percentile))
    if not radius > 0.0:
        return Fit(bone, None, len(kept), "its vertices lie on the bone (radius 0)")
    capsule = Capsule(bone=bone, offset=(0.0, 0.0, 0.0), tail=(0.0, length * metres_per_unit, 0.0),
                      radius=radius * metres_per_unit)
    return Fit(bone, capsule, len(kept))


def clear_of(fit: Fit, head, tail, joints: np.ndarray, *, clearance: float = 0.0,
             metres_per_unit: float = 1.0) -> Fit:
    """``fit`` with its capsule (its bone's rest segment ``head`` - ``tail``) thinned to keep ``clearance``
    (metres: the joints' hit radius) from each of the points ``joints (J,3)`` (same space and units as the
    segment): a collider reaching a chain joint at rest would push the chain off its own rest pose at every step.
    Skipped (``capsule`` None) when that leaves it no radius."""
    if fit.capsule is None or not len(joints):
        return fit
    room = float(segment_distances(joints, head, tail).min()) * metres_per_unit - clearance
    if room >= fit.capsule.radius:
        return fit
    if room <= 0.0:
        return Fit(fit.bone, None, fit.points, "a dynamics chain's joint is on its bone at rest")
    return Fit(fit.bone, replace(fit.capsule, radius=room), fit.points,
               f"thinned from {fit.capsule.radius:.4g} m to clear a dynamics chain's joint at rest")


def _number(value: float) -> str:
    """A length as the YAML gives it: to 0.1 mm, no trailing zeros, no minus zero."""
    text = f"{round(value, 4) + 0.0:.4f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def colliders_yaml(group: str, fits: list[Fit], *, percentile: float, min_weight: float, source: str) -> str:
    """The fitted capsules of ``fits`` as a ``colliders: {group: [...]}`` YAML document a config loader reads
    (``overlap colliders``), one flow mapping per capsule, the skipped bones and the fitting rule (``percentile``,
    ``min_weight``) in comments. ``source`` names the file, armature and meshes."""
    lines = [f"# overlap colliders: fitted from {source}",
             f"# one capsule per deform bone along its rest segment (the bone's space, metres); radius: the "
             f"{percentile:g}th percentile",
             f"# of the distances to the bone of the vertices it moves {min_weight:g} or more. Review, edit and "
             "paste under a config's",
             "# 'colliders:'; delete the bones a dynamics chain simulates (or refit with --exclude).",
             "colliders:", f"  {_quoted(group)}:"]
    for fit in fits:
        c = fit.capsule
        if c is None:
            continue
        lines.append(f"    - {{bone: {_quoted(c.bone)}, offset: [{', '.join(map(_number, c.offset))}], "
                     f"tail: [{', '.join(map(_number, c.tail))}], radius: {_number(c.radius)}}}"
                     f"  # {fit.points} vertices")
    skipped = [f for f in fits if f.capsule is None]
    if skipped:
        lines.append("# skipped: " + "; ".join(f"{f.bone} ({f.why})" for f in skipped))
    return "\n".join(lines) + "\n"


def _quoted(name: str) -> str:
    """A bone name as a YAML double-quoted scalar (any name reads back as written, 'no' and '1e3' included)."""
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'
