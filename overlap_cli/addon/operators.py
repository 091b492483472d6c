"""``overlap.apply``, ``overlap.reset``, ``overlap.evaluate``, ``overlap.fit`` and ``overlap.export_config``.

They work on the open file through the CLI's engine (``live``) and config loader: the panel's settings become a
config's data (``configs.panel_config``) that ``config_from_mapping`` checks as ``load_config`` checks a file, so
the same settings give the same keys as ``overlap apply`` on that config. Each works from a script in background mode with the armature
as the active object (``bpy.ops.overlap.apply(config="shot.yaml")``). A user error is one line in Blender's report
(from a script: RuntimeError); apply and reset are one undo step each.
"""

import dataclasses
from pathlib import Path

import bpy
import yaml
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from ..blend.compat import selected_bones
from ..config import Reference, Yaml12Loader, config_from_mapping, load_config
from ..errors import InputError, OverlapError, UsageError
from ..report import write_report
from . import configs, live, props

PANEL = "overlap panel"  # how errors name the panel's settings (Config.path of the panel's config)


def _armature(context):
    ob = context.active_object
    if ob is None or ob.type != "ARMATURE":
        what = f"{ob.name!r} is a {ob.type.lower()}" if ob is not None else "nothing is active"
        raise InputError(f"the active object must be an armature ({what})", where="overlap")
    return ob


def _path(text: str) -> Path:
    return Path(bpy.path.abspath(text)).resolve()


def _read_yaml(path: Path) -> dict:
    load_config(path)  # the CLI's checks and messages for a bad file
    return yaml.load(path.read_text(encoding="utf-8"), Loader=Yaml12Loader) or {}  # as load_config reads it


def panel_config(context) -> dict:
    """The panel's settings as config data, for the active armature and its active action."""
    settings = context.scene.overlap
    ob = _armature(context)
    anim = ob.animation_data
    action = anim.action.name if anim is not None and anim.action is not None else None
    raw = _read_yaml(_path(settings.config_path)) if settings.config_path else {}
    if settings.chain_source == "CONFIG":
        if not settings.config_path:
            raise UsageError("'From config' needs a config file", where=PANEL)
        chain = configs.config_chain(raw, settings.chain, str(_path(settings.config_path)))
    else:
        parents = {b.name: (b.parent.name if b.parent else None) for b in ob.data.bones}
        chain = configs.chain_from_selection(selected_bones(ob), parents, f"armature {ob.name!r}")
    pass_name = settings.pass_name
    group = getattr(settings, f"params_{pass_name}")
    dirs = props.preset_dirs(settings)
    preset = props.presets_for(pass_name, dirs).get(group.preset)
    params = configs.overrides(pass_name, preset.params if preset else None, props.values(group, pass_name))
    return configs.panel_config(
        armature=ob.name, action=action, chain_name=settings.chain or "chain", chain=chain, pass_name=pass_name,
        preset=preset.name if preset else None, params=params,
        frame_range=(settings.frame_start, settings.frame_end) if settings.use_frame_range else None,
        cyclic=settings.cyclic, preset_dirs=tuple(str(d) for d in dirs), colliders=raw.get("colliders"))


def load_panel_config(context):
    """The panel's settings as a Config, checked as ``load_config`` checks a file (errors name ``PANEL``)."""
    return config_from_mapping(panel_config(context), name=PANEL, base=Path.cwd())


def file_config(context, path: str, presets: str = ""):
    """A config file as ``overlap apply`` reads it; with no ``armature:`` in a file of several armatures, the
    active one (the CLI would ask to name one)."""
    config = load_config(_path(path), (_path(presets),) if presets else ())
    named = config.armature or any(c.armature for c in config.chains.values())
    local = [o for o in bpy.data.objects if o.type == "ARMATURE" and o.library is None]
    if not named and len(local) > 1:
        config = dataclasses.replace(config, armature=_armature(context).name)
    return config


def _for_panel(message: str) -> str:
    return message.replace("pass --discard-edits", "tick 'Discard edits' (discard_edits=True)")


def _results(context):
    return context.window_manager.overlap_results


def _refresh(context) -> None:
    """Show the new keys at the current frame."""
    scene = context.scene
    scene.frame_set(scene.frame_current, subframe=scene.frame_subframe)


class _Operator:
    def fail(self, exc: OverlapError) -> set:
        """Report ``exc`` as one line; keep an undo step when the file already changed, so it can be undone."""
        changed = getattr(exc, "file_changed", False)
        message = _for_panel(str(exc)) + ("; the file changed before the error: undo to go back" if changed else "")
        self.report({"ERROR"}, message)
        return {"FINISHED"} if changed else {"CANCELLED"}

    def finish(self, context, summary: str, warnings: list[str]) -> set:
        """Show ``summary`` and ``warnings`` in the panel's results and Blender's reports."""
        results = _results(context)
        results.summary = summary
        results.warnings.clear()
        for warning in warnings:
            results.warnings.add().name = warning
            self.report({"WARNING"}, warning)
        self.report({"INFO"}, f"overlap: {summary}")
        return {"FINISHED"}


class OVERLAP_OT_apply(_Operator, bpy.types.Operator):
    """Apply the pass to the chain (or a config file's whole pipeline) on the open file, as overlap apply"""

    bl_idname = "overlap.apply"
    bl_label = "Apply"
    bl_options = {"REGISTER", "UNDO"}

    config: StringProperty(name="Config", subtype="FILE_PATH", options={"SKIP_SAVE"},
                           description="apply this config file instead of the panel's settings")
    presets: StringProperty(name="Presets", subtype="DIR_PATH", options={"SKIP_SAVE"},
                            description="with a config file: an extra presets folder (as --presets)")
    report_path: StringProperty(name="Report", subtype="FILE_PATH", options={"SKIP_SAVE"},
                                description="also write the JSON report here")
    discard_edits: BoolProperty(name="Discard edits", options={"SKIP_SAVE"},
                                description="re-apply even where processed channels were edited since")

    def execute(self, context):
        settings = context.scene.overlap
        try:
            if self.config:
                config = file_config(context, self.config, self.presets)
            elif settings.use_config:
                if not settings.config_path:
                    raise UsageError("'Whole config' needs a config file", where=PANEL)
                config = file_config(context, settings.config_path, settings.presets_dir)
            else:
                config = load_panel_config(context)
            report = live.apply(config, self.discard_edits or settings.discard_edits)
            if self.report_path:
                write_report(report, _path(self.report_path))
        except OverlapError as exc:
            return self.fail(exc)
        _refresh(context)
        t = report["totals"]
        return self.finish(context, f"{report['armature']} / {report['action']}: {t['chains']} chain(s), "
                                    f"{t['bones']} bones, {t['keys_before']} -> {t['keys_after']} keys",
                           report["warnings"])


class OVERLAP_OT_reset(_Operator, bpy.types.Operator):
    """Restore the original curves of the actions overlap processed and remove overlap's data, as overlap reset"""

    bl_idname = "overlap.reset"
    bl_label = "Reset"
    bl_options = {"REGISTER", "UNDO"}

    action: StringProperty(name="Action", options={"SKIP_SAVE"},
                           description="reset only this action (default: every action overlap processed)")
    discard_edits: BoolProperty(name="Discard edits", options={"SKIP_SAVE"},
                                description="reset even where processed channels were edited since")

    def execute(self, context):
        try:
            report = live.reset(self.action or None, self.discard_edits or context.scene.overlap.discard_edits)
        except OverlapError as exc:
            return self.fail(exc)
        _refresh(context)
        restored = report["restored"]
        _results(context).summary = "; ".join(f"{a}: restored {len(c)} channels" for a, c in restored.items())
        _results(context).warnings.clear()
        self.report({"INFO"}, f"overlap: {_results(context).summary}")
        return {"FINISHED"}


class OVERLAP_OT_evaluate(_Operator, bpy.types.Operator):
    """Score the active armature's action with MSDeval against a reference action, as overlap eval"""

    bl_idname = "overlap.evaluate"
    bl_label = "Evaluate"
    bl_options = {"REGISTER"}

    reference_action: StringProperty(name="Reference", options={"SKIP_SAVE"},
                                     description="the reference action (default: the panel's)")
    reference_file: StringProperty(name="From file", subtype="FILE_PATH", options={"SKIP_SAVE"},
                                   description="take the reference from this .blend")
    action: StringProperty(name="Action", options={"SKIP_SAVE"},
                           description="the action to score (default: the armature's active action)")
    frame_start: IntProperty(name="Start", options={"SKIP_SAVE"})
    frame_end: IntProperty(name="End", options={"SKIP_SAVE"}, description="with Start: whole frames (default: the "
                           "action's range)")

    def execute(self, context):
        settings = context.scene.overlap
        name = self.reference_action or settings.reference_action
        file = self.reference_file or (settings.reference_file if not self.reference_action else "")
        frames = None
        if self.frame_end or self.frame_start:
            frames = (self.frame_start, self.frame_end)
        elif settings.use_frame_range:
            frames = (settings.frame_start, settings.frame_end)
        try:
            if not name:
                raise UsageError("name a reference action", where="overlap evaluate")
            if frames and frames[1] <= frames[0]:
                raise UsageError(f"empty or reversed frame range {list(frames)}: end must be after start",
                                 where="overlap evaluate")
            report = live.evaluate(_armature(context), Reference(name, _path(file) if file else None),
                                   self.action or None, frames)
        except OverlapError as exc:
            return self.fail(exc)
        block = report["msdeval"]
        results = _results(context)
        results.has_msdeval = block["overall"] is not None
        results.msdeval = block["overall"] or 0.0
        results.msdeval_title = f"{report['action']} against {name}, frames {report['frame_range']}"
        results.msdeval_bones.clear()
        for bone, value in sorted(block["bones"].items()):
            row = results.msdeval_bones.add()
            row.name, row.value = bone, value if value is not None else 0.0
        overall = "-" if block["overall"] is None else f"{block['overall']:.6g}"
        missing = block["missing_in_reference"]
        self.report({"INFO"}, f"overlap: MSDeval {overall} ({results.msdeval_title})"
                    + (f"; missing in the reference: {', '.join(missing)}" if missing else ""))
        return {"FINISHED"}


class OVERLAP_OT_fit(_Operator, bpy.types.Operator):
    """Fit the pass's parameters to the reference action on the open file, as overlap fit: the panel gets the
    fitted values (the file is left as it was)"""

    bl_idname = "overlap.fit"
    bl_label = "Fit to Action…"
    bl_options = {"REGISTER", "UNDO"}

    reference_action: StringProperty(name="Reference", options={"SKIP_SAVE"},
                                     description="the reference action (default: the panel's)")
    params: StringProperty(name="Parameters", options={"SKIP_SAVE"},
                           description="a,b: the parameters to fit (default: every number of the pass that is not "
                           "an option)")
    budget: FloatProperty(name="Budget", default=30.0, min=0.1, max=3600.0, unit="TIME_ABSOLUTE",
                          description="stop the search after this many seconds")
    evaluations: IntProperty(name="Evaluations", default=2000, min=1, description="stop the search after this "
                             "many runs of the pass")

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        settings = context.scene.overlap
        name = self.reference_action or settings.reference_action
        file = settings.reference_file if not self.reference_action else ""
        try:
            if not name:
                raise UsageError("name a reference action", where="overlap fit")
            if settings.use_config:
                raise UsageError("Fit fits the panel's pass, not a whole config: untick 'Whole config' (or run "
                                 "overlap fit on the config)", where=PANEL)
            config = load_panel_config(context)
            names = [n.strip() for n in self.params.split(",")] if self.params.strip() else None
            report = live.fit(config, Reference(name, _path(file) if file else None), names, self.budget,
                              self.evaluations)
        except OverlapError as exc:
            return self.fail(exc)
        pass_name = config.pipeline[0].name
        group = getattr(settings, f"params_{pass_name}")
        values = props.values(group, pass_name)
        values.update({p["param"]: p["value"] for p in report["params"]})
        props.set_values(group, pass_name, values)
        fitted = ", ".join(f"{p['param']} {p['value']:.6g}" if isinstance(p["value"], float) else
                           f"{p['param']} {p['value']}" for p in report["params"])
        return self.finish(context, f"fit to {name}: MSDeval {report['msdeval_start']:.6g} -> "
                                    f"{report['msdeval']:.6g} ({fitted})", report["warnings"])


class OVERLAP_OT_export_config(_Operator, bpy.types.Operator, ExportHelper):
    """Save the panel's settings as a config file for overlap apply / blender -c overlap (the farm)"""

    bl_idname = "overlap.export_config"
    bl_label = "Save Config"
    bl_options = {"REGISTER"}

    filename_ext = ".yaml"
    filter_glob: StringProperty(default="*.yaml;*.yml", options={"HIDDEN"})

    def execute(self, context):
        try:
            text = configs.to_yaml(panel_config(context))
            load_panel_config(context)  # refuse to save what apply would refuse
            Path(self.filepath).write_text(text, encoding="utf-8")
        except OverlapError as exc:
            return self.fail(exc)
        except OSError as exc:
            self.report({"ERROR"}, f"{self.filepath}: cannot write: {exc.strerror}")
            return {"CANCELLED"}
        self.report({"INFO"}, f"overlap: wrote {self.filepath}")
        return {"FINISHED"}


CLASSES = (OVERLAP_OT_apply, OVERLAP_OT_reset, OVERLAP_OT_evaluate, OVERLAP_OT_fit, OVERLAP_OT_export_config)
