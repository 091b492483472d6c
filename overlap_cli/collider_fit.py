"""Colliders from the body: one capsule per deform bone, fitted to the vertices skinned to it. Pure (no bpy): the
Blender side (``blend/skin.py``) reads the points and weights, this fits.

A bone's capsule is fitted two ways to the vertices weighted ``min_weight`` or more to it, and the smaller kept:

- along the bone's rest segment, head to tail;
- along the vertices' own axis: the principal axis of their weighted positions (the eigenvector of the largest
  eigenvalue of their weighted covariance) through their weighted centroid, from the ``100 - percentile``-th to the
  ``percentile``-th percentile of the vertices' positions along it (the caps cover the rest).

Either way the radius is the ``percentile`` of the vertices' distances to the segment (the caps count: a vertex
beyond an end is measured to the end). The axis wins when its capsule's volume is at most ``AXIS_GAIN`` of the
rest segment's: a bone whose rest segment runs through its vertices (a limb modelled round its bone) keeps its
rest segment exactly; one whose tail an importer guessed (a glTF file stores no tails) gets a capsule along its
body instead of one round a segment pointing away from it. The capsule is given in the bone's rest frame (its
two ends' offsets), so it follows the bone as it is animated.

The 90th percentile keeps a few stray vertices (a finger's, a collar's) from swelling the capsule, where the
largest distance would let them; a low one gives a capsule inside the skin.
"""

from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass, replace

import numpy as np

from .model import Capsule

DEFAULT_PERCENTILE = 90.0  # of the distances to the bone segment
DEFAULT_MIN_WEIGHT = 0.5  # a vertex counts for the bones that move it at least this much
MIN_POINTS = 4  # fewer weighted vertices than this fit nothing (a helper bone's stray weights)
AXIS_GAIN = 0.9  # the vertices' axis replaces the rest segment when its capsule has at most this of the volume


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


def segment_radius(points: np.ndarray, head, tail, percentile: float) -> float:
    """The ``percentile`` (0-100, linear between ranks, numpy's default) of ``points``' distances to the segment
    ``head`` - ``tail`` (``segment_distances``): the radius of the capsule round it holding that share of them."""
    return float(np.percentile(segment_distances(points, head, tail), percentile))


@dataclass(frozen=True)
class Fit:
    """One bone's outcome: its ``capsule`` (None: skipped, ``why`` says), from ``points`` weighted vertices;
    ``axis`` says which segment it runs along: ``"rest"`` (the bone's) or ``"vertices"`` (their principal axis)."""

    bone: str
    capsule: Capsule | None
    points: int
    why: str = ""
    axis: str = "rest"


def capsule_volume(length: float, radius: float) -> float:
    """The volume of a capsule: a cylinder of ``length`` and ``radius`` and a ball of ``radius`` (its two caps)."""
    return math.pi * radius * radius * (length + 4.0 / 3.0 * radius)


def principal_segment(points: np.ndarray, weights: np.ndarray, percentile: float) -> tuple[np.ndarray, np.ndarray]:
    """The segment along the principal axis of ``points (N,3)`` weighted by ``weights (N,)`` (the eigenvector of
    the largest eigenvalue of their weighted covariance) through their weighted centroid, its ends the
    ``100 - percentile``-th and ``percentile``-th percentiles of the points' positions along that axis (the
    lower first, numpy's linear percentile)."""
    w = np.asarray(weights, dtype=np.float64) / float(np.sum(weights))
    centroid = w @ points
    centred = points - centroid
    _values, vectors = np.linalg.eigh((centred * w[:, None]).T @ centred)
    axis = vectors[:, -1]
    along = centred @ axis
    low, high = sorted(np.percentile(along, [100.0 - percentile, percentile]))
    return centroid + low * axis, centroid + high * axis


def fit_capsule(bone: str, points: np.ndarray, weights: np.ndarray, rest: np.ndarray, length: float, *,
                percentile: float = DEFAULT_PERCENTILE, min_weight: float = DEFAULT_MIN_WEIGHT,
                metres_per_unit: float = 1.0) -> Fit:
    """The capsule of ``bone`` from the vertices ``points (N,3)`` with their ``weights (N,)`` for it, ``rest``
    the bone's rest matrix (4x4, orthonormal: its X, Y and Z axes and its head, as Blender's ``Bone.matrix_local``)
    in the points' space (the armature's, in its units) and ``length`` its rest length (the tail is ``length``
    along Y). The capsule is in the bone's own space, in metres as a config's colliders are: along the rest
    segment, ``(0, 0, 0)`` to ``(0, length, 0)``, or along the vertices' axis where that is smaller (module
    docstring), its ``offset`` the end nearer the head; the radius the ``percentile`` (0-100, linear between
    ranks, numpy's default) of the kept vertices' distances to the segment, every length times
    ``metres_per_unit``."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    weights = np.asarray(weights, dtype=np.float64)
    keep = weights >= min_weight
    kept, kept_weights = points[keep], weights[keep]
    if len(kept) < MIN_POINTS:
        return Fit(bone, None, len(kept), f"{len(kept)} vertices weighted {min_weight:g} or more (fewer than "
                                          f"{MIN_POINTS})")
    rest = np.asarray(rest, dtype=np.float64)
    head, tail = rest[:3, 3], rest[:3, 3] + length * rest[:3, 1]
    radius = segment_radius(kept, head, tail, percentile)
    axis = "rest"
    low, high = principal_segment(kept, kept_weights, percentile)
    along = segment_radius(kept, low, high, percentile)
    if capsule_volume(float(np.linalg.norm(high - low)), along) <= AXIS_GAIN * capsule_volume(length, radius):
        if np.linalg.norm(high - head) < np.linalg.norm(low - head):
            low, high = high, low
        head, tail, radius, axis = low, high, along, "vertices"
    if not radius > 0.0:
        return Fit(bone, None, len(kept), "its vertices lie on one line (radius 0)")
    to_bone = rest[:3, :3].T  # the rest frame is orthonormal: its inverse rotation is its transpose
    ends = [tuple(float(x) * metres_per_unit for x in to_bone @ (p - rest[:3, 3])) for p in (head, tail)]
    if axis == "rest":  # exactly the bone's segment, not its round trip through the frame
        ends = [(0.0, 0.0, 0.0), (0.0, length * metres_per_unit, 0.0)]
    capsule = Capsule(bone=bone, offset=ends[0], tail=ends[1], radius=radius * metres_per_unit)
    return Fit(bone, capsule, len(kept), axis=axis)


def segment_of(capsule: Capsule, rest: np.ndarray, metres_per_unit: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The two ends of ``capsule`` (in its bone's space, metres) in the space of the bone's ``rest`` matrix, in
    that space's units."""
    rest = np.asarray(rest, dtype=np.float64)
    return tuple(rest[:3, :3] @ (np.asarray(p, dtype=np.float64) / metres_per_unit) + rest[:3, 3]
                 for p in (capsule.offset, capsule.tail))


def free_part(length: float, along: np.ndarray, across: np.ndarray, reach: float) -> tuple[float, float] | None:
    """The longest part ``[low, high]`` of the segment ``[0, length]`` of an axis that keeps the points at
    ``along (J,)`` on the axis and ``across (J,)`` off it at least ``reach`` from every one of its points (a
    point blocks the part of the axis within ``sqrt(reach² - across²)`` of its foot); None when none is left."""
    half = np.sqrt(np.maximum(reach * reach - across * across, 0.0))
    blocked = sorted((a - h, a + h) for a, h, c in zip(along, half, across) if c < reach)
    best, start = None, 0.0
    for low, high in blocked + [(length, length)]:
        end = min(low, length)
        if end >= start and (best is None or end - start > best[1] - best[0]):
            best = (start, end)
        start = max(start, high)
        if start > length:
            break
    return best


def clear_of(fit: Fit, rest: np.ndarray, joints: np.ndarray, *, clearance: float = 0.0,
             metres_per_unit: float = 1.0) -> Fit:
    """``fit`` with its capsule (on its bone of ``rest`` matrix, as ``fit_capsule`` takes it) kept ``clearance``
    (metres: the joints' hit radius) from each of the points ``joints (J,3)`` (the rest matrix's space and units):
    a collider reaching a chain joint at rest would push the chain off its own rest pose at every step. Of the
    two ways to clear them, the capsule keeps the larger volume: thinned (its radius the room the nearest joint
    leaves) or shortened (the longest part of its segment ``free_part`` leaves at its radius: a joint beside one
    end, a tail's root beside the hips, costs the capsule that end, not its girth everywhere). Skipped
    (``capsule`` None) when neither leaves anything."""
    if fit.capsule is None or not len(joints):
        return fit
    c, rest = fit.capsule, np.asarray(rest, dtype=np.float64)
    start, end = segment_of(c, rest, metres_per_unit)
    joints = np.asarray(joints, dtype=np.float64).reshape(-1, 3)
    room = float(segment_distances(joints, start, end).min()) * metres_per_unit - clearance
    if room >= c.radius:
        return fit
    length = float(np.linalg.norm(end - start))
    thin = room if room > 0.0 else None
    part = None
    if length > 0.0:
        axis = (end - start) / length
        along = (joints - start) @ axis
        across = np.linalg.norm(joints - start - along[:, None] * axis, axis=1)
        part = free_part(length, along, across, (c.radius + clearance) / metres_per_unit)
    short = None if part is None else (part[1] - part[0]) * metres_per_unit
    if thin is None and short is None:
        return Fit(fit.bone, None, fit.points, "a dynamics chain's joint is on its bone at rest", fit.axis)
    if short is None or (thin is not None and capsule_volume(length * metres_per_unit, thin)
                         > capsule_volume(short, c.radius)):
        return Fit(fit.bone, replace(c, radius=thin), fit.points,
                   f"thinned from {c.radius:.4g} m to clear a dynamics chain's joint at rest", fit.axis)
    to_bone = rest[:3, :3].T
    low, high = (tuple(float(x) * metres_per_unit for x in to_bone @ (start + t * axis - rest[:3, 3]))
                 for t in part)
    return Fit(fit.bone, replace(c, offset=low, tail=high), fit.points,
               f"shortened from {length * metres_per_unit:.4g} m to {short:.4g} m to clear a dynamics chain's joint "
               "at rest", fit.axis)


def _number(value: float) -> str:
    """A length as the YAML gives it: to 0.1 mm, no trailing zeros, no minus zero."""
    text = f"{round(value, 4) + 0.0:.4f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def colliders_yaml(group: str, fits: list[Fit], *, percentile: float, min_weight: float, source: str) -> str:
    """The fitted capsules of ``fits`` as a ``colliders: {group: [...]}`` YAML document a config loader reads
    (``overlap colliders``), one flow mapping per capsule, the skipped bones and the fitting rule (``percentile``,
    ``min_weight``) in comments. ``source`` names the file, armature and meshes."""
    lines = [f"# overlap colliders: fitted from {source}",
             "# one capsule per deform bone (the bone's space, metres: 'offset' and 'tail' are its two ends), along "
             "its rest segment",
             f"# or, where smaller, along its vertices' principal axis (ends: the {100 - percentile:g}th and "
             f"{percentile:g}th percentiles along it); radius:",
             f"# the {percentile:g}th percentile of the distances to that segment of the vertices the bone moves "
             f"{min_weight:g} or more.",
             "# Review, edit and paste under a config's 'colliders:'; delete the bones a dynamics chain simulates "
             "(or refit with --exclude).",
             "colliders:", f"  {_quoted(group)}:"]
    for fit in fits:
        c = fit.capsule
        if c is None:
            continue
        lines.append(f"    - {{bone: {_quoted(c.bone)}, offset: [{', '.join(map(_number, c.offset))}], "
                     f"tail: [{', '.join(map(_number, c.tail))}], radius: {_number(c.radius)}}}"
                     f"  # {fit.points} vertices, "
                     + ("rest segment" if fit.axis == "rest" else "vertices' axis"))
    skipped = [f for f in fits if f.capsule is None]
    if skipped:
        lines.append("# skipped: " + "; ".join(f"{f.bone} ({f.why})" for f in skipped))
    return "\n".join(lines) + "\n"


def _quoted(name: str) -> str:
    """A bone name as a YAML double-quoted scalar (any name reads back as written, 'no' and '1e3' included)."""
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'
