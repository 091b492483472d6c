"""The time solver's forcing from the F-Curve itself, segment by segment (msd ``solver: time``). Pure numpy.

``solvers.hermite_inputs`` drives the spring with a cubic through the per-frame
samples, which moves a stepped key's jump, or a linear key's kink, to wherever
the samples put it: with blocking animation the motion then depends on the frame
rate. Here each frame is cut at the curve's keys, and the spring is driven over
each piece by that piece of the curve: constant and linear segments exactly, a
Bezier segment by the cubic matching its exact value and slope at both ends of
the piece (evaluated as Blender does: x(u) = frame solved for u). A frame of ``s' = A s + forcing``: the spring's own
part A is the same for every frame, so pieces compose into one forcing vector.

Curves whose handles Blender has yet to compute or reshapes while evaluating
(handles past the other key), Blender's easing interpolations, and LINEAR
extrapolation are not handled here (``supported``): the sampled Hermite drives those.
"""

from __future__ import annotations

import functools
import math

from ..curves import INTERP_BEZIER, INTERP_CONSTANT, INTERP_LINEAR, Curve, bezier_at
from ..lazy import np
from .solvers import cubic_driven_step


def supported(curve: Curve) -> bool:
    """Whether ``forcing`` can follow ``curve`` exactly (else the caller falls back to the sampled Hermite)."""
    if curve.recalc_handles or curve.key_count < 1 or curve.extrapolation != "CONSTANT":
        return False
    keys = curve.keys
    interp = keys["interpolation"][:-1]
    if not np.isin(interp, (INTERP_CONSTANT, INTERP_LINEAR, INTERP_BEZIER)).all():
        return False
    # Bezier segments whose handles reach past the other key (or backwards) Blender reshapes while it
    # evaluates (BKE_fcurve_correct_bezpart); those are left to the sampled Hermite.
    bezier = interp == INTERP_BEZIER
    span = np.diff(keys["co"][:, 0])
    out = keys["handle_right"][:-1, 0] - keys["co"][:-1, 0]
    back = keys["co"][1:, 0] - keys["handle_left"][1:, 0]
    return bool(((out >= 0) & (back >= 0) & (out + back <= span + 1e-9) | ~bezier).all())


_piece = functools.lru_cache(maxsize=4096)(cubic_driven_step)  # a frame's pieces: (A(h), B(h)), few distinct h


def _bezier_parts(curve: Curve, j: int):
    """Control points of segment j: four (x, y) rows (``supported`` made sure Blender uses them as they are)."""
    keys = curve.keys
    return keys["co"][j], keys["handle_right"][j], keys["handle_left"][j + 1], keys["co"][j + 1]


def _bezier_at(parts, t: float) -> tuple[float, float]:
    """Value and slope (per frame) of a Bezier segment at frame ``t``."""
    y, slope = bezier_at([p[0] for p in parts], [p[1] for p in parts], np.float64(t))
    return float(y), float(slope)


def _cubic_on(curve: Curve, j: int, a: float, b: float) -> np.ndarray:
    """(u, u', u'', u''') at ``a`` of the curve on [a, b], inside segment j (-1: before the first key)."""
    keys = curve.keys
    last = curve.key_count - 1
    if j < 0 or j >= last:  # constant extrapolation
        return np.array([keys["co"][0 if j < 0 else last][1], 0.0, 0.0, 0.0])
    interp = int(keys["interpolation"][j])
    (x0, y0), (x1, y1) = keys["co"][j], keys["co"][j + 1]
    if interp == INTERP_CONSTANT:
        return np.array([y0, 0.0, 0.0, 0.0])
    if interp == INTERP_LINEAR:
        slope = (y1 - y0) / (x1 - x0)
        return np.array([y0 + slope * (a - x0), slope, 0.0, 0.0])
    parts = _bezier_parts(curve, j)
    (ya, ma), (yb, mb) = _bezier_at(parts, a), _bezier_at(parts, b)
    h = b - a
    c2 = (3.0 * (yb - ya) / h - 2.0 * ma - mb) / h
    c3 = (2.0 * (ya - yb) / h + ma + mb) / (h * h)
    return np.array([ya, ma, 2.0 * c2, 6.0 * c3])


def value_at(curve: Curve, t: float) -> float:
    """The curve's value at frame ``t`` as Blender plays it (for what ``supported`` accepts)."""
    times = curve.times
    if curve.cyclic and times[-1] > times[0]:
        period = times[-1] - times[0]
        t = times[0] + (t - times[0]) % period
    j = int(np.searchsorted(times, t, side="right")) - 1
    return float(_cubic_on(curve, j, t, t + 1e-3)[0])


def follows(curve: Curve, frame_start: int, samples: np.ndarray, tolerance: float = 1e-5) -> bool:
    """``supported`` and its values at the whole frames from ``frame_start`` are ``samples`` (as Blender sampled
    them, float32): the curve is the target, so the solver may follow it between frames."""
    if not supported(curve):
        return False
    values = np.array([value_at(curve, frame_start + n) for n in range(len(samples))])
    return bool(np.abs(values - samples).max(initial=0.0) <= tolerance * max(1.0, float(np.abs(samples).max())))


def forcing(curve: Curve, frame_start: int, steps: int, w: float, zeta: float) -> np.ndarray:
    """Per frame n (``frame_start + n`` to the next), the forcing ``b_n`` (steps, 2) of ``s' = A s + b_n``.

    ``w`` is the spring's angular frequency per frame and ``zeta`` its damping ratio.
    A loop (``curve.cyclic``) is followed around: its pieces wrap at the period.
    """
    times = curve.times
    t0, period = float(times[0]), float(times[-1] - times[0])
    loop = curve.cyclic and period > 0
    out = np.zeros((steps, 2))
    for n in range(steps):
        a, b = frame_start + n, frame_start + n + 1
        cuts = [a, b]
        if loop:
            base = math.floor((a - t0) / period)
            for k in (base, base + 1):
                cuts += [t + k * period for t in times if a < t + k * period < b]
        else:
            cuts += [float(t) for t in times if a < t < b]
        cuts = sorted(set(cuts))
        total = np.zeros(2)
        for lo, hi in zip(cuts[:-1], cuts[1:]):
            shift = math.floor((lo - t0) / period) * period if loop else 0.0
            local_lo, local_hi = lo - shift, hi - shift
            j = int(np.searchsorted(times, local_lo, side="right")) - 1
            a_h, b_h = _piece(w, zeta, round(hi - lo, 12))
            total = a_h @ total + b_h @ _cubic_on(curve, j, local_lo, local_hi)
        out[n] = total
    return out
