"""Pass 1 — hierarchical keyframe offset (SPEC pass 1, paper Eq. 1-3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..curves import Curve

FALLOFFS = ("linear", "ease_in", "ease_out")


@dataclass(frozen=True)
class OffsetParams:
    """``base_delay`` in frames (may be fractional or negative); ``falloff`` one of FALLOFFS."""

    base_delay: float = 2.0
    falloff: str = "linear"


def delay_frames(index: int, chain_length: int, base_delay: float, falloff: str) -> float:
    """Delay in frames of the bone at ``index`` (root = 0) of a chain of ``chain_length`` bones."""
    t = index / (chain_length - 1) if chain_length > 1 else 0.0
    if falloff == "linear":
        return base_delay * index
    if falloff == "ease_in":
        return base_delay * index * t * t
    if falloff == "ease_out":
        return base_delay * index * (1.0 - (1.0 - t) ** 2)
    raise ValueError(f"unknown falloff {falloff!r}")


def shift_curve(curve: Curve, delay: float) -> Curve:
    """Move every key and both its handles ``delay`` frames later; values and count unchanged."""
    if delay == 0.0:
        return curve
    keys = dict(curve.keys)
    for name in ("co", "handle_left", "handle_right"):
        shifted = keys[name].copy()
        shifted[:, 0] += delay
        keys[name] = shifted
    return curve.with_keys(keys)


def offset_chain(bone_curves: list[list[Curve]], params: OffsetParams) -> tuple[list[list[Curve]], list[float]]:
    """Shift each bone's curves by its delay. ``bone_curves[i]`` are the curves of chain bone ``i``.

    Returns the new curves (same nesting) and the delay in frames per bone.
    """
    n = len(bone_curves)
    delays = [delay_frames(i, n, params.base_delay, params.falloff) for i in range(n)]
    shifted = [[shift_curve(c, d) for c in curves] for curves, d in zip(bone_curves, delays)]
    return shifted, delays


def keys_are_finite(curve: Curve) -> bool:
    return bool(np.isfinite(curve.keys["co"]).all())
