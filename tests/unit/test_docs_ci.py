"""docs/ci.md stays runnable: its CI files are valid YAML and every overlap option they use exists."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from overlap_cli.cli import cli

DOC = Path(__file__).resolve().parents[2] / "docs" / "ci.md"


def blocks() -> list[str]:
    return re.findall(r"```yaml\n(.*?)```", DOC.read_text(), flags=re.DOTALL)


def test_the_ci_files_are_yaml():
    parsed = [yaml.safe_load(b) for b in blocks()]
    assert len(parsed) == 3
    github, gitlab, precommit = parsed
    assert "overlap check" in github["jobs"]["check"]["steps"][4]["run"]
    assert gitlab["overlap-check"]["artifacts"]["reports"]["junit"] == "overlap-check.xml"
    assert precommit["repos"][0]["hooks"][0]["id"] == "overlap-check"


def test_every_overlap_option_in_the_doc_exists():
    text = re.sub(r"\\\n\s*", " ", DOC.read_text())  # shell continuation lines joined
    used = re.findall(r"\boverlap (apply|check) ([^\n|;`]*)", text)
    assert len(used) >= 6
    for command, rest in used:
        known = {opt for p in cli.commands[command].params for opt in getattr(p, "opts", [])}
        for option in re.findall(r"(?<!\S)(--?[a-z][a-z-]*)", rest):
            assert option in known, f"overlap {command} has no option {option}"
