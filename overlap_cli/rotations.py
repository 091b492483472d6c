"""Rotations as numpy arrays: quaternions (w, x, y, z), 3x3 matrices, Blender's Euler orders, axis-angle. Pure.

Every function takes arrays with any leading shape (``(..., 4)`` quaternions,
``(..., 3, 3)`` matrices) so a whole chain over a whole shot converts in one
call. Conventions are Blender's: a matrix rotates column vectors, Euler order
``'XYZ'`` applies X first (``R = Rz @ Ry @ Rx``), angles are radians.
"""

from __future__ import annotations

from .lazy import np

EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
AXIS = {"X": 0, "Y": 1, "Z": 2}


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (rotate by b, then by a)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def normalize(v, axis: int = -1, *, nonzero: bool = False) -> np.ndarray:
    """``v`` (an array or any sequence of numbers) scaled to unit length along ``axis``; zero vectors stay zero.

    Vectors with components beyond 1e100 or all below 1e-100 (a config's direction may be any non-zero
    numbers) are scaled by their largest component first, so their squares neither overflow nor underflow:
    a pass runs under numpy's floating-point traps (``pipeline._run_guarded``). ``nonzero``: the caller
    knows every vector is non-zero and of ordinary size (the dynamics step's bones), so those checks, which
    would double the cost of its innermost loop, are skipped.
    """
    v = np.asarray(v)
    if v.dtype.kind != "f":
        v = v.astype(np.float64)
    if nonzero:
        return v / np.sqrt((v * v).sum(axis=axis, keepdims=True))
    size = np.abs(v)
    if 1e-100 < size.max(initial=0.0) < 1e100:
        square = (v * v).sum(axis=axis, keepdims=True)
        if square.min(initial=1.0) > 1e-200:
            return v / np.sqrt(square)
    row = size.max(axis=axis, keepdims=True, initial=0.0)
    v = v / np.where((row > 0.0) & ~((row > 1e-100) & (row < 1e100)), row, 1.0)  # in-range rows keep their bits
    square = (v * v).sum(axis=axis, keepdims=True)
    return np.divide(v, np.sqrt(square), out=np.zeros_like(v), where=square > 0.0)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternions -> 3x3 rotation matrices."""
    w, x, y, z = np.moveaxis(normalize(q), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Rotation matrices -> unit quaternions with w >= 0 (Shepperd's method: stable for every rotation)."""
    m = np.asarray(m, dtype=np.float64)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    out = np.empty((len(m), 4))
    trace = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    diag = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    case = np.where(trace > diag.max(axis=1), 3, diag.argmax(axis=1))
    for c in range(4):
        sel = case == c
        if not sel.any():
            continue
        r = m[sel]
        if c == 3:
            s = 2.0 * np.sqrt(1.0 + trace[sel])
            q = [0.25 * s, (r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 1, 0] - r[:, 0, 1]) / s]
        else:
            i, j, k = c, (c + 1) % 3, (c + 2) % 3
            s = 2.0 * np.sqrt(1.0 + r[:, i, i] - r[:, j, j] - r[:, k, k])
            q = [None] * 4
            q[0] = (r[:, k, j] - r[:, j, k]) / s
            q[1 + i] = 0.25 * s
            q[1 + j] = (r[:, j, i] + r[:, i, j]) / s
            q[1 + k] = (r[:, k, i] + r[:, i, k]) / s
        out[sel] = np.stack(q, axis=1)
    out *= np.where(out[:, :1] < 0, -1.0, 1.0)
    return normalize(out).reshape(*shape, 4)


def swing(frm: np.ndarray, to: np.ndarray) -> np.ndarray:
    """The shortest-arc quaternion turning unit vector ``frm`` onto unit vector ``to`` (no twist about either).

    Opposite vectors have no unique shortest arc: a half turn about an axis
    perpendicular to ``frm`` is returned.
    """
    frm, to = np.broadcast_arrays(np.asarray(frm, float), np.asarray(to, float))
    w = 1.0 + np.sum(frm * to, axis=-1)
    xyz = np.cross(frm, to)
    q = np.concatenate([w[..., None], xyz], axis=-1)
    opposite = w < 1e-12
    if opposite.any():
        helper = np.where(np.abs(frm[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
        axis = normalize(np.cross(frm, helper))
        q = np.where(opposite[..., None], np.concatenate([np.zeros_like(w)[..., None], axis], axis=-1), q)
    return normalize(q)


def angle_of(q: np.ndarray) -> np.ndarray:
    """Rotation angle of unit quaternions, radians in [0, pi]."""
    return 2.0 * np.arccos(np.clip(np.abs(np.asarray(q)[..., 0]), 0.0, 1.0))


def hemisphere_continuous(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Flip signs along ``axis`` (time) so consecutive quaternions are never more than 90 degrees apart in 4-D.

    Flipping one quaternion flips its dot product with the next, so the flip of
    each is the running product of the signs of the original consecutive dots.
    """
    q = np.moveaxis(np.array(q, dtype=np.float64), axis, 0)
    if len(q) > 1:
        steps = np.where(np.sum(q[1:] * q[:-1], axis=-1) < 0, -1.0, 1.0)
        q[1:] *= np.cumprod(steps, axis=0)[..., None]
    return np.moveaxis(q, 0, axis)


def nlerp(a: np.ndarray, b: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Normalised linear blend of unit quaternions (shorter way round), ``u`` in [0, 1] broadcast over the last axis."""
    b = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -b, b)
    return normalize(a + (b - a) * np.asarray(u)[..., None])


def _axis_matrix(axis: int, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(angle), np.zeros_like(angle)
    rows = {0: [[one, zero, zero], [zero, c, -s], [zero, s, c]],
            1: [[c, zero, s], [zero, one, zero], [-s, zero, c]],
            2: [[c, -s, zero], [s, c, zero], [zero, zero, one]]}[axis]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def euler_to_matrix(euler: np.ndarray, order: str) -> np.ndarray:
    """Blender Euler angles ``(..., 3)`` (x, y, z) -> matrices: for ``'XYZ'`` X is applied first."""
    euler = np.asarray(euler, dtype=np.float64)
    m = None
    for letter in order:
        r = _axis_matrix(AXIS[letter], euler[..., AXIS[letter]])
        m = r if m is None else r @ m
    return m


def matrix_to_euler(m: np.ndarray, order: str, compat: np.ndarray | None = None) -> np.ndarray:
    """Rotation matrices -> Blender Euler angles ``(..., 3)`` in ``order``.

    With ``compat`` (angles of the same shape) each result is the equivalent
    Euler triple closest to it (whole turns and the flipped solution), as
    Blender's ``to_euler(order, compat)``: the way to keep a channel continuous.
    """
    m = np.asarray(m, dtype=np.float64)
    i, j, k = (AXIS[c] for c in order)
    # R = R_k R_j R_i; parity: +1 when (i, j, k) is a cyclic permutation of (0, 1, 2)
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    sj = np.clip(-sign * m[..., k, i], -1.0, 1.0)
    a_j = np.arcsin(sj)
    cj = np.cos(a_j)
    regular = cj > 1e-9
    a_i = np.where(regular, np.arctan2(sign * m[..., k, j], m[..., k, k]), 0.0)
    a_k = np.where(regular, np.arctan2(sign * m[..., j, i], m[..., i, i]),
                   np.arctan2(-sign * m[..., i, j], m[..., j, j]))
    out = np.empty(m.shape[:-2] + (3,))
    out[..., i], out[..., j], out[..., k] = a_i, a_j, a_k
    if compat is None:
        return out
    compat = np.asarray(compat, dtype=np.float64)
    flipped = np.empty_like(out)  # the other solution: (a_i + pi, pi - a_j, a_k + pi)
    flipped[..., i], flipped[..., j], flipped[..., k] = a_i + np.pi, np.pi - a_j, a_k + np.pi
    best = None
    for candidate in (out, flipped):
        near = candidate + 2.0 * np.pi * np.round((compat - candidate) / (2.0 * np.pi))
        cost = np.abs(near - compat).sum(axis=-1)
        best = (near, cost) if best is None else (np.where((cost < best[1])[..., None], near, best[0]),
                                                   np.minimum(cost, best[1]))
    return best[0]


def euler_sequence(m: np.ndarray, order: str, start: np.ndarray | None = None) -> np.ndarray:
    """Matrices ``(T, ..., 3, 3)`` over time -> continuous Euler angles ``(T, ..., 3)``, the first nearest ``start``."""
    out = np.empty(m.shape[:-2] + (3,))
    previous = start
    for t in range(len(m)):
        out[t] = previous = matrix_to_euler(m[t], order, previous)
    return out


def quat_to_axis_angle(q: np.ndarray) -> np.ndarray:
    """Unit quaternions -> Blender axis-angle ``(angle, x, y, z)``; the identity gives (0, 0, 1, 0) as Blender does."""
    q = normalize(np.asarray(q, dtype=np.float64))
    s = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 0])
    axis = np.where((s > 1e-12)[..., None], q[..., 1:] / np.maximum(s, 1e-300)[..., None], [0.0, 1.0, 0.0])
    return np.concatenate([angle[..., None], axis], axis=-1)


def axis_angle_to_quat(aa: np.ndarray) -> np.ndarray:
    aa = np.asarray(aa, dtype=np.float64)
    half = 0.5 * aa[..., 0]
    axis = normalize(aa[..., 1:])
    return np.concatenate([np.cos(half)[..., None], axis * np.sin(half)[..., None]], axis=-1)
