"""Pass 3 — mass-spring-damper follow-through (SPEC pass 3, paper Eq. 4-6).

The recurrence, per channel and per frame (all constants per frame, tuned at 24 fps):

    a_t = k (x_t - p_{t-1}) / m
    v_t = (1 - d) v_{t-1} + a_t
    p_t = p_{t-1} + v_t,          p_0 = x_0, v_0 = 0

is linear in the state (p, v) with matrix [[1-kappa, 1-d], [-kappa, 1-d]],
kappa = k/m. Its eigenvalues lie inside the unit circle exactly when
0 < d < 2 and 0 < kappa < 4 - 2d (Jury criterion: det = 1-d, trace = 2-kappa-d).
The paper's "k/m < 2" is the special case d = 1.

Beyond the paper (all optional; the defaults are the paper's pass): ``solver:
time`` runs a spring given in seconds so the motion is the same at any frame rate
(``solvers.time_step``); a looping channel starts from its periodic steady state;
``mode: cascade`` drives each bone by its parent's lag; ``keys: sparse`` writes a
few fitted Bezier keys instead of one per frame (``sparse.py``).

Quaternions are simulated per component and renormalised (as the pass always
did), not in the tangent space (log map about the previous simulated rotation). Per
component keeps the spring linear, which everything here relies on: the
stability bound, the exact time step, the loop start as one linear solve, the
cascade as a change of targets, per-channel sparse fitting, and the default
staying the paper's pass. The cost is measured against a tangent-space spring
(same k, m, d, body-frame velocity) on a fast 3-D turn: 1.5e-3 rad apart at a
7 degree lag, 1.6e-2 at 15 degrees, 0.11 rad at 30 degrees (hair preset, 90 degree
turn in 6 frames). Single-axis motion is where it shows most: the tangent-space
spring is then exactly the scalar spring on the angle (what an Euler channel
does), the componentwise one is not. A tangent-space spring is nonlinear: it
needs its own integrator (exact steps in a chart moved every frame, with the
velocity carried over by the exp map's Jacobian) and an iterated loop start; it
is not built (it would be an opt-in, so that the default does not change).
"""

from __future__ import annotations

import functools
import math
from collections import defaultdict
from dataclasses import dataclass, replace

from ..curves import ROTATION_PROPS, Curve, concat_keys, new_keys_per_frame, select_keys
from ..lazy import np
from ..metrics import lag_frames, seam_error
from ..rotations import hemisphere_continuous, normalize, qmul
from . import exact
from .registry import PassInfo, param
from .solvers import PAPER_FPS, hermite_inputs, per_frame_step, periodic_state, run, time_constants, time_step
from .sparse import KEY_MODES, sparse_keys

SOLVERS = ("per_frame", "time")
MODES = ("independent", "cascade")
KEY_VALUES = 25  # float64s held per frame and channel, samples to written keys (measured: ~200 bytes; PassInfo.size)


@dataclass(frozen=True)
class MsdParams:
    """Per-frame spring constants: stiffness ``k``, mass ``m``, damping ``d`` (fraction of velocity lost per frame).

    ``solver``: ``per_frame`` (the paper's recurrence, constants per frame as tuned
    at 24 fps) or ``time``: natural frequency ``frequency_hz`` (Hz) and
    ``damping_ratio`` (1 = critical), each derived from k, m, d when not given
    (``resolved``). ``mode``: ``independent`` or ``cascade`` (see ``spring_chain``).
    ``keys``: ``dense`` (one key per frame) or ``sparse`` (fitted keys within
    ``tolerance``, channel units: radians, Blender units, ...).
    """

    k: float = param(0.15, low=0.0, high=1000.0, help="stiffness (per frame)")
    m: float = param(1.0, low=0.0, high=1000.0, low_open=True, help="mass")
    d: float = param(0.25, low=0.0, high=2.0, help="damping: fraction of velocity lost per frame")
    solver: str = param("per_frame", kind="choice", choices=SOLVERS, option=True,
                        help="per_frame: the paper's recurrence; time: a spring in seconds")
    frequency_hz: float | None = param(None, unit="Hz", low=0.0, high=1000.0, low_open=True, option=True,
                                       help="solver: time natural frequency (default from k, m, d)")
    damping_ratio: float | None = param(None, low=0.0, high=100.0, option=True, help="solver: time, 1 = critical")
    mode: str = param("independent", kind="choice", choices=MODES, option=True,
                      help="independent: each channel its own target; cascade: each bone driven by its parent's lag")
    keys: str = param("dense", kind="choice", choices=KEY_MODES, option=True,
                      help="dense: a key per frame; sparse: fitted keys within tolerance")
    tolerance: float = param(1e-3, unit="channel units", low=0.0, high=1000.0, low_open=True, option=True,
                             help="keys: sparse, largest error")

    def resolved(self) -> MsdParams:
        """For ``solver: time``, a copy with a missing frequency_hz / damping_ratio taken from k, m, d.

        They are the continuous spring with the recurrence's poles at 24 fps
        (``solvers.time_constants``), so a paper preset keeps its frequency and
        damping in seconds. Raises ValueError when k, m, d have no such equivalent.
        """
        if self.solver != "time" or None not in (self.frequency_hz, self.damping_ratio):
            return self
        try:
            frequency_hz, damping_ratio = time_constants(self.k, self.m, self.d, PAPER_FPS)
        except ValueError as exc:
            raise ValueError(f"k={self.k}, m={self.m}, d={self.d} have no time-domain equivalent ({exc}): give "
                             "frequency_hz and damping_ratio for solver: time") from None
        return replace(self, frequency_hz=self.frequency_hz if self.frequency_hz is not None else frequency_hz,
                       damping_ratio=self.damping_ratio if self.damping_ratio is not None else damping_ratio)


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


# Up to this many frames and channels, ``simulate`` multiplies by the recurrence's response matrix.
RESPONSE_MAX_FRAMES = 1024
RESPONSE_MAX_CHANNELS = 64


@functools.lru_cache(maxsize=16)
def _response(kappa: float, keep: float, frames: int) -> np.ndarray | None:
    """The recurrence as a matrix: ``simulate(x) == x @ R`` (None when R is not finite: far outside the stable region).

    The recurrence is linear in its targets, start state included (p_0 = x_0,
    v_0 = 0), so row j of R is its response to a unit target at frame j alone.
    """
    response = _recurrence(np.eye(frames), kappa, keep)
    if not np.isfinite(response).all():
        return None
    response.setflags(write=False)
    return response


def simulate(targets: np.ndarray, k: float, m: float, d: float) -> np.ndarray:
    """Run the recurrence on ``targets`` of shape (channels, frames); returns p of the same shape.

    A chain's few channels are one matrix product with the cached response
    (``_response``): the per-frame loop's cost is nearly the same for 5 channels as
    for 500, and a product is some twenty times cheaper (bench/README.md, "Figures
    behind the code"). Many channels, long ranges and non-finite targets run the loop
    (vectorised over channels; it runs over frames because each frame depends on the
    one before). Both agree to rounding (1e-15 relative).
    """
    targets = np.asarray(targets, dtype=np.float64)
    kappa, keep = k / m, 1.0 - d
    channels, frames = targets.shape
    if 0 < channels <= RESPONSE_MAX_CHANNELS and 1 < frames <= RESPONSE_MAX_FRAMES and np.isfinite(targets).all():
        response = _response(kappa, keep, frames)
        if response is not None:
            return targets @ response
    return _recurrence(targets, kappa, keep)


def _recurrence(targets: np.ndarray, kappa: float, keep: float) -> np.ndarray:
    """The paper's recurrence, frame by frame, vectorised over channels (in place on one frame's channels side by
    side: a rig's hundreds of channels are a few microseconds a frame)."""
    by_frame = np.ascontiguousarray(np.asarray(targets).T)
    out = np.empty_like(by_frame)
    pos = by_frame[0].copy()
    vel = np.zeros_like(pos)
    pull = np.empty_like(pos)
    for t, target in enumerate(by_frame):  # vel = keep * vel + kappa * (target - pos); pos = pos + vel
        np.subtract(target, pos, out=pull)
        pull *= kappa
        vel *= keep
        vel += pull
        pos += vel
        out[t] = pos
    return out.T


def _quaternion_groups(curves: list[Curve]) -> list[list[int]]:
    """Indices [w, x, y, z] of curves that form a full rotation_quaternion of one bone."""
    by_bone: dict[str, dict[int, int]] = defaultdict(dict)
    for i, c in enumerate(curves):
        if c.prop == "rotation_quaternion":
            by_bone[c.bone][c.array_index] = i
    return [[comps[j] for j in range(4)] for comps in by_bone.values() if sorted(comps) == [0, 1, 2, 3]]


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions stored as (4, frames) arrays, w first."""
    return qmul(a.T, b.T).T


def _simulate(targets: np.ndarray, params: MsdParams, fps: float, cyclic: bool, exact_curves=None,
              frame_start: int = 0):
    """Positions (channels, frames) and, for a loop, velocities (per frame; else None).

    ``exact_curves``: per channel, a Curve that ``solver: time`` follows itself between frames
    (``exact.forcing``), or None to drive that channel by the cubic through its samples.
    """
    if params.solver == "per_frame" and not cyclic:
        return simulate(targets, params.k, params.m, params.d), None  # the paper's recurrence, as it was
    if params.solver == "per_frame":
        a, b = per_frame_step(params.k, params.m, params.d)
        forcing = targets[:, 1:, None] @ b.T
    else:
        seconds = params.resolved()
        a, b = time_step(seconds.frequency_hz, seconds.damping_ratio, fps)
        forcing = hermite_inputs(targets, cyclic) @ b.T
        w = 2.0 * math.pi * seconds.frequency_hz / fps
        for c, curve in enumerate(exact_curves or ()):
            if curve is not None:
                forcing[c] = exact.forcing(curve, frame_start, targets.shape[1] - 1, w, seconds.damping_ratio)
    one = np.eye(2)
    initial = periodic_state(a, one, forcing) if cyclic else np.column_stack([targets[:, 0], np.zeros(len(targets))])
    states = run(a, one, forcing, initial)
    return states[..., 0], states[..., 1]


def _spring(targets, quat_groups, params, fps, cyclic, exact_curves=None, frame_start=0):
    values, velocities = _simulate(targets, params, fps, cyclic, exact_curves, frame_start)
    if quat_groups:  # all bones at once: (bones, 4, frames), gathered once
        quats = values[quat_groups]
        values[quat_groups] = normalize(quats, axis=1)
    return values, velocities


def _cascade(curves, targets, quat_groups, params, fps, cyclic):
    """Bone by bone, root first: each bone's spring target is its own curve plus its parent's lag.

    The lag of a bone is how far its simulated channel is from its own curve,
    ``p_i - x_i``, so ``target_i = x_i + (p_{i-1} - x_{i-1})`` channel by channel
    (same property and index; a bone without that channel passes the lag above it
    on). For a full quaternion the lag is a rotation, ``x^-1 p``, and is composed
    instead: ``target_i = x_i (x_{i-1}^-1 p_{i-1})``. Each bone then trails the motion
    its parent actually made, so lag accumulates down the chain. So does resonance:
    the parent's lag goes through every spring below it, and an underdamped spring
    amplifies motion near its own frequency (``cascade_gain``).
    """
    values = np.empty_like(targets)
    velocities = np.zeros_like(targets) if cyclic else None
    lag: dict[tuple[str, int], np.ndarray] = {}
    quat_lag = None
    for bone in dict.fromkeys(c.bone for c in curves):
        rows = [i for i, c in enumerate(curves) if c.bone == bone]
        groups = [[rows.index(i) for i in g] for g in quat_groups if g[0] in rows]
        in_group = {j for g in groups for j in g}
        driven = targets[rows].copy()
        for j, i in enumerate(rows):
            if j not in in_group:
                driven[j] += lag.get((curves[i].prop, curves[i].array_index), 0.0)
        for g in groups:
            if quat_lag is not None:
                driven[g] = hemisphere_continuous(_qmul(driven[g], quat_lag).T).T
        p, v = _spring(driven, groups, params, fps, cyclic)
        values[rows] = p
        if velocities is not None:
            velocities[rows] = v
        for j, i in enumerate(rows):
            if j not in in_group:
                lag[(curves[i].prop, curves[i].array_index)] = p[j] - targets[i]
        for g in groups:
            quat_lag = _qmul(normalize(targets[rows][g], axis=0) * np.array([[1.0], [-1.0], [-1.0], [-1.0]]), p[g])
    return values, velocities


def cascade_gain(params: MsdParams, bones: int) -> tuple[float, float] | None:
    """(damping ratio, peak gain of the parent's lag at the last of ``bones``) when a cascade compounds resonance, else None.

    A damped spring's response peaks at 1 / (2 zeta sqrt(1 - zeta^2)) for zeta < 1/sqrt(2);
    in a cascade the lag of the root passes through bones - 1 further springs.
    """
    try:
        zeta = params.resolved().damping_ratio if params.solver == "time" else time_constants(params.k, params.m, params.d)[1]
    except ValueError:
        return None
    if bones < 2 or zeta >= 0.5**0.5:
        return None
    peak = 1.0 / (2.0 * zeta * (1.0 - zeta * zeta) ** 0.5) if zeta > 0.0 else float("inf")
    return zeta, peak ** (bones - 1)


def chain_window(curves: list[Curve], frame_range: tuple[int, int]) -> tuple[int, int, bool, str | None]:
    """The frames a chain is simulated over: ``(start, end, loops, why not looping)``.

    A chain whose channels all loop (``Curve.cyclic``) over the same whole frames
    (first to last key) is simulated over that loop, whatever ``frame_range`` says,
    so the keys it gets still span exactly one period. Otherwise it is simulated
    over ``frame_range`` as not looping, with a reason when some channels loop.
    """
    spans = {(float(c.times[0]), float(c.times[-1])) for c in curves if c.cyclic}
    if not spans:
        return frame_range[0], frame_range[1], False, None
    if len(spans) > 1 or not all(c.cyclic for c in curves):
        return (*frame_range, False, "has channels that loop over different frames or do not loop: "
                "simulated over the frame range as not looping")
    (t0, t1), = spans
    if t0 != int(t0) or t1 != int(t1) or t1 - t0 < 2:
        return (*frame_range, False, f"loops over frames {t0:g}-{t1:g}, not whole frames (at least 2 apart): "
                "simulated over the frame range as not looping")
    return int(t0), int(t1), True, None


def spring_chain(curves: list[Curve], targets: np.ndarray, frame_start: int, params: MsdParams,
                 fps: float = PAPER_FPS, cyclic: bool = False) -> tuple[list[Curve], dict, list[str]]:
    """Simulate each curve against its sampled target and replace its keys in the range; returns (curves, stats, warnings).

    ``targets[c, j]`` is curve ``c`` evaluated at frame ``frame_start + j``; the
    curves are given root first by bone (the cascade's order). Keys outside the
    range stay as they were. A bone's four quaternion channels are made
    hemisphere-continuous before and unit-length after the simulation; Euler
    channels are unwrapped so no frame-to-frame step exceeds pi. ``fps`` (frames per
    second) is only used by ``solver: time``. With ``cyclic`` the range is one loop
    (last frame = first frame a period later): the spring starts in its periodic
    steady state and the last key is set equal to the first. ``stats`` go into the
    report: the range, the per-bone lag in frames behind its own curve (cascade mode), and the
    loop seam and sparse fit errors when they apply.
    """
    warnings: list[str] = []
    sampled = np.asarray(targets, dtype=np.float64)
    targets = sampled.copy()
    euler = [c for c, curve in enumerate(curves) if curve.prop == "rotation_euler"]
    if euler:
        targets[euler] = np.unwrap(targets[euler], axis=-1)
    quat_groups = _quaternion_groups(curves)
    if quat_groups:  # all bones at once: (frames, bones, 4)
        targets[quat_groups] = hemisphere_continuous(targets[quat_groups].transpose(2, 0, 1)).transpose(1, 2, 0)
    grouped = {i for g in quat_groups for i in g}
    partial = sorted({c.bone for i, c in enumerate(curves) if c.prop == "rotation_quaternion" and i not in grouped})
    if partial:
        warnings.append("quaternion channels not all keyed, left un-normalised on bones: " + ", ".join(partial))
    frequency_hz = params.resolved().frequency_hz if params.solver == "time" else None
    if frequency_hz is not None and frequency_hz > fps / 2.0:
        warnings.append(f"msd frequency {frequency_hz:g} Hz is above half the frame rate ({fps / 2.0:g} Hz): "
                        "whole-frame keys cannot show its oscillation")

    if params.mode == "cascade":
        compounding = cascade_gain(params, len({c.bone for c in curves}))
        if compounding and compounding[1] > 2.0:
            warnings.append(f"mode: cascade with damping ratio {compounding[0]:.2g} compounds the spring's resonance "
                            f"down the chain (up to {compounding[1]:.3g}x at its last bone): expect the tip to whip; "
                            "a damping ratio of 0.71 or more does not compound")
        values, velocities = _cascade(curves, targets, quat_groups, params, fps, cyclic)
    else:
        # a curve the time solver can follow itself, unless its targets were unwrapped or sign-flipped
        followed = [c if np.array_equal(sampled[i], targets[i]) and exact.follows(c, frame_start, sampled[i]) else None
                    for i, c in enumerate(curves)] if params.solver == "time" else None
        values, velocities = _spring(targets, quat_groups, params, fps, cyclic, followed, frame_start)

    count = targets.shape[1]
    frames = frame_start + np.arange(count, dtype=np.float64)
    stats: dict = {"frames": [frame_start, frame_start + count - 1], "cyclic": cyclic}
    if params.mode == "cascade":  # the lag down the chain is what a cascade is for (measured only there)
        lags = lag_frames(values, targets)
        bone_lags = defaultdict(list)
        for c, curve in enumerate(curves):
            bone_lags[curve.bone].append(lags[c])
        stats["lag_frames"] = {b: (float(np.nanmean(v)) if np.isfinite(v).any() else None)
                               for b, v in bone_lags.items()}
    if cyclic:
        value_jump, velocity_jump = seam_error(values, velocities)
        stats["seam_error"] = {"value": float(value_jump.max(initial=0.0)),
                               "velocity_per_frame": float(velocity_jump.max(initial=0.0))}
        values[:, -1] = values[:, 0]  # the loop's first == last key, exactly

    lo, hi = frames[0], frames[-1]
    result, kept, worst, squares = [], 0, 0.0, 0.0
    dense = new_keys_per_frame(frames, values) if params.keys == "dense" else None
    for c, curve in enumerate(curves):
        if params.keys == "sparse":
            keys, played = sparse_keys(frame_start, values[c], params.tolerance, cyclic)
            error = played - values[c]
            kept, worst, squares = kept + len(keys["co"]), max(worst, float(np.abs(error).max())), squares + error @ error
        else:
            keys = dense[c]
        times = curve.times
        if times[0] < lo or times[-1] > hi:  # keys outside the range stay (times are sorted)
            keys = concat_keys([select_keys(curve.keys, (times < lo) | (times > hi)), keys])
        result.append(curve.with_keys(keys, recalc_handles=True))
    if params.keys == "sparse" and curves:
        dense = count * len(curves)
        stats["sparse"] = {"keys": kept, "dense_keys": dense, "key_ratio": kept / dense, "max_error": worst,
                           "rms_error": float(np.sqrt(squares / dense))}
    return result, stats, warnings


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


def run_pass(spec, ctx) -> dict[str, dict]:
    """Spring every selected channel against its own curve sampled at whole frames; stats per chain."""
    windows = {}
    for chain, bone_ids in ctx.selected.items():
        ids = [cid for group in bone_ids for cid in group]  # root first: the cascade's order
        if ids:
            windows[chain] = (ids, *chain_window([ctx.state[c] for c in ids], ctx.frame_range))
    # One sampler call per window, not per chain: each call costs Blender a scratch action.
    sampled, blocks = {}, {}  # channel -> its samples; the channels of a window -> all their samples
    for window in dict.fromkeys((start, end) for _, start, end, _, _ in windows.values()):
        ids = [c for chain_ids, *span, _, _ in windows.values() if tuple(span) == window for c in chain_ids]
        blocks[tuple(ids)] = ctx.sample([ctx.state[c] for c in ids], *window)
        sampled.update(zip(ids, blocks[tuple(ids)]))
    for chain, (_ids, _start, _end, _cyclic, why) in windows.items():
        if why:
            ctx.warnings.append(f"pipeline[{spec.index}] (msd): chain {chain!r} {why}")
    out: dict[str, dict] = {chain: {} for chain in ctx.selected}
    for group in _spring_groups(windows, spec.params):
        ids = [c for chain in group for c in windows[chain][0]]
        _, start, _end, cyclic, _why = windows[group[0]]
        block = blocks.get(tuple(ids))  # a rig's one group is its one window: no restacking
        targets = block if block is not None else np.array([sampled[c] for c in ids])
        new, stats, warnings = spring_chain([ctx.state[c] for c in ids], targets, start, spec.params, ctx.fps, cyclic)
        ctx.state.update(zip(ids, new))
        for chain in group:
            out[chain].update(stats)
        ctx.warnings.extend(warnings)
    return out


def _check(params: MsdParams) -> list[tuple[str | None, str]]:
    problem = stability_problem(params.k, params.m, params.d)
    if problem:
        return [(None, f"unstable spring: {problem}")]
    return [(key, f"is only used by solver: time (this pass uses solver: {params.solver})")
            for key in ("frequency_hz", "damping_ratio") if getattr(params, key) is not None and params.solver != "time"]


def _warn(params: MsdParams) -> list[str]:
    if params.solver == "per_frame" and params.d == 0.0:
        return ["damping d = 0 is marginally stable: the spring never settles"]
    if params.solver == "time" and params.damping_ratio == 0.0:
        return ["damping_ratio = 0 is undamped: the spring never settles"]
    return []


# The report's per-chain statistics of this pass (passes.CHAIN_STATS, the report schema's msdChain).
CHAIN_STATS = {'properties': {'frames': {'type': 'array',
                                         'items': {'type': 'integer'},
                                         'minItems': 2,
                                         'maxItems': 2,
                                         'description': 'the simulated range, whole frames'},
                              'cyclic': {'type': 'boolean'},
                              'lag_frames': {'type': 'object',
                                             'additionalProperties': {'type': ['number', 'null']},
                                             'description': "mode: cascade: per bone, lag behind the pass's "
                                                            'target, frames'},
                              'seam_error': {'type': 'object',
                                             'properties': {'value': {'type': 'number'},
                                                            'velocity_per_frame': {'type': 'number'}},
                                             'required': ['value', 'velocity_per_frame'],
                                             'description': 'loops only'},
                              'sparse': {'type': 'object',
                                         'properties': {'keys': {'type': 'integer', 'minimum': 0},
                                                        'dense_keys': {'type': 'integer', 'minimum': 0},
                                                        'key_ratio': {'type': 'number'},
                                                        'max_error': {'type': 'number'},
                                                        'rms_error': {'type': 'number'}},
                                         'required': ['keys', 'dense_keys', 'key_ratio', 'max_error', 'rms_error'],
                                         'description': 'keys: sparse only'}},
               'required': ['frames', 'cyclic']}


def _warn_at(params: MsdParams, fps: float) -> list[str]:
    """The per-frame spring counts frames, and its presets are tuned at 24 fps."""
    if params.solver == "per_frame" and abs(fps - 24) > 0.01:
        return [f"the msd spring is per frame and its presets are tuned at 24 fps: at {fps:g} fps its motion "
                f"is {fps / 24:.3g}x as fast in seconds (solver: time keeps it in seconds)"]
    return []


PASS = PassInfo(
    name="msd",
    params=MsdParams,
    channels=ROTATION_PROPS,
    run=run_pass,
    summary="mass-spring-damper follow-through on the chain's own curves (paper Eq. 4-6)",
    check=_check,
    resolve=MsdParams.resolved,
    warn=_warn,
    warn_at=_warn_at,
    size=lambda params, frames, seconds, channels, bones: frames * channels * KEY_VALUES,
    order=30,
)
