"""Run the configured passes in order over the chains. Pure (no bpy).

Sampling a curve (evaluating it at every frame, needed by the spring pass) is
Blender's job: the caller passes a ``sample`` function so that the curves are
evaluated exactly as Blender will play them back.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .config import PassSpec
from .curves import Curve
from .passes.offset import is_seamless, offset_chain
from .passes.overshoot import overshoot_curve
from .passes.spring import chain_window, spring_chain

# sample(curves, start, end) -> array (len(curves), end - start + 1): values at whole frames start..end.
Sampler = Callable[[list[Curve], int, int], np.ndarray]


@dataclass
class PassResult:
    spec: PassSpec
    seconds: float = 0.0
    chains: dict[str, dict] = field(default_factory=dict)  # chain -> {"bones": {bone: {...}}, keys_before/after, ...}
    warnings: list[str] = field(default_factory=list)


def _count(curves: list[Curve]) -> int:
    return sum(c.key_count for c in curves)


def _spring_groups(windows: dict, params) -> list[list[str]]:
    """Chains simulated in one spring call. Independent, dense, non-looping chains over the same frames share one
    call (their statistics are the same: the range), which on a whole rig saves ~100 per-chain calls; every
    other chain gets its own call, so its per-chain statistics (lag, seam, sparse fit) stay its own."""
    if params.mode != "independent" or params.keys != "dense":
        return [[chain] for chain in windows]
    groups: dict = {}
    for chain, (_ids, start, end, cyclic, _why) in windows.items():
        groups.setdefault((start, end) if not cyclic else chain, []).append(chain)
    return list(groups.values())


def run_pipeline(
    curves: dict[str, Curve],
    chains: dict[str, list[str]],
    passes: tuple[PassSpec, ...],
    frame_range: tuple[int, int],
    sample: Sampler,
    fps: float = 24.0,
) -> tuple[dict[str, Curve], list[PassResult]]:
    """Apply ``passes`` in order. ``curves`` maps channel id -> Curve for every channel of the chains' bones.

    ``fps`` is the scene's frame rate (frames per second), used by msd ``solver: time``.
    Returns the new curves (same keys; untouched channels are the same objects)
    and one PassResult per pass; a pass's statistics per chain (offset delays,
    overshoot counts, msd lag / loop seam / sparse fit errors) are in ``PassResult.chains``.
    """
    state = dict(curves)
    by_bone: dict[str, list[str]] = {}
    for cid, curve in curves.items():
        by_bone.setdefault(curve.bone, []).append(cid)
    results = []
    for spec in passes:
        started = time.perf_counter()
        result = PassResult(spec)
        selected = {
            chain: [[cid for cid in by_bone.get(bone, []) if state[cid].prop in spec.channels] for bone in chains[chain]]
            for chain in spec.chains
        }
        before = {cid: state[cid].key_count for bone_ids in selected.values() for ids in bone_ids for cid in ids}
        extra: dict[str, dict] = {chain: {} for chain in spec.chains}
        if spec.name == "offset":
            for chain, bone_ids in selected.items():
                jumps = [cid for ids in bone_ids for cid in ids if state[cid].cyclic and not is_seamless(state[cid])]
                if jumps:
                    result.warnings.append(f"pipeline[{spec.index}] (offset): chain {chain!r}: looping channels whose "
                                           f"first and last keys differ were shifted without wrapping: {', '.join(jumps)}")
                shifted, delays = offset_chain([[state[c] for c in ids] for ids in bone_ids], spec.params)
                for ids, new in zip(bone_ids, shifted):
                    state.update(zip(ids, new))
                extra[chain]["delay_frames"] = dict(zip(chains[chain], delays))
        elif spec.name == "overshoot":
            for chain, bone_ids in selected.items():
                totals = {"transitions": 0, "keys_added": 0, "compressed": 0, "skipped": [], "past_end": []}
                for ids in bone_ids:
                    for cid in ids:
                        state[cid], stats = overshoot_curve(state[cid], spec.params)
                        totals["transitions"] += stats.transitions
                        totals["keys_added"] += stats.keys_added
                        totals["compressed"] += stats.compressed
                        totals["skipped"] += [{"channel": cid, "frame": f} for f in stats.skipped]
                        totals["past_end"] += [{"channel": cid, "frame": f} for f in stats.past_end]
                totals["transitions_skipped"] = len(totals["skipped"])
                extra[chain].update(totals)
        elif spec.name == "msd":
            windows = {}
            for chain, bone_ids in selected.items():
                ids = [cid for group in bone_ids for cid in group]  # root first: the cascade's order
                if ids:
                    windows[chain] = (ids, *chain_window([state[c] for c in ids], frame_range))
            # One sampler call per window, not per chain: each call costs Blender a scratch action.
            sampled = {}
            for window in dict.fromkeys((start, end) for _, start, end, _, _ in windows.values()):
                ids = [c for chain_ids, *span, _, _ in windows.values() if tuple(span) == window for c in chain_ids]
                sampled.update(zip(ids, sample([state[c] for c in ids], *window)))
            for chain, (_ids, _start, _end, _cyclic, why) in windows.items():
                if why:
                    result.warnings.append(f"pipeline[{spec.index}] (msd): chain {chain!r} {why}")
            for group in _spring_groups(windows, spec.params):
                ids = [c for chain in group for c in windows[chain][0]]
                _, start, _end, cyclic, _why = windows[group[0]]
                targets = np.array([sampled[c] for c in ids])
                new, stats, warnings = spring_chain([state[c] for c in ids], targets, start, spec.params, fps, cyclic)
                state.update(zip(ids, new))
                for chain in group:
                    extra[chain].update(stats)
                result.warnings += warnings
        else:  # config validation makes this unreachable
            raise AssertionError(spec.name)
        result.seconds = time.perf_counter() - started
        for chain, bone_ids in selected.items():
            bones = {
                bone: {"channels": len(ids), "keys_before": sum(before[c] for c in ids),
                       "keys_after": sum(state[c].key_count for c in ids)}
                for bone, ids in zip(chains[chain], bone_ids)
            }
            if not any(ids for ids in bone_ids):
                result.warnings.append(f"pipeline[{spec.index}] ({spec.name}): chain {chain!r} has no "
                                       f"{'/'.join(spec.channels)} channels")
            result.chains[chain] = {
                "keys_before": sum(b["keys_before"] for b in bones.values()),
                "keys_after": sum(b["keys_after"] for b in bones.values()),
                "bones": bones,
                **extra[chain],
            }
        results.append(result)
    return state, results
