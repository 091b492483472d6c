"""JSON Schemas (draft 2020-12) of overlap's machine-readable outputs. Pure (no bpy).

Every output names its schema in its ``schema`` field; the file of that schema is ``FILES[name]`` in this
package. Compatibility (README "Report"): a new field keeps the version, so the published schemas accept
fields they do not list; a removed or changed field is a new major version (``overlap.report/2``, a new file
beside the old one). The test suite validates every output it produces with each object closed to the fields
the schema lists, so a field added without documenting it here fails the tests.
"""

from __future__ import annotations

import json
from importlib import resources

FILES = {
    "overlap.report/1": "report-1.json",  # apply (report file and --json), reset --json, eval --json
    "overlap.batch/1": "batch-1.json",  # each line of a batch's --json
    "overlap.check/1": "check-1.json",  # each line of check --json
    "overlap.inspect/1": "inspect-1.json",  # inspect --json
}


def load(name: str) -> dict:
    """The schema ``name`` (e.g. ``"overlap.report/1"``) as a dict; KeyError for a name overlap does not write."""
    return json.loads(resources.files(__package__).joinpath(FILES[name]).read_text(encoding="utf-8"))
