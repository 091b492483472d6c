"""The panel's "Fit to Action…" (``overlap.fit``) on the open file, against ``overlap fit`` on the same file and
the panel's settings saved as a config: the same fitted values, shown in the panel; the file is left as it was."""

from __future__ import annotations

import json

import bpy
import pytest
from helpers import curves_in_memory
from helpers import run_overlap as overlap

CHAIN5 = [f"chain.{i:03d}" for i in range(5)]
SEARCH = ["--params", "k,d", "--evaluations", "120", "--starts", "4"]


def test_fit_shows_the_values_overlap_fit_finds(extension, chain5_shot, tmp_path):
    bpy.ops.wm.open_mainfile(filepath=str(chain5_shot), load_ui=False)
    rig = bpy.data.objects["Rig"]
    bpy.context.view_layer.objects.active = rig
    on_pose = "select" in bpy.types.PoseBone.bl_rna.properties
    for bone in rig.data.bones:
        (rig.pose.bones[bone.name] if on_pose else bone).select = bone.name in CHAIN5
    settings = bpy.context.scene.overlap
    settings.pass_name = "msd"
    settings.params_msd.preset = "hair"
    settings.reference_action = "HeadTurn_ref"
    assert bpy.ops.overlap.export_config(filepath=str(tmp_path / "panel.yaml")) == {"FINISHED"}
    before = curves_in_memory()
    assert bpy.ops.overlap.fit(params="k,d", evaluations=120) == {"FINISHED"}
    assert curves_in_memory().keys() == before.keys()  # no action left behind, none changed
    assert all(all((a == b).all() for a, b in zip(before[c].values(), curves_in_memory()[c].values()))
               for c in before)
    cli = overlap("fit", tmp_path / "panel.yaml", "-i", chain5_shot, "--reference-action", "HeadTurn_ref",
                  *SEARCH, "--json")
    assert cli.returncode == 0, cli.stderr
    report = json.loads(cli.stdout)
    values = {p["param"]: p["value"] for p in report["params"]}
    assert (settings.params_msd.k, settings.params_msd.d) == pytest.approx((values["k"], values["d"]), rel=1e-6)
    assert settings.params_msd.m == pytest.approx(0.5)  # the preset's, not fitted
    summary = bpy.context.window_manager.overlap_results.summary
    assert f"MSDeval {report['msdeval_start']:.6g} -> {report['msdeval']:.6g}" in summary


def test_fit_errors_are_one_line(extension, chain5_shot):
    bpy.ops.wm.open_mainfile(filepath=str(chain5_shot), load_ui=False)
    bpy.context.view_layer.objects.active = bpy.data.objects["Rig"]
    bpy.context.scene.overlap.reference_action = ""
    with pytest.raises(RuntimeError) as caught:
        bpy.ops.overlap.fit()
    message = str(caught.value).strip()
    assert "\n" not in message and "name a reference action" in message
