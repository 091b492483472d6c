"""Issue 24 item 3: a collider on another object -- a bone of another armature (``armature: B`` beside
``bone:``), or an animated empty (``object: Ball``) -- pushes the tail of armature 'Rig' out as it moves through
it, evaluated with the rig in its scratch scene (``rig._DependencyScene``) with answers bit-identical to the
whole scene's, and ``overlap check`` sees the other object's motion change.

The shot: the swing tail (examples/scenes.py, 24 fps) with a ball 0.12 m across sliding along +X through where
the tail hangs (0.6 m behind the body, 1 m up): on armature 'B', bone 'arm' keyed; the empty 'Ball' keyed the same,
and the mesh 'Rock' (a UV sphere of that radius, colliding by its bounds) too.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import yaml

bpy = pytest.importorskip("bpy")
import scenes  # noqa: E402
from helpers import run_overlap  # noqa: E402
from schema_validation import problems  # noqa: E402

from overlap_cli import engine  # noqa: E402
from overlap_cli.blend import rig as blend_rig  # noqa: E402
from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.errors import InputError  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

RADIUS = 0.12  # m
CROSSING = [-0.7, 0.7]  # m: the ball's x at the first and last frame
GROUPS = {"none": None,
          "bone": [{"armature": "B", "bone": "arm", "radius": RADIUS}],
          "empty": [{"object": "Ball", "offset": [0.0, 0.0, 0.0], "radius": RADIUS}],
          "mesh": [{"object": "Rock"}]}  # a sphere from its bounds: the UV sphere's radius


def _build(folder):
    path = scenes.build_swing_tail(folder / "tail.blend", 24)
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene = bpy.context.scene
    last = scene.frame_end
    data = bpy.data.armatures.new("B")
    other = bpy.data.objects.new("B", data)
    scene.collection.objects.link(other)
    other.location = (0.0, -0.6, 1.0)
    bpy.context.view_layer.objects.active = other
    bpy.ops.object.mode_set(mode="EDIT")
    bone = data.edit_bones.new("arm")
    bone.head, bone.tail = (0.0, 0.0, 0.0), (0.0, 0.0, 0.2)  # along +Z: the bone's x is the world's
    bpy.ops.object.mode_set(mode="OBJECT")
    ball = bpy.data.objects.new("Ball", None)
    scene.collection.objects.link(ball)
    bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8, radius=RADIUS)
    rock = bpy.context.active_object
    rock.name = "Rock"
    pb = other.pose.bones["arm"]
    for frame, x in zip((1, last), CROSSING):
        pb.location = (x, 0.0, 0.0)
        pb.keyframe_insert("location", index=0, frame=frame)
        ball.location = (x, -0.6, 1.0)
        ball.keyframe_insert("location", frame=frame)
        rock.location = ball.location
        rock.keyframe_insert("location", frame=frame)
    bpy.context.view_layer.objects.active = bpy.data.objects["Rig"]
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    return _build(tmp_path_factory.mktemp("other_objects"))


def _config(folder, shot, group, out, name=None):
    colliders = GROUPS[group]
    config = {"version": 1, "input": str(shot), "output": str(out), "armature": "Rig", "chains": {"tail": scenes.TAIL4},
              "pipeline": [{"pass": "dynamics", "preset": "tail", "gravity": 0.0, "hit_radius": 0.0, "collision": "swept",
                            "colliders": ["ball"] if colliders else []}]}
    if colliders:
        config["colliders"] = {"ball": colliders}
    path = folder / (name or f"{group}.yaml")
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return path


def _apply(config):
    cfg = load_config(config)
    return apply(cfg, Paths(cfg.input, cfg.output, cfg.report))


def _deepest(path) -> float:
    """How deep (m) a tail joint plays inside the ball at the worst whole frame, read back from ``path``."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    scene, rig, ball = bpy.context.scene, bpy.data.objects["Rig"], bpy.data.objects["Ball"]
    deepest = -np.inf
    for frame in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(frame)
        centre = ball.matrix_world.translation
        for name in scenes.TAIL4:
            deepest = max(deepest, RADIUS - (rig.matrix_world @ rig.pose.bones[name].tail - centre).length)
    return deepest


@pytest.fixture(scope="module")
def runs(shot, tmp_path_factory):
    folder = tmp_path_factory.mktemp("runs")
    out, reports = {}, {}
    for group in GROUPS:
        out[group] = folder / f"{group}.out.blend"
        reports[group] = _apply(_config(folder, shot, group, out[group]))
    return folder, out, reports


def test_the_ball_and_the_bone_play_alike(shot):
    """The two colliders are one motion: what the tests below compare each against the same figure."""
    bpy.ops.wm.open_mainfile(filepath=str(shot), load_ui=False)
    scene = bpy.context.scene
    for frame in (1, 20, scene.frame_end):
        scene.frame_set(frame)
        bone = bpy.data.objects["B"].matrix_world @ bpy.data.objects["B"].pose.bones["arm"].head
        assert (bone - bpy.data.objects["Ball"].matrix_world.translation).length < 1e-6


@pytest.mark.parametrize("group", ["bone", "empty", "mesh"])
def test_the_tail_is_pushed_out_where_it_would_go_through(runs, group):
    _, out, reports = runs
    assert _deepest(out["none"]) > 0.05  # with no collider the ball passes through the tail: the test can fail
    assert _deepest(out[group]) < 1e-3
    stats = reports[group]["passes"][0]["chains"]["tail"]
    assert stats["contacts"]["ball"] > 0
    assert not problems(reports[group])  # the report lists the entry's armature or object, as its schema says
    listed = reports[group]["config"]["colliders"]["ball"][0]
    assert {k: listed[k] for k in GROUPS[group][0]} == GROUPS[group][0]


def test_a_mesh_collides_by_its_bounds_and_check_rereads_them(runs):
    folder, out, _ = runs
    config = folder / "mesh.yaml"
    assert run_overlap("check", config, out["mesh"], cwd=folder).returncode == 0
    changed = folder / "bigger_rock.blend"
    shutil.copy(out["mesh"], changed)
    bpy.ops.wm.open_mainfile(filepath=str(changed), load_ui=False)
    for v in bpy.data.objects["Rock"].data.vertices:
        v.co *= 1.5
    bpy.ops.wm.save_mainfile()
    done = run_overlap("check", config, changed, cwd=folder)
    assert done.returncode == 1 and "moves differently" in done.stdout, done.stdout + done.stderr


@pytest.fixture
def whole_scene(monkeypatch):
    """Have ``BlenderRig.evaluate`` evaluate the whole scene."""
    def force():
        monkeypatch.setattr(blend_rig._DependencyScene, "unsuitable", staticmethod(lambda obj, scene: "forced"))
    return force


FRAMES = np.concatenate([np.arange(1.0, 49.0, 0.7), [49.0]])
WORLD = [None, "body", ("B", "arm"), ("Ball", None), ("B", None)]


def _evaluate(path):
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = blend_rig.BlenderRig(bpy.data.objects["Rig"], bpy.data.actions["Swing"])
    recorded = engine.RecordedRig(rig)
    samples = recorded.evaluate(FRAMES, WORLD, scenes.TAIL4, frozenset())
    again = engine.RecordedRig.replay(rig, recorded.calls)  # as `overlap check` asks: the entries as JSON lists
    return samples, recorded.digest(), again, rig.evaluation


def test_other_objects_are_evaluated_with_the_rig_bit_identical_to_the_whole_scene(shot, whole_scene):
    ours, digest, again, how = _evaluate(shot)
    assert how["way"] == "dependencies", how
    assert {"Object:B", "Object:Ball", "Object:Rig"} <= set(how["ids"]), how["ids"]
    assert again == digest
    whole_scene()
    before, digest_before, _, how_before = _evaluate(shot)
    assert how_before["way"] == "scene"
    assert ours.world.tobytes() == before.world.tobytes()
    assert digest == digest_before
    # and they are what plays: the ball's centre on the bone's head, sliding
    centre = ours.world[:, 3, :3, 3]
    assert np.allclose(ours.world[:, 2, :3, 3], centre, atol=1e-6)
    assert centre[0, 0] == pytest.approx(CROSSING[0], abs=1e-6) and centre[-1, 0] == pytest.approx(CROSSING[1], abs=1e-6)


def test_saved_output_as_whole_scene_evaluation(shot, tmp_path, whole_scene):
    keys = {}
    for way in ("dependencies", "scene"):
        if way == "scene":
            whole_scene()
        out = tmp_path / f"{way}.blend"
        _apply(_config(tmp_path, shot, "bone", out, name=f"{way}.yaml"))
        bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False)
        rig = bpy.data.objects["Rig"]
        keys[way] = {}
        for fc in engine.compat.action_fcurves(rig.animation_data.action, engine.compat.assigned_slot(rig.animation_data)):
            co = np.empty(2 * len(fc.keyframe_points))
            fc.keyframe_points.foreach_get("co", co)
            keys[way][(fc.data_path, fc.array_index)] = co.tobytes()
    assert keys["dependencies"] and keys["dependencies"] == keys["scene"]


def test_check_sees_the_other_armature_move_differently(runs):
    folder, out, _ = runs
    config = folder / "bone.yaml"
    done = run_overlap("check", config, out["bone"], cwd=folder)
    assert done.returncode == 0, done.stdout + done.stderr
    changed = folder / "changed.blend"
    shutil.copy(out["bone"], changed)
    bpy.ops.wm.open_mainfile(filepath=str(changed), load_ui=False)
    other = bpy.data.objects["B"]
    fc = next(iter(engine.compat.action_fcurves(other.animation_data.action,
                                                engine.compat.assigned_slot(other.animation_data))))
    fc.keyframe_points[-1].co.y += 0.1  # B's bone ends its slide 10 cm further
    fc.update()
    bpy.ops.wm.save_mainfile()
    done = run_overlap("check", config, changed, cwd=folder)
    assert done.returncode == 1 and "moves differently" in done.stdout, done.stdout + done.stderr


@pytest.mark.parametrize("entry, named", [
    ({"object": "Bal", "radius": RADIUS}, "no object 'Bal' in scene"),
    ({"armature": "C", "bone": "arm", "radius": RADIUS}, "no object 'C' in scene"),
    ({"armature": "B", "bone": "leg", "radius": RADIUS}, "no bone 'leg' in armature 'B'"),
    ({"armature": "Ball", "bone": "arm", "radius": RADIUS}, "'Ball' is not an armature"),
    ({"object": "Ball"}, "'Ball' is an empty: it has no bounds to collide by, give the shape's radius"),
    ({"object": "Rok"}, "no object 'Rok' in scene"),
])
def test_an_unknown_object_or_bone_is_an_input_error_naming_it_and_its_entry(shot, tmp_path, entry, named):
    config = _config(tmp_path, shot, "none", tmp_path / "out.blend")
    data = yaml.safe_load(config.read_text())
    data["pipeline"][0]["colliders"] = ["ball"]
    data["colliders"] = {"ball": [entry]}
    config.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError) as info:
        _apply(config)
    text = str(info.value)
    assert named in text and "colliders.ball[0]" in text and "\n" not in text, text
    assert not (tmp_path / "out.blend").exists()


def test_two_characters_collide_with_each_other(tmp_path):
    """Two swing tails in one file, 'Rig2' 0.6 m behind 'Rig': each tail collides with the other's body, and
    ``overlap check`` of the file both wrote is up to date (each read the other's body, which neither changes)."""
    path = scenes.build_swing_tail(tmp_path / "two.blend", 24)
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects["Rig"]
    second = rig.copy()
    second.data, second.name, second.location = rig.data.copy(), "Rig2", (0.3, -0.6, 0.0)
    bpy.context.scene.collection.objects.link(second)
    second.animation_data.action = rig.animation_data.action.copy()
    second.animation_data.action.name = "Swing2"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    body = {"bone": "body", "tail": [0.0, 0.3, 0.0], "radius": 0.1}
    config = tmp_path / "two.yaml"
    config.write_text(yaml.safe_dump({
        "version": 1, "input": str(path), "output": str(tmp_path / "out.blend"),
        "chains": {"a": {"bones": scenes.TAIL4, "armature": "Rig"},
                   "b": {"bones": scenes.TAIL4, "armature": "Rig2", "action": "Swing2"}},
        "pipeline": [{"pass": "dynamics", "preset": "tail", "chains": ["a"], "colliders": ["on_b"]},
                     {"pass": "dynamics", "preset": "tail", "chains": ["b"], "colliders": ["on_a"]}],
        "colliders": {"on_b": [{"armature": "Rig2", **body}], "on_a": [{"armature": "Rig", **body}]}}))
    report = _apply(config)
    contacts = [p["chains"][c]["contacts"] for p, c in zip(report["passes"], "ab")]
    assert contacts[0]["on_b"] > 0 and "on_a" in contacts[1]  # Rig2's body sweeps through Rig's tail
    done = run_overlap("check", config, tmp_path / "out.blend", cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
