"""Whether points are inside a mesh as Blender plays it, for the tests of colliders from the body (issue 24): the
reference overlap's own collision maths is checked against. Uses bpy, bmesh and mathutils; overlap does not.

Inside is told by the generalised winding number (the solid angle the surface subtends at the point, over 4 pi:
1 inside a closed surface, 0 outside), which the nearest face's normal cannot tell right everywhere on a mesh with
concave parts; the depth is the distance to the nearest point of the surface (``mathutils.bvhtree``).
"""

from __future__ import annotations

import bmesh
import numpy as np
from mathutils import Vector
from mathutils.bvhtree import BVHTree


def winding_numbers(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """The winding number of the triangles ``(T,3,3)`` (outward by their vertex order) about each of ``points
    (P,3)``: the sum of each triangle's signed solid angle (Van Oosterom and Strackee, 1983) over 4 pi."""
    a, b, c = (triangles[None, :, k] - points[:, None] for k in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))

    def dot(x, y):
        return np.einsum("pti,pti->pt", x, y)

    numerator = dot(a, np.cross(b, c))
    denominator = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb
    return 2.0 * np.arctan2(numerator, denominator).sum(axis=1) / (4.0 * np.pi)


def depths_inside(ob, depsgraph, points, leave_out=None) -> np.ndarray:
    """How deep (world units) each of the world-space ``points`` is inside mesh object ``ob`` as evaluated in
    ``depsgraph`` (its modifiers, the armature's pose), 0 where outside. ``leave_out``: a bool per vertex of the
    mesh; the faces using one are not part of the surface (a tail's own skin around its bones) and the holes they
    leave are closed with a face each, as if the body went on under them."""
    evaluated = ob.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    bm = bmesh.new()
    try:
        bm.from_mesh(mesh)
    finally:
        evaluated.to_mesh_clear()
    try:
        if leave_out is not None:
            bmesh.ops.delete(bm, geom=[f for f in bm.faces if any(leave_out[v.index] for v in f.verts)],
                             context="FACES_ONLY")
            bmesh.ops.holes_fill(bm, edges=[e for e in bm.edges if e.is_boundary], sides=0)
        bmesh.ops.triangulate(bm, faces=bm.faces[:])
        bm.transform(ob.matrix_world)  # world space: the depths are world distances
        triangles = np.array([[v.co[:] for v in f.verts] for f in bm.faces], dtype=np.float64).reshape(-1, 3, 3)
        tree = BVHTree.FromBMesh(bm)
    finally:
        bm.free()
    points = [Vector(p) for p in points]
    inside = winding_numbers(np.array([p[:] for p in points], dtype=np.float64).reshape(-1, 3), triangles) > 0.5
    return np.array([tree.find_nearest(p)[3] if is_in else 0.0 for p, is_in in zip(points, inside)])


def dominant_bone_vertices(ob, bones) -> np.ndarray:
    """A bool per vertex of mesh object ``ob``: its largest vertex-group weight is one of ``bones``' groups."""
    names = {g.index: g.name for g in ob.vertex_groups}
    out = np.zeros(len(ob.data.vertices), dtype=bool)
    for v in ob.data.vertices:
        if len(v.groups):
            out[v.index] = names.get(max(v.groups, key=lambda g: g.weight).group) in set(bones)
    return out
