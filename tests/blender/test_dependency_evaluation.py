"""Issue 23 item 1: a dynamics pass has Blender evaluate only what the armature depends on (a scratch scene whose
view layer links the armature alone, ``rig._DependencyScene``), with answers bit-identical to evaluating the
whole scene, and the file left as it was -- also after an error or SIGTERM in the middle of sampling.

Every shot is the swing tail (examples/scenes.py) plus a mesh 'Skin' skinned to the rig (Armature and
Subdivision Surface modifiers, a shape key): what the rig's evaluation must leave out. Each dependency kind
is added on the 'body' bone (the tail's parent), so the chains' world matrices read it.
"""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
import scenes  # noqa: E402

from overlap_cli import engine  # noqa: E402
from overlap_cli.blend import rig as blend_rig  # noqa: E402
from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402
from overlap_cli.stdio import Interrupted, raise_interrupted  # noqa: E402

FRAMES = np.concatenate([np.arange(1.0, 50.0, 0.4), [49.0, 96.5, 97.0]])  # whole and fractional frames
WORLD = [None, "body", *scenes.TAIL4]


def _keyed(ident, path, index, values, frames=(1, 25, 49, 73, 97)):
    for frame, value in zip(frames, values):
        target = getattr(ident, path) if not path.startswith("[") else None
        if target is None:
            ident[path[2:-2]] = value
        else:
            target[index] = value
        ident.keyframe_insert(path, index=-1 if target is None else index, frame=frame)


def _empty(name, location=(0.0, 0.0, 0.0)):
    obj = bpy.data.objects.new(name, None)
    obj.location = location
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _mesh(name, size=1.0, subdivide=True, location=(0.0, 0.0, 0.0)):
    bpy.ops.mesh.primitive_uv_sphere_add(segments=12, ring_count=6, radius=size, location=location)
    obj = bpy.context.active_object
    obj.name = name
    if subdivide:
        obj.modifiers.new("Subdivision", "SUBSURF").levels = 1
    return obj


def _other_armature():
    data = bpy.data.armatures.new("Other")
    other = bpy.data.objects.new("Other", data)
    bpy.context.scene.collection.objects.link(other)
    bpy.context.view_layer.objects.active = other
    bpy.ops.object.mode_set(mode="EDIT")
    bone = data.edit_bones.new("arm")
    bone.head, bone.tail = (0.5, 0.0, 1.0), (0.5, 0.4, 1.0)
    bpy.ops.object.mode_set(mode="OBJECT")
    pb = other.pose.bones["arm"]
    pb.rotation_mode = "XYZ"
    _keyed(pb, "rotation_euler", 0, [0.0, 0.7, -0.4, 0.3, 0.0])
    _keyed(pb, "location", 2, [0.0, 0.2, -0.1, 0.3, 0.0])
    _keyed(pb, "scale", 0, [1.0, 1.3, 0.8, 1.1, 1.0])
    return other


def _add_skin(rig):
    """The character mesh: depends on the rig, not the rig on it."""
    skin = _mesh("Skin", 0.5, subdivide=False, location=(0.0, 0.0, 1.0))
    group = skin.vertex_groups.new(name="body")
    group.add(list(range(len(skin.data.vertices))), 1.0, "REPLACE")
    skin.shape_key_add(name="Basis")
    skin.shape_key_add(name="Bulge").value = 0.3
    skin.parent = rig
    skin.modifiers.new("Armature", "ARMATURE").object = rig
    skin.modifiers.new("Subdivision", "SUBSURF").levels = 2
    return skin


def _driver(pb, prop, index, expression):
    fc = pb.driver_add(prop, index)
    fc.driver.type = "SCRIPTED"
    fc.driver.expression = expression
    return fc.driver


def _add_kind(kind, rig, skin):
    body = rig.pose.bones["body"]
    if kind == "parent":
        ground = _empty("Ground")
        _keyed(ground, "rotation_euler", 2, [0.0, 0.5, -0.3, 0.2, 0.0])
        carrier = _empty("Carrier")
        carrier.parent = ground
        _keyed(carrier, "location", 1, [0.0, 1.0, 0.3, -0.5, 0.0])
        rig.parent = carrier
    elif kind in ("child_of", "copy_location", "copy_rotation", "copy_transforms", "copy_scale"):
        if kind == "child_of":  # a moving prop the bone is constrained to
            prop = _empty("Prop", (0.3, 0.2, 0.0))
            _keyed(prop, "location", 0, [0.3, 0.8, -0.2, 0.4, 0.3])
            _keyed(prop, "rotation_euler", 1, [0.0, 0.4, 0.9, -0.2, 0.0])
            con = body.constraints.new("CHILD_OF")
            con.target = prop
        else:  # another armature's bone: target and subtarget
            con = body.constraints.new(kind.upper())
            con.target, con.subtarget = _other_armature(), "arm"
            con.influence = 0.7
    elif kind == "armature_constraint":
        con = body.constraints.new("ARMATURE")
        target = con.targets.new()
        target.target, target.subtarget = _other_armature(), "arm"
    elif kind == "shrinkwrap":  # the target's geometry is evaluated: a time-dependent Wave, subdivided, moving
        ground = _mesh("Floor", 1.5, location=(0.0, 0.0, 0.6))
        ground.modifiers.new("Wave", "WAVE").height = 0.3
        _keyed(ground, "location", 2, [0.6, 0.9, 0.4, 0.7, 0.6])
        con = body.constraints.new("SHRINKWRAP")
        con.target = ground
    elif kind == "driver_mesh_property":  # a corrective-style driver reading the character mesh's property
        _keyed(skin, '["lift"]', 0, [0.0, 0.4, -0.2, 0.3, 0.0])
        driver = _driver(body, "location", 2, "lift * 0.5 + frame * 0.001")
        var = driver.variables.new()
        var.name, var.targets[0].id, var.targets[0].data_path = "lift", skin, '["lift"]'
    elif kind == "driver_transforms":
        prop = _empty("Handle", (0.0, 0.0, 0.0))
        _keyed(prop, "location", 0, [0.0, 0.5, -0.5, 0.2, 0.0])
        driver = _driver(body, "rotation_euler", 1, "x * 2.0")
        var = driver.variables.new()
        var.name, var.type = "x", "TRANSFORMS"
        var.targets[0].id, var.targets[0].transform_type = prop, "LOC_X"
    elif kind == "driver_shape_key":  # a driver reading an animated shape key value (a Key ID)
        key = skin.data.shape_keys
        block = key.key_blocks["Bulge"]
        for frame, value in zip((1, 33, 65, 97), (0.0, 1.0, 0.2, 0.0)):
            block.value = value
            block.keyframe_insert("value", frame=frame)
        driver = _driver(body, "location", 0, "bulge * 0.3")
        var = driver.variables.new()
        var.name, var.targets[0].id_type = "bulge", "KEY"
        var.targets[0].id, var.targets[0].data_path = key, 'key_blocks["Bulge"].value'
    elif kind == "ik":  # IK with a pole on a tail bone: targets that move
        goal, pole = _empty("Goal", (0.0, -1.0, 0.5)), _empty("Pole", (1.0, -0.5, 1.0))
        _keyed(goal, "location", 2, [0.5, 0.9, 0.2, 0.6, 0.5])
        con = rig.pose.bones["tail.003"].constraints.new("IK")
        con.target, con.pole_target, con.chain_count = goal, pole, 2
    elif kind == "scene_property":  # the scene is an input: evaluated whole, as before
        bpy.context.scene["sway"] = 0.5
        driver = _driver(body, "location", 0, "sway")
        var = driver.variables.new()
        var.name, var.targets[0].id_type = "sway", "SCENE"
        var.targets[0].id, var.targets[0].data_path = bpy.context.scene, '["sway"]'
    elif kind != "none":
        raise ValueError(kind)


def _shot(folder, kind="none"):
    path = scenes.build_swing_tail(folder / "tail.blend", 24)
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects["Rig"]
    skin = _add_skin(rig)
    for k in kind.split("+"):
        _add_kind(k, rig, skin)
    bpy.context.view_layer.objects.active = rig
    out = folder / f"{kind}.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(out))
    return out


@pytest.fixture
def whole_scene(monkeypatch):
    """Have ``BlenderRig.evaluate`` evaluate the whole scene, as before issue 23."""
    def force():
        monkeypatch.setattr(blend_rig._DependencyScene, "unsuitable", staticmethod(lambda obj, scene: "forced"))
    return force


def _evaluate(path, still=frozenset()):
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = blend_rig.BlenderRig(bpy.data.objects["Rig"], bpy.data.actions["Swing"])
    recorded = engine.RecordedRig(rig)
    samples = recorded.evaluate(FRAMES, WORLD, scenes.TAIL4, still)
    return samples, recorded.digest(), rig.evaluation


KINDS = ["none", "parent", "child_of", "copy_location", "copy_rotation", "copy_transforms", "copy_scale",
         "armature_constraint", "shrinkwrap", "driver_mesh_property", "driver_transforms", "driver_shape_key", "ik"]


@pytest.mark.parametrize("kind", KINDS)
def test_dependencies_only_and_bit_identical(tmp_path, whole_scene, kind):
    path = _shot(tmp_path, kind)
    ours, digest, how = _evaluate(path, still=frozenset({"tail.002"}))
    assert how["way"] == "dependencies", how
    assert not any(i.startswith("Object:Skin") for i in how["ids"]), how["ids"]  # the character mesh: left out
    whole_scene()
    before, digest_before, how_before = _evaluate(path, still=frozenset({"tail.002"}))
    assert how_before["way"] == "scene"
    assert ours.world.tobytes() == before.world.tobytes()
    assert ours.basis.tobytes() == before.basis.tobytes()
    assert ours.obj.tobytes() == before.obj.tobytes()
    assert digest == digest_before  # what `overlap check` compares
    if kind != "none":  # the dependency moves the chains: a check that the shot tests something
        (tmp_path / "plain").mkdir()
        plain, _, _ = _evaluate(_shot(tmp_path / "plain"))
        assert not np.allclose(before.world, plain.world)


def test_all_kinds_at_once(tmp_path, whole_scene):
    path = _shot(tmp_path, "parent+child_of+shrinkwrap+driver_mesh_property+driver_shape_key+ik")
    ours, digest, how = _evaluate(path)
    assert how["way"] == "dependencies"
    whole_scene()
    before, digest_before, _ = _evaluate(path)
    assert ours.world.tobytes() == before.world.tobytes() and digest == digest_before


def test_mesh_read_by_a_driver_is_not_deformed_nor_subdivided(tmp_path):
    """The scratch depsgraph evaluates the Skin only as far as the driver reads it (its property)."""
    _shot(tmp_path, "driver_mesh_property")
    rig, skin = bpy.data.objects["Rig"], bpy.data.objects["Skin"]
    assert blend_rig._DependencyScene.unsuitable(rig, bpy.context.scene) is None
    scratch = blend_rig._DependencyScene(rig, bpy.context.scene)
    try:
        scratch.frame_set(10, 0.0)
        assert [o.name for o in scratch.depsgraph.objects] == ["Rig"]
        evaluated = skin.evaluated_get(scratch.depsgraph)
        assert len(evaluated.data.vertices) == len(skin.data.vertices)  # not subdivided there
    finally:
        scratch.remove()
    full = skin.evaluated_get(bpy.context.evaluated_depsgraph_get())
    assert len(full.data.vertices) > 4 * len(skin.data.vertices)


def test_shrinkwrap_target_geometry_is_evaluated(tmp_path):
    _shot(tmp_path, "shrinkwrap")
    rig, floor = bpy.data.objects["Rig"], bpy.data.objects["Floor"]
    scratch = blend_rig._DependencyScene(rig, bpy.context.scene)
    try:
        scratch.frame_set(10, 0.0)
        evaluated = floor.evaluated_get(scratch.depsgraph)
        assert len(evaluated.data.vertices) > len(floor.data.vertices)  # subdivided (and waved) for the constraint
    finally:
        scratch.remove()


def test_scene_as_input_evaluates_the_whole_scene(tmp_path):
    path = _shot(tmp_path, "scene_property")
    _, _, how = _evaluate(path)
    assert how["way"] == "scene" and "scene" in how["why"]


# --------------------------------------------------------------------------- the file as it was


def _dressed(folder):
    """A shot with state to keep: hidden and excluded collections, hidden and selected objects, a second view
    layer, a second scene, an active object, a current frame and subframe."""
    path = _shot(folder, "child_of+shrinkwrap+driver_mesh_property")
    scene = bpy.context.scene
    props = bpy.data.collections.new("Props")
    scene.collection.children.link(props)
    props.objects.link(bpy.data.objects["Prop"])
    props.hide_render = True
    spare = bpy.data.collections.new("Spare")
    scene.collection.children.link(spare)
    spare.objects.link(_mesh("Spare", 0.2))
    second = scene.view_layers.new("Second")
    second.layer_collection.children["Spare"].exclude = True
    bpy.context.view_layer.layer_collection.children["Props"].hide_viewport = True
    bpy.data.objects["Skin"].hide_set(True)
    bpy.data.objects["Floor"].select_set(True)
    bpy.data.objects["Rig"].select_set(True)
    bpy.context.view_layer.objects.active = bpy.data.objects["Floor"]
    other = bpy.data.scenes.new("Layout")
    other.collection.objects.link(bpy.data.objects["Rig"])
    scene.frame_set(7, subframe=0.25)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def _state() -> dict:
    out = {"scenes": [s.name for s in bpy.data.scenes], "collections": [c.name for c in bpy.data.collections],
           "objects": {}, "layers": {}, "users": {o.name: o.users for o in bpy.data.objects}}
    for scene in bpy.data.scenes:
        out[scene.name] = (scene.frame_current, scene.frame_subframe, [v.name for v in scene.view_layers],
                           sorted(o.name for o in scene.objects))
        for layer in scene.view_layers:
            def walk(lc):
                return [(lc.name, lc.exclude, lc.hide_viewport, lc.holdout, lc.indirect_only, walk_all(lc))]

            def walk_all(lc):
                return [w for child in lc.children for w in walk(child)]
            out["layers"][(scene.name, layer.name)] = (
                walk(layer.layer_collection), layer.objects.active.name if layer.objects.active else None,
                [(o.name, o.select_get(view_layer=layer), o.hide_get(view_layer=layer),
                  o.visible_get(view_layer=layer)) for o in layer.objects])
    for c in bpy.data.collections:
        out["collections"].append((c.name, c.hide_viewport, c.hide_render, c.hide_select,
                                   [o.name for o in c.objects], [k.name for k in c.children]))
    for o in bpy.data.objects:
        out["objects"][o.name] = (o.hide_viewport, o.hide_render, o.hide_select,
                                  sorted(c.name for c in o.users_collection), sorted(s.name for s in o.users_scene),
                                  o.parent.name if o.parent else None,
                                  o.animation_data.action.name if o.animation_data and o.animation_data.action
                                  else None)
    return out


def _rig():
    return blend_rig.BlenderRig(bpy.data.objects["Rig"], bpy.data.actions["Swing"])


def test_state_restored_after_sampling(tmp_path):
    path = _dressed(tmp_path)
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    before = _state()
    rig = _rig()
    rig.evaluate(FRAMES, WORLD, scenes.TAIL4)
    assert rig.evaluation["way"] == "dependencies"
    assert _state() == before


@pytest.mark.parametrize("how", ["error", "sigterm"])
def test_state_restored_after_interruption(tmp_path, monkeypatch, how):
    path = _dressed(tmp_path)
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    before = _state()
    calls = []
    real = blend_rig._DependencyScene.frame_set

    def failing(self, frame, subframe):
        calls.append(frame)
        if len(calls) == 5:
            if how == "error":
                raise RuntimeError("boom")
            os.kill(os.getpid(), signal.SIGTERM)  # the CLI's handler raises Interrupted in the main thread
        return real(self, frame, subframe)

    monkeypatch.setattr(blend_rig._DependencyScene, "frame_set", failing)
    previous = signal.signal(signal.SIGTERM, raise_interrupted)
    try:
        with pytest.raises(RuntimeError if how == "error" else Interrupted):
            _rig().evaluate(FRAMES, WORLD, scenes.TAIL4)
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert len(calls) == 5
    assert _state() == before
    assert not [s for s in bpy.data.scenes if s.name.startswith("overlap")]


def _dump_output(path) -> dict:
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    state = _state()
    keys = {}
    for action in bpy.data.actions:
        layered = [fc for layer in getattr(action, "layers", ()) for strip in layer.strips
                   for bag in strip.channelbags for fc in bag.fcurves]
        for fc in layered or getattr(action, "fcurves", ()):
            co = np.empty(len(fc.keyframe_points) * 2)
            fc.keyframe_points.foreach_get("co", co)
            keys[(action.name, fc.data_path, fc.array_index)] = co.tobytes()
    rig = bpy.data.objects["Rig"]
    pose = {pb.name: (tuple(pb.location), tuple(pb.rotation_quaternion), tuple(pb.rotation_euler),
                      tuple(pb.rotation_axis_angle), tuple(map(tuple, pb.matrix))) for pb in rig.pose.bones}
    return {"state": state, "keys": keys, "pose": pose, "world": tuple(map(tuple, rig.matrix_world))}


def test_saved_output_as_whole_scene_evaluation(tmp_path, make_config, whole_scene):
    """``overlap apply`` writes the same file either way: keys, pose, flags, scenes; no scratch scene."""
    path = _dressed(tmp_path)
    outputs = {}
    for way in ("dependencies", "scene"):
        if way == "scene":
            whole_scene()
        out = tmp_path / f"{way}.out.blend"
        cfg = load_config(make_config({
            "input": str(path), "output": str(out), "chains": {"tail": scenes.TAIL4},
            "pipeline": [{"pass": "dynamics", "preset": "tail"}]}, name=f"{way}.yaml"))
        report = apply(cfg, Paths(cfg.input, cfg.output, None))
        assert report["passes"][0]["timings_s"]["evaluated_frames"] > 0
        outputs[way] = _dump_output(out)
    ours, before = outputs["dependencies"], outputs["scene"]
    assert ours["state"] == before["state"]
    assert ours["keys"] and ours["keys"] == before["keys"]
    assert ours["pose"] == before["pose"] and ours["world"] == before["world"]
    assert not [s for s in ours["state"]["scenes"] if s.startswith("overlap")]
