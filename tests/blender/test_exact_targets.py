"""The time solver's own curve evaluation (passes/exact.py) is Blender's, on real F-Curves."""

from __future__ import annotations

import bpy
import numpy as np

from overlap_cli.blend import compat
from overlap_cli.blend.fcurves import read_curve, write_keys
from overlap_cli.curves import INTERP_CONSTANT, INTERP_LINEAR, new_keys
from overlap_cli.passes import exact


def test_exact_values_are_what_blender_plays(chain5_blend):
    bpy.ops.wm.open_mainfile(filepath=str(chain5_blend), load_ui=False)
    rig = bpy.data.objects["Rig"]
    action = bpy.data.actions.new("Blocking")
    writer = compat.ChannelWriter(rig, action)
    made = []
    # auto-clamped Bezier at fractional frames; stepped and linear; long handles Blender shortens; a loop
    specs = [([1.0, 9.6, 24.0, 31.2, 48.0], [0.0, 0.8, 0.8, -0.5, 0.0], None),
             ([1.0, 9.6, 24.0, 31.2, 48.0], [0.0, 0.8, 0.8, -0.5, 0.0], [INTERP_CONSTANT, INTERP_LINEAR] * 2 + [0]),
             ([1.0, 13.0, 25.0], [0.0, 1.0, 0.2], "long"),
             ([1.0, 7.0, 13.0, 25.0], [0.3, -0.2, 0.6, 0.3], "cycles")]
    for i, (times, values, how) in enumerate(specs):
        fc = writer.new('pose.bones["chain.001"].rotation_euler', i, "chain.001")
        keys = new_keys(times, values)
        if isinstance(how, list):
            keys["interpolation"] = np.array(how, dtype=np.int32)
        write_keys(fc, keys, recalc_handles=True)
        if how == "long":
            for kp in fc.keyframe_points:
                kp.handle_left_type = kp.handle_right_type = "FREE"
                kp.handle_left.x -= 9.0
                kp.handle_right.x += 9.0  # past the next key: Blender scales them back while evaluating
        if how == "cycles":
            fc.modifiers.new("CYCLES")
        fc.update()
        made.append(fc)
    frames = np.arange(-5.0, 60.0, 0.37)
    for fc in made:
        curve = read_curve(fc)
        if fc.array_index == 2:  # handles past the next key: Blender reshapes them, so exact.py declines
            assert not exact.supported(curve)
            continue
        assert exact.supported(curve)
        ours = np.array([exact.value_at(curve, t) for t in frames])
        blender = np.array([fc.evaluate(t) for t in frames])
        assert np.abs(ours - blender).max() < 2e-6, (fc.array_index, np.abs(ours - blender).max())


def test_sparse_keys_play_in_blender_within_the_tolerance_of_the_dense_result(work):
    """msd ``keys: sparse`` (keys at the extrema, free handle lengths): what Blender plays, frame by frame."""
    import yaml
    from click.testing import CliRunner

    from overlap_cli.cli import cli

    played = {}
    for keys in ("dense", "sparse"):
        config = {"input": "shot.blend", "output": f"{keys}.blend", "armature": "Rig", "action": "Impact",
                  "chains": {"chain": {"root": "chain.000"}},
                  "pipeline": [{"pass": "msd", "preset": "hair", "keys": keys, "tolerance": 0.001}]}
        (work / f"{keys}.yaml").write_text(yaml.safe_dump(config))
        assert CliRunner().invoke(cli, ["apply", str(work / f"{keys}.yaml"), "-q"]).exit_code == 0
        bpy.ops.wm.open_mainfile(filepath=str(work / f"{keys}.blend"), load_ui=False)
        action = bpy.data.actions["Impact"]
        fcurves = sorted(compat.action_fcurves(action, action.slots[0] if compat.LAYERED else None),
                         key=lambda fc: fc.data_path)
        played[keys] = np.array([[fc.evaluate(f) for f in range(1, 251)] for fc in fcurves])
        if keys == "sparse":
            count = sum(len(fc.keyframe_points) for fc in fcurves)
    assert np.abs(played["sparse"] - played["dense"]).max() <= 1e-3 + 1e-6
    assert count <= 0.2 * played["dense"].size
