"""The curve model: one F-Curve's keyframes as numpy arrays. Pure (no bpy).

Times are in frames, values in the channel's own units (radians for rotations,
Blender units for location). Enum-valued key attributes are kept as Blender's
integer codes so that they round-trip through ``foreach_get/foreach_set``
unchanged.
"""

from __future__ import annotations

import functools
import re
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from .lazy import np

# Blender's integer codes for the key enums we create, as foreach_get/foreach_set see them
# (checked on 4.2 and 5.2: eBezTriple_Handle and eBezTriple_KeyframeType in DNA_curve_types.h).
INTERP_CONSTANT, INTERP_LINEAR, INTERP_BEZIER = 0, 1, 2
HANDLE_FREE, HANDLE_AUTO, HANDLE_VECTOR, HANDLE_ALIGNED, HANDLE_AUTO_CLAMPED = 0, 1, 2, 3, 4
KEYTYPE_KEYFRAME, KEYTYPE_EXTREME, KEYTYPE_BREAKDOWN, KEYTYPE_GENERATED = 0, 1, 2, 5


class _KeyFields(Mapping):
    """``KEY_FIELDS``: the key attributes' names in order, each ``(width, numpy scalar type)`` when read. The types
    are given by name, so that the table exists before numpy is imported (``lazy``)."""

    def __init__(self, fields: dict[str, tuple[int, str]]):
        self._named = fields
        self._typed: dict[str, tuple[int, type]] | None = None

    def _fields(self) -> dict[str, tuple[int, type]]:
        if self._typed is None:
            self._typed = {name: (width, getattr(np, kind)) for name, (width, kind) in self._named.items()}
        return self._typed

    def __getitem__(self, name: str) -> tuple[int, type]:
        return self._fields()[name]

    def __iter__(self):
        return iter(self._named)

    def __len__(self) -> int:
        return len(self._named)

    def __contains__(self, name) -> bool:
        return name in self._named

    def items(self):
        return self._fields().items()

    def values(self):
        return self._fields().values()


# Key attribute -> (width, numpy dtype). Everything that defines a key, so that a
# backup of these arrays restores the key exactly. Selection is kept too: an
# animator's selection is part of the file they hand us.
KEY_FIELDS: Mapping[str, tuple[int, type]] = _KeyFields({
    "co": (2, "float64"),
    "handle_left": (2, "float64"),
    "handle_right": (2, "float64"),
    "interpolation": (1, "int32"),
    "handle_left_type": (1, "int32"),
    "handle_right_type": (1, "int32"),
    "easing": (1, "int32"),
    "type": (1, "int32"),
    "back": (1, "float64"),
    "amplitude": (1, "float64"),
    "period": (1, "float64"),
    "select_control_point": (1, "bool_"),
    "select_left_handle": (1, "bool_"),
    "select_right_handle": (1, "bool_"),
})

ROTATION_PROPS = ("rotation_euler", "rotation_quaternion", "rotation_axis_angle")
TRANSFORM_PROPS = ("location", *ROTATION_PROPS, "scale")

_BONE_PATH = re.compile(r'^pose\.bones\["((?:[^"\\]|\\.)*)"\]\.(\w+)$')


@functools.lru_cache(maxsize=65536)  # a rig's few thousand paths are parsed several times per run
def parse_bone_path(data_path: str) -> tuple[str, str] | None:
    """``'pose.bones["a\\"b"].location'`` -> ``('a"b', 'location')``; None if not a bone channel."""
    match = _BONE_PATH.match(data_path)
    if not match:
        return None
    name = re.sub(r"\\(.)", r"\1", match.group(1))
    return name, match.group(2)


def channel_id(data_path: str, index: int) -> str:
    """A channel's name in reports, backups and lookups: ``'pose.bones["a"].location[1]'``. The pair
    (data_path, index) is its key where Blender's own code keys F-Curves (``anim_utils.FCurveKey``)."""
    return f"{data_path}[{index}]"


def empty_keys(count: int) -> dict[str, np.ndarray]:
    """Arrays for ``count`` keys with Blender's defaults for new keys (Bezier, auto-clamped)."""
    keys: dict[str, np.ndarray] = {}
    for name, (width, dtype) in KEY_FIELDS.items():
        shape = (count, width) if width > 1 else (count,)
        keys[name] = np.zeros(shape, dtype=dtype)
    keys["interpolation"][:] = INTERP_BEZIER
    keys["handle_left_type"][:] = HANDLE_AUTO_CLAMPED
    keys["handle_right_type"][:] = HANDLE_AUTO_CLAMPED
    keys["back"][:] = 1.70158  # Blender's default "back" easing overshoot
    keys["amplitude"][:] = 0.8
    keys["period"][:] = 4.1
    for name in ("select_control_point", "select_left_handle", "select_right_handle"):
        keys[name][:] = True  # Blender selects the keys it inserts (and those keyframe_points.add() makes)
    return keys


def new_keys(times, values, key_type: int = KEYTYPE_KEYFRAME) -> dict[str, np.ndarray]:
    """Bezier, auto-clamped keys at ``times``/``values`` (frames, channel units), like Blender's insert().

    The handles are provisional (on the key); the curve that holds them must be
    written with ``recalc_handles=True`` so Blender computes the auto handles.
    """
    co = np.empty((len(times), 2))
    co[:, 0], co[:, 1] = times, values
    return dict(_default_keys(len(co), key_type), co=co, handle_left=co.copy(), handle_right=co.copy())


def new_keys_per_frame(times, values: np.ndarray) -> list[dict[str, np.ndarray]]:
    """``new_keys(times, row)`` for each row of ``values`` (curves, frames), built in one go for a whole rig.

    The provisional handles are read-only views of the positions, not copies (a whole rig's copies show in its
    time): they are on the key, as ``new_keys``' are, and a pass that wants others assigns new arrays.
    """
    co = np.empty((*values.shape, 2))
    co[..., 0], co[..., 1] = times, values
    on_key = co.view()
    on_key.flags.writeable = False
    shared = _default_keys(values.shape[1], KEYTYPE_KEYFRAME)
    return [dict(shared, co=co[c], handle_left=on_key[c], handle_right=on_key[c]) for c in range(len(co))]


@functools.cache
def _default_keys(count: int, key_type: int) -> dict[str, np.ndarray]:
    """The default attribute arrays of ``count`` new keys, shared by every curve that gets them.

    Read-only: a pass that wants other values assigns a new array (writing into a
    shared one raises instead of changing other curves). Sharing makes a whole
    rig's per-frame keys cheap to build and lets ``write_keys`` check them once
    (``is_shared``).
    """
    keys = empty_keys(count)
    keys["type"][:] = key_type
    for array in keys.values():
        array.flags.writeable = False
    return keys


def is_shared(array: np.ndarray) -> bool:
    """``array`` is read-only and owns its data, like the default arrays every new key shares: an answer about it
    may be remembered by its id (with the array kept alive), and there are few such arrays."""
    return not array.flags.writeable and array.base is None


class LazyKeys(Mapping):
    """The key arrays of one curve, each read the first time it is asked for: ``load(name)`` returns the array of
    attribute ``name`` (shaped as in KEY_FIELDS).

    Reading a key attribute from Blender costs a bulk call and an array per curve; most passes use two or three
    of the fourteen (an offset moves ``co`` and the handles), so the others are never read. ``replace`` gives the
    same keys with some arrays swapped, still reading the rest from the source; ``inherited`` tells a writer
    which arrays it need not write back.
    """

    __slots__ = ("_load", "_arrays", "_own")

    def __init__(self, load: Callable[[str], np.ndarray], arrays: dict | None = None, own: frozenset = frozenset()):
        self._load = load
        self._arrays = {} if arrays is None else arrays
        self._own = own

    def __getitem__(self, name: str) -> np.ndarray:
        array = self._arrays.get(name)
        if array is None:
            if name not in KEY_FIELDS:
                raise KeyError(name)
            array = self._arrays[name] = self._load(name)
        return array

    def __iter__(self):
        return iter(KEY_FIELDS)

    def __len__(self) -> int:
        return len(KEY_FIELDS)

    def replace(self, **arrays: np.ndarray) -> LazyKeys:
        """These keys with the given attribute arrays replaced (same key count); the rest still from the source."""
        return LazyKeys(self._load, {**self._arrays, **arrays}, self._own | frozenset(arrays))

    def has_read(self, name: str) -> bool:
        """Attribute ``name`` is in memory (read, or given)."""
        return name in self._arrays

    @staticmethod
    def read_together(keys_list: list, names: tuple[str, ...]) -> None:
        """Read attributes ``names`` of each LazyKeys in ``keys_list`` that has not yet, in one call per attribute
        and kind of loader where the loader's class can (``read_together(loaders, name, key_counts)``, returning
        the arrays): on a rig, one bulk conversion instead of one per curve. Other keys are left as they are."""
        for name in names:
            by_kind: dict[type, list[LazyKeys]] = {}
            for keys in keys_list:
                if isinstance(keys, LazyKeys) and name not in keys._arrays and hasattr(keys._load, "read_together"):
                    by_kind.setdefault(type(keys._load), []).append(keys)
            for kind, todo in by_kind.items():
                arrays = kind.read_together([k._load for k in todo], name, [len(k["co"]) for k in todo])
                for keys, array in zip(todo, arrays):
                    keys._arrays[name] = array

    def inherited(self, source: Mapping) -> frozenset[str]:
        """The attributes that are still ``source``'s own, unreplaced (``source``: the keys these were made from)."""
        if not isinstance(source, LazyKeys) or source._load is not self._load:
            return frozenset()
        return frozenset(KEY_FIELDS).difference(self._own, source._own)


def split_flat(flat: np.ndarray, counts, width: int) -> list[np.ndarray]:
    """Views of ``flat`` (one curve's keys after another's) per curve: ``counts`` keys of ``width`` values each
    (``width`` 1 on an array of rows, or a list: its rows per curve). Plain slices: ``np.split`` costs ~4x as much for a rig's hundreds of pieces."""
    ends = np.cumsum(counts, dtype=np.int64) * width
    return [flat[begin:end] for begin, end in zip([0, *ends[:-1].tolist()], ends.tolist())]


def replace_keys(keys: Mapping[str, np.ndarray], **arrays: np.ndarray) -> Mapping[str, np.ndarray]:
    """``keys`` with the given attribute arrays replaced, the same count of keys (the others are not read)."""
    return keys.replace(**arrays) if isinstance(keys, LazyKeys) else {**keys, **arrays}


@dataclass(frozen=True, eq=False, init=False)
class Curve:
    """One channel (data_path + array_index) of one bone.

    ``keys`` maps each name in ``KEY_FIELDS`` to an array with one row per key,
    sorted by frame (a dict, or LazyKeys for curves read from a file). ``recalc_handles`` says the auto handles of new keys still
    have to be computed by Blender when written (true after a pass inserts keys).
    ``cyclic`` says the channel loops (a Cycles modifier, or ``cyclic: true`` in the
    config): its period is the span from its first to its last key, in frames.
    ``auto_smoothing`` is the F-Curve's setting by which Blender computes its auto handles: ``"CONT_ACCEL"``
    (Continuous Acceleration, what a new F-Curve gets) or ``"NONE"``.
    """

    data_path: str
    array_index: int
    bone: str
    prop: str
    keys: Mapping[str, np.ndarray]
    recalc_handles: bool = False
    extrapolation: str = "CONSTANT"  # before the first / after the last key: CONSTANT or LINEAR
    cyclic: bool = False
    auto_smoothing: str = "CONT_ACCEL"

    def __init__(self, data_path: str, array_index: int, bone: str, prop: str, keys: Mapping[str, np.ndarray],
                 recalc_handles: bool = False, extrapolation: str = "CONSTANT", cyclic: bool = False,
                 auto_smoothing: str = "CONT_ACCEL"):
        # One dict update, not the frozen dataclass's object.__setattr__ per field (about half the cost), and a
        # whole rig builds a Curve per channel per stage (it stays frozen: assigning a field raises)
        self.__dict__.update(data_path=data_path, array_index=array_index, bone=bone, prop=prop, keys=keys,
                             recalc_handles=recalc_handles, extrapolation=extrapolation, cyclic=cyclic,
                             auto_smoothing=auto_smoothing)

    @property  # not functools.cached_property: on Python 3.11 its first read takes a lock, dearer than this
    def key_count(self) -> int:
        return len(self.keys["co"])

    @property
    def times(self) -> np.ndarray:
        return self.keys["co"][:, 0]

    @property
    def values(self) -> np.ndarray:
        return self.keys["co"][:, 1]

    @property
    def channel_id(self) -> str:
        return channel_id(self.data_path, self.array_index)

    def with_keys(self, keys: dict[str, np.ndarray], *, recalc_handles: bool | None = None) -> Curve:
        """A copy with new key arrays (the original is left untouched)."""
        recalc = self.recalc_handles if recalc_handles is None else recalc_handles
        # not dataclasses.replace, whose cost shows in a whole rig's msd
        return Curve(self.data_path, self.array_index, self.bone, self.prop, keys, recalc, self.extrapolation,
                     self.cyclic, self.auto_smoothing)


def concat_keys(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Join key arrays and sort them by frame (stable, so equal frames keep their order)."""
    joined = {name: np.concatenate([p[name] for p in parts]) for name in KEY_FIELDS}
    order = np.argsort(joined["co"][:, 0], kind="stable")
    return {name: arr[order] for name, arr in joined.items()}


def select_keys(keys: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    return {name: arr[mask] for name, arr in keys.items()}


# Blender merges two keys of a curve less than this many frames apart whenever it recalculates the curve's
# handles (``FCurve.update``; BEZT_BINARYSEARCH_THRESH), keeping one key's frame and the other's value.
KEY_MERGE_FRAMES = struct.unpack("f", struct.pack("f", 0.01))[0]  # float32, as Blender stores and compares frames


def without_close_keys(keys: Mapping[str, np.ndarray]) -> tuple[Mapping[str, np.ndarray], np.ndarray]:
    """``keys`` (sorted by frame) less each key under KEY_MERGE_FRAMES from the key kept before it, so that Blender
    keeps every key it is given; of two such keys the one at a whole frame stays (a pass's value for the frame that
    plays), else the earlier. Returns the keys and the frames left out (the same ``keys`` when none is)."""
    times = keys["co"][:, 0].astype(np.float32).astype(np.float64)  # the frames as stored
    if len(times) < 2 or not (np.diff(times) < KEY_MERGE_FRAMES).any():
        return keys, times[:0]
    keep = np.ones(len(times), dtype=bool)
    last = 0
    for i in range(1, len(times)):
        if times[i] - times[last] >= KEY_MERGE_FRAMES:
            last = i
        elif times[i].is_integer() and not times[last].is_integer():
            keep[last], last = False, i
        else:
            keep[i] = False
    return select_keys(keys, keep), times[~keep]


def split_segment(keys: dict[str, np.ndarray], j: int, frame: float) -> dict[str, np.ndarray]:
    """Insert a key at ``frame`` (strictly inside segment ``j`` -> ``j+1``) without changing the curve's shape.

    A Bezier segment is cut with de Casteljau at the curve parameter whose x is
    ``frame`` (Blender solves x(u) = frame the same way), so the two halves trace
    exactly the original cubic; the new key gets ALIGNED handles (they are
    collinear) and the two neighbours' facing handles are shortened. Linear and
    constant segments are cut exactly too; Blender's easing interpolations (sine,
    back, ...) get a linearly interpolated value (approximate). Handles still to be
    computed by Blender (``recalc_handles``) give an approximate value as well.
    """
    a, b = keys["co"][j], keys["co"][j + 1]
    new = {name: arr[j : j + 1].copy() for name, arr in keys.items()}
    out = {name: arr.copy() for name, arr in keys.items()}
    interp = int(keys["interpolation"][j])
    if interp == INTERP_BEZIER:
        p0, p1, p2, p3 = a, keys["handle_right"][j], keys["handle_left"][j + 1], b
        u = float(bezier_parameter([p0[0], p1[0], p2[0], p3[0]], frame))
        p01, p12, p23 = p0 + u * (p1 - p0), p1 + u * (p2 - p1), p2 + u * (p3 - p2)
        p012, p123 = p01 + u * (p12 - p01), p12 + u * (p23 - p12)
        point = p012 + u * (p123 - p012)
        point[0] = frame
        out["handle_right"][j], out["handle_left"][j + 1] = p01, p23
        new["handle_left"][0], new["handle_right"][0] = p012, p123
        new["handle_left_type"][:] = new["handle_right_type"][:] = HANDLE_ALIGNED
    else:
        value = a[1] if interp == INTERP_CONSTANT else a[1] + (b[1] - a[1]) * (frame - a[0]) / (b[0] - a[0])
        point = np.array([frame, value])
        new["handle_left"][0] = new["handle_right"][0] = point
    new["co"][0] = point  # the other attributes (interpolation, key type, ...) are key j's
    return concat_keys([out, new])


def _power_basis(p) -> tuple:
    """The coefficients of u, u**2 and u**3 of the cubic with Bezier control values ``p`` (its constant is p[0])."""
    return 3.0 * (p[1] - p[0]), 3.0 * (p[2] - 2.0 * p[1] + p[0]), p[3] - 3.0 * (p[2] - p[1]) - p[0]


def bezier_parameter(px, frames, iterations: int = 60, newton: int = 0) -> np.ndarray:
    """The curve parameter u in [0, 1] at which Bezier segments with control x values ``px`` (four arrays,
    broadcasting against ``frames``) reach ``frames``: x(u) = frame, as Blender solves it (see ``bezier_at``)."""
    x1, x2, x3 = _power_basis(px)
    return _solve_x(x1, x2, x3, frames - px[0], iterations, newton)


def _solve_x(x1, x2, x3, target, iterations: int, newton: int) -> np.ndarray:
    """u with x(u) - x(0) = ``target``, x's power-basis coefficients ``x1, x2, x3``: bisection, then Newton."""
    lo = np.zeros(np.broadcast(target, x1).shape)
    width = 1.0
    for _ in range(iterations):  # [lo, lo + width] holds u
        width *= 0.5
        u = lo + width
        lo = np.where(((x3 * u + x2) * u + x1) * u < target, u, lo)
    u, hi = lo + 0.5 * width, lo + width
    for _ in range(newton):
        dx = (3.0 * x3 * u + 2.0 * x2) * u + x1
        step = np.divide(((x3 * u + x2) * u + x1) * u - target, dx, out=np.zeros_like(u), where=dx > 0)
        u = np.clip(u - step, lo, hi)
    return u


def bezier_at(px, py, frames, iterations: int = 60, newton: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Value and slope (per frame) at ``frames`` of Bezier segments with control points ``px``, ``py`` (four
    arrays each, broadcasting against ``frames``), as Blender evaluates them: x(u) = frame solved for u.

    The handles must lie inside their segment (x(u) monotonic, no correction by Blender): bisection then
    finds u; ``iterations`` halvings bound its error by 2**-iterations of the segment. ``newton`` Newton steps
    after them, each kept inside the bracket the halvings left, converge quadratically from there (8 halvings
    and 3 steps: about 1e-9 of the segment with handles at least 1% of it long, at a fifth of 40 halvings' cost).
    The cubics are evaluated in the power basis (Horner): a third of the Bernstein form's arithmetic.
    """
    x1, x2, x3 = _power_basis(px)
    u = _solve_x(x1, x2, x3, frames - px[0], iterations, newton)
    y1, y2, y3 = _power_basis(py)
    y = ((y3 * u + y2) * u + y1) * u + py[0]
    dx = (3.0 * x3 * u + 2.0 * x2) * u + x1
    dy = (3.0 * y3 * u + 2.0 * y2) * u + y1
    return y, np.divide(dy, dx, out=np.zeros_like(y), where=dx > 0)
