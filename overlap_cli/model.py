"""What the passes and the Blender adapters both speak of: an armature's bone hierarchy, a chain's rest data, the
wind, the collider shapes, and how a bone's rotation channel is named. Pure; imports nothing of ``passes/`` or
``blend/``, which both import it.

Every length a config gives (a collider's offset, tail and radius; the wind's strength) is in metres; each
collider shape scales itself to the armature's units (``scaled``) and places itself in world space at each step
(``placed``), where its world-space form pushes points out of it (``signed_distance``), one class per shape as the
VRM add-on's spring bone colliders are.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields, replace
from typing import ClassVar

from .lazy import np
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
    ``key`` is the config key that says a shape is of this kind (None: the shape with no such key).

    Where the shape's space comes from (``source``): ``bone`` of the armature the pass simulates; ``bone`` of
    ``armature``, another armature object; or the object ``object`` itself (any object's transform: an empty, a
    mesh, another armature's object), with no bone. ``where`` names its config entry, for errors."""

    bone: str | None = None
    armature: str | None = None
    object: str | None = None
    where: str = field(default="", compare=False, metadata={"internal": True})
    kind: ClassVar[str]
    key: ClassVar[str | None]

    @property
    def source(self) -> str | tuple[str, str | None]:
        """What the shape moves with, as ``BlenderRig.evaluate`` asks for world matrices: a bone of the pass's
        armature (its name), or ``(object name, bone or None)`` for another object."""
        if self.object is not None:
            return (self.object, None)
        return self.bone if self.armature is None else (self.armature, self.bone)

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
        for f in shape_fields(self):
            if f.name in ("armature", "object") and getattr(self, f.name) is None:
                continue  # (only a shape on another object lists them)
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


@dataclass(frozen=True, kw_only=True)
class Bounds(Collider):
    """A mesh ``object``'s collider as its bounds give it (``bounds_shape``): the entry gives no radius nor tail.
    It becomes a sphere or a capsule when a target is read (``engine.resolved_colliders``)."""

    kind: ClassVar[str] = "bounds"
    key: ClassVar[str | None] = None


def bounds_shape(name: str, low, high, metres_per_unit: float, where: str = "") -> Sphere | Capsule:
    """The collider of object ``name`` from its local bounding box ``low .. high`` (3, in the scene's units):
    along the box's longest side a capsule through the box's centre, its radius half the larger of the other
    two sides (a cylinder's own), its ends a radius in from the box's faces; a sphere of half the longest side
    when that leaves no segment (a cube, a ball). In metres, as a config's shapes."""
    low, high = np.asarray(low, float) * metres_per_unit, np.asarray(high, float) * metres_per_unit
    size, centre = high - low, (low + high) / 2.0
    axis = int(np.argmax(size))
    radius = float(np.delete(size, axis).max()) / 2.0
    half = size[axis] / 2.0 - radius
    if half <= 1e-9 * size[axis]:
        return Sphere(object=name, where=where, offset=tuple(map(float, centre)), radius=float(size.max()) / 2.0)
    along = np.eye(3)[axis] * half
    return Capsule(object=name, where=where, offset=tuple(map(float, centre - along)),
                   tail=tuple(map(float, centre + along)), radius=radius)


SHAPES: tuple[type[Collider], ...] = (Sphere, Capsule, Plane)
SOURCE_KEYS = ("bone", "armature", "object")  # a collider entry's keys naming what it moves with


def shape_fields(shape) -> list:
    """The fields of a collider shape (class or instance) a config gives: all but the internal ``where``."""
    return [f for f in fields(shape) if not f.metadata.get("internal")]


def shape_for(keys) -> type[Collider]:
    """The shape a config's collider mapping with ``keys`` describes: the one whose ``key`` it gives, else a sphere
    (the caller refuses a mapping giving two shapes' keys)."""
    return next((s for s in SHAPES if s.key is not None and s.key in keys), Sphere)


# World-space shapes, one step per row of their arrays. ``signed_distance(points, hit, step)``: how far ``points``
# (C,3) are outside the shape grown by ``hit`` (negative inside), and the unit direction that pushes them out; at
# one ``step``, or with ``step=None`` at every step against points ``(S, C, 3)``; ``distance``: the first alone. For continuous collision each
# also gives ``first_contact(a, b, hit, step)``: the earliest fraction t in [0, 1] of the straight path
# ``a + t (b - a)`` (the joint's motion relative to the shape, in the shape's place at the step) at which the
# point enters the grown shape (0: ``a`` is inside already; inf: it never goes inside, a graze included), the
# quadratic (a plane: the sign change) solved; and ``project_out(points, head, reach, hit, step)``: the point at
# distance ``reach`` from ``head`` nearest each point and outside the grown shape (the point itself when it is
# outside; when no such point exists, the one least inside). ``bounds()`` gives a region holding the shape at
# every step, for a broad phase: ``("capsule", a (S, 3), b (S, 3), radius (S,))``, the points within the radius
# of the segment a - b (a ball: a = b), or ``("half", point (S, 3), unit normal (S, 3))``, the points behind the
# plane; grown by a joint radius g, the shape lies in the region grown by g.
GRID = 16  # a capsule's projection: segment points tried before the search narrows
TINY = 1e-300  # a denominator's floor: a zero-length path or segment divides by it, not by zero


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.add.reduce(u * v, axis=-1)  # (np.sum's own reduction, without its Python wrapper: a hot path)


def _sphere_entry(m: np.ndarray, d: np.ndarray, radius) -> np.ndarray:
    """Earliest t in [0, 1] at which ``m + t d`` (relative to a ball's centre) is strictly inside the ball of
    ``radius``: 0 when ``m`` is, inf when the path never is (it passes by, grazes, starts on the surface and
    leaves, or stops short)."""
    dd, md, cc = _dot(d, d), _dot(m, d), _dot(m, m) - radius * radius
    disc = md * md - dd * cc
    t = (-md - np.sqrt(np.maximum(disc, 0.0))) / np.maximum(dd, TINY)
    enters = (disc > 0.0) & (md < 0.0) & (t < 1.0)
    return np.where(cc < 0.0, 0.0, np.where(enters, np.maximum(t, 0.0), np.inf))


def _keep_below(points: np.ndarray, head: np.ndarray, reach, axis: np.ndarray, height, onto: bool = False
                ) -> np.ndarray:
    """On the sphere of ``reach`` about ``head``, the point nearest each of ``points`` whose height
    ``(p - head) . axis`` (``axis`` unit) is at most ``height``: the point itself when it is below, else the
    point on the circle at that height (``height`` below ``-reach``: the sphere's lowest point). ``onto``: the
    point on the circle, below or not."""
    rel = points - head
    above = (_dot(rel, axis) > height) | onto
    level = np.clip(height, -reach, reach)
    across = rel - _dot(rel, axis)[..., None] * axis
    size = np.sqrt(_dot(across, across))
    helper = np.where((np.abs(axis[..., :1]) < 0.9), [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    fallback = np.cross(axis, helper)  # straight above: any way across
    across = np.where((size > 1e-12 * np.maximum(reach, TINY))[..., None], across, fallback)
    across = across / np.maximum(np.sqrt(_dot(across, across)), TINY)[..., None]
    circle = head + level[..., None] * axis + np.sqrt(np.maximum(reach * reach - level * level, 0.0))[..., None] * across
    return np.where(above[..., None], circle, points)


def _out_of_ball(points, head, reach, centre, radius, onto: bool = False) -> np.ndarray:
    """``project_out`` for a ball: outside it means a height along head -> centre at most
    ``(d^2 + reach^2 - radius^2) / 2d``, ``d`` the distance from the head to the centre. ``onto``: the nearest
    point of the circle where the ball meets the reach, inside or not. The head at the centre: every point at the
    reach is as deep as any other (outside only if the reach is the radius or more), so the point is kept."""
    towards = centre - head
    apart = np.sqrt(_dot(towards, towards))
    off_centre = apart > 1e-12 * reach + TINY
    d = np.where(off_centre, apart, 1.0)
    axis = towards / d[..., None]
    inside = _dot(points - centre, points - centre) < radius * radius
    height = (d * d + reach * reach - radius * radius) / (2.0 * d)
    return np.where(((inside | onto) & off_centre)[..., None], _keep_below(points, head, reach, axis, height, onto),
                    points)


def _length(v: np.ndarray) -> np.ndarray:
    """The lengths of vectors ``v`` (..., 3), as ``np.linalg.norm(v, axis=-1)`` computes them, bit for bit."""
    return np.sqrt(np.add.reduce(v * v, axis=-1))


def _nearest_on_segment(points, a, b) -> np.ndarray:
    seg = b - a
    t = np.clip(_dot(points - a, seg) / np.maximum(_dot(seg, seg), TINY), 0.0, 1.0)
    return a + t[..., None] * seg


@dataclass
class PlacedSphere:
    centre: np.ndarray  # (S, 3)
    radius: np.ndarray  # (S,)

    def signed_distance(self, points: np.ndarray, hit, step: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        d = points - _per_step(self.centre, step)
        return _length(d) - (_per_step(self.radius, step) + hit), normalize(d)

    def distance(self, points: np.ndarray, hit, step: int | None = None) -> np.ndarray:
        return _length(points - _per_step(self.centre, step)) - (_per_step(self.radius, step) + hit)

    def first_contact(self, a: np.ndarray, b: np.ndarray, hit, step: int | None = None) -> np.ndarray:
        return _sphere_entry(a - _per_step(self.centre, step), b - a, _per_step(self.radius, step) + hit)

    def project_out(self, points, head, reach, hit, step: int | None = None) -> np.ndarray:
        return _out_of_ball(points, head, reach, _per_step(self.centre, step), _per_step(self.radius, step) + hit)

    def bounds(self) -> tuple:
        return "capsule", self.centre, self.centre, self.radius


@dataclass
class PlacedCapsule:
    a: np.ndarray  # (S, 3) the offset end
    b: np.ndarray  # (S, 3) the tail end
    radius: np.ndarray  # (S,)

    def signed_distance(self, points: np.ndarray, hit, step: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        d = points - _nearest_on_segment(points, _per_step(self.a, step), _per_step(self.b, step))
        return _length(d) - (_per_step(self.radius, step) + hit), normalize(d)

    def distance(self, points: np.ndarray, hit, step: int | None = None) -> np.ndarray:
        d = points - _nearest_on_segment(points, _per_step(self.a, step), _per_step(self.b, step))
        return _length(d) - (_per_step(self.radius, step) + hit)

    def bounds(self) -> tuple:
        return "capsule", self.a, self.b, self.radius

    def first_contact(self, a: np.ndarray, b: np.ndarray, hit, step: int | None = None) -> np.ndarray:
        """The earliest entry into the side (the infinite cylinder's, where it lies along the segment) or either
        round cap (a ball at each end: the flat ends of the finite cylinder lie inside them)."""
        end0, end1 = _per_step(self.a, step), _per_step(self.b, step)
        radius = _per_step(self.radius, step) + hit
        seg = end1 - end0
        size = np.sqrt(_dot(seg, seg))
        axis = seg / np.maximum(size, TINY)[..., None]
        m, d = a - end0, b - a
        m_across = m - _dot(m, axis)[..., None] * axis
        d_across = d - _dot(d, axis)[..., None] * axis
        side = _sphere_entry(m_across, d_across, radius)  # the infinite cylinder, seen along its axis
        along = _dot(m + np.where(np.isfinite(side), side, 0.0)[..., None] * d, axis)
        side = np.where((along >= 0.0) & (along <= size) & (size > 0.0), side, np.inf)
        caps = np.minimum(_sphere_entry(m, d, radius), _sphere_entry(a - end1, d, radius))
        inside = self.distance(a, hit, step) < 0.0
        return np.where(inside, 0.0, np.minimum(side, caps))

    def project_out(self, points, head, reach, hit, step: int | None = None, rounds: int = 24) -> np.ndarray:
        """Outside the capsule means outside each ball about a point of its segment, so the nearest point outside
        is at least as far as the nearest point outside any one ball: the ball for which that is farthest (a
        golden-section search along the segment, its ends included) gives it, where that point is outside
        the others; what is left inside goes out of the ball about the segment's point nearest it."""
        end0, end1 = _per_step(self.a, step), _per_step(self.b, step)
        radius = _per_step(self.radius, step) + hit
        inside = self.distance(points, hit, step) < 0.0
        if not np.any(inside):
            return points

        def out_of(u):
            return _out_of_ball(points, head, reach, end0 + u[..., None] * (end1 - end0), radius, onto=True)

        def far(u):  # how far the nearest point outside ball u is (0: the point is outside it)
            away = points - end0 - u[..., None] * (end1 - end0)
            moved = out_of(u) - points
            return np.where(_dot(away, away) < radius * radius, _dot(moved, moved), 0.0)

        grid = np.linspace(0.0, 1.0, GRID + 1)
        scores = np.stack([far(np.full(points.shape[:-1], u)) for u in grid])
        best = grid[np.argmax(scores, axis=0)]
        lo, hi = np.clip(best - 1.0 / GRID, 0.0, 1.0), np.clip(best + 1.0 / GRID, 0.0, 1.0)
        ratio = (np.sqrt(5.0) - 1.0) / 2.0
        for _ in range(rounds):  # within the best cell's neighbours
            m1, m2 = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
            left = far(m1) > far(m2)
            lo, hi = np.where(left, lo, m1), np.where(left, m2, hi)
        refined = 0.5 * (lo + hi)
        best = np.where(far(refined) > far(best), refined, best)
        moved = out_of(best)
        for _ in range(6):  # where a neighbouring ball still holds it
            moved = _out_of_ball(moved, head, reach, _nearest_on_segment(moved, end0, end1), radius)
        return np.where(inside[..., None], moved, points)


@dataclass
class PlacedPlane:
    point: np.ndarray  # (S, 3)
    normal: np.ndarray  # (S, 3) unit

    def signed_distance(self, points: np.ndarray, hit, step: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        point, normal = _per_step(self.point, step), _per_step(self.normal, step)
        return np.sum((points - point) * normal, axis=-1) - hit, np.broadcast_to(normal, points.shape)

    def distance(self, points: np.ndarray, hit, step: int | None = None) -> np.ndarray:
        return np.sum((points - _per_step(self.point, step)) * _per_step(self.normal, step), axis=-1) - hit

    def bounds(self) -> tuple:
        return "half", self.point, self.normal

    def first_contact(self, a: np.ndarray, b: np.ndarray, hit, step: int | None = None) -> np.ndarray:
        start, end = self.distance(a, hit, step), self.distance(b, hit, step)
        crossing = start / np.maximum(start - end, TINY)
        return np.where(start < 0.0, 0.0, np.where(end < 0.0, np.clip(crossing, 0.0, 1.0), np.inf))

    def project_out(self, points, head, reach, hit, step: int | None = None) -> np.ndarray:
        point, normal = _per_step(self.point, step), _per_step(self.normal, step)
        return _keep_below(points, head, reach, -normal, _dot(head - point, normal) - hit)
