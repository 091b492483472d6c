"""``--junit FILE``: one JUnit XML test case per input, the results format CI systems show natively. Pure (no bpy).

The layout is the common one (Jenkins, GitLab, GitHub test reporters): ``<testsuites>`` holding one
``<testsuite>`` whose ``<testcase classname=... name=<input path>>`` has a ``<failure message=<the one-line
error>>`` when that input failed and ``<skipped>`` when the run was interrupted before it.
"""

from __future__ import annotations

import datetime
import re
import socket
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from .errors import OutputError, UsageError
from .files import write_text_atomic

# Characters XML 1.0 cannot hold at all (a Blender message could contain one); they are dropped.
_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff]")


@dataclass(frozen=True)
class Case:
    name: str  # the input path
    seconds: float | None = None
    failure: str | None = None  # the one-line error
    failure_type: str = "failed"
    skipped: str | None = None
    output: str | None = None  # shown as the case's system-out (warnings, what was written)


def check_target(path: Path) -> Path:
    """Refuse, before anything runs, a JUnit path whose folder does not exist."""
    path = path.resolve()
    if not path.parent.is_dir():
        raise UsageError("JUnit report folder does not exist", where=str(path.parent))
    return path


def _text(value: str) -> str:
    return _NOT_XML.sub("", value)


def render(suite: str, classname: str, cases: list[Case], seconds: float) -> str:
    """The XML text of one suite named ``suite`` (e.g. ``overlap apply``) holding ``cases``."""
    failures = sum(c.failure is not None for c in cases)
    skipped = sum(c.skipped is not None and c.failure is None for c in cases)
    counts = {"tests": str(len(cases)), "failures": str(failures), "errors": "0", "skipped": str(skipped),
              "time": f"{seconds:.3f}"}
    root = ET.Element("testsuites", {"name": suite, **counts})
    stamp = datetime.datetime.now(datetime.UTC).replace(microsecond=0).isoformat()
    element = ET.SubElement(root, "testsuite", {"name": suite, **counts, "timestamp": stamp,
                                                "hostname": socket.gethostname()})
    for case in cases:
        node = ET.SubElement(element, "testcase", {"classname": classname, "name": _text(case.name),
                                                   "file": _text(case.name), "time": f"{case.seconds or 0.0:.3f}"})
        if case.failure is not None:
            failure = ET.SubElement(node, "failure", {"message": _text(case.failure), "type": case.failure_type})
            failure.text = _text(case.failure)
        elif case.skipped is not None:
            ET.SubElement(node, "skipped", {"message": _text(case.skipped)})
        if case.output:
            ET.SubElement(node, "system-out").text = _text(case.output)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def write(path: Path, suite: str, classname: str, cases: list[Case], seconds: float) -> None:
    """Write the suite atomically (a CI system never reads half a file)."""
    try:
        write_text_atomic(path, render(suite, classname, cases, seconds))
    except OSError as exc:
        raise OutputError(f"cannot write the JUnit report: {exc.strerror}", where=str(path)) from None
