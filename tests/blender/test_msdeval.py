"""MSDeval (paper Eq. 7) equals a hand computation with fc.evaluate, in apply and in eval."""

from __future__ import annotations

import json

import bpy
import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from helpers import chain5_config

from overlap_cli.blend import compat
from overlap_cli.cli import cli


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def by_hand(path, action, reference, channels, frames):
    """Mean over frames of (processed - reference)^2, one fc.evaluate per frame."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)

    def curves(name):
        act = bpy.data.actions[name]
        slot = act.slots[0] if compat.LAYERED else None
        return {f"{fc.data_path}[{fc.array_index}]": fc for fc in compat.action_fcurves(act, slot)}

    sim, ref = curves(action), curves(reference)
    return {c: float(np.mean([(sim[c].evaluate(f) - ref[c].evaluate(f)) ** 2 for f in frames])) for c in channels}


@pytest.mark.parametrize("scenario, pipeline, frames", [
    ("HeadTurn", [{"pass": "offset", "preset": "linear"}, {"pass": "overshoot", "preset": "hard"}], (1, 120)),
    ("Fingers", [{"pass": "msd", "preset": "hair"}], (1, 250)),
])
def test_apply_msdeval_equals_hand_computation(work, scenario, pipeline, frames):
    config = work / "shot.yaml"
    config.write_text(yaml.safe_dump(chain5_config(action=scenario, frame_range=list(frames), pipeline=pipeline,
                                                   reference={"action": f"{scenario}_ref"})))
    result = run("apply", config)
    assert result.exit_code == 0, result.output
    block = json.loads((work / "out.json").read_text())["msdeval"]
    assert block["channels"] and block["missing_in_reference"] == []
    hand = by_hand(work / "out.blend", scenario, f"{scenario}_ref", block["channels"], range(frames[0], frames[1] + 1))
    for channel, value in block["channels"].items():
        assert value == pytest.approx(hand[channel], rel=1e-6, abs=1e-12)
    assert block["overall"] == pytest.approx(np.mean(list(hand.values())), rel=1e-6)
    report = json.loads((work / "out.json").read_text())
    assert report["chains"]["neck"]["msdeval"] == pytest.approx(block["overall"])  # one chain: same mean


def test_eval_scores_without_changing_the_file(work):
    config = work / "shot.yaml"
    config.write_text(yaml.safe_dump(chain5_config(pipeline=[{"pass": "offset", "preset": "linear"}],
                                                   reference={"action": "HeadTurn_ref"})))
    assert run("apply", config).exit_code == 0
    applied = json.loads((work / "out.json").read_text())["msdeval"]
    before = (work / "out.blend").read_bytes()
    result = run("eval", work / "out.blend", "--reference-action", "HeadTurn_ref", "--frame-range", 1, 120, "--json")
    assert result.exit_code == 0, result.output
    scored = json.loads(result.output)["msdeval"]
    assert (work / "out.blend").read_bytes() == before
    assert scored["channels"].keys() == applied["channels"].keys()  # the processed channels, from the backup
    for channel, value in applied["channels"].items():
        assert scored["channels"][channel] == pytest.approx(value, rel=1e-9)


def test_reference_from_another_file_and_missing_channels_listed(work, tmp_path):
    # the reference file keys only two of the five bones
    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    ref = bpy.data.actions["HeadTurn_ref"]
    slot = ref.slots[0] if compat.LAYERED else None
    fcurves = compat.action_fcurves(ref, slot)
    for fc in [fc for fc in fcurves if '"chain.003"' in fc.data_path or '"chain.004"' in fc.data_path]:
        fcurves.remove(fc)
    ref.name = "Animator"
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "ref.blend"))
    config = work / "shot.yaml"
    config.write_text(yaml.safe_dump(chain5_config(pipeline=[{"pass": "offset", "preset": "linear"}],
                                                   reference={"action": "Animator", "file": "ref.blend"})))
    result = run("apply", config)
    assert result.exit_code == 0, result.output
    block = json.loads((work / "out.json").read_text())["msdeval"]
    assert sorted(block["missing_in_reference"]) == [
        'pose.bones["chain.003"].rotation_euler[0]', 'pose.bones["chain.004"].rotation_euler[0]']
    assert set(block["bones"]) == {"chain.001", "chain.002"}
    bpy.ops.wm.open_mainfile(filepath=str(work / "out.blend"), load_ui=False)
    assert "Animator" not in bpy.data.actions  # the reference was not copied into the output


def test_missing_reference_action_suggests(work):
    config = work / "shot.yaml"
    config.write_text(yaml.safe_dump(chain5_config(reference={"action": "HeadTurn_rf"})))
    result = run("apply", config)
    assert result.exit_code == 1
    assert "no reference action 'HeadTurn_rf'" in result.output and "HeadTurn_ref" in result.output
    assert not (work / "out.blend").exists()


def test_quaternion_chain_stays_unit_at_every_frame(work):
    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    rig = bpy.data.objects["Rig"]
    action = bpy.data.actions.new("Quat")
    writer = compat.ChannelWriter(rig, action)
    from overlap_cli.blend.fcurves import write_keys
    from overlap_cli.curves import new_keys

    frames = [1, 30, 31, 60]
    for i, pb in enumerate(rig.pose.bones):
        pb.rotation_mode = "QUATERNION"
        angles = np.array([0.0, 2.5, -2.9, 0.4]) * (i + 1) / 5  # a fast swing, near a half turn
        quats = [(np.cos(a / 2), np.sin(a / 2), 0.0, 0.0) for a in angles]
        for c in range(4):
            fc = writer.new(f'pose.bones["{pb.name}"].rotation_quaternion', c, pb.name)
            write_keys(fc, new_keys(frames, [q[c] for q in quats]), recalc_handles=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "shot.blend"))
    config = work / "shot.yaml"
    config.write_text(yaml.safe_dump(chain5_config(action="Quat", frame_range=[1, 60],
                                                   pipeline=[{"pass": "msd", "preset": "hair"}])))
    result = run("apply", config)
    assert result.exit_code == 0, result.output
    bpy.ops.wm.open_mainfile(filepath=str(work / "out.blend"), load_ui=False)
    act = bpy.data.actions["Quat"]
    fcs = {(fc.data_path, fc.array_index): fc for fc in compat.action_fcurves(act, act.slots[0] if compat.LAYERED else None)}
    for pb in bpy.data.objects["Rig"].pose.bones:
        assert pb.rotation_mode == "QUATERNION"
        q = np.array([[fcs[(f'pose.bones["{pb.name}"].rotation_quaternion', c)].evaluate(f) for c in range(4)]
                      for f in range(1, 61)])
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
