"""YAML config and presets -> frozen, validated objects. Pure (no bpy).

Every error names the file, the line and the YAML path, e.g.
``shot.yaml:14 pipeline[1].falloff: 'ease-out' is not one of linear, ease_in, ease_out``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from .curves import TRANSFORM_PROPS
from .errors import ConfigError, suggest
from .model import SHAPES, SOURCE_KEYS, Bounds, Collider, shape_fields, shape_for
from .params import frame_text, range_problem
from .passes import PASSES
from .passes.registry import FRAME_MAX, FRAME_MIN, collider_params
from .passes.registry import params_dict as _params_dict

CONFIG_VERSION = 1
# A wheel carries the bundled presets inside the package (pyproject.toml); the repository and the extension keep
# them beside it, at the top.
_PACKAGED_PRESETS = Path(__file__).resolve().parent / "presets"
BUNDLED_PRESETS = _PACKAGED_PRESETS if _PACKAGED_PRESETS.is_dir() else _PACKAGED_PRESETS.parent.parent / "presets"

TOP_KEYS = ("version", "input", "output", "report", "armature", "action", "frame_range", "chains", "pipeline",
            "reference", "presets", "cyclic", "colliders")
PASS_KEYS = ("pass", "chains", "preset", "channels")
CHAIN_KEYS = ("bones", "root", "end", "exclude", "armature", "action")
COLLIDER_KEYS = tuple(dict.fromkeys(f.name for shape in SHAPES for f in shape_fields(shape)))  # bone, offset, ...


# --------------------------------------------------------------------------- YAML 1.2 with line numbers
class Yaml12Loader(yaml.SafeLoader):
    """PyYAML's safe loader with the YAML 1.2 core schema's plain scalars instead of YAML 1.1's.

    ``1e-6``, ``1E+3``, ``.5``, ``5.`` are floats (1.1 wants a dot and a signed exponent); only
    ``true``/``false`` (any case style) are booleans, so ``yes``, ``no``, ``on``, ``off`` are strings;
    ``012`` is twelve (no octal by a leading zero: ``0o12``), ``0x1F`` hexadecimal; no sexagesimal
    ``1:30``, no ``1_000``, no timestamps. ``<<`` merge keys still work.
    """


Yaml12Loader.yaml_implicit_resolvers = {}
for _tag, _pattern, _first in (
    ("tag:yaml.org,2002:null", r"^(?:~|null|Null|NULL|)$", ["~", "n", "N", ""]),
    ("tag:yaml.org,2002:bool", r"^(?:true|True|TRUE|false|False|FALSE)$", list("tTfF")),
    ("tag:yaml.org,2002:int", r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$", list("-+0123456789")),
    ("tag:yaml.org,2002:float", r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
                                r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$", list("-+0123456789.")),
    ("tag:yaml.org,2002:merge", r"^(?:<<)$", ["<"]),
):
    Yaml12Loader.add_implicit_resolver(_tag, re.compile(_pattern), _first)


def _yaml12_int(loader: yaml.SafeLoader, node: yaml.ScalarNode) -> int:
    text = loader.construct_scalar(node)
    if text.startswith(("0o", "0x")):
        return int(text[2:], 8 if text[1] == "o" else 16)
    return int(text, 10)


def _yaml12_float(loader: yaml.SafeLoader, node: yaml.ScalarNode) -> float:
    text = loader.construct_scalar(node).lower()
    if text.endswith(".inf"):
        return -math.inf if text.startswith("-") else math.inf
    return math.nan if text == ".nan" else float(text)


Yaml12Loader.add_constructor("tag:yaml.org,2002:int", _yaml12_int)
Yaml12Loader.add_constructor("tag:yaml.org,2002:float", _yaml12_float)


class _Doc:
    """A parsed YAML document plus the line of every node, addressed by its path tuple (no lines for a config
    given as a mapping: ``from_mapping``)."""

    def __init__(self, path: Path, text: str | None, data: Any = None):
        self.path = path
        self.lines: dict[tuple, int] = {}
        if text is None:
            self.data = data
            return
        try:
            loader = Yaml12Loader(text)
            try:
                node = loader.get_single_node()
                if node is not None:
                    self._check_unique(node, (), set())  # before construction, which merges ``<<`` keys in
                self.data = loader.construct_document(node) if node is not None else None
            finally:
                loader.dispose()
        except yaml.MarkedYAMLError as exc:
            mark = exc.problem_mark or exc.context_mark
            where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark else str(path)
            raise ConfigError(f"YAML syntax error: {exc.problem or exc.context}", where=where) from None
        except yaml.YAMLError as exc:
            raise ConfigError(f"YAML error: {exc}", where=str(path)) from None
        if node is not None:
            self._index(node, ())

    def _check_unique(self, node: yaml.Node, path: tuple, seen: set) -> None:
        """A key given twice in one mapping is an error (YAML says keys are unique; PyYAML keeps the last)."""
        if id(node) in seen:  # an alias: checked where its anchor is
            return
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            first: dict = {}
            for key_node, value_node in node.value:
                if isinstance(key_node, yaml.ScalarNode) and key_node.tag != "tag:yaml.org,2002:merge":
                    line = key_node.start_mark.line + 1
                    ident = (key_node.tag, key_node.value)
                    if ident in first:
                        raise ConfigError(f"duplicate key {key_node.value!r} (first on line {first[ident]})",
                                          where=f"{self.path}:{line} {format_path(path + (key_node.value,))}")
                    first[ident] = line
                self._check_unique(value_node, path + (getattr(key_node, "value", None),), seen)
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                self._check_unique(item, path + (i,), seen)

    def _index(self, node: yaml.Node, path: tuple) -> None:
        self.lines[path] = node.start_mark.line + 1
        if isinstance(node, yaml.MappingNode):
            for key_node, value_node in node.value:
                self._index(value_node, path + (key_node.value,))
                # a key's error is reported on the key's line, not its value's
                self.lines[path + (key_node.value,)] = key_node.start_mark.line + 1
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                self._index(item, path + (i,))

    def where(self, path: tuple) -> str:
        probe = path
        while probe not in self.lines and probe:
            probe = probe[:-1]
        line = self.lines.get(probe)
        loc = f"{self.path}:{line}" if line else str(self.path)
        return f"{loc} {format_path(path)}" if path else loc

    def error(self, path: tuple, message: str) -> ConfigError:
        return ConfigError(message, where=self.where(path))


def format_path(path: tuple) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _load_doc(path: Path) -> _Doc:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("config file not found", where=str(path)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read config: {exc}", where=str(path)) from None
    return _Doc(path, text)


# --------------------------------------------------------------------------- typed value checks
def _check_keys(doc: _Doc, path: tuple, mapping: dict, allowed: tuple) -> None:
    for key in mapping:
        if key not in allowed:
            raise doc.error(path + (key,), f"unknown key {key!r}{suggest(str(key), allowed)}")


def _mapping(doc: _Doc, path: tuple, value: Any) -> dict:
    if not isinstance(value, dict):
        raise doc.error(path, f"expected a mapping, got {_describe(value)}")
    return value


def _string(doc: _Doc, path: tuple, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise doc.error(path, f"expected a non-empty string, got {_describe(value)}")
    return value


def _string_list(doc: _Doc, path: tuple, value: Any) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, list) or not value:
        raise doc.error(path, f"expected a non-empty list of names, got {_describe(value)}")
    return tuple(_string(doc, path + (i,), v) for i, v in enumerate(value))


def _number(doc: _Doc, path: tuple, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise doc.error(path, f"expected a number, got {_describe(value)}")
    try:
        number = float(value)
    except OverflowError:  # a whole number of hundreds of digits
        number = math.inf
    if not math.isfinite(number):
        raise doc.error(path, f"expected a finite number, got {value if isinstance(value, float) else 'a huge one'}")
    return number


def _boolean(doc: _Doc, path: tuple, value: Any) -> bool:
    if not isinstance(value, bool):
        hint = (" (YAML 1.2: only true and false are booleans)"
                if isinstance(value, str) and value.lower() in ("yes", "no", "on", "off", "y", "n") else "")
        raise doc.error(path, f"expected true or false, got {_describe(value)}{hint}")
    return value


def _describe(value: Any) -> str:
    if value is None:
        return "nothing"
    return f"{type(value).__name__} {value!r}"


# --------------------------------------------------------------------------- presets
@dataclass(frozen=True)
class Preset:
    """A named parameter set for one pass, loaded from ``<dir>/<pass>/<name>.yaml``."""

    name: str
    pass_name: str
    params: dict
    description: str
    source: Path


def preset_files(extra_dirs: tuple[Path, ...] = ()) -> dict[tuple[str, str], Path]:
    """Where each preset is, by (pass, name): bundled, then each user folder in order; a later one of the same
    name wins."""
    files: dict[tuple[str, str], Path] = {}
    for folder in (BUNDLED_PRESETS, *extra_dirs):
        if not folder.is_dir():
            raise ConfigError("presets folder not found", where=str(folder))
        for file in sorted(folder.glob("*/*.yaml")):
            files[(file.parent.name, file.stem)] = file
    return files


def load_presets(extra_dirs: tuple[Path, ...] = ()) -> dict[tuple[str, str], Preset]:
    """Every preset of ``preset_files``, loaded and checked (a config loads only the presets it names)."""
    return {key: _load_preset(file) for key, file in preset_files(extra_dirs).items()}


def _load_preset(file: Path) -> Preset:
    doc = _load_doc(file)
    data = _mapping(doc, (), doc.data)
    _check_keys(doc, (), data, ("pass", "description", "params"))
    pass_name = file.parent.name
    if data.get("pass", pass_name) != pass_name:
        raise doc.error(("pass",), f"preset is in folder {pass_name!r} but says pass {data['pass']!r}")
    if pass_name not in PASSES:
        raise doc.error((), f"folder {pass_name!r} is not a pass{suggest(pass_name, PASSES)}")
    params = _mapping(doc, ("params",), data.get("params"))
    built = _build_params(doc, ("params",), pass_name, params, resolve=False)
    return Preset(file.stem, pass_name, _params_dict(built, brief=True), str(data.get("description", "")), file)


def _build_params(doc: _Doc, path: tuple, pass_name: str, values: dict, resolve: bool = True,
                  collider_groups: dict | None = None) -> Any:
    """Check types and ranges of one pass's parameters (its fields' ``param`` metadata) and build its params.

    ``resolve`` fills in what the pass derives (the time solver's frequency and
    damping from k, m, d); a preset is not resolved, so that a pass overriding its
    k still gets a matching frequency. ``collider_groups``: the config's, which a
    pass's ``colliders`` must name (None for a preset: checked where it is used).
    """
    info = PASSES[pass_name]
    spec = {f.name: f for f in fields(info.params)}
    _check_keys(doc, path, values, tuple(spec))
    kwargs = {key: _value(doc, path + (key,), spec[key], value) for key, value in values.items()}
    params = info.params(**kwargs)
    for key, message in info.check(params):
        raise doc.error(path + ((key,) if key else ()), message)
    for name in collider_params(info) if collider_groups is not None else ():
        for i, group in enumerate(getattr(params, name)):
            if group not in collider_groups:
                known = ", ".join(collider_groups) or "none (add a top-level 'colliders:')"
                raise doc.error(path + (name, i), f"no collider group {group!r}"
                                f"{suggest(group, collider_groups)}; known: {known}")
    if resolve:
        try:
            params = info.resolve(params)
        except ValueError as exc:  # (the pass's own words: what it could not derive, and what to give instead)
            raise doc.error(path, str(exc)) from None
    return params


def _value(doc: _Doc, path: tuple, spec, value: Any) -> Any:
    """One value, checked against its field's declaration (``params.param``: a pass parameter or a record's field)."""
    meta = spec.metadata
    kind = meta["kind"]
    if value is None and spec.default is None:
        return None  # null = not given
    if kind == "choice":
        choices = meta["choices"]
        if value not in choices:
            raise doc.error(path, f"{value!r} is not one of {', '.join(choices)}{suggest(str(value), choices)}")
        return value
    if kind == "bool":
        return _boolean(doc, path, value)
    if kind == "colliders":
        return _string_list(doc, path, value) if value != [] else ()
    if kind == "vector":
        return _direction(doc, path, value)
    if kind == "point":
        return _vector(doc, path, value, meta)
    if kind == "record":
        return _record(doc, path, value, meta["record"])
    if kind == "frames":
        return _frames(doc, path, value, meta["choices"])
    if kind == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise doc.error(path, f"expected a whole number {meta['low']}..{meta['high']}, got {_describe(value)}")
        return _in_range(doc, path, meta, value)
    if kind == "pair" and isinstance(value, (list, tuple)):
        if len(value) != 2:
            raise doc.error(path, f"expected a number or [root, tip], got {_describe(value)}")
        return tuple(_in_range(doc, path + (i,), meta, _number(doc, path + (i,), v)) for i, v in enumerate(value))
    return _in_range(doc, path, meta, _number(doc, path, value))


def _frames(doc: _Doc, path: tuple, value: Any, words: tuple) -> tuple | str:
    """A list of whole frames and ``"first-last"`` ranges (``params.frame_entry``), or one of ``words``."""
    if isinstance(value, str) and value in words:
        return value
    if not isinstance(value, (list, tuple)):
        either = "".join(f" or {w!r}" for w in words)
        raise doc.error(path, f"expected a list of frames and 'first-last' ranges{either}, got {_describe(value)}")
    out = []
    for i, entry in enumerate(value):
        try:
            out.append(frame_text(entry))
        except ValueError as exc:
            raise doc.error(path + (i,), str(exc)) from None
    return tuple(out)


def _in_range(doc: _Doc, path: tuple, meta: dict, value: float) -> float:
    """``value`` within ``meta``'s range (``low``, ``high``, ``low_open``, ``unit``: params.param's)."""
    problem = range_problem(value, meta["low"], meta["high"], meta["low_open"], meta["unit"])
    if problem:
        raise doc.error(path, problem)
    return value


def _vector(doc: _Doc, path: tuple, value: Any, meta: dict | None = None) -> tuple[float, float, float]:
    """Three numbers, each within ``meta``'s range when given."""
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise doc.error(path, f"expected [x, y, z], got {_describe(value)}")
    numbers = tuple(_number(doc, path + (i,), v) for i, v in enumerate(value))
    return numbers if meta is None else tuple(_in_range(doc, path + (i,), meta, v) for i, v in enumerate(numbers))


def _direction(doc: _Doc, path: tuple, value: Any) -> tuple[float, float, float]:
    """A direction: any three finite numbers but the zero vector (the passes normalise it)."""
    vector = _vector(doc, path, value)
    if not any(vector):
        raise doc.error(path, "must not be the zero vector")
    return vector


def _record(doc: _Doc, path: tuple, value: Any, record: type) -> Any:
    """A mapping of ``record``'s fields (each checked by its declaration), as a ``record``."""
    data = _mapping(doc, path, value)
    spec = {f.name: f for f in fields(record)}
    _check_keys(doc, path, data, tuple(spec))
    return record(**{key: _value(doc, path + (key,), spec[key], v) for key, v in data.items()})


@dataclass(frozen=True)
class AutoColliders:
    """A collider group fitted from the body (``group: auto``, or ``group: {auto: true, include, exclude,
    percentile, min_weight}``): a capsule per deform bone of the armature matching an ``include`` pattern and no
    ``exclude`` one (shell-style ``fnmatch``), fitted to the vertices of the meshes skinned to it weighted
    ``min_weight`` or more (of the bone's share of the vertex), its radius the ``percentile`` of their distances
    to the bone (``collider_fit``). It becomes concrete capsules when a target is read (``engine.read_target``)."""

    include: tuple[str, ...] = ("*",)
    exclude: tuple[str, ...] = ()
    percentile: float = 90.0
    min_weight: float = 0.5
    where: str = ""

    def as_dict(self) -> dict:
        return {"auto": True, "include": list(self.include), "exclude": list(self.exclude),
                "percentile": self.percentile, "min_weight": self.min_weight}


AUTO_KEYS = ("auto", "include", "exclude", "percentile", "min_weight")


def _collider_groups(doc: _Doc, value: Any) -> dict[str, tuple[Collider, ...] | AutoColliders]:
    """Top-level ``colliders: {group: [shape, ...]}``; a shape is a sphere, a capsule (``tail``) or a plane
    (``normal``): ``model.shape_for``. A group may instead be fitted from the body: ``AutoColliders``."""
    if value is None:
        return {}
    groups = {}
    for name, shapes in _mapping(doc, ("colliders",), value).items():
        path = ("colliders", name)
        if shapes == "auto" or isinstance(shapes, dict):
            groups[str(name)] = _auto_colliders(doc, path, {} if shapes == "auto" else shapes)
            continue
        if not isinstance(shapes, list) or not shapes:
            raise doc.error(path, f"expected a non-empty list of collider shapes, or auto, got {_describe(shapes)}")
        groups[str(name)] = tuple(_collider(doc, path + (i,), shape) for i, shape in enumerate(shapes))
    return groups


def _auto_colliders(doc: _Doc, path: tuple, data: dict) -> AutoColliders:
    """``{auto: true, include: [pattern, ...], exclude: [...], percentile: 0-100, min_weight: 0-1}``, each but
    ``auto`` optional (``{}``: the plain ``auto``)."""
    _check_keys(doc, path, data, AUTO_KEYS)
    if data and data.get("auto") is not True:
        raise doc.error(path + ("auto",), "a mapping of a collider group fits it from the body: give 'auto: true' "
                        "(or list the group's shapes)")

    def patterns(key: str, default: tuple) -> tuple[str, ...]:
        if key not in data:
            return default
        value = data[key]
        return (_string(doc, path + (key,), value),) if isinstance(value, str) else _string_list(doc, path + (key,), value)

    def number(key: str, low: float, high: float, default: float, unit: str) -> float:
        if key not in data:
            return default
        value = _number(doc, path + (key,), data[key])
        if not low < value <= high:
            raise doc.error(path + (key,), f"must be above {low:g} and at most {high:g}{unit} (got {value:g})")
        return value

    return AutoColliders(include=patterns("include", ("*",)), exclude=patterns("exclude", ()),
                         percentile=number("percentile", 0.0, 100.0, 90.0, " (a percentile)"),
                         min_weight=number("min_weight", 0.0, 1.0, 0.5, " (a vertex's share of its weight)"),
                         where=doc.where(path))


def _collider(doc: _Doc, where: tuple, value: Any) -> Collider:
    """One collider shape: what it moves with (``bone``; ``armature`` and ``bone``: another armature's bone;
    ``object``: an object's transform), then the fields of its shape (each checked by its declaration)."""
    data = _mapping(doc, where, value)
    _check_keys(doc, where, data, COLLIDER_KEYS)
    if "object" in data:
        for key in ("bone", "armature"):
            if key in data:
                raise doc.error(where + (key,), f"an 'object' collider moves with the object itself: no {key!r} "
                                "(for another armature's bone give 'armature' and 'bone')")
    elif "bone" not in data:
        raise doc.error(where, "missing 'bone': the bone the shape moves with" +
                        (" (on that armature)" if "armature" in data else " (or 'object': an object's transform)"))
    if "object" in data and not {"radius", "tail", "normal", "offset"} & set(data):  # a mesh's, from its bounds
        return Bounds(object=_string(doc, where + ("object",), data["object"]), where=doc.where(where))
    keys = [shape.key for shape in SHAPES if shape.key is not None and shape.key in data]
    if len(keys) > 1:
        raise doc.error(where, "give " + " or ".join(f"{key!r} (a {shape_for({key}).kind})" for key in keys) + ", not both")
    shape = shape_for(data)
    spec = {f.name: f for f in fields(shape)}
    for key in data:
        if key not in spec:  # a plane's radius
            hint = " (the joints' hit_radius still counts)" if key == "radius" else ""
            raise doc.error(where + (key,), f"a {shape.kind} has no {key}{hint}")
    kwargs: dict[str, Any] = {key: _string(doc, where + (key,), data[key]) for key in SOURCE_KEYS if key in data}
    kwargs["where"] = doc.where(where)
    for key, f in spec.items():
        if key in SOURCE_KEYS or f.metadata.get("internal"):
            continue
        if key in data:
            kwargs[key] = _value(doc, where + (key,), f, data[key])
        elif f.default is MISSING:
            unit = f.metadata["unit"]
            raise doc.error(where, f"missing {key!r}" + (f" ({unit})" if unit else ""))
    return shape(**kwargs)


# --------------------------------------------------------------------------- the config
@dataclass(frozen=True)
class ChainSpec:
    """A chain as written: an explicit root-first bone list, or a ``root`` to walk down (to ``end``); on
    ``armature`` playing ``action`` (None: the config's top-level ones)."""

    name: str
    bones: tuple[str, ...] = ()
    root: str | None = None
    end: str | None = None
    exclude: tuple[str, ...] = ()
    where: str = ""
    armature: str | None = None
    action: str | None = None


@dataclass(frozen=True)
class PassSpec:
    index: int
    name: str
    params: Any
    chains: tuple[str, ...]
    channels: tuple[str, ...]
    preset: str | None = None
    where: str = ""


@dataclass(frozen=True)
class Reference:
    action: str
    file: Path | None = None


@dataclass(frozen=True)
class Config:
    path: Path
    input: Path | None
    output: Path | None
    report: Path | None
    armature: str | None
    action: str | None
    frame_range: tuple[int, int] | None
    chains: dict[str, ChainSpec]
    pipeline: tuple[PassSpec, ...]
    reference: Reference | None = None
    preset_dirs: tuple[Path, ...] = ()
    warnings: tuple[str, ...] = field(default=())
    cyclic: bool = False  # every channel loops, as if it had a Cycles modifier (period: first to last key)
    colliders: dict[str, tuple[Collider, ...] | AutoColliders] = field(default_factory=dict)  # group -> shapes

    def where(self, path: tuple) -> str:
        return f"{self.path} {format_path(path)}"

    def digest(self) -> str:
        """sha256 of what the config does (chains, pipeline with presets expanded, frame range, colliders, ...),
        not of where its files are: the same config moved or with other paths has the same digest."""
        what = {k: v for k, v in self.to_dict().items() if k not in ("path", "input", "output", "report", "presets")}
        if self.reference is not None and self.reference.file is not None:  # where the repository is checked out
            what["reference"] = {**what["reference"],
                                 "file": os.path.relpath(self.reference.file, self.path.resolve().parent)}
        return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()

    def to_dict(self) -> dict:
        """The resolved config, as it goes into the report."""
        return {
            "version": CONFIG_VERSION,
            "path": str(self.path),
            "input": _str_or_none(self.input),
            "output": _str_or_none(self.output),
            "report": _str_or_none(self.report),
            "armature": self.armature,
            "action": self.action,
            "frame_range": list(self.frame_range) if self.frame_range else None,
            "chains": {
                c.name: ({"bones": list(c.bones)} if c.bones else {"root": c.root, "end": c.end, "exclude": list(c.exclude)})
                | ({"armature": c.armature} if c.armature else {}) | ({"action": c.action} if c.action else {})
                for c in self.chains.values()
            },
            "pipeline": [
                {"pass": p.name, "preset": p.preset, "params": _params_dict(p.params), "chains": list(p.chains),
                 "channels": list(p.channels)}
                for p in self.pipeline
            ],
            "reference": ({"action": self.reference.action, "file": _str_or_none(self.reference.file)}
                          if self.reference else None),
            "presets": [str(p) for p in self.preset_dirs],
            "cyclic": self.cyclic,
            "colliders": {name: shapes.as_dict() if isinstance(shapes, AutoColliders) else [c.as_dict() for c in shapes]
                          for name, shapes in self.colliders.items()},
        }


def _str_or_none(path: Path | None) -> str | None:
    return str(path) if path else None


def load_config(path: Path, preset_dirs: tuple[Path, ...] = ()) -> Config:
    """Read and validate a config file. Relative paths in it are relative to the config's folder.

    ``preset_dirs`` (from ``--presets``) are searched after the config's own ``presets:``.
    """
    return _config(_load_doc(path), path.resolve().parent, preset_dirs)


def config_from_mapping(data: dict, *, name: str, base: Path, preset_dirs: tuple[Path, ...] = ()) -> Config:
    """Validate a config given as data (what a config file holds, e.g. the panel's settings), checked as
    ``load_config`` checks a file. ``name`` stands for the file in errors and ``Config.path``; relative paths
    are relative to ``base``."""
    return _config(_Doc(Path(name), None, _yaml_data(data)), base.resolve(), preset_dirs)


def _yaml_data(value: Any) -> Any:
    """``value`` in the types YAML loads (tuples as lists), so data and a file are read the same way."""
    if isinstance(value, dict):
        return {k: _yaml_data(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_yaml_data(v) for v in value]
    return value


def _config(doc: _Doc, base: Path, preset_dirs: tuple[Path, ...]) -> Config:
    """``load_config``'s checks on a loaded document; ``base``: the folder relative paths start from."""
    path = doc.path
    data = _mapping(doc, (), doc.data if doc.data is not None else {})
    _check_keys(doc, (), data, TOP_KEYS)
    version = data.get("version", CONFIG_VERSION)
    if type(version) is not int or version != CONFIG_VERSION:  # YAML true and 1.0 equal 1 in Python: not a version
        raise doc.error(("version",), f"this overlap reads config version {CONFIG_VERSION}, not {version!r}")

    def file_key(key: str) -> Path | None:
        if data.get(key) is None:
            return None
        return (base / _string(doc, (key,), data[key])).resolve()

    config_presets = ()
    if data.get("presets") is not None:
        raw = data["presets"]
        items = [raw] if isinstance(raw, str) else _string_list(doc, ("presets",), raw)
        config_presets = tuple((base / p).resolve() for p in items)
    all_preset_dirs = config_presets + tuple(preset_dirs)
    try:
        presets = preset_files(all_preset_dirs)
    except ConfigError as exc:
        raise doc.error(("presets",), exc.message + f": {exc.where}") from None

    chains = _load_chains(doc, data.get("chains"))
    colliders = _collider_groups(doc, data.get("colliders"))
    pipeline = _load_pipeline(doc, data.get("pipeline"), chains, presets, colliders)
    return Config(
        path=path,
        input=file_key("input"),
        output=file_key("output"),
        report=file_key("report"),
        armature=_string(doc, ("armature",), data["armature"]) if data.get("armature") is not None else None,
        action=_string(doc, ("action",), data["action"]) if data.get("action") is not None else None,
        frame_range=_frame_range(doc, data.get("frame_range")),
        chains=chains,
        pipeline=pipeline,
        reference=_reference(doc, data.get("reference"), base),
        preset_dirs=all_preset_dirs,
        warnings=tuple(w for p in pipeline for w in _pass_warnings(p)),
        cyclic=_boolean(doc, ("cyclic",), data.get("cyclic", False)),
        colliders=colliders,
    )


def _frame_range(doc: _Doc, value: Any) -> tuple[int, int] | None:
    if value is None:
        return None
    path = ("frame_range",)
    if not isinstance(value, list) or len(value) != 2:
        raise doc.error(path, f"expected [start, end] in frames, got {_describe(value)}")
    start, end = (_number(doc, path + (i,), v) for i, v in enumerate(value))
    if start != int(start) or end != int(end):
        raise doc.error(path, f"frames must be whole numbers, got [{start}, {end}]")
    for i, frame in enumerate((start, end)):
        if not FRAME_MIN <= frame <= FRAME_MAX:
            raise doc.error(path + (i,), f"must be between {FRAME_MIN} and {FRAME_MAX} (Blender's frame limits), "
                            f"got {int(frame)}")
    if end <= start:
        raise doc.error(path, f"empty or reversed frame range [{int(start)}, {int(end)}]: end must be after start")
    return int(start), int(end)


def _reference(doc: _Doc, value: Any, base: Path) -> Reference | None:
    if value is None:
        return None
    data = _mapping(doc, ("reference",), value)
    _check_keys(doc, ("reference",), data, ("action", "file"))
    if "action" not in data:
        raise doc.error(("reference",), "missing 'action': the name of the reference action")
    file = data.get("file")
    return Reference(
        action=_string(doc, ("reference", "action"), data["action"]),
        file=(base / _string(doc, ("reference", "file"), file)).resolve() if file is not None else None,
    )


def _load_chains(doc: _Doc, value: Any) -> dict[str, ChainSpec]:
    if value is None:
        raise doc.error(("chains",), "missing: name at least one bone chain")
    data = _mapping(doc, ("chains",), value)
    if not data:
        raise doc.error(("chains",), "name at least one bone chain")
    chains = {}
    for name, spec in data.items():
        path = ("chains", name)
        where = doc.where(path)
        if isinstance(spec, list):
            chains[name] = ChainSpec(str(name), bones=_string_list(doc, path, spec), where=where)
            continue
        spec = _mapping(doc, path, spec)
        _check_keys(doc, path, spec, CHAIN_KEYS)

        def optional(key, spec=spec, path=path):
            return _string(doc, path + (key,), spec[key]) if spec.get(key) is not None else None

        target = {"armature": optional("armature"), "action": optional("action"), "where": where}
        if "bones" in spec:
            if "root" in spec or "end" in spec or "exclude" in spec:
                raise doc.error(path, "give 'bones:' or a 'root:' walk, not both")
            chains[name] = ChainSpec(str(name), bones=_string_list(doc, path + ("bones",), spec["bones"]), **target)
            continue
        if "root" not in spec:
            raise doc.error(path, "give a list of bones root-first ('bones:'), or 'root:' to walk down the hierarchy")
        chains[name] = ChainSpec(
            str(name),
            root=optional("root"),
            end=optional("end"),
            exclude=_string_list(doc, path + ("exclude",), spec["exclude"]) if spec.get("exclude") is not None else (),
            **target,
        )
    return chains


def _load_pipeline(doc: _Doc, value: Any, chains: dict[str, ChainSpec], presets: dict[tuple[str, str], Path],
                   colliders: dict) -> tuple[PassSpec, ...]:
    if value is None:
        raise doc.error(("pipeline",), "missing: list at least one pass")
    if not isinstance(value, list) or not value:
        raise doc.error(("pipeline",), f"expected a non-empty list of passes, got {_describe(value)}")
    passes = []
    for index, item in enumerate(value):
        path = ("pipeline", index)
        item = _mapping(doc, path, item)
        name = item.get("pass")
        if name is None:
            raise doc.error(path, f"missing 'pass': one of {', '.join(PASSES)}")
        if name not in PASSES:
            raise doc.error(path + ("pass",), f"{name!r} is not one of {', '.join(PASSES)}{suggest(str(name), PASSES)}")
        param_names = tuple(f.name for f in fields(PASSES[name].params))
        _check_keys(doc, path, item, PASS_KEYS + param_names)
        merged: dict = {}
        preset_name = None
        if item.get("preset") is not None:
            preset_name = _string(doc, path + ("preset",), item["preset"])
            file = presets.get((name, preset_name))
            if file is None:
                known = sorted(n for (p, n) in presets if p == name)
                raise doc.error(path + ("preset",), f"no {name} preset {preset_name!r}{suggest(preset_name, known)}; "
                                f"known: {', '.join(known)}")
            try:
                merged.update(_load_preset(file).params)
            except ConfigError as exc:
                raise doc.error(path + ("preset",), exc.message + f": {exc.where}") from None
        merged.update({k: v for k, v in item.items() if k in param_names})
        params = _build_params(doc, path, name, merged, collider_groups=colliders)

        pass_chains = tuple(chains)
        if item.get("chains") is not None:
            pass_chains = _string_list(doc, path + ("chains",), item["chains"])
            for i, chain in enumerate(pass_chains):
                if chain not in chains:
                    raise doc.error(path + ("chains", i), f"no chain named {chain!r}{suggest(chain, chains)}")
        channels = PASSES[name].channels
        if item.get("channels") is not None:
            channels = _string_list(doc, path + ("channels",), item["channels"])
            for i, prop in enumerate(channels):
                if prop not in TRANSFORM_PROPS:
                    raise doc.error(path + ("channels", i), f"{prop!r} is not one of {', '.join(TRANSFORM_PROPS)}"
                                    f"{suggest(prop, TRANSFORM_PROPS)}")
        passes.append(PassSpec(index, name, params, pass_chains, tuple(channels), preset_name, doc.where(path)))
    return tuple(passes)


def _pass_warnings(spec: PassSpec) -> list[str]:
    return [f"{spec.where}: {message}" for message in PASSES[spec.name].warn(spec.params)]
