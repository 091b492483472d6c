"""Colliders from the body (issue 24 item 2), with real bpy: ``colliders: {body: auto}`` fits a capsule per deform
bone to the meshes skinned to the armature, and a tail that gravity pulls into the torso stays out of the mesh
itself at every played frame (checked here against the evaluated mesh with mathutils' BVH tree, which overlap
does not use), where without the colliders it ends inside it. ``overlap colliders`` writes the same fit as YAML a
config reads; ``overlap check`` sees a changed body.

The body: a torso cylinder (radius 0.15 m, 32 sides) weighted to 'body' in one mesh, two leg cylinders (0.06 m)
weighted to 'leg.L' and 'leg.R' in another; a 3-bone tail starts 5 cm off the torso (+Y) and gravity pulls it down and in.

The glTF Fox: its bones' tails are the importer's guesses, so its capsules follow its vertices' axes, not the
bones; they clear the tail's rest joints; and, its tail bones pointed along the tail, the running Fox's tail stays
out of its body with auto colliders and goes into it without (``inside_mesh``: winding number and BVH)."""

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
from mathutils import Matrix, Vector  # noqa: E402
from mathutils.bvhtree import BVHTree  # noqa: E402
from mathutils.geometry import intersect_point_line  # noqa: E402

from overlap_cli.config import load_config  # noqa: E402

TAIL = ["tail.000", "tail.001", "tail.002"]
TORSO_RADIUS, LEG_RADIUS = 0.15, 0.06


def _cylinder(bm, radius, head, tail, group_layer, group):
    """A closed 32-sided cylinder of ``radius`` from ``head`` to ``tail`` (vertical) into ``bm``, its vertices
    weighted 1 to vertex group index ``group``."""
    height = tail[2] - head[2]
    made = bmesh.ops.create_cone(bm, cap_ends=True, segments=32, radius1=radius, radius2=radius, depth=abs(height),
                                 matrix=Matrix.Translation(((head[0] + tail[0]) / 2, head[1], (head[2] + tail[2]) / 2)))
    for v in made["verts"]:
        v[group_layer][group] = 1.0


def _body_mesh(name, rig, parts):
    """A mesh object ``name`` deformed by ``rig`` (an Armature modifier), of the cylinders ``parts``
    ``[(bone, radius, head, tail)]``, each weighted to its bone's vertex group."""
    mesh = bpy.data.meshes.new(name)
    ob = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(ob)
    bm = bmesh.new()
    layer = bm.verts.layers.deform.verify()
    for index, (bone, radius, head, tail) in enumerate(parts):
        ob.vertex_groups.new(name=bone)
        _cylinder(bm, radius, head, tail, layer, index)
    bmesh.ops.recalc_face_normals(bm, faces=bm.faces)
    bm.to_mesh(mesh)
    bm.free()
    ob.modifiers.new("Armature", "ARMATURE").object = rig
    return ob


def build_body(path):
    """The scene (module docstring), the body swaying 0.2 m sideways and back over frames 1-48, saved to ``path``."""
    scenes.reset_scene()
    data = bpy.data.armatures.new("Rig")
    rig = bpy.data.objects.new("Rig", data)
    bpy.context.scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    body = data.edit_bones.new("body")
    body.head, body.tail = (0.0, 0.0, 0.9), (0.0, 0.0, 1.7)
    for side, x in (("L", 0.1), ("R", -0.1)):
        leg = data.edit_bones.new(f"leg.{side}")
        leg.head, leg.tail, leg.parent = (x, 0.0, 0.9), (x, 0.0, 0.1), body
    parent = body
    for i, name in enumerate(TAIL):
        eb = data.edit_bones.new(name)
        eb.head, eb.tail = (0.0, 0.2 + 0.2 * i, 1.3), (0.0, 0.4 + 0.2 * i, 1.3)
        eb.parent, eb.use_connect = parent, i > 0
        parent = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    for pb in rig.pose.bones:
        pb.rotation_mode = "XYZ"
    _body_mesh("Torso", rig, [("body", TORSO_RADIUS, (0.0, 0.0, 0.9), (0.0, 0.0, 1.7))])
    _body_mesh("Legs", rig, [("leg.L", LEG_RADIUS, (0.1, 0.0, 0.1), (0.1, 0.0, 0.9)),
                             ("leg.R", LEG_RADIUS, (-0.1, 0.0, 0.1), (-0.1, 0.0, 0.9))])
    scenes.key_channels(rig, "Sway", [("body", "location", 0, [1, 24, 48], [0.0, 0.2, 0.0])])
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, 48
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def deepest_inside(path) -> float:
    """Blender plays ``path``: the deepest (m) a tail joint is inside the evaluated body meshes at any frame 1-48
    (0 when none is), by the nearest point of each mesh and its face's outward normal (the cylinders are convex)."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene = bpy.context.scene
    rig = bpy.data.objects["Rig"]
    deepest = 0.0
    for frame in range(1, 49):
        scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        joints = [rig.matrix_world @ rig.pose.bones[b].tail for b in TAIL]
        for name in ("Torso", "Legs"):
            ob = bpy.data.objects[name].evaluated_get(depsgraph)
            tree = BVHTree.FromObject(ob, depsgraph)
            to_local = ob.matrix_world.inverted()
            for joint in joints:
                p = to_local @ joint
                location, normal, _index, distance = tree.find_nearest(p)
                if (p - location).dot(normal) < 0:
                    deepest = max(deepest, distance)
    return deepest


def _config(folder, name, colliders):
    text = {"version": 1, "input": "shot.blend", "output": f"{name}.blend", "report": f"{name}.json",
            "armature": "Rig", "action": "Sway", "chains": {"tail": TAIL},
            "pipeline": [{"pass": "dynamics", "stiffness": 0.3, "drag": 0.3, "gravity": 3.0, "hit_radius": [0.0, 0.01],
                          "gravity_dir": [0, -0.3, -1], "colliders": list(colliders)}]}
    if colliders:
        text["colliders"] = colliders
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(text, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The body scene applied with ``colliders: {body: auto}`` and with no colliders."""
    folder = tmp_path_factory.mktemp("auto_colliders")
    build_body(folder / "shot.blend")
    out = {}
    for name, colliders in (("auto", {"body": "auto"}), ("none", {})):
        done = run_overlap("apply", _config(folder, name, colliders), cwd=folder)
        assert done.returncode == 0, done.stderr
        out[name] = folder / f"{name}.blend"
    return folder, out


def test_the_fitted_capsules_are_the_cylinders_and_the_report_lists_them(runs):
    folder, _ = runs
    fitted = json.loads((folder / "auto.json").read_text())["colliders_fitted"]
    assert [(f["armature"], f["group"], f["meshes"]) for f in fitted] == [("Rig", "body", ["Legs", "Torso"])]
    by_bone = {c["bone"]: c for c in fitted[0]["colliders"]}
    assert sorted(by_bone) == ["body", "leg.L", "leg.R"]  # the tail, a simulated chain, is no collider
    # every vertex of a cylinder is its radius from its bone (caps included: their rings sit at the bone's ends)
    assert by_bone["body"]["radius"] == pytest.approx(TORSO_RADIUS, abs=1e-6)
    assert by_bone["body"]["tail"] == pytest.approx([0.0, 0.8, 0.0], abs=1e-6) and by_bone["body"]["vertices"] == 64
    assert by_bone["leg.L"]["radius"] == pytest.approx(LEG_RADIUS, abs=1e-6) == by_bone["leg.R"]["radius"]
    assert fitted[0]["skipped"] == [] and fitted[0]["thinned"] == []  # the tail's rest joints are clear of them


def test_no_tail_joint_ends_inside_the_body_with_auto_colliders_and_one_does_without(runs):
    _, out = runs
    without = deepest_inside(out["none"])
    assert without > 0.02  # gravity pulls the tail into the torso (3.6 cm deep): the test can fail
    assert deepest_inside(out["auto"]) < 1e-4


def test_overlap_colliders_writes_the_fit_as_yaml_a_config_reads(runs):
    folder, _ = runs
    done = run_overlap("colliders", "shot.blend", "-o", "colliders.yaml", "--exclude", "tail.*", cwd=folder)
    assert done.returncode == 0, done.stderr
    assert "3 capsules" in done.stderr
    text = (folder / "colliders.yaml").read_text()
    config = _config(folder, "pasted", {})
    config.write_text(config.read_text().replace("colliders: []", "colliders: [body]") + text)
    loaded = load_config(config).colliders["body"]
    assert {c.bone: c.radius for c in loaded} == {"body": TORSO_RADIUS, "leg.L": LEG_RADIUS, "leg.R": LEG_RADIUS}
    assert {c.bone: c.tail for c in loaded}["body"] == (0.0, 0.8, 0.0)
    # user errors: one line, documented exit codes, nothing written
    bad = run_overlap("colliders", "shot.blend", "--include", "arm*", "-o", "nothing.yaml", cwd=folder)
    assert bad.returncode == 1 and "no deform bone matches" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1 and not (folder / "nothing.yaml").exists()
    missing = run_overlap("colliders", "shot.blend", "-o", "no/such/folder/c.yaml", cwd=folder)
    assert missing.returncode == 2 and "output folder does not exist" in missing.stderr


def test_check_sees_a_changed_body(runs):
    folder, out = runs
    config = folder / "auto.yaml"
    assert run_overlap("check", config, out["auto"], cwd=folder).returncode == 0
    shutil.copy(out["auto"], folder / "fatter.blend")
    bpy.ops.wm.open_mainfile(filepath=str(folder / "fatter.blend"), load_ui=False)
    torso = bpy.data.objects["Torso"].data
    for v in torso.vertices:
        v.co.x *= 1.2
        v.co.y *= 1.2
    bpy.ops.wm.save_mainfile()
    done = run_overlap("check", config, folder / "fatter.blend", cwd=folder)
    assert done.returncode == 1 and "moves differently" in done.stdout, done.stdout + done.stderr


def test_the_inside_check_the_tests_use_tells_a_balls_inside_and_depth():
    from inside_mesh import depths_inside

    scenes.reset_scene()
    mesh = bpy.data.meshes.new("Ball")
    ob = bpy.data.objects.new("Ball", mesh)
    bpy.context.scene.collection.objects.link(ob)
    bm = bmesh.new()
    bmesh.ops.create_uvsphere(bm, u_segments=32, v_segments=16, radius=1.0)
    bm.to_mesh(mesh)
    bm.free()
    ob.location = (2.0, 0.0, 0.0)  # world points, world depths
    bpy.context.view_layer.update()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    depths = depths_inside(ob, depsgraph, [(2.0, 0.0, 0.5), (2.9, 0.0, 0.0), (2.0, 0.0, 1.5), (0.5, 0.0, 0.0)])
    assert depths[0] == pytest.approx(0.5, abs=0.01) and depths[1] == pytest.approx(0.1, abs=0.01)
    assert depths[2] == 0.0 and depths[3] == 0.0  # outside, above and beside
    # the vertices above z = 0.9 left out (rings every 11.25 degrees: the faces down to the ring at cos(33.75°) =
    # 0.831 go): the hole is closed flat there, so a point under it is inside, as deep as it is under it, and a
    # point where the cap was is not
    cap = np.array([v.co.z > 0.9 for v in mesh.vertices])
    depths = depths_inside(ob, depsgraph, [(2.0, 0.0, 0.7), (2.0, 0.0, 0.9)], leave_out=cap)
    assert depths[0] == pytest.approx(math.cos(math.radians(33.75)) - 0.7, abs=1e-4) and depths[1] == 0.0


FOX_TAIL = ["b_Tail01_012", "b_Tail02_013", "b_Tail03_014"]
FOX_FRAMES = range(0, 29)  # action 'Run': frames 0-27.8


def _segment_distance(point, head, tail) -> float:
    """Distance of ``point`` from the segment ``head`` - ``tail`` (mathutils: the foot clamped to the segment)."""
    foot, t = intersect_point_line(point, head, tail)
    return (point - (head if t < 0 else tail if t > 1 else foot)).length


def _capsule_segment(bone, capsule, metres):
    """A fitted capsule's two ends (its bone's space, metres) in the armature's space and units."""
    return [bone.matrix_local @ (Vector(p) / metres) for p in (capsule["offset"], capsule["tail"])]


def test_on_the_fox_capsules_follow_the_body_not_the_guessed_bones_and_clear_the_tails_rest_joints(
        fox_untailed_blend, tmp_path):
    shutil.copy(fox_untailed_blend, tmp_path / "fox.blend")
    config = tmp_path / "fox.yaml"
    config.write_text(yaml.safe_dump({
        "version": 1, "input": "fox.blend", "output": "out.blend", "report": "out.json", "armature": "root",
        "action": "Run", "chains": {"tail": {"root": FOX_TAIL[0]}}, "colliders": {"body": "auto"},
        "pipeline": [{"pass": "dynamics", "preset": "tail", "colliders": ["body"]}]}))  # tail: hit_radius 0.02 m
    done = run_overlap("apply", config, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    fitted = json.loads((tmp_path / "out.json").read_text())["colliders_fitted"][0]
    assert fitted["meshes"] == ["fox"]
    assert not {c["bone"] for c in fitted["colliders"]} & set(FOX_TAIL)
    by_bone = {c["bone"]: c for c in fitted["colliders"]}
    # the importer guessed the tails (glTF stores none): along their rest segments the capsules were 21-27 cm thick
    # round bones pointing out of the body; along their vertices the torso's and head's are 11-15 cm
    for bone in ("b_Spine01_02", "b_Spine02_03", "b_Neck_04", "b_Head_05"):
        assert by_bone[bone]["axis"] == "vertices" and by_bone[bone]["radius"] < 0.16, bone
    assert max(c["radius"] for c in fitted["colliders"]) < 0.16
    # the guessed tail of the tail's first bone lies in the hips: their capsule is cut short of it, or left out
    assert "b_Hip_01" in {t["bone"] for t in fitted["thinned"] + fitted["skipped"]}
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "fox.blend"), load_ui=False)
    bones = bpy.data.objects["root"].data.bones
    joints = [bones[b].tail_local for b in FOX_TAIL]
    metres = bpy.context.scene.unit_settings.scale_length  # 0.01: the Fox is in centimetres
    for c in fitted["colliders"]:
        ends = _capsule_segment(bones[c["bone"]], c, metres)
        room = min(_segment_distance(Vector(j), *ends) for j in joints) * metres
        assert c["radius"] <= room - 0.02 + 1e-6, c["bone"]  # clear of every rest joint by the hit radius (float32 bones)


def fox_along_its_tail(source, path):
    """The untailed Fox ``source`` with its tail bones pointing along its tail, playing 'Run' (frames 0-28), saved
    to ``path``. The glTF importer guesses the bones' tails (glTF stores none): the tail's point forward and
    down, the first one's into the hips, so the joints the dynamics simulates (the bones' tails) lie in the body at
    rest, where no collider may push them out. Each tail bone is made to end at the next one's head, the last one
    going on as far again; the tail bones have no keys, so the body plays as it did and the skin at rest is the
    same (a rest pose deforms nothing)."""
    from overlap_cli.blend import compat

    bpy.ops.wm.open_mainfile(filepath=str(source), load_ui=False)
    rig = bpy.data.objects["root"]
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    bones = rig.data.edit_bones
    heads = [bones[b].head.copy() for b in FOX_TAIL]
    for bone, head in zip(FOX_TAIL, heads[1:] + [2 * heads[-1] - heads[-2]]):
        bones[bone].tail = head
    bpy.ops.object.mode_set(mode="OBJECT")
    compat.assign_action(rig, bpy.data.actions["Run"])
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = FOX_FRAMES[0], FOX_FRAMES[-1]
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def fox_tail_deepest(path) -> float:
    """Blender plays ``path``: the deepest (m) a tail joint (each tail bone's tail) is inside the Fox's body at any
    frame of FOX_FRAMES: the evaluated mesh but the tail's own skin (the vertices a tail bone moves most), the
    hole it leaves closed (``inside_mesh``)."""
    from inside_mesh import depths_inside, dominant_bone_vertices

    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene, rig, fox = bpy.context.scene, bpy.data.objects["root"], bpy.data.objects["fox"]
    tail_skin = dominant_bone_vertices(fox, FOX_TAIL)
    deepest = 0.0
    for frame in FOX_FRAMES:
        scene.frame_set(frame)
        joints = [rig.matrix_world @ rig.pose.bones[b].tail for b in FOX_TAIL]
        depths = depths_inside(fox, bpy.context.evaluated_depsgraph_get(), joints, leave_out=tail_skin)
        deepest = max(deepest, float(depths.max()))
    return deepest * scene.unit_settings.scale_length


@pytest.fixture(scope="module")
def fox_runs(fox_untailed_blend, tmp_path_factory):
    """The Fox (``fox_along_its_tail``) running, its tail loose and pulled down and forward (toward its hind legs),
    applied with ``colliders: {body: auto}`` (swept collision) and with no colliders."""
    folder = tmp_path_factory.mktemp("fox_auto_colliders")
    fox_along_its_tail(fox_untailed_blend, folder / "fox.blend")
    out = {}
    for name, colliders in (("auto", {"body": "auto"}), ("none", {})):
        text = {"version": 1, "input": "fox.blend", "output": f"{name}.blend", "report": f"{name}.json",
                "armature": "root", "action": "Run", "chains": {"tail": {"root": FOX_TAIL[0]}},
                "pipeline": [{"pass": "dynamics", "preset": "tail", "stiffness": 0.2, "gravity": 3.0,
                              "gravity_dir": [0, -0.5, -1], "collision": "swept", "colliders": list(colliders)}]}
        if colliders:
            text["colliders"] = colliders
        (folder / f"{name}.yaml").write_text(yaml.safe_dump(text, sort_keys=False))
        done = run_overlap("apply", folder / f"{name}.yaml", cwd=folder)
        assert done.returncode == 0, done.stderr
        out[name] = folder / f"{name}.blend"
    return folder, out


def test_on_the_running_fox_the_tail_stays_out_of_the_body_with_auto_colliders_and_goes_in_without(fox_runs):
    folder, out = fox_runs
    assert fox_tail_deepest(out["none"]) > 0.02  # 2.7 cm into the hips and thighs: the test can fail
    assert fox_tail_deepest(out["auto"]) < 1e-4
    fitted = json.loads((folder / "auto.json").read_text())["colliders_fitted"][0]
    assert [t["bone"] for t in fitted["thinned"]] == ["b_Hip_01"]  # the tail's root joint is beside the hips' end
    assert "shortened" in fitted["thinned"][0]["why"]


def test_an_auto_group_on_an_armature_that_deforms_no_mesh_is_a_one_line_error(work, make_config):
    from helpers import chain5_config

    config = make_config(chain5_config(chains={"tip": ["chain.003", "chain.004"]}, colliders={"body": "auto"},
                                       pipeline=[{"pass": "dynamics", "colliders": ["body"]}]))
    done = run_overlap("apply", config, cwd=work)
    assert done.returncode == 1 and not (work / "out.blend").exists(), done.stderr
    assert "colliders.body: collider group 'body' (auto) fits no capsule: armature Rig deforms no mesh" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    done = run_overlap("colliders", "shot.blend", cwd=work)
    assert done.returncode == 1 and "armature Rig deforms no mesh" in done.stderr and not done.stdout
