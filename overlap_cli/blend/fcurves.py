"""F-Curves <-> Curve arrays, in bulk (foreach_get/foreach_set), and sampling at whole frames."""

from __future__ import annotations

import functools
import operator
from collections.abc import Callable

import numpy as np

from ..curves import (
    HANDLE_AUTO,
    HANDLE_AUTO_CLAMPED,
    HANDLE_VECTOR,
    KEY_FIELDS,
    Curve,
    LazyKeys,
    channel_id,
    is_shared,
    parse_bone_path,
    split_flat,
    without_close_keys,
)
from . import compat

# Key attributes Blender keeps as 32-bit floats. They go through float32 buffers, which
# foreach_get/foreach_set copy as one block; with a float64 buffer Blender converts value
# by value, several times slower (bench/README.md, "Figures behind the code"). float32 ->
# float64 is exact, and float64 -> float32 rounds the way Blender's own per-value
# conversion does, so the keys are bit-identical either way.
FLOAT32_FIELDS = frozenset(name for name, (_w, dtype) in KEY_FIELDS.items() if dtype == np.float64)
# What decides how a curve plays back: all a scratch curve needs for sampling.
PLAYBACK_FIELDS = ("co", "handle_left", "handle_right", "interpolation", "handle_left_type", "handle_right_type",
                   "easing", "back", "amplitude", "period")
# Handle types whose positions Blender computes from the keys alone (FCurve.update()), by type code.
_COMPUTED = np.zeros(max(HANDLE_VECTOR, HANDLE_AUTO, HANDLE_AUTO_CLAMPED) + 1, dtype=bool)
_COMPUTED[[HANDLE_VECTOR, HANDLE_AUTO, HANDLE_AUTO_CLAMPED]] = True
_added_defaults: dict[str, object] | None = None
_ALL_FIELDS = tuple(KEY_FIELDS)


def read_field(fcurve, name: str) -> np.ndarray:
    """Key attribute ``name`` of every key of ``fcurve`` (one bulk read), shaped as in curves.KEY_FIELDS."""
    points = fcurve.keyframe_points
    width, dtype = KEY_FIELDS[name]
    flat = np.empty(len(points) * width, dtype=np.float32 if name in FLOAT32_FIELDS else dtype)
    points.foreach_get(name, flat)
    if name in FLOAT32_FIELDS:
        flat = flat.astype(np.float64)
    return flat.reshape(-1, width) if width > 1 else flat


def read_field_flat(fcurves: list, name: str, counts: list[int]) -> np.ndarray:
    """Key attribute ``name`` of every key of ``fcurves`` (``counts``: their key counts), one curve's keys after
    another's in one array (rows shaped as in curves.KEY_FIELDS): a rig's curves cost one bulk read each and one
    conversion in all."""
    width, dtype = KEY_FIELDS[name]
    stored = np.float32 if name in FLOAT32_FIELDS else dtype
    flat = np.empty(sum(counts) * width, dtype=stored)
    for fcurve, part in zip(fcurves, split_flat(flat, counts, width)):
        fcurve.keyframe_points.foreach_get(name, part)
    flat = flat.astype(dtype, copy=False)
    return flat.reshape(-1, width) if width > 1 else flat


def read_field_of_all(fcurves: list, name: str, counts: list[int]) -> list[np.ndarray]:
    """``read_field(fc, name)`` for each of ``fcurves``: views of one ``read_field_flat``."""
    return split_flat(read_field_flat(fcurves, name, counts), counts, 1)


def read_keys(fcurve) -> dict[str, np.ndarray]:
    """Every key attribute of ``fcurve`` as arrays (see curves.KEY_FIELDS)."""
    return {name: read_field(fcurve, name) for name in KEY_FIELDS}


class FieldReader:
    """A LazyKeys loader: reads key attributes of one F-Curve (``read_field``), or one attribute of many
    (``read_together``, for ``LazyKeys.read_together``)."""

    __slots__ = ("fcurve",)

    def __init__(self, fcurve):
        self.fcurve = fcurve

    def __call__(self, name: str) -> np.ndarray:
        return read_field(self.fcurve, name)

    @staticmethod
    def read_together(readers: list[FieldReader], name: str, counts: list[int]) -> list[np.ndarray]:
        return read_field_of_all([r.fcurve for r in readers], name, counts)


def lazy_keys(fcurve, known: dict[str, np.ndarray] | None = None) -> LazyKeys:
    """The keys of ``fcurve``, each attribute read when first asked for (``known``: attributes already read):
    ``fcurve`` must not change meanwhile (jobs reads them from its copy of the originals)."""
    return LazyKeys(FieldReader(fcurve), dict(known) if known else None)


DISCARDED = "overlap_discarded"  # ID property of an action overlap no longer needs (``discard_action``)


def discard_action(action) -> None:
    """Leave a temporary ``action`` to be dropped instead of removing it: with no users and no fake user, saving
    leaves it out of the file. Removing an ID makes Blender rebuild the scene's whole dependency graph at its
    next update, and the save pays for it (bench/README.md, "Figures behind the code")."""
    action.use_fake_user = False
    action[DISCARDED] = True


def purge_discarded() -> None:
    """Remove the actions ``discard_action`` left: for a session that stays open (the panel), not a file about
    to be saved."""
    import bpy

    for action in [a for a in bpy.data.actions if DISCARDED in a.keys()]:
        bpy.data.actions.remove(action)


def added_key_defaults(fcurve) -> dict[str, object]:
    """Every attribute but the position of a key made by ``keyframe_points.add()``, read once per process from
    the first key of ``fcurve``, just added (not from a scratch F-Curve: making one costs the save a
    dependency-graph rebuild)."""
    global _added_defaults
    if _added_defaults is None:
        _added_defaults = {name: read_field(fcurve, name)[0] for name in KEY_FIELDS
                           if name not in ("co", "handle_left", "handle_right")}
    return _added_defaults


def _all_equal(values: np.ndarray, name: str, value) -> bool:
    """Every key's attribute ``name`` is ``value``, compared as Blender stores it."""
    dtype = np.float32 if name in FLOAT32_FIELDS else KEY_FIELDS[name][1]
    return bool((values.astype(dtype, copy=False) == dtype(value)).all())


def _computed(types: np.ndarray) -> bool:
    """Every handle type in ``types`` is vector or auto: its position is Blender's to compute."""
    try:
        return bool(_COMPUTED[types].all())
    except IndexError:  # a type code this table does not know
        return False


def _needless(fcurve, keys, names: tuple[str, ...], fresh: bool, recalc_handles: bool) -> frozenset[str]:
    """The attributes among ``names`` whose write would change nothing: on ``fresh`` keys (just added) those
    already at ``keyframe_points.add()``'s values, and with ``recalc_handles`` the handle positions when Blender
    is about to compute them (every handle vector or auto)."""
    skip = set()
    if fresh:
        skip = {name for name, value in added_key_defaults(fcurve).items()
                if name in names and _all_equal(keys[name], name, value)}
    if recalc_handles and _computed(keys["handle_left_type"]) and _computed(keys["handle_right_type"]):
        skip.update(("handle_left", "handle_right"))
    return frozenset(skip)


@functools.cache
def _deciding(names: tuple[str, ...], fresh: bool, recalc_handles: bool) -> tuple[tuple[str, ...], Callable]:
    """The attributes ``_needless`` looks at, and a function of the keys that returns them as a tuple."""
    types = ("handle_left_type", "handle_right_type") if recalc_handles else ()
    defaulted = tuple(n for n in names if n not in ("co", "handle_left", "handle_right") and n not in types)
    deciding = types + (defaulted if fresh else ())
    if len(deciding) < 2:  # itemgetter of one name gives the array itself, of none is an error
        return deciding, lambda keys: tuple(keys[name] for name in deciding)
    return deciding, operator.itemgetter(*deciding)


# (names, fresh, recalc_handles) -> the shared arrays last looked at with them, and ``_needless``'s answer
_remembered: dict[tuple, tuple[tuple, frozenset[str]]] = {}


def _needless_remembered(fcurve, keys, names: tuple[str, ...], fresh: bool, recalc_handles: bool) -> frozenset[str]:
    """``_needless``, remembered when the arrays it looks at are shared (``curves.is_shared``): the default arrays
    of new keys get the same answer for each of a rig's curves."""
    deciding, get = _deciding(names, fresh, recalc_handles)
    if not deciding:
        return frozenset()
    arrays = get(keys)
    memo = (names, fresh, recalc_handles)
    hit = _remembered.get(memo)
    if hit is not None and all(map(operator.is_, hit[0], arrays)):  # kept alive, so these are still those arrays
        return hit[1]
    answer = _needless(fcurve, keys, names, fresh, recalc_handles)
    if all(map(is_shared, arrays)):
        _remembered[memo] = (arrays, answer)
    return answer


def read_curve(fcurve, source=None, bone_path=None, cyclic: bool | None = None, known=None) -> Curve | None:
    """``fcurve`` as a Curve (None if it is not a bone channel); its keys are read lazily from ``source``, an
    unchanging twin of ``fcurve`` (default: ``fcurve`` itself, read at once), but for the attributes ``known``
    already. ``bone_path``: its data path, bone and property when the caller has them; ``cyclic``: whether it
    loops, if not from its modifiers."""
    data_path, bone, prop = bone_path or (fcurve.data_path, *(parse_bone_path(fcurve.data_path) or (None, None)))
    if bone is None:
        return None
    keys = read_keys(fcurve) if source is None else lazy_keys(source, known)
    return Curve(data_path, fcurve.array_index, bone, prop, keys, extrapolation=fcurve.extrapolation,
                 cyclic=is_cyclic(fcurve) if cyclic is None else cyclic, auto_smoothing=fcurve.auto_smoothing)


def is_cyclic(fcurve) -> bool:
    """Blender's BKE_fcurve_is_cyclic, plain repeat only: first modifier an unmuted, valid, unrestricted Cycles.

    "Repeat with offset" is deliberately not a loop: its ends do not meet.
    """
    mods = fcurve.modifiers
    if not len(mods) or mods[0].type != "CYCLES":
        return False
    m = mods[0]
    return (m.is_valid and not m.mute and not m.use_restricted_range and not m.use_influence
            and m.mode_before == m.mode_after == "REPEAT" and m.cycles_before == m.cycles_after == 0)


def loop_and_layers(fcurve) -> tuple[bool, list[str]]:
    """Whether ``fcurve`` loops by its own Cycles modifier (``is_cyclic``), and the types of the modifiers that act
    on top of its keys: every unmuted one but that leading Cycles. One read of the modifiers when there are none,
    as on most curves of a rig."""
    if not len(fcurve.modifiers):
        return False, []
    loops = is_cyclic(fcurve)
    mods = [m for m in fcurve.modifiers if not m.mute]
    return loops, [m.type for m in (mods[1:] if loops else mods)]


def write_keys(fcurve, keys, recalc_handles: bool, fields=None, previous=None, stored=None) -> frozenset[str]:
    """Replace all keys of ``fcurve`` with ``keys`` (only the attributes in ``fields``, default all).

    With ``recalc_handles`` Blender recomputes auto/vector handles (new keys);
    without it the arrays are written exactly as given (reset, pure time shifts).
    Writes that would change nothing are skipped: attributes ``keys`` took
    unchanged from ``previous`` (the keys ``fcurve`` holds now, as read; not read
    for this when lazy), attributes of freshly added keys already at
    ``keyframe_points.add()``'s values, and handle positions Blender is about to
    compute (``recalc_handles`` and every handle vector or auto).
    ``stored``: attributes of ``keys`` already flat in Blender's storage type
    (``_as_stored``), e.g. a slice of one conversion for a whole rig.
    Returns the attributes that now hold ``keys``' values because they were
    written or are a fresh key's defaults (not those kept from ``previous``).
    """
    points = fcurve.keyframe_points
    count = len(keys["co"])
    fresh = len(points) != count
    if fresh:
        points.clear()
        points.add(count)
    names = tuple(fields) if fields else _ALL_FIELDS
    kept = set()
    if not fresh and previous is not None:
        inherited = keys.inherited(previous) if isinstance(keys, LazyKeys) else frozenset()
        kept = {name for name in names if name in inherited or _same_array(keys, previous, name)}
    skip = _needless_remembered(fcurve, keys, names, fresh and count > 0, recalc_handles)
    for name in names:
        if name not in skip and name not in kept:
            points.foreach_set(name, stored[name] if stored and name in stored else _as_stored(keys[name], name))
    if recalc_handles:
        fcurve.update()
        if len(points) != count:  # the pipeline leaves out the keys Blender merges (curves.without_close_keys)
            raise RuntimeError(f"Blender merged keys of {channel_id(fcurve.data_path, fcurve.array_index)} on writing: "
                               f"{count} given, {len(points)} kept")
    return _frozen(names).difference(kept) if kept else _frozen(names)


_frozen = functools.cache(frozenset)  # the attribute names write_keys is given, as a set (a few tuples per run)
_stored: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _as_stored(values: np.ndarray, name: str) -> np.ndarray:
    """``values`` flat, in the type Blender stores attribute ``name`` in (see FLOAT32_FIELDS); made once for a
    shared array (``curves.is_shared``: the defaults of new keys, written to every curve of a rig)."""
    hit = _stored.get(id(values))
    if hit is not None and hit[0] is values:  # kept alive, so its id is still its own
        return hit[1]
    flat = (values.astype(np.float32) if name in FLOAT32_FIELDS else np.ascontiguousarray(values)).ravel()
    if is_shared(values):
        _stored[id(values)] = (values, flat)
    return flat


def _same_array(keys, previous, name: str) -> bool:
    """``keys[name]`` is ``previous[name]`` itself, found without reading ``previous`` from Blender when lazy."""
    if isinstance(previous, LazyKeys) and not previous.has_read(name):
        return False  # never read, so ``keys`` cannot hold it
    return keys[name] is previous[name]


def fcurve_index(fcurves) -> dict[tuple[str, int], object]:
    return {(fc.data_path, fc.array_index): fc for fc in fcurves}


def sample_curves(curves: list[Curve], start: int, end: int, source=None) -> np.ndarray:
    """Evaluate each curve at whole frames ``start..end`` the way Blender plays it back.

    The arrays are written to scratch F-Curves (so handles are computed by Blender
    exactly as they will be in the file) and sampled in C with convert_to_samples.
    With ``source`` (the action the curves come from) the scratch F-Curves are those
    of a copy of it, stripped of their modifiers: making F-Curves has Blender rebuild
    the scene's dependency graph at its next update (the save pays for it), copying an
    action does not. Curves it lacks, or a second curve on
    one channel, get F-Curves of a scratch action. Both are discarded afterwards.
    """
    points = np.empty((len(curves), (end - start + 1) * 2), dtype=np.float32)  # each row one curve's samples
    if not curves:
        return points[:, 1::2].astype(np.float64)
    copy = source.copy() if source is not None else None
    twins = fcurve_index(compat.all_fcurves(copy)) if copy is not None else {}
    scratch = None
    try:
        for i, curve in enumerate(curves):
            fc = twins.pop((curve.data_path, curve.array_index), None)  # each twin once: sampling destroys it
            if fc is None:
                scratch = scratch or compat.new_scratch_fcurves("overlap-scratch")
                fc = scratch[1].new(curve.data_path, index=curve.array_index)
            for modifier in list(fc.modifiers):
                fc.modifiers.remove(modifier)
            fc.extrapolation = curve.extrapolation
            fc.auto_smoothing = curve.auto_smoothing  # (before the keys: Blender computes their handles by it)
            if curve.cyclic:  # so Blender computes the loop's end handles the way the real curve gets them
                fc.modifiers.new("CYCLES")
            # as the file will hold them: the keys Blender would merge are left out as the pipeline leaves them out
            keys = without_close_keys(curve.keys)[0] if curve.recalc_handles else curve.keys
            write_keys(fc, keys, curve.recalc_handles, PLAYBACK_FIELDS)
            sample_fcurve(fc, start, end, points[i])
            if scratch is not None and fc.id_data == scratch[0]:
                scratch[1].remove(fc)  # two curves may share a data path
    finally:
        for action in (copy, scratch and scratch[0]):
            if action is not None:
                discard_action(action)
    return points[:, 1::2].astype(np.float64)  # sampled points are float32 (see FLOAT32_FIELDS): one conversion


def sample_fcurve(fcurve, start: int, end: int, flat: np.ndarray) -> None:
    """Sample a real F-Curve in place into ``flat`` (frame, value pairs). Destroys its keys: scratch curves only."""
    if len(fcurve.sampled_points) and not len(fcurve.keyframe_points):
        # A baked curve: Blender would refuse to sample it again (and say so on stdout). Its samples as keys first,
        # which play the same, so the samples then span start..end.
        fcurve.convert_to_keyframes(int(fcurve.sampled_points[0].co[0]), int(fcurve.sampled_points[-1].co[0]) + 1)
    fcurve.convert_to_samples(start, end + 1)  # the end frame is exclusive
    fcurve.sampled_points.foreach_get("co", flat)


def evaluate_fcurves(fcurves: list, start: int, end: int) -> np.ndarray:
    """Values of real F-Curves at whole frames start..end, without changing them.

    Each owning action is copied once (one C call for all its curves) and the
    copies are sampled in place — modifiers included, exactly as Blender plays
    them — then discarded (``discard_action``).
    """
    points = np.empty((len(fcurves), (end - start + 1) * 2), dtype=np.float32)  # each row one curve's samples
    by_action: dict[object, list[int]] = {}  # Blender structs hash and compare by what they point to
    for i, fc in enumerate(fcurves):
        by_action.setdefault(fc.id_data, []).append(i)
    for original, rows in by_action.items():
        position = {fc: n for n, fc in enumerate(compat.all_fcurves(original))}
        copy = original.copy()
        try:
            twins = compat.all_fcurves(copy)
            for i in rows:
                sample_fcurve(twins[position[fcurves[i]]], start, end, points[i])
        finally:
            discard_action(copy)
    return points[:, 1::2].astype(np.float64)  # one conversion for all curves
