"""Fit a dense per-frame curve back to a few Bezier keys (msd ``keys: sparse``). Pure numpy.

``sparse_keys`` puts keys at the curve's ends and extrema with free handle
lengths (``free_fit``); loops and the dynamics pass use the greedy Hermite fit:
each segment between two keys gets its handles at exactly 1/3 and 2/3 of the
segment in x, along the slope at each key. Blender evaluates a Bezier segment by
solving x(t) = frame for t and then taking y(t); with handles at the thirds x(t) is
linear in t, so y is a plain cubic in the frame, the cubic Hermite through the two
keys with those slopes. That is what ``hermite`` evaluates, so the fit's error is
the error Blender plays back (plus float32 key storage, about 1e-6 for values
near 1; checked on 4.2 and 5.2). Both handles of a key lie on one line (same slope on
both sides) and are ALIGNED: Blender keeps them when it recomputes handles.
"""

from __future__ import annotations

import functools
import math

from ..curves import HANDLE_ALIGNED, bezier_at, new_keys
from ..lazy import np
from ..rotations import axis_angle_to_quat, euler_to_matrix, quat_to_matrix
from .solvers import frame_slopes

KEY_MODES = ("dense", "sparse")  # a pass's ``keys``: a key per frame, or the fit of this module


def hermite(index: np.ndarray, values: np.ndarray, slopes: np.ndarray) -> np.ndarray:
    """At every frame 0..len(values)-1: the cubic Hermite through the keys at frames ``index`` (sorted, first and last included)."""
    frames = np.arange(len(values), dtype=np.float64)
    seg = np.clip(np.searchsorted(index, frames, side="right") - 1, 0, len(index) - 2)
    a, b = index[seg], index[seg + 1]
    length = (b - a).astype(np.float64)
    u = (frames - a) / length
    h00, h10 = (1.0 + 2.0 * u) * (1.0 - u) ** 2, u * (1.0 - u) ** 2
    h01, h11 = u * u * (3.0 - 2.0 * u), u * u * (u - 1.0)
    return h00 * values[a] + h10 * length * slopes[a] + h01 * values[b] + h11 * length * slopes[b]


def fit_frames(values: np.ndarray, tolerance: float, cyclic: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Frames (indices into ``values``) of the keys, and the slope per frame used at them.

    Greedy split: start from the two ends, add a key at the frame of largest error
    until no frame is off by more than ``tolerance`` (channel units). It ends: with
    a key on every frame the error is 0. The slopes are the dense curve's own
    (``frame_slopes``; a loop wraps, so its ends get the same slope and the fitted
    loop stays seamless).
    """
    values = np.asarray(values, dtype=np.float64)
    slopes = frame_slopes(values, cyclic)
    index = np.array(sorted({0, len(values) - 1}))
    while len(index) < len(values):
        error = np.abs(hermite(index, values, slopes) - values)
        worst = int(np.argmax(error))
        if error[worst] <= tolerance:
            break
        index = np.insert(index, np.searchsorted(index, worst), worst)
    return index, slopes


@functools.cache
def _grid() -> np.ndarray:
    """Handle lengths tried per segment, as fractions of its length (their sum stays <= 1: Blender then plays the
    segment exactly as given, with no handle correction). Built on first use: no numpy at import (``lazy``)."""
    return np.linspace(0.05, 0.95, 19)


def _bezier_frames(x0, h1, h2, x1, y0, m0, m1, y1, frames: np.ndarray) -> np.ndarray:
    """Values at ``frames`` (T,) of Bezier segments with handle x-lengths ``h1``, ``h2`` along slopes ``m0``,
    ``m1`` (arrays broadcast together, shape ``C``), evaluated as Blender does (``curves.bezier_at``): ``C + (T,)``."""
    h1, h2 = h1[..., None], h2[..., None]
    px = [np.full_like(h1, x0), x0 + h1, x1 - h2, np.full_like(h1, x1)]
    py = [np.full_like(h1, y0), y0 + m0[..., None] * h1, y1 - m1[..., None] * h2, np.full_like(h1, y1)]
    return bezier_at(px, py, frames, iterations=8, newton=3)[0]


def _fit_segment(values, ta: float, ya: float, ma, tb: float, yb: float, mb):
    """The handle x-lengths of the segment from key (ta, ya, slope ma) to key (tb, yb, mb) that play closest to
    ``values`` at the whole frames strictly between them (max error), that error, and those frames.

    ``ma`` and ``mb`` may be arrays of candidate slopes (broadcast together, shape (S,)): the lengths and errors
    are then (S,) arrays, one segment per candidate; for plain floats, (1,) arrays.
    """
    ma, mb = np.broadcast_arrays(np.atleast_1d(np.asarray(ma, dtype=np.float64)),
                                 np.atleast_1d(np.asarray(mb, dtype=np.float64)))
    span, count = tb - ta, len(ma)
    frames = np.arange(math.floor(ta) + 1, math.ceil(tb), dtype=np.float64)
    if not len(frames):
        return np.full(count, span / 3), np.full(count, span / 3), np.zeros(count), frames
    wanted = values[frames.astype(int)]
    grid = _grid()
    f1, f2 = np.meshgrid(grid, grid, indexing="ij")
    keep = f1 + f2 <= 1.0
    f1, f2 = f1[keep][None], f2[keep][None]  # (1, G): every candidate starts from the same grid
    rows = np.arange(count)
    best_h1, best_h2, best_error = np.zeros(count), np.zeros(count), np.full(count, np.inf)
    for level in range(3):  # a grid, then two finer grids around each candidate's best
        h1, h2 = f1 * span, f2 * span
        error = np.abs(_bezier_frames(ta, h1, h2, tb, ya, ma[:, None], mb[:, None], yb, frames) - wanted).max(axis=-1)
        error = np.where(f1 + f2 <= 1.0, error, np.inf)  # (S, G)
        at = (rows, np.argmin(error, axis=1))
        better = error[at] < best_error
        best_h1 = np.where(better, np.broadcast_to(h1, error.shape)[at], best_h1)
        best_h2 = np.where(better, np.broadcast_to(h2, error.shape)[at], best_h2)
        best_error = np.where(better, error[at], best_error)
        offsets = (grid[1] - grid[0]) / (4 ** (level + 1)) * np.arange(-4, 5)
        g1 = np.clip(best_h1[:, None] / span + offsets, 0.01, 0.99)
        g2 = np.clip(best_h2[:, None] / span + offsets, 0.01, 0.99)
        f1, f2 = np.repeat(g1, len(offsets), axis=1), np.tile(g2, (1, len(offsets)))  # meshgrid "ij", raveled
    return best_h1, best_h2, best_error, frames


def extrema(values: np.ndarray) -> np.ndarray:
    """Indices of the end points and of every local extremum (the middle of a flat top) of ``values``."""
    step = np.sign(np.diff(values))
    nonzero = np.flatnonzero(step)
    turns = [0, len(values) - 1]
    for i, j in zip(nonzero[:-1], nonzero[1:]):
        if step[i] != step[j]:  # the run i+1 .. j is an extremum (a plateau when longer than one)
            turns.append((i + 1 + j) // 2)
    return np.array(sorted(set(turns)))


def _peak(values: np.ndarray, i: int) -> tuple[float, float]:
    """Where between frames the extremum near sample ``i`` lies, and its value: the parabola through i-1, i, i+1."""
    y0, y1, y2 = values[i - 1], values[i], values[i + 1]
    curvature = y0 - 2.0 * y1 + y2
    if curvature == 0.0:
        return float(i), float(y1)
    shift = float(np.clip(0.5 * (y0 - y2) / curvature, -0.5, 0.5))
    return i + shift, float(y1 - 0.25 * (y0 - y2) * shift)


def free_fit(values: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                            np.ndarray]:
    """Keys at the ends and at the extrema of ``values`` (at the parabola's peak between frames, flat handles
    there), more where a segment cannot fit; each segment's two handle lengths chosen to play within
    ``tolerance`` at every whole frame. Returns key times (frames from 0), values, slopes, and per segment the
    right and left handle lengths (frames).

    A stretch between two extrema that one segment cannot fit is covered from its start by the longest
    segments that do fit (each end found by bisection over the whole frames, the key there on the curve with
    its slope): the fewest keys when a segment that fits still fits shortened, as a smooth curve's do. Two
    such keys side by side then become one where a key with a slope of its own can do both (``_merge_added``).
    """
    values = np.asarray(values, dtype=np.float64)
    slopes = frame_slopes(values)
    last = len(values) - 1
    keys = {0.0: (values[0], slopes[0]), float(last): (values[last], slopes[last])}
    for i in extrema(values)[1:-1]:
        t, y = _peak(values, int(i))
        keys[t] = (y, 0.0)  # an extremum is where the curve turns: its tangent is flat
    segments = {}

    def fit(ta: float, tb: float, key_b=None):
        """Handle lengths and error of the segment from key ``ta`` to ``tb`` (or a key ``key_b`` there)."""
        h1, h2, error, _frames = _fit_segment(values, ta, *keys[ta], tb, *(key_b or keys[tb]))
        return float(h1[0]), float(h2[0]), float(error[0])

    fixed = sorted(keys)
    for ta, tb in zip(fixed[:-1], fixed[1:]):
        start, (h1, h2, error) = ta, fit(ta, tb)
        while error > tolerance:
            lo, hi = math.floor(start) + 1, math.ceil(tb) - 1  # whole frames strictly inside
            reach, handles = lo, fit(start, float(lo), (values[lo], slopes[lo]))[:2]  # no frame between: fits
            while lo < hi:
                mid = (lo + hi + 1) // 2
                h1, h2, error = fit(start, float(mid), (values[mid], slopes[mid]))
                if error <= tolerance:
                    reach, handles, lo = mid, (h1, h2), mid
                else:
                    hi = mid - 1
            keys[float(reach)] = (values[reach], slopes[reach])
            segments[start] = handles
            start, (h1, h2, error) = float(reach), fit(float(reach), tb)
        segments[start] = (h1, h2)
    _merge_added(values, slopes, keys, segments, set(fixed), tolerance)
    times = np.array(sorted(keys))
    right = np.array([segments[t][0] for t in times[:-1]])
    left = np.array([segments[t][1] for t in times[:-1]])
    return (times, np.array([keys[t][0] for t in times]), np.array([keys[t][1] for t in times]), right, left)


@functools.cache
def _slopes_tried() -> tuple[np.ndarray, np.ndarray]:
    """(key slopes, end leans): a key that replaces two (``_merge_added``) tries the key slopes times the curve's
    own slope at its frame. The curve's first or last key beside it may lean its slope by the end leans times the
    chord between the pair's neighbours, tried with the few (_LEANED) slopes of the new key that fit best unleaned.
    Built on first use: no numpy at import (``lazy``)."""
    return np.linspace(-0.5, 2.5, 13), np.linspace(-0.3, 0.3, 13)


_LEANED = 3


def _merge_added(values, slopes, keys, segments: dict, fixed: set, tolerance: float) -> None:
    """Replace two neighbouring added keys (not in ``fixed``) by one wherever one can do: at a whole frame from 3
    before the first of them to the second, on the curve, its slope free (``_slopes_tried``), with the segments
    to both neighbours within ``tolerance``. A neighbour that is the curve's first or last key may lean its
    slope (``_slopes_tried``): nothing plays beyond it. Changes ``keys`` (time -> value, slope) and ``segments``
    (time -> handle lengths of the segment from it) in place.
    """
    ends = {0.0, float(len(values) - 1)}
    times = sorted(keys)
    i = 1
    while i + 2 < len(times):
        prev, a, b, after = times[i - 1:i + 3]
        merged = None if a in fixed or b in fixed else _one_for_two(values, slopes, keys, prev, a, b, after, ends,
                                                                    tolerance)
        if merged is None:
            i += 1
            continue
        m, (slope_prev, left), (slope_m, right), slope_after = merged
        for t in (a, b):
            del keys[t], segments[t]
        keys[prev] = (keys[prev][0], slope_prev)
        keys[m] = (values[int(m)], slope_m)
        keys[after] = (keys[after][0], slope_after)
        segments[prev], segments[m] = left, right
        times = sorted(keys)  # the new key may merge with the next one too


def _one_for_two(values, slopes, keys, prev: float, a: float, b: float, after: float, ends: set, tolerance: float):
    """The key (frame, the slopes and the two segments' handle lengths) that replaces added keys ``a`` and ``b``
    between keys ``prev`` and ``after`` (see ``_merge_added``), or None. Frames are tried in order until the
    segment from ``prev`` no longer fits with any slope: it only grows from there."""
    (y_prev, m_prev), (y_after, m_after) = keys[prev], keys[after]
    chord = (y_after - y_prev) / (after - prev)
    key_slopes, end_leans = _slopes_tried()
    prev_slopes = m_prev + (end_leans * chord if prev in ends else 0.0)
    after_slopes = m_after + (end_leans * chord if after in ends else 0.0)
    for m in range(max(math.floor(prev) + 1, int(a) - 3), int(b) + 1):
        y, own = values[m], slopes[m] * key_slopes
        error, slope_prev, h1, h2 = _fit_beside(values, (float(m), y, own), (prev, y_prev, m_prev, prev_slopes),
                                                True, tolerance)
        fits = np.flatnonzero(error <= tolerance)
        if not len(fits):
            return None
        error_r, slope_after, h1r, h2r = _fit_beside(values, (float(m), y, own[fits]),
                                                     (after, y_after, m_after, after_slopes), False, tolerance)
        worst = np.maximum(error[fits], error_r)
        k = int(np.argmin(worst))
        if worst[k] <= tolerance:
            s = fits[k]
            return (float(m), (float(slope_prev[s]), (float(h1[s]), float(h2[s]))),
                    (float(own[s]), (float(h1r[k]), float(h2r[k]))), float(slope_after[k]))
    return None


def _fit_beside(values, key: tuple, neighbour: tuple, neighbour_first: bool, tolerance: float):
    """Per candidate slope of a new key: the best segment between it and its neighbour. ``key`` is
    ``(time, value, slopes)`` (candidates (S,)), ``neighbour`` ``(time, value, slope, leaned)``: its own slope,
    and the slopes it may lean to (tried for the ``_LEANED`` best candidates that do not fit within
    ``tolerance`` with its own); ``neighbour_first``: the segment runs from the neighbour to the key. Returns per
    candidate the error, the neighbour's slope and the handle lengths (S,)."""
    (t_key, y_key, key_slopes), (t_next, y_next, own, leaned) = key, neighbour

    def fit(slopes_at_key, slopes_at_neighbour):
        if neighbour_first:
            return _fit_segment(values, t_next, y_next, slopes_at_neighbour, t_key, y_key, slopes_at_key)
        return _fit_segment(values, t_key, y_key, slopes_at_key, t_next, y_next, slopes_at_neighbour)

    h1, h2, error, _ = fit(key_slopes, own)
    chosen = np.full(len(key_slopes), own)
    leaned = np.atleast_1d(leaned)
    if len(leaned) > 1 and (error > tolerance).any():
        off = np.flatnonzero(error > tolerance)  # a candidate that fits already needs no lean
        few = off[np.argsort(error[off], kind="stable")[:_LEANED]]
        lh1, lh2, lerror, _ = fit(np.repeat(key_slopes[few], len(leaned)), np.tile(leaned, len(few)))
        lerror = lerror.reshape(len(few), len(leaned))
        j = np.argmin(lerror, axis=1)
        flat = np.arange(len(few)) * len(leaned) + j
        better = lerror[np.arange(len(few)), j] < error[few]
        better_few = few[better]
        error[better_few], chosen[better_few] = lerror.ravel()[flat[better]], leaned[j[better]]
        h1[better_few], h2[better_few] = lh1[flat[better]], lh2[flat[better]]
    return error, chosen, h1, h2


def sparse_keys(frame_start: int, values: np.ndarray, tolerance: float,
                cyclic: bool = False) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Bezier keys (frames from ``frame_start``) within ``tolerance`` of ``values``, and the curve they play.

    Keys go at the ends and the extrema of the curve, with free handle lengths
    per segment (``free_fit``), so a bouncy result keeps about one key per
    half-swing. A loop instead gets keys by the greedy Hermite fit (handles at the
    thirds) with mirrored handles at its first and last keys (each end's outer
    handle as long as the segment at the other end), so the seam is as smooth as the rest.
    """
    values = np.asarray(values, dtype=np.float64)
    if len(values) < 2:
        return new_keys(frame_start + np.arange(len(values)), values), values.copy()
    if not cyclic:
        return _free_keys(frame_start, values, tolerance)
    index, slopes = fit_frames(values, tolerance, cyclic)
    return keys_at(frame_start, values, index, slopes, cyclic), hermite(index, values, slopes)


def keys_at(frame_start: int, values: np.ndarray, index: np.ndarray, slopes: np.ndarray,
            cyclic: bool = False) -> dict[str, np.ndarray]:
    """Bezier keys at the frames ``index`` of ``values`` (frames from ``frame_start``) with the given slopes,
    handles at the thirds: what ``hermite`` evaluates."""
    times = frame_start + index.astype(np.float64)
    y, m = values[index], slopes[index]
    seg = np.diff(times)
    before = np.r_[seg[-1] if cyclic else seg[0], seg]  # length of the segment each handle reaches into
    after = np.r_[seg, seg[0] if cyclic else seg[-1]]
    keys = new_keys(times, y)
    keys["handle_left"] = np.column_stack([times - before / 3.0, y - m * before / 3.0])
    keys["handle_right"] = np.column_stack([times + after / 3.0, y + m * after / 3.0])
    keys["handle_left_type"] = np.full(len(times), HANDLE_ALIGNED, dtype=np.int32)  # new arrays: defaults are shared
    keys["handle_right_type"] = keys["handle_left_type"].copy()
    return keys


def _free_keys(frame_start: int, values: np.ndarray, tolerance: float) -> tuple[dict[str, np.ndarray], np.ndarray]:
    at, y, slopes, right, left = free_fit(values, tolerance)
    times = frame_start + at
    keys = new_keys(times, y)
    out_len = np.r_[right, right[-1] if len(right) else 1.0]  # the last key's outer handle mirrors its inner one
    in_len = np.r_[left[0] if len(left) else 1.0, left]
    keys["handle_right"] = np.column_stack([times + out_len, y + slopes * out_len])
    keys["handle_left"] = np.column_stack([times - in_len, y - slopes * in_len])
    keys["handle_left_type"] = np.full(len(times), HANDLE_ALIGNED, dtype=np.int32)
    keys["handle_right_type"] = keys["handle_left_type"].copy()
    played = values.copy()
    for k in range(len(at) - 1):
        frames = np.arange(math.floor(at[k]) + 1, math.ceil(at[k + 1]), dtype=np.float64)
        if len(frames):
            played[frames.astype(int)] = _bezier_frames(at[k], right[k:k + 1], left[k:k + 1], at[k + 1], y[k],
                                                        slopes[k], slopes[k + 1], y[k + 1], frames)[0]
    for k, t in enumerate(at):  # keys on whole frames play their own value
        if t == int(t):
            played[int(t)] = y[k]
    return keys, played


# --------------------------------------------------------------------------- a chain's rotations (dynamics)
def local_rotations(mode: str, values: np.ndarray) -> np.ndarray:
    """A bone's rotation channel values ``(F, width)`` in rotation ``mode`` -> the rotation matrices Blender
    composes from them ``(F, 3, 3)``: every channel at once, in the mode's own order (the quaternion and the
    axis normalised, as Blender does when it plays them)."""
    values = np.asarray(values, dtype=np.float64)
    if mode == "QUATERNION":
        return quat_to_matrix(values[:, :4])
    if mode == "AXIS_ANGLE":
        return quat_to_matrix(axis_angle_to_quat(values[:, :4]))
    return euler_to_matrix(values[:, :3], mode)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Degrees between the unit vectors ``a`` and ``b`` along their last axis (atan2: exact near 0 too)."""
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))


def fit_chain(frame_start: int, values: list[np.ndarray], modes: list[str], rest: np.ndarray, tolerance_deg: float,
              cyclic: bool = False) -> tuple[list[list[dict]], np.ndarray]:
    """Sparse keys for a parent-child chain's rotation channels, each bone's channels keyed at the same frames,
    such that every bone's *direction in the world* as the keys play stays within ``tolerance_deg`` of the dense
    result at every whole frame.

    ``values[i] (F, width)`` are bone i's dense channel values in its rotation mode ``modes[i]``; ``rest (N, 3+,
    3+)`` each bone's rest matrix relative to its parent (the chain's first: to the bone above the chain, which
    the dense and the sparse result share, so it cancels out). What plays is measured as Blender composes it:
    each channel the Hermite its keys play (``keys_at``: handles at the thirds along the dense curve's slopes),
    all of a bone's channels composed in its rotation mode, and the rotations multiplied down the chain, so a
    parent's twist error that swings its children counts where it shows — in the children's directions.

    Greedy: while the worst (bone, frame) is off by more than the tolerance, a key is added at that frame to the
    bone, among it and the bones above it that have no key there, whose exact rotation there helps that bone's
    direction most. It ends: with a key at a frame on the bone and all above it, that bone plays exactly there.
    Returns per bone its keys per channel, and the error of every bone at every frame ``(F, N)`` (degrees).
    """
    count, bones = len(values[0]), len(values)
    rest = np.asarray(rest, dtype=np.float64)[:, :3, :3]
    slopes = [np.column_stack([frame_slopes(v[:, c], cyclic) for c in range(v.shape[1])]) for v in values]
    index = [np.array(sorted({0, count - 1})) for _ in range(bones)]
    exact_local = np.stack([rest[i] @ local_rotations(modes[i], values[i]) for i in range(bones)], axis=1)

    def played_local(i: int) -> np.ndarray:
        played = np.column_stack([hermite(index[i], values[i][:, c], slopes[i][:, c])
                                  for c in range(values[i].shape[1])])
        return rest[i] @ local_rotations(modes[i], played)

    def down_chain(local: np.ndarray, world: np.ndarray, start: int = 0) -> np.ndarray:
        """``world`` (F, N, 3, 3) from bone ``start`` down, from ``local``: relative to the chain's parent."""
        for i in range(start, bones):
            world[:, i] = local[:, i] if i == 0 else world[:, i - 1] @ local[:, i]
        return world

    exact_dir = down_chain(exact_local, np.empty_like(exact_local))[..., :, 1]
    local = np.stack([played_local(i) for i in range(bones)], axis=1)
    world = down_chain(local, np.empty_like(local))
    error = _angle_deg(exact_dir, world[..., :, 1])
    while True:
        frame, bone = np.unravel_index(int(np.argmax(error)), error.shape)
        if error[frame, bone] <= tolerance_deg:
            break
        best, best_cos = None, -np.inf  # the candidate whose exact rotation brings the bone nearest (largest cosine)
        for i in range(bone + 1):
            if frame in index[i]:
                continue
            product = world[frame, i - 1] @ exact_local[frame, i] if i else exact_local[frame, 0]
            for m in local[frame, i + 1:bone + 1]:
                product = product @ m
            cos = float(exact_dir[frame, bone] @ product[:, 1])
            if cos > best_cos:
                best, best_cos = i, cos
        if best is None:  # every bone down to it is keyed here: it plays exactly (cannot happen but in rounding)
            break
        index[best] = np.insert(index[best], np.searchsorted(index[best], frame), frame)
        local[:, best] = played_local(best)
        down_chain(local, world, best)  # the bones above it play as they did
        error[:, best:] = _angle_deg(exact_dir[:, best:], world[:, best:, :, 1])
    keys = [[keys_at(frame_start, values[i][:, c], index[i], slopes[i][:, c], cyclic) for c in range(values[i].shape[1])]
            for i in range(bones)]
    return keys, error
