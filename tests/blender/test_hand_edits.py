"""No hand edit is ever lost: re-applying or resetting a file whose processed channels were edited since is
refused with the channels and frames named, unless the edits are discarded on purpose."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from helpers import chain5_config, file_curves

from overlap_cli.blend import compat
from overlap_cli.cli import cli
from overlap_cli.commands.apply import apply
from overlap_cli.commands.reset import reset as reset_file
from overlap_cli.config import load_config
from overlap_cli.errors import EXIT_FAILED, InputError
from overlap_cli.paths import Paths

PROCESSED = ('pose.bones["chain.003"].rotation_euler', 0)
UNPROCESSED = ('pose.bones["chain.001"].location', 1)


def _fcurves():
    action = bpy.data.actions["HeadTurn"]
    return compat.action_fcurves(action, action.slots[0] if compat.LAYERED else None)


@pytest.fixture
def processed(work):
    """``work/out.blend``: HeadTurn with msd on the neck chain, as overlap wrote it."""
    (work / "shot.yaml").write_text(yaml.safe_dump(chain5_config(pipeline=[{"pass": "msd", "preset": "hair"}])))
    result = CliRunner().invoke(cli, ["apply", str(work / "shot.yaml"), "-q"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return work / "out.blend"


def _edit(path, target, edit):
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    fcurves = _fcurves()
    fc = next((f for f in fcurves if (f.data_path, f.array_index) == target), None)
    edit(fcurves, fc)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


def _reapply(work, src):
    config = chain5_config(input=src.name, output="again.blend", pipeline=[{"pass": "msd", "preset": "hair"}])
    (work / "again.yaml").write_text(yaml.safe_dump(config))
    before = src.read_bytes()
    result = CliRunner().invoke(cli, ["apply", str(work / "again.yaml")], catch_exceptions=False)
    assert src.read_bytes() == before
    return result


def test_an_edited_key_is_not_silently_dropped_on_reapply(work, processed):
    def move_key(_fcurves, fc):
        fc.keyframe_points[40].co.y += 0.25
    _edit(processed, PROCESSED, move_key)
    result = _reapply(work, processed)
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert result.exit_code == EXIT_FAILED and len(lines) == 1, result.output
    assert 'pose.bones["chain.003"].rotation_euler[0] (keys at frames 41)' in lines[0] and "--discard-edits" in lines[0]
    assert not (work / "again.blend").exists()


def test_reset_refuses_too_and_a_deleted_channel_is_named(work, processed):
    _edit(processed, PROCESSED, lambda fcurves, fc: fcurves.remove(fc))
    result = CliRunner().invoke(cli, ["reset", str(processed), "-o", str(work / "r.blend")], catch_exceptions=False)
    assert result.exit_code == EXIT_FAILED, result.output
    assert 'pose.bones["chain.003"].rotation_euler[0] (deleted)' in result.output and "Traceback" not in result.output
    assert not (work / "r.blend").exists()


def test_discarding_edits_restores_the_originals_even_of_a_deleted_channel(work, processed):
    _edit(processed, PROCESSED, lambda fcurves, fc: fcurves.remove(fc))
    report = reset_file(processed, work / "r.blend", discard_edits=True)
    assert any("discarded hand edits" in w for w in report["warnings"])
    original, restored = file_curves(work / "shot.blend"), file_curves(work / "r.blend")
    assert set(original) == set(restored)
    for key, keys in original.items():
        assert all(np.array_equal(keys[n], restored[key][n]) for n in keys), key


def test_edits_elsewhere_do_not_block_a_reapply(work, processed):
    def add_curve(_fcurves, fc):
        assert fc is None
        rig = bpy.data.objects["Rig"]
        curve = compat.ChannelWriter(rig, bpy.data.actions["HeadTurn"]).new(UNPROCESSED[0], UNPROCESSED[1], "chain.001")
        curve.keyframe_points.insert(70, 0.1)
    _edit(processed, UNPROCESSED, add_curve)
    result = _reapply(work, processed)
    assert result.exit_code == 0, result.output


def test_reapply_with_discard_edits_starts_from_the_originals(work, processed):
    def move_key(_fcurves, fc):
        fc.keyframe_points[40].co.y += 0.25
    _edit(processed, PROCESSED, move_key)
    config = load_config(work / "shot.yaml")
    with pytest.raises(InputError, match="edited since overlap wrote them"):
        apply(config, Paths(processed, work / "again.blend", None))
    report = apply(config, Paths(processed, work / "again.blend", None), discard_edits=True)
    assert report["reapplied"] and report["discarded_edits"] == [
        'pose.bones["chain.003"].rotation_euler[0] (keys at frames 41)']
    fresh = work / "fresh.blend"  # the same config on the untouched input
    apply(config, Paths(work / "shot.blend", fresh, None))
    assert np.array_equal(file_curves(work / "again.blend")[("HeadTurn", *PROCESSED)]["co"],
                          file_curves(fresh)[("HeadTurn", *PROCESSED)]["co"])


def test_the_command_line_can_discard_edits_on_purpose(work, processed):
    def move_key(_fcurves, fc):
        fc.keyframe_points[40].co.y += 0.25
    _edit(processed, PROCESSED, move_key)
    config = chain5_config(input=processed.name, output="again.blend", report="again.json",
                           pipeline=[{"pass": "msd", "preset": "hair"}])
    (work / "again.yaml").write_text(yaml.safe_dump(config))
    result = CliRunner().invoke(cli, ["apply", str(work / "again.yaml"), "-q", "--discard-edits"],
                                catch_exceptions=False)
    assert result.exit_code == 0 and "discarded hand edits" in result.output
    batch = CliRunner().invoke(cli, ["apply", str(work / "again.yaml"), str(processed), "--output-dir",
                                     str(work / "batch"), "--json"], catch_exceptions=False)
    assert batch.exit_code == EXIT_FAILED and "edited since overlap wrote them" in batch.output
    batch = CliRunner().invoke(cli, ["apply", str(work / "again.yaml"), str(processed), "--output-dir",
                                     str(work / "batch"), "--json", "--discard-edits"], catch_exceptions=False)
    assert batch.exit_code == 0, batch.output
    reset = CliRunner().invoke(cli, ["reset", str(processed), "-o", str(work / "r.blend"), "--discard-edits", "-q"])
    assert reset.exit_code == 0 and (work / "r.blend").exists()
