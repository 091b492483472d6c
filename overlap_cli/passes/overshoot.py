"""Pass 2 — parametric overshoot (SPEC pass 2, paper Table 1)."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..curves import KEYTYPE_BREAKDOWN, Curve, concat_keys, new_keys


@dataclass(frozen=True)
class OvershootParams:
    """``strength`` fraction of the transition; ``frames`` spacing in frames; ``decay`` amplitude lost per half-swing."""

    strength: float = 0.15
    frames: float = 3.0
    decay: float = 0.5
    threshold: float = 1e-6


@dataclass
class OvershootStats:
    transitions: int = 0
    keys_added: int = 0
    skipped: list[float] = field(default_factory=list)  # frames of arrival keys whose gap was < 2 frames
    compressed: int = 0
    past_end: list[float] = field(default_factory=list)  # frames of inserted keys after the last original key


def overshoot_curve(curve: Curve, params: OvershootParams) -> tuple[Curve, OvershootStats]:
    """Insert an overshoot and a rebound key after every significant transition A->B.

    The inserted keys never reach the next original key: when ``t_B + 2*frames``
    would, the two keys are spread evenly over the gap (thirds); a gap under 2
    frames is skipped. Inserted keys are Bezier/auto-clamped breakdowns.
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
            if t_rebound >= times[j + 1]:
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
