"""What the written file holds, each on a real .blend through real bpy: quaternions kept continuous, curve flags
reset restores, the 24 fps warning, the easing defaults of new keys, msd as Blender plays it, overshoot's frames."""

from __future__ import annotations

import json

import bpy
import numpy as np
import yaml
from click.testing import CliRunner
from helpers import chain5_config

from overlap_cli.blend import compat
from overlap_cli.blend.fcurves import read_keys, write_keys
from overlap_cli.cli import cli
from overlap_cli.curves import new_keys

FLAGS = ("mute", "lock", "hide", "select")


def apply(work, **overrides) -> dict:
    """``overlap apply`` on work/shot.blend with the chain5 config and ``overrides``; returns the report."""
    config = work / "shot.yaml"
    config.write_text(yaml.safe_dump(chain5_config(**overrides), sort_keys=False))
    result = CliRunner().invoke(cli, ["apply", str(config), "-q"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return json.loads((work / "out.json").read_text())


def fcurves(path, action_name: str) -> dict[tuple[str, int], object]:
    """Open ``path`` and return the F-Curves of ``action_name`` (first slot) by (data_path, index)."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    action = bpy.data.actions[action_name]
    slot = action.slots[0] if compat.LAYERED else None
    return {(fc.data_path, fc.array_index): fc for fc in compat.action_fcurves(action, slot)}


def quaternion(angle: float, sign: float = 1.0) -> tuple[float, ...]:
    """A turn of ``angle`` radians about X as (w, x, y, z), times ``sign`` (-1: the same rotation, other hemisphere)."""
    return tuple(sign * c for c in (np.cos(angle / 2), np.sin(angle / 2), 0.0, 0.0))


def add_flipping_quaternion_action(path) -> None:
    """Action 'QuatFlip' on chain5's Rig: every bone in QUATERNION mode turns 2.8 -> 3.4 rad about X between
    frames 20 and 21, keyed with w >= 0 as exporters write them, so the keys jump to the other hemisphere."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    rig = bpy.data.objects["Rig"]
    action = bpy.data.actions.new("QuatFlip")
    writer = compat.ChannelWriter(rig, action)
    frames = [1, 20, 21, 40]
    for pb in rig.pose.bones:
        pb.rotation_mode = "QUATERNION"
        keys = [quaternion(0.0), quaternion(2.8), quaternion(3.4, -1.0), quaternion(3.4, -1.0)]
        for c in range(4):
            fc = writer.new(f'pose.bones["{pb.name}"].rotation_quaternion', c, pb.name)
            write_keys(fc, new_keys(frames, [q[c] for q in keys]), recalc_handles=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


def per_bone_quaternions(curves: dict, frames) -> dict[str, np.ndarray]:
    """Blender's evaluation of each bone's four quaternion curves at ``frames``: bone -> (frames, 4)."""
    bones = sorted({path.split('"')[1] for path, _ in curves})
    return {b: np.array([[curves[(f'pose.bones["{b}"].rotation_quaternion', c)].evaluate(f) for c in range(4)]
                         for f in frames]) for b in bones}


def test_msd_quaternions_stay_hemisphere_continuous(work):
    add_flipping_quaternion_action(work / "shot.blend")
    frames = range(1, 41)
    before = per_bone_quaternions(fcurves(work / "shot.blend", "QuatFlip"), frames)
    assert all((np.einsum("ij,ij->i", q[:-1], q[1:]) < -0.9).any() for q in before.values())  # the input flips
    apply(work, action="QuatFlip", frame_range=[1, 40], pipeline=[{"pass": "msd", "preset": "hair"}])
    curves = fcurves(work / "out.blend", "QuatFlip")
    written = {}
    for (path, c), fc in curves.items():
        keys = read_keys(fc)["co"]
        assert np.array_equal(keys[:, 0], np.arange(1, 41))
        written.setdefault(path.split('"')[1], [None] * 4)[c] = keys[:, 1]
    for bone, components in written.items():
        q = np.array(components).T  # (frames, 4): the written keys
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6), bone
        # a sign flip between keys would make Blender swing through the long way round
        assert (np.einsum("ij,ij->i", q[:-1], q[1:]) >= 0).all(), bone
    for bone, q in per_bone_quaternions(curves, frames).items():  # as Blender plays them
        assert (np.einsum("ij,ij->i", q[:-1], q[1:]) >= 0).all(), bone


def test_reset_restores_curve_flags_changed_after_apply(work):
    original = {k: {f: getattr(fc, f) for f in FLAGS} for k, fc in fcurves(work / "shot.blend", "HeadTurn").items()}
    report = apply(work, pipeline=[{"pass": "offset", "preset": "linear"}])
    assert report["totals"]["channels_changed"] == 4  # chain.000 has delay 0: unchanged, not kept
    curves = fcurves(work / "out.blend", "HeadTurn")
    changed = {k for k in curves if k[0] != 'pose.bones["chain.000"].rotation_euler'}
    for fc in curves.values():  # an animator toggles every flag of every curve
        for flag in FLAGS:
            setattr(fc, flag, not getattr(fc, flag))
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "edited.blend"))
    result = CliRunner().invoke(cli, ["reset", str(work / "edited.blend"), "-o", str(work / "reset.blend"), "-q"],
                                catch_exceptions=False)
    assert result.exit_code == 0, result.output
    for key, fc in fcurves(work / "reset.blend", "HeadTurn").items():
        flags = {f: getattr(fc, f) for f in FLAGS}
        if key in changed:  # what overlap changed comes back as it was in the input
            assert flags == original[key], key
        else:  # reset leaves the rest as the file had it
            assert flags == {f: not v for f, v in original[key].items()}, key


def test_per_frame_msd_at_30_fps_warns_about_24_fps(work):
    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    bpy.context.scene.render.fps = 30
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "shot.blend"))
    msd = [{"pass": "msd", "preset": "hair"}]
    report = apply(work, action="Fingers", frame_range=[1, 250], pipeline=msd)
    assert report["fps"] == 30
    (warning,) = [w for w in report["warnings"] if "24 fps" in w]
    assert "at 30 fps" in warning and "1.25x as fast" in warning
    report = apply(work, action="Fingers", frame_range=[1, 250], pipeline=[{**msd[0], "solver": "time"}])
    assert not any("24 fps" in w for w in report["warnings"])


def test_msd_keys_have_the_easing_defaults_blender_gives_new_keys(work):
    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    scratch = bpy.data.objects["Rig"]
    action = bpy.data.actions.new("Scratch")
    fc = compat.ChannelWriter(scratch, action).new('pose.bones["chain.000"].location', 0, "chain.000")
    made = fc.keyframe_points.insert(1.0, 0.5)  # a key as Blender makes it
    blender = {"back": made.back, "amplitude": made.amplitude, "period": made.period}
    assert abs(blender["back"] - 1.70158) < 1e-6  # Blender's default "back" overshoot
    apply(work, action="Fingers", frame_range=[1, 250], pipeline=[{"pass": "msd", "preset": "hair"}])
    for key, curve in fcurves(work / "out.blend", "Fingers").items():
        keys = read_keys(curve)
        assert len(keys["co"]) == 250, key
        for name, value in blender.items():
            assert (keys[name] == np.float32(value)).all(), (key, name)


def test_msd_as_blender_plays_it_equals_the_recurrence_at_every_frame(work):
    frames = np.arange(1, 251)
    targets = {k: np.array([fc.evaluate(f) for f in frames]) for k, fc in fcurves(work / "shot.blend", "Fingers").items()}
    report = apply(work, action="Fingers", frame_range=[1, 250], pipeline=[{"pass": "msd", "preset": "hair"}])
    k, m, d = (report["passes"][0]["params"][p] for p in ("k", "m", "d"))
    assert (k, m, d) == (0.20, 0.5, 0.15)
    played = fcurves(work / "out.blend", "Fingers")
    assert played.keys() == targets.keys()
    for key, x in targets.items():
        p, v, expected = x[0], 0.0, [x[0]]  # the paper's recurrence, written out: p_0 = x_0, v_0 = 0
        for x_t in x[1:]:
            v = (1 - d) * v + k * (x_t - p) / m
            p = p + v
            expected.append(p)
        values = np.array([played[key].evaluate(f) for f in frames])
        assert np.abs(values - expected).max() < 1e-6, key  # float32 key values
        assert np.abs(values - x).max() > 1e-3, key  # the spring did change the curve (far beyond rounding)


def test_overshoot_never_writes_a_key_on_the_next_key_frame(work):
    # HeadTurn's bones arrive at frame 48, next key at 120: 48 + 2 * (36 - 1e-7) is frame 120 in float32
    apply(work, pipeline=[{"pass": "overshoot", "strength": 0.2, "frames": 36 - 1e-7, "decay": 0.5}])
    for key, fc in fcurves(work / "out.blend", "HeadTurn").items():
        times = read_keys(fc)["co"][:, 0]
        assert (np.diff(times) > 0.01).all(), (key, times.tolist())
        if key[0] != 'pose.bones["chain.000"].rotation_euler':  # the root holds: no transition
            assert times.tolist()[-1] == 120 and len(times) == 6, (key, times.tolist())
