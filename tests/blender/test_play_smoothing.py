"""``play`` computes the auto handles of keys Blender still has to compute by the F-Curve's own auto smoothing:
a curve read from a file with auto smoothing "None" (and one with "Continuous Acceleration") and given new auto
and auto-clamped keys plays between its keys as Blender's ``FCurve.evaluate`` plays the same keys written to
that F-Curve, and ``fcurves.sample_curves`` (scratch F-Curves) plays it so too."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from overlap_cli.blend import compat  # noqa: E402
from overlap_cli.blend.fcurves import read_curve, sample_curves, write_keys  # noqa: E402
from overlap_cli.curves import HANDLE_AUTO, HANDLE_VECTOR, new_keys  # noqa: E402
from overlap_cli.play import curve_values, play  # noqa: E402

AGREE = 1e-5  # channel units: Blender computes handles and plays in float32 (test_play.AGREE)
TIMES = np.array([1.0, 4.0, 5.0, 11.0, 14.0, 22.0, 23.0, 30.0])  # uneven: the two smoothings differ most
VALUES = np.array([0.0, 1.3, 0.9, -0.8, 0.4, 0.45, 2.0, 0.0])


def keyed_fcurve(smoothing: str):
    """A bone channel's F-Curve with auto smoothing ``smoothing`` and two keys of its own."""
    action, fcurves = compat.new_scratch_fcurves(f"smoothing-{smoothing}")
    fc = fcurves.new('pose.bones["b"].rotation_euler', index=0)
    fc.auto_smoothing = smoothing
    fc.keyframe_points.insert(1.0, 0.0)
    fc.keyframe_points.insert(30.0, 1.0)
    return action, fc


def added_keys():
    """Keys a pass adds (auto-clamped), some made auto and one vector, so every computed handle type is in."""
    keys = new_keys(TIMES, VALUES)
    keys["handle_left_type"], keys["handle_right_type"] = (keys[k].copy() for k in ("handle_left_type",
                                                                                      "handle_right_type"))
    keys["handle_left_type"][[1, 3, 4]] = HANDLE_AUTO
    keys["handle_right_type"][[1, 3, 4]] = HANDLE_AUTO
    keys["handle_left_type"][5] = keys["handle_right_type"][5] = HANDLE_VECTOR
    return keys


@pytest.mark.parametrize("smoothing", ["NONE", "CONT_ACCEL"])
def test_new_keys_play_as_blender_computes_them_by_the_curves_smoothing(smoothing):
    action, fc = keyed_fcurve(smoothing)
    try:
        curve = read_curve(fc)
        assert curve.auto_smoothing == smoothing
        curve = curve.with_keys(added_keys(), recalc_handles=True)
        frames = np.linspace(-2.0, 33.0, 351)  # between the keys, on them and past the ends
        ours = curve_values(curve, frames)
        write_keys(fc, curve.keys, recalc_handles=True)  # the F-Curve as the pipeline writes it
        blender = np.array([fc.evaluate(f) for f in frames])
        assert np.abs(ours - blender).max() < AGREE
        # and the scratch F-Curves Blender samples the curve on (fit's final scoring) get the same handles
        whole = sample_curves([curve], -2, 33)[0]
        assert np.abs(play([curve], -2, 33)[0] - whole).max() < AGREE
        assert np.abs(whole - np.array([fc.evaluate(f) for f in range(-2, 34)])).max() < AGREE
    finally:
        bpy.data.actions.remove(action)


def test_the_two_smoothings_play_apart():
    """(The test above can fail: on these keys the two settings differ by far more than it allows.)"""
    keys = added_keys()
    action, fc = keyed_fcurve("NONE")
    try:
        none = read_curve(fc).with_keys(keys, recalc_handles=True)
    finally:
        bpy.data.actions.remove(action)
    accel = none.with_keys(keys)
    object.__setattr__(accel, "auto_smoothing", "CONT_ACCEL")
    frames = np.linspace(1.0, 30.0, 291)
    assert np.abs(curve_values(none, frames) - curve_values(accel, frames)).max() > 100 * AGREE
