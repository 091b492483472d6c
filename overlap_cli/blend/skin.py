"""The body skinned to an armature, as ``collider_fit`` fits colliders to it: which meshes an armature deforms,
their vertices at rest in the armature's space, and each deform bone's share of each vertex.

Positions come in one ``foreach_get`` per mesh; the weights, which Blender's Python API gives only vertex by
vertex, in one pass over bmesh's deform layer. Measured for ``bone_vertices`` on a 100k-vertex mesh of 4 groups a
vertex, rest evaluation included: 0.6 s on Blender 4.5, 0.75-0.97 s on 5.2 (0.83 s and 1.27 s reading the
vertices' ``groups`` instead).
"""

from __future__ import annotations

from dataclasses import dataclass

import bmesh
import bpy
import numpy as np


@dataclass
class BoneVertices:
    """The vertices of the armature's meshes a deform bone moves: ``points (N,3)`` at rest in the armature's
    space (its units), ``weights (N,)`` the bone's share of each (its weight over the vertex's deform bones'
    total, as the Armature modifier normalises them)."""

    points: np.ndarray
    weights: np.ndarray


def skinned_meshes(armature) -> list:
    """The mesh objects of the open file that an Armature modifier deforms by ``armature``, by name."""
    return sorted((ob for ob in bpy.data.objects if ob.type == "MESH"
                   and any(m.type == "ARMATURE" and m.object == armature for m in ob.modifiers)),
                  key=lambda ob: ob.name)


def deform_bones(armature) -> list[str]:
    """The armature's bones that deform (Bone > Deform), in the armature's order."""
    return [b.name for b in armature.data.bones if b.use_deform]


def rest_frames(armature, bones) -> dict[str, tuple[np.ndarray, float]]:
    """Each of ``bones``' rest matrix in the armature's space (``Bone.matrix_local``, 4x4: its axes and head) and
    its rest length (the tail is that far along its Y axis)."""
    out = {}
    for name in bones:
        bone = armature.data.bones[name]
        out[name] = (np.array(bone.matrix_local, dtype=np.float64), float(bone.length))
    return out


def _rest_positions(mesh_obj, armature) -> np.ndarray:
    """``mesh_obj``'s vertices at rest in ``armature``'s space: the evaluated mesh with the armature in its rest
    position (the modifiers before and after the Armature one applied) when it keeps the vertices one for one,
    the mesh as modelled otherwise (a modifier that adds vertices: the weights are the original vertices')."""
    mesh = mesh_obj.data
    count = len(mesh.vertices)
    co = np.empty(count * 3, dtype=np.float64)
    mesh.vertices.foreach_get("co", co)
    data = armature.data
    previous = data.pose_position
    try:
        data.pose_position = "REST"
        bpy.context.view_layer.update()
        evaluated = mesh_obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
        shown = evaluated.to_mesh()
        try:
            if len(shown.vertices) == count:
                shown.vertices.foreach_get("co", co)
        finally:
            evaluated.to_mesh_clear()
    except (AttributeError, RuntimeError):  # linked armature data cannot be set to rest: the mesh as modelled
        pass
    finally:
        if data.pose_position != previous:
            data.pose_position = previous
            bpy.context.view_layer.update()
    to_armature = np.array(armature.matrix_world.inverted() @ mesh_obj.matrix_world, dtype=np.float64)
    co = co.reshape(-1, 3)
    return co @ to_armature[:3, :3].T + to_armature[:3, 3]


def _weights(mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (vertex index, vertex group index, weight) of ``mesh``, as three arrays: read through bmesh's deform
    layer, twice as fast as the vertices' ``groups`` (no per-item RNA access)."""
    bm = bmesh.new()
    try:
        bm.from_mesh(mesh)
        layer = bm.verts.layers.deform.active
        if layer is None:
            empty = np.zeros(0)
            return empty.astype(np.int64), empty.astype(np.int64), empty
        counts = np.fromiter((len(v[layer]) for v in bm.verts), dtype=np.int64, count=len(bm.verts))
        pairs = np.fromiter((x for v in bm.verts for item in v[layer].items() for x in item), dtype=np.float64,
                            count=2 * int(counts.sum())).reshape(-1, 2)
    finally:
        bm.free()
    return np.repeat(np.arange(len(counts)), counts), pairs[:, 0].astype(np.int64), pairs[:, 1]


def bone_vertices(armature, bones) -> tuple[dict[str, BoneVertices], list[str]]:
    """``BoneVertices`` of each of ``bones`` (those with no vertex are left out) over every mesh the armature
    deforms (``skinned_meshes``), and those meshes' names. A vertex's shares are over the armature's deform
    bones only (a vertex group of no deform bone, a mask's, does not count)."""
    wanted, deform = set(bones), set(deform_bones(armature))
    parts: dict[str, list] = {name: [] for name in bones}
    meshes = skinned_meshes(armature)
    for ob in meshes:
        names = {g.index: g.name for g in ob.vertex_groups if g.name in deform}
        if not wanted.intersection(names.values()):
            continue
        vertex, group, weight = _weights(ob.data)
        deforming = np.isin(group, list(names))
        vertex, group, weight = vertex[deforming], group[deforming], weight[deforming]
        total = np.zeros(len(ob.data.vertices))
        np.add.at(total, vertex, weight)
        share = np.divide(weight, total[vertex], out=np.zeros_like(weight), where=total[vertex] > 0)
        points = _rest_positions(ob, armature)
        for index, name in names.items():
            if name in wanted:
                rows = group == index
                parts[name].append((points[vertex[rows]], share[rows]))
    out = {name: BoneVertices(np.concatenate([p for p, _w in got]), np.concatenate([w for _p, w in got]))
           for name, got in parts.items() if got}
    return out, [ob.name for ob in meshes]
