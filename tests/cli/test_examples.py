"""Every example config runs and gives what examples/README.md says (OpenTimelineIO-style: run the examples)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from overlap_cli.cli import cli

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
CONFIGS = sorted(EXAMPLES.glob("*.yaml")) + sorted((EXAMPLES / "paper").glob("*.yaml"))


@pytest.mark.parametrize("config", CONFIGS, ids=lambda p: p.stem)
def test_example_runs(example_tree, config):
    path = example_tree / config.relative_to(EXAMPLES)
    result = CliRunner().invoke(cli, ["apply", str(path), "--json"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    report = json.loads(result.output[result.output.index("{"):])
    assert report["totals"]["keys_before"] == 20
    if "headturn" in config.stem:
        assert report["totals"]["keys_after"] == 28
    if "msd" in config.stem:
        assert report["totals"]["keys_after"] == 1250
    if "reference" in report["config"] and report["config"]["reference"]:
        assert report["msdeval"]["overall"] is not None and report["msdeval"]["missing_in_reference"] == []
