"""Validate overlap's JSON outputs against their schemas (overlap_cli/schemas), closed to the fields they list.

The published schemas accept fields they do not list (a new field keeps the version, README "Report"); here
every ``"type": "object"`` schema with ``properties`` is closed (``additionalProperties: false`` where it says
nothing), so an output field that the schema does not document fails the tests. ``conftest.py`` runs this on
every report and JSON line the test suite makes.
"""

from __future__ import annotations

import copy
import json
from functools import cache

import jsonschema

from overlap_cli import schemas


def closed(schema):
    """A copy of ``schema`` with every listed-properties object closed to those properties."""
    schema = copy.deepcopy(schema)

    def walk(node):
        if isinstance(node, dict):
            if node.get("type") == "object" and "properties" in node and "additionalProperties" not in node:
                node["additionalProperties"] = False
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)

    walk(schema)
    return schema


@cache
def validator(name: str) -> jsonschema.Draft202012Validator:
    published = schemas.load(name)
    jsonschema.Draft202012Validator.check_schema(published)
    return jsonschema.Draft202012Validator(closed(published))


def problems(doc: dict) -> list[str]:
    """What is wrong with ``doc`` against the schema its ``schema`` field names (empty: nothing)."""
    name = doc.get("schema")
    if name not in schemas.FILES:
        return [f"'schema' is {name!r}, not one of {sorted(schemas.FILES)}"]
    errors = sorted(validator(name).iter_errors(doc), key=lambda e: list(map(str, e.absolute_path)))
    return [f"{name} at /{'/'.join(map(str, e.absolute_path))}: {e.message[:300]}" for e in errors[:8]]


def documents(text: str) -> list[dict]:
    """The overlap outputs in ``text``: one JSON document or JSON lines; the objects whose ``schema`` names one of
    the schemas in overlap_cli/schemas."""
    try:
        docs = [json.loads(text)]
    except ValueError:
        docs = []
        for line in text.splitlines():
            try:
                docs.append(json.loads(line))
            except ValueError:
                continue
    # other overlap.* documents (the bench's results, overlap.bench/1) are not the tool's outputs
    return [d for d in docs if isinstance(d, dict) and d.get("schema") in schemas.FILES]


def assert_valid(doc: dict, what: str) -> None:
    found = problems(doc)
    assert not found, f"{what} does not match its schema:\n  " + "\n  ".join(found)
