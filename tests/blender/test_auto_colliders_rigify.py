"""Colliders from the body on a production rig (issue 24 item 2), with real bpy: rigify's human rig
(``rigify_blend``) given a skinned body, a tail and a skirt, its torso swaying and twisting fast; with
``colliders: {body: auto}`` no tail or skirt joint ends inside the body mesh at any played frame (checked against
the evaluated mesh, ``inside_mesh``), where without colliders they go into it.

The body: one mesh of a few primitives (a torso cylinder round the spine, a ball for the head, a cylinder round
each leg), every vertex weighted 1 to the nearest (distance to the rest segment) of its part's deform bones (the
lower spine's, the neck's and head's, a leg's), deformed by an Armature modifier. The tail (4 bones) hangs from
the back of the pelvis, the skirt (6 chains of 3 bones) from a ring round the hips, all parented to ``DEF-spine``
and not deforming. The action
'Swing' keys only the ``torso`` control: from 0.15 m to one side and 35 degrees of twist to the other in 6 frames
(a quarter second at 24 fps: over 1 m/s at the hips), the feet held by their IK controls, so the legs bend through
the skirt. Gravity pulls forward and down (the tail onto the back of the legs, the skirt's back into them)."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest
import yaml

bpy = pytest.importorskip("bpy")
import bmesh  # noqa: E402
import scenes  # noqa: E402
from helpers import run_overlap  # noqa: E402
from inside_mesh import depths_inside  # noqa: E402
from mathutils import Matrix, Vector  # noqa: E402
from mathutils.geometry import intersect_point_line  # noqa: E402

from overlap_cli.blend import compat  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402

pytestmark = pytest.mark.slow

SPINE = [f"DEF-spine{s}" for s in ("", ".001", ".002", ".003", ".004", ".005", ".006")]
BODY_BONES = SPINE + [f"DEF-{part}.{side}{s}" for side in "LR" for part in ("thigh", "shin") for s in ("", ".001")]
TAIL = [f"tail.{i:03d}" for i in range(4)]
SKIRT = {f"skirt.{k}": [f"skirt.{k}.{i:03d}" for i in range(3)] for k in range(6)}
FRAMES = range(1, 26)


def _tube(bm, radius, low, high, sides=16, step=0.05):
    """A closed cylinder of ``radius`` from ``low`` to ``high`` (points on one vertical) into ``bm``: rings every
    ``step`` or less, so a bone along part of it gets its own vertices. Returns its vertices."""
    rings = max(2, math.ceil((high[2] - low[2]) / step) + 1)
    loops = []
    for z in np.linspace(low[2], high[2], rings):
        loops.append([bm.verts.new((low[0] + radius * math.cos(2 * math.pi * k / sides),
                                    low[1] + radius * math.sin(2 * math.pi * k / sides), z)) for k in range(sides)])
    for a, b in zip(loops, loops[1:]):
        for k in range(sides):
            bm.faces.new((a[k], a[(k + 1) % sides], b[(k + 1) % sides], b[k]))
    bm.faces.new(list(reversed(loops[0])))
    bm.faces.new(loops[-1])
    return [v for loop in loops for v in loop]


def _weigh_to_nearest(verts, layer, groups, rig, bones):
    """Weight each of the bmesh ``verts`` 1 (deform ``layer``) to the nearest of ``bones`` (distance to its rest
    segment); ``groups`` maps a bone to its vertex group's index."""
    def distance(p, bone):
        head, tail = rig.data.bones[bone].head_local, rig.data.bones[bone].tail_local
        foot, t = intersect_point_line(p, head, tail)
        return (p - (head if t < 0 else tail if t > 1 else foot)).length

    for v in verts:
        v[layer][groups[min(bones, key=lambda b: distance(v.co, b))]] = 1.0


def _add_chain(rig, names, start, direction, length):
    """Bones ``names`` from ``start`` along ``direction`` (each ``length``), connected, the first parented to
    DEF-spine; not deforming."""
    bones = rig.data.edit_bones
    parent, head = bones["DEF-spine"], Vector(start)
    step = Vector(direction).normalized() * length
    for i, name in enumerate(names):
        eb = bones.new(name)
        eb.head, eb.tail = head, head + step
        eb.parent, eb.use_connect, eb.use_deform = parent, i > 0, False
        parent, head = eb, head + step


def build_character(source, path):
    """``source`` (the rigify rig) with the body, tail, skirt and action 'Swing' of the module docstring, saved to
    ``path``."""
    bpy.ops.wm.open_mainfile(filepath=str(source), load_ui=False)
    rig = bpy.data.objects["Rig"]
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    _add_chain(rig, TAIL, (0.0, 0.19, 1.02), (0.0, 0.6, -0.8), 0.12)  # behind the pelvis, back and down
    for k, names in enumerate(SKIRT.values()):
        a = 2 * math.pi * (k + 0.5) / len(SKIRT)  # (none straight behind: the tail is there)
        out = Vector((math.cos(a), math.sin(a), 0.0))
        _add_chain(rig, names, 0.2 * out + Vector((0.0, 0.02, 1.02)), 0.3 * out + Vector((0, 0, -1)), 0.1)
    bpy.ops.object.mode_set(mode="OBJECT")
    for name in TAIL + [b for names in SKIRT.values() for b in names]:
        rig.pose.bones[name].rotation_mode = "QUATERNION"

    mesh = bpy.data.meshes.new("Body")
    body = bpy.data.objects.new("Body", mesh)
    bpy.context.scene.collection.objects.link(body)
    groups = {b: body.vertex_groups.new(name=b).index for b in BODY_BONES}
    bm = bmesh.new()
    layer = bm.verts.layers.deform.verify()
    _weigh_to_nearest(_tube(bm, 0.14, (0.0, 0.02, 0.95), (0.0, 0.02, 1.64)), layer, groups, rig, SPINE[:5])
    head = bmesh.ops.create_uvsphere(bm, u_segments=16, v_segments=10, radius=0.11,
                                     matrix=Matrix.Translation((0.0, -0.02, 1.86)))["verts"]
    _weigh_to_nearest(head, layer, groups, rig, SPINE[4:])
    for x, side in ((0.1, "L"), (-0.1, "R")):
        leg = [b for b in BODY_BONES if b.endswith((f".{side}", f".{side}.001"))]
        _weigh_to_nearest(_tube(bm, 0.065, (x, 0.0, 0.08), (x, 0.0, 0.98)), layer, groups, rig, leg)
    bmesh.ops.recalc_face_normals(bm, faces=bm.faces)
    bm.to_mesh(mesh)
    bm.free()
    body.modifiers.new("Armature", "ARMATURE").object = rig

    twist = [0.0, 35.0, -35.0, 35.0, 0.0]
    times = [1.0, 7.0, 13.0, 19.0, 25.0]
    action = scenes.key_channels(rig, "Swing", [
        ("torso", "location", 0, times, [0.0, 0.15, -0.15, 0.15, 0.0]),
        ("torso", "rotation_quaternion", 0, times, [math.cos(math.radians(t) / 2) for t in twist]),
        ("torso", "rotation_quaternion", 3, times, [math.sin(math.radians(t) / 2) for t in twist])])
    compat.assign_action(rig, action)
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = FRAMES[0], FRAMES[-1]
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def _config(folder, name, colliders):
    chains = {"tail": TAIL} | SKIRT
    text = {"version": 1, "input": "character.blend", "output": f"{name}.blend", "report": f"{name}.json",
            "armature": "Rig", "action": "Swing", "chains": chains,
            "pipeline": [{"pass": "dynamics", "stiffness": 0.4, "drag": 0.2, "gravity": 2.0,
                          "gravity_dir": [0, -0.5, -1], "hit_radius": 0.015,
                          "collision": "swept", "colliders": list(colliders)}]}
    if colliders:
        text["colliders"] = colliders
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(text, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def character_runs(rigify_blend, tmp_path_factory):
    """The character applied with ``colliders: {body: auto}`` and with no colliders."""
    folder = tmp_path_factory.mktemp("rigify_auto_colliders")
    build_character(rigify_blend, folder / "character.blend")
    out = {}
    for name, colliders in (("auto", {"body": "auto"}), ("none", {})):
        done = run_overlap("apply", _config(folder, name, colliders), cwd=folder)
        assert done.returncode == 0, done.stderr
        out[name] = folder / f"{name}.blend"
    return folder, out


def deepest_inside(path) -> dict[str, float]:
    """Blender plays ``path``: per chain (the tail, the skirt's chains together), the deepest (m) one of its joints
    (each bone's tail) is inside the body mesh at any frame of FRAMES."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene, rig, body = bpy.context.scene, bpy.data.objects["Rig"], bpy.data.objects["Body"]
    groups = {"tail": TAIL, "skirt": [b for names in SKIRT.values() for b in names]}
    deepest = dict.fromkeys(groups, 0.0)
    for frame in FRAMES:
        scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for name, bones in groups.items():
            joints = [rig.matrix_world @ rig.pose.bones[b].tail for b in bones]
            deepest[name] = max(deepest[name], float(depths_inside(body, depsgraph, joints).max()))
    return deepest


def test_the_tail_and_skirt_stay_out_of_the_body_with_auto_colliders_and_go_in_without(character_runs):
    folder, out = character_runs
    without = deepest_inside(out["none"])
    assert without["tail"] > 0.01 and without["skirt"] > 0.01, without  # the test can fail
    within = deepest_inside(out["auto"])
    assert within["tail"] < 1e-4 and within["skirt"] < 1e-4, within
    fitted = json.loads((folder / "auto.json").read_text())["colliders_fitted"][0]
    assert fitted["meshes"] == ["Body"]
    # the arms', face's, ... bones have no vertices; the neck's short DEF-spine.004 none nearer than another bone
    assert {c["bone"] for c in fitted["colliders"]} == set(BODY_BONES) - {"DEF-spine.004"}
    assert fitted["thinned"] == []  # the tail and skirt hang clear of the body at rest
    legs = [c for c in fitted["colliders"] if "thigh" in c["bone"] or "shin" in c["bone"]]
    # rigify's leg bones lean a little off the upright tubes: each capsule runs along its tube, of its radius
    assert all(c["axis"] == "vertices" and c["radius"] == pytest.approx(0.065, abs=1e-6) for c in legs)


def test_overlap_colliders_on_the_rigify_character_writes_the_capsules_both_ends_as_a_config_reads_them(
        character_runs, tmp_path):
    folder, _ = character_runs
    shutil.copy(folder / "character.blend", tmp_path / "character.blend")
    done = run_overlap("colliders", "character.blend", "--include", "DEF-*", "-o", "colliders.yaml", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    config = _config(tmp_path, "pasted", {})
    config.write_text(config.read_text().replace("colliders: []", "colliders: [body]")
                      + (tmp_path / "colliders.yaml").read_text())
    pasted = {c.bone: c for c in load_config(config).colliders["body"]}
    fitted = json.loads((folder / "auto.json").read_text())["colliders_fitted"][0]["colliders"]
    assert set(pasted) == {c["bone"] for c in fitted}  # (no chain here to keep clear: none was thinned there either)
    for c in fitted:  # the same capsules, to the YAML's 0.1 mm
        got = pasted[c["bone"]]
        assert got.offset == pytest.approx(c["offset"], abs=6e-5) and got.tail == pytest.approx(c["tail"], abs=6e-5)
        assert got.radius == pytest.approx(c["radius"], abs=6e-5)
    assert any(any(got.offset) for got in pasted.values())  # a capsule along its vertices starts off its bone's head
