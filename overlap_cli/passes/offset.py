"""Pass 1 — hierarchical keyframe offset (SPEC pass 1, paper Eq. 1-3).

A looping channel (``Curve.cyclic``) is shifted around its loop instead of out of
it: see ``shift_cyclic_curve``.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..curves import (
    TRANSFORM_PROPS,
    Curve,
    LazyKeys,
    concat_keys,
    replace_keys,
    select_keys,
    split_flat,
    split_segment,
)
from ..lazy import np
from .registry import PassInfo, param

FALLOFFS = ("linear", "ease_in", "ease_out")


@dataclass(frozen=True)
class OffsetParams:
    """``base_delay`` in frames (may be fractional or negative); ``falloff`` one of FALLOFFS."""

    base_delay: float = param(2.0, unit="frames", low=-1000.0, high=1000.0, help="delay of bone i is base_delay * i (shaped by falloff)")
    falloff: str = param("linear", kind="choice", choices=FALLOFFS, help="how the delay grows down the chain")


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


def chain_delays(count: int, params: OffsetParams) -> list[float]:
    """The delay in frames of each bone of a chain of ``count`` bones, root first."""
    return [delay_frames(i, count, params.base_delay, params.falloff) for i in range(count)]


def _shifted(keys, delay: float):
    """``keys`` ``delay`` frames later: new ``co`` and handle arrays, every other attribute as it was."""
    moved = {}
    for name in ("co", "handle_left", "handle_right"):
        moved[name] = keys[name].copy()
        moved[name][:, 0] += delay
    return replace_keys(keys, **moved)


def shift_curve(curve: Curve, delay: float) -> Curve:
    """Move every key and both its handles ``delay`` frames later; values and count unchanged."""
    if delay == 0.0:
        return curve
    return curve.with_keys(_shifted(curve.keys, delay))


_MOVED = ("co", "handle_left", "handle_right")


def shift_curves(curves: list[Curve], delays: list[float]) -> list[Curve]:
    """Each curve ``delays[i]`` frames later: ``shift_cyclic_curve`` for a loop, else ``shift_curve``, the plain
    shifts all at once (one array per attribute for all their keys, each curve's rows a view of it, and the
    handles of curves read from a file read together: a rig's hundreds of curves cost a few array operations)."""
    out = list(curves)
    plain = [i for i, (c, d) in enumerate(zip(curves, delays)) if d != 0.0 and not c.cyclic]
    for i, (curve, delay) in enumerate(zip(curves, delays)):
        if curve.cyclic:
            out[i] = shift_cyclic_curve(curve, delay)
    if not plain:
        return out
    LazyKeys.read_together([curves[i].keys for i in plain], _MOVED)
    counts = [curves[i].key_count for i in plain]
    later = np.repeat([delays[i] for i in plain], counts)
    moved = []
    for name in _MOVED:
        flat = np.concatenate([curves[i].keys[name] for i in plain])  # the copy
        flat[:, 0] += later
        moved.append(split_flat(flat, counts, 1))
    for i, co, left, right in zip(plain, *moved):
        out[i] = curves[i].with_keys(replace_keys(curves[i].keys, co=co, handle_left=left, handle_right=right))
    return out


def is_seamless(curve: Curve, tolerance: float = 1e-6) -> bool:
    """True when the first and last keys have the same value (channel units): the loop has no jump."""
    return curve.key_count >= 2 and abs(curve.values[-1] - curve.values[0]) <= tolerance


def shift_cyclic_curve(curve: Curve, delay: float) -> Curve:
    """Shift a looping curve ``delay`` frames later around its loop: same period, same loop frames.

    The period is the span from the first key to the last (what Blender's Cycles
    modifier repeats), and the first and last keys hold the same value. Keys pushed
    past the last key's frame come back one period earlier, and the segment that
    then crosses the loop boundary is cut exactly at it (``split_segment``): the
    curve again starts and ends on keys of equal value whose handles mirror each
    other, so the played loop is the original loop delayed, still seamless, and
    still inside the original frames. That adds one key (none when a key lands on
    the boundary). A curve that is not ``is_seamless`` is shifted plainly.
    """
    t0, t1 = curve.times[0], curve.times[-1]
    period = t1 - t0
    if delay == 0.0 or not is_seamless(curve) or period <= 0.0:
        return shift_curve(curve, delay)
    shift = delay % period
    if shift == 0.0:  # whole periods: the loop plays the same
        return curve
    last = curve.key_count - 1
    # One period of unique keys: drop the last key (it is the first one, a period later); in the
    # loop the first key's incoming handle is the last key's, one period earlier.
    keys = select_keys(curve.keys, np.arange(curve.key_count) < last)
    keys["handle_left"][0] = curve.keys["handle_left"][last] - np.array([period, 0.0])
    keys["handle_left_type"][0] = curve.keys["handle_left_type"][last]
    moved = _shifted(keys, shift)
    past = moved["co"][:, 0] >= t1 - 1e-9
    moved = concat_keys([select_keys(moved, ~past), _shifted(select_keys(moved, past), -period)])
    count = len(moved["co"])
    first = select_keys(moved, np.arange(count) == 0)
    if abs(first["co"][0, 0] - t0) <= 1e-9:  # a key sits on the boundary: it also closes the loop
        return curve.with_keys(concat_keys([moved, _shifted(first, period)]))
    # Cut the segment from the last key to the first one (a period later) at the loop end.
    ext = split_segment(concat_keys([moved, _shifted(first, period)]), count - 1, t1)
    moved["handle_right"][count - 1] = ext["handle_right"][count - 1]
    moved["handle_left"][0] = ext["handle_left"][count + 1] - np.array([period, 0.0])
    end = select_keys(ext, np.arange(count + 2) == count)
    return curve.with_keys(concat_keys([_shifted(end, -period), moved, end]))


def run_pass(spec, ctx) -> dict[str, dict]:
    """Shift each chain's bones later by their delays (every chain's curves in one ``shift_curves``: a bone is in
    one chain of a pass); stats: the delay of each bone in frames."""
    out, ids, delays = {}, [], []
    for chain, bone_ids in ctx.selected.items():
        jumps = [cid for bone in bone_ids for cid in bone if ctx.state[cid].cyclic and not is_seamless(ctx.state[cid])]
        if jumps:
            ctx.warnings.append(f"pipeline[{spec.index}] (offset): chain {chain!r}: looping channels whose "
                                f"first and last keys differ were shifted without wrapping: {', '.join(jumps)}")
        bone_delays = chain_delays(len(bone_ids), spec.params)
        for bone, delay in zip(bone_ids, bone_delays):
            ids += bone
            delays += [delay] * len(bone)
        out[chain] = {"delay_frames": dict(zip(ctx.chains[chain], bone_delays))}
    ctx.state.update(zip(ids, shift_curves([ctx.state[c] for c in ids], delays)))
    return out


# The report's per-chain statistics of this pass (passes.CHAIN_STATS, the report schema's offsetChain).
CHAIN_STATS = {'properties': {'delay_frames': {'type': 'object',
                                               'additionalProperties': {'type': 'number'},
                                               'description': 'per bone: its delay, frames'}},
               'required': []}

PASS = PassInfo(
    name="offset",
    params=OffsetParams,
    channels=TRANSFORM_PROPS,  # the whole bone moves in time, or its parts drift apart
    run=run_pass,
    summary="hierarchical keyframe offset: each bone's keys later by its delay (paper Eq. 1-3)",
    order=10,
)
