"""Pass 3 — mass-spring-damper follow-through (SPEC pass 3, paper Eq. 4-6).

The recurrence, per channel and per frame (all constants per frame, tuned at 24 fps):

    a_t = k (x_t - p_{t-1}) / m
    v_t = (1 - d) v_{t-1} + a_t
    p_t = p_{t-1} + v_t,          p_0 = x_0, v_0 = 0

is linear in the state (p, v) with matrix [[1-kappa, 1-d], [-kappa, 1-d]],
kappa = k/m. Its eigenvalues lie inside the unit circle exactly when
0 < d < 2 and 0 < kappa < 4 - 2d (Jury criterion: det = 1-d, trace = 2-kappa-d).
The paper's "k/m < 2" is the special case d = 1.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from ..curves import Curve, concat_keys, new_keys, select_keys


@dataclass(frozen=True)
class SpringParams:
    """Per-frame spring constants: stiffness ``k``, mass ``m``, damping ``d`` (fraction of velocity lost per frame)."""

    k: float = 0.15
    m: float = 1.0
    d: float = 0.25


def stability_problem(k: float, m: float, d: float) -> str | None:
    """Return why (k, m, d) is unstable for the recurrence, or None when it is stable or marginal (d = 0)."""
    if not m > 0:
        return f"mass m must be > 0 (got {m})"
    kappa = k / m
    bound = 4.0 - 2.0 * d
    if not 0.0 <= d < 2.0:
        return f"damping d={d} is outside the stable range 0 <= d < 2"
    if not 0.0 < kappa < bound:
        return f"k/m = {kappa:.6g} is outside the stable range 0 < k/m < 4 - 2d = {bound:.6g} (k={k}, m={m}, d={d})"
    return None


def simulate(targets: np.ndarray, k: float, m: float, d: float) -> np.ndarray:
    """Run the recurrence on ``targets`` of shape (channels, frames); returns p of the same shape.

    Vectorised over channels; the loop runs over frames because each frame depends
    on the one before.
    """
    targets = np.asarray(targets, dtype=np.float64)
    kappa, keep = k / m, 1.0 - d
    out = np.empty_like(targets)
    pos = targets[:, 0].copy()
    vel = np.zeros_like(pos)
    for t in range(targets.shape[1]):
        vel = keep * vel + kappa * (targets[:, t] - pos)
        pos = pos + vel
        out[:, t] = pos
    return out


def hemisphere_continuous(quats: np.ndarray) -> np.ndarray:
    """Flip quaternions (frames, 4) so consecutive ones have a non-negative dot product."""
    dots = np.einsum("ij,ij->i", quats[1:], quats[:-1])
    flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0.0, -1.0, 1.0))])
    return quats * flips[:, None]


def _quaternion_groups(curves: list[Curve]) -> list[list[int]]:
    """Indices [w, x, y, z] of curves that form a full rotation_quaternion of one bone."""
    by_bone: dict[str, dict[int, int]] = defaultdict(dict)
    for i, c in enumerate(curves):
        if c.prop == "rotation_quaternion":
            by_bone[c.bone][c.array_index] = i
    return [[comps[j] for j in range(4)] for comps in by_bone.values() if sorted(comps) == [0, 1, 2, 3]]


def spring_curves(
    curves: list[Curve], targets: np.ndarray, frame_start: int, params: SpringParams
) -> tuple[list[Curve], list[str]]:
    """Simulate each curve against its sampled target and replace its keys in the range by one key per frame.

    ``targets[c, j]`` is curve ``c`` evaluated at frame ``frame_start + j``. Keys
    outside the range stay as they were. A bone's four quaternion channels are made
    hemisphere-continuous before and unit-length after the simulation; Euler
    channels are unwrapped so no frame-to-frame step exceeds pi. Returns the new
    curves and warnings.
    """
    warnings: list[str] = []
    targets = np.array(targets, dtype=np.float64)
    for c, curve in enumerate(curves):
        if curve.prop == "rotation_euler":
            targets[c] = np.unwrap(targets[c])
    quat_groups = _quaternion_groups(curves)
    for group in quat_groups:
        targets[group] = hemisphere_continuous(targets[group].T).T
    grouped = {i for g in quat_groups for i in g}
    partial = sorted({c.bone for i, c in enumerate(curves) if c.prop == "rotation_quaternion" and i not in grouped})
    if partial:
        warnings.append("quaternion channels not all keyed, left un-normalised on bones: " + ", ".join(partial))

    simulated = simulate(targets, params.k, params.m, params.d)
    for group in quat_groups:
        quats = simulated[group]
        simulated[group] = quats / np.linalg.norm(quats, axis=0, keepdims=True)

    frames = frame_start + np.arange(targets.shape[1], dtype=np.float64)
    lo, hi = frames[0], frames[-1]
    result = []
    for c, curve in enumerate(curves):
        outside = (curve.times < lo) | (curve.times > hi)
        keys = concat_keys([select_keys(curve.keys, outside), new_keys(frames, simulated[c])])
        result.append(curve.with_keys(keys, recalc_handles=True))
    return result, warnings
