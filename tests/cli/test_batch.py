"""Many files in one run: failures and crashes are contained, interruptions leave nothing half-written."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
from helpers import run_overlap as overlap

from overlap_cli.errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE


def curves_of(path):
    """Every key attribute of every F-Curve of HeadTurn in ``path``, as comparable tuples."""
    import bpy

    from overlap_cli.blend import compat
    from overlap_cli.blend.fcurves import read_keys

    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    action = bpy.data.actions["HeadTurn"]
    fcurves = compat.action_fcurves(action, action.slots[0] if compat.LAYERED else None)
    return {(fc.data_path, fc.array_index): {k: v.tobytes() for k, v in read_keys(fc).items()} for fc in fcurves}


def temp_files(folder):
    return [p for p in folder.rglob("*") if ".overlap-tmp-" in p.name]


def test_fifty_files_five_bad(shots, tmp_path):
    config, paths = shots(45)
    bad = tmp_path / "shots"
    (bad / "empty.blend").write_bytes(b"")
    (bad / "random.blend").write_bytes(os.urandom(10000))
    (bad / "truncated.blend").write_bytes(paths[0].read_bytes()[:5000])
    (bad / "folder.blend").mkdir()
    inputs = paths + [bad / "empty.blend", bad / "random.blend", bad / "truncated.blend", bad / "folder.blend",
                      bad / "missing.blend"]
    listing = tmp_path / "inputs.txt"
    listing.write_text("\n".join(map(str, inputs)) + "\n")
    before = {p: p.read_bytes() for p in paths}
    out = tmp_path / "out"
    out.mkdir()
    result = overlap("apply", config, "--inputs-from", listing, "--output-dir", out, "--jobs", 2, "--json")
    assert result.returncode == EXIT_FAILED, result.stderr
    lines = [json.loads(line) for line in result.stdout.splitlines()]
    assert len(lines) == 50
    ok = [r for r in lines if r["status"] == "ok"]
    failed = [r for r in lines if r["status"] == "failed"]
    assert len(ok) == 45 and len(failed) == 5
    assert all(r["keys_before"] == 20 and r["keys_after"] == 28 for r in ok)
    for r in failed:
        assert "\n" not in r["error"] and os.path.basename(r["input"]) in r["error"]
    assert sorted(p.name for p in out.glob("*.blend")) == sorted(f"{p.stem}.overlap.blend" for p in paths)
    assert len(list(out.glob("*.report.json"))) == 45
    assert all(p.read_bytes() == data for p, data in before.items())  # inputs byte-identical
    assert temp_files(tmp_path) == []
    assert "45 ok, 5 failed of 50 files" in result.stderr


def test_a_crashing_file_does_not_stop_the_others(shots, tmp_path):
    config, paths = shots(4)
    result = overlap("apply", config, *paths, "--jobs", 1, "--json", env={"OVERLAP_FAULT_CRASH": "sh001.blend"})
    assert result.returncode == EXIT_FAILED
    lines = {os.path.basename(r["input"]): r for r in map(json.loads, result.stdout.splitlines())}
    assert lines["sh001.blend"]["status"] == "failed" and "crashed Blender" in lines["sh001.blend"]["error"]
    assert "SIGABRT" in lines["sh001.blend"]["error"]
    assert [lines[f"sh00{i}.blend"]["status"] for i in (0, 2, 3)] == ["ok", "ok", "ok"]
    assert not (tmp_path / "shots" / "sh001.overlap.blend").exists()
    assert temp_files(tmp_path) == []


def test_a_hanging_file_is_stopped_by_the_timeout(shots, tmp_path):
    config, paths = shots(3)
    started = time.perf_counter()
    result = overlap("apply", config, *paths, "--jobs", 1, "--timeout", 10, "--json", env={"OVERLAP_FAULT_HANG": "sh001.blend"})
    assert time.perf_counter() - started < 60
    assert result.returncode == EXIT_FAILED
    lines = {os.path.basename(r["input"]): r for r in map(json.loads, result.stdout.splitlines())}
    assert "longer than --timeout 10 s" in lines["sh001.blend"]["error"]
    assert [lines[f"sh00{i}.blend"]["status"] for i in (0, 2)] == ["ok", "ok"]
    assert temp_files(tmp_path) == []


def test_fault_hooks_ignore_empty_and_partial_values(shots):
    # only a file's exact name acts: an empty or stray variable in a farm's environment does nothing
    config, paths = shots(2)
    result = overlap("apply", config, *paths, "--jobs", 1, "--timeout", 30, "--json",
                     env={"OVERLAP_FAULT_CRASH": "", "OVERLAP_FAULT_HANG": "sh00"})
    assert result.returncode == EXIT_OK, result.stdout + result.stderr
    assert [json.loads(line)["status"] for line in result.stdout.splitlines()] == ["ok", "ok"]


def without_action(source, target, name="HeadTurn"):
    """A copy of ``source`` whose action ``name`` is renamed: the config's action is not in it."""
    import bpy

    bpy.ops.wm.open_mainfile(filepath=str(source), load_ui=False)
    bpy.data.actions[name].name = f"{name}_renamed"
    bpy.ops.wm.save_as_mainfile(filepath=str(target))
    return target


def test_one_file_from_stdin_is_still_a_batch_and_its_failure_names_the_input(shots, tmp_path):
    config, paths = shots(1)
    bad = without_action(paths[0], tmp_path / "shots" / "bad.blend")
    result = subprocess.run([sys.executable, "-m", "overlap_cli", "apply", str(config), "--inputs-from", "-",
                             "--json"], input=f"{bad}\n", capture_output=True, text=True, timeout=300)
    assert result.returncode == EXIT_FAILED, result.stderr
    (record,) = [json.loads(line) for line in result.stdout.splitlines()]
    assert record["input"] == str(bad) and record["status"] == "failed" and record["exit_code"] == EXIT_FAILED
    # the error itself names the config (where the action is named): the record still starts with the shot
    assert record["error"].startswith(f"{bad}: ") and "batch.yaml" in record["error"]
    assert "no action 'HeadTurn'" in record["error"] and "\n" not in record["error"]
    assert record["keys_before"] is None and record["warnings"] == []


def test_plain_lines_name_the_input_and_output_dir_is_created(shots, tmp_path):
    config, paths = shots(1)
    bad = without_action(paths[0], tmp_path / "shots" / "bad.blend")
    out = tmp_path / "new" / "out"  # neither folder exists yet
    result = overlap("apply", config, paths[0], bad, "--output-dir", out, "--jobs", 1)
    assert result.returncode == EXIT_FAILED, result.stderr
    lines = sorted(result.stdout.splitlines())
    assert len(lines) == 2
    assert lines[0].startswith(f"failed  {bad}: ") and "no action 'HeadTurn'" in lines[0]
    assert lines[1].startswith(f"ok      {paths[0]} -> {out / 'sh000.overlap.blend'}")
    assert sorted(p.name for p in out.iterdir()) == ["sh000.overlap.blend", "sh000.overlap.report.json"]


def test_one_file_argument_gives_a_batch_line(shots):
    config, paths = shots(1)
    result = overlap("apply", config, paths[0])
    assert result.returncode == EXIT_OK, result.stderr
    (line,) = result.stdout.splitlines()
    assert line.startswith(f"ok      {paths[0]} -> ") and "(20 -> 28 keys" in line
    assert "1 ok, 0 failed of 1 files" in result.stderr


def test_empty_input_list_is_an_empty_batch(shots, tmp_path):
    config, _ = shots(1)
    listing = tmp_path / "none.txt"
    listing.write_text("\n")
    result = overlap("apply", config, "--inputs-from", listing, "--json")
    assert result.returncode == EXIT_OK, result.stderr
    assert result.stdout == "" and "0 ok, 0 failed of 0 files" in result.stderr


def test_plain_lines_when_not_a_terminal(shots):
    config, paths = shots(3)
    result = overlap("apply", config, *paths, "--jobs", 2)
    assert result.returncode == EXIT_OK, result.stderr
    lines = result.stdout.splitlines()
    assert len(lines) == 3 and all(line.startswith("ok ") for line in lines)


def test_duplicate_outputs_are_a_usage_error(shots, tmp_path):
    config, paths = shots(1)
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(paths[0], other / paths[0].name)
    result = overlap("apply", config, paths[0], other / paths[0].name, "--output-dir", tmp_path / "new" / "out")
    assert result.returncode == EXIT_USAGE and "would write the same output" in result.stderr
    assert not (tmp_path / "new").exists()  # a usage error writes nothing, not even the output folder


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_batch_leaves_no_partial_output_and_reruns(shots, tmp_path, signum):
    config, paths = shots(40)
    out = tmp_path / "out"
    out.mkdir()
    args = [sys.executable, "-m", "overlap_cli", "apply", str(config), *map(str, paths), "--output-dir", str(out),
            "--jobs", "2", "--json"]
    process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = process.stdout.readline()  # wait until files are being processed
    assert json.loads(first)["status"] == "ok"
    process.send_signal(signum)
    try:
        rest, stderr = process.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        raise
    assert process.returncode == EXIT_INTERRUPTED, stderr
    assert "interrupted" in stderr
    assert "Traceback" not in stderr  # an interruption is no bug: no worker thread's error either
    assert temp_files(tmp_path) == []
    written = sorted(out.glob("*.overlap.blend"))
    assert 1 <= len(written) < 40
    for path in written:  # every output present is complete
        info = overlap("inspect", path, "--json")
        assert info.returncode == 0 and json.loads(info.stdout)["processed"] is True
    rerun = overlap("apply", config, *paths, "--output-dir", out, "--jobs", 2)
    assert rerun.returncode == EXIT_OK, rerun.stderr
    assert len(list(out.glob("*.overlap.blend"))) == 40
    # the same curves as an uninterrupted run (the .blend bytes themselves differ from run to run)
    clean = tmp_path / "clean"
    clean.mkdir()
    picks = [paths[0], paths[len(paths) // 2], paths[-1]]
    assert overlap("apply", config, *picks, "--output-dir", clean, "--jobs", 1).returncode == EXIT_OK
    for path in picks:
        name = f"{path.stem}.overlap.blend"
        assert curves_of(out / name) == curves_of(clean / name), name


def test_rerun_on_outputs_is_idempotent(shots, tmp_path):
    config, paths = shots(2)
    assert overlap("apply", config, *paths, "--jobs", 1).returncode == EXIT_OK
    outputs = sorted((tmp_path / "shots").glob("*.overlap.blend"))
    again = tmp_path / "again"
    again.mkdir()
    assert overlap("apply", config, *outputs, "--output-dir", again, "--jobs", 1).returncode == EXIT_OK
    for first, second in zip(outputs, sorted(again.glob("*.blend"))):
        a = json.loads(overlap("eval", first, "--reference-action", "HeadTurn_ref", "--json").stdout)["msdeval"]
        b = json.loads(overlap("eval", second, "--reference-action", "HeadTurn_ref", "--json").stdout)["msdeval"]
        assert a["channels"] == b["channels"]
