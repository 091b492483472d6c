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
from .passes import PASSES
from .passes.registry import PassContext

# sample(curves, start, end) -> array (len(curves), end - start + 1): values at whole frames start..end.
Sampler = Callable[[list[Curve], int, int], np.ndarray]


@dataclass
class PassResult:
    spec: PassSpec
    seconds: float = 0.0
    chains: dict[str, dict] = field(default_factory=dict)  # chain -> {"bones": {bone: {...}}, keys_before/after, ...}
    warnings: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)  # the pass's own split of ``seconds``


def run_pipeline(
    curves: dict[str, Curve],
    chains: dict[str, list[str]],
    passes: tuple[PassSpec, ...],
    frame_range: tuple[int, int],
    sample: Sampler,
    fps: float = 24.0,
    rig=None,
    collider_groups: dict | None = None,
    cyclic: bool = False,
) -> tuple[dict[str, Curve], list[PassResult]]:
    """Apply ``passes`` in order. ``curves`` maps channel id -> Curve for every channel of the chains' bones.

    ``fps`` is the scene's frame rate (frames per second); ``rig`` evaluates the
    armature for world-space passes (dynamics), with the config's ``collider_groups``.
    Returns the new curves (same keys; untouched channels are the same objects;
    channels a pass created, for a chain bone without a curve, are new ids) and
    one PassResult per pass. A pass's statistics per chain (offset delays,
    overshoot counts, msd lag / loop seam / sparse fit errors, dynamics
    deviations and contacts) are in ``PassResult.chains``.
    """
    state = dict(curves)
    results = []
    for spec in passes:
        started = time.perf_counter()
        result = PassResult(spec)
        selected = _select(state, chains, spec)
        old = {cid: state[cid] for bone_ids in selected.values() for ids in bone_ids for cid in ids}
        before = {cid: curve.key_count for cid, curve in old.items()}
        channels = len(state)
        ctx = PassContext(state, chains, selected, frame_range, fps, sample, rig, collider_groups or {}, cyclic)
        extra = PASSES[spec.name].run(spec, ctx)
        result.warnings += ctx.warnings
        result.timings = ctx.timings
        result.seconds = time.perf_counter() - started
        # the selection again only if the pass created channels (a bone's first keys); a curve the pass left as it
        # was has the keys counted before
        for chain, bone_ids in (selected if len(state) == channels else _select(state, chains, spec)).items():
            bones = {
                bone: {"channels": len(ids), "keys_before": sum(before.get(c, 0) for c in ids),
                       "keys_after": sum(before[c] if state[c] is old.get(c) else state[c].key_count for c in ids)}
                for bone, ids in zip(chains[chain], bone_ids)
            }
            if not any(ids for ids in bone_ids):
                result.warnings.append(f"pipeline[{spec.index}] ({spec.name}): chain {chain!r} has no "
                                       f"{'/'.join(spec.channels)} channels")
            result.chains[chain] = {
                "keys_before": sum(b["keys_before"] for b in bones.values()),
                "keys_after": sum(b["keys_after"] for b in bones.values()),
                "bones": bones,
                **extra.get(chain, {}),
            }
        results.append(result)
    return state, results


def _select(state: dict[str, Curve], chains: dict[str, list[str]], spec: PassSpec) -> dict[str, list[list[str]]]:
    """Per chain of the pass, per bone root first: the ids of that bone's channels the pass works on."""
    by_bone: dict[str, list[str]] = {}
    for cid, curve in state.items():
        if curve.prop in spec.channels:
            by_bone.setdefault(curve.bone, []).append(cid)
    return {chain: [by_bone.get(bone, []) for bone in chains[chain]] for chain in spec.chains}
