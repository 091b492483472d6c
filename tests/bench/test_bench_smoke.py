"""The benchmark runs end to end on a tiny case, and the curve picture is pure.

``bench/run.py --quick``: the 5-bone chain only, n = 1, no rigify, no bake, in a
subprocess of this interpreter (so the venv's bpy), writing into a temporary folder.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import BLOCK_BPY

ROOT = Path(__file__).resolve().parent.parent.parent
RESULT_KEYS = {"schema", "created", "command", "environment", "plan", "startup", "scenes", "peak_rss_mb", "rows",
               "whole_rig", "chain5_targets", "cli", "plots", "targets", "notes", "seconds"}
TIMING_KEYS = {"load", "read", "sample", "simulate", "passes", "write_back", "process", "save", "total"}
PAPER_CONFIGS = sorted(p.stem for p in (ROOT / "examples" / "paper").glob("*.yaml"))


def test_quick_bench_writes_results(tmp_path):
    pytest.importorskip("bpy")
    # No wall-clock bound here: speed is measured by the bench, and a timed test fails on a loaded machine
    # (49 s seen with other work running); the subprocess timeout only stops a hang.
    result = subprocess.run([sys.executable, str(ROOT / "bench" / "run.py"), "--quick", "--no-plots",
                             "--results", str(tmp_path), "--work", str(tmp_path / "work")],
                            capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]

    results = json.loads((tmp_path / "results.json").read_text())
    assert RESULT_KEYS <= set(results)
    assert results["schema"] == "overlap.bench/1"
    assert results["plan"]["quick"] and results["plan"]["runs"] == 1 and not results["plan"]["rigify"]
    assert results["environment"]["blender"]
    assert results["whole_rig"] == []  # no rigify in --quick

    rows = {r["config"]: r for r in results["rows"]}
    assert sorted(rows) == PAPER_CONFIGS  # every Table 3 scenario x variation
    for name, row in rows.items():
        assert row["scene"] == "chain5"
        assert row["n"] == 1
        assert TIMING_KEYS <= set(row["timings_s"]), name
        assert row["timings_s"]["process"]["median"] > 0
        assert row["naive"]["process_s"]["median"] > 0  # the listing baseline ran
        assert row["ratios"]["ours_over_naive"] > 0
        assert row["bake"] is None  # no bake in --quick
        assert row["msdeval"]["median"] >= 0  # every paper config names a reference
        assert row["naive"]["max_abs_diff_vs_ours"] < 1e-4, name  # the listings compute the same curves
        if "msd" in name:  # the FAST-insert loop ran and wrote Listing 2's keys
            assert row["fast"]["process_s"]["median"] > 0 and row["ratios"]["ours_over_fast"] > 0
            assert row["fast"]["keys_max_abs_diff_vs_naive"] < 1e-4, name
        else:
            assert row["fast"] is None
    # the paper's key counts on the 5-bone chain
    assert rows["bowrise_offset_linear"]["keys"]["median"] == 20
    assert rows["headturn_offset_overshoot_hard"]["keys"]["median"] == 28
    assert rows["fingers_msd_hair"]["keys"]["median"] == 1250

    for key in ("python_s", "import_bpy_s", "import_jobs_s"):
        assert results["startup"][key]["median"] > 0
    assert results["startup"]["import_bpy_inprocess_s"] > 0
    cold = results["cli"]["scenes"]["chain5"]  # no rigify in --quick
    for key in ("overlap_apply_s", "bare_open_save_s", "overlap_apply_no_bytecode_s"):
        assert cold[key]["median"] > 0 and set(cold["exit_codes"][key]) == {0}, key
    commands = results["cli"]["commands"]  # --help, presets and check of the apply's (up-to-date) output
    assert set(commands["commands"]) == {"help", "presets", "check"}
    assert all(set(codes) == {0} for codes in commands["exit_codes"].values()), commands["exit_codes"]
    warm = results["warm"]["chain5"]
    assert warm["first_apply_s"] > 0 and warm["apply_s"]["median"] > 0 and warm["bare_open_save_s"]["median"] > 0
    assert [r["keys"] for r in results["insert_scaling"]] == [250, 1000]  # Listing 2's insert vs FAST
    assert all(r["plain_s"] > 0 and r["fast_s"] > 0 for r in results["insert_scaling"])
    names = {t["name"] for t in results["targets"]}
    assert {"chain5_scenario_ms", "startup_cold_chain5_s", "startup_warm_chain5_s"} <= names
    for t in results["targets"]:
        assert t["met"] in (True, False) and t["measured"] is not None

    md = (tmp_path / "results.md").read_text()
    assert "| Mode / Preset |" in md and "Keys (paper)" in md and "## Targets" in md


# --------------------------------------------------------------------------- overlap_cli.plot
def test_plot_module_imports_without_bpy_or_matplotlib():
    code = BLOCK_BPY + "import overlap_cli.plot\nassert 'bpy' not in sys.modules\nassert 'matplotlib' not in sys.modules\n"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr


@pytest.mark.skipif(importlib.util.find_spec("matplotlib") is None, reason="matplotlib (the 'plot' extra) missing")
def test_plot_chain_writes_a_png_without_bpy(tmp_path):
    target = tmp_path / "chain.png"
    code = BLOCK_BPY + (
        "import numpy as np\n"
        "from overlap_cli.plot import plot_chain\n"
        "f = np.arange(1, 121)\n"
        "bones = {f'chain.00{i}': {'original': np.sin(f / 20), 'result': np.sin((f - 2 * i) / 20),\n"
        "                           'reference': list(np.sin((f - 2.5 * i) / 20))} for i in range(3)}\n"
        f"out = plot_chain({str(target)!r}, 'test', f, bones)\n"
        "assert 'bpy' not in sys.modules\n"
        "print(out)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    data = target.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) > 5000
    assert not [p for p in tmp_path.iterdir() if p.name != "chain.png"]  # no temporary file left


@pytest.mark.skipif(importlib.util.find_spec("matplotlib") is None, reason="matplotlib (the 'plot' extra) missing")
@pytest.mark.parametrize("frames, bones, message", [
    ([], {"a": {"original": []}}, "non-empty"),
    ([1, 2, 3], {}, "no bones"),
    ([1, 2, 3], {"a": {}}, "no curves"),
    ([1, 2, 3], {"a": {"result": [1.0, 2.0]}}, "2 values for 3 frames"),
])
def test_plot_chain_refuses_bad_input(tmp_path, frames, bones, message):
    from overlap_cli.plot import plot_chain

    with pytest.raises(ValueError, match=message):
        plot_chain(tmp_path / "x.png", "bad", frames, bones)
    assert not list(tmp_path.iterdir())


def test_quick_dynamics_bench_writes_its_target_table(tmp_path):
    pytest.importorskip("bpy")
    result = subprocess.run([sys.executable, str(ROOT / "bench" / "dynamics.py"), "--quick", "--results", str(tmp_path)],
                            capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    results = json.loads((tmp_path / "dynamics.json").read_text())
    assert results["schema"] == "overlap.bench.dynamics/2" and results["quick"]
    assert {t["what"].split(" (")[0] for t in results["targets"]} >= {
        "rigify: speed-up over the peers' way", "rigify: processing / bare frame_set loop",
        "chain5: processing / bare frame_set loop", "production: overlap with the meshes / without them"}
    runs = results["rigify"]["runs"]
    assert all(r["evaluated_frames"] for name in ("default", "frames", "step24") for r in runs[name])
    assert all(r["evaluated_subframes"] == 0 for r in runs["frames"])  # whole frames only
    assert "| what | target | measured | status |" in (tmp_path / "dynamics.md").read_text()
