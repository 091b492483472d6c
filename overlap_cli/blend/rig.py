"""The armature as Blender evaluates it, for world-space passes: rest data, and poses at any (sub)frame."""

from __future__ import annotations

import math
from dataclasses import dataclass

import bpy
import numpy as np

from ..errors import InputError, suggest
from ..passes.dynamics import ChainRest
from . import compat

# Constraints that leave a bone's own rotation alone (they move or limit something else).
_HARMLESS = {"LIMIT_LOCATION", "COPY_LOCATION", "LIMIT_DISTANCE", "LIMIT_SCALE", "COPY_SCALE", "MAINTAIN_VOLUME"}


@dataclass
class RigSamples:
    """``world[e, w]``: world matrix (4x4) of ``world_bones[w]`` at eval frame ``e`` (None: the armature object);
    ``basis[e, b]``: the animated local matrix of chain bone ``b``; ``obj[e]``: the armature object's world
    matrix."""

    world: np.ndarray
    basis: np.ndarray
    obj: np.ndarray | None = None


class BlenderRig:
    """``ctx.rig`` for the pipeline: answers from the armature object ``obj`` in the open file, playing
    ``action`` (its ``slot``) while it evaluates, whichever action the file has active."""

    def __init__(self, obj, action, slot=None):
        self.obj = obj
        self.action, self.slot = action, slot
        self.metres_per_unit = bpy.context.scene.unit_settings.scale_length or 1.0  # Scene > Units > Unit Scale

    def _bone(self, name: str, where: str):
        bone = self.obj.data.bones.get(name)
        if bone is None:
            raise InputError(f"no bone {name!r} in armature {self.obj.name!r}"
                             f"{suggest(name, [b.name for b in self.obj.data.bones])}", where=where)
        return bone

    def check_bones(self, names: list[str], where: str) -> None:
        for name in names:
            self._bone(name, where)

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

    def evaluate(self, frames: np.ndarray, world_bones: list[str | None], chain_bones: list[str],
                 still: frozenset = frozenset()) -> RigSamples:
        """Blender's evaluation at each (fractional) frame: ``scene.frame_set`` with a subframe, then read.

        ``still``: chain bones with no curves, whose local matrix is read once. The
        scene's current frame and the armature's active action are put back afterwards.
        """
        scene = bpy.context.scene
        kept = (scene.frame_current, scene.frame_subframe)
        anim = self.obj.animation_data
        playing = (anim.action, compat.slot_identifier(compat.assigned_slot(anim))) if anim else None
        switch = playing != (self.action, compat.slot_identifier(self.slot))
        if switch:  # (assigning makes Blender rebuild the rig's relations: only when it must)
            compat.assign_action(self.obj, self.action, compat.slot_identifier(self.slot))
        pose = self.obj.pose.bones
        world_pb = [(w, pose[b]) for w, b in enumerate(world_bones) if b is not None]
        moving = [(i, pose[b]) for i, b in enumerate(chain_bones) if b not in still]
        object_world = np.empty((len(frames), 4, 4))
        local = np.tile(np.eye(4), (len(frames), len(world_bones), 1, 1))  # armature space; None: the object
        basis = np.empty((len(frames), len(chain_bones), 4, 4))
        for i, b in enumerate(chain_bones):
            if b in still:
                basis[:, i] = np.array(pose[b].matrix_basis)
        try:
            for e, frame in enumerate(frames):
                whole = math.floor(frame)
                scene.frame_set(int(whole), subframe=float(frame - whole))
                object_world[e] = self.obj.matrix_world
                for w, pb in world_pb:
                    local[e, w] = pb.matrix
                for i, pb in moving:
                    basis[e, i] = pb.matrix_basis
        finally:
            if not switch:
                pass
            elif playing is None:
                self.obj.animation_data_clear()
            elif playing[0] is None:
                anim.action = None
            else:
                compat.assign_action(self.obj, *playing)
            scene.frame_set(kept[0], subframe=kept[1])
        return RigSamples(object_world[:, None] @ local, basis, object_world)


def _rotation_getter(pb):
    mode = pb.rotation_mode
    if mode == "QUATERNION":
        return lambda: tuple(pb.rotation_quaternion)
    if mode == "AXIS_ANGLE":
        return lambda: tuple(pb.rotation_axis_angle)
    return lambda: (*pb.rotation_euler, 0.0)
