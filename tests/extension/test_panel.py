"""The panel's settings come from the pass table; the extension registers and unregisters cleanly."""

from __future__ import annotations

import dataclasses
import importlib

import bpy
import numpy as np
import pytest

from overlap_cli.passes import PASSES


@pytest.fixture
def parts(extension):
    name = extension.__name__
    return (importlib.import_module(f"{name}.overlap_cli.addon.configs"),
            importlib.import_module(f"{name}.overlap_cli.addon.panel"))


def test_the_panel_is_in_the_3d_view_sidebar_animation_tab(extension):
    panel = bpy.types.VIEW3D_PT_overlap
    assert (panel.bl_space_type, panel.bl_region_type, panel.bl_category) == ("VIEW_3D", "UI", "Animation")
    assert {"REGISTER", "UNDO"} <= set(bpy.types.OVERLAP_OT_apply.bl_options)
    assert {"REGISTER", "UNDO"} <= set(bpy.types.OVERLAP_OT_reset.bl_options)
    assert "UNDO" not in bpy.types.OVERLAP_OT_evaluate.bl_options  # it changes nothing


@pytest.mark.parametrize("pass_name", list(PASSES))
def test_every_parameter_shows_with_its_unit_range_and_default(parts, pass_name):
    configs, panel = parts
    group = getattr(bpy.context.scene.overlap, f"params_{pass_name}")
    rna = group.bl_rna.properties
    params = configs.panel_params(pass_name)
    assert [p.name for p in params] == [f.name for f in dataclasses.fields(PASSES[pass_name].params)]
    for p in params:
        prop = rna[f"use_{p.name}" if p.kind == "record" else p.name]
        if p.kind in ("number", "pair"):
            assert prop.type == "FLOAT"
            assert p.unit in prop.name and p.unit in prop.description
            if p.low is not None:
                assert prop.hard_min == pytest.approx(p.low)
            if p.high is not None:
                assert prop.hard_max == pytest.approx(p.high)
            if p.default is not None:
                assert getattr(group, p.name) == pytest.approx(np.float32(p.default))
        elif p.kind == "choice":
            assert [item.identifier for item in prop.enum_items] == list(p.choices)
            assert getattr(group, p.name) == p.default
    main, options = panel.param_rows(pass_name, group)
    drawn = [name for row in main + options for name, _ in row]
    assert set(drawn) <= set(rna.keys())  # the panel draws only properties that exist
    assert {p.name for p in params if p.kind != "record"} <= set(drawn)  # and every parameter


def test_a_preset_sets_the_parameters(extension):
    group = bpy.context.scene.overlap.params_msd
    group.preset = "hair"
    assert (group.k, group.m, group.d) == pytest.approx((np.float32(0.2), 0.5, np.float32(0.15)))
    dynamics = bpy.context.scene.overlap.params_dynamics
    dynamics.preset = "hair"  # stiffness 0.5 -> 0.2 down the chain
    assert dynamics.stiffness_taper and (dynamics.stiffness, dynamics.stiffness_tip) == pytest.approx((0.5, 0.2))
    dynamics.preset = "NONE"
    assert not dynamics.stiffness_taper and dynamics.stiffness == pytest.approx(1.0)


def test_disabling_unregisters_everything(extension, capfd):
    command = importlib.import_module(f"{extension.__name__}.overlap_cli.addon.command")
    import addon_utils  # (importable once bpy is)

    handle = command._handle
    assert handle is not None
    addon_utils.disable(extension.__name__, default_set=True)
    names = ["OVERLAP_OT_apply", "OVERLAP_OT_reset", "OVERLAP_OT_evaluate", "OVERLAP_OT_export_config",
             "VIEW3D_PT_overlap", "OVERLAP_PG_settings", "OVERLAP_PG_results", "OVERLAP_PG_line",
             *(f"OVERLAP_PG_{name}" for name in PASSES)]
    assert [n for n in names if hasattr(bpy.types, n)] == []
    assert not hasattr(bpy.types.Scene, "overlap") and not hasattr(bpy.types.WindowManager, "overlap_results")
    with pytest.raises(ValueError, match="already been removed"):
        bpy.utils.unregister_cli_command(handle)  # the command went with the extension
    capfd.readouterr()
    first = bpy.utils.register_cli_command("overlap", lambda argv: 0)  # the id is free: no duplicate warning
    second = bpy.utils.register_cli_command("overlap", lambda argv: 0)  # (and a duplicate would be noticed)
    for h in (first, second):
        bpy.utils.unregister_cli_command(h)
    said = "".join(capfd.readouterr())
    assert said.count('duplicate command "overlap"') == 1
