"""Counter-examples the generated shots found (test_invariants.py), shrunk to ordinary tests."""

from __future__ import annotations

import math

import bpy
import yaml
from click.testing import CliRunner
from shots import LAYERED, Armature, Chain, Channel, Shot, build

from overlap_cli.cli import cli
from overlap_cli.errors import EXIT_FAILED


def _channel(prop, index, frames, values):
    return Channel(prop, index, frames, values, ["BEZIER"] * len(frames), ["AUTO_CLAMPED"] * len(frames))


def _tail_shot(frame_current: int) -> Shot:
    """'Rig': a keyed body bone 'Rig.root' and an unkeyed 2-bone chain under it; saved at ``frame_current``."""
    chain = Chain("tail", ["Rig.c0.000", "Rig.c0.001"], ["XYZ", "XYZ"], False, {})
    body = [_channel("location", 0, [1.0, 12.0], [0.0, 0.3]), _channel("rotation_euler", 2, [1.0, 12.0], [0.0, 0.5])]
    return Shot([Armature("Rig", "Walk", [chain], body, object_name="Rig")], end=12, frame_current=frame_current)


def _pose(path):
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects["Rig"]
    return [tuple(rig.pose.bones[b].rotation_euler) for b in ("Rig.c0.000", "Rig.c0.001")]


def test_reset_gives_back_the_pose_of_bones_dynamics_keyed_from_nothing(tmp_path):
    """Dynamics creates the rotation channels of an unkeyed tail; the file is saved at frame 6, so the tail's pose
    in it is the simulation's at frame 6. Reset removed the channels but left that pose: the unanimated tail
    stayed bent (-0.86 rad) instead of at its rest pose, and ``check`` (which puts the originals back in memory
    and asks the rig again) said "edited" right after apply, as a re-apply would read the bent pose."""
    build(_tail_shot(frame_current=6), tmp_path / "in.blend")
    config = tmp_path / "tail.yaml"
    config.write_text(yaml.safe_dump({"version": 1, "chains": {"tail": ["Rig.c0.000", "Rig.c0.001"]},
                                      "pipeline": [{"pass": "dynamics", "gravity": 0.5}]}))
    before = _pose(tmp_path / "in.blend")
    run = CliRunner().invoke
    result = run(cli, ["apply", str(config), "-i", str(tmp_path / "in.blend"), "-o", str(tmp_path / "out.blend"), "-q"])
    assert result.exit_code == 0, result.output
    assert _pose(tmp_path / "out.blend") != before  # the saved frame shows the simulated tail
    result = run(cli, ["check", str(config), str(tmp_path / "out.blend")])
    assert result.exit_code == 0 and result.output.startswith("up to date"), result.output
    result = run(cli, ["reset", str(tmp_path / "out.blend"), "-o", str(tmp_path / "reset.blend"), "-q"])
    assert result.exit_code == 0, result.output
    assert _pose(tmp_path / "reset.blend") == before


def test_check_is_up_to_date_after_dynamics_on_a_partly_keyed_chain(tmp_path):
    """A dynamics chain keyed on one Euler axis per bone, on a rotated armature, cyclic: ``check`` right after
    apply said "the body ... moves differently". It compared the pose values of the keyed axes too, which the
    simulation never reads (it samples their curves) and which in the output are the result at the saved frame."""
    keyed = {"Rig.c0.000": [_channel("rotation_euler", 1, [3.0, 5.0], [0.0, 0.0])],
             "Rig.c0.001": [_channel("rotation_euler", 0, [3.0, 5.0], [0.8793, 0.0])]}
    chain = Chain("tail", ["Rig.c0.000", "Rig.c0.001"], ["XZY", "XYZ"], True, keyed)
    body = [_channel("location", 0, [1.0, 5.0], [0.0, 0.0]), _channel("rotation_euler", 2, [1.0, 5.0], [0.0, 0.0])]
    shot = Shot([Armature("Rig", "Walk", [chain], body, object_name="Rig", rotation=(0.3, -0.4, 2.0))], end=27)
    build(shot, tmp_path / "in.blend")
    config = tmp_path / "tail.yaml"
    config.write_text(yaml.safe_dump({"version": 1, "frame_range": [1, 27],
                                      "chains": {"tail": ["Rig.c0.000", "Rig.c0.001"]},
                                      "pipeline": [{"pass": "dynamics", "cyclic": True, "stiffness": 0.0,
                                                    "drag": 0.0}]}))
    run = CliRunner().invoke
    result = run(cli, ["apply", str(config), "-i", str(tmp_path / "in.blend"), "-o", str(tmp_path / "out.blend"), "-q"])
    assert result.exit_code == 0, result.output
    result = run(cli, ["check", str(config), str(tmp_path / "out.blend")])
    assert result.exit_code == 0 and result.output.startswith("up to date"), result.output


def test_a_pass_on_a_baked_channel_is_refused_in_one_line(tmp_path):
    """A chain whose rotation curves are baked (sampled points, no keys: Blender's Bake Curve). Dynamics took its
    bones for unkeyed and created their rotation channels, which exist: an internal error ("F-Curve ... already
    exists in this channelbag", exit 70); with ``keys: sparse`` Blender refused to sample the baked twin again
    (exit 70). A key-based pass said the chain "has no keys", or, on a chain only partly baked, would have left the
    baked channels behind. Each is now one line naming the bone and the channel, exit 1, nothing written."""
    bones = ["Rig.c0.000", "Rig.c0.001"]
    keyed = {b: [_channel("rotation_euler", 0, [1.0, 6.0, 12.0], [0.0, 0.6, 0.0])] for b in bones}
    chain = Chain("tail", bones, ["XYZ", "XYZ"], True, keyed)
    body = [_channel("location", 0, [1.0, 12.0], [0.0, 0.3]), _channel("rotation_euler", 2, [1.0, 12.0], [0.0, 0.5])]
    build(Shot([Armature("Rig", "Walk", [chain], body, object_name="Rig")], end=12), tmp_path / "in.blend")
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "in.blend"), load_ui=False)
    for fc in _fcurves_of(bpy.data.actions["Walk"]):
        if "Rig.c0" in fc.data_path:
            fc.convert_to_samples(1, 13)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "in.blend"))
    original = (tmp_path / "in.blend").read_bytes()
    for number, p in enumerate(({"pass": "dynamics"}, {"pass": "dynamics", "keys": "sparse"}, {"pass": "msd"},
                                {"pass": "offset"})):
        config = tmp_path / f"c{number}.yaml"
        config.write_text(yaml.safe_dump({"version": 1, "chains": {"tail": bones}, "pipeline": [p]}))
        out = tmp_path / f"out{number}.blend"
        result = CliRunner().invoke(cli, ["apply", str(config), "-i", str(tmp_path / "in.blend"), "-o", str(out), "-q"])
        assert result.exit_code == 1, (p, result.output)
        assert result.output.count("\n") == 1 and "'Rig.c0.000'" in result.output and "is baked" in result.output, \
            result.output
        assert not out.exists()
    assert (tmp_path / "in.blend").read_bytes() == original


def test_check_counts_a_baked_body_in_the_frame_range_overlap_read(tmp_path):
    """The body's curves baked to samples over frames 1-21, the chain keyed to frame 20 and offset 2 frames (to 22):
    ``check`` right after apply said "its frame range is 1-20 now, it was 1-21 when overlap processed it". The range
    before overlap was reckoned from the keys alone, and Blender's ``frame_range`` spans a baked curve's samples
    too (backup.frame_range_before)."""
    bones = ["Rig.c0.000", "Rig.c0.001"]
    keyed = {b: [_channel("rotation_euler", 0, [1.0, 6.0, 20.0], [0.0, 0.6, 0.0])] for b in bones}
    chain = Chain("tail", bones, ["XYZ", "XYZ"], True, keyed)
    body = [_channel("location", 0, [1.0, 12.0], [0.0, 0.3]), _channel("rotation_euler", 2, [1.0, 12.0], [0.0, 0.5])]
    build(Shot([Armature("Rig", "Walk", [chain], body, object_name="Rig", baked_root=True)], end=21),
          tmp_path / "in.blend")
    config = tmp_path / "tail.yaml"
    config.write_text(yaml.safe_dump({"version": 1, "chains": {"tail": bones},
                                      "pipeline": [{"pass": "offset", "base_delay": 2.0}]}))
    run = CliRunner().invoke
    result = run(cli, ["apply", str(config), "-i", str(tmp_path / "in.blend"), "-o", str(tmp_path / "out.blend"), "-q"])
    assert result.exit_code == 0, result.output
    result = run(cli, ["check", str(config), str(tmp_path / "out.blend")])
    assert result.exit_code == 0 and result.output.startswith("up to date"), result.output


def test_a_later_nla_strip_with_a_collider_on_another_object_is_refused_not_met_at_the_wrong_time(tmp_path):
    """The action plays only through an NLA strip 5 frames later than its keys; an empty moving past the chain is
    its collider (swept). The armature is evaluated with the action made active at its own frames, so the empty
    would be met at those frame numbers, 5 frames early: as played the tail went 16 cm inside the empty at scene
    frame 14 (the action's 9) where the report said 0 m (found on 4.5 by the generated shots). Refused in one
    line naming the strip, nothing written."""
    bones = ["Rig.c0.000", "Rig.c0.001", "Rig.c0.002"]
    chain = Chain("tail", bones, ["XYZ", "XYZ", "QUATERNION"], False, {})
    body = [_channel("location", 0, [1.0, 12.0], [0.0, 0.3]), _channel("rotation_euler", 2, [1.0, 12.0], [0.0, 1.5])]
    build(Shot([Armature("Rig", "Walk", [chain], body, object_name="Rig", play="nla", nla_shift=5,
                         prop_empty="moving")], end=24), tmp_path / "in.blend")
    config = tmp_path / "tail.yaml"
    config.write_text(yaml.safe_dump({
        "version": 1, "action": "Walk", "chains": {"tail": bones},
        "colliders": {"prop": [{"object": "Rig_prop", "offset": [0.0, 0.0, 0.0], "radius": 0.3}]},
        "pipeline": [{"pass": "dynamics", "gravity": 0.5, "colliders": ["prop"], "collision": "swept"}]}))
    result = CliRunner().invoke(cli, ["apply", str(config), "-i", str(tmp_path / "in.blend"), "-o",
                                      str(tmp_path / "out.blend"), "--report", str(tmp_path / "out.json"), "-q"])
    assert result.exit_code == EXIT_FAILED, result.output
    assert "NLA strip" in result.output and "Rig_prop" in result.output and len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "out.blend").exists() and not (tmp_path / "out.json").exists()


def test_swept_collision_inside_a_sphere_around_the_chain_root_writes_unit_quaternions(tmp_path):
    """A 2-bone chain (Euler, then quaternion) hangs from the centre of a 0.29 m sphere on its body bone: the first
    bone (0.21 m) cannot leave it; the second can. With ``collision: swept`` the run warns "the computation
    overflowed or divided by zero (invalid value), though every value it wrote is finite", and writes the second
    bone's quaternion as (0, 0, 0, 0) from frame 3 on: Blender plays it as a bone folded onto the sphere's centre,
    0.29 m deep, while the report says 0.114 m (found on 5.2 by the generated shots; the same on 4.5)."""
    bones = ["Rig.c1.000", "Rig.c1.001"]
    chains = [Chain("other", ["Rig.c0.000", "Rig.c0.001"], ["XYZ", "XYZ"], False, {}),
              Chain("tail", bones, ["YZX", "QUATERNION"], False, {})]
    body = [_channel("location", 0, [2.0, 3.0, 9.5], [0.0, -0.2291, 0.0]),
            _channel("rotation_euler", 2, [2.0, 3.0, 9.5], [-0.7186, 0.2846, -0.9683])]
    build(Shot([Armature("Rig", "Walk", chains, body, object_name="Rig")], end=24, fps=30), tmp_path / "in.blend")
    config = tmp_path / "tail.yaml"
    config.write_text(yaml.safe_dump({
        "version": 1, "chains": {"tail": bones},
        "colliders": {"body": [{"bone": "Rig.root", "offset": [0.0, 0.0, 0.0], "radius": 0.2896}]},
        "pipeline": [{"pass": "dynamics", "preset": "heavy", "hit_radius": 0.0306, "colliders": ["body"],
                      "collision": "swept"}]}))
    result = CliRunner().invoke(cli, ["apply", str(config), "-i", str(tmp_path / "in.blend"), "-o",
                                      str(tmp_path / "out.blend"), "-q"])
    assert result.exit_code == 0, result.output
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "out.blend"), load_ui=False)
    curves = sorted((fc for fc in _fcurves_of(bpy.data.actions["Walk"])
                     if fc.data_path == 'pose.bones["Rig.c1.001"].rotation_quaternion'), key=lambda fc: fc.array_index)
    for frame in range(2, 25):
        norm = sum(fc.evaluate(frame) ** 2 for fc in curves) ** 0.5
        assert abs(norm - 1.0) < 1e-3, (frame, [fc.evaluate(frame) for fc in curves])


def _fcurves_of(thing) -> list:
    """The F-Curves of an action, or of an object's action (on Blender >= 4.4 its slot's)."""
    if isinstance(thing, bpy.types.Action):
        action, slot = thing, None
    else:
        action, slot = thing.animation_data.action, thing.animation_data.action_slot if LAYERED else None
    if not LAYERED:
        return list(action.fcurves)
    return [fc for layer in action.layers for strip in layer.strips for bag in strip.channelbags
            if slot is None or bag.slot == slot for fc in bag.fcurves]


def test_a_strip_widened_for_earlier_keys_plays_a_stepped_curve_on_its_frames(tmp_path):
    """offset with a fractional negative delay moves a chain's keys to start between frames; the NLA strip that
    plays the action was widened to that fractional start, and Blender maps scene to action time in float32 a hair
    early there (scene frame 8 played the action at 7.9999995), so a STEPPED curve played its previous step at
    every step frame (0.17 rad off; found on 4.5 by the generated shots). The strip is widened to whole frames."""
    bones = ["Rig.c0.000", "Rig.c0.001", "Rig.c0.002"]
    channels = {b: [_channel("rotation_euler", 2, [1.0, 5.0, 9.0, 13.0], [0.9, 0.1, -0.4, 0.3])] for b in bones}
    chain = Chain("tail", bones, ["XYZ", "XYZ", "XYZ"], True, channels, modifier="stepped")
    build(Shot([Armature("Rig", "Walk", [chain], [], object_name="Rig", play="nla")], end=14), tmp_path / "in.blend")
    config = tmp_path / "tail.yaml"
    config.write_text(yaml.safe_dump({
        "version": 1, "action": "Walk", "chains": {"tail": bones},
        "pipeline": [{"pass": "offset", "base_delay": -2.5356, "falloff": "linear"}]}))
    result = CliRunner().invoke(cli, ["apply", str(config), "-i", str(tmp_path / "in.blend"), "-o",
                                      str(tmp_path / "out.blend"), "-q"])
    assert result.exit_code == 0, result.output
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "out.blend"), load_ui=False)
    rig = bpy.data.objects["Rig"]
    curves = [fc for fc in _fcurves_of(bpy.data.actions["Walk"]) if fc.data_path.endswith("rotation_euler")]
    first = min(fc.range()[0] for fc in curves)
    assert first != int(first)  # (the keys do start between frames)
    strip = rig.animation_data.nla_tracks[0].strips[0]
    for frame in range(math.ceil(strip.frame_start), math.floor(strip.frame_end) + 1):
        bpy.context.scene.frame_set(frame)
        for fc in curves:
            bone = fc.data_path.split('"')[1]
            played = rig.pose.bones[bone].rotation_euler[fc.array_index]
            assert abs(played - fc.evaluate(frame)) < 1e-5, (frame, fc.data_path, played, fc.evaluate(frame))
