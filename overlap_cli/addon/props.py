"""The panel's settings as Blender properties, built from the pass table (one property group per pass).

A pass's group holds its preset and one property per parameter, with the parameter's unit and range in the
label and tooltip and its range as the property's limits. ``values``/``set_values`` turn a group into plain
parameter values and back (``configs`` makes the config from them).

No ``from __future__ import annotations`` here: Blender reads the property annotations as objects.
"""

import os
from pathlib import Path

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from ..config import BUNDLED_PRESETS, load_presets
from ..errors import OverlapError
from ..passes import PASSES
from . import configs

NONE = "NONE"  # no preset: the pass's defaults
BIG = 1e9  # an unbounded parameter's limit (Blender needs one)
INT_MAX = 2**31 - 1  # an IntProperty's largest limit

# Blender keeps pointers into a dynamic enum's item strings: they must outlive the callback (bpy.props docs).
_items_alive: dict[str, list] = {}
_presets_seen: dict[tuple, dict] = {}


def preset_dirs(settings) -> tuple[Path, ...]:
    """The panel's extra presets folder (read after the bundled ones, like ``--presets``)."""
    folder = bpy.path.abspath(settings.presets_dir) if settings is not None and settings.presets_dir else ""
    return (Path(folder).resolve(),) if folder else ()


def _signature(dirs: tuple[Path, ...]) -> tuple:
    """What the preset files are now (names and times): the cache is read again when they change."""
    out = []
    for folder in (BUNDLED_PRESETS, *dirs):
        files = sorted(folder.glob("*/*.yaml")) if folder.is_dir() else []
        out.append((str(folder), tuple((str(f), os.stat(f).st_mtime_ns) for f in files)))
    return tuple(out)


def presets_for(pass_name: str, dirs: tuple[Path, ...]) -> dict:
    """``{name: Preset}`` of one pass; a folder that cannot be read gives the bundled ones (applying says why)."""
    key = _signature(dirs)
    if key not in _presets_seen:
        try:
            _presets_seen.clear()
            _presets_seen[key] = load_presets(dirs)
        except OverlapError:
            _presets_seen[key] = load_presets(())
    return {name: p for (owner, name), p in _presets_seen[key].items() if owner == pass_name}


def _settings(context):
    scene = getattr(context, "scene", None) if context is not None else None
    return getattr(scene, "overlap", None) if scene is not None else None


def _preset_items(pass_name: str):
    def items(self, context):
        found = presets_for(pass_name, preset_dirs(_settings(context)))
        listing = [(NONE, "none", "the pass's defaults")] + [
            (name, name, preset.description) for name, preset in sorted(found.items())]
        _items_alive[pass_name] = listing
        return listing

    return items


def _on_preset(pass_name: str):
    def update(self, context):
        preset = presets_for(pass_name, preset_dirs(_settings(context))).get(self.preset)
        set_values(self, pass_name, configs.baseline(pass_name, preset.params if preset else None))

    return update


def _precision(value) -> int:
    return 6 if isinstance(value, float) and 0 < abs(value) < 1e-3 else 3


def _number(p: configs.PanelParam, name: str, default: float, label: str | None = None):
    return FloatProperty(name=label or p.label, description=p.description, default=default,
                         min=p.low if p.low is not None else -BIG, max=p.high if p.high is not None else BIG,
                         precision=_precision(default))


def _property(p: configs.PanelParam):
    """The property of a value of a single-property kind (a record's fields are of these kinds too)."""
    if p.kind == "number":
        return _number(p, p.name, float(p.default if p.default is not None else max(1.0, p.low or 0.0)))
    if p.kind == "integer":  # Blender's IntProperty holds 32 bits
        return IntProperty(name=p.label, description=p.description, default=p.default,
                           min=max(int(p.low), -INT_MAX) if p.low is not None else -INT_MAX,
                           max=min(int(p.high), INT_MAX) if p.high is not None else INT_MAX)
    if p.kind == "choice":
        return EnumProperty(name=p.label, description=p.description, items=[(c, c, "") for c in p.choices],
                            default=p.default)
    if p.kind == "bool":
        return BoolProperty(name=p.label, description=p.description, default=p.default)
    if p.kind == "vector":
        return FloatVectorProperty(name=p.label, description=p.description, size=3, default=tuple(p.default))
    if p.kind == "colliders":
        return StringProperty(name=p.label, description=p.description + " (comma-separated)",
                              default=", ".join(p.default))
    if p.kind == "frames":
        return StringProperty(name=p.label, description=p.description + " (comma-separated, e.g. 12, 40-60)",
                              default=_frames_text(p.default))
    raise AssertionError(f"parameter kind {p.kind!r} has no panel property")


def _annotations(pass_name: str) -> dict:
    """One property per parameter (pairs: root, tip and whether they differ; optional numbers: a toggle; a record:
    a toggle and a property per field, ``<parameter>_<field>``)."""
    out = {"preset": EnumProperty(name="Preset", description=f"a {pass_name} preset: sets every parameter below",
                                  items=_preset_items(pass_name), update=_on_preset(pass_name))}
    for p in configs.panel_params(pass_name):
        if p.kind == "pair":
            out[p.name] = _number(p, p.name, float(p.default), f"{p.label} root")
            out[f"{p.name}_tip"] = _number(p, p.name, float(p.default), f"{p.label} tip")
            out[f"{p.name}_taper"] = BoolProperty(name="root to tip", default=False,
                                                  description=f"{p.name} goes linearly from root to tip")
        elif p.kind == "record":
            out[f"use_{p.name}"] = BoolProperty(name=p.name, description=p.description, default=False)
            for f in configs.record_params(p):
                out[f"{p.name}_{f.name}"] = _property(f)
        else:
            out[p.name] = _property(p)
            if p.optional:
                out[f"use_{p.name}"] = BoolProperty(name=f"set {p.name}", description=f"give {p.name} (else: "
                                                    "derived, see its tooltip)", default=False)
    return out


def _frames_text(value) -> str:
    """A ``frames`` value as the panel's text: ``keyed``, or ``12, 40-60``."""
    return value if isinstance(value, str) else ", ".join(str(v) for v in value)


def _frames_value(text: str):
    """The panel's text of a ``frames`` value as plain YAML: a word as itself, else its entries (whole frames as
    numbers; the config checks them)."""
    entries = [e.strip() for e in text.split(",") if e.strip()]
    if len(entries) == 1 and entries[0].isalpha():
        return entries[0]
    return [int(e) if e.lstrip("-").isdigit() else e for e in entries]


def _held(group, name: str, kind: str):
    """A single property's value as plain YAML."""
    if kind == "vector":
        return list(getattr(group, name))
    if kind == "colliders":
        return [n.strip() for n in getattr(group, name).split(",") if n.strip()]
    if kind == "frames":
        return _frames_value(getattr(group, name))
    return getattr(group, name)


def values(group, pass_name: str) -> dict:
    """Every parameter of ``pass_name`` as the group holds it, as plain YAML values."""
    out = {}
    for p in configs.panel_params(pass_name):
        if p.optional and not getattr(group, f"use_{p.name}"):
            out[p.name] = None
        elif p.kind == "pair":
            root, tip = getattr(group, p.name), getattr(group, f"{p.name}_tip")
            out[p.name] = [root, tip] if getattr(group, f"{p.name}_taper") else root
        elif p.kind == "record":
            out[p.name] = ({f.name: _held(group, f"{p.name}_{f.name}", f.kind) for f in configs.record_params(p)}
                           if getattr(group, f"use_{p.name}") else None)
        else:
            out[p.name] = _held(group, p.name, p.kind)
    return out


def _show(group, name: str, kind: str, value) -> None:
    setattr(group, name, ", ".join(value) if kind == "colliders" else _frames_text(value) if kind == "frames"
            else value)


def set_values(group, pass_name: str, params: dict) -> None:
    """Show ``params`` (every parameter, plain values: ``configs.baseline``) in the group."""
    for p in configs.panel_params(pass_name):
        value = params[p.name]
        if p.optional:
            setattr(group, f"use_{p.name}", value is not None)
            if value is not None:
                setattr(group, p.name, value)
        elif p.kind == "pair":
            taper = isinstance(value, (list, tuple))
            root, tip = (value[0], value[1]) if taper else (value, value)
            setattr(group, p.name, root)
            setattr(group, f"{p.name}_tip", tip)
            setattr(group, f"{p.name}_taper", taper)
        elif p.kind == "record":
            setattr(group, f"use_{p.name}", value is not None)
            for f in configs.record_params(p):
                _show(group, f"{p.name}_{f.name}", f.kind, (value or {}).get(f.name, f.default))
        else:
            _show(group, p.name, p.kind, value)


PARAM_GROUPS = {name: type(f"OVERLAP_PG_{name}", (bpy.types.PropertyGroup,), {"__annotations__": _annotations(name)})
                for name in PASSES}


class OVERLAP_PG_settings(bpy.types.PropertyGroup):
    """What the panel applies (saved with the scene)."""

    chain_source: EnumProperty(name="Chain", items=[
        ("SELECTED", "Selected bones", "the selected bones of the active armature, root to tip by hierarchy"),
        ("CONFIG", "From config", "a chain of the config file, by name, on the active armature"),
    ], default="SELECTED")
    chain: StringProperty(name="Name", default="chain",
                          description="the chain's name (in the report); with 'From config': the chain to take")
    config_path: StringProperty(name="Config", subtype="FILE_PATH",
                                description="a YAML config: its chains and collider groups, or the whole config")
    use_config: BoolProperty(name="Whole config", default=False,
                             description="apply the config file's pipeline (as overlap apply) instead of the "
                                         "settings below")
    pass_name: EnumProperty(name="Pass", items=[(n, n, info.summary) for n, info in PASSES.items()],
                            default=next(iter(PASSES)))
    presets_dir: StringProperty(name="Presets", subtype="DIR_PATH",
                                description="a folder of your own presets (<pass>/<name>.yaml), read after the "
                                            "bundled ones")
    use_frame_range: BoolProperty(name="Frame range", default=False,
                                  description="give the range (default: the action's)")
    frame_start: IntProperty(name="Start", default=1)
    frame_end: IntProperty(name="End", default=250)
    show_options: BoolProperty(name="Options", default=False, description="the parameters beyond the paper's")
    cyclic: BoolProperty(name="Cyclic", default=False,
                         description="every channel loops from its first to its last key")
    discard_edits: BoolProperty(name="Discard edits", default=False,
                                description="re-apply or reset even where processed channels were edited since "
                                            "(the edits are lost)")
    reference_action: StringProperty(name="Reference", description="the action to score against (MSDeval)")
    reference_file: StringProperty(name="From file", subtype="FILE_PATH",
                                   description="take the reference action from this .blend (default: this file)")
    __annotations__.update({f"params_{name}": PointerProperty(type=group) for name, group in PARAM_GROUPS.items()})


class OVERLAP_PG_line(bpy.types.PropertyGroup):
    value: FloatProperty()


class OVERLAP_PG_results(bpy.types.PropertyGroup):
    """The last operator's outcome, for the panel (on the window manager: not saved, not undone)."""

    summary: StringProperty()
    warnings: CollectionProperty(type=OVERLAP_PG_line)
    has_msdeval: BoolProperty(default=False)
    msdeval: FloatProperty(precision=6)
    msdeval_title: StringProperty()
    msdeval_bones: CollectionProperty(type=OVERLAP_PG_line)


CLASSES = (*PARAM_GROUPS.values(), OVERLAP_PG_settings, OVERLAP_PG_line, OVERLAP_PG_results)
