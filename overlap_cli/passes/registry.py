"""What a pass is: its parameters (types, ranges, defaults, units), default channels and function. Pure.

Each pass module declares one ``PassInfo``; ``PASSES`` (in ``passes/__init__``)
is the one table the config loader, the pipeline and ``overlap presets`` read.
A parameter is a dataclass field whose metadata (``param(...)``) says how the
config loader checks it, so adding a pass means writing one module.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

from ..lazy import np
from ..params import KINDS, number_text, param, range_problem, range_text  # noqa: F401 (a pass declares with param)

# Blender's frame limits (MINAFRAME, MAXFRAME): a config's frame_range lies within them.
FRAME_MIN, FRAME_MAX = -1048574, 1048574
# The most float64 values a pass may hold for its frame range (``PassInfo.size``: frames x channels, dynamics'
# steps x bones, times what each holds), checked before anything is allocated: 2 GB at the peak.
MAX_VALUES = 250_000_000

@dataclass
class PassContext:
    """What a pass's ``run`` sees and changes: the pipeline's state of every channel, and the rig.

    ``state`` maps channel id -> Curve (a pass replaces entries, never mutates a Curve);
    ``selected[chain]`` lists, per bone root first, the channel ids of that bone the pass works on;
    ``sample(curves, start, end)`` evaluates curves at whole frames as Blender plays them;
    ``rig`` evaluates the armature (world-space passes); a pass that creates a channel adds a new id to ``state``.
    """

    state: dict
    chains: dict[str, list[str]]
    selected: dict[str, list[list[str]]]
    frame_range: tuple[int, int]
    fps: float
    sample: Callable[..., np.ndarray]
    rig: Any = None
    collider_groups: dict = field(default_factory=dict)
    cyclic: bool = False
    warnings: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)  # seconds of the pass's parts, e.g. {"evaluate": ...}


@dataclass(frozen=True)
class PassInfo:
    """One pass. ``run(spec, ctx) -> {chain: stats}``; ``check(params) -> [(param or None, message)]`` for rules
    across parameters; ``resolve(params)`` derives values (may raise ValueError); ``warn(params) -> [message]``;
    ``size``, ``reads_world``, ``world_bones``, ``warn_at``, ``joint_radius``: see below. A parameter of kind
    ``colliders`` names the config's collider groups the pass collides with (``collider_params``)."""

    name: str
    params: type
    channels: tuple[str, ...]
    run: Callable
    summary: str
    check: Callable = lambda params: []
    resolve: Callable = lambda params: params
    warn: Callable = lambda params: []
    # size(params, frames, seconds, channels, bones) -> how many values the pass holds for a frame range of
    # ``frames`` whole frames (``seconds`` long) on ``channels`` channels of ``bones`` bones (0: it does not grow
    # with the range); the pipeline refuses more than MAX_VALUES before the pass runs.
    size: Callable = lambda params, frames, seconds, channels, bones: 0
    # The pass follows the armature as Blender plays it (``PassContext.rig``): its chains need no keys of their
    # own and are found among every bone, and no earlier pass may change a bone it follows.
    reads_world: bool = False
    # world_bones(params, collider_groups) -> the bones such a pass follows besides its chains' (a collider's).
    world_bones: Callable = lambda params, collider_groups: ()
    # warn_at(params, fps) -> [message]: what running at the scene's frame rate ``fps`` (frames/s) gives to warn.
    warn_at: Callable = lambda params, fps: []
    # joint_radius(params) -> metres: the most any of its joints keeps off a collider (a collider fitted to the body
    # is thinned to leave that much room around the chains' rest joints).
    joint_radius: Callable = lambda params: 0.0
    order: int = 0  # its place in PASSES, ascending (passes/__init__); every pass declares one > 0


def collider_params(info: PassInfo) -> list[str]:
    """The names of ``info``'s parameters that name collider groups (kind ``colliders``)."""
    return [f.name for f in fields(info.params) if f.metadata["kind"] == "colliders"]


def params_dict(params: Any, brief: bool = False) -> dict:
    """Every parameter as plain YAML/JSON values; ``brief`` leaves out the optional ones still at their default
    (a preset's own listing)."""
    return {f.name: plain(getattr(params, f.name)) for f in fields(params)
            if not (brief and f.metadata.get("option") and getattr(params, f.name) == f.default)}


def plain(value: Any) -> Any:
    """Tuples -> lists, dataclasses -> dicts: what YAML and JSON hold."""
    if isinstance(value, tuple):
        return [plain(v) for v in value]
    if hasattr(value, "__dataclass_fields__"):
        return {f.name: plain(getattr(value, f.name)) for f in fields(value)}
    return value


@dataclass(frozen=True)
class ParamInfo:
    """One pass parameter as its field declares it (``param``): for listings and for the panel."""

    name: str
    kind: str
    default: Any  # plain YAML/JSON value
    unit: str
    low: float | None
    high: float | None
    low_open: bool
    choices: tuple[str, ...]
    option: bool
    help: str
    record: type | None = None  # the dataclass a ``record`` holds (its fields: ``describe(record)``)
    steers_evaluation: bool = False  # it decides where Blender evaluates the rig (``param``)

    @property
    def bounds(self) -> str:
        """Its range as text: ``0..1``, ``> 0, <= 1000``, ``> 0``, ``>= 0`` or nothing (``range_text``)."""
        return range_text(self.low, self.high, self.low_open)


def describe(params_cls: type) -> list[ParamInfo]:
    """Every parameter of a pass's params class (or field of a record it holds), in declaration order."""
    out = []
    for f in fields(params_cls):
        meta = f.metadata
        default = f.default if f.default_factory is MISSING else f.default_factory()
        out.append(ParamInfo(f.name, meta["kind"], plain(default), meta["unit"], meta["low"], meta["high"],
                             meta["low_open"], tuple(meta["choices"]), meta["option"], meta["help"], meta["record"],
                             meta["steers_evaluation"]))
    return out
