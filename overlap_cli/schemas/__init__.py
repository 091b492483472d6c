"""JSON Schemas (draft 2020-12) of overlap's machine-readable outputs. Pure (no bpy).

Every output names its schema in its ``schema`` field; the file of that schema is ``FILES[name]`` in this
package, and ``load(name)`` is the whole schema. Compatibility (README "Report"): a new field keeps the version, so
the published schemas accept fields they do not list; a removed or changed field is a new major version
(``overlap.report/2``, a new file beside the old one). The test suite validates every output it produces with each
object closed to the fields the schema lists, so a field added without documenting it here fails the tests.

The report's per-pass parts are not in its file but derived from the pass table (``passes.PASSES``), so a new pass
needs no edit here: the ``pass`` names, each pass's ``<pass>Params`` from its parameters' declarations
(``registry.param``: kind, choices, default) and its ``<pass>Chain`` from ``chainCounts`` (what the pipeline
counts on every chain) and the pass module's ``CHAIN_STATS`` (what its ``run`` returns per chain).
"""

from __future__ import annotations

import json
from dataclasses import MISSING, fields
from importlib import resources

FILES = {
    "overlap.report/1": "report-1.json",  # apply (report file and --json), reset --json, eval --json
    "overlap.batch/1": "batch-1.json",  # each line of a batch's --json
    "overlap.check/1": "check-1.json",  # each line of check --json
    "overlap.inspect/1": "inspect-1.json",  # inspect --json
    "overlap.fit/1": "fit-1.json",  # fit --report and --json
    "overlap.preview/1": "preview-1.json",  # preview --json
}
_NUMBER = {"type": "number"}


def load(name: str) -> dict:
    """The schema ``name`` (e.g. ``"overlap.report/1"``) as a dict; KeyError for a name overlap does not write."""
    schema = json.loads(resources.files(__package__).joinpath(FILES[name]).read_text(encoding="utf-8"))
    return _with_passes(schema) if name == "overlap.report/1" else schema


def param_schema(meta: dict, default) -> dict:
    """What a value declared with ``param`` (its field's ``meta``data and its default) looks like in a report: its
    plain YAML/JSON form."""
    kind = meta["kind"]
    if kind in ("number", "integer"):
        return {"type": [kind, "null"]} if default is None else {"type": kind}
    if kind == "choice":
        return {"enum": list(meta["choices"])}
    if kind == "bool":
        return {"type": "boolean"}
    if kind == "pair":
        return {"anyOf": [_NUMBER, {"type": "array", "items": _NUMBER, "minItems": 2, "maxItems": 2}],
                "description": "one value, or [root, tip] linear down the chain"}
    if kind in ("vector", "point"):
        return {"type": "array", "items": _NUMBER, "minItems": 3, "maxItems": 3}
    if kind == "colliders":
        return {"type": "array", "items": {"type": "string"}}
    if kind == "frames":
        return {"anyOf": [{"enum": list(meta["choices"])},
                          {"type": "array", "items": {"anyOf": [{"type": "integer"},
                                                                {"type": "string", "pattern": r"^-?\d+--?\d+$"}]}}],
                "description": "whole frames and 'first-last' ranges, or " + ", ".join(meta["choices"])}
    if kind == "record":
        return {"anyOf": [record_schema(meta["record"]), {"type": "null"}]}
    if kind == "mapping":  # a wind (config._value)
        return {"anyOf": [{"$ref": "#/$defs/wind"}, {"type": "null"}]}
    raise ValueError(f"no report schema for parameter kind {kind!r}")


def record_schema(cls: type) -> dict:
    """A dataclass whose fields are declared with ``param`` (a pass's parameters, a wind) as a JSON object."""
    declared = fields(cls)
    return {"type": "object",
            "properties": {f.name: param_schema(f.metadata, f.default if f.default_factory is MISSING
                                                else f.default_factory()) for f in declared},
            "required": [f.name for f in declared]}


def _with_passes(schema: dict) -> dict:
    """``schema`` with the per-pass parts of every pass in ``PASSES`` filled in."""
    from ..passes import CHAIN_STATS, PASSES
    defs = schema["$defs"]
    counts = defs["chainCounts"]
    for name, info in PASSES.items():
        defs[f"{name}Params"] = record_schema(info.params)
        stats = CHAIN_STATS[name]
        defs[f"{name}Chain"] = {"type": "object", "properties": {**counts["properties"], **stats["properties"]},
                                "required": counts["required"] + stats["required"]}
    for entry, parts in (("passEntry", ("params", "chains")), ("configPass", ("params",))):
        defs[entry]["properties"]["pass"] = {"enum": list(PASSES)}
        defs[entry]["allOf"] = [_branch(name, parts) for name in PASSES]
    return schema


def _branch(name: str, parts: tuple[str, ...]) -> dict:
    """The ``if pass == name then ...`` of one pass: its params and (in a report's pipeline) its chains."""
    then = {"params": {"$ref": f"#/$defs/{name}Params"}}
    if "chains" in parts:
        then["chains"] = {"type": "object", "additionalProperties": {"$ref": f"#/$defs/{name}Chain"}}
    return {"if": {"properties": {"pass": {"const": name}}}, "then": {"properties": then}}
