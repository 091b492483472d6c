"""Fit a dense per-frame curve back to a few Bezier keys (msd ``keys: sparse``). Pure numpy.

Each segment between two keys gets its handles at exactly 1/3 and 2/3 of the
segment in x, along the slope at each key. Blender evaluates a Bezier segment by
solving x(t) = frame for t and then taking y(t); with handles at the thirds x(t) is
linear in t, so y is a plain cubic in the frame, the cubic Hermite through the two
keys with those slopes. That is what ``hermite`` evaluates, so the fit's error is
the error Blender plays back (plus float32 key storage, about 1e-6 for values
near 1; checked on 4.2 and 5.2). Both handles of a key lie on one line (same slope on
both sides) and are ALIGNED: Blender keeps them when it recomputes handles.
"""

from __future__ import annotations

import numpy as np

from ..curves import HANDLE_ALIGNED, new_keys
from .solvers import frame_slopes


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


def sparse_keys(frame_start: int, values: np.ndarray, tolerance: float,
                cyclic: bool = False) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Bezier keys (frames from ``frame_start``) within ``tolerance`` of ``values``, and the curve they play.

    A loop's first and last keys get mirrored handles (each end's outer handle is
    as long as the segment at the other end), so the seam is as smooth as the rest.
    """
    values = np.asarray(values, dtype=np.float64)
    if len(values) < 2:
        return new_keys(frame_start + np.arange(len(values)), values), values.copy()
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
