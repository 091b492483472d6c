"""The sidebar panel: 3D View > Sidebar > Animation > Overlap, for the active armature.

The chain (the selected bones, or a config file's chain), the pass, its preset and parameters (from the pass
table, units in the labels, ranges as limits and in the tooltips), Apply / Reset / Save Config, and Evaluate
against a reference action with the MSDeval it gives.
"""

import bpy

from ..blend import compat
from . import configs, operators


def param_rows(pass_name: str, group) -> tuple[list[list[tuple[str, bool]]], list[list[tuple[str, bool]]]]:
    """The pass's parameters as rows of ``(property, enabled)``: the paper's parameters, then the options."""
    main, options = [], []
    for p in configs.panel_params(pass_name):
        if p.kind == "number" and p.optional:
            row = [(f"use_{p.name}", True), (p.name, getattr(group, f"use_{p.name}"))]
        elif p.kind == "pair":
            row = [(p.name, True), (f"{p.name}_tip", getattr(group, f"{p.name}_taper")), (f"{p.name}_taper", True)]
        elif p.kind == "record":  # its toggle, then a row per field
            on = getattr(group, f"use_{p.name}")
            rows = [[(f"use_{p.name}", True)]] + [[(f"{p.name}_{f.name}", on)] for f in configs.record_params(p)]
            (options if p.option else main).extend(rows)
            continue
        else:
            row = [(p.name, True)]
        (options if p.option else main).append(row)
    return main, options


def _draw_rows(layout, group, rows) -> None:
    for row in rows:
        line = layout.row(align=True)
        for name, enabled in row:
            cell = line.row(align=True)
            cell.enabled = enabled
            cell.prop(group, name)


def _chain_preview(ob) -> str:
    parents = {b.name: (b.parent.name if b.parent else None) for b in ob.data.bones}
    try:
        return " > ".join(configs.chain_from_selection(compat.selected_bones(ob), parents, ob.name))
    except Exception as exc:  # a user error, shown as the preview
        return getattr(exc, "message", str(exc))


class VIEW3D_PT_overlap(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Animation"
    bl_label = "Overlap"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.overlap
        ob = context.active_object
        if ob is None or ob.type != "ARMATURE":
            layout.label(text="Make an armature active", icon="INFO")
            return
        anim = ob.animation_data
        action = anim.action if anim is not None else None
        layout.label(text=f"{ob.name} / {action.name if action else 'no active action'}"
                     + (" (processed)" if action is not None and "overlap" in action.keys() else ""),
                     icon="ARMATURE_DATA")

        box = layout.box()
        box.prop(settings, "config_path")
        box.prop(settings, "use_config")
        if not settings.use_config:
            box.row().prop(settings, "chain_source", expand=True)
            box.prop(settings, "chain")
            if settings.chain_source == "SELECTED":
                box.label(text=_chain_preview(ob))

            box = layout.box()
            box.prop(settings, "pass_name")
            group = getattr(settings, f"params_{settings.pass_name}")
            box.prop(group, "preset")
            main, options = param_rows(settings.pass_name, group)
            _draw_rows(box, group, main)
            if options:
                box.prop(settings, "show_options", icon="TRIA_DOWN" if settings.show_options else "TRIA_RIGHT")
                if settings.show_options:
                    _draw_rows(box, group, options)
            box.prop(settings, "presets_dir")
            row = box.row(align=True)
            row.prop(settings, "use_frame_range")
            sub = row.row(align=True)
            sub.enabled = settings.use_frame_range
            sub.prop(settings, "frame_start")
            sub.prop(settings, "frame_end")
            box.prop(settings, "cyclic")

        row = layout.row(align=True)
        row.operator(operators.OVERLAP_OT_apply.bl_idname, icon="PLAY")
        reset = row.operator(operators.OVERLAP_OT_reset.bl_idname, icon="LOOP_BACK")
        reset.action = action.name if action is not None else ""
        if not settings.use_config:
            row.operator(operators.OVERLAP_OT_export_config.bl_idname, icon="EXPORT", text="")
        layout.prop(settings, "discard_edits")

        box = layout.box()
        box.prop_search(settings, "reference_action", bpy.data, "actions")
        box.prop(settings, "reference_file")
        row = box.row(align=True)
        row.operator(operators.OVERLAP_OT_evaluate.bl_idname, icon="GRAPH")
        row.operator(operators.OVERLAP_OT_fit.bl_idname, icon="DRIVER")
        results = context.window_manager.overlap_results
        if results.has_msdeval:
            box.label(text=f"MSDeval {results.msdeval:.6g}: {results.msdeval_title}")
            for row in results.msdeval_bones:
                box.label(text=f"  {row.name}: {row.value:.6g}")
        if results.summary:
            layout.label(text=results.summary)
        for warning in results.warnings:
            layout.label(text=warning.name, icon="ERROR")


CLASSES = (VIEW3D_PT_overlap,)
