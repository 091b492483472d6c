"""Curves played at whole frames without Blender: what ``overlap fit`` scores its candidates with. Pure (no bpy).

``play(curves, start, end)`` has the pipeline's sampler signature (``pipeline.Sampler``). It follows what Blender
does when a curve is written and played: the handles of auto, auto-clamped and vector keys of a curve whose handles
Blender still computes (``Curve.recalc_handles``) are computed as ``BKE_fcurve_handles_recalc`` does, by the
curve's own auto smoothing (``Curve.auto_smoothing``: "Continuous Acceleration" solves the handle heights along
the curve, "None" sets each key's from its neighbours; the first and last keys' auto handles flat under constant
extrapolation), handles that
overlap in time are shortened as ``BKE_fcurve_correct_bezpart`` does, and each segment is played by its
interpolation (constant, linear, Bezier; Blender's easing curves are played as linear). A looping curve repeats
its first-to-last-key span. Blender computes in float32, this in float64: the two agree to about 1e-6 of a
channel's values, which is why the fit's final parameters are scored again through Blender.
"""

from __future__ import annotations

from .curves import (
    HANDLE_AUTO,
    HANDLE_AUTO_CLAMPED,
    HANDLE_VECTOR,
    INTERP_BEZIER,
    INTERP_CONSTANT,
    Curve,
    bezier_at,
)
from .lazy import np

_AUTO = (HANDLE_AUTO, HANDLE_AUTO_CLAMPED)
_HANDLE_FACTOR = 2.5614  # Blender's auto handle length: a neighbour's distance over this


def play(curves: list[Curve], start: int, end: int) -> np.ndarray:
    """Each curve's value at every whole frame ``start..end``: an array (len(curves), end - start + 1). The
    frames between keys of all the curves are evaluated together (one Bezier solve for all)."""
    frames = np.arange(start, end + 1, dtype=np.float64)
    out = np.empty((len(curves), len(frames)))
    queries = []
    for i, curve in enumerate(curves):
        out[i], query = _prepare(curve, frames)
        if query is not None:
            queries.append((i, *query))
    if queries:
        values = _segments(*(np.concatenate([q[k] for q in queries]) for k in range(2, 8)))
        at = 0
        for i, inside, *parts in queries:
            count = len(parts[-1])
            out[i, inside] = values[at:at + count]
            at += count
    return out


def curve_values(curve: Curve, frames: np.ndarray) -> np.ndarray:
    """``curve`` played at ``frames`` (float array), as Blender plays it (module docstring)."""
    row, query = _prepare(curve, np.asarray(frames, dtype=np.float64))
    if query is not None:
        row[query[0]] = _segments(*query[1:])
    return row


def computed_handles(curve: Curve, smoothing: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The (left, right) handles Blender gives ``curve`` when it is written: its own handles, the auto and vector
    ones computed again when ``curve.recalc_handles`` (``BKE_fcurve_handles_recalc``). ``smoothing``: computed
    with auto smoothing "Continuous Acceleration" (True) or "None" (False); None: by the curve's own
    ``auto_smoothing``. Arrays (keys, 2), frames and channel units."""
    if smoothing is None:
        smoothing = curve.auto_smoothing != "NONE"
    co = np.asarray(curve.keys["co"], dtype=np.float64)
    left = np.array(curve.keys["handle_left"], dtype=np.float64)
    right = np.array(curve.keys["handle_right"], dtype=np.float64)
    n = len(co)
    if not curve.recalc_handles or n < 2:
        return left, right
    types_l = [int(t) for t in np.asarray(curve.keys["handle_left_type"]).reshape(-1)]
    types_r = [int(t) for t in np.asarray(curve.keys["handle_right_type"]).reshape(-1)]
    cycle = curve.cyclic and n > 2 and co[-1, 0] > co[0, 0]
    locked = [False] * n  # Blender's HD_AUTOTYPE_LOCKED_FINAL: kept as computed by the smoothing
    for j in range(n):
        left[j, 0], right[j, 0] = min(left[j, 0], co[j, 0]), max(right[j, 0], co[j, 0])
        prev = co[j - 1] if j > 0 else (co[n - 2] + (co[0] - co[n - 1]) if cycle else None)
        nxt = co[j + 1] if j < n - 1 else (co[1] + (co[n - 1] - co[0]) if cycle else None)
        locked[j] = _handles_of_key(co[j], prev, nxt, types_l[j], types_r[j], left, right, j, smoothing)
        if (types_l[j] in _AUTO and types_r[j] in _AUTO and not cycle and j in (0, n - 1)
                and curve.extrapolation == "CONSTANT"):
            left[j, 1] = right[j, 1] = co[j, 1]  # the ends ease in and out
            locked[j] = True
        if j > 0 and co[j - 1, 0] >= co[j, 0]:
            locked[j - 1] = locked[j] = True
    if cycle and (locked[0] or locked[n - 1]):
        for j in (0, n - 1):
            left[j, 1] = right[j, 1] = co[j, 1]
            locked[j] = True
    if smoothing:
        free = [types_l[j] in _AUTO and types_r[j] in _AUTO and not locked[j] for j in range(n)]
        _smooth(co, left, right, types_l, types_r, free, cycle)
    return left, right


def _handles_of_key(p2, prev, nxt, type_l: int, type_r: int, left, right, j: int, smoothing: bool) -> bool:
    """Blender's ``calchandleNurb_intern`` for one key of an F-Curve (2-D), writing ``left[j]``, ``right[j]``;
    True when an auto-clamped key at an extreme was made flat (locked)."""
    locked = False
    if type_l not in (*_AUTO, HANDLE_VECTOR) and type_r not in (*_AUTO, HANDLE_VECTOR):
        return locked
    p1 = prev if prev is not None else 2.0 * p2 - nxt
    p3 = nxt if nxt is not None else 2.0 * p2 - p1
    dvec_a, dvec_b = p2 - p1, p3 - p2
    len_a, len_b = dvec_a[0] or 1.0, dvec_b[0] or 1.0
    if type_l in _AUTO or type_r in _AUTO:
        tvec = dvec_b / len_b + dvec_a / len_a
        length = 6.0 if smoothing else tvec[0] * _HANDLE_FACTOR  # smoothing: handles a third of the key interval
        if length != 0.0:
            if not smoothing:
                len_a, len_b = min(len_a, 5.0 * len_b), min(len_b, 5.0 * len_a)
            violate_l = violate_r = False
            extreme = prev is not None and nxt is not None and (prev[1] - p2[1]) * (nxt[1] - p2[1]) >= 0.0
            if type_l in _AUTO:
                left[j] = p2 - tvec * (len_a / length)
                if type_l == HANDLE_AUTO_CLAMPED and prev is not None and nxt is not None:
                    violate_l = _clamp(left, j, p2, prev, nxt, prev[1])
                    locked = locked or extreme
            if type_r in _AUTO:
                right[j] = p2 + tvec * (len_b / length)
                if type_r == HANDLE_AUTO_CLAMPED and prev is not None and nxt is not None:
                    violate_r = _clamp(right, j, p2, prev, nxt, nxt[1], right_side=True)
                    locked = locked or extreme
            if violate_l or violate_r:  # the other handle kept in line with the clamped one
                h1_x, h2_x = left[j, 0] - p2[0], p2[0] - right[j, 0]
                if violate_l:
                    right[j, 1] = p2[1] + ((p2[1] - left[j, 1]) / h1_x) * h2_x
                else:
                    left[j, 1] = p2[1] + ((p2[1] - right[j, 1]) / h2_x) * h1_x
    if type_l == HANDLE_VECTOR:
        left[j] = p2 - dvec_a / 3.0
    if type_r == HANDLE_VECTOR:
        right[j] = p2 + dvec_b / 3.0
    return locked


def _clamp(handles, j: int, p2, prev, nxt, limit: float, right_side: bool = False) -> bool:
    """Auto-clamped: flat at an extreme, else no further than the neighbour's value; True when it was limited."""
    ydiff1, ydiff2 = prev[1] - p2[1], nxt[1] - p2[1]
    if (ydiff1 <= 0.0 and ydiff2 <= 0.0) or (ydiff1 >= 0.0 and ydiff2 >= 0.0):
        handles[j, 1] = p2[1]
        return False
    rising = ydiff1 <= 0.0  # the curve rises through the key
    beyond = handles[j, 1] > limit if rising == right_side else handles[j, 1] < limit
    if beyond:
        handles[j, 1] = limit
    return bool(beyond)


def _smooth(co, left, right, types_l, types_r, free, cycle: bool) -> None:
    """Blender's ``BKE_nurb_handle_smooth_fcurve``: each run of free auto keys between fixed ones gets the handle
    heights that make the curve's acceleration continuous through its keys (within the auto-clamped limits)."""
    total = len(co)
    cycle = cycle and free[0] and free[total - 1]
    base = 0
    if cycle:
        base = next((i for i in range(1, total - 1) if not free[i]), 0)
        if base == 0:
            _smooth_run(co, left, right, types_l, types_r, free, 0, total, True)
            return
    start, count, j = base, 1, base
    for _ in range(1, total):
        j += 1
        if j == total - 1 and cycle:
            j = 0
        if not free[j]:
            _smooth_run(co, left, right, types_l, types_r, free, start, count + 1, cycle)
            start, count = j, 1
        else:
            count += 1
    if count > 1:
        _smooth_run(co, left, right, types_l, types_r, free, start, count, cycle)


def _smooth_run(co, left, right, types_l, types_r, free, start: int, count: int, cycle: bool) -> None:
    """Blender's ``bezier_handle_calc_smooth_fcurve`` over ``count`` keys from ``start``."""
    total = len(co)
    if count < 2:
        return
    full = start == 0 and count == total and cycle
    first = start
    last = start + count - total if start + count > total else start + count - 1

    def solves_end(j: int, htype: int, end: bool) -> bool:
        return htype == HANDLE_VECTOR or (end and htype in _AUTO and free[j])

    solve_first = solves_end(first, types_r[first], start == 0)
    solve_last = solves_end(last, types_l[last], start + count == total)
    if count == 2 and not full and solve_first == solve_last:
        return
    dx, dy = np.full(count, np.nan), np.full(count, np.nan)
    j = start
    for i in range(1, count):
        j += 1
        dx[i], dy[i] = co[j, 0] - co[j - 1, 0], co[j, 1] - co[j - 1, 1]
        if cycle and j == total - 1:
            j = 0
    lr = np.ones(count)
    if full:
        dx[0], dy[0] = dx[count - 1], dy[count - 1]
        lr[0] = lr[count - 1] = dx[1] / dx[0]
    for i in range(1, count - 1):
        lr[i] = dx[i + 1] / dx[i]
    hmax, hmin = np.full(count, np.inf), np.full(count, -np.inf)
    clamped_cur = types_l[first] == HANDLE_AUTO_CLAMPED or types_r[first] == HANDLE_AUTO_CLAMPED
    j = start
    for i in range(1, count):
        j += 1
        clamped_prev = clamped_cur
        clamped_cur = types_l[j] == HANDLE_AUTO_CLAMPED or types_r[j] == HANDLE_AUTO_CLAMPED
        if cycle and j == total - 1:
            j = 0
            clamped_cur = clamped_cur or types_l[j] == HANDLE_AUTO_CLAMPED or types_r[j] == HANDLE_AUTO_CLAMPED
        _limit(hmax, hmin, i - 1, dy[i], clamped_prev)
        _limit(hmax, hmin, i, dy[i] * lr[i], clamped_cur)
    a, b, c, d = np.zeros(count), np.zeros(count), np.zeros(count), np.zeros(count)
    solve_count = count
    first_adj = last_adj = 0.0
    if full:
        solve_count = count - 1
        hmin[0], hmax[0] = max(hmin[0], hmin[solve_count]), min(hmax[0], hmax[solve_count])
        solve_first = solve_last = True
        _continuous(a, b, c, d, dy, lr, 0)
    else:
        if not solve_first:
            size = right[first] - co[first]
            first_adj = _handle_adj(size, dx[1])
            a[0], b[0], c[0], d[0] = 0.0, 1.0, 0.0, size[1]
        else:
            a[0], b[0], c[0], d[0] = 0.0, 2.0, 1.0 / lr[1], dy[1]
        if not solve_last:
            size = co[last] - left[last]
            last_adj = _handle_adj(size, dx[count - 1])
            k = count - 1
            a[k], b[k], c[k], d[k] = 0.0, 1.0, 0.0, size[1]
        else:
            k = count - 1
            a[k], b[k], c[k], d[k] = lr[k] * lr[k], 2.0 * lr[k], 0.0, dy[k] * lr[k] * lr[k]
    for i in range(1, count - 1):
        _continuous(a, b, c, d, dy, lr, i)
    if not full:
        if count > 2 or solve_last:
            b[1] += lr[1] * first_adj
        if count > 2 or solve_first:
            b[count - 2] += last_adj
    h = _solve_with_limits(a[:solve_count], b[:solve_count], c[:solve_count], d[:solve_count],
                           hmin[:solve_count], hmax[:solve_count], full)
    if h is None:
        return
    if full:
        h = np.append(h, h[0])
    j = start
    for i in range(1, count - 1):
        j += 1
        end = j == total - 1
        _output(co, left, right, types_l, types_r, j, False, -h[i] / lr[i], end)
        if end:
            j = 0
        _output(co, left, right, types_l, types_r, j, True, h[i], end)
    if solve_first:
        _output(co, left, right, types_l, types_r, first, True, h[0], start == 0)
    if solve_last:
        _output(co, left, right, types_l, types_r, last, False, -h[count - 1] / lr[count - 1],
                start + count == total)


def _continuous(a, b, c, d, dy, lr, i: int) -> None:
    a[i], b[i], c[i] = lr[i] * lr[i], 2.0 * (lr[i] + 1.0), 1.0 / lr[i + 1]
    d[i] = dy[i] * lr[i] * lr[i] + dy[i + 1]


def _limit(hmax, hmin, i: int, dy: float, clamped: bool) -> None:
    """``bezier_clamp``: an auto-clamped key's handle neither reverses nor overshoots its neighbour."""
    if not clamped:
        return
    if dy > 0:
        hmax[i], hmin[i] = min(hmax[i], dy), 0.0
    elif dy < 0:
        hmax[i], hmin[i] = 0.0, max(hmin[i], dy)
    else:
        hmax[i] = hmin[i] = 0.0


def _handle_adj(size, dx: float) -> float:
    """``bezier_calc_handle_adj``: a fixed handle's length as a correction (``size`` scaled in place to fit)."""
    fac = dx / (size[0] + dx / 3.0)
    if fac < 1.0:
        size *= fac
    return 1.0 - 3.0 * size[0] / dx


def _tridiagonal(a, b, c, d, cyclic: bool) -> np.ndarray | None:
    """The solution x of ``a[i] x[i-1] + b[i] x[i] + c[i] x[i+1] = d[i]`` (``a[0]``, ``c[-1]`` unused; ``cyclic``:
    they couple x[0] and x[-1]), or None where elimination meets a zero pivot: Blender's
    ``BLI_tridiagonal_solve`` and ``BLI_tridiagonal_solve_cyclic``, O(n) (no pivoting, as Blender)."""
    n = len(b)
    if not cyclic:
        return _thomas(a, b, c, d)
    if n == 1:  # the corners fall on the diagonal
        total = a[0] + b[0] + c[0]
        return np.array([d[0] / total]) if total != 0.0 else None
    if n == 2:  # x[0] and x[1] coupled twice over: a plain 2 x 2 system
        return _thomas(np.array([0.0, a[1] + c[1]]), b, np.array([a[0] + c[0], 0.0]), d)
    a0, cn = float(a[0]), float(c[n - 1])
    if a0 == 0.0 and cn == 0.0:
        return _thomas(a, b, c, d)
    # Sherman-Morrison: M = T + u v^T with u = (a0, 0.., cn), v = (1, 0.., 1); T the system without its corners
    b2 = np.array(b, dtype=np.float64)
    b2[0] -= a0
    b2[n - 1] -= cn
    u = np.zeros(n)
    u[0], u[n - 1] = a0, cn
    y, z = _thomas(a, b2, c, d), _thomas(a, b2, c, u)
    if y is None or z is None:
        return None
    denominator = 1.0 + z[0] + z[n - 1]
    if denominator == 0.0:
        return None
    return y - ((y[0] + y[n - 1]) / denominator) * z


def _thomas(a, b, c, d) -> np.ndarray | None:
    """The tridiagonal system of ``_tridiagonal``, not cyclic, by the Thomas algorithm (forward elimination, back
    substitution), in Python floats: the systems are a run of keys long, where numpy's per-call cost dominates."""
    a, b, c, d = (np.asarray(v, dtype=np.float64).tolist() for v in (a, b, c, d))
    n = len(b)
    upper, rhs = [0.0] * n, [0.0] * n
    pivot = b[0]
    if pivot == 0.0:
        return None
    upper[0], rhs[0] = c[0] / pivot, d[0] / pivot
    for i in range(1, n):
        pivot = b[i] - a[i] * upper[i - 1]
        if pivot == 0.0:
            return None
        upper[i] = c[i] / pivot
        rhs[i] = (d[i] - a[i] * rhs[i - 1]) / pivot
    for i in range(n - 2, -1, -1):
        rhs[i] -= upper[i] * rhs[i + 1]
    return np.array(rhs)


def _solve_with_limits(a, b, c, d, hmin, hmax, cyclic: bool) -> np.ndarray | None:
    """``tridiagonal_solve_with_limits``: solve, lock the unknowns beyond their limits at them, solve again; an
    unknown locked that its equation would pull back inside is released (at most twice)."""
    a, b, c, d = a.copy(), b.copy(), c.copy(), d.copy()
    a0, b0, c0, d0 = a.copy(), b.copy(), c.copy(), d.copy()
    n = len(b)
    is_locked, unlocks = np.zeros(n, bool), np.zeros(n, int)
    for _ in range(4 * n + 8):  # each unknown is locked, and released at most twice: a bound Blender's loop keeps
        h = _tridiagonal(a, b, c, d, cyclic)
        if h is None or not np.isfinite(h).all():
            return None
        overshoot = unlocked = locked = every = False
        while True:
            for i in range(n):
                if hmin[i] <= h[i] <= hmax[i]:
                    continue
                overshoot = True
                target = hmax[i] if h[i] > hmax[i] else hmin[i]
                if target != 0.0 or every:
                    is_locked[i] = True
                    a[i], b[i], c[i], d[i] = 0.0, 1.0, 0.0, target
                    locked = True
            every = True
            if not (overshoot and not locked):
                break
        if not locked:
            for i in range(n):
                if not is_locked[i] or unlocks[i] >= 2:
                    continue
                before = h[(i - 1) % n] if (i > 0 or cyclic) else 0.0
                after = h[(i + 1) % n] if (i < n - 1 or cyclic) else 0.0
                relax = d0[i] - a0[i] * before - b0[i] * h[i] - c0[i] * after
                if (relax > 0 and h[i] < hmax[i]) or (relax < 0 and h[i] > hmin[i]):
                    a[i], b[i], c[i], d[i] = a0[i], b0[i], c0[i], d0[i]
                    is_locked[i] = False
                    unlocks[i] += 1
                    unlocked = True
        if not (overshoot or unlocked):
            return h
    return h


def _output(co, left, right, types_l, types_r, j: int, right_side: bool, dy: float, end: bool) -> None:
    """``bezier_output_handle``: the auto or vector handle on ``right_side`` of key ``j`` at height key + ``dy``;
    at the curve's ends the other auto handle mirrors it."""
    own, other = (types_r[j], types_l[j]) if right_side else (types_l[j], types_r[j])
    if own not in (*_AUTO, HANDLE_VECTOR):
        return
    handles, opposite = (right, left) if right_side else (left, right)
    handles[j, 1] = co[j, 1] + dy
    if end and other in (*_AUTO, HANDLE_VECTOR):
        opposite[j] = 2.0 * co[j] - handles[j]


def _prepare(curve: Curve, t: np.ndarray):
    """``curve`` at frames ``t``: the values known without a segment's cubic (before and after its keys, on a
    key), and the rest to evaluate, ``(where, key a, key b, a's right handle, b's left handle, interpolation,
    frames)``, or None."""
    co = np.asarray(curve.keys["co"], dtype=np.float64)
    n = len(co)
    if n < 2:
        return np.full(len(t), co[0, 1] if n else 0.0), None
    t0, t1 = co[0, 0], co[-1, 0]
    if curve.cyclic and t1 > t0:  # the Cycles modifier: a whole number of periods after lands on the last key
        phase = np.mod(t - t0, t1 - t0)
        t = np.where((t < t0) | (t > t1), np.where(phase == 0.0, np.where(t > t1, t1, t0), t0 + phase), t)
    at = np.searchsorted(co[:, 0], t)
    on_key = co[np.minimum(at, n - 1), 0] == t
    if on_key.all():  # a key at every frame asked (a spring's keys): its values, whatever the handles
        return co[at, 1].copy(), None
    left, right = computed_handles(curve)
    out = np.empty(len(t))
    before, after = t <= t0, t >= t1
    out[before], out[after] = co[0, 1], co[-1, 1]
    if curve.extrapolation == "LINEAR" and not curve.cyclic:
        out[before] += _end_slope(co, left, right, 0) * (t[before] - t0)
        out[after] += _end_slope(co, left, right, n - 1) * (t[after] - t1)
    out[on_key] = co[at[on_key], 1]  # Blender plays a key's own value at its frame
    inside = ~(before | after | on_key)
    if not inside.any():
        return out, None
    ti = t[inside]
    j = np.clip(np.searchsorted(co[:, 0], ti, side="right") - 1, 0, n - 2)
    mode = np.asarray(curve.keys["interpolation"]).reshape(-1)[j]
    return out, (inside, co[j], co[j + 1], right[j], left[j + 1], mode, ti)


def _end_slope(co, left, right, j: int) -> float:
    """The slope Blender extrapolates linearly with at end key ``j``: its handle's, or the end segment's."""
    handle = left[j] if j == 0 else right[j]
    dx = co[j, 0] - handle[0]
    if dx != 0.0:
        return (co[j, 1] - handle[1]) / dx
    other = co[1] if j == 0 else co[-2]
    return (co[j, 1] - other[1]) / (co[j, 0] - other[0])


def _segments(a, b, right, left, mode, t) -> np.ndarray:
    """Values at frames ``t`` on segments from keys ``a`` to ``b`` (rows (frames, 2)), ``right`` the handle
    leaving a, ``left`` the one reaching b, ``mode`` their interpolation."""
    out = a[:, 1] + (b[:, 1] - a[:, 1]) * (t - a[:, 0]) / (b[:, 0] - a[:, 0])  # linear (and the easings)
    out = np.where(mode == INTERP_CONSTANT, a[:, 1], out)
    bez = mode == INTERP_BEZIER
    if bez.any():
        p0, p3 = a[bez], b[bez]
        p1, p2 = right[bez], left[bez]
        # BKE_fcurve_correct_bezpart: handles reaching past each other in time are shortened together
        len1, len2 = np.abs(p0[:, 0] - p1[:, 0]), np.abs(p3[:, 0] - p2[:, 0])
        span = p3[:, 0] - p0[:, 0]
        total = len1 + len2
        fac = np.where(total > span, span / np.where(total > 0, total, 1.0), 1.0)[:, None]
        p1 = p0 - fac * (p0 - p1)
        p2 = p3 - fac * (p3 - p2)
        px = [p0[:, 0], p1[:, 0], p2[:, 0], p3[:, 0]]
        py = [p0[:, 1], p1[:, 1], p2[:, 1], p3[:, 1]]
        out[bez] = bezier_at(px, py, t[bez], iterations=8, newton=3)[0]
    return out
