"""The command as a user runs it: real subprocesses, exit codes, files on disk."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import yaml
from helpers import chain5_config, run_overlap

from overlap_cli.errors import EXIT_FAILED, EXIT_OK, EXIT_USAGE
from overlap_cli.passes import PASSES


def overlap(*args, cwd=None, timeout=120):
    """Run ``python -m overlap_cli`` (the console script's code path, os._exit included)."""
    return run_overlap(*args, cwd=cwd, timeout=timeout)


def write_config(work, **overrides):
    path = work / "shot.yaml"
    path.write_text(yaml.safe_dump(chain5_config(**overrides), sort_keys=False))
    return path


def leftovers(folder):
    return [p.name for p in folder.iterdir() if ".overlap-tmp-" in p.name]


def test_apply_json_on_stdout_is_clean(work):
    result = overlap("apply", write_config(work), "--json")
    assert result.returncode == EXIT_OK, result.stderr
    report = json.loads(result.stdout)  # nothing but the report on stdout: Blender's chatter is kept off it
    assert report["status"] == "ok" and (work / "out.blend").exists()
    assert json.loads((work / "out.json").read_text())["output"]["sha256"] == report["output"]["sha256"]


def test_refuses_to_overwrite_input_without_in_place(work):
    before = (work / "shot.blend").read_bytes()
    result = overlap("apply", write_config(work, output="shot.blend"))
    assert result.returncode == EXIT_USAGE
    assert "pass --in-place" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert (work / "shot.blend").read_bytes() == before


def test_in_place_overwrites_atomically(work):
    result = overlap("apply", write_config(work, output="shot.blend"), "--in-place")
    assert result.returncode == EXIT_OK, result.stderr
    assert leftovers(work) == []
    info = json.loads(overlap("inspect", work / "shot.blend", "--json").stdout)
    assert info["processed"] is True


@pytest.mark.parametrize(
    "setup, message",
    [
        (lambda w: (w / "shot.blend").write_bytes(b""), "empty file (0 bytes)"),
        (lambda w: (w / "shot.blend").write_bytes(os.urandom(4096)), "not a .blend file"),
        (lambda w: (w / "shot.blend").unlink(), "file not found"),
    ],
)
def test_unreadable_input_is_one_line_exit_1(work, setup, message):
    setup(work)
    result = overlap("apply", write_config(work))
    assert result.returncode == EXIT_FAILED
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "shot.blend" in lines[0]
    assert not (work / "out.blend").exists() and leftovers(work) == []


def test_truncated_blend(work):
    data = (work / "shot.blend").read_bytes()
    (work / "shot.blend").write_bytes(data[: len(data) // 3])
    result = overlap("apply", write_config(work))
    assert result.returncode == EXIT_FAILED, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "shot.blend" in result.stderr
    assert not (work / "out.blend").exists()


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"armature": "Rgi"}, "armature: no object 'Rgi' in shot.blend (did you mean 'Rig'?)"),
        ({"action": "HedTurn"}, "action: no action 'HedTurn' in shot.blend (did you mean 'HeadTurn'"),
        ({"chains": {"neck": ["chain.000", "chian.001"]}}, "chains.neck: no bone 'chian.001' in armature 'Rig' (did you mean 'chain.001'"),
    ],
)
def test_names_not_in_the_file_get_suggestions(work, overrides, message):
    result = overlap("apply", write_config(work, **overrides))
    assert result.returncode == EXIT_FAILED
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not (work / "out.blend").exists()


def test_config_error_is_exit_2_and_nothing_is_opened(work):
    result = overlap("apply", write_config(work, pipeline=[{"pass": "msd", "k": 9.0, "m": 1.0, "d": 0.5}]))
    assert result.returncode == EXIT_USAGE
    assert "pipeline[0]: unstable spring" in result.stderr and "4 - 2d = 3" in result.stderr


def test_missing_output_folder(work):
    result = overlap("apply", write_config(work, output="nowhere/out.blend"))
    assert result.returncode == EXIT_USAGE and "output folder does not exist" in result.stderr


def test_read_only_output_folder_leaves_nothing(work, tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root ignores folder permissions")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    result = overlap("apply", write_config(work), "-o", ro / "out.blend")
    assert result.returncode == EXIT_FAILED and "not writable" in result.stderr


def test_write_that_fails_midway_leaves_no_output(work):
    # a file-size limit makes Blender's write fail part-way (it would say "Error: Success")
    script = (
        "import resource, sys, runpy\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))\n"
        "import signal; signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        "sys.argv = ['overlap', 'apply', sys.argv[1]]\n"
        "runpy.run_module('overlap_cli', run_name='__main__')\n"
    )
    config = write_config(work)
    result = subprocess.run([sys.executable, "-c", script, str(config)], capture_output=True, text=True, timeout=120)
    assert result.returncode == EXIT_FAILED, result.stderr
    assert "out.blend" in result.stderr and "file-size limit" in result.stderr and "Error: Success" not in result.stderr
    assert not (work / "out.blend").exists() and leftovers(work) == []


def test_presets_json_lists_sources():
    result = overlap("presets", "--json")
    assert result.returncode == EXIT_OK
    rows = json.loads(result.stdout)
    assert {(r["pass"], r["name"]) for r in rows} >= {("msd", "hair"), ("overshoot", "hard"), ("offset", "ease_out")}
    assert all(r["source"].endswith(".yaml") for r in rows)


def test_presets_passes_lists_every_parameter_from_the_pass_table():
    result = overlap("presets", "--passes", "--json")
    assert result.returncode == EXIT_OK
    passes = json.loads(result.stdout)
    assert list(passes) == list(PASSES)  # every pass, in the table's order
    dynamics = {p["name"]: p for p in passes["dynamics"]["params"]}
    assert dynamics["drag"]["range"] == "0..1" and dynamics["step_hz"]["unit"] == "Hz"
    assert dynamics["keys"]["choices"] == ["dense", "sparse"] and dynamics["gravity_dir"]["default"] == [0, 0, -1]
    assert {(r["pass"], r["name"]) for r in json.loads(overlap("presets", "--json").stdout)} >= {
        ("dynamics", n) for n in ("hair", "tail", "ear", "cloth_strip", "heavy")}


def test_reset_of_unprocessed_file_is_clear(work):
    result = overlap("reset", work / "shot.blend", "-o", work / "r.blend")
    assert result.returncode == EXIT_FAILED and "nothing to reset" in result.stderr


@pytest.fixture
def full_disk(tmp_path):
    """A 64 KiB tmpfs: too small for the output (needs root; skipped elsewhere)."""
    mount = tmp_path / "full"
    mount.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    (mount / "filler").write_bytes(b"\0" * 60000)
    yield mount
    subprocess.run(["umount", str(mount)], check=True)


def test_full_disk_says_so_and_leaves_nothing(work, full_disk):
    result = overlap("apply", write_config(work), "-o", full_disk / "out.blend")
    assert result.returncode == EXIT_FAILED, result.stderr
    assert "disk is full" in result.stderr and "Error: Success" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in full_disk.iterdir()) == ["filler"]


def test_immutable_output_folder(work, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    if subprocess.run(["chattr", "+i", str(locked)], capture_output=True).returncode:
        pytest.skip("chattr +i not permitted here")
    try:
        result = overlap("apply", write_config(work), "-o", locked / "out.blend")
    finally:
        subprocess.run(["chattr", "-i", str(locked)], check=True)
    assert result.returncode == EXIT_FAILED, result.stderr
    assert "out.blend" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert list(locked.iterdir()) == []


def test_plot_writes_one_picture_per_chain_and_channel(work):
    pytest.importorskip("matplotlib")
    from click.testing import CliRunner

    from overlap_cli.cli import cli

    config = write_config(work, reference={"action": "HeadTurn_ref"})
    result = CliRunner().invoke(cli, ["apply", str(config), "--plot", str(work / "plots"), "--json"],
                                catch_exceptions=False)
    assert result.exit_code == 0, result.output
    report = json.loads(result.output[result.output.index("{"):])
    pictures = sorted((work / "plots").glob("*.png"))
    assert [p.name for p in pictures] == ["out.neck.rotation_euler[0].png"]
    assert report["plots"] == [str(pictures[0])]
    assert pictures[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and pictures[0].stat().st_size > 10000


def test_plot_in_a_batch_is_a_usage_error(work):
    result = overlap("apply", write_config(work), work / "shot.blend", work / "shot.blend", "--plot", work / "p")
    assert result.returncode == EXIT_USAGE and "--plot" in result.stderr


def test_missing_report_folder_is_a_usage_error(work):
    result = overlap("apply", write_config(work), "--report", work / "nope" / "r.json")
    assert result.returncode == EXIT_USAGE and "report folder does not exist" in result.stderr
    assert not (work / "out.blend").exists()


def test_reset_in_place(work):
    assert overlap("apply", write_config(work)).returncode == EXIT_OK
    result = overlap("reset", work / "out.blend", "--in-place")
    assert result.returncode == EXIT_OK, result.stderr
    assert json.loads(overlap("inspect", work / "out.blend", "--json").stdout)["processed"] is False
    assert leftovers(work) == []


def test_reset_quiet_prints_nothing_and_still_writes(work):
    assert overlap("apply", write_config(work)).returncode == EXIT_OK
    loud = overlap("reset", work / "out.blend", "-o", work / "loud.blend")
    assert loud.returncode == EXIT_OK and "wrote" in loud.stdout  # without -q it says what it did
    result = overlap("reset", work / "out.blend", "-o", work / "quiet.blend", "--quiet")
    assert result.returncode == EXIT_OK, result.stderr
    assert result.stdout == "" and result.stderr == ""
    assert json.loads(overlap("inspect", work / "quiet.blend", "--json").stdout)["processed"] is False
