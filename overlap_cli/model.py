"""What the passes and the Blender adapters both speak of: an armature's bone hierarchy, a chain's rest data, the
wind, the collider shapes, and how a bone's rotation channel is named. Pure; imports nothing of ``passes/`` or
``blend/``, which both import it.

Every length a config gives (a collider's offset, tail and radius; the wind's strength) is in metres; each
collider shape scales itself to the armature's units (``scaled``) and places itself in world space at each step
(``placed``), where its world-space form pushes points out of it (``signed_distance``), one class per shape as the
VRM add-on's spring bone colliders are.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, fields, replace
from typing import ClassVar

import numpy as np

from .params import param
from .rotations import normalize

# The channels each rotation mode keys: property and its number of components (any Euler order: rotation_euler).
MODE_CHANNELS = {"QUATERNION": ("rotation_quaternion", 4), "AXIS_ANGLE": ("rotation_axis_angle", 4)}


def mode_channels(mode: str) -> tuple[str, int]:
    """The property a bone in rotation ``mode`` keys, and its number of components."""
    return MODE_CHANNELS.get(mode, ("rotation_euler", 3))


def bone_data_path(bone: str, prop: str) -> str:
    """The RNA path of a pose bone's property, the bone's name escaped as Blender escapes it (quote, backslash)."""
    escaped = bone.replace("\\", "\\\\").replace('"', '\\"')
    return f'pose.bones["{escaped}"].{prop}'


@dataclass(frozen=True)
class Skeleton:
    """An armature's bone hierarchy. ``bones`` in the armature's order; ``parents[name]`` is None for roots."""

    bones: tuple[str, ...]
    parents: dict[str, str | None]

    def children(self, name: str) -> list[str]:
        return [b for b in self.bones if self.parents[b] == name]

    def unbranched_runs(self, min_length: int = 2) -> list[list[str]]:
        """Maximal runs of bones where each has exactly one child: candidate chains."""
        kids = {b: [] for b in self.bones}
        for b in self.bones:
            parent = self.parents[b]
            if parent is not None:
                kids[parent].append(b)
        runs = []
        for b in self.bones:
            parent = self.parents[b]
            if parent is not None and len(kids[parent]) == 1:
                continue  # b continues its parent's run
            run = [b]
            while len(kids[run[-1]]) == 1:
                run.append(kids[run[-1]][0])
            if len(run) >= min_length:
                runs.append(run)
        return runs


@dataclass
class ChainRest:
    """A chain's rest data: ``parent`` bone of its root (None: the armature), ``rest[i]`` bone i's rest matrix
    relative to its parent's (4x4), ``length[i]`` its rest length (bone units), ``modes[i]`` its rotation mode."""

    parent: str | None
    rest: np.ndarray
    length: np.ndarray
    modes: tuple[str, ...]


@dataclass(frozen=True)
class Wind:
    """A force like gravity (m/s per step-second, as gravity): ``strength`` along ``dir``, plus deterministic
    ``turbulence`` (a fraction of the strength) seeded by ``seed``."""

    dir: tuple[float, float, float] = param((1.0, 0.0, 0.0), kind="vector", help="world direction of the wind")
    strength: float = param(0.0, unit="m/s", low=0.0, high=1000.0, help="a force like gravity")
    turbulence: float = param(0.0, low=0.0, high=10.0, help="gusts, as a fraction of the strength")
    seed: int = param(0, kind="integer", low=0, high=2**32 - 1,  # numpy's RandomState takes 32 bits
                      help="same seed, same gusts on every machine")


# --------------------------------------------------------------------------- colliders
def _point(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Point ``p`` (3,) through matrices ``m`` (..., 4, 4)."""
    return (m[..., :3, :3] @ p[..., None])[..., 0] + m[..., :3, 3]


def _bone_scale(world: np.ndarray) -> np.ndarray:
    """One length scale per matrix ``world (S,4,4)``: the cube root of the volume scale (the scale when uniform)."""
    return np.cbrt(np.abs(np.linalg.det(world[:, :3, :3])))


def _per_step(values: np.ndarray, step: int | None) -> np.ndarray:
    """One step's values, or every step's (a leading axis) lined up against points ``(S, C, 3)``."""
    return values[step] if step is not None else values[:, None]


def _times(factor: float, v: tuple[float, float, float]) -> tuple[float, float, float]:
    return tuple(factor * x for x in v)


def _offset():
    return param((0.0, 0.0, 0.0), kind="point", unit="m", low=-1000.0, high=1000.0,
                 help="where the shape sits on its bone (the bone's space)")


@dataclass(frozen=True, kw_only=True)
class Collider:
    """A shape moving with ``bone``, given in that bone's local space (metres). ``kind`` names the shape;
    ``key`` is the config key that says a shape is of this kind (None: the shape with no such key)."""

    bone: str
    kind: ClassVar[str]
    key: ClassVar[str | None]

    def scaled(self, factor: float) -> Collider:
        """The same shape with its lengths times ``factor`` (metres -> the armature's units)."""
        raise NotImplementedError

    def placed(self, world: np.ndarray):
        """The shape in world space at each step, its bone's world matrices ``world (S,4,4)``."""
        raise NotImplementedError

    def as_dict(self) -> dict:
        """As the config lists it in the report (and its digest): every shape with the same five keys, those it
        does not have None (a plane's radius 0)."""
        listed = {"bone": self.bone, "offset": None, "radius": 0.0, "tail": None, "normal": None}
        for f in fields(self):
            value = getattr(self, f.name)
            listed[f.name] = list(value) if isinstance(value, tuple) else value
        return listed


@dataclass(frozen=True, kw_only=True)
class Sphere(Collider):
    """A ball of ``radius`` around ``offset``. Its radius follows its bone's scale as its offset does."""

    offset: tuple[float, float, float] = _offset()
    radius: float = param(MISSING, unit="m", low=0.0, high=1000.0, help="the ball's radius")
    kind: ClassVar[str] = "sphere"
    key: ClassVar[str | None] = None

    def scaled(self, factor: float) -> Sphere:
        return replace(self, offset=_times(factor, self.offset), radius=self.radius * factor)

    def placed(self, world: np.ndarray) -> PlacedSphere:
        return PlacedSphere(_point(world, np.asarray(self.offset, float)), self.radius * _bone_scale(world))


@dataclass(frozen=True, kw_only=True)
class Capsule(Collider):
    """The points within ``radius`` of the segment ``offset`` - ``tail`` (a swept sphere, round caps)."""

    offset: tuple[float, float, float] = _offset()
    radius: float = param(MISSING, unit="m", low=0.0, high=1000.0, help="the capsule's radius")
    tail: tuple[float, float, float] = param(MISSING, kind="point", unit="m", low=-1000.0, high=1000.0,
                                             help="the segment's other end (the bone's space)")
    kind: ClassVar[str] = "capsule"
    key: ClassVar[str | None] = "tail"

    def scaled(self, factor: float) -> Capsule:
        return replace(self, offset=_times(factor, self.offset), radius=self.radius * factor,
                       tail=_times(factor, self.tail))

    def placed(self, world: np.ndarray) -> PlacedCapsule:
        return PlacedCapsule(_point(world, np.asarray(self.offset, float)), _point(world, np.asarray(self.tail, float)),
                             self.radius * _bone_scale(world))


@dataclass(frozen=True, kw_only=True)
class Plane(Collider):
    """The half-space behind the plane through ``offset`` with ``normal`` (any length but zero). It has no radius
    (the joints' hit_radius still counts)."""

    offset: tuple[float, float, float] = _offset()
    normal: tuple[float, float, float] = param(MISSING, kind="vector", help="the side the joints stay on")
    kind: ClassVar[str] = "plane"
    key: ClassVar[str | None] = "normal"

    def scaled(self, factor: float) -> Plane:
        return replace(self, offset=_times(factor, self.offset))

    def placed(self, world: np.ndarray) -> PlacedPlane:
        return PlacedPlane(_point(world, np.asarray(self.offset, float)),
                           normalize((world[:, :3, :3] @ normalize(self.normal)[:, None])[..., 0]))


SHAPES: tuple[type[Collider], ...] = (Sphere, Capsule, Plane)


def shape_for(keys) -> type[Collider]:
    """The shape a config's collider mapping with ``keys`` describes: the one whose ``key`` it gives, else a sphere
    (the caller refuses a mapping giving two shapes' keys)."""
    return next((s for s in SHAPES if s.key is not None and s.key in keys), Sphere)


# World-space shapes, one step per row of their arrays. ``signed_distance(points, hit, step)``: how far ``points``
# (C,3) are outside the shape grown by ``hit`` (negative inside), and the unit direction that pushes them out; at
# one ``step``, or with ``step=None`` at every step against points ``(S, C, 3)``.
@dataclass
class PlacedSphere:
    centre: np.ndarray  # (S, 3)
    radius: np.ndarray  # (S,)

    def signed_distance(self, points: np.ndarray, hit, step: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        d = points - _per_step(self.centre, step)
        return np.linalg.norm(d, axis=-1) - (_per_step(self.radius, step) + hit), normalize(d)


@dataclass
class PlacedCapsule:
    a: np.ndarray  # (S, 3) the offset end
    b: np.ndarray  # (S, 3) the tail end
    radius: np.ndarray  # (S,)

    def signed_distance(self, points: np.ndarray, hit, step: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        a, b = _per_step(self.a, step), _per_step(self.b, step)
        seg = b - a  # from the nearest point of the segment
        t = np.clip(np.sum((points - a) * seg, axis=-1) / np.maximum(np.sum(seg * seg, axis=-1), 1e-300), 0.0, 1.0)
        d = points - (a + t[..., None] * seg)
        return np.linalg.norm(d, axis=-1) - (_per_step(self.radius, step) + hit), normalize(d)


@dataclass
class PlacedPlane:
    point: np.ndarray  # (S, 3)
    normal: np.ndarray  # (S, 3) unit

    def signed_distance(self, points: np.ndarray, hit, step: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        point, normal = _per_step(self.point, step), _per_step(self.normal, step)
        return np.sum((points - point) * normal, axis=-1) - hit, np.broadcast_to(normal, points.shape)
