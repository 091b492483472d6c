"""The operators of the installed extension on the open file, against ``overlap apply`` on the same file and config.

Real bpy, real context: the armature is the active object, bones are selected, the panel's settings are the
scene's; the results are saved and compared key for key (every attribute, bit for bit) with the pip CLI's.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import bpy
import numpy as np
import pytest
import yaml
from helpers import curves_in_memory, file_curves
from helpers import run_overlap as overlap

from overlap_cli.blend import backup

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
CHAIN5 = [f"chain.{i:03d}" for i in range(5)]
VOLATILE = {"input", "output", "timings_s", "time_s", "peak_rss_mb", "path", "python"}


def open_file(path):
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)


def activate(name: str):
    ob = bpy.data.objects[name]
    bpy.context.view_layer.objects.active = ob
    return ob


def select(ob, names) -> None:
    """Select exactly ``names`` (Blender >= 5.0 keeps bone selection on the pose bone)."""
    on_pose = "select" in bpy.types.PoseBone.bl_rna.properties
    for bone in ob.data.bones:
        target = ob.pose.bones[bone.name] if on_pose else bone
        target.select = bone.name in names


def save_copy(path: Path) -> Path:
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    return path


def same_curves(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        a[k].keys() == b[k].keys() and all(np.asarray(a[k][f]).tobytes() == np.asarray(b[k][f]).tobytes()
                                           for f in a[k]) for k in a)


def digests(path: Path) -> dict:
    open_file(path)
    return {a.name: backup.backup_info(a)["config_digest"] for a in bpy.data.actions if backup.has_backup(a)}


def normalise(value):
    if isinstance(value, dict):
        return {k: normalise(v) for k, v in value.items() if k not in VOLATILE}
    if isinstance(value, list):
        return [normalise(v) for v in value]
    return value


PANEL_CASES = {
    "offset ease_out, base_delay 3.5": ("offset", "ease_out", {"base_delay": 3.5}, {"base_delay": 3.5}),
    "overshoot hard": ("overshoot", "hard", {}, {}),
    "msd hair cascade": ("msd", "hair", {"mode": "cascade"}, {"mode": "cascade"}),
    "msd no preset, k 0.3": ("msd", "NONE", {"k": 0.3, "d": 0.2}, {"k": 0.3, "d": 0.2}),
}


@pytest.mark.parametrize("case", PANEL_CASES)
def test_panel_apply_gives_exactly_the_cli_keys(extension, chain5_shot, tmp_path, case):
    pass_name, preset, values, written = PANEL_CASES[case]
    open_file(chain5_shot)
    select(activate("Rig"), CHAIN5)
    settings = bpy.context.scene.overlap
    settings.pass_name = pass_name
    group = getattr(settings, f"params_{pass_name}")
    group.preset = preset
    for name, value in values.items():
        setattr(group, name, value)
    assert bpy.ops.overlap.export_config(filepath=str(tmp_path / "panel.yaml")) == {"FINISHED"}
    assert bpy.ops.overlap.apply() == {"FINISHED"}
    save_copy(tmp_path / "operator.blend")

    step = yaml.safe_load((tmp_path / "panel.yaml").read_text())["pipeline"][0]
    assert step == {"pass": pass_name, **({"preset": preset} if preset != "NONE" else {}), **written}  # as typed
    cli = overlap("apply", tmp_path / "panel.yaml", "-i", chain5_shot, "-o", tmp_path / "cli.blend", "-q")
    assert cli.returncode == 0, cli.stderr
    result = file_curves(tmp_path / "operator.blend")
    assert same_curves(result, file_curves(tmp_path / "cli.blend"))
    assert not same_curves(result, file_curves(chain5_shot))  # the pass changed something
    assert digests(tmp_path / "operator.blend") == digests(tmp_path / "cli.blend")  # the same config


def test_panel_dynamics_on_a_config_chain_with_its_colliders(extension, fox_untailed_blend, tmp_path):
    """The chain and the collider groups come from a config file; the pass, preset and options from the panel."""
    shot = shutil.copy(fox_untailed_blend, tmp_path / "fox.blend")
    open_file(shot)
    ob = activate("root")
    ob.animation_data.action = bpy.data.actions["Run"]
    settings = bpy.context.scene.overlap
    settings.config_path = str(EXAMPLES / "fox_tail_dynamics.yaml")
    settings.chain_source, settings.chain, settings.pass_name = "CONFIG", "tail", "dynamics"
    group = settings.params_dynamics
    group.preset = "tail"
    group.colliders, group.cyclic = "legs", True
    assert bpy.ops.overlap.export_config(filepath=str(tmp_path / "panel.yaml")) == {"FINISHED"}
    assert bpy.ops.overlap.apply() == {"FINISHED"}
    save_copy(tmp_path / "operator.blend")
    cli = overlap("apply", tmp_path / "panel.yaml", "-i", shot, "-o", tmp_path / "cli.blend", "-q")
    assert cli.returncode == 0, cli.stderr
    result = file_curves(tmp_path / "operator.blend")
    assert same_curves(result, file_curves(tmp_path / "cli.blend"))
    assert len(result) > len(file_curves(shot))  # the unkeyed tail got its channels


def test_operator_with_a_config_file_matches_the_cli_report(extension, chain5_shot, tmp_path):
    """``overlap.apply(config=...)`` from a script: the same keys and the same report as ``overlap apply``."""
    config = tmp_path / "shot.yaml"
    config.write_text(yaml.safe_dump({
        "version": 1, "armature": "Rig", "action": "HeadTurn", "chains": {"neck": {"root": "chain.000"}},
        "reference": {"action": "HeadTurn_ref"},
        "pipeline": [{"pass": "offset", "preset": "linear"}, {"pass": "overshoot", "preset": "hard"}]}))
    open_file(chain5_shot)
    activate("Rig")
    assert bpy.ops.overlap.apply(config=str(config), report_path=str(tmp_path / "operator.json")) == {"FINISHED"}
    save_copy(tmp_path / "operator.blend")
    cli = overlap("apply", config, "-i", chain5_shot, "-o", tmp_path / "cli.blend", "--report", tmp_path / "cli.json")
    assert cli.returncode == 0, cli.stderr
    assert same_curves(file_curves(tmp_path / "operator.blend"), file_curves(tmp_path / "cli.blend"))
    ours, theirs = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("operator", "cli"))
    assert ours["msdeval"]["overall"] is not None
    assert normalise(ours) == normalise(theirs)


def test_reset_restores_the_originals(extension, chain5_shot, tmp_path):
    original = file_curves(chain5_shot)
    open_file(chain5_shot)
    select(activate("Rig"), CHAIN5)
    bpy.context.scene.overlap.params_offset.preset = "ease_in"
    assert bpy.ops.overlap.apply() == {"FINISHED"}
    assert backup.has_backup(bpy.data.actions["HeadTurn"])
    assert bpy.ops.overlap.reset(action="HeadTurn") == {"FINISHED"}
    assert not backup.has_backup(bpy.data.actions["HeadTurn"])
    assert bpy.context.window_manager.overlap_results.summary == "HeadTurn: restored 4 channels"  # the root bone keeps its timing
    assert same_curves(file_curves(save_copy(tmp_path / "reset.blend")), original)


def test_apply_is_one_undo_step(extension, chain5_shot):
    open_file(chain5_shot)
    select(activate("Rig"), CHAIN5)
    bpy.context.scene.overlap.pass_name = "msd"
    bpy.context.scene.overlap.params_msd.preset = "cloth"
    bpy.ops.ed.undo_push(message="before overlap")
    before = curves_in_memory()
    # undo=True: as the panel's button calls it (a script's call pushes no undo step unless asked)
    assert bpy.ops.overlap.apply("EXEC_DEFAULT", True) == {"FINISHED"}
    after = curves_in_memory()
    assert not same_curves(before, after)
    assert bpy.ops.ed.undo() == {"FINISHED"}  # one step back: before the apply, not halfway
    assert same_curves(curves_in_memory(), before)
    assert not backup.has_backup(bpy.data.actions["HeadTurn"])
    assert bpy.ops.ed.redo() == {"FINISHED"}
    assert same_curves(curves_in_memory(), after)


def test_evaluate_shows_the_msdeval_of_overlap_eval(extension, chain5_shot, tmp_path):
    open_file(chain5_shot)
    select(activate("Rig"), CHAIN5)
    bpy.context.scene.overlap.params_offset.preset = "linear"
    assert bpy.ops.overlap.apply() == {"FINISHED"}
    save_copy(tmp_path / "applied.blend")
    assert bpy.ops.overlap.evaluate(reference_action="HeadTurn_ref") == {"FINISHED"}
    results = bpy.context.window_manager.overlap_results
    cli = overlap("eval", tmp_path / "applied.blend", "--reference-action", "HeadTurn_ref", "--json")
    assert cli.returncode == 0, cli.stderr
    block = json.loads(cli.stdout)["msdeval"]
    assert results.has_msdeval and results.msdeval == pytest.approx(block["overall"], rel=1e-6)
    assert {r.name: r.value for r in results.msdeval_bones} == pytest.approx(block["bones"], rel=1e-6)


def error_of(call) -> str:
    with pytest.raises(RuntimeError) as caught:
        call()
    return str(caught.value).strip()


def test_errors_are_one_line_naming_what_and_where(extension, chain5_shot):
    open_file(chain5_shot)
    bpy.context.view_layer.objects.active = None
    message = error_of(lambda: bpy.ops.overlap.apply())
    assert "\n" not in message and "active object must be an armature" in message and "overlap" in message
    rig = activate("Rig")
    select(rig, [])
    message = error_of(lambda: bpy.ops.overlap.apply())
    assert "\n" not in message and "no bones selected" in message and "'Rig'" in message
    select(rig, CHAIN5)
    settings = bpy.context.scene.overlap
    settings.pass_name = "msd"
    settings.params_msd.d = 2.5  # outside the spring's stability region
    message = error_of(lambda: bpy.ops.overlap.apply())
    assert "\n" not in message and "overlap panel" in message and "pipeline[0]" in message
    assert "/tmp" not in message and "panel.yaml" not in message  # not the temporary file
    assert not backup.has_backup(bpy.data.actions["HeadTurn"])  # nothing was changed
    message = error_of(lambda: bpy.ops.overlap.reset(action="HeadTurn"))
    assert "nothing to reset" in message and "HeadTurn" in message


def test_selection_must_be_one_line(extension, fox_blend):
    open_file(fox_blend)
    rig = activate("root")
    select(rig, ["b_Tail01_012", "b_LeftLeg01_015"])  # two branches from the hips
    message = error_of(lambda: bpy.ops.overlap.apply())
    assert "branch" in message and "b_Tail01_012" in message and "b_LeftLeg01_015" in message


def test_the_chain_is_root_to_tip_by_hierarchy(extension, chain5_shot, tmp_path):
    """Selected in any order (here in reverse, and one bone left out), the chain is written root first."""
    open_file(chain5_shot)
    rig = activate("Rig")
    select(rig, ["chain.004", "chain.001", "chain.003"])
    assert bpy.ops.overlap.export_config(filepath=str(tmp_path / "panel.yaml")) == {"FINISHED"}
    chains = yaml.safe_load((tmp_path / "panel.yaml").read_text())["chains"]
    assert chains == {"chain": ["chain.001", "chain.003", "chain.004"]}
