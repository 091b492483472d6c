"""Run the configured passes in order over the chains. Pure (no bpy).

Sampling a curve (evaluating it at every frame, needed by the spring pass) is
Blender's job: the caller passes a ``sample`` function so that the curves are
evaluated exactly as Blender will play them back.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .config import PassSpec
from .curves import KEY_MERGE_FRAMES, Curve, without_close_keys
from .errors import InputError
from .passes import PASSES
from .passes.registry import FRAME_MAX, FRAME_MIN, MAX_VALUES, PassContext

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
        _check_size(spec, frame_range, fps, len(old), sum(len(chains[c]) for c in selected))
        existing = dict(state)
        extra, trouble = _run_guarded(spec, ctx)
        _check_finite(spec, state, existing)
        _drop_close_keys(spec, state, existing, result.warnings)
        result.warnings += ctx.warnings
        if trouble:
            result.warnings.append(f"{spec.where} ({spec.name}): the computation overflowed or divided by zero "
                                   f"({', '.join(sorted(trouble))}), though every value it wrote is finite: "
                                   "the parameters may be too extreme for this shot")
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


def _check_size(spec: PassSpec, frame_range: tuple[int, int], fps: float, channels: int, bones: int) -> None:
    """Refuse, before the pass allocates anything, a frame range (or dynamics step count) too big to hold."""
    frames = frame_range[1] - frame_range[0] + 1
    size = PASSES[spec.name].size(spec.params, frames, (frames - 1) / fps, channels, bones)
    if size and not all(FRAME_MIN <= f <= FRAME_MAX for f in frame_range):  # Blender samples no further
        raise InputError(f"frame range [{frame_range[0]}, {frame_range[1]}] reaches beyond Blender's frame limits, "
                         f"{FRAME_MIN} to {FRAME_MAX}, and {spec.name} evaluates every frame: give a frame_range "
                         "within them", where=spec.where)
    if size > MAX_VALUES:
        raise InputError(f"frame range [{frame_range[0]}, {frame_range[1]}] ({frames} frames) on {bones} bones is "
                         f"too much for {spec.name} ({size:.3g} values to hold, at most {MAX_VALUES:.3g}): give a "
                         "shorter frame_range" + (" or a lower step_hz" if hasattr(spec.params, "step_hz") else ""),
                         where=spec.where)


SAMPLE_VALUES = 4  # float64s per frame and curve an evaluation holds (Blender's float32 pairs, values, MSDeval)


def check_sampling_size(curves: int, frame_range: tuple[int, int], where: str) -> None:
    """Refuse, before anything is sampled, evaluating ``curves`` curves at every frame of a range too long to hold."""
    frames = frame_range[1] - frame_range[0] + 1
    if curves * frames * SAMPLE_VALUES > MAX_VALUES:
        raise InputError(f"frame range [{frame_range[0]}, {frame_range[1]}] ({frames} frames) on {curves} curves is "
                         f"too much to evaluate ({curves * frames * SAMPLE_VALUES:.3g} values to hold, at most "
                         f"{MAX_VALUES:.3g}): give a shorter frame range", where=where)


def _run_guarded(spec: PassSpec, ctx: PassContext) -> tuple[dict, set[str]]:
    """Run the pass with numpy's floating-point warnings caught instead of printed: what went wrong, as words."""
    trouble: set[str] = set()
    with warnings.catch_warnings(record=True) as caught, \
            np.errstate(all="call", under="ignore", call=lambda kind, _flag: trouble.add(kind)):
        warnings.simplefilter("always", RuntimeWarning)
        extra = PASSES[spec.name].run(spec, ctx)
    for w in caught:
        if issubclass(w.category, RuntimeWarning):
            trouble.add(str(w.message))
        else:  # not ours to swallow
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return extra, trouble


FLOAT32_MAX = float(np.finfo(np.float32).max)  # Blender stores keys in float32: a larger value plays as inf


def _check_finite(spec: PassSpec, state: dict[str, Curve], existing: dict[str, Curve]) -> None:
    """The curves a pass changed or created hold only finite numbers that float32 holds (positions; the handles it
    gives): anything else is an error, never written. One array check for all, the culprit looked for after."""
    arrays = [(cid, name, curve.keys[name]) for cid, curve in state.items() if existing.get(cid) is not curve
              for name in (("co",) if curve.recalc_handles else ("co", "handle_left", "handle_right"))]
    if not arrays:
        return
    flat = np.concatenate([np.ravel(a) for _cid, _name, a in arrays])
    if flat.size == 0 or np.abs(flat).max() <= FLOAT32_MAX:  # NaN compares False
        return
    for cid, name, values in arrays:
        if values.size and not np.abs(values).max() <= FLOAT32_MAX:
            raise InputError(f"{spec.name} gave {cid} of bone {state[cid].bone!r} a value that is not finite "
                             f"or beyond a key's float32 (±3.4e38) ({name}): the parameters are too extreme for "
                             "this shot; nothing was written", where=spec.where)


def _drop_close_keys(spec: PassSpec, state: dict[str, Curve], existing: dict[str, Curve], warnings: list[str]) -> None:
    """Leave out of the curves the pass changed and Blender will recalculate the keys it would merge on writing
    (``curves.without_close_keys``), so that what is counted, scored and written is what the file holds."""
    dropped = {}
    for cid, curve in state.items():
        if existing.get(cid) is not curve and curve.recalc_handles:
            keys, frames = without_close_keys(curve.keys)
            if len(frames):
                state[cid], dropped[cid] = curve.with_keys(keys), frames
    if dropped:
        cid, frames = next(iter(dropped.items()))
        count = sum(len(f) for f in dropped.values())
        warnings.append(f"{spec.where} ({spec.name}): {count} key(s) on {len(dropped)} channel(s) fell less than "
                        f"{KEY_MERGE_FRAMES:.2f} frames from another key and were left out, as Blender would merge "
                        f"them (e.g. {cid} of bone {state[cid].bone!r} at frame {frames[0]:g})")


def _select(state: dict[str, Curve], chains: dict[str, list[str]], spec: PassSpec) -> dict[str, list[list[str]]]:
    """Per chain of the pass, per bone root first: the ids of that bone's channels the pass works on."""
    by_bone: dict[str, list[str]] = {}
    for cid, curve in state.items():
        if curve.prop in spec.channels:
            by_bone.setdefault(curve.bone, []).append(cid)
    return {chain: [by_bone.get(bone, []) for bone in chains[chain]] for chain in spec.chains}
