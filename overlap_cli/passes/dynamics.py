"""Pass 4 — world-space dynamics: spring chains driven by the body's motion (SPEC pass 4, VRMC_springBone 1.0).

Each chain bone is a joint whose *tail* is simulated in world space with the
Verlet update of the VRMC_springBone 1.0 specification, joint by joint from the
root, per internal step of ``dt = 1 / step_hz`` seconds:

    axis      = bone's +Y in its animated frame (parent as simulated, own animated rotation)
    next_tail = tail + (tail - prev_tail) (1 - drag) + axis stiffness dt + gravity_dir gravity dt + wind dt
    next_tail = head + normalize(next_tail - head) length            # rigid length (or stretched: stretch)
    each collider: push next_tail out of (shape + hit_radius), then back to the length
    collision: swept: the path over the step, relative to each collider, resolved at its first contact
    angle_limit, then pin: the swing from the animated direction clamped, then scaled by 1 - pin (pin_frames:
                by 1 - its eased weight at those frames too; a stretch's lengthening as well)
    rotation  = animated_rotation * swing(+Y -> next_tail, in the animated frame)
    scale[1]  = animated Y scale * the factor that plays the stretched (or rigid) length, from a chain's first
                stretched bone on (its frame sheared by the stretch above it, inherited in full)

(docs/SPEC.md gives the update exactly, in that order: integration, collision, limits, pins.)

Every length of the config (stiffness and gravity are lengths per second, the
wind too, hit_radius and the colliders' offsets, tails and radii) is in metres, as
in VRM, of the armature's own space: the scene's unit scale (metres per Blender
unit) converts them, so a rig modelled in centimetres with Unit Scale 0.01 takes
the same settings, and the armature object's world scale (taken at the first
frame; it must be uniform) scales them all, so a rig scaled in the scene moves as
the same rig unscaled, scaled. A collider's radius follows its bone's scale as its
offset does.

What plays is measured too: the written keys at each whole frame, posed by forward
kinematics on Blender's evaluation of the rig at that frame, against the colliders
there (``contacts_played``, ``max_penetration_played_m``). A frame between two steps
gets its blended pose pushed out of the colliders, joint by joint as a step does,
so its key is the collision-resolved pose at that frame (``collision: swept``: every
whole frame, to the nearest point at the bone's length outside them all). Between
whole frames the keys are played as Blender plays them (``play.curve_values``) at
the steps there and measured the same way (``contacts_played_subframes``,
``max_penetration_played_subframes_m``); swept, a step where they play inside a
collider deeper than ``subframe_tolerance`` is keyed with its simulated pose
(``_hold_between_frames``).

The spec's parameters are per update (inertia is not scaled by dt), so they
mean what a VRM runtime at ``step_hz`` updates per second makes of them; the
step is fixed in seconds, so the motion is the same at any frame rate. Whole
frames between steps get the swing blended (nlerp) between the two steps around
them. The parent's and the colliders' world matrices and the chain's animated
local transforms come from Blender's evaluation at every step (``ctx.rig``).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

from ..curves import Curve, channel_id, concat_keys, new_keys, select_keys
from ..errors import InputError
from ..lazy import np
from ..model import Collider, Wind, bone_data_path, mode_channels
from ..params import frame_entry
from ..play import curve_values
from ..rotations import (
    angle_of,
    euler_to_matrix,
    hemisphere_continuous,
    matrix_to_euler,
    matrix_to_quat,
    nlerp,
    normalize,
    qmul,
    quat_to_axis_angle,
    quat_to_matrix,
    swing,
)
from .registry import PassInfo, param
from .sparse import KEY_MODES, fit_chain

EVALUATIONS = ("adaptive", "steps", "frames")
PIN_KEYED = "keyed"  # pin_frames: at the frames where each chain bone has keys of its own
COLLISIONS = ("vrm", "swept")
SKIN = 1e-6  # swept collision: a resolved joint is left this fraction of its length outside the shape
OUTSIDE_ROUNDS = 12  # swept collision: the most times a joint goes round the colliders to get out of all
Y_AXIS = (0.0, 1.0, 0.0)  # a bone's own axis, a tuple: numpy takes it where it wants an array (no numpy at import)
IDENTITY = (1.0, 0.0, 0.0, 0.0)  # the quaternion of no swing (a tuple, as Y_AXIS)
WARMUP_TOLERANCE = 1e-6  # m: a loop's state repeats within this much at its start
WARMUP_MAX_CYCLES = 200
STEP_VALUES = 150  # float64s the simulation holds per step and chain bone (measured ~120; PassInfo.size)
KEY_VALUES = 25  # per frame and channel written (as msd's)
PLAYED_TOLERANCE_M = 1e-3  # m: a chain that plays deeper than this inside a collider is warned about
SUBFRAME_ROUNDS = 4  # swept: the most times the keys are played at the steps between frames and keyed where inside
SUBFRAME_ROOM = 0.05  # frames: a step between frames nearer a key than this is not keyed (KEY_MERGE_FRAMES: 0.01)
CONTACT_TOLERANCE_M = 1e-5  # m: a played joint this near a collider's surface, or inside, touches it
UNIFORM_TOLERANCE = 1e-5  # relative: an armature object's scale this close to the same on every axis is uniform
LENGTHS = ("stiffness", "gravity", "hit_radius")  # per-joint parameters in metres (per second)
@dataclass(frozen=True)
class DynamicsParams:
    """VRMC_springBone joint settings (``stiffness``, ``drag``, ``gravity``, ``hit_radius``, and the limits and pins
    ``angle_limit``, ``stretch``, ``pin`` may each be a pair ``[root, tip]``, linear over bone index / (n - 1)),
    the step rate, colliders and how they collide, wind, loop and key output."""

    stiffness: float | tuple = param(1.0, kind="pair", unit="m/s", low=0.0, high=1000.0, help="pull back to the animated direction (spec stiffnessForce)")
    drag: float | tuple = param(0.5, kind="pair", low=0.0, high=1.0, help="fraction of velocity lost per step (spec dragForce)")
    gravity: float | tuple = param(0.0, kind="pair", unit="m/s", low=0.0, high=1000.0, help="spec gravityPower, along gravity_dir")
    gravity_dir: tuple = param((0.0, 0.0, -1.0), kind="vector", option=True, help="world direction of gravity (Blender's down), normalised")
    hit_radius: float | tuple = param(0.0, kind="pair", unit="m", low=0.0, high=100.0, help="joint radius against colliders")
    step_hz: float = param(60.0, unit="Hz", option=True, low=1.0, high=10000.0, steers_evaluation=True,
                           help="internal steps per second")
    evaluate: str = param("adaptive", kind="choice", choices=EVALUATIONS, option=True, steers_evaluation=True,
                          help="adaptive: Blender evaluates the rig at whole frames, and at the steps between them "
                               "where interpolating could be off by more than evaluate_tolerance; steps: at every "
                               "step; frames: at whole frames, every step between them interpolated")
    evaluate_tolerance: float = param(1e-3, unit="m", low=0.0, high=1.0, option=True, steers_evaluation=True,
                                      help="evaluate: adaptive, the most a chain's joints may be estimated off "
                                           "exact evaluation where steps are interpolated")
    colliders: tuple = param((), kind="colliders", option=True, help="collider groups (top-level 'colliders:') this pass uses")
    collision: str = param("swept", kind="choice", choices=COLLISIONS, option=True,
                           help="swept: continuous, the joint's path over each step against the collider's "
                                "motion, resolved at the first contact: no joint ends a step or a whole frame "
                                "inside, or passes through (where the spec's result does neither, it is kept); "
                                "vrm: the spec's push out at the end of a step, then back to the length, bit for "
                                "bit (a joint can stay inside, and pass through a collider at speed)")
    subframe_tolerance: float = param(1e-4, unit="m", low=0.0, high=1.0, option=True,
                                      help="collision: swept, a step between whole frames gets keys only where a "
                                           "joint, as the keys play there, is deeper than this inside a collider "
                                           "(0: wherever it is past the skin)")
    angle_limit: float | tuple = param(180.0, kind="pair", unit="degrees", low=0.0, high=180.0, option=True,
                                       help="most a joint swings from its animated direction (a cone; 180: none)")
    stretch: float | tuple = param(0.0, kind="pair", low=0.0, high=1.0, option=True,
                                   help="the joint may lengthen along the bone, to (1 + stretch) times its length, "
                                        "keeping that fraction of the change per step (the length pulls back; "
                                        "0: rigid); written as Y-scale keys")
    pin: float | tuple = param(0.0, kind="pair", low=0.0, high=1.0, option=True,
                               help="weight of the joint's animated pose: its swing, and its stretch, are scaled "
                                    "by 1 - pin each step (1: the keys win)")
    pin_frames: tuple | str = param((), kind="frames", choices=(PIN_KEYED,), option=True,
                                    help="frames at which the keys win (weight 1, eased in and out over pin_fade): "
                                         "whole frames and 'first-last' ranges within the shot, e.g. [12, '40-60'], "
                                         "or keyed: each chain bone at its own keys' frames")
    pin_fade: float = param(2.0, unit="frames", low=0.0, high=1000.0, option=True,
                            help="pin_frames: how many frames the weight takes to ease from 1 to 0 on either side "
                                 "(smoothstep; 0: the pinned frames alone)")
    wind: Wind | None = param(None, kind="record", record=Wind, option=True, help="{dir, strength, turbulence, seed}")
    cyclic: bool = param(False, kind="bool", option=True, help="the range loops: start from the periodic steady state")
    keys: str = param("dense", kind="choice", choices=KEY_MODES, option=True, help="dense: a key per frame; sparse: fitted keys")
    tolerance: float = param(0.5, unit="degrees", low=0.0, high=180.0, low_open=True, option=True,
                             help="keys: sparse, most a chain bone's world direction may be off")


def along_chain(value, count: int) -> np.ndarray:
    """A number, or a ``[root, tip]`` pair linear in bone index / (count - 1), as one value per bone."""
    if isinstance(value, (tuple, list)):
        t = np.arange(count) / (count - 1) if count > 1 else np.zeros(count)
        return value[0] + (value[1] - value[0]) * t
    return np.full(count, float(value))


def pin_intervals(entries) -> np.ndarray:
    """``pin_frames`` entries (whole frames and ``"first-last"`` ranges) as ``(first, last)`` rows ``(K, 2)``."""
    return np.array([frame_entry(e) for e in entries], dtype=np.float64).reshape(-1, 2)


def frame_pin_weights(at, intervals: np.ndarray, fade: float, period: float | None = None) -> np.ndarray:
    """The weight of the animated pose at (fractional) frames ``at (T,)``: 1 within the pinned ``intervals``
    ``(K, 2)`` (first and last frame, inclusive), easing to 0 over ``fade`` frames on either side as
    ``x^2 (3 - 2 x)``, ``x = 1 - d / fade``, ``d`` the frames to the nearest interval (0 from ``d = fade`` on;
    ``fade`` 0: 1 within an interval, 0 elsewhere). ``period`` (frames): a loop, the intervals repeat."""
    at = np.asarray(at, dtype=np.float64)
    if not len(intervals):
        return np.zeros(at.shape)
    if period:
        intervals = np.concatenate([intervals - period, intervals, intervals + period])
    apart = np.maximum(intervals[None, :, 0] - at[:, None], at[:, None] - intervals[None, :, 1])
    d = np.maximum(apart, 0.0).min(axis=1)
    if fade <= 0.0:
        return (d <= 1e-9).astype(np.float64)
    x = np.clip(1.0 - d / fade, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


# --------------------------------------------------------------------------- time
def step_frames(start: int, end: int, fps: float, step_hz: float, cyclic: bool) -> tuple[np.ndarray, float]:
    """Frames (fractional) of the internal steps from ``start`` on, and the step in seconds.

    The steps cover ``end`` (the last one may lie past it). A loop gets a whole
    number of steps per period (``dt`` rounded to fit), so its state can repeat.
    """
    span_s = (end - start) / fps
    if cyclic:
        count = max(1, round(span_s * step_hz))
        dt = span_s / count
    else:
        dt = 1.0 / step_hz
        count = int(np.ceil(span_s / dt - 1e-9))
    return start + np.arange(count + 1) * dt * fps, dt


def wind_force(wind: Wind | None, seconds: np.ndarray) -> np.ndarray:
    """Wind per step ``(S, 3)``: ``strength (dir + turbulence noise(t))``, noise a seeded sum of sines per axis.

    numpy's legacy RandomState keeps its stream across versions and machines, so
    the same seed gives the same gusts everywhere.
    """
    if wind is None or wind.strength == 0.0:
        return np.zeros((len(seconds), 3))
    direction = normalize(wind.dir)
    rng = np.random.RandomState(wind.seed)
    freqs = rng.uniform(0.1, 1.5, size=(3, 4))  # Hz: slow gusts
    phases = rng.uniform(0.0, 2.0 * np.pi, size=(3, 4))
    noise = np.sin(2.0 * np.pi * freqs[None] * seconds[:, None, None] + phases[None]).sum(axis=-1) / 2.0
    return wind.strength * (direction[None] + wind.turbulence * noise)


def interpolate_matrices(matrices: np.ndarray, frames: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Transforms ``(F, ..., 4, 4)`` known at consecutive whole ``frames``, at fractional frames ``at``.

    Each matrix is split into translation, rotation (quaternion) and axis scales;
    translation and quaternion (hemisphere-aligned) follow a Catmull-Rom spline, so
    velocities are continuous across frames (a spring feels every kink of a linear
    blend), scales a straight line. ``at`` must lie within ``frames[1] .. frames[-2]``.
    """
    scale = np.linalg.norm(matrices[..., :3, :3], axis=-2)
    rotation = matrix_to_quat(matrices[..., :3, :3] / np.where(scale > 0, scale, 1.0)[..., None, :])
    rotation = hemisphere_continuous(rotation)
    translation = matrices[..., :3, 3]
    base = np.floor(at + 1e-9).astype(int) - int(frames[0])
    u = (at - frames[base]).reshape((-1,) + (1,) * (matrices.ndim - 2))

    def spline(values):
        p0, p1, p2, p3 = values[base - 1], values[base], values[base + 1], values[np.minimum(base + 2, len(frames) - 1)]
        return 0.5 * (2 * p1 + (p2 - p0) * u + (2 * p0 - 5 * p1 + 4 * p2 - p3) * u**2
                      + (3 * p1 - p0 - 3 * p2 + p3) * u**3)

    out = np.zeros(at.shape + matrices.shape[1:])
    out[..., :3, :3] = quat_to_matrix(normalize(spline(rotation))) * (
        scale[base] + (scale[base + 1] - scale[base]) * u)[..., None, :]
    out[..., :3, 3] = spline(translation)
    out[..., 3, 3] = 1.0
    return out


# The most a Catmull-Rom segment is off the motion it interpolates, per unit of its stencil's third difference, when
# the motion has one kink (a change of velocity) at a whole frame of the stencil: 4/27 of half the change, which is
# that difference.
KINK_ERROR = 2.0 / 27.0
# A kink between two whole frames leaves its own segment's third difference as small as nothing (halfway) but those
# of the segments either side differ by the change of velocity: the segment is off by at most 3/16 of that change.
OFF_FRAME_KINK_ERROR = 3.0 / 16.0


def interval_errors(matrices: np.ndarray, lever: np.ndarray, jumps: np.ndarray | None = None) -> np.ndarray:
    """Estimated most a point within ``lever`` of each transform's origin (its own units; ``(K,)``) is off where
    ``interpolate_matrices`` interpolates ``matrices (F, K, 4, 4)`` known at consecutive whole frames, per frame
    interval: ``(F - 1, K)``, row k for frames k..k+1, in the transforms' output units. ``jumps`` ``(F - 1,)``
    marks the intervals in which the motion may jump (a constant key's step): there the change across the
    interval counts in full, as the interpolation is anywhere between the values either side.

    Translation and (hemisphere-aligned) quaternion, the turn twice the quaternion's change over the lever (a
    chord of the point's path): ``KINK_ERROR`` times the segment's stencil's third difference plus
    ``OFF_FRAME_KINK_ERROR`` times how much the third differences of the segments either side differ; the
    linearly interpolated axis scales at an eighth of their larger second difference. A kink anywhere in time,
    the next one three frames or more away, is not underestimated (closer kinks, or motion that changes and
    comes back within a frame, cannot be told from smooth motion by whole frames); smooth motion is
    overestimated (a cubic's error is a fifth of the first term).
    """
    count = len(matrices)
    scale = np.linalg.norm(matrices[..., :3, :3], axis=-2)
    quat = hemisphere_continuous(matrix_to_quat(matrices[..., :3, :3] / np.where(scale > 0, scale, 1.0)[..., None, :]))
    k = np.arange(count - 1)
    p0, p1, p2, p3 = np.maximum(k - 1, 0), k, k + 1, np.minimum(k + 2, count - 1)
    full = max(count - 3, 1)  # the segments with a whole stencil, 1 .. count - 3 (the ends are not interpolated)
    before, after = np.clip(k - 1, 1, full), np.clip(k + 1, 1, full)

    def off(v):  # the segment's estimate, in v's units
        third = v[p3] - 3.0 * v[p2] + 3.0 * v[p1] - v[p0]
        out = KINK_ERROR * np.linalg.norm(third, axis=-1) + OFF_FRAME_KINK_ERROR * np.linalg.norm(
            third[after] - third[before], axis=-1)
        if jumps is not None:
            out = out + np.where(jumps.reshape((-1,) + (1,) * (out.ndim - 1)),
                                 np.linalg.norm(v[p2] - v[p1], axis=-1), 0.0)
        return out

    def second(a, b, c):
        return np.abs(scale[a] - 2.0 * scale[b] + scale[c]).max(axis=-1)

    reach = np.maximum(scale[p1], scale[p2]).max(axis=-1) * lever
    bent = np.maximum(second(p0, p1, p2), second(p1, p2, p3))
    if jumps is not None:
        bent = np.where(jumps[:, None], np.maximum(bent, 8.0 * np.abs(scale[p2] - scale[p1]).max(axis=-1)), bent)
    return off(matrices[..., :3, 3]) + 2.0 * off(quat) * reach + bent / 8.0 * lever


def jump_intervals(frames: np.ndarray, jumps) -> np.ndarray | None:
    """Which intervals between consecutive whole ``frames`` (``(F - 1,)``) hold one of the frames ``jumps`` at
    which the animation may step (a constant key: the new value from its frame on, so a step at frame t lies
    after t - 1, a whole frame's in the interval before it). None without jumps."""
    if jumps is None or not len(jumps):
        return None
    index = np.ceil(np.asarray(jumps, dtype=np.float64) - 1e-9).astype(int) - 1 - int(round(frames[0]))
    out = np.zeros(len(frames) - 1, dtype=bool)
    out[index[(index >= 0) & (index < len(out))]] = True
    return out


def chain_reach(rest) -> np.ndarray:
    """Per joint of a chain (``ChainRest``), the most the chain from that joint to the tip lies from the joint's
    head in any pose (bone units): the bones' lengths and the offsets of the heads after it."""
    offsets = np.linalg.norm(rest.rest[:, :3, 3], axis=-1)
    return np.cumsum((rest.length + np.append(offsets[1:], 0.0))[::-1])[::-1]


def tip_errors(sampled, parents: list[int], rests: list, colliders: list, collider_at: list[int],
               metres_per_unit: float) -> np.ndarray:
    """Estimated most each chain's joints are off (metres) where the steps between the whole frames of
    ``sampled`` (``RigSamples``: ``world`` rows ``parents[c]`` above each chain, ``collider_at[k]`` under each
    collider; ``basis`` the chains' bones, chain after chain) are interpolated, per frame interval:
    ``(F - 1, C)``.

    A chain is off by its parent's error over the chain's reach, plus each of its bones' own (over the reach
    from there, in the parent's scale); and by the most a collider's surface is off (over the shape's extent;
    a plane's: the distance to the chain's farthest reach). In the intervals holding one of ``sampled.jumps``
    (the frames a constant key steps at), the change across the interval counts in full (``interval_errors``).
    """
    size = float(np.linalg.norm(sampled.obj[0, :3, :3], axis=0).max())  # the armature object's scale
    frames = sampled.frames if getattr(sampled, "frames", None) is not None else np.arange(len(sampled.world))
    jumps = jump_intervals(frames, getattr(sampled, "jumps", None))
    parent = sampled.world[:, parents]
    parent_scale = np.linalg.norm(parent[..., :3, :3], axis=-2).max(axis=-1)  # (F, C)
    parent_scale = np.maximum(parent_scale[1:], parent_scale[:-1])
    reach = [chain_reach(r) for r in rests]
    root_reach = np.array([np.linalg.norm(r.rest[0, :3, 3]) + x[0] for r, x in zip(rests, reach)])
    out = interval_errors(parent, root_reach, jumps)
    offset = 0
    for c, (r, x) in enumerate(zip(rests, reach)):
        n = len(r.length)
        out[:, c] += interval_errors(sampled.basis[:, offset:offset + n], x, jumps).sum(axis=1) * parent_scale[:, c]
        offset += n
    for k, shape in zip(collider_at, colliders):
        own = sampled.world[:, k]
        if shape.kind == "plane":
            apart = np.linalg.norm(parent[..., :3, 3] - own[:, None, :3, 3], axis=-1).max(axis=0)
            extent = (apart + root_reach * parent_scale.max(axis=0)) / max(
                float(np.linalg.norm(own[:, :3, :3], axis=-2).min()), 1e-300)
        else:
            ends = [shape.offset, getattr(shape, "tail", None) or shape.offset]  # (a sphere has no tail)
            extent = np.full(len(rests), max(float(np.linalg.norm(e)) for e in ends) + shape.radius)
        for c in range(len(rests)):
            out[:, c] = np.maximum(out[:, c], interval_errors(own[:, None], extent[c:c + 1], jumps)[:, 0])
    return out / max(size, 1e-300) * metres_per_unit


def step_intervals(frames_step: np.ndarray, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per step (frame ``frames_step``): whether it falls between whole frames, and the interval of the whole frames
    ``at`` (consecutive) it lies in (k: ``at[k]``..``at[k + 1]``)."""
    between = np.abs(frames_step - np.round(frames_step)) >= 1e-9
    interval = np.clip(np.floor(frames_step + 1e-9).astype(int) - int(at[0]), 0, len(at) - 2)
    return between, interval


def adaptive_steps(frames_step: np.ndarray, at: np.ndarray, errors: np.ndarray, tolerance: float) -> np.ndarray:
    """Which steps Blender evaluates exactly: those between whole frames (``at``, consecutive) in an interval
    whose estimated error ``errors (F - 1, C)`` exceeds ``tolerance`` for some chain."""
    between, interval = step_intervals(frames_step, at)
    return between & (errors.max(axis=1, initial=0.0)[interval] > tolerance)


def steps_between_frames(sampled, at: np.ndarray, frames_step: np.ndarray, exact: np.ndarray):
    """``sampled`` (``RigSamples``) as rows at the steps: whole frames ``at`` (consecutive, the first rows),
    then the steps ``exact`` picks (the following rows, in order); a step at a whole frame is that frame's
    row, every other one is interpolated (``interpolate_matrices``). Returns ``(world, basis)``."""
    count = len(at)
    whole = ~step_intervals(frames_step, at)[0]
    rows = np.searchsorted(at, np.round(frames_step[whole]))
    out = []
    for values in (sampled.world, sampled.basis):
        steps = interpolate_matrices(values[:count], at, frames_step)
        steps[whole] = values[rows]
        steps[exact] = values[count:count + int(exact.sum())]
        out.append(steps)
    return out[0], out[1]


# --------------------------------------------------------------------------- the simulation
@dataclass
class SimResult:
    swing: np.ndarray  # (S, C, N, 4) correction of each bone in its animated frame
    tail: np.ndarray  # (S, C, N, 3) world tails
    contacts: np.ndarray  # (C, G) steps with a push by a collider of group g
    penetration: np.ndarray  # (C,) deepest a tail stays inside a collider after solving (world units)
    state: tuple[np.ndarray, np.ndarray]  # (tail, prev_tail) after the last step
    stretch: np.ndarray | None = None  # (S, C, N) each bone's Y-scale factor that plays its tail (None: all 1)
    near: np.ndarray | None = None  # (S,) steps at which some joint, simulated or as any pose plays, may touch a
    # collider (BroadPhase; None: every step)


def _split_basis(basis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local matrices ``T R S`` -> (``T R`` as 4x4, ``S`` as 4x4 diagonal)."""
    scale = np.linalg.norm(basis[..., :3, :3], axis=-2)  # column lengths
    tr = basis.copy()
    tr[..., :3, :3] = basis[..., :3, :3] / np.where(scale > 0, scale, 1.0)[..., None, :]  # scale 0: caught later
    s = np.zeros(basis.shape)
    s[..., 0, 0], s[..., 1, 1], s[..., 2, 2], s[..., 3, 3] = scale[..., 0], scale[..., 1], scale[..., 2], 1.0
    return tr, s


def _rot4(q: np.ndarray) -> np.ndarray:
    m = np.zeros(q.shape[:-1] + (4, 4))
    m[..., :3, :3] = quat_to_matrix(q)
    m[..., 3, 3] = 1.0
    return m


def placed(colliders: list[Collider], world: np.ndarray) -> list:
    """Each collider in world space at each step (``Collider.placed``), its bone's matrices ``world (S,K,4,4)``."""
    return [shape.placed(world[:, k]) for k, shape in enumerate(colliders)]


@functools.cache
def _turn_tables() -> tuple[np.ndarray, ...]:
    """_turn_from_y's index and sign tables (pick: its entries, row-major x x x x y z x z z; sign; corners; by),
    built on first use: no numpy at import (``lazy``)."""
    return (np.array([0, 0, 0, 0, 1, 2, 0, 2, 2]), np.array([1.0, 1.0, -1.0, -1.0, 1.0, -1.0, -1.0, 1.0, 1.0]),
            np.array([0, 2, 6, 8]), np.array([0, 2, 2, 2]))


def _turn_from_y(to: np.ndarray) -> np.ndarray:
    """Rotation matrices (C,3,3) of the shortest arc taking +Y onto unit vectors ``to`` (C,3) (Rodrigues, written
    out: the axis is Y x to = (z, 0, -x)). Straight down (-Y) turns half about X."""
    y = to[:, 1]
    opposite = y < -1.0 + 1e-12
    flipped = opposite.any()
    k = 1.0 / (1.0 + (np.where(opposite, 0.0, y) if flipped else y))
    # In few numpy calls (this runs per joint and step): row-major x, x, -x, -x, y, -z, -x, z, z, then the
    # corners 0, 2, 6, 8 become 1 - x x k, -x z k, -x z k, 1 - z z k, multiplied left to right.
    pick, sign, at, by = _turn_tables()
    m = to[:, pick] * sign
    corners = m[:, at] * to[:, by]
    corners *= k[:, None]
    corners[:, ::3] = 1.0 - corners[:, ::3]
    m[:, at] = corners
    m = m.reshape(-1, 3, 3)
    if flipped:
        m[opposite] = np.diag([1.0, -1.0, -1.0])
    return m


def _toward(direction: np.ndarray, axis: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """Unit ``direction`` (..., 3) turned toward unit ``axis`` (..., 3), in their plane, until it is at most
    ``limit`` (...) radians from it (unchanged when it is already). Straight opposite the axis: turned about X
    or Z."""
    cos = np.clip(np.sum(direction * axis, axis=-1), -1.0, 1.0)
    over = np.arccos(cos) > limit
    if not over.any():
        return direction
    across = direction - cos[..., None] * axis
    size = np.sqrt(np.sum(across * across, axis=-1))
    helper = np.where(np.abs(axis[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    fallback = np.cross(axis, helper)
    across = np.where((size > 1e-12)[..., None], across, fallback)
    across = across / np.sqrt(np.sum(across * across, axis=-1, keepdims=True))
    turned = np.cos(limit)[..., None] * axis + np.sin(limit)[..., None] * across
    return np.where(over[..., None], turned, direction)


def _outside(geometry, acting, step, head, reach, point, skin, rounds: int = OUTSIDE_ROUNDS):
    """``point`` at ``reach`` from ``head`` out of every acting collider (``project_out``, each in turn, round
    them again while one still holds it: in a corner a push out of one goes into another); ``acting`` (..., K)."""
    for _ in range(rounds):
        for k, shape in enumerate(geometry):
            point = np.where(acting[..., k, None], shape.project_out(point, head, reach, skin, step), point)
        if all(not np.any((shape.distance(point, skin, step) < -SKIN * reach) & acting[..., k])
               for k, shape in enumerate(geometry)):
            break
    return point


def _sweep(geometry, acting, step: int, head, reach, start, wanted, got, hit):
    """Continuous collision of one joint of every chain at ``step``. The joint's path over the step, relative to
    collider k, is the straight line from ``start[k]`` (its previous tail carried by the collider's motion over
    the step, so in the collider's place at the step) to ``got`` (the spec's result). Where that path enters a
    collider (``first_contact``) or ends inside one, the joint goes instead along the path it wanted (to
    ``wanted``, its tail before any push) up to the first contact with any collider, slides on from there with
    the rest of that motion less its part into the surface, and goes to the distance ``reach`` from ``head``
    outside every collider (``_outside``). So it
    never passes through a collider (its free path ends at the first contact, the rest runs along the surface)
    and never ends inside one where any point at its reach is outside; where the spec's result does neither it is
    kept. ``start`` None: the first step, no path, the end alone. ``acting (C,K)``; ``hit (C,)``. A resolved
    joint sits ``SKIN`` of its length outside the surface, and a path entering less deep than that is not a
    contact. Returns the tail (C,3) and which colliders resolved it (C,K)."""
    chains, count = len(head), len(geometry)
    skin, grace = hit + SKIN * reach[:, 0], hit - SKIN * reach[:, 0]
    begins = start is None
    if begins:
        start = [got] * count

    def contacts(point):
        return np.stack([np.where(acting[:, k], shape.first_contact(point if begins else start[k], point, grace,
                                                                    step), np.inf)
                         for k, shape in enumerate(geometry)])  # (K, C)

    resolved = np.zeros((chains, count), dtype=bool)
    flagged = np.isfinite(contacts(got)).any(axis=0)
    if not flagged.any():
        return got, resolved
    times = contacts(wanted)  # along the motion the joint wanted
    hit_any = flagged & np.isfinite(times).any(axis=0)
    first = np.argmin(times, axis=0)
    rows = np.arange(chains)
    t = np.where(hit_any, times[first, rows], 1.0)
    origin = wanted if begins else np.stack(start)[first, rows]
    contact = origin + t[:, None] * (wanted - origin)
    normal = np.stack([shape.signed_distance(contact, hit, step)[1] for shape in geometry])[first, rows]
    rest = (1.0 - t)[:, None] * (wanted - origin)
    slide = contact + rest + ((skin - grace)[:, None] - np.minimum(np.sum(rest * normal, axis=-1), 0.0)[:, None]
                              ) * normal
    point = _outside(geometry, acting, step, head, reach[:, 0],
                     np.where(hit_any[:, None], head + normalize(slide - head, nonzero=True) * reach, wanted), skin)
    resolved[rows, first] = hit_any
    return np.where(flagged[:, None], point, got), resolved


BROAD_MARGIN = 1e-7  # the broad phase's room, relative to the coordinates' size: far above rounding (1e-16)


def chain_extent(parent_r, rigid_r, rigid_t, scale, reach, length=None) -> np.ndarray:
    """How far each joint's tail, and the sphere of its reach, may lie from its chain's root head in any pose,
    per step: ``(S, C, N)``. The heads' offsets ``rigid_t (S,C,N,3,1)`` (in the parent bone's frame) stretched by
    the largest the frames above may stretch (spectral norms of ``parent_r (S,C,3,3)``, ``rigid_r (S,C,N,3,3)``
    and the largest of each bone's axis ``scale (S,C,N,3)``: the swings turn, nothing more), plus the most the
    joint reaches, ``reach (C, N)``; with ``length (C, N)``, at least its bone's length through its own frame, as
    any pose of the rig at the step places its tail (the keys as they play)."""
    frame = np.linalg.norm(parent_r, ord=2, axis=(-2, -1))  # (S, C): the parent's
    stretch = np.linalg.norm(rigid_r, ord=2, axis=(-2, -1)) * scale.max(axis=-1)  # (S, C, N)
    offset = np.sqrt(np.sum(rigid_t[..., 0] ** 2, axis=-1))  # (S, C, N)
    out = np.empty(offset.shape)
    heads = np.zeros(frame.shape)
    for i in range(offset.shape[2]):
        if i > 0:
            heads = heads + frame * offset[..., i]  # head i from head i - 1 through joint i - 1's frame
        frame = frame * stretch[..., i]
        out[..., i] = heads + (reach[:, i] if length is None else np.maximum(reach[:, i], frame * length[:, i]))
    return out


class BroadPhase:
    """Which colliders each joint of any chain can touch at each step, for ``_sweep``, from each collider's
    bounds (``bounds()``: a capsule or ball, or a plane's half-space) and how far each joint may lie from its
    chain's root head (``chain_extent``), all steps at once. A collider no joint i can reach at step s (neither
    its paths over the step relative to the collider, nor the sphere of its reach about its head, where
    ``_outside`` may take it) changes nothing in ``_sweep``: its first contacts are inf, its projections leave
    every point where it is; so ``_sweep`` over the others gives the same tails bit for bit, and over none is
    not called (it would return the spec's result). The tests keep ``BROAD_MARGIN`` of the coordinates' size of
    room, so rounding never clears a collider ``first_contact`` or ``project_out`` would find."""

    def __init__(self, geometry, carry: np.ndarray | None):
        self.count = len(geometry)
        bounds = [shape.bounds() for shape in geometry]
        self.capsules = [k for k, b in enumerate(bounds) if b[0] == "capsule"]
        self.halves = [k for k, b in enumerate(bounds) if b[0] == "half"]
        if len(self.capsules) + len(self.halves) != self.count:
            raise ValueError(f"unknown collider bounds: {sorted({b[0] for b in bounds})}")
        sizes = []
        if self.capsules:  # (Kc, S, ...): the segment's ends, its middle, the radius and the ball about the middle
            self.a, self.b, self.radius = (np.stack([bounds[k][j] for k in self.capsules], axis=1) for j in (1, 2, 3))
            self.middle = 0.5 * (self.a + self.b)
            self.ball = 0.5 * np.sqrt(np.sum((self.b - self.a) ** 2, axis=-1)) + self.radius
            sizes.append(np.abs(self.middle).max(axis=(1, 2)) + self.ball.max(axis=1))
        if self.halves:
            self.point, self.normal = (np.stack([bounds[k][j] for k in self.halves], axis=1) for j in (1, 2))
            sizes.append(np.abs(self.point).max(axis=(1, 2)))
        self.size = np.max(sizes, axis=0)  # (S,) the colliders' coordinates' size at each step
        if carry is not None:
            self.carry_r, self.carry_t = carry[..., :3, :3], carry[..., :3, 3]

    def near(self, root_head: np.ndarray, extent: np.ndarray, hit: np.ndarray, real: np.ndarray) -> list:
        """Per step, per joint, the colliders (indices, in order) that joint of some chain may touch: row 0 all of
        them, from step 1 on those not clear. Every tail and reach of joint i of chain c at step s lies within
        ``extent[s, c, i]`` of its chain's root head ``root_head[s, c]`` ``(S, C, 3)``, so its paths over the
        step lie within the ball about the middle of the two steps' balls (the earlier one carried by the
        collider: its centre moved, its radius times the motion's largest stretch) through both; clear when
        that ball is, of the collider grown by ``hit (C, N)`` plus a skin of the extent (the largest reach); the
        joints not ``real (C, N)`` (padding) touch nothing."""
        stretch = np.linalg.norm(self.carry_r, ord=2, axis=(-2, -1))  # (S-1, K)
        carried = np.einsum("skij,scj->skci", self.carry_r, root_head[:-1]) + self.carry_t[:, :, None]  # (S-1,K,C,3)
        now = root_head[1:, None]  # (S-1, 1, C, 3)
        earlier = stretch[:, :, None, None] * extent[:-1, None]  # (S-1, K, C, N)
        middle = 0.5 * (carried + now)
        radius = (0.5 * np.sqrt(np.sum((carried - now) ** 2, axis=-1))[..., None]
                  + np.maximum(earlier, extent[1:, None]))  # (S-1, K, C, N)
        size = (self.size[1:, None, None, None] + np.abs(middle).max(axis=-1)[..., None] + radius)
        room = radius + hit[None, None] + SKIN * extent[1:, None] + BROAD_MARGIN * size
        clear = np.ones(radius.shape, dtype=bool)
        if self.capsules:
            c = self.capsules
            apart = np.sqrt(np.sum((middle[:, c] - self.middle[1:, :, None]) ** 2, axis=-1))
            clear[:, c] = apart[..., None] - self.ball[1:, :, None, None] > room[:, c]
        if self.halves:
            h = self.halves
            height = np.sum((middle[:, h] - self.point[1:, :, None]) * self.normal[1:, :, None], axis=-1)
            clear[:, h] = height[..., None] > room[:, h]
        reached = np.swapaxes(~(clear | ~real).all(axis=2), 1, 2).tolist()  # (S-1, N, K)
        every = list(range(self.count))
        return [[every] * extent.shape[2]] + [[[k for k in every if row[k]] for row in step] for step in reached]

    def may_enter(self, step: int, colliders: list[int], previous: np.ndarray, got: np.ndarray, grace: np.ndarray
                  ) -> bool:
        """Whether the path of some chain's joint over ``step`` (1 on), relative to one of ``colliders``, from its
        tail at the step before ``previous`` (C, 3) carried by the collider's motion to the spec's result ``got``
        (C, 3), may enter the collider grown by ``grace`` (C,) (``_sweep``'s contacts: the joint radius less the
        skin); a capsule's by the ball about its segment's middle. Not: ``_sweep`` would return ``got``."""
        capsules = [j for j, k in enumerate(self.capsules) if k in colliders]
        halves = [j for j, k in enumerate(self.halves) if k in colliders]
        pick = [self.capsules[j] for j in capsules] + [self.halves[j] for j in halves]
        starts = np.einsum("kij,cj->kci", self.carry_r[step - 1, pick], previous) + self.carry_t[step - 1, pick, None]
        size = self.size[step] + float(np.abs(starts).max()) + float(np.abs(got).max())
        room = grace + BROAD_MARGIN * size  # (C,)
        if capsules:
            middle = self.middle[step, capsules][:, None]  # (Kc, 1, 3)
            d = got - starts[:len(capsules)]
            t = np.clip(np.sum((middle - starts[:len(capsules)]) * d, axis=-1)
                        / np.maximum(np.sum(d * d, axis=-1), 1e-300), 0.0, 1.0)
            off = starts[:len(capsules)] + t[..., None] * d - middle
            if (np.sum(off * off, axis=-1) <= (self.ball[step, capsules][:, None] + room) ** 2).any():
                return True
        if halves:
            point, normal = self.point[step, halves][:, None], self.normal[step, halves][:, None]
            lowest = np.minimum(np.sum((starts[len(capsules):] - point) * normal, axis=-1),
                                np.sum((got - point) * normal, axis=-1))
            if (lowest <= room).any():
                return True
        return False


def simulate(parent_world, rest, basis, length, stiffness, drag, gravity, hit_radius, gravity_dir, wind, dt,
             colliders: list[Collider], collider_world, collider_group, chain_groups, state=None, *,
             swept: bool = False, angle_limit=None, stretch=None, pin=None, broad_phase: bool = True) -> SimResult:
    """Run the spring over steps ``0..S-1`` for ``C`` chains of up to ``N`` joints (shorter chains padded).

    ``parent_world (S,C,4,4)``: world matrix of each chain's parent at each step;
    ``rest (C,N,4,4)``, ``length (C,N)`` (bone units; 0 pads); ``basis (S,C,N,4,4)``
    the animated local matrices; per-joint ``stiffness drag gravity hit_radius (C,N)``;
    ``wind (S,3)``; ``collider_world (S,K,4,4)``, ``collider_group (K,)`` its group
    index, ``chain_groups (C,G)`` which groups act on which chain. Step 0 is the
    animated pose at rest (``state=None``) or the given ``(tail, prev_tail)``.

    Each joint's update, in order: integration (and the length: rigid, or with ``stretch (C,N)`` in 0..1 the
    distance ``L + stretch (r - L)`` kept within ``L .. (1 + stretch) L``, ``r`` the integrated one, ``L`` the
    rest); collision (the spec's push, or ``swept``: ``_sweep``); ``angle_limit (C,N)`` (radians: the swing from
    the animated direction kept within it); ``pin (C,N)`` or per step ``(S,C,N)`` (the swing's angle, and a
    stretched joint's lengthening, scaled by ``1 - pin``). None: off (rigid, no limit, no pin), the spec's
    update exactly. ``broad_phase`` (swept): sweep each joint only against the colliders ``BroadPhase`` finds it
    can touch, the same tails bit for bit (False, or with a stretch: every collider, every step).

    A stretched joint lengthens as Blender plays a Y scale ``stretch`` (the result's, ``(S,C,N)``) on its bone:
    its children's heads, and their frames (inheriting the scale fully, so a bent child's frame is sheared),
    follow; every joint after a stretched one in its chain gets the factor that plays its own length under that
    frame (1 where nothing above or at it stretches: no scale).

    Everything that does not depend on the spring's state is computed for all
    steps at once; the loop over steps and joints (the spec's order: each joint
    sees its parent's new pose) carries each joint's world matrix and its inverse
    as 3x3 plus translation, so a step costs a few dozen small array operations.
    """
    steps, chains, joints = basis.shape[:3]
    real = length > 0
    length = np.where(real, length, 1.0)  # padding joints simulate harmlessly after a chain's last real joint
    moving, scale_m = _split_basis(basis)
    scale = np.stack([scale_m[..., 0, 0], scale_m[..., 1, 1], scale_m[..., 2, 2]], axis=-1)  # (S,C,N,3)
    rigid = rest[None] @ moving  # bone i's frame relative to its parent's pose, rigid (S,C,N,4,4)
    rigid_r, rigid_t = rigid[..., :3, :3], rigid[..., :3, 3:]
    rigid_rt = np.swapaxes(rigid_r, -1, -2)  # inverse of a rotation
    parent_r, parent_t = parent_world[..., :3, :3], parent_world[..., :3, 3]
    keep = (1.0 - drag).T[..., None]  # per joint (N, C, 1)
    stiff_dt = (stiffness * dt).T[..., None]
    scale_col = scale[..., None, :]  # scales the columns of a 3x3
    scale_row = scale[..., :, None]
    external = (gravity[None, :, :, None] * np.asarray(gravity_dir, float) + wind[:, None, None, :]) * dt
    geometry = placed(colliders, collider_world)
    acting = chain_groups[:, collider_group] if len(colliders) else np.zeros((chains, 0), bool)  # (C, K)
    acting = acting & real.T[:, :, None] if len(colliders) else acting  # (N, C, K): real joints only
    out_local = np.zeros((steps, chains, joints, 3))
    out_tail = np.zeros((steps, chains, joints, 3))
    contacts = np.zeros(chain_groups.shape, dtype=np.int64)
    penetration = np.zeros(chains)
    tail = np.zeros((chains, joints, 3))
    prev = np.zeros((chains, joints, 3))
    world_length = np.zeros((joints, chains, 1))  # the spec's boneLength: world distance head -> tail at step 0
    identity_turn = np.tile(np.eye(3), (chains, 1, 1))
    # Without scale on the chain or non-uniform scale above it, every frame is a rotation times one number, so
    # its transpose serves as its inverse for directions (they are normalised): no inverses to carry.
    columns = np.linalg.norm(parent_r, axis=-2)
    rigid_only = bool(np.allclose(scale, 1.0, rtol=0, atol=1e-12)
                      and np.allclose(columns, columns[..., :1], rtol=1e-9, atol=0))
    stretching = stretch is not None and bool(np.any((stretch > 0.0) & real))
    limiting = angle_limit is not None and bool(np.any((angle_limit < np.pi) & real))  # (padding joints: 0)
    pin = None if pin is None else np.broadcast_to(pin, (steps, chains, joints))  # per step
    pinning = pin is not None and bool(np.any((pin > 0.0) & real))
    if stretching:  # a stretched bone scales its frame along its Y: the frames below it are no rotations
        rigid_only = False
        scaled = np.logical_or.accumulate(stretch > 0.0, axis=1) & real  # (C, N): from the first stretched joint on
        out_stretch = np.ones((steps, chains, joints))
    parent_inv = parent_r if rigid_only else np.linalg.inv(parent_r)  # (unused when rigid_only)
    swept = swept and len(colliders) > 0
    broad = None
    if len(colliders) and steps > 1:  # each collider's motion over a step, as a transform: where a point riding on
        carry = collider_world[1:] @ np.linalg.inv(collider_world[:-1])  # it goes (S-1, K, 4, 4)
        broad = BroadPhase(geometry, carry) if broad_phase else None
    every = list(range(len(geometry)))
    near = None  # per step and joint, the colliders it may touch: with the broad phase, known after step 0
    # per joint, what its update needs beyond the spec's (the same for every step)
    limits = [limiting and bool(np.any((angle_limit[:, i] < np.pi) & real[:, i])) for i in range(joints)]
    pins = [pinning and bool(np.any((pin[:, :, i] > 0.0) & real[:, i])) for i in range(joints)]
    stretches = [stretching and bool(stretch[:, i].any()) for i in range(joints)]
    keep_i, stiff_i = list(keep), list(stiff_dt)
    rigid_r_j, rigid_t_j = np.moveaxis(rigid_r, 2, 1), np.moveaxis(rigid_t, 2, 1)  # (S, N, C, ...) views
    rigid_rt_j, scale_col_j, scale_row_j = (np.moveaxis(a, 2, 1) for a in (rigid_rt, scale_col, scale_row))
    external_j = np.moveaxis(external, 2, 1)
    add = np.add.reduce  # (what ndarray.sum calls, without its Python wrapper)
    for s in range(steps):
        if s == 1 and broad is not None and not stretching:  # (the joints' world lengths are taken at step 0;
            # a stretch scales the frames below it by factors chain_extent does not bound: every collider then)
            near = broad.near((parent_r @ rigid_t[:, :, 0])[..., 0] + parent_t,
                              chain_extent(parent_r, rigid_r, rigid_t, scale, world_length[..., 0].T, length * real),
                              hit_radius, real)
        p_r, p_t, p_inv = parent_r[s], parent_t[s], parent_inv[s]
        pushed = np.zeros(chain_groups.shape, dtype=bool)
        rigid_r_s, rigid_t_s, external_s = rigid_r_j[s], rigid_t_j[s], external_j[s]
        rigid_rt_s, scale_col_s, scale_row_s = rigid_rt_j[s], scale_col_j[s], scale_row_j[s]
        plain = p_r if stretching and s == 0 else None  # (step 0, stretching: the frames with no stretch in them)
        for i in range(joints):
            f_r = p_r @ rigid_r_s[i]  # joint i's animated frame (no own scale)
            head = (p_r @ rigid_t_s[i])[:, :, 0] + p_t
            if s == 0:
                f_plain = f_r if plain is None else plain @ rigid_r_s[i]  # the rest length: with no stretch above
                bone = f_plain[:, :, 1] * (scale[0, :, i, 1] * length[:, i])[:, None]  # animated head -> tail
                world_length[i] = np.sqrt((bone * bone).sum(axis=1, keepdims=True))
                nxt, before = (head + bone, head + bone) if state is None else (state[0][:, i], state[1][:, i])
            else:
                before = tail[:, i]
                axis_y = f_r[:, :, 1]
                nxt = (before + (before - prev[:, i]) * keep_i[i]
                       + axis_y / np.sqrt(add(axis_y * axis_y, axis=-1, keepdims=True)) * stiff_i[i]
                       + external_s[i])  # (normalize(nonzero=True), written out: the innermost loop)
            reach = world_length[i]
            if stretches[i]:  # lengthen toward the integrated distance, the rest as target
                apart = np.sqrt(np.sum((nxt - head) ** 2, axis=1, keepdims=True))
                give = stretch[:, i, None]
                reach = np.clip(reach + give * (apart - reach), reach, (1.0 + give) * reach)
            offset = nxt - head
            offset = offset / np.sqrt(add(offset * offset, axis=-1, keepdims=True)) * reach
            wanted = head + offset if swept else None  # (the swept path's end)
            for k, shape in enumerate(geometry):
                dist, direction = shape.signed_distance(head + offset, hit_radius[:, i], step=s)
                hit = (dist < 0.0) & acting[i, :, k]
                if hit.any():
                    moved = head + offset - direction * np.where(hit, dist, 0.0)[:, None]
                    offset = normalize(moved - head, nonzero=True) * reach
                    pushed[:, collider_group[k]] |= hit
            if swept:
                got = head + offset
                sweep = every if near is None else near[s][i]
                if sweep and near is not None and s > 0 and not broad.may_enter(
                        s, sweep, tail[:, i], got, hit_radius[:, i] - SKIN * reach[:, 0]):
                    sweep = []
                if sweep:
                    start = None if s == 0 else [(carry[s - 1, k, :3, :3] @ tail[:, i, :, None])[..., 0]
                                                 + carry[s - 1, k, :3, 3] for k in sweep]
                    got, resolved = _sweep([geometry[k] for k in sweep], acting[i][:, sweep], s, head, reach, start,
                                           wanted, got, hit_radius[:, i])
                    for j, k in enumerate(sweep):
                        pushed[:, collider_group[k]] |= resolved[:, j]
                offset = got - head
            limit_i, pin_i = limits[i], pins[i]
            if limit_i or pin_i:
                axis = normalize(f_r[:, :, 1], nonzero=True)  # the joint's animated direction
                direction = turned = offset / reach
                if limit_i:
                    turned = _toward(turned, axis, angle_limit[:, i])
                if pin_i:
                    angle = np.arccos(np.clip(np.sum(turned * axis, axis=1), -1.0, 1.0))
                    turned = _toward(turned, axis, (1.0 - pin[s, :, i]) * angle)
                offset = np.where(np.any(turned != direction, axis=1, keepdims=True), turned * reach, offset)
                if pin_i and stretches[i]:  # the pin holds the length too: its lengthening scaled by 1 - pin
                    kept = world_length[i] + (1.0 - pin[s, :, i, None]) * (reach - world_length[i])
                    offset, reach = offset / reach * kept, kept
            nxt = head + offset
            for k, shape in enumerate(geometry):  # what is left inside after every push
                dist = shape.distance(nxt, hit_radius[:, i], step=s)
                penetration = np.maximum(penetration, np.where(acting[i, :, k], -dist, 0.0))
            moved0 = s == 0 and swept and state is None and bool(np.any(np.abs(offset - wanted + head) > 0.0))
            prev[:, i], tail[:, i] = before, nxt
            if rigid_only:
                if s == 0 and state is None and not moved0:
                    local, turn = Y_AXIS, identity_turn  # exactly the animated pose
                else:
                    local = (offset[:, None, :] @ f_r)[:, 0, :]
                    local = local / np.sqrt(add(local * local, axis=-1, keepdims=True))
                    turn = _turn_from_y(local)
                p_r = f_r @ turn
            else:
                f_inv = rigid_rt_s[i] @ p_inv
                if s == 0 and state is None and not moved0:
                    local, turn = Y_AXIS, identity_turn
                else:
                    local = (f_inv @ offset[:, :, None])[:, :, 0]
                    local = local / np.sqrt(add(local * local, axis=-1, keepdims=True))
                    turn = _turn_from_y(local)
                p_r = f_r @ (turn * scale_col_s[i])  # joint i's world matrix: frame, swing, own scale
                p_inv = (turn.transpose(0, 2, 1) @ f_inv) / scale_row_s[i]
                if plain is not None:
                    plain = f_plain @ (turn * scale_col_s[i])
                if stretching and scaled[:, i].any():  # the Y scale that plays the tail at nxt: reach over length
                    factor = np.where(scaled[:, i], reach[:, 0] / (np.sqrt(add(p_r[:, :, 1] * p_r[:, :, 1], axis=-1))
                                                                   * length[:, i]), 1.0)
                    p_r, p_inv = p_r.copy(), p_inv.copy()
                    p_r[:, :, 1] *= factor[:, None]
                    p_inv[:, 1, :] /= factor[:, None]
                    out_stretch[s, :, i] = factor
            out_local[s, :, i], out_tail[s, :, i] = local, nxt
            p_t = head
        if s > 0:
            contacts += pushed
    out_local[:, ~real] = Y_AXIS
    touching = None if near is None else np.array([any(joint) for joint in near])
    if not (np.isfinite(out_local).all() and np.isfinite(out_tail).all()):  # a bug: never written as some pose
        raise FloatingPointError("simulate() computed a joint's direction as not a number")
    return SimResult(swing(Y_AXIS, out_local), out_tail, contacts, penetration, (tail.copy(), prev.copy()),
                     out_stretch if stretching else None, touching)


def simulate_loop(run, cycles: int = WARMUP_MAX_CYCLES, tolerance: float = WARMUP_TOLERANCE
                  ) -> tuple[SimResult, int, float]:
    """Warm a looping simulation up: run a cycle, start the next from its end state, until the start state repeats.

    ``run(state)`` simulates one cycle from ``state`` (None: the animated pose at rest).
    ``tolerance`` is in the simulation's (world) units. Returns the last cycle, the cycles run and the last
    change of the start state (world units).
    """
    result = run(None)
    change = np.inf
    for count in range(2, cycles + 1):
        start = result.state
        result = run(start)
        change = float(max(np.abs(result.state[0] - start[0]).max(), np.abs(result.state[1] - start[1]).max()))
        if change <= tolerance:
            return result, count, change
    return result, cycles, change


def frame_blend(step_at_frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whole frames as positions among the steps: index of the step at or before, and the fraction to the next."""
    lower = np.floor(step_at_frame + 1e-9).astype(int)
    return lower, np.clip(step_at_frame - lower, 0.0, 1.0)


# --------------------------------------------------------------------------- output channels
def rotation_values(mode: str, q: np.ndarray, animated: np.ndarray) -> np.ndarray:
    """Quaternions over time ``(F, 4)`` -> the bone's channel values in ``mode``, each frame nearest the
    animated values ``animated (F, 3 or 4)`` (quaternion sign, Euler turns and flips, axis-angle sign)."""
    if mode == "QUATERNION":
        sign = np.where(np.sum(q * animated, axis=-1) < 0, -1.0, 1.0)
        return q * sign[:, None]
    if mode == "AXIS_ANGLE":
        aa = quat_to_axis_angle(q)
        flip = np.sum(aa[:, 1:] * animated[:, 1:], axis=-1) < 0
        aa[flip] *= -1.0
        aa[:, 0] += 2.0 * np.pi * np.round((animated[:, 0] - aa[:, 0]) / (2.0 * np.pi))
        return aa
    return matrix_to_euler(quat_to_matrix(q), mode, compat=animated[:, :3])


def animated_quaternions(mode: str, values: np.ndarray) -> np.ndarray:
    """A bone's raw rotation values ``(F, 4)`` (quaternion; Euler x y z and a pad; axis-angle) -> unit quaternions."""
    if mode == "QUATERNION":
        return normalize(values)
    if mode == "AXIS_ANGLE":
        half = 0.5 * values[:, 0]
        return np.concatenate([np.cos(half)[:, None], normalize(values[:, 1:]) * np.sin(half)[:, None]], axis=1)
    return matrix_to_quat(euler_to_matrix(values[:, :3], mode))


# --------------------------------------------------------------------------- the pass
def run_pass(spec, ctx) -> dict[str, dict]:
    """Simulate every chain of the pass together and replace its bones' rotation keys over the frame range."""
    params: DynamicsParams = spec.params
    where = spec.where
    names = list(spec.chains)
    start, end = ctx.frame_range
    cyclic = params.cyclic or ctx.cyclic
    rests = [ctx.rig.chain_rest(ctx.chains[c], f"{where} chain {c!r}") for c in names]
    counts = [len(ctx.chains[c]) for c in names]
    joints, chains = max(counts), len(names)

    # config lengths are metres of the armature's space: the scene's unit scale says how many of its units
    groups = list(params.colliders)
    colliders, collider_group = [], []
    for g, group in enumerate(groups):
        for shape in ctx.collider_groups[group]:  # in their bones' space: the world matrices scale them
            colliders.append(shape.scaled(1.0 / ctx.rig.metres_per_unit))
            collider_group.append(g)
    chain_bones = {b for c in names for b in ctx.chains[c]}
    own = [s for s in colliders if isinstance(s.source, str)]  # on a bone of this armature
    for shape in own:
        if shape.bone in chain_bones:
            raise InputError(f"collider bone {shape.bone!r} is in a chain this pass simulates: it cannot collide "
                             "with itself", where=where)
    ctx.rig.check_bones([s.bone for s in own], f"{where} colliders")
    for shape in colliders:  # on another armature's bone, or an object: each named where its entry is
        if not isinstance(shape.source, str):
            ctx.rig.check_bones([shape.source], shape.where or f"{where} colliders")

    frames_step, dt = step_frames(start, end, ctx.fps, params.step_hz, cyclic)
    whole = np.arange(start, end + 1, dtype=np.float64)
    parents = [r.parent for r in rests]
    flat_bones = [b for c in names for b in ctx.chains[c]]
    world_bones = list(dict.fromkeys(parents + [s.source for s in colliders]))  # (another object's: a pair)
    keyed = {ctx.state[cid].bone for cid in ctx.state}
    still = frozenset(b for b in flat_bones if b not in keyed)
    began = time.perf_counter()
    exact = np.zeros(len(frames_step), dtype=bool)  # steps Blender evaluates (adaptive: beyond the tolerance)
    if params.evaluate == "steps":  # Blender at every step and at every whole frame (what plays is measured there)
        snapped = np.where(np.abs(frames_step - np.round(frames_step)) < 1e-9, np.round(frames_step), frames_step)
        at = np.union1d(snapped, whole)
        sampled = ctx.rig.evaluate(at, world_bones, flat_bones, still)
        rows = np.searchsorted(at, whole)
        frame_world, frame_basis = sampled.world[rows], sampled.basis[rows]
        sampled.world, sampled.basis = sampled.world[np.searchsorted(at, snapped)], sampled.basis[np.searchsorted(at, snapped)]
        interpolated_error = np.zeros(chains)
    else:  # Blender at whole frames around the steps; the steps in between interpolated, or (adaptive) exact where
        # the interpolation's estimated error at a chain exceeds the tolerance
        at = np.arange(np.floor(frames_step[0]) - 1, np.ceil(frames_step[-1] - 1e-9) + 2)
        estimate = {}
        parent_rows = [world_bones.index(p) for p in parents]
        collider_rows = [world_bones.index(s.source) for s in colliders]
        metres_per_unit = ctx.rig.metres_per_unit

        def refine(at_frames):  # (RigSamples at the whole frames ``at``) -> the steps to evaluate as well
            estimate["m"] = tip_errors(at_frames, parent_rows, rests, colliders, collider_rows, metres_per_unit)
            exact[:] = adaptive_steps(frames_step, at, estimate["m"], params.evaluate_tolerance)
            return frames_step[exact]

        if params.evaluate == "adaptive":
            sampled = ctx.rig.evaluate(at, world_bones, flat_bones, still, more=refine)
        else:
            sampled = ctx.rig.evaluate(at, world_bones, flat_bones, still)
            refine(sampled)
            exact[:] = False
        rows = np.searchsorted(at, whole)  # the whole frames, where what plays is measured
        frame_world, frame_basis = sampled.world[rows], sampled.basis[rows]
        if params.evaluate == "adaptive":
            sampled.world, sampled.basis = steps_between_frames(sampled, at, frames_step, exact)
        else:
            sampled.world = interpolate_matrices(sampled.world, at, frames_step)
            sampled.basis = interpolate_matrices(sampled.basis, at, frames_step)
        between, interval = step_intervals(frames_step, at)
        interpolated_error = estimate["m"][interval[between & ~exact]].max(axis=0, initial=0.0)
    object_world = sampled.obj[rows] if sampled.obj is not None else np.tile(np.eye(4), (len(whole), 1, 1))
    ctx.timings["evaluate"] = time.perf_counter() - began
    ctx.timings["evaluated_frames"] = len(at) + int(exact.sum())
    ctx.timings["evaluated_subframes"] = int(exact.sum())  # (adaptive) steps between whole frames evaluated
    began = time.perf_counter()
    size = _object_scale(object_world, whole, where, ctx.warnings)
    units = size / ctx.rig.metres_per_unit  # world units per config metre: the unit scale and the object's scale

    # padded per-chain arrays
    rest = np.tile(np.eye(4), (chains, joints, 1, 1))
    length = np.zeros((chains, joints))
    basis = np.tile(np.eye(4), (len(frames_step), chains, joints, 1, 1))
    basis_f = np.tile(np.eye(4), (len(whole), chains, joints, 1, 1))  # at the whole frames
    per_joint = {name: np.zeros((chains, joints)) for name in ("stiffness", "drag", "gravity", "hit_radius",
                                                               "angle_limit", "stretch", "pin")}
    offset = 0
    for c, (r, n) in enumerate(zip(rests, counts)):
        rest[c, :n], length[c, :n] = r.rest, r.length
        basis[:, c, :n] = sampled.basis[:, offset:offset + n]
        basis_f[:, c, :n] = frame_basis[:, offset:offset + n]
        for name, table in per_joint.items():  # lengths (per second) scale with the armature; the others do not
            table[c, :n] = along_chain(getattr(params, name), n) * (units if name in LENGTHS else 1.0)
        offset += n
    parent_world = sampled.world[:, [world_bones.index(p) for p in parents]]
    collider_world = sampled.world[:, [world_bones.index(s.source) for s in colliders]] if colliders else \
        np.zeros((len(frames_step), 0, 4, 4))
    parent_f = frame_world[:, [world_bones.index(p) for p in parents]]
    geometry_f = placed(colliders, frame_world[:, [world_bones.index(s.source) for s in colliders]]
                        if colliders else np.zeros((len(whole), 0, 4, 4)))
    chain_groups = np.ones((chains, len(groups)), dtype=bool)
    seconds = (frames_step - start) / ctx.fps
    wind = wind_force(params.wind, seconds) * units
    gravity_dir = normalize(params.gravity_dir)
    pin_steps = pin_frames = per_joint["pin"]  # (C, N); with pin_frames per step (S,C,N) and whole frame (F,C,N)
    held = None  # (F, C, N): whole frames whose keys are the animated pose (pin_frames)
    if params.pin_frames:
        weight_s, weight_f = _frame_pins(params, ctx, names, frames_step, whole, where, cyclic)
        pin_steps = 1.0 - (1.0 - per_joint["pin"]) * (1.0 - weight_s)  # both pins: the swing scaled by each
        pin_frames = 1.0 - (1.0 - per_joint["pin"]) * (1.0 - weight_f)
        held = (pin_frames >= 1.0) & (length > 0)

    def cycle(state):
        return simulate(parent_world, rest, basis, length, per_joint["stiffness"],
                        per_joint["drag"], per_joint["gravity"], per_joint["hit_radius"], gravity_dir, wind, dt,
                        colliders, collider_world, np.array(collider_group, dtype=int), chain_groups,
                        state, swept=params.collision == "swept", angle_limit=np.radians(per_joint["angle_limit"]),
                        stretch=per_joint["stretch"], pin=pin_steps)

    _check_scales(basis, parent_world, frames_step, names, ctx.chains, parents, where,
                  ctx.warnings, size)
    stats_loop = None
    if cyclic:
        result, cycles, change = simulate_loop(cycle, tolerance=WARMUP_TOLERANCE * units)
        change /= units
        stats_loop = {"warmup_cycles": cycles, "start_state_change_m": change}
        if change > WARMUP_TOLERANCE:
            ctx.warnings.append(f"{where}: the loop did not settle in {cycles} cycles (its start state still moves "
                                f"{change:.3g} m per cycle): the seam may show")
    else:
        result = cycle(None)

    animated = _animated_rotations(ctx, flat_bones, [m for r in rests for m in r.modes], start, end)
    # swing at whole frames, blended between the steps around each frame
    lower, frac = frame_blend((whole - start) / ctx.fps / dt)
    upper = np.minimum(lower + 1, len(frames_step) - 1)
    swing_f = nlerp(result.swing[lower], result.swing[upper], frac[:, None, None])  # (F, C, N, 4)
    stretch_f = None  # (F, C, N): each bone's Y-scale factor, blended linearly between the steps (None: all 1)
    if result.stretch is not None:
        stretch_f = result.stretch[lower] + (result.stretch[upper] - result.stretch[lower]) * frac[:, None, None]
    if held is not None:  # the keys win there exactly
        swing_f[held] = IDENTITY
        if stretch_f is not None:
            stretch_f[held] = 1.0
    basis_fs = basis_f  # the animated local matrices with the stretch in, as its scale keys play them
    if stretch_f is not None:
        basis_fs = basis_f.copy()
        basis_fs[..., :3, 1] *= stretch_f[..., None]
    acting = np.ones((joints, chains, len(colliders)), dtype=bool) & (length > 0).T[:, :, None]
    between = frac > 1e-9  # frames between two steps: their blended pose is pushed out of the colliders there
    swept = params.collision == "swept"
    why = SPEC_LEAVES if not swept else (  # what can still leave a swept chain inside
        "keys: sparse fits the keys to its tolerance, not to the colliders" if params.keys == "sparse" else
        "angle_limit and pin act after the collision and win over it")
    if swept:  # and every frame's, onto the colliders' surfaces as Blender places them there
        between = np.ones(len(whole), dtype=bool)
    if colliders and between.any():
        swing_f = _resolve_frames(parent_f, rest, basis_fs, length, swing_f, geometry_f, per_joint["hit_radius"],
                                  acting, between, swept, np.where(length > 0, np.radians(per_joint["angle_limit"]),
                                                                   np.pi), pin_frames)
        if held is not None:
            swing_f[held] = IDENTITY
    # every bone from a chain's first stretched one on plays its length by a Y scale (simulate)
    result_scaled = np.logical_or.accumulate(per_joint["stretch"] > 0.0, axis=1) & (length > 0)
    # the steps between whole frames, where what the keys play is checked (swept: and keyed where it is inside)
    sub = (np.abs(frames_step - np.round(frames_step)) >= 1e-9) & (frames_step < end)
    if result.near is not None:  # (the others: no pose of the rig there reaches a collider)
        sub &= result.near
    geometry_s = placed(colliders, collider_world[sub])
    out: dict[str, dict] = {}
    for c, chain in enumerate(names):
        bones = ctx.chains[chain]
        stats: dict = {"steps": len(frames_step) - 1, "step_s": dt, "deviation_deg": {}, "contacts": {},
                       "interpolation_error_m": float(interpolated_error[c])}
        deviation = np.degrees(angle_of(swing_f[:, c, :counts[c]]))  # (F, n)
        chain_values = []
        for i, bone in enumerate(bones):
            mode = rests[c].modes[i]
            anim_raw = animated[bone]
            q_anim = animated_quaternions(mode, anim_raw)
            q_new = hemisphere_continuous(qmul(q_anim, swing_f[:, c, i]))
            values = rotation_values(mode, q_new, anim_raw)
            if cyclic:
                values[-1] = values[0]
            chain_values.append(values)
        if params.keys == "sparse":  # every bone's world direction as played, within the tolerance (sparse.fit_chain)
            sparse_keys, fit_error = fit_chain(start, chain_values, rests[c].modes[:counts[c]], rests[c].rest[:counts[c]],
                                               params.tolerance, cyclic)
        for i, bone in enumerate(bones):
            prop, width = mode_channels(rests[c].modes[i])
            if params.keys == "sparse":
                keys_list = sparse_keys[i]
            else:
                keys_list = [new_keys(whole, chain_values[i][:, j]) for j in range(width)]
            for j in range(width):
                _put(ctx, bone, prop, j, keys_list[j], start, end)
            if stretch_f is not None and result_scaled[c, i]:
                values = _stretch_values(ctx, bone, stretch_f[:, c, i], basis_f[:, c, i], cyclic)
                _put(ctx, bone, "scale", 1, new_keys(whole, values), start, end)
            stats["deviation_deg"][bone] = {"max": float(deviation[:, i].max()), "mean": float(deviation[:, i].mean())}
        for g, group in enumerate(groups):
            stats["contacts"][group] = int(result.contacts[c, g])
        stats["max_penetration_m"] = float(result.penetration[c]) / units
        n = counts[c]
        depth_s, stats["subframe_keys"], _ = np.zeros((len(colliders), 0, n)), 0, 0
        if colliders and sub.any():
            depth_s, stats["subframe_keys"], _ = _hold_between_frames(
                ctx, bones, rests[c].modes[:n], frames_step[sub], parent_world[sub][:, c:c + 1], rest[c:c + 1, :n],
                basis[sub][:, c:c + 1, :n], length[c:c + 1, :n], geometry_s, per_joint["hit_radius"][c, :n],
                result.swing[sub][:, c, :n], result.tail[sub][:, c, :n], 2.0 * SKIN * length[c, :n] * size,
                params.subframe_tolerance * units, fix=swept and params.keys != "sparse",  # (a sparse fit's keys
                # are fitted to its tolerance: a key added between them would move the curve elsewhere past it)
                stretch_s=None if stretch_f is None else np.where(result_scaled[c, :n], result.stretch[sub][:, c, :n],
                                                                  0.0))
        _measure_between(stats, depth_s, collider_group, groups, units, frames_step[sub], bones,
                         f"{where}: chain {chain!r}", ctx.warnings, why)
        played = chain_values if params.keys == "dense" else _played_values(ctx, bones, rests[c].modes, start, end)
        rotation = np.stack([quat_to_matrix(animated_quaternions(m, v if v.shape[1] == 4 else
                                                                 np.column_stack([v, np.zeros(len(v))])))
                             for m, v in zip(rests[c].modes, played)], axis=1)[:, None]  # (F, 1, n, 3, 3)
        tails = _pose_tails(parent_f[:, c:c + 1], rest[c:c + 1, :n], basis_fs[:, c:c + 1, :n], length[c:c + 1, :n],
                            rotation)[:, 0]
        _measure_played(stats, tails, geometry_f, collider_group, groups, per_joint["hit_radius"][c, :n], units,
                        whole, bones, f"{where}: chain {chain!r}", ctx.warnings, why)
        if params.keys == "sparse":
            stats["sparse_max_direction_error_deg"] = float(fit_error.max(initial=0.0))
        if stretch_f is not None:
            stats["stretch_scale_max"] = float(stretch_f[:, c, :n].max())
        if cyclic:
            tails = result.tail[:, c, :counts[c]]
            stats["seam_error_m"] = float(np.linalg.norm(tails[-1] - tails[0], axis=-1).max()) / units
            stats.update(stats_loop)
        out[chain] = stats
    ctx.timings["simulate"] = time.perf_counter() - began  # the spring, blending and key building
    return out


def _check_scales(basis, parent_world, frames, names, chains, parents, where: str, warnings: list[str],
                  size: float = 1.0) -> None:
    """A bone scaled to nothing cannot be turned (an error); a scaled chain bone keeps its length from the first
    step, rigid, as the spec does (a warning). ``basis (S,C,N,4,4)``, ``parent_world (S,C,4,4)`` at the steps;
    ``size`` the armature object's scale."""
    scale = np.linalg.norm(basis[..., :3, :3], axis=-2)  # (S, C, N, 3)
    for c, chain in enumerate(names):
        flat = np.abs(np.linalg.det(parent_world[:, c, :3, :3])) <= 1e-12 * size ** 3
        if flat.any():
            raise InputError(f"bone {parents[c] or 'the armature'!r} above chain {chain!r} is scaled to nothing at "
                             f"frame {frames[flat.argmax()]:g}: dynamics cannot follow it", where=where)
        for i, bone in enumerate(chains[chain]):
            zero = scale[:, c, i].min(axis=-1) <= 1e-9
            if zero.any():
                raise InputError(f"bone {bone!r} has no length in world space at frame {frames[zero.argmax()]:g} "
                                 "(scaled to 0): dynamics cannot turn it", where=where)
            lo, hi = scale[:, c, i].min(), scale[:, c, i].max()
            if lo < 1.0 - 1e-6 or hi > 1.0 + 1e-6:
                warnings.append(f"{where}: bone {bone!r} is scaled ({lo:.4g} to {hi:.4g}): its world length is taken "
                                "at the first frame and kept rigid; the scale itself is kept on its own channels")


def _object_scale(obj_world: np.ndarray, frames: np.ndarray, where: str, warnings: list[str]) -> float:
    """The armature object's world scale at the first frame ``obj_world (F,4,4)``: one number (a rotation or a
    mirror times it), or an error; a warning when it changes over the range."""
    m = obj_world[:, :3, :3]
    gram = np.swapaxes(m, -1, -2) @ m  # scale**2 times the identity when uniform
    square = np.trace(gram, axis1=-2, axis2=-1) / 3.0
    if not square[0] > 1e-24:
        raise InputError(f"the armature object is scaled to nothing at frame {frames[0]:g}: dynamics cannot follow it",
                         where=where)
    uneven = np.abs(gram - square[:, None, None] * np.eye(3)).max(axis=(-2, -1)) > UNIFORM_TOLERANCE * square
    if uneven.any():
        e = int(uneven.argmax())
        axes = ", ".join(f"{x:.4g}" for x in np.linalg.norm(m[e], axis=0))
        raise InputError(f"the armature object is scaled unevenly ({axes}) at frame {frames[e]:g}: dynamics takes its "
                         "lengths in the armature's space and needs one scale for them; apply the scale (Object > "
                         "Apply > Scale) or scale the object the same on every axis", where=where)
    size = np.sqrt(square)
    if size.max() - size.min() > UNIFORM_TOLERANCE * size[0]:
        warnings.append(f"{where}: the armature object's scale changes over the range ({size.min():.4g} to "
                        f"{size.max():.4g}): dynamics takes its lengths at the first frame's ({size[0]:.4g})")
    return float(size[0])


def _pose_tails(parent_world, rest, basis, length, rotation) -> np.ndarray:
    """World tails ``(F,C,N,3)`` of chains whose local rotations are ``rotation (F,C,N,3,3)`` in place of the
    animated ones (location and scale as animated in ``basis``), under ``parent_world (F,C,4,4)``: Blender's
    forward kinematics, pose matrix = parent's . rest . basis."""
    moving, scale_m = _split_basis(basis)
    local = moving.copy()
    local[..., :3, :3] = rotation
    local = rest[None] @ local @ scale_m
    tails = np.empty(basis.shape[:3] + (3,))
    world = parent_world
    for i in range(basis.shape[2]):
        world = world @ local[:, :, i]
        tails[:, :, i] = world[..., :3, 1] * length[:, i, None] + world[..., :3, 3]
    return tails


def _resolve_frames(parent_world, rest, basis, length, swing_f, geometry, hit_radius, acting, between,
                    swept: bool = False, angle_limit=None, pin=None) -> np.ndarray:
    """The swings at whole frames ``swing_f (F,C,N,4)`` with, at the frames ``between`` two steps, each joint's
    tail pushed out of the colliders there as a step does (push, then back to the bone's length; ``swept``: to
    the nearest point at the bone's length outside each, ``project_out``), root first, so each joint sees its
    parent's new pose: the key at such a frame is the collision-resolved pose there. As in a step, pins and
    limits win over the push: it turns a joint only ``1 - pin`` (``(C,N)``, or per frame ``(F,C,N)``) of the
    way, and no farther from the animated direction than ``angle_limit (C,N)`` (radians; None: neither).
    ``parent_world (F,C,4,4)``, ``basis (F,C,N,4,4)``, the colliders' ``geometry`` at the frames."""
    moving, scale_m = _split_basis(basis)
    rigid = rest[None] @ moving
    length = np.where(length > 0, length, 1.0)  # padding joints: harmless, never pushed
    out = swing_f.copy()
    world = parent_world
    for i in range(basis.shape[2]):
        frame = world @ rigid[:, :, i]  # the joint's animated frame, before its swing and own scale
        world = frame @ _rot4(out[:, :, i]) @ scale_m[:, :, i]
        head = world[..., :3, 3]
        tail = world[..., :3, 1] * length[:, i, None] + head
        reach = np.linalg.norm(tail - head, axis=-1, keepdims=True)
        pushed = np.zeros(tail.shape[:2], dtype=bool)
        if swept:
            for k, shape in enumerate(geometry):
                pushed |= (shape.signed_distance(tail, hit_radius[:, i])[0] < 0.0) & acting[i, :, k] & between[:, None]
            if pushed.any():
                tail = _outside(geometry, acting[i][None] & pushed[..., None], None, head, reach[..., 0], tail,
                                hit_radius[:, i] + SKIN * reach[..., 0])
        for k, shape in enumerate(geometry if not swept else ()):
            dist, direction = shape.signed_distance(tail, hit_radius[:, i])
            hit = (dist < 0.0) & acting[i, :, k] & between[:, None]
            if hit.any():
                tail = head + normalize(tail - direction * np.where(hit, dist, 0.0)[..., None] - head) * reach
                pushed |= hit
        if pushed.any() and pin is not None and np.any(pin[..., i] > 0.0):  # the way back to the blended pose
            before = normalize(world[..., :3, 1])
            after = normalize(tail - head)
            apart = np.arccos(np.clip(np.sum(before * after, axis=-1), -1.0, 1.0))
            tail = head + _toward(after, before, (1.0 - pin[..., i]) * apart) * reach
        if pushed.any() and angle_limit is not None and np.any(angle_limit[:, i] < np.pi):
            axis = normalize(frame[..., :3, 1])  # the joint's animated direction
            tail = head + _toward(normalize(tail - head), axis, np.broadcast_to(angle_limit[:, i], pushed.shape)
                                  ) * reach
        if pushed.any():
            local = normalize(np.linalg.solve(frame[..., :3, :3], (tail - head)[..., None])[..., 0])
            out[:, :, i] = np.where(pushed[..., None], swing(Y_AXIS, local), out[:, :, i])
            world = frame @ _rot4(out[:, :, i]) @ scale_m[:, :, i]
    return out


def _played_at(ctx, bones: list[str], modes, frames: np.ndarray) -> list[np.ndarray]:
    """Each bone's rotation channels as its curves in ``ctx.state`` play at ``frames`` (any, fractional) without
    Blender (``play.curve_values``), ``(T, width)``; a channel with no curve plays the bone's pose value."""
    out = []
    for bone, mode in zip(bones, modes):
        prop, width = mode_channels(mode)
        fixed = ctx.rig.rotation_value(bone)
        columns = []
        for j in range(width):
            curve = ctx.state.get(channel_id(bone_data_path(bone, prop), j))
            columns.append(curve_values(curve, frames) if curve is not None else np.full(len(frames), fixed[j]))
        out.append(np.stack(columns, axis=1))
    return out


def _played_rotations(modes, values: list[np.ndarray]) -> np.ndarray:
    """Channel values ``(T, width)`` per bone -> local rotation matrices ``(T, 1, n, 3, 3)``."""
    return np.stack([quat_to_matrix(animated_quaternions(m, v if v.shape[1] == 4 else
                                                         np.column_stack([v, np.zeros(len(v))])))
                     for m, v in zip(modes, values)], axis=1)[:, None]


def _depths(geometry, tails: np.ndarray, hit) -> np.ndarray:
    """How deep each of ``tails (T, n, 3)`` is inside each collider placed at the T times (negative: outside),
    ``(K, T, n)``."""
    return np.stack([-shape.distance(tails, hit) for shape in geometry]) if geometry else np.zeros((0,) + tails.shape[:2])


def _hold_between_frames(ctx, bones: list[str], modes, frames: np.ndarray, parent, rest, basis, length, geometry,
                         hit, swing_s, tail_s, skin, tolerance: float, fix: bool,
                         stretch_s=None) -> tuple[np.ndarray, int, int]:
    """What a chain's written keys play at the steps between whole frames ``frames (T,)``, and (``fix``) the
    keys that keep it outside the colliders there. The curves in ``ctx.state`` are played there as Blender plays
    them (``_played_at``) and posed down the chain on the rig at the steps (``parent (T,1,4,4)``, ``basis
    (T,1,n,4,4)``, ``rest``, ``length``); where a joint plays deeper than ``skin (n,)`` and ``tolerance`` (world
    units; ``subframe_tolerance``) inside one of the colliders placed there (``geometry``, grown by ``hit (n,)``)
    and the step's simulated pose (``swing_s (T,n,4)``, tails ``tail_s (T,n,3)``) is outside them all (within
    ``skin``), every bone of the chain gets a key at that step
    with its simulated pose, and the curves are played again: new keys move the auto handles of the keys beside
    them, so up to ``SUBFRAME_ROUNDS`` times. A step within ``SUBFRAME_ROOM`` frames of a key is not keyed.
    ``stretch_s (T, n)``: the bones that play a stretch by their Y scale (``_stretch_values``) play it from their
    ``scale[1]`` curves (0 elsewhere: not stretched), and are keyed with their own Y scale times it.
    Returns the depths as played at last ``(K, T, n)``, the steps keyed and the rounds run."""
    rotation_s = matrix_to_quat(_split_basis(basis)[0][:, 0, :, :3, :3])  # (T, n, 4) animated local rotations
    own_y = np.linalg.norm(basis[:, 0, :, :3, 1], axis=-1)  # (T, n) each bone's own Y scale, as animated
    scaled = [] if stretch_s is None else [i for i in range(len(bones)) if stretch_s[:, i].any()]
    scale_ids = {i: channel_id(bone_data_path(bones[i], "scale"), 1) for i in scaled}
    simulated_out = (_depths(geometry, tail_s, hit) <= skin).all(axis=(0, 2))  # (T,)
    keyed = np.zeros(len(frames), dtype=bool)
    rounds = 0
    while True:
        values = _played_at(ctx, bones, modes, frames)
        played = basis
        if scaled:  # the Y scale as its keys play it, in place of the bone's own
            played = basis.copy()
            for i in scaled:
                played[:, 0, i, :3, 1] *= (curve_values(ctx.state[scale_ids[i]], frames) / own_y[:, i])[:, None]
        tails = _pose_tails(parent, rest, played, length, _played_rotations(modes, values))[:, 0]
        depth = _depths(geometry, tails, hit)
        inside = (depth > np.maximum(skin, tolerance)).any(axis=(0, 2)) & simulated_out & ~keyed
        if not fix or rounds == SUBFRAME_ROUNDS or not inside.any():
            return depth, int(keyed.sum()), rounds
        rounds += 1
        times = frames[inside]
        for i, (bone, mode) in enumerate(zip(bones, modes)):
            prop, width = mode_channels(mode)
            q = qmul(rotation_s[inside, i], swing_s[inside, i])
            new = rotation_values(mode, q, values[i][inside])  # each nearest what plays there now
            channels = [(channel_id(bone_data_path(bone, prop), j), new[:, j]) for j in range(width)]
            if i in scale_ids:
                channels.append((scale_ids[i], own_y[inside, i] * stretch_s[inside, i]))
            for cid, value in channels:
                curve = ctx.state[cid]
                near = np.abs(np.asarray(curve.times)[None, :] - times[:, None]).min(axis=1) < SUBFRAME_ROOM
                if not near.all():
                    ctx.state[cid] = curve.with_keys(concat_keys([curve.keys, new_keys(times[~near], value[~near])]),
                                                     recalc_handles=True)
        keyed |= inside  # (tried: a step near a key is left as it plays)


def _measure_between(stats: dict, depth: np.ndarray, collider_group, groups, units: float, frames, bones,
                     label: str, warnings: list[str], why: str) -> None:
    """Contacts and penetration of a chain as its keys play at the steps between whole frames, ``depth (K,T,n)``
    at ``frames (T,)`` (``_hold_between_frames``), into ``stats`` (``contacts_played_subframes.<group>``: steps with
    a joint on or inside a collider of the group; ``max_penetration_played_subframes_m``), and a warning when it
    plays inside a collider there."""
    touching = {group: np.zeros(depth.shape[1], dtype=bool) for group in groups}
    for k in range(len(depth)):
        touching[groups[collider_group[k]]] |= (depth[k] > -CONTACT_TOLERANCE_M * units).any(axis=1)
    stats["contacts_played_subframes"] = {group: int(hits.sum()) for group, hits in touching.items()}
    deepest = float(max(depth.max(initial=0.0), 0.0)) / units
    stats["max_penetration_played_subframes_m"] = deepest
    if deepest > PLAYED_TOLERANCE_M:
        k, t, i = np.unravel_index(int(np.argmax(depth)), depth.shape)
        warnings.append(f"{label} plays inside collider group {groups[collider_group[k]]!r} between frames: bone "
                        f"{bones[i]!r}'s tail {deepest:.3g} m deep at frame {frames[t]:.4g} "
                        f"(max_penetration_played_subframes_m; {why})")


def _played_values(ctx, bones: list[str], modes, start: int, end: int) -> list[np.ndarray]:
    """Each bone's rotation channels as Blender plays the keys just written, at whole frames ``(F, width)``."""
    out = []
    for bone, mode in zip(bones, modes):
        prop, width = mode_channels(mode)
        out.append(ctx.sample([ctx.state[channel_id(bone_data_path(bone, prop), j)] for j in range(width)], start, end).T)
    return out


SPEC_LEAVES = ("the spec's steps leave it where a push and the bone's length disagree, or let a fast collider "
               "through: collision: swept does neither")


def _measure_played(stats: dict, tails, geometry, collider_group, groups, hit_radius, units: float, frames,
                    bones, label: str, warnings: list[str], why: str = SPEC_LEAVES) -> None:
    """Contacts and penetration of a chain as it plays, ``tails (F,n,3)`` at the whole ``frames``, into ``stats``
    (``contacts_played.<group>``: frames with a joint on or inside a collider of the group;
    ``max_penetration_played_m``), and a warning when it plays inside a collider."""
    deepest, where_deepest = 0.0, None
    touching = {group: np.zeros(len(frames), dtype=bool) for group in groups}
    for k, shape in enumerate(geometry):
        dist, _ = shape.signed_distance(tails, hit_radius)
        group = groups[collider_group[k]]
        touching[group] |= (dist < CONTACT_TOLERANCE_M * units).any(axis=1)
        worst = np.unravel_index(int(np.argmin(dist)), dist.shape)
        if -dist[worst] / units > deepest:
            deepest, where_deepest = float(-dist[worst]) / units, (frames[worst[0]], bones[worst[1]], group)
    stats["contacts_played"] = {group: int(hits.sum()) for group, hits in touching.items()}
    stats["max_penetration_played_m"] = deepest
    if deepest > PLAYED_TOLERANCE_M:
        frame, bone, group = where_deepest
        warnings.append(f"{label} plays inside collider group {group!r}: bone {bone!r}'s tail {deepest:.3g} m deep "
                        f"at frame {frame:g} (max_penetration_played_m; {why})")


def _animated_rotations(ctx, bones: list[str], modes: list[str], start: int, end: int) -> dict[str, np.ndarray]:
    """Each chain bone's own rotation values at whole frames ``(F, 4)`` (``animated_quaternions``' layout): its
    curves as Blender plays them where it has them, its pose value where it has none."""
    frames = end - start + 1
    values, wanted = {}, []
    for bone, mode in zip(bones, modes):
        values[bone] = np.tile(ctx.rig.rotation_value(bone), (frames, 1))
        prop, width = mode_channels(mode)
        for j in range(width):
            cid = channel_id(bone_data_path(bone, prop), j)
            if cid in ctx.state:
                wanted.append((bone, j, cid))
    if wanted:
        sampled = ctx.sample([ctx.state[cid] for _, _, cid in wanted], start, end)
        for (bone, j, _), row in zip(wanted, sampled):
            values[bone][:, j] = row
    return values


def _stretch_values(ctx, bone: str, factor: np.ndarray, basis: np.ndarray, cyclic: bool) -> np.ndarray:
    """A stretched bone's Y scale at whole frames ``(F,)``: the stretch ``factor (F,)`` times its own, its curve
    as Blender plays it, or where it has none the pose's (the Y column of its animated local matrices ``basis
    (F,4,4)``): the keys that play the simulated length."""
    start, end = ctx.frame_range
    cid = channel_id(bone_data_path(bone, "scale"), 1)
    own = (ctx.sample([ctx.state[cid]], start, end)[0] if cid in ctx.state
           else np.linalg.norm(basis[:, :3, 1], axis=-1))
    values = own * factor
    if cyclic:
        values[-1] = values[0]
    return values


def _frame_pins(params, ctx, names: list[str], frames_step: np.ndarray, whole: np.ndarray, where: str,
                cyclic: bool) -> tuple[np.ndarray, np.ndarray]:
    """The ``pin_frames`` weight (``frame_pin_weights``) of each chain joint at the steps ``(S,C,N)`` and at the
    whole frames ``(F,C,N)``: the listed frames, each within the shot (else an error naming the entry), or
    (``keyed``) each bone's own keys' frames within the range (a warning when a chain has none)."""
    start, end = ctx.frame_range
    joints = max(len(ctx.chains[c]) for c in names)
    period = float(end - start) if cyclic else None
    at = np.concatenate([frames_step, whole])
    out = np.zeros((len(at), len(names), joints))
    if params.pin_frames == PIN_KEYED:
        for c, chain in enumerate(names):
            for i, bone in enumerate(ctx.chains[chain]):
                times = np.unique(np.concatenate([np.zeros(0)] + [curve.times for curve in ctx.state.values()
                                                                   if curve.bone == bone]))
                times = times[(times >= start - 1e-9) & (times <= end + 1e-9)]
                out[:, c, i] = frame_pin_weights(at, np.column_stack([times, times]), params.pin_fade, period)
            if not out[:, c].any():
                ctx.warnings.append(f"{where}: pin_frames: keyed, but no bone of chain {chain!r} has keys of its own "
                                    f"in frames {start}..{end}: nothing is pinned")
    else:
        intervals = pin_intervals(params.pin_frames)
        for k, (first, last) in enumerate(intervals):
            if first < start or last > end:
                what = f"frame {first:g}" if first == last else f"frames {first:g}-{last:g}"
                raise InputError(f"{what} outside the shot's frame range {start}..{end}: pin frames within it",
                                 where=f"{where}.pin_frames[{k}]")
        out[:] = frame_pin_weights(at, intervals, params.pin_fade, period)[:, None, None]
    return out[:len(frames_step)], out[len(frames_step):]


def _put(ctx, bone: str, prop: str, index: int, keys: dict, start: int, end: int) -> None:
    """Replace ``bone.prop[index]``'s keys over ``start..end`` (keys outside stay); create the channel if absent."""
    path = bone_data_path(bone, prop)
    cid = channel_id(path, index)
    curve = ctx.state.get(cid)
    if curve is None:
        ctx.state[cid] = Curve(path, index, bone, prop, keys, recalc_handles=True)
        return
    outside = (curve.times < start) | (curve.times > end)
    if outside.any():
        keys = concat_keys([select_keys(curve.keys, outside), keys])
    ctx.state[cid] = curve.with_keys(keys, recalc_handles=True)


def check(params: DynamicsParams) -> list[tuple[str | None, str]]:
    problems = []
    # Squares summed as numpy's norm does before its root (> 0 alike, NaN not), without numpy: presets run this.
    if not sum(x * x for x in params.gravity_dir) > 0:
        problems.append(("gravity_dir", "must not be the zero vector"))
    if params.wind is not None and params.wind.strength and not sum(x * x for x in params.wind.dir) > 0:
        problems.append(("wind", "dir must not be the zero vector"))
    if params.keys == "sparse" and max(params.stretch if isinstance(params.stretch, (tuple, list))
                                       else (params.stretch,)) > 0.0:  # (a number or [root, tip], in range)
        problems.append(("stretch", "is written as dense Y-scale keys, which keys: sparse does not fit: give "
                                    "keys: dense, or stretch: 0"))
    return problems


# The report's per-chain statistics of this pass (passes.CHAIN_STATS, the report schema's dynamicsChain).
CHAIN_STATS = {'properties': {'steps': {'type': 'integer', 'minimum': 0},
                              'step_s': {'type': 'number'},
                              'deviation_deg': {'type': 'object',
                                                'additionalProperties': {'type': 'object',
                                                                         'properties': {'max': {'type': 'number'},
                                                                                        'mean': {'type': 'number'}},
                                                                         'required': ['max', 'mean']},
                                                'description': 'per bone: angle to its animated direction, '
                                                               'degrees'},
                              'contacts': {'type': 'object',
                                           'additionalProperties': {'type': 'integer', 'minimum': 0},
                                           'description': 'per collider group: steps with a push'},
                              'max_penetration_m': {'type': 'number',
                                                    'description': 'deepest a tail stays inside a collider after a '
                                                                   "step's push (m, the armature's space)"},
                              'contacts_played': {'type': 'object',
                                                  'additionalProperties': {'type': 'integer', 'minimum': 0},
                                                  'description': 'per collider group: whole frames at which a '
                                                                 'joint, as the written keys play, is on or inside '
                                                                 'one of its colliders'},
                              'max_penetration_played_m': {'type': 'number',
                                                           'minimum': 0,
                                                           'description': 'deepest a tail is inside a collider at '
                                                                          'a whole frame as the written keys play '
                                                                          "(m, the armature's space)"},
                              'contacts_played_subframes': {'type': 'object',
                                                            'additionalProperties': {'type': 'integer',
                                                                                     'minimum': 0},
                                                            'description': 'per collider group: steps between '
                                                                           'whole frames at which a joint, as the '
                                                                           'written keys play, is on or inside '
                                                                           'one of its colliders'},
                              'max_penetration_played_subframes_m': {'type': 'number',
                                                                     'minimum': 0,
                                                                     'description': 'deepest a tail is inside a '
                                                                                    'collider at a step between '
                                                                                    'whole frames as the written '
                                                                                    "keys play (m, the armature's "
                                                                                    'space)'},
                              'subframe_keys': {'type': 'integer',
                                                'minimum': 0,
                                                'description': 'steps between whole frames keyed with the '
                                                               'simulated pose, where the keys played inside a '
                                                               'collider (collision: swept)'},
                              'interpolation_error_m': {'type': 'number',
                                                        'minimum': 0,
                                                        'description': 'estimated most a joint is off exact '
                                                                       'evaluation at the steps interpolated '
                                                                       'between whole frames (m; 0: none)'},
                              'seam_error_m': {'type': 'number'},
                              'warmup_cycles': {'type': 'integer', 'minimum': 0},
                              'start_state_change_m': {'type': 'number'},
                              'sparse_max_direction_error_deg': {'type': 'number'},
                              'stretch_scale_max': {'type': 'number',
                                                    'description': 'stretch: the largest Y-scale factor written '
                                                                   'on a chain bone (1: none)'}},
               'required': ['steps',
                            'step_s',
                            'deviation_deg',
                            'contacts',
                            'max_penetration_m',
                            'contacts_played',
                            'max_penetration_played_m',
                            'contacts_played_subframes',
                            'max_penetration_played_subframes_m',
                            'subframe_keys',
                            'interpolation_error_m']}

PASS = PassInfo(
    name="dynamics",
    params=DynamicsParams,
    channels=("rotation_euler", "rotation_quaternion", "rotation_axis_angle"),
    run=run_pass,
    summary="world-space spring chains driven by the body's motion (VRMC_springBone 1.0), colliders, wind",
    check=check,
    reads_world=True,
    joint_radius=lambda params: float(np.max(params.hit_radius)),  # a number or [root, tip]
    world_bones=lambda params, collider_groups: [s.bone for g in params.colliders for s in collider_groups[g]
                                                 if isinstance(s.source, str)],  # (of this armature)
    # the steps' matrices (S, bones, 4, 4) several times over, and a key per frame per channel
    size=lambda params, frames, seconds, channels, bones: (
        (int(seconds * params.step_hz) + 2) * bones * STEP_VALUES + frames * max(channels, 4 * bones) * KEY_VALUES),
    order=40,
)
