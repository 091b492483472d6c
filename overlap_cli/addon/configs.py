"""The panel's settings as a config file: what ``overlap apply`` reads, so the panel and the CLI run the same thing.
Pure (no bpy).

The panel shows one pass's parameters as Blender properties built from the pass table (``panel_params``: kind,
unit, range, default and help of each ``passes/registry.param``). Its settings become a config dict
(``panel_config``) that goes through ``config.load_config`` like any file, and that the panel can save for the farm.

Blender's float properties are float32. A value is written as the shortest decimal that reads back as the same
float32 (``0.2``, what the animator typed, not ``0.20000000298023224``), and a value that equals, in float32, the
preset's or the default is left out, so the config uses the preset's exact value, as one a user writes would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import yaml

from ..config import CONFIG_VERSION
from ..errors import InputError, suggest
from ..passes import PASSES
from ..passes.registry import ParamInfo, describe, plain


@dataclass(frozen=True)
class PanelParam(ParamInfo):
    """How one pass parameter shows in the panel (``registry.ParamInfo`` plus its tooltip and label)."""

    @property
    def optional(self) -> bool:
        """Its default is None (not given), so the panel shows a toggle beside it."""
        return self.default is None and self.kind == "number"

    @property
    def description(self) -> str:
        """The tooltip: what it does, its unit and its range."""
        extra = ", ".join(x for x in (self.unit, self.bounds) if x)
        return f"{self.help} ({extra})" if extra else self.help

    @property
    def label(self) -> str:
        return f"{self.name} ({self.unit})" if self.unit else self.name


def panel_params(pass_name: str) -> list[PanelParam]:
    """Every parameter of ``pass_name`` in the pass table's order."""
    return [PanelParam(**vars(p)) for p in describe(PASSES[pass_name].params)]


def record_params(p: ParamInfo) -> list[PanelParam]:
    """The fields of the record a ``record`` parameter holds (e.g. a wind's), in their declared order."""
    return [PanelParam(**vars(f)) for f in describe(p.record)]


def defaults(pass_name: str) -> dict:
    """``{parameter: default}`` as plain YAML values (pairs and vectors as lists, a record None)."""
    return {p.name: p.default for p in panel_params(pass_name)}


def baseline(pass_name: str, preset_params: dict | None) -> dict:
    """What the pass gets without any explicit parameter: its defaults, then the preset's values."""
    out = defaults(pass_name)
    out.update(plain(preset_params or {}))
    return out


def float32_text(value: float) -> float:
    """The shortest decimal that is the same float32 as ``value``: the number a user would type."""
    return float(str(np.float32(value)))


def _same(a, b) -> bool:
    """Equal as the panel holds them: numbers in float32, lists item by item, the rest as they are."""
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return bool(np.float32(a) == np.float32(b))
    return a == b


def _typed(value):
    """A panel value as YAML: floats as float32_text, lists and dicts item by item."""
    if isinstance(value, bool) or value is None or isinstance(value, (str, int)):
        return value
    if isinstance(value, float):
        return float32_text(value)
    if isinstance(value, (list, tuple)):
        return [_typed(v) for v in value]
    if isinstance(value, dict):
        return {k: _typed(v) for k, v in value.items()}
    return value


def overrides(pass_name: str, preset_params: dict | None, values: dict) -> dict:
    """The panel's ``values`` (every parameter) that differ from ``baseline``: what the config must say."""
    base = baseline(pass_name, preset_params)
    return {name: _typed(value) for name, value in values.items() if not _same(value, base[name])}


def chain_from_selection(selected: list[str], parents: dict[str, str | None], armature: str) -> list[str]:
    """The selected bones root first, by hierarchy. They must lie on one line from the root down (they need not
    be parent and child: a config's explicit chains skip mechanism bones too)."""
    if not selected:
        raise InputError("no bones selected: select the chain's bones (Pose Mode), root to tip", where=armature)

    def ancestors(bone: str) -> list[str]:
        out, node = [], parents[bone]
        while node is not None:
            out.append(node)
            node = parents[node]
        return out

    ordered = sorted(selected, key=lambda b: len(ancestors(b)))
    for above, below in zip(ordered, ordered[1:]):
        if above not in ancestors(below):
            raise InputError(f"the selected bones branch: {above!r} and {below!r} are not on one line from the root "
                             "down: select one chain", where=armature)
    return ordered


def config_chain(raw_config: dict, name: str, where: str) -> object:
    """Chain ``name`` of a config file as written (a bone list or a ``root:`` walk), without its own
    ``armature``/``action``: the panel runs it on the active armature."""
    chains = raw_config.get("chains") if isinstance(raw_config, dict) else None
    if not isinstance(chains, dict) or name not in chains:
        known = list(chains) if isinstance(chains, dict) else []
        raise InputError(f"no chain {name!r} in the config{suggest(name, known)}; known: {', '.join(known) or 'none'}",
                         where=where)
    spec = chains[name]
    if isinstance(spec, dict):
        spec = {k: v for k, v in spec.items() if k not in ("armature", "action")}
    return spec


def panel_config(*, armature: str, action: str | None, chain_name: str, chain, pass_name: str,
                 preset: str | None, params: dict, frame_range: tuple[int, int] | None = None,
                 cyclic: bool = False, preset_dirs: tuple[str, ...] = (), colliders: dict | None = None) -> dict:
    """A config (as YAML data) that runs one pass on one chain of ``armature`` playing ``action``.

    ``params`` are the explicit parameters (``overrides``); ``colliders`` the groups a dynamics pass names (from a
    config file, as written); ``preset_dirs`` absolute folders of user presets.
    """
    config: dict = {"version": CONFIG_VERSION, "armature": armature}
    if action:
        config["action"] = action
    if frame_range:
        config["frame_range"] = [int(frame_range[0]), int(frame_range[1])]
    if cyclic:
        config["cyclic"] = True
    if preset_dirs:
        config["presets"] = list(preset_dirs)
    config["chains"] = {chain_name: chain}
    step: dict = {"pass": pass_name}
    if preset:
        step["preset"] = preset
    step.update(params)
    config["pipeline"] = [step]
    if colliders:
        config["colliders"] = colliders
    return config


def to_yaml(config: dict) -> str:
    """The config as a file a user would keep (keys in the order above)."""
    return "# overlap config written by the Blender panel (overlap.export_config)\n" + yaml.safe_dump(
        config, sort_keys=False, default_flow_style=None)
