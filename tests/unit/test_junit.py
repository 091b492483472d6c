"""The JUnit XML writer (pure): counts, one case per input, failures and skips, text XML cannot hold."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from overlap_cli.junit import Case, render


def test_counts_cases_and_failure_messages():
    cases = [Case("/s/a.blend", 0.5, output="/s/a.blend -> /o/a.blend"),
             Case("/s/b.blend", 0.25, failure="/s/b.blend: file not found"),
             Case("/s/c.blend", skipped="not processed: the run stopped before this file")]
    root = ET.fromstring(render("overlap apply", "overlap.apply", cases, 1.5).split("\n", 1)[1])
    (suite,) = root
    for element in (root, suite):
        assert {k: element.get(k) for k in ("tests", "failures", "errors", "skipped")} == {
            "tests": "3", "failures": "1", "errors": "0", "skipped": "1"}
    a, b, c = suite
    assert [x.get("name") for x in (a, b, c)] == ["/s/a.blend", "/s/b.blend", "/s/c.blend"]
    assert a.find("system-out").text == "/s/a.blend -> /o/a.blend" and a.find("failure") is None
    assert b.find("failure").get("message") == "/s/b.blend: file not found" and b.get("time") == "0.250"
    assert c.find("skipped") is not None and c.get("time") == "0.000"


def test_characters_xml_cannot_hold_are_dropped():
    text = render("overlap check", "overlap.check", [Case("/s/a.blend", failure="bad \x00\x1b byte")], 0.0)
    case = ET.fromstring(text.split("\n", 1)[1])[0][0]
    assert case.find("failure").get("message") == "bad  byte"
