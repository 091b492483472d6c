"""Smooth — a zero-phase Gaussian filter for mocap jitter, meant to run before the spring.

Each selected channel is sampled at whole frames and convolved with a centred,
normalised Gaussian of standard deviation ``width`` frames, cut at ``KERNEL_SIGMAS``
standard deviations. A centred kernel delays nothing (zero phase): a bump stays where
it was and only loses its high frequencies; a sinusoid of ``w`` radians per frame
keeps ``exp(-(width * w)**2 / 2)`` of its amplitude (``gain``).

Edges: a channel that does not loop is extended past each end of the range by point
reflection about its end value (``x[-k] = 2 x[0] - x[k]``), so the first and last
frames keep their values and a straight line stays straight up to the ends. A
looping chain (every channel ``Curve.cyclic`` over the same whole frames, as
``msd.chain_window`` decides) is filtered around its loop: frame ``t1`` wraps to ``t0``.

Rotations: Euler channels are unwrapped and a bone's quaternion is made
hemisphere-continuous before the filter and unit length after it. Keys: one per
frame in the range, as ``msd`` writes; keys outside the range stay as they were.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..curves import ROTATION_PROPS, Curve, concat_keys, new_keys_per_frame, select_keys
from ..lazy import np
from ..rotations import hemisphere_continuous, normalize
from .msd import chain_window
from .registry import PassInfo, param

KERNEL_SIGMAS = 4.0  # the kernel's half-width in standard deviations: it leaves out 6e-5 of the Gaussian's weight
KEY_VALUES = 25  # float64s held per frame and channel, samples to written keys (as msd's; PassInfo.size)


@dataclass(frozen=True)
class SmoothParams:
    """``width``: the Gaussian's standard deviation in frames (0.25..50)."""

    width: float = param(1.5, unit="frames", low=0.25, high=50.0,
                         help="standard deviation of the Gaussian: jitter faster than about width frames goes")


def kernel(width: float) -> np.ndarray:
    """The filter's weights at offsets ``-r..r`` frames, ``r = ceil(KERNEL_SIGMAS * width)``; they sum to 1."""
    radius = math.ceil(KERNEL_SIGMAS * width)
    weights = np.exp(-0.5 * (np.arange(-radius, radius + 1) / width) ** 2)
    return weights / weights.sum()


def gain(width: float, frequency: float) -> float:
    """How much of a sinusoid of ``frequency`` radians per frame the filter keeps (the Gaussian's transform)."""
    return math.exp(-0.5 * (width * frequency) ** 2)


def smooth(values: np.ndarray, width: float, cyclic: bool = False) -> np.ndarray:
    """``values`` (channels, frames) filtered along frames. ``cyclic``: the last frame is the first one a period
    later (it gets the first frame's result); else the ends are extended by point reflection."""
    values = np.asarray(values, dtype=np.float64)
    weights = kernel(width)
    radius = len(weights) // 2
    if cyclic:
        loop = values[:, :-1]
        padded = np.pad(loop, ((0, 0), (radius, radius)), mode="wrap")
    elif values.shape[1] < 2:
        return values.copy()
    else:
        padded = np.pad(values, ((0, 0), (radius, radius)), mode="reflect", reflect_type="odd")
    out = np.lib.stride_tricks.sliding_window_view(padded, len(weights), axis=1) @ weights
    return np.concatenate([out, out[:, :1]], axis=1) if cyclic else out


def _quaternion_groups(curves: list[Curve]) -> list[list[int]]:
    """Per bone with all four quaternion channels: their indices in ``curves``, w x y z."""
    found: dict[str, dict[int, int]] = {}
    for i, curve in enumerate(curves):
        if curve.prop == "rotation_quaternion":
            found.setdefault(curve.bone, {})[curve.array_index] = i
    return [[parts[k] for k in range(4)] for parts in found.values() if len(parts) == 4]


def smooth_chain(curves: list[Curve], samples: np.ndarray, frame_start: int, width: float,
                 cyclic: bool = False) -> tuple[list[Curve], float]:
    """Each curve's samples (``samples[c, j]`` at frame ``frame_start + j``) filtered and written as a key per
    frame; returns the new curves and the largest change of a sample (channel units, after the rotation fixes)."""
    targets = np.array(samples, dtype=np.float64)
    euler = [c for c, curve in enumerate(curves) if curve.prop == "rotation_euler"]
    if euler:
        targets[euler] = np.unwrap(targets[euler], axis=-1)
    groups = _quaternion_groups(curves)
    if groups:  # (frames, bones, 4)
        targets[groups] = hemisphere_continuous(targets[groups].transpose(2, 0, 1)).transpose(1, 2, 0)
    values = smooth(targets, width, cyclic)
    if groups:
        values[groups] = normalize(values[groups].transpose(0, 2, 1)).transpose(0, 2, 1)
    count = values.shape[1]
    frames = frame_start + np.arange(count, dtype=np.float64)
    result = []
    for curve, keys in zip(curves, new_keys_per_frame(frames, values)):
        times = curve.times
        if times[0] < frames[0] or times[-1] > frames[-1]:  # keys outside the range stay (times are sorted)
            keys = concat_keys([select_keys(curve.keys, (times < frames[0]) | (times > frames[-1])), keys])
        result.append(curve.with_keys(keys, recalc_handles=True))
    change = float(np.abs(values - targets).max(initial=0.0))
    return result, change


def run_pass(spec, ctx) -> dict[str, dict]:
    """Smooth every selected channel over its chain's window; stats per chain: frames, cyclic, largest change."""
    out: dict[str, dict] = {}
    width = spec.params.width
    for chain, bone_ids in ctx.selected.items():
        ids = [cid for group in bone_ids for cid in group]
        if not ids:
            out[chain] = {}
            continue
        curves = [ctx.state[c] for c in ids]
        start, end, cyclic, why = chain_window(curves, ctx.frame_range)
        if why:
            ctx.warnings.append(f"pipeline[{spec.index}] (smooth): chain {chain!r} {why}")
        if 2 * math.ceil(KERNEL_SIGMAS * width) + 1 > end - start + 1:
            ctx.warnings.append(f"pipeline[{spec.index}] (smooth): chain {chain!r}: width {width:g} frames reaches "
                                f"past both ends of its {end - start + 1} frames: the ends shape most of the result")
        new, change = smooth_chain(curves, ctx.sample(curves, start, end), start, width, cyclic)
        ctx.state.update(zip(ids, new))
        out[chain] = {"frames": [start, end], "cyclic": cyclic, "max_change": change}
    return out


# The report's per-chain statistics of this pass (passes.CHAIN_STATS, the report schema's smoothChain).
CHAIN_STATS = {"properties": {"frames": {"type": "array", "items": {"type": "integer"}, "minItems": 2, "maxItems": 2,
                                         "description": "the smoothed range, whole frames"},
                              "cyclic": {"type": "boolean"},
                              "max_change": {"type": "number", "minimum": 0,
                                             "description": "largest change of a sample, channel units"}},
               "required": []}

PASS = PassInfo(
    name="smooth",
    params=SmoothParams,
    channels=ROTATION_PROPS,  # what the spring after it moves
    run=run_pass,
    summary="zero-phase Gaussian smoothing of mocap jitter (put it before msd or dynamics)",
    size=lambda params, frames, seconds, channels, bones: frames * channels * KEY_VALUES,
    order=50,
)
