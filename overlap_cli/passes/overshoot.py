"""Pass 2 — parametric overshoot (SPEC pass 2, paper Table 1)."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..curves import KEYTYPE_BREAKDOWN, ROTATION_PROPS, Curve, concat_keys, new_keys
from .registry import PassInfo, param

# Keys closer than this many frames are one key to Blender (BEZT_BINARYSEARCH_THRESH), and a
# time a hair before a key's frame becomes that frame when stored as float32: an inserted key
# this close to the next original key would land on its frame.
SAME_FRAME = 0.01


@dataclass(frozen=True)
class OvershootParams:
    """``strength`` fraction of the transition; ``frames`` spacing in frames; ``decay`` amplitude lost per half-swing."""

    strength: float = param(0.15, low=0.0, high=10.0, help="overshoot as a fraction of the transition")
    frames: float = param(3.0, unit="frames", low=0.0, high=1000.0, low_open=True, help="spacing of the overshoot and rebound keys")
    decay: float = param(0.5, low=0.0, high=1.0, help="fraction of amplitude lost per half-swing")
    threshold: float = param(1e-6, low=0.0, high=1e6, help="smallest transition that gets an overshoot (channel units)")


@dataclass
class OvershootStats:
    transitions: int = 0
    keys_added: int = 0
    skipped: list[float] = field(default_factory=list)  # frames of arrival keys whose gap was < 2 frames
    compressed: int = 0
    past_end: list[float] = field(default_factory=list)  # frames of inserted keys after the last original key


def overshoot_curve(curve: Curve, params: OvershootParams) -> tuple[Curve, OvershootStats]:
    """Insert an overshoot and a rebound key after every significant transition A->B.

    The inserted keys stay strictly before the next original key: when ``t_B + 2*frames``
    would reach it (to within ``SAME_FRAME``), the two keys are spread evenly over
    the gap (thirds); a gap under 2 frames is skipped. Inserted keys are
    Bezier/auto-clamped breakdowns.
    """
    stats = OvershootStats()
    times, values = curve.times, curve.values
    new_times: list[float] = []
    new_values: list[float] = []
    for j in range(1, len(times)):
        delta = values[j] - values[j - 1]
        if not abs(delta) > params.threshold:
            continue
        stats.transitions += 1
        t_b, b = times[j], values[j]
        t_over, t_rebound = t_b + params.frames, t_b + 2.0 * params.frames
        if j + 1 < len(times):
            gap = times[j + 1] - t_b
            if gap < 2.0:
                stats.skipped.append(float(t_b))
                continue
            if t_rebound > times[j + 1] - SAME_FRAME:
                t_over, t_rebound = t_b + gap / 3.0, t_b + 2.0 * gap / 3.0
                stats.compressed += 1
        else:
            stats.past_end.extend([float(t_over), float(t_rebound)])
        new_times += [t_over, t_rebound]
        new_values += [b + params.strength * delta, b - params.strength * (1.0 - params.decay) * delta]
    if not new_times:
        return curve, stats
    stats.keys_added = len(new_times)
    added = new_keys(new_times, new_values, KEYTYPE_BREAKDOWN)
    return curve.with_keys(concat_keys([curve.keys, added]), recalc_handles=True), stats


def run_pass(spec, ctx) -> dict[str, dict]:
    """Overshoot every significant transition of each selected channel; stats: counts per chain."""
    out = {}
    for chain, bone_ids in ctx.selected.items():
        totals = {"transitions": 0, "keys_added": 0, "compressed": 0, "skipped": [], "past_end": []}
        for ids in bone_ids:
            for cid in ids:
                ctx.state[cid], stats = overshoot_curve(ctx.state[cid], spec.params)
                totals["transitions"] += stats.transitions
                totals["keys_added"] += stats.keys_added
                totals["compressed"] += stats.compressed
                totals["skipped"] += [{"channel": cid, "frame": f} for f in stats.skipped]
                totals["past_end"] += [{"channel": cid, "frame": f} for f in stats.past_end]
        totals["transitions_skipped"] = len(totals["skipped"])
        out[chain] = totals
    return out


# The report's per-chain statistics of this pass (passes.CHAIN_STATS, the report schema's overshootChain).
CHAIN_STATS = {'properties': {'transitions': {'type': 'integer', 'minimum': 0},
                              'keys_added': {'type': 'integer', 'minimum': 0},
                              'compressed': {'type': 'integer', 'minimum': 0},
                              'transitions_skipped': {'type': 'integer', 'minimum': 0},
                              'skipped': {'type': 'array', 'items': {'$ref': '#/$defs/frameNote'}},
                              'past_end': {'type': 'array', 'items': {'$ref': '#/$defs/frameNote'}}},
               'required': ['transitions',
                            'keys_added',
                            'compressed',
                            'transitions_skipped',
                            'skipped',
                            'past_end']}

PASS = PassInfo(
    name="overshoot",
    params=OvershootParams,
    channels=ROTATION_PROPS,
    run=run_pass,
    summary="parametric overshoot: an overshoot and a rebound key after each transition (paper Table 1)",
    order=20,
)
