"""Curves sampled as Blender plays them: a baked F-Curve (sampled points, no keys, as Blender's "Bake Curve" leaves
it) over the whole range asked, printing nothing (stdout carries --json); a pass's curve as the file will hold it."""

from __future__ import annotations

import bpy
import numpy as np

from overlap_cli.blend import compat
from overlap_cli.blend.fcurves import evaluate_fcurves, sample_curves
from overlap_cli.curves import Curve, new_keys


def baked_curve():
    """An action with one F-Curve keyed 0 at frame 1 and 9 at frame 10 (linear), then baked to samples 1..10."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = bpy.data.objects.new("Thing", None)
    bpy.context.scene.collection.objects.link(obj)
    obj.animation_data_create()
    action = bpy.data.actions.new("Baked")
    writer = compat.ChannelWriter(obj, action)
    fc = writer.new("location", 0, "Object")
    fc.keyframe_points.add(2)
    fc.keyframe_points.foreach_set("co", [1.0, 0.0, 10.0, 9.0])
    for key in fc.keyframe_points:
        key.interpolation = "LINEAR"
    fc.update()
    fc.convert_to_samples(1, 11)
    assert len(fc.keyframe_points) == 0 and len(fc.sampled_points) == 10
    return fc


def test_a_baked_curve_plays_over_the_whole_range_and_prints_nothing(capfd):
    fc = baked_curve()
    capfd.readouterr()
    values = evaluate_fcurves([fc], -2, 15)
    printed = capfd.readouterr()
    as_played = [fc.evaluate(f) for f in range(-2, 16)]  # Blender's own: constant beyond the samples
    np.testing.assert_allclose(values[0], as_played, atol=1e-6)
    np.testing.assert_allclose(values[0], np.clip(np.arange(-2, 16) - 1.0, 0.0, 9.0), atol=1e-6)
    assert printed.out == ""
    assert len(fc.sampled_points) == 10 and len(fc.keyframe_points) == 0  # the curve itself is untouched


def test_keys_blender_would_merge_are_sampled_as_the_file_will_hold_them():
    """A pass's curve with a key under 0.01 frames from another (a range end beside a key outside it) plays as the
    pipeline will write it, the whole frame's key kept (curves.without_close_keys), not as Blender's merge would."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    times, values = np.array([1.0, 14.0, 14.0078125]), np.array([0.0, 1.0, 5.0])
    close = Curve('pose.bones["b"].rotation_euler', 0, "b", "rotation_euler", new_keys(times, values),
                  recalc_handles=True)
    kept = close.with_keys(new_keys(times[:2], values[:2]))
    np.testing.assert_array_equal(sample_curves([close], 1, 16), sample_curves([kept], 1, 16))
