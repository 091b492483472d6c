"""The output schemas: valid draft 2020-12, named by the outputs, in step with the pass table, and able to
catch an undocumented or missing field (the check conftest.py runs on every output the suite makes)."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from dataclasses import fields
from pathlib import Path

import jsonschema
import pytest
from schema_validation import closed, documents, problems

from overlap_cli import schemas
from overlap_cli.batch import LINE_SCHEMA, failed_result
from overlap_cli.passes import PASSES
from overlap_cli.passes.registry import params_dict
from overlap_cli.report import SCHEMA as REPORT_SCHEMA

TESTS = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", sorted(schemas.FILES))
def test_each_schema_is_draft_2020_12_and_names_itself(name):
    schema = schemas.load(name)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["title"] == name and schema["properties"]["schema"] == {"const": name}
    assert "a new field keeps the version" in schema["description"]


def test_the_outputs_name_these_schemas():
    from overlap_cli.commands.check import SCHEMA as CHECK_SCHEMA  # imports bpy: fine in the test process
    from overlap_cli.commands.fit import SCHEMA as FIT_SCHEMA
    from overlap_cli.commands.inspect import SCHEMA as INSPECT_SCHEMA
    from overlap_cli.commands.preview import SCHEMA as PREVIEW_SCHEMA

    assert {REPORT_SCHEMA, LINE_SCHEMA, CHECK_SCHEMA, INSPECT_SCHEMA, FIT_SCHEMA, PREVIEW_SCHEMA} == set(
        schemas.FILES)


def test_the_report_schema_has_every_pass_from_the_pass_table_and_its_file_names_none():
    """The per-pass parts are derived from PASSES (schemas._with_passes): a pass's parameters at their defaults
    and its declared chain statistics validate, an undeclared parameter does not; the file itself lists no pass."""
    defs = schemas.load("overlap.report/1")["$defs"]
    assert defs["passEntry"]["properties"]["pass"]["enum"] == list(PASSES)
    assert [b["if"]["properties"]["pass"]["const"] for b in defs["configPass"]["allOf"]] == list(PASSES)
    for name, info in PASSES.items():
        params = jsonschema.Draft202012Validator(closed({**defs[f"{name}Params"], "$defs": defs}))
        assert params.is_valid(params_dict(info.params())), name
        assert not params.is_valid({**params_dict(info.params()), "undeclared": 1}), name
        assert defs[f"{name}Params"]["required"] == [f.name for f in fields(info.params)], name
        assert set(defs[f"{name}Chain"]["required"]) >= {"keys_before", "keys_after", "bones"}, name
    text = (Path(schemas.__file__).parent / schemas.FILES["overlap.report/1"]).read_text()
    assert not [name for name in PASSES if f'"{name}Params"' in text or f'"const": "{name}"' in text]


def test_a_parameter_kind_without_a_report_schema_is_refused():
    assert schemas.param_schema({"kind": "pair"}, 1.0)["anyOf"][1]["maxItems"] == 2
    with pytest.raises(ValueError, match="'colour'"):
        schemas.param_schema({"kind": "colour"}, None)


def test_published_schemas_accept_new_fields_but_the_tests_do_not():
    record = {"schema": LINE_SCHEMA, **failed_result({"input": "/s/a.blend", "output": "/o/a.blend",
                                                       "report": "/o/a.json"}, 1, "boom", 0.1)}
    assert problems(record) == []
    newer = {**record, "host": "farm-17"}  # a field a later 1.x adds
    assert jsonschema.Draft202012Validator(schemas.load(LINE_SCHEMA)).is_valid(newer)
    assert any("'host' was unexpected" in p for p in problems(newer))


@pytest.mark.parametrize("change, says", [
    (lambda r: r.pop("keys_before"), "'keys_before' is a required property"),
    (lambda r: r.update(status="done"), "'done' is not one of"),
    (lambda r: r.update(error=None), "None is not of type 'string'"),  # a failed record always says why
    (lambda r: r.update(exit_code=0), "should not be valid"),
])
def test_a_changed_or_missing_field_fails(change, says):
    record = {"schema": LINE_SCHEMA, **failed_result({"input": "/a.blend", "output": "/b.blend", "report": "/b.json"},
                                                      1, "boom", None)}
    change(record)
    assert any(says in p for p in problems(record)), problems(record)


def test_closed_only_closes_listed_object_schemas():
    schema = closed({"type": "object", "properties": {"a": {"type": "object", "additionalProperties": {"type": "integer"}},
                                                      "b": {"type": "object", "properties": {}}},
                     "allOf": [{"if": {"properties": {"a": {}}}, "then": {"properties": {"b": {}}}}]})
    assert schema["additionalProperties"] is False and schema["properties"]["b"]["additionalProperties"] is False
    assert schema["properties"]["a"]["additionalProperties"] == {"type": "integer"}
    assert "additionalProperties" not in schema["allOf"][0]["then"]


def test_documents_finds_one_document_or_json_lines():
    line = json.dumps({"schema": LINE_SCHEMA})
    assert documents(line) == [{"schema": LINE_SCHEMA}]
    assert documents(f"{line}\nnot json\n{line}\n[1]\n") == [{"schema": LINE_SCHEMA}] * 2
    assert documents(json.dumps({"name": "a preset"})) == []


def test_the_suite_fails_a_test_whose_output_breaks_its_schema(tmp_path):
    """The conftest hook itself can fail: a test writing a report with an undocumented field errors."""
    record = {"schema": LINE_SCHEMA, **failed_result({"input": "/a.blend", "output": "/b.blend", "report": "/b.json"},
                                                      1, "boom", None), "surprise": 1}
    (tmp_path / "test_writes_a_report.py").write_text(textwrap.dedent(f"""
        import json
        def test_writes(tmp_path):
            (tmp_path / "x.report.json").write_text(json.dumps({record!r}))
    """))
    result = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "conftest", "-p", "no:cacheprovider",
                             str(tmp_path / "test_writes_a_report.py")], capture_output=True, text=True, timeout=120,
                            cwd=tmp_path, env={"PYTHONPATH": str(TESTS), "PATH": "/usr/bin:/bin"})
    assert result.returncode == 1, result.stdout + result.stderr
    assert "1 passed, 1 error" in result.stdout and "'surprise' was unexpected" in result.stdout
