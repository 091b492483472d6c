"""The armature as Blender evaluates it, for world-space passes: rest data, and poses at any (sub)frame."""

from __future__ import annotations

import math
from dataclasses import dataclass

import bpy
import numpy as np

from ..errors import InputError, suggest
from ..model import ChainRest, bone_data_path, mode_channels
from ..stdio import held_signals
from . import compat, nla

# Constraints that leave a bone's own rotation alone (they move or limit something else).
_HARMLESS = {"LIMIT_LOCATION", "COPY_LOCATION", "LIMIT_DISTANCE", "LIMIT_SCALE", "COPY_SCALE", "MAINTAIN_VOLUME"}


def _refuse_retimed_strips(obj, action, others: list) -> None:
    """An action that does not play as the active one is evaluated made active, at its own frames; ``others`` (the
    objects its colliders are on) are then met at those frame numbers. An NLA strip playing it at other scene
    frames (moved, scaled, repeated) would have the chain meet them where they were at another time: refused."""
    for track, strip in nla.strips_of(obj, action):
        if (abs(strip.frame_start - strip.action_frame_start) > nla.EPS or abs(strip.scale - 1.0) > nla.EPS
                or abs(strip.repeat - 1.0) > nla.EPS):
            names = ", ".join(repr(o.name) for o in others)
            raise InputError(f"action {action.name!r} plays through NLA strip {strip.name!r} (track {track.name!r} "
                             f"of {obj.name!r}) at scene frame {strip.frame_start:g} for its frame "
                             f"{strip.action_frame_start:g}; colliders on other objects ({names}) are met at the "
                             "action's own frames, so they would be met at the wrong time: not supported (move the "
                             "strip to the action's frames, or collide with the armature's own bones)")


@dataclass
class RigSamples:
    """``world[e, w]``: world matrix (4x4) of ``world_bones[w]`` at eval frame ``e`` (None: the armature object);
    ``basis[e, b]``: the animated local matrix of chain bone ``b``; ``obj[e]``: the armature object's world
    matrix; ``frames[e]``: the frame (fractional) of row ``e``; ``jumps``: the frames at which the animation
    the armature plays (and what it depends on) may step, from one value to another at once (a constant key)."""

    world: np.ndarray
    basis: np.ndarray
    obj: np.ndarray | None = None
    frames: np.ndarray | None = None
    jumps: np.ndarray | None = None

    def joined(self, other: RigSamples) -> RigSamples:
        """These rows, then ``other``'s."""
        return RigSamples(*(None if a is None else np.concatenate([a, b]) for a, b in
                            ((self.world, other.world), (self.basis, other.basis), (self.obj, other.obj),
                             (self.frames, other.frames))), jumps=self.jumps)


class BlenderRig:
    """``ctx.rig`` for the pipeline: answers from the armature object ``obj`` in the open file, playing
    ``action`` (its ``slot``) while it evaluates, whichever action the file has active."""

    def __init__(self, obj, action, slot=None):
        self.obj = obj
        self.action, self.slot = action, slot
        self.metres_per_unit = bpy.context.scene.unit_settings.scale_length or 1.0  # Scene > Units > Unit Scale
        self.evaluation: dict = {}  # how the last ``evaluate`` had Blender evaluate: "dependencies" or "scene"

    def _bone(self, name: str, where: str):
        bone = self.obj.data.bones.get(name)
        if bone is None:
            raise InputError(f"no bone {name!r} in armature {self.obj.name!r}"
                             f"{suggest(name, [b.name for b in self.obj.data.bones])}", where=where)
        return bone

    def check_bones(self, names: list, where: str) -> None:
        """Each of ``names`` is a bone of the armature, or (an ``evaluate`` world entry) ``(object, bone or
        None)``: an object of the scene, and ``bone`` one of its armature's."""
        for name in names:
            if isinstance(name, str):
                self._bone(name, where)
                continue
            other, bone = name
            scene = bpy.context.scene
            obj = scene.objects.get(other)
            if obj is None:
                raise InputError(f"no object {other!r} in scene {scene.name!r}"
                                 f"{suggest(other, [o.name for o in scene.objects])}", where=where)
            if bone is None:
                continue
            if obj.type != "ARMATURE":
                raise InputError(f"{other!r} is not an armature ({_a(obj.type.lower())}): a collider moving with it "
                                 f"gives 'object: {other}', no bone", where=where)
            if obj.data.bones.get(bone) is None:
                raise InputError(f"no bone {bone!r} in armature {other!r}"
                                 f"{suggest(bone, [b.name for b in obj.data.bones])}", where=where)

    def object_bounds(self, name: str, where: str) -> tuple[np.ndarray, np.ndarray]:
        """The local bounding box (low, high: 3 each, scene units) of mesh object ``name``'s vertices as modelled
        (no modifiers nor shape keys: a collider from its bounds does not change as the mesh deforms)."""
        scene = bpy.context.scene
        obj = scene.objects.get(name)
        if obj is None:
            raise InputError(f"no object {name!r} in scene {scene.name!r}"
                             f"{suggest(name, [o.name for o in scene.objects])}", where=where)
        if obj.type != "MESH" or not len(obj.data.vertices):
            raise InputError(f"{name!r} is {'a mesh with no vertices' if obj.type == 'MESH' else _a(obj.type.lower())}: "
                             "it has no bounds to collide by, give the shape's radius (and tail)", where=where)
        co = np.empty(3 * len(obj.data.vertices), dtype=np.float64)
        obj.data.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3)
        return co.min(axis=0), co.max(axis=0)

    def chain_rest(self, bones: list[str], where: str) -> ChainRest:
        """Rest data of a chain whose bones are each the child of the one before (the spec's joints)."""
        data = [self._bone(b, where) for b in bones]
        for prev, bone in zip(data, data[1:]):
            if bone.parent != prev:
                raise InputError(f"bone {bone.name!r} is not the child of {prev.name!r}: a dynamics chain is a "
                                 "parent-child line (list the bones in between too)", where=where)
        for bone in data:
            if not bone.use_inherit_rotation or bone.inherit_scale != "FULL":
                raise InputError(f"bone {bone.name!r} does not inherit rotation and scale from its parent fully "
                                 "(Bone > Relations): dynamics needs plain parenting on its chains", where=where)
        parent = data[0].parent
        rest = []
        for bone in data:
            # float64 from every Blender: 5.x hands a mathutils matrix to numpy as float32 (4.x as Python floats)
            local = np.array(bone.matrix_local, dtype=np.float64)
            rest.append(local if bone.parent is None else
                        np.linalg.inv(np.array(bone.parent.matrix_local, dtype=np.float64)) @ local)
        pose = self.obj.pose.bones
        return ChainRest(parent.name if parent is not None else None, np.array(rest),
                         np.array([b.length for b in data]), tuple(pose[b].rotation_mode for b in bones))

    def warnings(self, chain_names: list[str], chains: dict[str, list[str]], where: str) -> list[str]:
        """What makes the result differ from what plays: constraints that override a chain bone's rotation."""
        out = []
        for chain in chain_names:
            for name in chains[chain]:
                pb = self.obj.pose.bones.get(name)
                for con in pb.constraints if pb is not None else ():
                    if not con.mute and con.influence > 0 and con.type not in _HARMLESS:
                        out.append(f"{where}: bone {name!r}: constraint {con.name!r} ({con.type}) overrides its "
                                   "rotation: the keys overlap writes there may not show")
        return out

    def rotation_value(self, bone: str) -> tuple[float, float, float, float]:
        """The pose bone's rotation values as set (what an unkeyed channel plays): quaternion w x y z; Euler x y z
        and 0; axis-angle angle x y z."""
        return _rotation_getter(self.obj.pose.bones[bone])()

    def keyed_rotation_components(self, bone: str) -> frozenset[int]:
        """The components of ``bone``'s rotation (the property of its rotation mode) an F-Curve of the action
        animates: only the others are read as set (``rotation_value``); a keyed one holds whatever Blender last
        evaluated (in a processed file, the result at the frame it was saved at)."""
        if bone not in self.obj.pose.bones:
            return frozenset()
        path = bone_data_path(bone, mode_channels(self.obj.pose.bones[bone].rotation_mode)[0])
        return frozenset(fc.array_index for fc in compat.action_fcurves(self.action, self.slot)
                         if fc.data_path == path)

    def evaluate(self, frames: np.ndarray, world_bones: list, chain_bones: list[str],
                 still: frozenset = frozenset(), more=None) -> RigSamples:
        """Blender's evaluation at each (fractional) frame: ``frame_set`` with a subframe, then read.

        ``world_bones``: what ``world`` has the world matrix of, each a bone of the armature, None (the armature
        object), or ``(object name, bone or None)``: another object of the scene (``check_bones``), its bone
        when it is an armature's, else the object itself; those are evaluated with the armature, as they play.

        ``still``: chain bones with no curves, whose local matrix is read once. ``more(samples) -> frames``, if
        given, is asked once after ``frames`` for further frames to evaluate in the same session; their rows
        follow (``RigSamples.frames`` lists every row's frame; ``jumps`` the steps of constant keys within
        ``frames``' span, for ``more`` to know where whole frames cannot tell). Blender evaluates only what the armature depends
        on (``_DependencyScene``), or the whole scene when that could differ. The scene's current frame and the
        armature's active action are put back afterwards.
        """
        scene = bpy.context.scene
        kept = (scene.frame_current, scene.frame_subframe)
        anim = self.obj.animation_data
        playing = (anim.action, compat.slot_identifier(compat.assigned_slot(anim))) if anim else None
        switch = playing != (self.action, compat.slot_identifier(self.slot))
        pose = self.obj.pose.bones
        still_basis = {i: np.array(pose[b].matrix_basis) for i, b in enumerate(chain_bones) if b in still}
        row = {pb.name: r for r, pb in enumerate(pose)}
        others = {w: tuple(b) for w, b in enumerate(world_bones) if isinstance(b, (tuple, list))}  # (JSON: lists)
        linked = [bpy.context.scene.objects[name] for name in dict.fromkeys(name for name, _ in others.values())]
        world_at = [w for w, b in enumerate(world_bones) if b is not None and w not in others]
        world_rows = [row[world_bones[w]] for w in world_at]
        moving_at = [i for i in range(len(chain_bones)) if i not in still_basis]
        moving_rows = [row[chain_bones[i]] for i in moving_at]
        read_world = _PoseMatrices("matrix", world_rows, list(row))  # each frame: these rows of the pose
        read_basis = _PoseMatrices("matrix_basis", moving_rows, list(row))

        def sample(at) -> RigSamples:
            object_world = np.empty((len(at), 4, 4))
            other_world = np.tile(np.eye(4), (len(at), len(world_bones), 1, 1))  # another object's, per entry
            local = np.tile(np.eye(4), (len(at), len(world_bones), 1, 1))  # armature space; None: the object
            basis = np.empty((len(at), len(chain_bones), 4, 4))
            for i, matrix in still_basis.items():
                basis[:, i] = matrix
            for e, frame in enumerate(at):
                whole = math.floor(frame)
                if scratch is None:
                    scene.frame_set(int(whole), subframe=float(frame - whole))
                    obj = self.obj
                else:
                    obj = scratch.frame_set(int(whole), float(frame - whole))
                pose = obj.pose.bones
                _read_matrix(obj, "matrix_world", object_world[e])
                if world_rows:
                    local[e, world_at] = read_world(pose)
                if moving_rows:
                    basis[e, moving_at] = read_basis(pose)
                for w, (name, bone) in others.items():  # as the armature's: the original, or the scratch's copy
                    other = bpy.data.objects[name] if scratch is None else scratch.evaluated(name)
                    other_world[e, w] = other.matrix_world
                    if bone is not None:
                        local[e, w] = other.pose.bones[bone].matrix
            world = object_world[:, None] @ local
            if others:
                at_others = list(others)
                world[:, at_others] = other_world[:, at_others] @ local[:, at_others]
            return RigSamples(world, basis, object_world, np.asarray(at, dtype=np.float64))

        if switch and linked:
            _refuse_retimed_strips(self.obj, self.action, linked)
        scratch, settled = None, False  # settled: the scene evaluated at its frame, as it will be saved
        _keep_walks(True)
        try:
            with held_signals():  # (an interruption in here lands once `scratch` is known, for the finally)
                if switch:  # (assigning makes Blender rebuild the rig's relations: only when it must)
                    compat.assign_action(self.obj, self.action, compat.slot_identifier(self.slot))
                why = next(filter(None, (_DependencyScene.unsuitable(o, scene) for o in [self.obj, *linked])), None)
                if why is None and not switch:
                    # The scene's own evaluation at its frame (what the file saves of it), before the scratch scene
                    # rather than after: the scratch scene's evaluations change nothing of the file's data, and its
                    # links make Blender rebuild the scene's relations at its next evaluation (~25 ms on rigify).
                    scene.frame_set(kept[0], subframe=kept[1])
                    settled = True
                scratch = _DependencyScene(self.obj, scene, linked) if why is None else None
            self.evaluation = {"way": "dependencies"} if scratch else {"way": "scene", "why": why}
            samples = sample(frames)
            samples.jumps = self._jumps(float(np.min(frames)), float(np.max(frames)), linked)
            extra = more(samples) if more is not None else ()
            if len(extra):
                samples = samples.joined(sample(extra))
            if scratch is not None:
                self.evaluation["ids"] = scratch.evaluated_ids()
        finally:
            with held_signals():  # all of it, whatever arrives meanwhile (delivered after)
                _keep_walks(False)
                if scratch is not None:
                    scratch.remove()
                if not switch:
                    pass
                elif playing is None:
                    self.obj.animation_data_clear()
                elif playing[0] is None:
                    anim.action = None
                else:
                    compat.assign_action(self.obj, *playing)
                if not settled:
                    scene.frame_set(kept[0], subframe=kept[1])  # the whole scene, as before: the file as it was
        return samples


    def _jumps(self, first: float, last: float, others=()) -> np.ndarray:
        """The frames within ``first .. last`` at which an F-Curve of the action the armature plays, or of the
        active action of an ID it or one of ``others`` (objects read with it) depends on (``_dependencies``),
        steps: a key with constant interpolation followed by a key of another value (which holds from its own
        frame on)."""
        sources = [compat.action_fcurves(self.action, self.slot)]
        idents = {i.as_pointer(): i for o in [self.obj, *others] for i in _dependencies(o)}
        for ident in [i for key, i in idents.items() if key != self.obj.as_pointer()]:
            anim = getattr(ident, "animation_data", None)
            if anim is not None and anim.action is not None:
                sources.append(compat.action_fcurves(anim.action, compat.assigned_slot(anim)))
        constant = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["CONSTANT"].value
        out = set()
        for fcurves in sources:
            for fc in fcurves:
                points = fc.keyframe_points
                count = len(points)
                if count < 2:
                    continue
                kinds = np.empty(count, dtype=np.int32)
                points.foreach_get("interpolation", kinds)  # (the enum as its items' values)
                if not (kinds[:-1] == constant).any():
                    continue  # (most curves: their keys need not be read)
                co = np.empty(2 * count, dtype=np.float64)
                points.foreach_get("co", co)
                frame, value = co[0::2], co[1::2]
                steps = (kinds[:-1] == constant) & (value[1:] != value[:-1])
                out.update(float(f) for f in frame[1:][steps] if first <= f <= last)
        return np.array(sorted(out), dtype=np.float64)


# What an evaluation in a scene of its own could get wrong, so the whole scene is evaluated instead: physics and
# simulations (they read the scene's caches, gravity and rigid body world), nodes (a simulation zone, the scene's
# camera), the solver constraints (the scene's clip and camera).
_SCENE_MODIFIERS = {"CLOTH", "SOFT_BODY", "COLLISION", "DYNAMIC_PAINT", "FLUID", "PARTICLE_SYSTEM",
                    "PARTICLE_INSTANCE", "EXPLODE", "OCEAN", "NODES", "SURFACE"}
_SCENE_CONSTRAINTS = {"CAMERA_SOLVER", "FOLLOW_TRACK", "OBJECT_SOLVER"}
# Scene settings an evaluation reads: time (frame mapping, frame rate for scene time), Simplify.
_TIME_SETTINGS = ("fps", "fps_base", "frame_map_old", "frame_map_new")


class _DependencyScene:
    """A scratch scene whose view layer links the armature alone (and ``others``: the objects a pass reads with
    it, another armature or an object a collider moves with), for ``BlenderRig.evaluate``.

    Its depsgraph holds the armature and what the armature depends on -- its parents, constraint targets and
    subtargets, driver variables' IDs, the geometry a Shrinkwrap or an Armature constraint reads -- each pulled
    in by Blender's own relations and evaluated as far as the armature needs it (a mesh a driver reads a property
    of is not deformed nor subdivided), and nothing else: a character's meshes, which depend on the armature, not
    it on them, stay out. The same evaluation code on the same inputs gives the same floats as the whole scene's;
    what it reads is the armature's evaluated copy in that depsgraph. ``unsuitable`` says when the scene
    itself is an input (then the whole scene is evaluated, as before). ``remove`` leaves no trace in the file:
    the scene is Blender's to delete with its embedded collection and view layer, and the armature's links
    are as they were.
    """

    def __init__(self, obj, scene, others=()):
        self.obj = obj
        self.scene = bpy.data.scenes.new(f"overlap dependencies of {obj.name}")
        try:
            for name in _TIME_SETTINGS:
                setattr(self.scene.render, name, getattr(scene.render, name))
            for prop in scene.render.bl_rna.properties:
                if "simplify" in prop.identifier and not prop.is_readonly:
                    setattr(self.scene.render, prop.identifier, getattr(scene.render, prop.identifier))
            self.scene.frame_start, self.scene.frame_end = scene.frame_start, scene.frame_end
            for linked in dict.fromkeys([obj, *others]):  # ``others``: objects read with it (other colliders')
                self.scene.collection.objects.link(linked)
            self.depsgraph = None
        except BaseException:
            self.remove()
            raise

    @staticmethod
    def unsuitable(obj, scene) -> str | None:
        """Why the armature's evaluation could differ in a scene of its own (None: it cannot)."""
        if len(bpy.app.handlers.frame_change_pre) or len(bpy.app.handlers.frame_change_post):
            return "frame change handlers are registered"
        if not obj.visible_get(view_layer=bpy.context.view_layer):
            return f"armature {obj.name!r} is not visible in view layer {bpy.context.view_layer.name!r}"
        for ident in _dependencies(obj):
            if isinstance(ident, bpy.types.Scene):
                return f"the armature depends on scene {ident.name!r}"
            if isinstance(ident, bpy.types.Object):
                if ident.rigid_body is not None or ident.rigid_body_constraint is not None:
                    return f"the armature depends on rigid body {ident.name!r}"
                kinds = {m.type for m in ident.modifiers} & _SCENE_MODIFIERS
                if kinds or len(getattr(ident, "particle_systems", ())):
                    return f"the armature depends on {ident.name!r}, which has {', '.join(sorted(kinds)) or 'particles'}"
                if _constraint_kinds(ident) & _SCENE_CONSTRAINTS:
                    return f"the armature depends on a motion-tracking constraint of {ident.name!r}"
            for fc in ident.animation_data.drivers if getattr(ident, "animation_data", None) else ():
                driver = fc.driver
                if driver.type == "SCRIPTED" and not driver.is_simple_expression:
                    return f"a driver of {ident.name!r} runs Python ({fc.data_path})"
                if any(v.type == "CONTEXT_PROP" for v in driver.variables):
                    return f"a driver of {ident.name!r} reads the context ({fc.data_path})"
        return None

    def frame_set(self, frame: int, subframe: float):
        """The armature's evaluated copy at ``frame + subframe``."""
        self.scene.frame_set(frame, subframe=subframe)
        if self.depsgraph is None:
            self.depsgraph = self.scene.view_layers[0].depsgraph
        return self.obj.evaluated_get(self.depsgraph)

    def evaluated(self, name: str):
        """The evaluated copy of the linked object ``name`` at the last ``frame_set``."""
        return bpy.data.objects[name].evaluated_get(self.depsgraph)

    def evaluated_ids(self) -> list[str]:
        """What the depsgraph holds ("Object:Rig", ...), for tests and reports."""
        return sorted(f"{type(i).__name__}:{i.name}" for i in self.depsgraph.ids) if self.depsgraph else []

    def remove(self) -> None:
        scene, self.scene, self.depsgraph = self.scene, None, None
        if scene is not None:
            bpy.data.scenes.remove(scene, do_unlink=True)


class _PoseMatrices:
    """``read(pose) -> (len(rows), 4, 4)``: a 4x4 matrix property ``prop`` ("matrix", "matrix_basis") of the pose
    bones at ``rows`` of a pose whose bones are ``names``, the floats Blender holds (float32, stored column-major,
    hence transposed). A few bones are read one by one, each property raw (``_read_matrix``); many, in one
    ``foreach_get`` of the whole pose: the same floats either way, whichever costs less."""

    def __init__(self, prop: str, rows: list[int], names: list[str]):
        self.prop, self.rows = prop, rows
        self.bones = [names[r] for r in rows] if len(rows) * _BONE_READS_PER_POSE_READ < len(names) else None
        self.buffer = np.empty((len(rows) if self.bones is not None else len(names), 4, 4), dtype=np.float32)

    def __call__(self, pose) -> np.ndarray:
        if self.bones is None:
            pose.foreach_get(self.prop, self.buffer.reshape(-1))
            return self.buffer[self.rows].transpose(0, 2, 1)
        for k, name in enumerate(self.bones):
            pose[name].path_resolve(self.prop, False).foreach_get(self.buffer[k].reshape(-1))
        return self.buffer.transpose(0, 2, 1)


# A whole-pose read costs about what 1/16 of its bones read one by one do: on rigify (706 bones), after a frame_set,
# 74-138 us (4.5, 5.2; "matrix", "matrix_basis") against ~18 us for the frame's first bone and ~1.3 us each after.
_BONE_READS_PER_POSE_READ = 16


def _read_matrix(struct, prop: str, out: np.ndarray) -> None:
    """``out`` (4x4) = ``struct``'s 4x4 float32 matrix property ``prop``, read raw (stored column-major, so
    transposed): the same floats as ``out[:] = struct.<prop>`` without building a mathutils Matrix (~30x dearer)."""
    values = np.empty(16, dtype=np.float32)
    struct.path_resolve(prop, False).foreach_get(values)
    out[...] = values.reshape(4, 4).T


def _a(word: str) -> str:
    return f"{'an' if word[:1] in 'aeiou' else 'a'} {word}"


def _constraint_kinds(obj) -> set[str]:
    kinds = {c.type for c in obj.constraints}
    if obj.pose is not None:
        kinds |= {c.type for pb in obj.pose.bones for c in pb.constraints}
    return kinds


_walks: dict[int, list] | None = None  # while ``BlenderRig.evaluate`` runs: ``_dependencies``' answers, by object


def _keep_walks(keep: bool) -> None:
    """Keep ``_dependencies``' answers from now (an evaluation asks twice of the same objects, ~5 ms a walk on
    rigify), or forget them (the file may change after)."""
    global _walks
    _walks = {} if keep else None


def _dependencies(obj) -> list:
    """``obj`` and the IDs its evaluation can read, transitively (a superset of Blender's own relations, for
    ``_DependencyScene.unsuitable``): parents, what constraints and modifiers point at, drivers' variables, an
    object's data and shape keys."""
    if _walks is not None and obj.as_pointer() in _walks:
        return _walks[obj.as_pointer()]
    seen, todo, out = set(), [obj], []
    while todo:
        ident = todo.pop()
        if ident is None or ident.as_pointer() in seen:
            continue
        seen.add(ident.as_pointer())
        out.append(ident)
        structs = []
        if isinstance(ident, bpy.types.Object):
            todo += [ident.parent, ident.data]
            structs += list(ident.constraints) + list(ident.modifiers)
            if ident.pose is not None:
                structs += [c for pb in ident.pose.bones for c in pb.constraints]
        data_keys = getattr(ident, "shape_keys", None)
        if isinstance(data_keys, bpy.types.ID):
            todo.append(data_keys)
        for struct in structs:
            todo += _pointed_ids(struct)
            for target in getattr(struct, "targets", ()):  # the Armature constraint's
                todo += _pointed_ids(target)
        anim = getattr(ident, "animation_data", None)
        for fc in anim.drivers if anim else ():
            todo += [t.id for v in fc.driver.variables for t in v.targets]
    if _walks is not None:
        _walks[obj.as_pointer()] = out
    return out


_POINTERS: dict[str, tuple[str, ...]] = {}  # RNA struct identifier -> its pointer properties (the same for every one)


def _pointed_ids(struct) -> list:
    rna = struct.bl_rna
    names = _POINTERS.get(rna.identifier)
    if names is None:
        names = _POINTERS[rna.identifier] = tuple(p.identifier for p in rna.properties
                                                  if p.type == "POINTER" and p.identifier != "rna_type")  # (no ID)
    values = (getattr(struct, name) for name in names)
    return [v for v in values if isinstance(v, bpy.types.ID)]


def _rotation_getter(pb):
    mode = pb.rotation_mode
    if mode == "QUATERNION":
        return lambda: tuple(pb.rotation_quaternion)
    if mode == "AXIS_ANGLE":
        return lambda: tuple(pb.rotation_axis_angle)
    return lambda: (*pb.rotation_euler, 0.0)
