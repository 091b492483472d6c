"""``run.py --startup --baseline-src``'s tables (``bench/tables.py``, pure): before / after of each cold start-up, its
ratio and whether the start-up target is met, from the medians of the runs."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

import tables  # noqa: E402


def _runs(*seconds):
    return tables.stats(seconds)


def _results(after_apply: float) -> dict:
    scene = {"overlap_apply_s": _runs(after_apply, after_apply + 1), "bare_open_save_s": _runs(1.0, 2.0),
             "overlap_apply_no_bytecode_s": _runs(1.5, 2.5), "overlap_apply_baseline_s": _runs(1.3, 2.3),
             "exit_codes": {"overlap_apply_s": [0, 0]}, "config": "/x/chain5_offset.yaml"}
    bare = tables.median(scene["bare_open_save_s"])
    scene.update(difference_s=tables.median(scene["overlap_apply_s"]) - bare,
                 difference_no_bytecode_s=tables.median(scene["overlap_apply_no_bytecode_s"]) - bare,
                 difference_baseline_s=tables.median(scene["overlap_apply_baseline_s"]) - bare)
    commands = {"python_s": _runs(0.02, 0.04), "help_s": _runs(0.05, 0.07), "help_baseline_s": _runs(0.15, 0.25),
                "commands": {"help": "/venv/bin/overlap --help"}, "exit_codes": {"help_s": [0, 0]}}
    return {"environment": {"blender": "4.5", "python": "3.11", "cpus": 2, "platform": "linux", "overlap_cli": "/x"},
            "created": "now", "command": "python bench/run.py --startup", "plan": {"cli_runs": 2},
            "startup": {}, "cli": {"baseline_src": "/before", "scenes": {"chain5": scene}, "commands": commands}}


def test_before_after_gives_each_difference_its_ratio_and_verdict():
    results = _results(after_apply=1.1)  # median 1.6 against bare 1.5: +0.100, met
    results["targets"] = tables.evaluate_targets(results)
    md = tables.startup_markdown(results)
    assert "| chain5 | 1.500 | 1.800 | **+0.300** | 1.600 | **+0.100** | 0.89 | met |" in md
    assert "| `overlap --help` | 0.200 | +0.170 | 0.060 | +0.030 | 0.30 |" in md
    assert [t["met"] for t in results["targets"]] == [True]


def test_a_missed_target_says_by_how_much():
    results = _results(after_apply=1.25)  # median 1.75 against bare 1.5: +0.250
    assert "| 0.97 | missed: +0.250 s |" in "\n".join(tables.before_after_lines(results["cli"]))
    assert [t["met"] for t in tables.evaluate_targets(results)] == [False]
