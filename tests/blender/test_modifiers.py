"""F-Curve modifiers on chain curves play once, whatever the pass order (README "Modifiers").

The rule: passes work on a curve's keys (a leading plain Cycles modifier is the
curve's loop); every other modifier stays on the curve and keeps acting on the
result. So the keys overlap writes are exactly the keys it writes for the same
file without the modifiers, and the modifiers are still there afterwards.
"""

from __future__ import annotations

import shutil

import bpy
import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from overlap_cli.blend import compat
from overlap_cli.cli import cli

CHANNEL = ('pose.bones["chain.002"].rotation_euler', 0)
FLAT = ('pose.bones["chain.000"].rotation_euler', 0)  # HeadTurn keeps the chain's base still: flat at 0


def _fcurve(key):
    action = bpy.data.actions["HeadTurn"]
    fcurves = compat.action_fcurves(action, action.slots[0] if compat.LAYERED else None)
    return next(fc for fc in fcurves if (fc.data_path, fc.array_index) == key)


def _add(kind, fc):
    mod = fc.modifiers.new(kind)
    if kind == "GENERATOR":
        mod.mode, mod.use_additive = "POLYNOMIAL", True
        mod.coefficients = (0.5, 0.0)
    elif kind == "NOISE":
        mod.strength, mod.scale = 0.3, 5.0
    elif kind == "ENVELOPE":
        # One control point at frame 30 squeezing the default -1..1 band to -0.2..0.4. Its bounds go in with
        # foreach_set, never as attributes: setting a control point's attribute runs Blender's FModifier update
        # on the 16-byte point as if it were the whole modifier (a read past its end, rna_FModifier_update),
        # which segfaults when the heap beyond happens to read as a Cycles modifier (seen on 5.2).
        points = mod.control_points
        points.add(30)
        points.foreach_set("min", [-0.2])
        points.foreach_set("max", [0.4])
        assert (points[0].frame, points[0].min, points[0].max) == pytest.approx((30.0, -0.2, 0.4))  # reading is safe
    elif kind == "LIMITS":
        mod.use_max_y, mod.max_y = True, 0.6
    elif kind == "STEPPED":
        mod.frame_step = 3.0
    return mod


def _pipeline(order):
    passes = {"msd": {"pass": "msd", "preset": "hair"}, "offset": {"pass": "offset", "base_delay": 2.0}}
    return [passes[name] for name in order]


def _run(folder, blend, order, name):
    config = {"input": str(blend), "output": str(folder / f"{name}.blend"), "action": "HeadTurn",
              "chains": {"neck": {"root": "chain.000"}}, "pipeline": _pipeline(order)}
    (folder / f"{name}.yaml").write_text(yaml.safe_dump(config))
    result = CliRunner().invoke(cli, ["apply", str(folder / f"{name}.yaml"), "-q"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return folder / f"{name}.blend"


def _keys(path, key):
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    fc = _fcurve(key)
    co = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
    fc.keyframe_points.foreach_get("co", co)
    return co, [m.type for m in fc.modifiers]


@pytest.mark.parametrize("order", [("msd", "offset"), ("offset", "msd")], ids="-".join)
@pytest.mark.parametrize("kind", ["NOISE", "GENERATOR", "ENVELOPE", "LIMITS", "STEPPED", "CYCLES+NOISE"])
def test_a_modifier_plays_once_whatever_the_pass_order(tmp_path, chain5_blend, kind, order):
    reference = chain5_blend
    if kind.startswith("CYCLES"):  # a leading Cycles is the curve's loop, which the passes do see
        bpy.ops.wm.open_mainfile(filepath=str(chain5_blend), load_ui=False)
        _add("CYCLES", _fcurve(CHANNEL))
        reference = tmp_path / "loop.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(reference))
    plain = _run(tmp_path, reference, order, "plain")
    bpy.ops.wm.open_mainfile(filepath=str(chain5_blend), load_ui=False)
    for part in kind.split("+"):
        _add(part, _fcurve(CHANNEL))
    with_mods = tmp_path / "mods.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(with_mods))
    out = _run(tmp_path, with_mods, order, "out")
    expected, _ = _keys(plain, CHANNEL)
    got, modifiers = _keys(out, CHANNEL)
    assert modifiers == kind.split("+")  # still there, acting on the result
    assert np.array_equal(got, expected)  # the passes saw the keys alone (and the loop)


def test_an_additive_generator_on_a_flat_curve_still_adds_its_offset_once(tmp_path, chain5_blend):
    bpy.ops.wm.open_mainfile(filepath=str(chain5_blend), load_ui=False)
    _add("GENERATOR", _fcurve(FLAT))
    shot = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))
    before = [_fcurve(FLAT).evaluate(f) for f in (1, 60, 120)]
    out = _run(tmp_path, shot, ("offset", "msd"), "out")
    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False)
    after = [_fcurve(FLAT).evaluate(f) for f in (1, 60, 120)]
    assert before == pytest.approx([0.5] * 3) and after == pytest.approx([0.5] * 3, abs=1e-6)


def test_the_report_says_which_channels_have_modifiers(tmp_path, chain5_blend):
    bpy.ops.wm.open_mainfile(filepath=str(chain5_blend), load_ui=False)
    _add("NOISE", _fcurve(CHANNEL))
    shot = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))
    shutil.copy(shot, tmp_path / "copy.blend")
    config = {"input": "shot.blend", "output": "out.blend", "report": "out.json", "action": "HeadTurn",
              "chains": {"neck": {"root": "chain.000"}}, "pipeline": [{"pass": "msd", "preset": "hair"}]}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(config))
    result = CliRunner().invoke(cli, ["apply", str(tmp_path / "c.yaml"), "--json"], catch_exceptions=False)
    assert 'pose.bones["chain.002"].rotation_euler[0] has F-Curve modifiers (NOISE)' in result.output
