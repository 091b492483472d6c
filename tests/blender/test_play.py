"""``play.play`` (what ``overlap fit`` scores its candidates with, no Blender) plays curves as Blender does: every
action of the chain5 scene as keyed, after overshoot (keys whose handles Blender computes again), after a
fractional offset, after a spring (a key per frame), and looping (WalkLoop, its Cycles modifier), against
``fcurves.sample_curves`` (scratch F-Curves Blender computes and plays)."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from overlap_cli.blend import compat  # noqa: E402
from overlap_cli.blend.fcurves import is_cyclic, read_curve, sample_curves  # noqa: E402
from overlap_cli.curves import parse_bone_path  # noqa: E402
from overlap_cli.passes.msd import MsdParams, spring_chain  # noqa: E402
from overlap_cli.passes.offset import shift_curves  # noqa: E402
from overlap_cli.passes.overshoot import OvershootParams, overshoot_curve  # noqa: E402
from overlap_cli.play import play  # noqa: E402

AGREE = 1e-5  # radians: Blender computes handles and plays curves in float32 (seen: up to 4e-6)


@pytest.fixture(scope="module")
def actions(chain5_blend):
    bpy.ops.wm.open_mainfile(filepath=str(chain5_blend), load_ui=False)
    out = {}
    for action in bpy.data.actions:
        slot = action.slots[0] if compat.LAYERED and len(action.slots) else None
        curves = []
        for fc in compat.action_fcurves(action, slot):
            bone, prop = parse_bone_path(fc.data_path)
            curves.append(read_curve(fc, bone_path=(fc.data_path, bone, prop), cyclic=is_cyclic(fc)))
        if curves:
            out[action.name] = curves
    assert {"HeadTurn", "Fingers", "Impact", "WalkLoop", "Fingers_ref"} <= set(out)
    return out


def changed(curves, how: str):
    if how == "overshoot":
        return [overshoot_curve(c, OvershootParams(strength=0.3, frames=2.5, decay=0.6))[0] for c in curves]
    if how == "offset":
        return shift_curves(curves, [1.37 * i for i in range(len(curves))])
    if how == "msd":
        start, end = int(curves[0].times[0]), int(curves[0].times[-1])
        return spring_chain(curves, play(curves, start, end), start, MsdParams(k=0.2, m=0.5, d=0.15))[0]
    return curves


@pytest.mark.parametrize("how", ["as keyed", "overshoot", "offset", "msd"])
def test_curves_play_as_blender_plays_them(actions, how):
    worst = {}
    for name, curves in actions.items():
        curves = changed(curves, how)
        start, end = -5, int(max(c.times[-1] for c in curves)) + 5  # the ends held (or looped) too
        worst[name] = float(np.abs(play(curves, start, end) - sample_curves(curves, start, end)).max())
    assert max(worst.values()) < AGREE, worst
