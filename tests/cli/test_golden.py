"""Golden reports: the numbers of two paper scenarios, compared as normalised JSON (STYLE habit 8).

CI on an animation repository asks "did the numbers move?": so do we. Volatile
fields (paths, hashes, versions, timings) are dropped and floats rounded to 6
significant digits. To accept a deliberate change: OVERLAP_UPDATE_GOLDEN=1 pytest tests/cli/test_golden.py
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from click.testing import CliRunner

from overlap_cli.cli import cli

BASELINES = Path(__file__).resolve().parents[1] / "baselines"
VOLATILE = {"input", "output", "config", "timings_s", "tool", "python", "blender", "time_s", "peak_rss_mb"}


def normalise(value):
    if isinstance(value, dict):
        return {k: normalise(v) for k, v in value.items() if k not in VOLATILE}
    if isinstance(value, list):
        return [normalise(v) for v in value]
    if isinstance(value, float):
        return float(f"{value:.6g}")
    return value


@pytest.mark.parametrize("name", ["headturn_offset_overshoot_hard", "fingers_msd_hair"])
def test_report_matches_golden(example_tree, name):
    result = CliRunner().invoke(cli, ["apply", str(example_tree / "paper" / f"{name}.yaml"), "--json"],
                                catch_exceptions=False)
    assert result.exit_code == 0, result.output
    report = normalise(json.loads(result.output[result.output.index("{"):]))
    for entry in [report, *report["armatures"]]:
        entry.pop("slot")  # null before Blender 4.4
    golden = BASELINES / f"{name}.json"
    if os.environ.get("OVERLAP_UPDATE_GOLDEN"):
        golden.write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    assert report == json.loads(golden.read_text())
