"""Issue 21, the state overlap keeps in a file: several chains on one action are one run (case 1); a copy of a
processed action is the animator's, never reset nor restored (case 2); ``check`` notices that the body a dynamics
chain follows changed (case 3); the hand edits discarded or refused are named, all of them (case 12).

Real bpy, real .blend files written and read back."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from helpers import chain5_config, file_curves

bpy = pytest.importorskip("bpy")
import scenes  # noqa: E402

from overlap_cli.blend import compat  # noqa: E402
from overlap_cli.cli import cli  # noqa: E402
from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.errors import EXIT_FAILED, EXIT_OK  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

PROCESSED = ('pose.bones["chain.003"].rotation_euler', 0)


def _run(*args):
    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    return result


def _apply(config_path):
    cfg = load_config(config_path)
    return apply(cfg, Paths(cfg.input, cfg.output, cfg.report))


def _fcurves(action):
    return compat.action_fcurves(action, action.slots[0] if compat.LAYERED and len(action.slots) else None)


def _edit(path, edit):
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    edit()
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


def _move_key(action_name, target=PROCESSED, index=40, delta=0.25):
    fc = next(f for f in _fcurves(bpy.data.actions[action_name]) if (f.data_path, f.array_index) == target)
    fc.keyframe_points[index].co.y += delta


def _write(work, name, **overrides):
    path = work / name
    path.write_text(yaml.safe_dump(chain5_config(**overrides), sort_keys=False))
    return path


# --------------------------------------------------------------------------- case 1: chains of one action, one run
@pytest.mark.parametrize("written", ["action", "armature"])
def test_two_chains_on_one_action_named_two_ways_are_both_processed(work, written):
    """One chain names the action (or the armature), the other takes the default: the same action, one run."""
    chains = {"low": {"bones": ["chain.000", "chain.001"]}, "high": {"bones": ["chain.002", "chain.003", "chain.004"]}}
    chains["low"][written] = "HeadTurn" if written == "action" else "Rig"
    pipeline = [{"pass": "offset", "falloff": "linear", "base_delay": 2.0, "chains": ["low", "high"]}]
    config = chain5_config(chains=chains, pipeline=pipeline)
    del config["action"]  # the default: the armature's active action, HeadTurn
    if written == "armature":
        del config["armature"]  # the default: the file's only armature
    (work / "shot.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    report = _apply(work / "shot.yaml")
    assert not report.get("reapplied"), report["warnings"]
    assert not any("already processed" in w for w in report["warnings"]), report["warnings"]
    assert len(report["armatures"]) == 1 and sorted(report["armatures"][0]["chains"]) == ["high", "low"]
    before, after = file_curves(work / "shot.blend"), file_curves(work / "out.blend")
    for bone in ("chain.003", "chain.004"):  # the second chain's result is kept (its root is not delayed)
        key = ("HeadTurn", f'pose.bones["{bone}"].rotation_euler', 0)
        assert not np.array_equal(before[key]["co"], after[key]["co"]), bone
    assert report["chains"]["high"]["keys_after"] == report["chains"]["high"]["keys_before"]
    result = _run("check", work / "shot.yaml", work / "out.blend")
    assert result.exit_code == EXIT_OK and result.stdout.startswith("up to date"), result.stdout


# --------------------------------------------------------------------------- case 2: copies are the animator's
@pytest.fixture
def processed(work):
    """``work/out.blend``: HeadTurn with msd on the neck chain, as overlap wrote it."""
    _write(work, "shot.yaml", pipeline=[{"pass": "msd", "preset": "hair"}])
    result = _run("apply", work / "shot.yaml", "-q")
    assert result.exit_code == 0, result.output
    return work / "out.blend"


def _copy_action(name="HeadTurn", copy_name="Keep", edit=True):
    def do():
        copy = bpy.data.actions[name].copy()
        copy.name = copy_name
        copy.use_fake_user = True
        if edit:
            _move_key(copy_name)
    return do


def test_reset_restores_only_the_action_overlap_wrote_not_a_copy(work, processed):
    _edit(processed, _copy_action())
    kept = {k: v for k, v in file_curves(processed).items() if k[0] == "Keep"}
    result = _run("reset", processed, "-o", work / "r.blend")
    assert result.exit_code == EXIT_OK, result.output
    assert "HeadTurn: restored" in result.stdout and "Keep" not in result.stdout, result.stdout
    after = file_curves(work / "r.blend")
    for key, keys in kept.items():  # the copy, hand edit and all, is as the animator left it
        assert all(np.array_equal(keys[n], after[key][n]) for n in keys), key
    original = file_curves(work / "shot.blend")
    assert all(np.array_equal(original[k]["co"], after[k]["co"]) for k in original)
    # nothing of overlap is left: not the originals (a copy's data pointed at them) nor the copy's stale data
    bpy.ops.wm.open_mainfile(filepath=str(work / "r.blend"), load_ui=False)
    assert sorted(a.name for a in bpy.data.actions if a.name.startswith(".overlap")) == []
    assert [a.name for a in bpy.data.actions if "overlap" in a.keys()] == []


def test_discard_edits_never_reverts_a_copy_and_naming_the_copy_is_refused(work, processed):
    _edit(processed, _copy_action())
    kept = {k: v for k, v in file_curves(processed).items() if k[0] == "Keep"}
    result = _run("reset", processed, "-o", work / "r.blend", "--discard-edits")
    assert result.exit_code == EXIT_OK, result.output
    after = file_curves(work / "r.blend")
    assert all(np.array_equal(kept[k]["co"], after[k]["co"]) for k in kept)
    before = processed.read_bytes()
    refused = _run("reset", processed, "-o", work / "r2.blend", "--action", "Keep")
    assert refused.exit_code == EXIT_FAILED and "copy" in refused.output, refused.output
    assert len([ln for ln in refused.output.splitlines() if ln.strip()]) == 1, refused.output
    assert processed.read_bytes() == before and not (work / "r2.blend").exists()


def test_a_renamed_processed_action_is_still_reset(work, processed):
    def rename():
        bpy.data.actions["HeadTurn"].name = "HeadTurnFinal"
        _copy_action("HeadTurnFinal", "HeadTurnFinal.copy", edit=False)()
    _edit(processed, rename)
    result = _run("reset", processed, "-o", work / "r.blend")
    assert result.exit_code == EXIT_OK, result.output
    assert "HeadTurnFinal: restored" in result.stdout and "copy" not in result.stdout, result.stdout
    original, after = file_curves(work / "shot.blend"), file_curves(work / "r.blend")
    for (action, path, index), keys in original.items():
        if action == "HeadTurn":
            assert np.array_equal(keys["co"], after[("HeadTurnFinal", path, index)]["co"])


def test_apply_on_a_copy_starts_from_the_copy_as_it_is(work, processed):
    """The copy is a new animation: its keys (overlap's result, then edited) are the input, not the originals."""
    _edit(processed, _copy_action())
    copied = file_curves(processed)
    _write(work, "copy.yaml", input="out.blend", output="copy.blend", report="copy.json", action="Keep",
           pipeline=[{"pass": "offset", "falloff": "linear", "base_delay": 2.0}])
    report = _apply(work / "copy.yaml")
    assert not report.get("reapplied")
    assert any("'Keep'" in w and "copy" in w for w in report["warnings"]), report["warnings"]
    after = file_curves(work / "copy.blend")
    for key, keys in copied.items():
        if key[0] == "HeadTurn":  # the action overlap wrote, untouched
            assert np.array_equal(keys["co"], after[key]["co"]), key
    # reset of the copy's run gives the copy back as it was (edit included), and HeadTurn stays processed
    result = _run("reset", work / "copy.blend", "-o", work / "r.blend", "--action", "Keep")
    assert result.exit_code == EXIT_OK, result.output
    reset = file_curves(work / "r.blend")
    for key, keys in copied.items():
        assert np.array_equal(keys["co"], reset[key]["co"]), key
    check = _run("check", work / "shot.yaml", work / "r.blend")
    assert check.exit_code == EXIT_OK, check.stdout
    copy_check = _run("check", work / "copy.yaml", processed)  # the copy, with the data it came with
    assert copy_check.exit_code == EXIT_FAILED, copy_check.stdout
    assert copy_check.stdout.startswith("not processed") and "a copy of action 'HeadTurn'" in copy_check.stdout


# --------------------------------------------------------------------------- case 3: check sees the body change
SPHERE = {"bone": "body", "offset": [0.0, -0.12, -0.45], "radius": 0.12}


@pytest.fixture(scope="module")
def tail_blend(tmp_path_factory):
    return scenes.build_swing_tail(tmp_path_factory.mktemp("tail") / "tail24.blend", 24)


def _tail_config(folder, src, out, name="tail.yaml"):
    path = folder / name
    path.write_text(yaml.safe_dump({
        "input": str(src), "output": str(out), "report": str(out.with_suffix(".json")),
        "chains": {"tail": {"bones": scenes.TAIL4}}, "colliders": {"hips": [SPHERE]},
        "pipeline": [{"pass": "dynamics", "stiffness": [0.8, 0.4], "drag": 0.15, "gravity": 1.5,
                      "colliders": ["hips"]}]}, sort_keys=False))
    return path


def _jump():
    fc = next(f for f in _fcurves(bpy.data.actions["Swing"]) if f.data_path == 'pose.bones["body"].location')
    fc.keyframe_points[2].co.y += 0.5
    fc.update()


def _constrain():
    con = bpy.data.objects["Rig"].pose.bones["body"].constraints.new("LIMIT_LOCATION")
    con.use_max_x, con.max_x = True, 0.1
    con.owner_space = "LOCAL"


def _drive():
    fc = bpy.data.objects["Rig"].driver_add("location", 2)
    fc.driver.type = "SCRIPTED"
    fc.driver.expression = "frame / 100"  # the whole rig rises as it plays
    fc.driver.use_self = False


@pytest.mark.parametrize("change", [_jump, _constrain, _drive], ids=["keys", "constraint", "driver"])
def test_check_says_a_dynamics_result_is_stale_once_the_body_it_follows_changed(tmp_path, tail_blend, change):
    shot = tmp_path / "shot.blend"
    shutil.copy(tail_blend, shot)
    out = tmp_path / "out.blend"
    config = _tail_config(tmp_path, shot, out)
    _apply(config)
    fresh = _run("check", config, out)
    assert fresh.exit_code == EXIT_OK and fresh.stdout.startswith("up to date"), fresh.stdout
    _edit(out, change)
    stale = _run("check", config, out)
    assert stale.exit_code == EXIT_FAILED, stale.stdout
    assert "dynamics" in stale.stdout and "re-apply" in stale.stdout, stale.stdout
    # and it is: re-applying writes another tail
    again = tmp_path / "again.blend"
    _apply(_tail_config(tmp_path, out, again, "again.yaml"))
    first, second = file_curves(out), file_curves(again)
    tail = [k for k in first if k[0] == "Swing" and "tail." in k[1]]
    assert any(not np.array_equal(first[k]["co"], second[k]["co"]) for k in tail)
    assert _run("check", tmp_path / "again.yaml", again).exit_code == EXIT_OK


def test_check_of_an_unchanged_dynamics_file_saved_again_is_up_to_date(tmp_path, tail_blend):
    shot = tmp_path / "shot.blend"
    shutil.copy(tail_blend, shot)
    out = tmp_path / "out.blend"
    config = _tail_config(tmp_path, shot, out)
    _apply(config)
    _edit(out, lambda: None)  # opened and saved by Blender, nothing changed
    result = _run("check", config, out)
    assert result.exit_code == EXIT_OK and result.stdout.startswith("up to date"), result.stdout


# --------------------------------------------------------------------------- case 12: every edit is named
def test_reset_discard_edits_says_on_stderr_what_it_threw_away(work, processed):
    _edit(processed, lambda: _move_key("HeadTurn"))
    result = _run("reset", processed, "-o", work / "r.blend", "--discard-edits")
    assert result.exit_code == EXIT_OK, result.output
    assert "discarded hand edits" in result.stderr and f"{PROCESSED[0]}[0] (keys at frames 41)" in result.stderr


@pytest.fixture
def two_processed(work):
    """``work/out.blend``: HeadTurn and BowRise both processed (two armatures' worth: BowRise on a second rig)."""
    def second_rig():
        rig = bpy.data.objects["Rig"]
        other = rig.copy()
        other.name = "Rig2"
        other.animation_data.action = None
        bpy.context.scene.collection.objects.link(other)
        compat.assign_action(other, bpy.data.actions["BowRise"])
    _edit(work / "shot.blend", second_rig)
    chains = {"neck": {"root": "chain.000"}, "spine": {"root": "chain.000", "armature": "Rig2", "action": "BowRise"}}
    _write(work, "two.yaml", chains=chains, pipeline=[{"pass": "msd", "preset": "hair"}])
    result = _run("apply", work / "two.yaml", "-q")
    assert result.exit_code == 0, result.output
    return work / "out.blend"


def test_every_edited_action_is_named_by_reset_and_apply(work, two_processed):
    _edit(two_processed, lambda: (_move_key("HeadTurn"), _move_key("BowRise", index=30)))
    before = two_processed.read_bytes()
    result = _run("reset", two_processed, "-o", work / "r.blend")
    assert result.exit_code == EXIT_FAILED, result.output
    assert "'HeadTurn'" in result.output and "'BowRise'" in result.output, result.output
    assert len([ln for ln in result.output.splitlines() if ln.strip()]) == 1, result.output
    chains = {"neck": {"root": "chain.000"}, "spine": {"root": "chain.000", "armature": "Rig2", "action": "BowRise"}}
    _write(work, "again.yaml", input="out.blend", output="again.blend", report="again.json", chains=chains,
           pipeline=[{"pass": "msd", "preset": "hair"}])
    result = _run("apply", work / "again.yaml")
    assert result.exit_code == EXIT_FAILED, result.output
    assert "'HeadTurn'" in result.output and "'BowRise'" in result.output, result.output
    assert two_processed.read_bytes() == before
    assert not (work / "r.blend").exists() and not (work / "again.blend").exists()


# --------------------------------------------------------------------------- case 3: what else a run read
def test_check_says_stale_when_the_frame_range_or_rate_a_run_used_changed(work, processed):
    def longer():  # a key on another channel past the end: a re-apply's msd keys more frames
        fc = _fcurves(bpy.data.actions["HeadTurn"]).new('pose.bones["chain.000"].location', index=2)
        fc.keyframe_points.insert(1, 0.0)
        fc.keyframe_points.insert(150, 0.0)
    config = _write(work, "check.yaml", pipeline=[{"pass": "msd", "preset": "hair"}])
    assert _run("check", config, processed).exit_code == EXIT_OK
    shutil.copy(processed, work / "longer.blend")
    _edit(work / "longer.blend", longer)
    result = _run("check", config, work / "longer.blend")
    assert result.exit_code == EXIT_FAILED and "frame range is 1-150 now, it was 1-120" in result.stdout, result.stdout
    _edit(processed, lambda: setattr(bpy.context.scene.render, "fps", 30))
    result = _run("check", config, processed)
    assert result.exit_code == EXIT_FAILED and "30 fps, it was 24" in result.stdout, result.stdout


@pytest.mark.parametrize("pipeline", [[{"pass": "offset", "falloff": "linear", "base_delay": 6.0}],
                                      [{"pass": "overshoot", "preset": "hard"}]], ids=["offset", "overshoot"])
def test_the_range_before_is_what_a_reset_gives(work, pipeline):
    """``frame_range_before`` reckons the originals' range without a reset: the same as a reset's, on passes that
    move keys past the end (offset) or add some (overshoot)."""
    from overlap_cli.blend import backup, scene

    _write(work, "shot.yaml", pipeline=pipeline)
    assert _run("apply", work / "shot.yaml", "-q").exit_code == EXIT_OK
    bpy.ops.wm.open_mainfile(filepath=str(work / "out.blend"), load_ui=False)
    action = bpy.data.actions["HeadTurn"]
    reckoned, now = backup.frame_range_before(action), scene.action_frame_range(action)
    backup.restore_backup(action)
    assert reckoned == scene.action_frame_range(action) == (1, 120)
    assert pipeline[0]["pass"] != "offset" or now != reckoned  # the output's range differs: a real test


def test_a_file_from_before_the_pointer_back_still_tells_a_copy(work, processed):
    """Backups written before overlap pointed back from the originals (their name there) still tell a copy."""
    def legacy():
        originals = bpy.data.actions["HeadTurn"]["overlap"]["originals"]
        originals["overlap_originals_of"] = "HeadTurn"
        _copy_action()()
    _edit(processed, legacy)
    result = _run("reset", processed, "-o", work / "r.blend")
    assert result.exit_code == EXIT_OK and "Keep" not in result.stdout, result.output


def _new_curve(path, index, frames=(1, 60), values=(0.0, 0.3)):
    def add():
        fc = _fcurves(bpy.data.actions["HeadTurn"]).new(path, index=index)
        for frame, value in zip(frames, values):
            fc.keyframe_points.insert(frame, value)
    return add


def test_check_says_stale_when_a_channel_a_pass_works_on_appears_or_a_kept_one_moves(work):
    """Offset keeps the chain's root as it is (no delay): moving its keys, or keying another rotation of a chain
    bone, changes what a re-apply reads; keying the bone's scale (the pass works on rotations only) does not.
    (A kept channel that moved is stale however the passes treat it: offset would keep the root as it is again,
    but a pass that left a flat curve alone would not: check errs on the side of "re-apply".)"""
    config = _write(work, "shot.yaml", pipeline=[{"pass": "offset", "falloff": "linear", "base_delay": 2.0,
                                                  "channels": ["rotation_euler"]}])
    assert _run("apply", config, "-q").exit_code == EXIT_OK
    out = work / "out.blend"
    assert _run("check", config, out).exit_code == EXIT_OK
    for name, change, stale in [
            ("scale", _new_curve('pose.bones["chain.002"].scale', 1, values=(1.0, 1.2)), False),
            ("rotation", _new_curve('pose.bones["chain.002"].rotation_euler', 1), True),
            ("root", lambda: _move_key("HeadTurn", ('pose.bones["chain.000"].rotation_euler', 0), 1), True)]:
        changed = work / f"{name}.blend"
        shutil.copy(out, changed)
        _edit(changed, change)
        result = _run("check", config, changed)
        assert (result.exit_code == EXIT_FAILED) == stale, (name, result.stdout)
        if stale:
            assert "re-apply" in result.stdout, result.stdout


# --------------------------------------------------------------------------- check after an apply that changed nothing
def test_check_after_an_apply_that_changed_nothing_is_up_to_date_and_a_change_to_make_is_not(work):
    """An offset with no delay changes nothing and leaves no record; re-applying writes the same (nothing), so
    `check` says up to date. The same file with a config that would change it is "not processed"."""
    _write(work, "still.yaml", pipeline=[{"pass": "offset", "preset": "linear", "base_delay": 0}])
    result = _run("apply", work / "still.yaml", "-q")
    assert result.exit_code == EXIT_OK, result.output
    check = _run("check", work / "still.yaml", work / "out.blend")
    assert check.exit_code == EXIT_OK and check.stdout.startswith("up to date"), check.output
    _write(work, "moving.yaml", pipeline=[{"pass": "offset", "preset": "linear"}])
    check = _run("check", work / "moving.yaml", work / "out.blend")
    assert check.exit_code == EXIT_FAILED and check.stdout.startswith("not processed"), check.output
