"""Generated production-shaped shots: Hypothesis strategies for a shot and a config, and the bpy builder.

A ``Shot`` is plain data (drawn by ``shots()``), ``build(shot, path)`` makes it with real bpy and saves a .blend;
``configs(shot)`` draws a valid overlap config for it. Nothing here reads the file back through overlap: the
snapshot reader the invariants use is ``snapshot.py``'s own.

Every armature is a keyed ``<A>.root`` bone (the body: location and a turn) with an unkeyed ``<A>.hips`` and
1-3 chains of 2-6 connected bones parented to it, each chain keyed on its bones' rotation channels or unkeyed (dynamics only), each bone in a
drawn rotation mode. Around it: the action slotted or (where Blender has it) legacy, played as the active action
and/or through an NLA strip (at its own frames or later), copies of it under other names, constraints, a scaled/rotated object parented to an
animated empty, Unit Scale, a mesh skinned to the armature, Cycles and other F-Curve modifiers, baked F-Curves
(sampled points, no keys: ``FCurve.convert_to_samples``) on the body or a chain, and props to collide with: an
empty (animated, on Blender >= 4.4 sometimes through a second slot of the armature's own action) and a mesh by its
bounds. Configs (``configs``) collide with the body's bones, another armature's bone, the props and colliders fitted
from the skinned mesh (``auto``), and draw dynamics' limits and pins and ``collision: swept``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import bpy
from hypothesis import strategies as st
from mathutils import Vector

LAYERED = "slots" in bpy.types.Action.bl_rna.properties
# Blender 4.4/4.5 still create an action through the old ``Action.fcurves`` API (a "Legacy Slot"); 5.0 removed it.
HAS_LEGACY_API = "fcurves" in bpy.types.Action.bl_rna.properties
ROTATION_MODES = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX", "QUATERNION", "AXIS_ANGLE")
INTERPOLATIONS = ("BEZIER", "BEZIER", "LINEAR", "CONSTANT", "SINE", "BACK")
HANDLES = ("AUTO_CLAMPED", "AUTO", "VECTOR", "ALIGNED", "FREE")
MODIFIERS = ("none", "none", "cycles", "noise", "generator", "limits", "stepped")


def rotation_prop(mode: str) -> tuple[str, int]:
    """The pose-bone property a rotation mode plays and its array size."""
    if mode == "QUATERNION":
        return "rotation_quaternion", 4
    if mode == "AXIS_ANGLE":
        return "rotation_axis_angle", 4
    return "rotation_euler", 3


# ----------------------------------------------------------------------------------------------------- the data
@dataclass
class Channel:
    prop: str
    index: int
    frames: list[float]
    values: list[float]
    interpolation: list[str]
    handles: list[str]


@dataclass
class Chain:
    name: str  # chain name in the config
    bones: list[str]
    modes: list[str]
    keyed: bool
    channels: dict[str, list[Channel]]  # bone -> its keyed channels (empty when not keyed)
    modifier: str = "none"  # F-Curve modifier on every keyed channel of the chain
    constraint: bool = False  # a Limit Rotation constraint on its second bone
    baked: bool = False  # its keyed channels converted to samples (no keys; never with a modifier)


@dataclass
class Armature:
    name: str
    action: str
    chains: list[Chain]
    root_channels: list[Channel]
    legacy: bool = False  # the action made through the old Action.fcurves API
    play: str = "active"  # "active" | "nla" (only a strip plays it) | "both"
    nla_shift: int = 0  # play "nla": the strip plays the action this many frames later than its keys say
    other_nla: bool = False  # an NLA track below with a copy of the action
    copies: int = 0  # unassigned copies of the action under other names
    renamed_object: bool = False  # the object renamed after its action was made (slot name is the old one)
    scale: float = 1.0
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    location: tuple[float, float, float] = (0.0, 0.0, 0.0)
    parent_empty: bool = False  # parented to an empty that has its own (object) action
    root_constraint: bool = False  # a Limit Location on the root bone
    mesh: bool = False  # a mesh skinned to the armature (armature modifier, vertex groups; a box on the root)
    object_name: str = ""  # the object's final name (set by the strategy)
    baked_root: bool = False  # the body's (root bone's) channels converted to samples
    prop_empty: str = "none"  # "none" | "still" | "moving" (its own action) | "slot" (a slot of this action)
    prop_mesh: bool = False  # a box mesh beside the chains, a collider by its bounds

    @property
    def root(self) -> str:
        return f"{self.name}.root"

    @property
    def hips(self) -> str:
        return f"{self.name}.hips"

    @property
    def empty_name(self) -> str:
        return f"{self.name}_prop"

    @property
    def mesh_name(self) -> str:
        return f"{self.name}_crate"


@dataclass
class Shot:
    armatures: list[Armature]
    unit_scale: float = 1.0
    fps: int = 24
    end: int = 40  # the last key frame is at most this
    frame_current: int = 1  # the frame the file is saved at (what the pose of unanimated bones is read at)
    extras: dict = field(default_factory=dict)


# ------------------------------------------------------------------------------------------------- strategies
def _frames(draw, end: int, low: int = 2, high: int = 5) -> list[float]:
    count = draw(st.integers(low, high))
    picks = draw(st.lists(st.integers(1, end), min_size=count, max_size=count, unique=True))
    frames = sorted(float(f) for f in picks)
    if draw(st.booleans()):  # sometimes a fractional key: half a frame, or a 1/128 frame beside a whole frame that a
        # pass keys (Blender merges keys under 0.01 frames apart; tests/unit/test_close_keys.py)
        moved = frames[-1] + draw(st.sampled_from((-0.5, -1 / 128, 1 / 128)))
        frames[-1] = moved if len(frames) == 1 or moved > frames[-2] else frames[-1]
    return frames


def _rotation_keys(draw, mode: str, frames: list[float]) -> list[tuple[str, int, list[float]]]:
    """Per channel (prop, index, values): a random rotation per key, in the mode's own representation."""
    prop, size = rotation_prop(mode)
    angles = _num(-1.4, 1.4)
    if prop == "rotation_euler":
        axes = draw(st.lists(st.integers(0, 2), min_size=1, max_size=3, unique=True))
        return [(prop, a, [draw(angles) for _ in frames]) for a in sorted(axes)]
    rows = []
    for _ in frames:
        axis = [draw(_num(-1, 1)) for _ in range(3)]
        norm = math.sqrt(sum(a * a for a in axis)) or 1.0
        axis = [a / norm for a in axis] if norm > 1e-3 else [0.0, 0.0, 1.0]
        angle = draw(angles)
        if prop == "rotation_quaternion":
            s = math.sin(angle / 2)
            rows.append([math.cos(angle / 2), axis[0] * s, axis[1] * s, axis[2] * s])
        else:
            rows.append([angle, *axis])
    return [(prop, i, [row[i] for row in rows]) for i in range(4)]


def _channel(draw, prop: str, index: int, frames: list[float], values: list[float]) -> Channel:
    n = len(frames)
    return Channel(prop, index, frames, values,
                   draw(st.lists(st.sampled_from(INTERPOLATIONS), min_size=n, max_size=n)),
                   draw(st.lists(st.sampled_from(HANDLES), min_size=n, max_size=n)))


@st.composite
def chains_of(draw, arm: str, count: int, end: int, rigify_free: bool = True) -> list[Chain]:
    out = []
    for c in range(count):
        length = draw(st.integers(2, 6))
        bones = [f"{arm}.c{c}.{i:03d}" for i in range(length)]
        modes = draw(st.lists(st.sampled_from(ROTATION_MODES), min_size=length, max_size=length))
        keyed = draw(st.booleans()) or c == 0  # the first chain is keyed: every pass has something to do
        channels = {}
        if keyed:
            frames = _frames(draw, end)
            for bone, mode in zip(bones, modes):
                channels[bone] = [_channel(draw, prop, index, frames, values)
                                  for prop, index, values in _rotation_keys(draw, mode, frames)]
                if draw(st.integers(0, 4)) == 0:  # now and then a keyed location too
                    channels[bone].append(_channel(draw, "location", draw(st.integers(0, 2)), frames,
                                                   [draw(_num(-0.2, 0.2)) for _ in frames]))
        modifier = draw(st.sampled_from(MODIFIERS)) if keyed else "none"
        out.append(Chain(f"{arm.lower()}_{c}", bones, modes, keyed, channels, modifier=modifier,
                         constraint=draw(st.integers(0, 5)) == 0,
                         baked=keyed and modifier == "none" and draw(st.integers(0, 5)) == 0))
    return out


ARMATURE_NAMES = ("Rig", "Fox", "Critter")
ACTION_NAMES = ("Walk", "Shot", "CritterAct", "sh010_anim", "Take.001")


@st.composite
def shots(draw, max_armatures: int = 3) -> Shot:
    """A shot of 1..max_armatures armatures (see the module docstring)."""
    end = draw(st.integers(12, 32))
    count = draw(st.integers(1, max_armatures))
    actions = draw(st.permutations(ACTION_NAMES))
    armatures = []
    for a in range(count):
        name = ARMATURE_NAMES[a]
        root_frames = _frames(draw, end, 2, 4)
        root = [_channel(draw, "location", 0, root_frames, [draw(_num(-0.5, 0.5)) for _ in root_frames]),
                _channel(draw, "rotation_euler", 2, root_frames,
                         [draw(_num(-1.0, 1.0)) for _ in root_frames])]
        chains = draw(chains_of(name, draw(st.integers(1, 3)), end))
        arm = Armature(
            name=name, action=actions[a], chains=chains, root_channels=root,
            legacy=draw(st.booleans()) if (HAS_LEGACY_API or not LAYERED) else False,
            play=draw(st.sampled_from(("active", "active", "nla", "both"))),
            other_nla=draw(st.integers(0, 3)) == 0,
            copies=draw(st.integers(0, 2)),
            renamed_object=draw(st.integers(0, 3)) == 0,
            scale=draw(st.sampled_from((1.0, 1.0, 0.5, 2.0, 0.01))),
            rotation=draw(st.sampled_from(((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.2), (0.3, -0.4, 2.0)))),
            location=(draw(st.sampled_from((0.0, 1.5, -3.0))), 0.0, 0.0),
            parent_empty=draw(st.integers(0, 3)) == 0,
            root_constraint=draw(st.integers(0, 3)) == 0,
            mesh=draw(st.integers(0, 2)) == 0,
            baked_root=draw(st.integers(0, 5)) == 0,
            prop_empty=draw(st.sampled_from(("none", "none", "still", "moving", "slot"))),
            prop_mesh=draw(st.integers(0, 2)) == 0,
        )
        if arm.play == "nla":
            arm.nla_shift = draw(st.sampled_from((0, 0, 0, 5)))
        if not LAYERED:
            arm.legacy = True
        if arm.prop_empty == "slot" and (arm.legacy or not LAYERED):
            arm.prop_empty = "moving"  # a second slot needs a slotted action
        arm.object_name = name + (".renamed" if arm.renamed_object else "")
        armatures.append(arm)
    return Shot(armatures, unit_scale=draw(st.sampled_from((1.0, 1.0, 0.01, 0.1, 2.0))),
                fps=draw(st.sampled_from((24, 24, 30, 25))), end=end,
                frame_current=draw(st.sampled_from((1, 1, end // 2))))


# ------------------------------------------------------------------------------------------------------ builder
def _reset_scene(shot: Shot) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = shot.fps, 1.0
    scene.unit_settings.scale_length = shot.unit_scale
    scene.frame_start, scene.frame_end = 1, shot.end


def _armature_object(arm: Armature):
    data = bpy.data.armatures.new(arm.name)
    obj = bpy.data.objects.new(arm.name, data)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    root = data.edit_bones.new(arm.root)
    root.head, root.tail = (0.0, 0.0, 1.0), (0.0, 0.3, 1.0)
    hips = data.edit_bones.new(arm.hips)  # unkeyed, clear of the chains: the skinned box's bone
    hips.head, hips.tail, hips.parent = (0.0, 0.1, 1.15), (0.0, 0.35, 1.15), root
    for c, chain in enumerate(arm.chains):
        parent = root
        x = 0.2 * (c - 1)
        for i, bone in enumerate(chain.bones):
            eb = data.edit_bones.new(bone)
            eb.head, eb.tail = (x, -0.2 * i, 1.0 - 0.05 * i), (x, -0.2 * (i + 1), 1.0 - 0.05 * (i + 1))
            eb.parent = parent
            eb.use_connect = i > 0
            parent = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    obj.pose.bones[arm.root].rotation_mode = "XYZ"
    for chain in arm.chains:
        for bone, mode in zip(chain.bones, chain.modes):
            obj.pose.bones[bone].rotation_mode = mode
    return obj


class _Writer:
    """F-Curves on ``action`` for ``obj``: a slot of its own (Blender >= 4.4) or the old ``Action.fcurves``."""

    def __init__(self, obj, action, legacy: bool):
        self.obj, self.action, self.legacy = obj, action, legacy
        self.bag = None
        if LAYERED and not legacy:
            slot = action.slots.new(id_type="OBJECT", name=obj.name)
            layer = action.layers.new("Layer")
            strip = layer.strips.new(type="KEYFRAME")
            self.bag = strip.channelbags.new(slot)
            self.slot = slot

    def new(self, data_path: str, index: int, group: str):
        if self.bag is None:
            return self.action.fcurves.new(data_path, index=index, action_group=group)
        fc = self.bag.fcurves.new(data_path, index=index)
        fc.group = self.bag.groups.get(group) or self.bag.groups.new(group)
        return fc

    def assign(self, target):
        if target.animation_data is None:
            target.animation_data_create()
        target.animation_data.action = self.action
        if LAYERED and target.animation_data.action_slot is None and len(self.action.slots):
            target.animation_data.action_slot = self.action.slots[0]


def _key(fc, ch: Channel) -> None:
    fc.keyframe_points.add(len(ch.frames))
    for kp, frame, value, interp, handle in zip(fc.keyframe_points, ch.frames, ch.values, ch.interpolation,
                                                 ch.handles):
        kp.co = (frame, value)
        kp.interpolation = interp
        kp.handle_left_type = kp.handle_right_type = handle
        kp.handle_left, kp.handle_right = (frame - 1.5, value + 0.1), (frame + 1.5, value - 0.1)
    fc.update()


def _modify(fc, kind: str) -> None:
    if kind == "cycles":
        fc.modifiers.new("CYCLES")
    elif kind == "noise":
        mod = fc.modifiers.new("NOISE")
        mod.strength, mod.scale = 0.05, 3.0
    elif kind == "generator":
        mod = fc.modifiers.new("GENERATOR")
        mod.mode, mod.use_additive = "POLYNOMIAL", True
        mod.coefficients = (0.01, 0.0)
    elif kind == "limits":
        mod = fc.modifiers.new("LIMITS")
        mod.use_min_y, mod.min_y = True, -1.2
    elif kind == "stepped":
        mod = fc.modifiers.new("STEPPED")
        mod.frame_step = 2.0


def _skinned_mesh(obj, arm: Armature):
    """A strip of vertices along every chain, one vertex group per bone, deformed by an Armature modifier."""
    verts, groups = [], []
    for chain in arm.chains:
        for i, bone in enumerate(chain.bones):
            for dx in (-0.03, 0.03):
                verts.append((dx, -0.2 * i - 0.1, 1.0 - 0.05 * i))
                groups.append(bone)
    # a box around the hips bone: enough vertices for ``colliders: auto`` to fit it a capsule
    first = len(verts)
    verts += [(x, y, z) for x in (-0.05, 0.05) for y in (0.12, 0.33) for z in (1.1, 1.2)]
    mesh = bpy.data.meshes.new(f"{arm.name}_body")
    mesh.from_pydata(verts, [(i, i + 1) for i in range(0, first - 1, 2)], [])
    mesh_obj = bpy.data.objects.new(f"{arm.name}_body", mesh)
    bpy.context.scene.collection.objects.link(mesh_obj)
    for index, bone in enumerate(groups):
        group = mesh_obj.vertex_groups.get(bone) or mesh_obj.vertex_groups.new(name=bone)
        group.add([index], 1.0, "REPLACE")
    mesh_obj.vertex_groups.new(name=arm.hips).add(list(range(first, len(verts))), 1.0, "REPLACE")
    mod = mesh_obj.modifiers.new("Armature", "ARMATURE")
    mod.object = obj
    mesh_obj.parent = obj


def _bake(fc, shot: Shot) -> None:
    """The curve as samples at every frame of the shot, no keys (Blender's Bake Curve)."""
    fc.convert_to_samples(1, shot.end + 1)


def _props(shot: Shot, obj, arm: Armature, action) -> None:
    """The props beside the chains, placed and sized from the armature as it stands at build time (so they are near
    its chains whatever its transform): an empty (a sphere collider's object) and a box mesh (one by its bounds)."""
    bpy.context.view_layer.update()
    world, scale = obj.matrix_world.copy(), arm.scale
    if arm.prop_empty != "none":
        empty = bpy.data.objects.new(arm.empty_name, None)
        bpy.context.scene.collection.objects.link(empty)
        empty.location = world @ Vector((0.05, -0.45, 0.85))
        empty.scale = (scale,) * 3
        if arm.prop_empty != "still":
            y0 = empty.location.y
            if arm.prop_empty == "slot":  # the same action, a slot of its own (layered actions)
                slot = action.slots.new(id_type="OBJECT", name=empty.name)
                bag = action.layers[0].strips[0].channelbags.new(slot)
                fc = bag.fcurves.new("location", index=1)
                empty.animation_data_create()
                empty.animation_data.action = action
                empty.animation_data.action_slot = slot
            else:
                w = _Writer(empty, bpy.data.actions.new(f"{arm.name}_prop_act"), arm.legacy)
                w.action.use_fake_user = True
                w.assign(empty)
                fc = w.new("location", 1, "Object Transforms")
                w.assign(empty)
            _key(fc, Channel("location", 1, [1.0, float(shot.end)], [y0 - 0.4 * scale, y0 + 0.4 * scale],
                             ["BEZIER"] * 2, ["AUTO_CLAMPED"] * 2))
    if arm.prop_mesh:
        mesh = bpy.data.meshes.new(arm.mesh_name)
        mesh.from_pydata([(x, y, z) for x in (-0.15, 0.15) for y in (-0.04, 0.04) for z in (-0.05, 0.05)], [], [])
        crate = bpy.data.objects.new(arm.mesh_name, mesh)
        bpy.context.scene.collection.objects.link(crate)
        crate.location = world @ Vector((0.0, -0.6, 0.72))
        crate.scale = (scale,) * 3


def build_armature(shot: Shot, arm: Armature) -> None:
    obj = _armature_object(arm)
    action = bpy.data.actions.new(arm.action)
    action.use_fake_user = True
    writer = _Writer(obj, action, arm.legacy)
    writer.assign(obj)  # the legacy API needs the action assigned to pick its slot up
    for ch in arm.root_channels:
        fc = writer.new(f'pose.bones["{arm.root}"].{ch.prop}', ch.index, arm.root)
        _key(fc, ch)
        if arm.baked_root:
            _bake(fc, shot)
    for chain in arm.chains:
        for bone, channels in chain.channels.items():
            for ch in channels:
                fc = writer.new(f'pose.bones["{bone}"].{ch.prop}', ch.index, bone)
                _key(fc, ch)
                _modify(fc, chain.modifier)
                if chain.baked:
                    _bake(fc, shot)
        if chain.constraint and len(chain.bones) > 1:
            con = obj.pose.bones[chain.bones[1]].constraints.new("LIMIT_ROTATION")
            con.use_limit_x, con.min_x, con.max_x, con.influence = True, -0.5, 0.5, 0.5
    writer.assign(obj)
    if arm.root_constraint:
        con = obj.pose.bones[arm.root].constraints.new("LIMIT_LOCATION")
        con.use_min_z, con.min_z = True, -10.0
    for i in range(arm.copies):  # copies the animator keeps (a copy of a slotted action keeps its slots)
        copy = action.copy()
        copy.name = f"{arm.action}.keep{i}"
        copy.use_fake_user = True
    anim = obj.animation_data
    if arm.other_nla:
        other = action.copy()
        other.name = base_action(arm)
        track = anim.nla_tracks.new()
        track.name = "base"
        track.strips.new("base", 1, other)
    if arm.play in ("nla", "both"):
        track = anim.nla_tracks.new()
        track.name = "shot"
        start = min(f for chs in [arm.root_channels] + [c for ch in arm.chains for c in ch.channels.values()]
                    for c in chs for f in c.frames[:1])
        strip = track.strips.new(arm.action, int(start) + arm.nla_shift, action)
        strip.action_frame_start = start  # plays the action at its own frames, or nla_shift frames later
        if arm.play == "nla":
            anim.action = None
    obj.scale = (arm.scale,) * 3
    obj.rotation_euler = arm.rotation
    obj.location = arm.location
    if arm.parent_empty:
        empty = bpy.data.objects.new(f"{arm.name}_mover", None)
        bpy.context.scene.collection.objects.link(empty)
        empty.rotation_euler = (0.0, 0.0, 0.5)
        mover = bpy.data.actions.new(f"{arm.name}_mover_act")
        mover.use_fake_user = True
        w = _Writer(empty, mover, arm.legacy)
        w.assign(empty)
        _key(w.new("location", 1, "Object Transforms"),
             Channel("location", 1, [1.0, float(shot.end)], [0.0, 0.6], ["BEZIER"] * 2, ["AUTO_CLAMPED"] * 2))
        w.assign(empty)
        obj.parent = empty
    if arm.mesh:
        _skinned_mesh(obj, arm)
    _props(shot, obj, arm, action)
    if arm.renamed_object:
        obj.name = arm.object_name


def build(shot: Shot, path) -> None:
    """Make ``shot`` in a fresh Blender session and save it to ``path``."""
    _reset_scene(shot)
    for arm in shot.armatures:
        build_armature(shot, arm)
    bpy.context.scene.frame_set(shot.frame_current)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


# ------------------------------------------------------------------------------------------------------ configs
def _r(value: float, digits: int = 4) -> float:
    return float(round(value, digits))


def _num(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False).map(_r)


def _pair(lo: float, hi: float):
    return st.one_of(_num(lo, hi), st.tuples(_num(lo, hi), _num(lo, hi)).map(list))


@st.composite
def offset_params(draw) -> dict:
    out = {}
    if draw(st.booleans()):
        out["preset"] = draw(st.sampled_from(("linear", "ease_in", "ease_out")))
    if draw(st.booleans()) or not out:
        out["base_delay"] = draw(st.one_of(_num(-3, 6), st.sampled_from((0.0, 1.0, 2.5))))
        out["falloff"] = draw(st.sampled_from(("linear", "ease_in", "ease_out")))
    return out


@st.composite
def overshoot_params(draw) -> dict:
    out = {}
    if draw(st.booleans()):
        out["preset"] = draw(st.sampled_from(("soft", "medium", "hard")))
    if draw(st.booleans()) or not out:
        out.update(strength=draw(_num(0.0, 0.5)), frames=draw(_num(0.5, 6.0)), decay=draw(_num(0.0, 1.0)))
        if draw(st.booleans()):
            out["threshold"] = draw(st.sampled_from((0.0, 1e-6, 0.001, 0.05)))
    return out


@st.composite
def msd_params(draw) -> dict:
    out = {}
    if draw(st.booleans()):
        out["preset"] = draw(st.sampled_from(("hair", "cloth", "tail", "body")))
    if draw(st.booleans()) or not out:
        d = draw(_num(0.02, 1.2))
        m = draw(_num(0.3, 3.0))
        ratio = draw(st.floats(0.02, 0.95)) * min(3.0, 4.0 - 2.0 * d)  # inside 0 < k/m < 4 - 2d
        out.update(k=_r(ratio * m, 6), m=m, d=d)
    if draw(st.integers(0, 2)) == 0:
        out["solver"] = "time"
        out.update(frequency_hz=draw(_num(0.2, 4.0)), damping_ratio=draw(_num(0.1, 2.0)))
    if draw(st.integers(0, 2)) == 0:
        out["mode"] = "cascade"
    if draw(st.integers(0, 2)) == 0:
        out["keys"] = "sparse"
        out["tolerance"] = draw(st.sampled_from((0.0005, 0.001, 0.01, 0.05)))
    return out


@st.composite
def dynamics_params(draw, groups: list[str]) -> dict:
    out = {}
    if draw(st.booleans()):
        out["preset"] = draw(st.sampled_from(("hair", "tail", "ear", "cloth_strip", "heavy", "long_hair", "skirt")))
    if draw(st.booleans()) or not out:
        out.update(stiffness=draw(_pair(0.0, 4.0)), drag=draw(_pair(0.0, 1.0)), gravity=draw(_pair(0.0, 1.5)))
    if draw(st.booleans()):
        out["hit_radius"] = draw(_pair(0.0, 0.05))
    if draw(st.integers(0, 3)) == 0:
        v = draw(st.sampled_from(([0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [0.6, 0.0, -0.8])))
        out["gravity_dir"] = v
    if groups and draw(st.booleans()):
        out["colliders"] = draw(st.lists(st.sampled_from(groups), min_size=1, max_size=min(3, len(groups)),
                                         unique=True))
    if draw(st.integers(0, 2)) == 0:
        out["collision"] = draw(st.sampled_from(("swept", "vrm")))
    if draw(st.integers(0, 3)) == 0:
        out["angle_limit"] = draw(st.one_of(_pair(0.0, 180.0), st.sampled_from((0.0, 10.0, 45.0))))
    if draw(st.integers(0, 3)) == 0:
        out["stretch"] = draw(_pair(0.0, 1.0))
    if draw(st.integers(0, 3)) == 0:
        out["pin"] = draw(st.one_of(_pair(0.0, 1.0), st.sampled_from((1.0, [0.0, 1.0], [1.0, 0.0]))))
    if draw(st.integers(0, 3)) == 0:
        out["wind"] = {"dir": draw(st.sampled_from(([1.0, 0.0, 0.0], [0.0, 1.0, 0.5]))),
                       "strength": draw(_num(0.0, 2.0)), "turbulence": draw(_num(0.0, 1.0)),
                       "seed": draw(st.integers(0, 1000))}
    if draw(st.booleans()):
        out["step_hz"] = draw(st.sampled_from((24.0, 30.0, 60.0, 48.0)))
    if draw(st.integers(0, 2)) == 0:
        out["evaluate"] = "frames"
    if draw(st.integers(0, 4)) == 0:
        out["cyclic"] = True
    if draw(st.integers(0, 2)) == 0:
        out["keys"] = "sparse"
        out["tolerance"] = draw(st.sampled_from((0.2, 0.5, 1.0)))
        if "stretch" in out or out.get("preset") in ("long_hair", "skirt"):
            out["stretch"] = 0.0  # a stretch is written as dense Y-scale keys, which keys: sparse does not fit
    return out


def _chain_entry(draw, arm: Armature, chain: Chain):
    form = draw(st.sampled_from(("list", "bones", "root", "root_end")))
    if form == "list":
        return list(chain.bones)
    if form == "bones":
        return {"bones": list(chain.bones)}
    if form == "root":
        return {"root": chain.bones[0]}
    return {"root": chain.bones[0], "end": chain.bones[-1]}


@st.composite
def configs(draw, shot: Shot) -> dict:
    """A valid config for ``shot``: some chains of some armatures, 1-3 passes over them."""
    all_chains = [(arm, chain) for arm in shot.armatures for chain in arm.chains]
    # a baked chain (samples, no keys) is refused by every pass that would write it (test_invariants checks the
    # refusal): now and then one, else the others
    baked = [(a, c) for a, c in all_chains if c.baked]
    all_chains = [(a, c) for a, c in all_chains if not c.baked] or baked
    if baked and all_chains is not baked and draw(st.integers(0, 7)) == 0:
        all_chains.append(draw(st.sampled_from(baked)))
    picked = draw(st.lists(st.sampled_from(range(len(all_chains))), min_size=1, max_size=min(4, len(all_chains)),
                           unique=True))
    named = [all_chains[i] for i in sorted(picked)]
    first_keyed = next(((a, c) for a, c in all_chains if c.keyed), None)
    if not any(chain.keyed for _, chain in named) and first_keyed and draw(st.booleans()):
        named.append(first_keyed)  # mostly some keyed chain to offset
    used = list(dict.fromkeys(arm.name for arm, _ in named))
    by_name = {arm.name: arm for arm in shot.armatures}
    top_arm = draw(st.sampled_from(used))
    cfg: dict = {"version": 1}
    several = len(shot.armatures) > 1
    if several or draw(st.booleans()):
        cfg["armature"] = by_name[top_arm].object_name
    top_action = None
    chains: dict = {}
    explicit = {}
    for arm, chain in named:
        entry = _chain_entry(draw, arm, chain)
        on_top = arm.name == top_arm
        need_arm = several and not on_top
        give_arm = need_arm or draw(st.integers(0, 2)) == 0
        need_action = arm.play == "nla"
        # a second target on one armature: a chain on the copy its NLA track below plays (``base_action``)
        on_base = arm.other_nla and draw(st.integers(0, 3)) == 0
        give_action = need_action or on_base or draw(st.integers(0, 2)) == 0
        explicit[chain.name] = (give_arm, give_action)
        if give_arm or give_action:
            entry = {"bones": entry} if isinstance(entry, list) else entry
            if give_arm:
                entry["armature"] = arm.object_name
            if give_action:
                entry["action"] = base_action(arm) if on_base else arm.action
        chains[chain.name] = entry
    # a top-level action only where every chain that does not name its own is on the top-level armature
    lacking = [arm for arm, chain in named if not explicit[chain.name][1]]
    if all(a.name == top_arm for a in lacking) and draw(st.booleans()):
        top_action = by_name[top_arm].action
        cfg["action"] = top_action
    for arm, chain in named:  # an armature only a strip plays needs its action named
        if not explicit[chain.name][1] and arm.play == "nla" and top_action != arm.action:
            entry = chains[chain.name]
            entry = {"bones": entry} if isinstance(entry, list) else entry
            entry["action"] = arm.action
            chains[chain.name] = entry
    cfg["chains"] = chains
    if draw(st.integers(0, 3)) == 0:
        cfg["frame_range"] = [draw(st.integers(1, 4)), shot.end + draw(st.integers(-4, 3))]
    if draw(st.integers(0, 6)) == 0:
        cfg["cyclic"] = True
    # collider groups: the root bone of an armature (its body), another armature's root, the props, fitted ones
    groups: dict = {}
    for arm in shot.armatures:
        if draw(st.integers(0, 2)) == 0:
            groups[f"body_{arm.name.lower()}"] = [_root_shape(draw, arm.root)]
        others = [o for o in shot.armatures if o is not arm]
        if others and draw(st.integers(0, 3)) == 0:
            other = draw(st.sampled_from(others))
            groups[f"other_{arm.name.lower()}"] = [{"armature": other.object_name, **_root_shape(draw, other.root)}]
        props = []
        if arm.prop_empty != "none" and draw(st.booleans()):
            props.append({"object": arm.empty_name, "offset": [0.0, 0.0, 0.0], "radius": draw(_num(0.03, 0.25))})
        if arm.prop_mesh and draw(st.booleans()):
            props.append({"object": arm.mesh_name})
        if props:
            groups[f"props_{arm.name.lower()}"] = props
        if arm.mesh and draw(st.booleans()):
            groups[f"auto_{arm.name.lower()}"] = draw(st.sampled_from(
                ("auto", {"auto": True, "include": ["*.hips"]}, {"auto": True, "percentile": 100, "min_weight": 0.5})))
    if groups:
        cfg["colliders"] = groups
    # passes: dynamics first (no earlier pass may change what dynamics follows), each chain in one dynamics pass
    pipeline = []
    dyn_chains = [c for _, c in named if draw(st.integers(0, 2)) == 0 or not c.keyed]
    while dyn_chains:
        take = draw(st.integers(1, len(dyn_chains)))
        these, dyn_chains = dyn_chains[:take], dyn_chains[take:]
        arms = {a.name for a, c in named if c in these}
        # a body group is the pass's own armature's (its chains may not be collider bones); an auto group is fitted
        # on each target's armature, so only a pass on the one armature it was drawn for takes it
        mine = [g for g in groups if (g.split("_", 1)[0] in ("body", "auto") and len(arms) == 1
                                      and g.split("_", 1)[1] == next(iter(arms)).lower())
                or g.split("_", 1)[0] in ("other", "props")]
        p = {"pass": "dynamics", "chains": [c.name for c in these], **draw(dynamics_params(mine))}
        pipeline.append(p)
    keyed = [c.name for _, c in named if c.keyed]
    for _ in range(draw(st.integers(0 if pipeline else 1, 3 - min(len(pipeline), 2)))):
        if not keyed:
            break
        kind = draw(st.sampled_from(("offset", "overshoot", "msd")))
        params = draw({"offset": offset_params(), "overshoot": overshoot_params(), "msd": msd_params()}[kind])
        p = {"pass": kind}
        if len(keyed) < len(named) or draw(st.booleans()):  # an unkeyed chain can only go to dynamics
            p["chains"] = draw(st.lists(st.sampled_from(keyed), min_size=1, max_size=len(keyed), unique=True))
        p.update(params)
        if draw(st.integers(0, 4)) == 0:
            p["channels"] = _channels_for(shot, named, p.get("chains"), kind)
        pipeline.append(p)
    cfg["pipeline"] = pipeline
    return cfg


def base_action(arm: Armature) -> str:
    """The copy of ``arm``'s action an NLA track below plays (``Armature.other_nla``)."""
    return f"{arm.action}.base"


def _root_shape(draw, bone: str) -> dict:
    """A sphere, capsule or plane on ``bone`` (a body's root)."""
    shape = draw(st.sampled_from(("sphere", "capsule", "plane")))
    if shape == "sphere":
        return {"bone": bone, "offset": [0.0, 0.0, 0.0], "radius": draw(_num(0.05, 0.3))}
    if shape == "capsule":
        return {"bone": bone, "offset": [0.0, -0.1, 0.0], "tail": [0.0, -0.6, 0.0], "radius": draw(_num(0.03, 0.15))}
    return {"bone": bone, "offset": [0.0, 0.0, -0.3], "normal": [0.0, 0.0, 1.0]}


def _channels_for(shot: Shot, named, names, kind: str) -> list[str]:
    """The rotation channels keyed on the pass's chains (every one of them has some), plus location for offset."""
    props = set()
    for _, chain in named:
        if names is None or chain.name in names:
            props |= {ch.prop for chs in chain.channels.values() for ch in chs}
    if kind != "offset":
        props.discard("location")
    return sorted(props)
