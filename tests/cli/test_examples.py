"""Every example config runs and gives what examples/README.md says (OpenTimelineIO-style: run the examples)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from overlap_cli.cli import cli

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
CONFIGS = sorted(EXAMPLES.glob("*.yaml")) + sorted(EXAMPLES.glob("*/*.yaml"))


@pytest.mark.parametrize("config", CONFIGS, ids=lambda p: p.stem)
def test_example_runs(example_tree, config):
    path = example_tree / config.relative_to(EXAMPLES)
    result = CliRunner().invoke(cli, ["apply", str(path), "--json"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    report = json.loads(result.output[result.output.index("{"):])
    # an example is run as it is shipped: its scene plays the action it processes (no warning to explain away)
    assert not [w for w in report["warnings"] if "does not play action" in w], report["warnings"]
    if config.stem == "fox_tail":
        assert report["totals"]["channels_changed"] == 12  # 3 tail bones x 4 quaternion components
        return
    if config.stem == "fox_tail_dynamics":  # an unkeyed tail gets keys, follows the hips, and still loops
        tail = report["passes"][0]["chains"]["tail"]
        assert report["totals"]["channels_created"] == 12 and report["totals"]["channels_changed"] == 0
        assert tail["seam_error_m"] <= 1e-6 and max(b["max"] for b in tail["deviation_deg"].values()) > 5.0
        return
    if config.stem == "mocap_arm_time":
        assert abs(report["fps"] - 120) < 0.01 and report["totals"]["channels_changed"] == 30
        return
    if config.stem == "walk_loop_msd":
        seam = report["passes"][1]["chains"]["arm"]["seam_error"]
        assert seam["value"] <= 1e-4 and seam["velocity_per_frame"] <= 1e-4
        return
    if config.stem == "impact_body_sparse":
        sparse = report["passes"][0]["chains"]["chain"]["sparse"]
        assert report["totals"]["keys_after"] <= 0.15 * 1250 and sparse["max_error"] <= 1e-3
        return
    assert report["totals"]["keys_before"] == 20
    if "headturn" in config.stem:
        assert report["totals"]["keys_after"] == 28
    if "msd" in config.stem and "time" not in config.stem:
        assert report["totals"]["keys_after"] == 1250
    if "reference" in report["config"] and report["config"]["reference"]:
        assert report["msdeval"]["overall"] is not None and report["msdeval"]["missing_in_reference"] == []


def test_real_rig_reset_gives_back_the_input_curves(example_tree, tmp_path):
    """The fox: apply, then reset, and every F-Curve of every action is as in the input."""
    import numpy as np
    from helpers import file_curves as curves

    runner = CliRunner()
    assert runner.invoke(cli, ["apply", str(example_tree / "fox_tail.yaml"), "-o", str(tmp_path / "fox.blend"),
                               "--report", str(tmp_path / "fox.json")]).exit_code == 0
    assert runner.invoke(cli, ["reset", str(tmp_path / "fox.blend"), "-o", str(tmp_path / "back.blend")]).exit_code == 0
    original, back = curves(example_tree / "data" / "fox.blend"), curves(tmp_path / "back.blend")
    assert original.keys() == back.keys() and len(original) > 80
    for channel, keys in original.items():
        assert all(np.array_equal(keys[n], back[channel][n]) for n in keys), channel
