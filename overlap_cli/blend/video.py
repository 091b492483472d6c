"""The animated preview: Workbench renders of an armature's shot, before and after overlap side by side, as an MP4
written by Blender's own FFmpeg output.

Each phase (after, then before: ``blend/preview.py`` restores the originals in between) renders every sampled
frame to a PNG with the frame number and the phase burnt in (Blender's render stamp), from the file's camera when one is named, else from
one orthographic camera framed on the character's bones and meshes over the whole shot, looking across the way it
travels. A chain's bones are drawn
as temporary octahedral bone meshes deformed by the armature (orange), seen through the meshes the armature deforms
(X-ray); a rig with no such mesh gets its other deforming bones (or all, when none deforms) drawn the same way
(grey). Then a scratch scene's sequencer puts the two sequences side by side
and renders the movie. Everything temporary (camera, bone meshes, their materials, the scratch scene, the PNGs) is
removed afterwards; the render settings of the file's scene are changed, so, as for the trails, this runs only on a
file that is never saved afterwards.
"""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np

from ..errors import InputError, suggest
from ..files import commit, temp_path_for
from ..stdio import captured_blender_output
from . import compat
from .rig import BlenderRig
from .skin import skinned_meshes

CHAIN_COLOUR = (1.0, 0.45, 0.05, 1.0)
BODY_COLOUR = (0.55, 0.55, 0.6, 1.0)


@dataclass(frozen=True)
class Framing:
    """An orthographic view: the camera's world location, its Euler rotation (radians) and ortho scale (Blender
    units across the wider side of the picture)."""

    location: tuple[float, float, float]
    rotation: tuple[float, float, float]
    ortho_scale: float


def framing(obj, action, slot, frames: np.ndarray, aspect: float) -> Framing:
    """A camera seeing every bone of ``obj`` playing ``action`` at each of ``frames``, from the side when the rig
    travels more along world Y than X (a camera on +X), else from the front (a camera on -Y); ``aspect`` is the
    picture's width over its height."""
    bones = [b.name for b in obj.data.bones]
    world = BlenderRig(obj, action, slot).evaluate(frames, bones, []).world
    lengths = np.array([b.length for b in obj.data.bones])
    heads = world[:, :, :3, 3]
    tails = (world @ np.stack([np.zeros_like(lengths), lengths, np.zeros_like(lengths), np.ones_like(lengths)],
                              axis=1)[None, :, :, None])[..., :3, 0]
    points = np.concatenate([np.concatenate([heads, tails], axis=1).reshape(-1, 3),
                             _mesh_corners(obj, action, slot, frames)])
    low, high = points.min(axis=0), points.max(axis=0)
    centre, extent = (low + high) / 2, np.maximum(high - low, 1e-3)
    side = extent[1] >= extent[0]
    across, up = (extent[1] if side else extent[0]), extent[2]
    # Blender's ortho scale spans the wider side of the picture
    scale = 1.1 * (max(across, up * aspect) if aspect >= 1 else max(across / aspect, up))
    distance = 2.0 * float(np.max(extent)) + 1.0
    if side:
        return Framing((centre[0] + distance, centre[1], centre[2]), (math.pi / 2, 0.0, math.pi / 2), scale)
    return Framing((centre[0], centre[1] - distance, centre[2]), (math.pi / 2, 0.0, 0.0), scale)


def _mesh_corners(obj, action, slot, frames: np.ndarray, samples: int = 5) -> np.ndarray:
    """(n, 3) world corners of the bounding boxes of the meshes ``obj`` deforms, as played at up to ``samples``
    of ``frames`` (the mesh reaches past the bones: a tail's fur, a hand's fingers)."""
    meshes = skinned_meshes(obj)
    if not meshes:
        return np.zeros((0, 3))
    scene = bpy.context.scene
    kept = scene.frame_current
    anim = obj.animation_data
    playing = (anim.action, compat.slot_identifier(compat.assigned_slot(anim))) if anim else None
    compat.assign_action(obj, action, compat.slot_identifier(slot))
    corners = []
    try:
        for frame in frames[np.linspace(0, len(frames) - 1, min(samples, len(frames))).round().astype(int)]:
            scene.frame_set(int(frame))
            graph = bpy.context.evaluated_depsgraph_get()
            for ob in meshes:
                evaluated = ob.evaluated_get(graph)
                matrix = np.array(evaluated.matrix_world, dtype=np.float64)
                box = np.array([tuple(c) for c in evaluated.bound_box], dtype=np.float64)
                corners.append((np.c_[box, np.ones(len(box))] @ matrix.T)[:, :3])
    finally:
        if playing is not None and playing[0] is not None:
            compat.assign_action(obj, *playing)
        scene.frame_set(kept)
    return np.concatenate(corners)


def deforms_meshes(obj) -> bool:
    """Some mesh of the file is deformed by ``obj`` (an Armature modifier on it)."""
    return bool(skinned_meshes(obj))


class _Temporary:
    """The IDs a render adds, removed in ``remove`` (objects first, then their data)."""

    def __init__(self):
        self.objects, self.data = [], []

    def remove(self) -> None:
        for ob in self.objects:
            bpy.data.objects.remove(ob)
        for block in self.data:
            collection = bpy.data.meshes if isinstance(block, bpy.types.Mesh) else (
                bpy.data.cameras if isinstance(block, bpy.types.Camera) else bpy.data.materials)
            collection.remove(block)
        self.objects, self.data = [], []


def _bone_mesh(obj, bones: list[str], colour, temp: _Temporary, scene) -> None:
    """One octahedron per bone of ``bones`` (rest pose, armature space), weighted to its bone and deformed by
    ``obj`` (an Armature modifier), parented to it so the object's own motion carries it too."""
    verts, faces, groups = [], [], []
    for name in bones:
        bone = obj.data.bones[name]
        m = np.array(bone.matrix_local, dtype=np.float64)
        length = bone.length
        w = 0.1 * length
        local = [(0, 0, 0), (0, length, 0), (w, w, 0), (0, w, w), (-w, w, 0), (0, w, -w)]
        start = len(verts)
        verts += [tuple((m @ np.array([*p, 1.0]))[:3]) for p in local]
        ring = [2, 3, 4, 5]
        for a, b in zip(ring, ring[1:] + ring[:1]):
            faces += [(start, start + a, start + b), (start + 1, start + b, start + a)]
        groups.append((name, list(range(start, start + 6))))
    mesh = bpy.data.meshes.new("overlap_preview_bones")
    temp.data.append(mesh)
    mesh.from_pydata(verts, [], faces)
    material = bpy.data.materials.new("overlap_preview_bones")
    temp.data.append(material)
    material.diffuse_color = colour
    mesh.materials.append(material)
    ob = bpy.data.objects.new("overlap_preview_bones", mesh)
    temp.objects.append(ob)
    scene.collection.objects.link(ob)
    for name, indices in groups:
        ob.vertex_groups.new(name=name).add(indices, 1.0, "REPLACE")
    ob.parent = obj
    ob.matrix_parent_inverse.identity()
    ob.matrix_basis.identity()
    modifier = ob.modifiers.new("overlap_preview", "ARMATURE")
    modifier.object = obj


def _stamp(render, note: str) -> None:
    """Burn the frame number and ``note`` into each picture, nothing else."""
    render.use_stamp = True
    for name in dir(render):
        if name.startswith("use_stamp_") and name not in ("use_stamp_frame", "use_stamp_note", "use_stamp_labels"):
            try:
                setattr(render, name, False)
            except (AttributeError, TypeError):
                pass
    render.use_stamp_frame = True
    render.use_stamp_note = True
    render.stamp_note_text = note
    render.stamp_font_size = max(12, render.resolution_y // 18)


def find_camera(name: str, where: str):
    """The camera object ``name`` of the open file; InputError naming the cameras there are."""
    ob = bpy.data.objects.get(name)
    if ob is None or ob.type != "CAMERA":
        cameras = [o.name for o in bpy.data.objects if o.type == "CAMERA"]
        raise InputError(f"no camera {name!r} in the file{suggest(name, cameras)} (cameras: "
                         f"{', '.join(map(repr, cameras)) or 'none'})", where=where)
    return ob


def render_phase(obj, action, slot, chain_bones: list[str], frames: np.ndarray, folder: Path, note: str,
                 size: tuple[int, int], view: Framing | None, camera=None) -> list[Path]:
    """Render ``obj`` playing ``action`` at each of ``frames`` (whole frames) into ``folder`` as
    ``<note>_<i>.png`` (Workbench, ``size`` pixels) from ``camera`` (a camera object of the file) or else from
    ``view``; returns their paths in order."""
    scene = bpy.context.scene
    anim = obj.animation_data
    playing = (anim.action, compat.slot_identifier(compat.assigned_slot(anim))) if anim else None
    compat.assign_action(obj, action, compat.slot_identifier(slot))
    temp = _Temporary()
    try:
        if camera is None:
            camera_data = bpy.data.cameras.new("overlap_preview")
            temp.data.append(camera_data)
            camera_data.type = "ORTHO"
            camera_data.ortho_scale = view.ortho_scale
            camera_data.clip_end = 10 * (view.ortho_scale + max(abs(c) for c in view.location)) + 100
            camera = bpy.data.objects.new("overlap_preview_camera", camera_data)
            temp.objects.append(camera)
            scene.collection.objects.link(camera)
            camera.location, camera.rotation_euler = view.location, view.rotation
        scene.camera = camera
        _bone_mesh(obj, chain_bones, CHAIN_COLOUR, temp, scene)
        if not deforms_meshes(obj):  # the skeleton: its deforming bones (a rig's mechanism bones are clutter)
            others = [b for b in obj.data.bones if b.name not in set(chain_bones)]
            rest = [b.name for b in others if b.use_deform] or [b.name for b in others]
            if rest:
                _bone_mesh(obj, rest, BODY_COLOUR, temp, scene)
        render = scene.render
        render.engine = "BLENDER_WORKBENCH"
        render.resolution_x, render.resolution_y = size
        render.resolution_percentage = 100
        render.use_sequencer = render.use_compositing = False
        if hasattr(render.image_settings, "media_type"):  # Blender >= 5.0: still images vs video
            render.image_settings.media_type = "IMAGE"
        render.image_settings.file_format = "PNG"
        render.image_settings.color_mode = "RGB"
        shading = scene.display.shading
        shading.light, shading.color_type = "FLAT", "MATERIAL"
        shading.show_object_outline = True
        shading.show_xray = deforms_meshes(obj)  # the chain's bones seen through the character's meshes
        shading.xray_alpha = 0.6
        _stamp(render, note)
        paths = []
        for i, frame in enumerate(frames):
            scene.frame_set(int(frame))
            path = folder / f"{note}_{i:05d}.png"
            render.filepath = str(path)
            with captured_blender_output():  # (its "Saved: ..." lines would reach stdout)
                bpy.ops.render.render(write_still=True)
            paths.append(path)
        return paths
    finally:
        temp.remove()
        if playing is not None and playing[0] is not None:
            compat.assign_action(obj, *playing)


def side_by_side(left: list[Path], right: list[Path], size: tuple[int, int], fps: float, target: Path) -> Path:
    """An H.264 MP4 at ``target`` (atomically) of ``left`` and ``right`` (PNG sequences of ``size`` pixels, one
    movie frame each) side by side, at ``fps`` frames per second: a scratch scene's sequencer, rendered."""
    width, height = size
    scratch = bpy.data.scenes.new("overlap_preview_movie")
    try:
        editor = scratch.sequence_editor_create()
        strips = editor.strips if hasattr(editor, "strips") else editor.sequences  # (4.4 renamed it)
        for channel, (paths, shift) in enumerate(((left, -width / 2), (right, width / 2)), start=1):
            strip = strips.new_image(f"side{channel}", str(paths[0]), channel, 1, fit_method="ORIGINAL")
            for path in paths[1:]:
                strip.elements.append(path.name)
            strip.transform.offset_x = shift
        render = scratch.render
        render.resolution_x, render.resolution_y = 2 * width, height
        render.resolution_percentage = 100
        whole = max(1, round(fps))
        render.fps, render.fps_base = whole, whole / fps
        scratch.frame_start, scratch.frame_end = 1, len(left)
        render.use_sequencer = True
        if hasattr(render.image_settings, "media_type"):
            render.image_settings.media_type = "VIDEO"
        render.image_settings.file_format = "FFMPEG"
        render.ffmpeg.format = "MPEG4"
        render.ffmpeg.codec = "H264"
        render.ffmpeg.constant_rate_factor = "MEDIUM"
        temp = temp_path_for(target, ".mp4")
        render.filepath = str(temp)
        render.use_file_extension = False
        written = Path(bpy.path.abspath(render.frame_path(frame=1)))
        with captured_blender_output():
            bpy.ops.render.render(animation=True, scene=scratch.name)
        try:
            commit(written, target)
        finally:
            written.unlink(missing_ok=True)
        return target
    finally:
        bpy.data.scenes.remove(scratch)


def scratch_folder(target: Path) -> Path:
    """A new empty folder beside ``target`` for its frames (remove it with ``shutil.rmtree``)."""
    folder = temp_path_for(target, ".frames")
    shutil.rmtree(folder, ignore_errors=True)
    os.makedirs(folder)
    return folder
