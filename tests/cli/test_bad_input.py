"""The bad-input matrix: each case gives one clear line, the right exit code, and leaves the input untouched."""

from __future__ import annotations

import bpy
import numpy as np
import yaml
from click.testing import CliRunner
from helpers import chain5_config

from overlap_cli.blend import compat
from overlap_cli.blend.scene import header_version
from overlap_cli.cli import cli
from overlap_cli.errors import EXIT_FAILED


def open_file(path):
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)


def save(path, compress=False):
    bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=compress)


def apply(work, **overrides):
    config = work / "shot.yaml"
    config.write_text(yaml.safe_dump(chain5_config(**overrides), sort_keys=False))
    before = (work / "shot.blend").read_bytes() if (work / "shot.blend").is_file() else None
    result = CliRunner().invoke(cli, ["apply", str(config)], catch_exceptions=False)
    if before is not None:
        assert (work / "shot.blend").read_bytes() == before  # the input is never changed
    assert not (work / "out.blend").exists()
    assert [p.name for p in work.iterdir() if ".overlap-tmp-" in p.name] == []
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1, result.output
    return result.exit_code, lines[0]


def test_truncated_zstd_blend(work):
    open_file(work / "shot.blend")
    save(work / "z.blend", compress=True)
    data = (work / "z.blend").read_bytes()
    assert data[:4] == b"\x28\xb5\x2f\xfd"
    (work / "shot.blend").write_bytes(data[: len(data) // 2])
    code, line = apply(work)
    assert code == EXIT_FAILED and "truncated .blend" in line and "shot.blend" in line


def test_saved_by_a_newer_blender(work):
    open_file(work / "shot.blend")
    save(work / "shot.blend")
    data = bytearray((work / "shot.blend").read_bytes())
    if data[7:9] == b"17":  # Blender >= 5.0 header: BLENDER17-01v0502
        data[13:17] = b"0999"
    else:  # BLENDER-v402
        data[9:12] = b"999"
    (work / "shot.blend").write_bytes(bytes(data))
    assert header_version(work / "shot.blend") == (9, 99)
    code, line = apply(work)
    assert code == EXIT_FAILED and "saved by Blender 9.99, newer than this Blender" in line


def test_object_that_is_not_an_armature(work):
    open_file(work / "shot.blend")
    bpy.context.scene.collection.objects.link(bpy.data.objects.new("Camera.rig", None))
    save(work / "shot.blend")
    code, line = apply(work, armature="Camera.rig")
    assert code == EXIT_FAILED and "object 'Camera.rig' is a empty, not an armature" in line


def test_armature_without_animation(work):
    open_file(work / "shot.blend")
    obj = bpy.data.objects.new("Bare", bpy.data.armatures.new("Bare"))
    bpy.context.scene.collection.objects.link(obj)
    save(work / "shot.blend")
    code, line = apply(work, armature="Bare", action=None)
    assert code == EXIT_FAILED and "armature 'Bare' has no active action" in line


def test_action_with_no_keys_on_the_chain(work):
    open_file(work / "shot.blend")
    rig = bpy.data.objects["Rig"]
    action = bpy.data.actions.new("RootOnly")
    fc = compat.ChannelWriter(rig, action).new('pose.bones["chain.000"].rotation_euler', 0, "chain.000")
    fc.keyframe_points.insert(1, 0.0)
    fc.keyframe_points.insert(10, 1.0)
    save(work / "shot.blend")
    code, line = apply(work, action="RootOnly", chains={"tip": ["chain.003", "chain.004"]})
    assert code == EXIT_FAILED and "chain 'tip' has no keys in action 'RootOnly'" in line
    code, line = apply(work, action="RootOnly", chains={"tip": {"root": "chain.003"}})
    assert code == EXIT_FAILED and "no keyed bones in the chain from 'chain.003'" in line


def test_walk_that_forks(work):
    open_file(work / "shot.blend")
    rig = bpy.data.objects["Rig"]
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    branch = rig.data.edit_bones.new("side.001")
    branch.head, branch.tail, branch.parent = (0, 0, 1), (0, 1, 1), rig.data.edit_bones["chain.001"]
    bpy.ops.object.mode_set(mode="OBJECT")
    fc = compat.ChannelWriter(rig, bpy.data.actions["HeadTurn"]).new('pose.bones["side.001"].rotation_euler', 0,
                                                                       "side.001")
    fc.keyframe_points.insert(1, 0.0)
    save(work / "shot.blend")
    code, line = apply(work)
    assert code == EXIT_FAILED
    assert "forks at 'chain.001' into 'chain.002', 'side.001'" in line and "end:" in line


def test_library_linked_action(work, tmp_path):
    open_file(work / "shot.blend")
    bpy.data.actions["HeadTurn"].name = "LibAct"
    save(tmp_path / "lib.blend")
    open_file(work / "shot.blend")
    with bpy.data.libraries.load(str(tmp_path / "lib.blend"), link=True) as (src, dst):
        dst.actions = ["LibAct"]
    compat.assign_action(bpy.data.objects["Rig"], dst.actions[0])
    save(work / "shot.blend")
    code, line = apply(work, action="LibAct")
    assert code == EXIT_FAILED and "is linked from library" in line and "read-only" in line


def test_nan_and_infinite_keys(work):
    open_file(work / "shot.blend")
    action = bpy.data.actions["HeadTurn"]
    slot = action.slots[0] if compat.LAYERED else None
    fc = next(f for f in compat.action_fcurves(action, slot) if '"chain.002"' in f.data_path)
    co = np.empty(len(fc.keyframe_points) * 2, dtype=np.float32)
    fc.keyframe_points.foreach_get("co", co)
    co[3] = np.nan
    co[5] = np.inf
    fc.keyframe_points.foreach_set("co", co)
    save(work / "shot.blend")
    code, line = apply(work)
    assert code == EXIT_FAILED and "bone 'chain.002'" in line and "NaN or infinite keys (at frames 24, 48)" in line


def test_bone_in_two_chains_of_one_pass(work):
    code, line = apply(work, chains={"a": ["chain.000", "chain.001"], "b": ["chain.001", "chain.002"]})
    assert code == EXIT_FAILED and "bone 'chain.001' is in chains 'a' and 'b'" in line
