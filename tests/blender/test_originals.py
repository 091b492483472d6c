"""Where overlap keeps the originals: a hidden copy of the action (``.overlap.<action>``), trimmed to the changed
channels, gone after reset; and files from the overlap before it (schema 1, arrays in an ID property) still reset."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from helpers import chain5_config, file_curves

from overlap_cli.blend import backup, compat, scene
from overlap_cli.blend.fcurves import read_keys
from overlap_cli.cli import cli
from overlap_cli.commands.apply import apply
from overlap_cli.commands.inspect import inspect as inspect_file
from overlap_cli.config import load_config
from overlap_cli.curves import KEY_FIELDS
from overlap_cli.errors import EXIT_FAILED, InputError
from overlap_cli.paths import Paths

OFFSET = [{"pass": "offset", "falloff": "linear", "base_delay": 2.0}]


def _apply(work, pipeline=OFFSET, **overrides):
    (work / "shot.yaml").write_text(yaml.safe_dump(chain5_config(pipeline=pipeline, **overrides)))
    return apply(load_config(work / "shot.yaml"), Paths(work / "shot.blend", work / "out.blend", None))


def _fcurves(action):
    return compat.action_fcurves(action, action.slots[0] if compat.LAYERED else None)


def test_the_originals_are_a_hidden_copy_of_the_changed_channels_only(work):
    report = _apply(work)
    changed = report["totals"]["channels_changed"]
    bpy.ops.wm.open_mainfile(filepath=str(work / "out.blend"), load_ui=False)
    action = bpy.data.actions["HeadTurn"]
    copy = bpy.data.actions[".overlap.HeadTurn"]
    assert copy.use_fake_user and backup.is_originals(copy) and not backup.is_originals(action)
    assert backup.backup_info(action)["originals"] == ".overlap.HeadTurn"
    assert len(_fcurves(copy)) == changed < len(_fcurves(action))
    assert ".overlap.HeadTurn" not in [a["name"] for a in inspect_file(work / "out.blend")["actions"]]
    original = file_curves(work / "shot.blend")
    bpy.ops.wm.open_mainfile(filepath=str(work / "out.blend"), load_ui=False)
    for fc in _fcurves(bpy.data.actions[".overlap.HeadTurn"]):
        keys = read_keys(fc)
        assert all(np.array_equal(keys[n], original[("HeadTurn", fc.data_path, fc.array_index)][n]) for n in keys)


def test_reset_removes_the_copy_and_a_run_that_changes_nothing_keeps_none(work):
    _apply(work)
    assert CliRunner().invoke(cli, ["reset", str(work / "out.blend"), "-o", str(work / "r.blend")]).exit_code == 0
    bpy.ops.wm.open_mainfile(filepath=str(work / "r.blend"), load_ui=False)
    assert not [a.name for a in bpy.data.actions if a.name.startswith(".overlap")]
    _apply(work, pipeline=[{"pass": "offset", "base_delay": 0.0}])
    bpy.ops.wm.open_mainfile(filepath=str(work / "out.blend"), load_ui=False)
    assert not [a.name for a in bpy.data.actions if a.name.startswith(".overlap")]


def test_a_failed_run_leaves_no_copy_behind(work):
    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    fc = next(f for f in _fcurves(bpy.data.actions["HeadTurn"]) if f.data_path == 'pose.bones["chain.002"].rotation_euler')
    fc.keyframe_points[0].co.y = float("nan")
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "shot.blend"))
    (work / "shot.yaml").write_text(yaml.safe_dump(chain5_config(pipeline=OFFSET)))
    with pytest.raises(InputError, match="NaN"):
        apply(load_config(work / "shot.yaml"), Paths(work / "shot.blend", work / "out.blend", None))
    ours = [a for a in bpy.data.actions if a.name.startswith(".overlap")]
    assert ours and all(a.users == 0 for a in ours)  # nothing a save would keep
    assert "HeadTurn" in [a.name for a in scene.actions()] and not any(a in scene.actions() for a in ours)
    assert not backup.has_backup(bpy.data.actions["HeadTurn"])


def test_an_edit_to_an_attribute_overlap_kept_is_caught(work):
    """An offset writes only positions and handles; the interpolation it kept is checked against the originals."""
    _apply(work)
    bpy.ops.wm.open_mainfile(filepath=str(work / "out.blend"), load_ui=False)
    fc = next(f for f in _fcurves(bpy.data.actions["HeadTurn"]) if f.data_path == 'pose.bones["chain.003"].rotation_euler')
    fc.keyframe_points[1].interpolation = "CONSTANT"
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "out.blend"))
    result = CliRunner().invoke(cli, ["reset", str(work / "out.blend"), "-o", str(work / "r.blend")])
    assert result.exit_code == EXIT_FAILED
    assert 'pose.bones["chain.003"].rotation_euler[0]' in result.output and "(handles or interpolation)" in result.output


def test_deleted_originals_are_a_clear_error(work):
    _apply(work)
    bpy.ops.wm.open_mainfile(filepath=str(work / "out.blend"), load_ui=False)
    bpy.data.actions.remove(bpy.data.actions[".overlap.HeadTurn"])
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "out.blend"))
    before = (work / "out.blend").read_bytes()
    result = CliRunner().invoke(cli, ["reset", str(work / "out.blend"), "-o", str(work / "r.blend")])
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert result.exit_code == EXIT_FAILED and len(lines) == 1 and "Traceback" not in result.output
    assert "originals of action 'HeadTurn'" in lines[0] and "deleted" in lines[0]
    assert lines[0].startswith(f"overlap: error: {work / 'out.blend'}: ")  # names the file
    assert (work / "out.blend").read_bytes() == before and not (work / "r.blend").exists()


def _save_schema1_backup(action, fcurves) -> None:
    """What overlap wrote before it kept the originals as an action copy (schema 1): the key arrays themselves,
    concatenated per attribute, and each curve's settings, in the action's ID property."""
    keys = [read_keys(fc) for fc in fcurves]
    data = {
        "schema": backup.SCHEMA_ARRAYS, "tool_version": "0.1.0", "slot": "",
        "paths": "\n".join(fc.data_path for fc in fcurves), "indices": [fc.array_index for fc in fcurves],
        "counts": [len(k["co"]) for k in keys],
        "color": np.array([tuple(fc.color) for fc in fcurves], dtype=np.float64).ravel().tolist(),
        "keys": {}, "created_paths": "", "created_indices": [], "created_groups": "",
    }
    if compat.LAYERED:
        data["slot"] = action.slots[0].identifier
    for name in backup.STRING_SETTINGS:
        data[name] = "\n".join(getattr(fc, name) for fc in fcurves)
    for name in backup.BOOL_SETTINGS:
        data[name] = [int(getattr(fc, name)) for fc in fcurves]
    for name, (_width, dtype) in KEY_FIELDS.items():
        joined = np.concatenate([k[name].ravel() for k in keys])
        data["keys"][name] = np.ascontiguousarray(joined, dtype=np.float64 if dtype == np.float64 else np.int32)
    action[backup.PROP] = data


def test_a_schema_1_file_still_resets_exactly_and_reapplies(work):
    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    action = bpy.data.actions["HeadTurn"]
    chosen = [fc for fc in _fcurves(action) if fc.data_path.startswith('pose.bones["chain.00')]
    _save_schema1_backup(action, chosen)
    for fc in chosen:  # what that overlap's apply did: keys moved, a setting changed
        for point in fc.keyframe_points:
            point.co.x += 3.0
            point.handle_left.x += 3.0
            point.handle_right.x += 3.0
        fc.extrapolation = "LINEAR"
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "old.blend"))

    assert CliRunner().invoke(cli, ["reset", str(work / "old.blend"), "-o", str(work / "r.blend")]).exit_code == 0
    original, restored = file_curves(work / "shot.blend"), file_curves(work / "r.blend")
    assert set(original) == set(restored)
    for key, keys in original.items():
        assert all(np.array_equal(keys[n], restored[key][n]) for n in keys), key
    assert all(fc.extrapolation == "CONSTANT" for fc in _fcurves(bpy.data.actions["HeadTurn"]))

    (work / "again.yaml").write_text(yaml.safe_dump(chain5_config(input="old.blend", output="again.blend",
                                                                  pipeline=OFFSET)))
    report = apply(load_config(work / "again.yaml"), Paths(work / "old.blend", work / "again.blend", None))
    fresh = _apply(work)
    assert report["reapplied"] and report["totals"] == fresh["totals"]
    assert file_curves(work / "again.blend").keys() == file_curves(work / "out.blend").keys()


def test_keys_read_together_are_the_keys_read_one_by_one(work):
    """``LazyKeys.read_together`` (an offset reads a rig's handles so) gives each curve its own arrays: what
    reading it alone gives, for curves with different key counts, some attributes already read."""
    from overlap_cli.blend.fcurves import lazy_keys, read_field
    from overlap_cli.curves import LazyKeys

    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    fcurves = [fc for action in bpy.data.actions for fc in _fcurves(action) if len(fc.keyframe_points)]
    assert len({len(fc.keyframe_points) for fc in fcurves}) > 1
    keys = [lazy_keys(fc, {"co": read_field(fc, "co")}) for fc in fcurves]
    keys[0]["handle_left"]  # read already: kept as it is
    first = keys[0]["handle_left"]
    LazyKeys.read_together(keys + [{"co": np.zeros((1, 2))}], ("co", "handle_left", "handle_right", "easing"))
    assert keys[0]["handle_left"] is first
    for fc, k in zip(fcurves, keys):
        for name in ("co", "handle_left", "handle_right", "easing"):
            assert k.has_read(name)
            assert np.array_equal(k[name], read_field(fc, name)) and k[name].dtype == read_field(fc, name).dtype


def test_the_key_range_from_frames_already_read_is_blenders(work):
    """``nla.key_range`` with some F-Curves' key frames given (a run has read its chains' keys) is Blender's own
    range over all of them: the earliest key on a curve not read, the latest on one read."""
    from overlap_cli.blend import nla
    from overlap_cli.blend.fcurves import read_field_flat

    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    action = bpy.data.actions[0]
    slot = action.slots[0] if compat.LAYERED else None
    fcurves = [fc for fc in _fcurves(action) if len(fc.keyframe_points)]
    read, others = fcurves[: len(fcurves) // 2], fcurves[len(fcurves) // 2:]
    read[-1].keyframe_points.insert(400.0, 0.0)
    others[0].keyframe_points.insert(-30.0, 0.0)
    frames = read_field_flat(read, "co", [len(fc.keyframe_points) for fc in read])[:, 0]
    assert nla.key_range(action, slot, frozenset(read), frames) == nla.key_range(action, slot) == (-30.0, 400.0)
