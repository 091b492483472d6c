"""``blender -c overlap``: the handler the extension registers, called with argument lists as Blender would, against
the pip CLI run as a user runs it (same files, reports, stdout, stderr and exit codes).

pip bpy has no ``blender`` launcher, so the registered handler is called directly; it runs in this process, as it
would inside Blender, while ``overlap`` runs in a subprocess.
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
from pathlib import Path

import pytest
import yaml
from helpers import file_curves
from helpers import run_overlap as overlap

from overlap_cli.errors import EXIT_FAILED, EXIT_OK, EXIT_USAGE

VOLATILE = {"timings_s", "time_s", "peak_rss_mb", "seconds"}


@pytest.fixture
def command(extension):
    """The extension's ``overlap_cli.addon.command`` module (its registered handler is ``execute``)."""
    return importlib.import_module(f"{extension.__name__}.overlap_cli.addon.command")


@pytest.fixture
def two(tmp_path, chain5_blend):
    """Two identical folders (``blender -c`` runs in one, ``overlap`` in the other), each with two shots and a
    config, and a function that runs the handler like Blender does in a folder, capturing its output."""
    config = {"version": 1, "armature": "Rig", "action": "HeadTurn", "chains": {"neck": {"root": "chain.000"}},
              "reference": {"action": "HeadTurn_ref"},
              "pipeline": [{"pass": "offset", "preset": "ease_out"}, {"pass": "overshoot", "preset": "medium"}]}
    folders = []
    for name in ("blender", "pip"):
        folder = tmp_path / name
        (folder / "shots").mkdir(parents=True)
        for shot in ("sh010", "sh020"):
            shutil.copy(chain5_blend, folder / "shots" / f"{shot}.blend")
        (folder / "shot.yaml").write_text(yaml.safe_dump(config))
        folders.append(folder)
    return folders


def run_handler(command, capfd, folder: Path, *args) -> tuple[int, str, str]:
    """The registered handler with ``args`` (as ``blender -c overlap <args>`` passes them), in ``folder``."""
    kept = os.getcwd()
    os.chdir(folder)
    try:
        capfd.readouterr()
        code = command.execute([str(a) for a in args])
        out, err = capfd.readouterr()
    finally:
        os.chdir(kept)
    return code, out, err


def same_text(ours: str, theirs: str, folders) -> bool:
    return ours.replace(str(folders[0]), "<dir>") == theirs.replace(str(folders[1]), "<dir>")


def normalise(text: str, folder: Path):
    """JSON documents (one or one per line) with the folder's path and the timings taken out; the sha256 of
    the files overlap wrote too (a .blend names where it was saved)."""

    def clean(value):
        if isinstance(value, dict):
            out = {k: clean(v) for k, v in value.items() if k not in VOLATILE}
            if "sha256" in out and ".overlap." in str(out.get("path")):
                out["sha256"] = None
            return out
        if isinstance(value, list):
            return [clean(v) for v in value]
        if isinstance(value, str):
            return value.replace(str(folder), "<dir>")
        return value

    text = text.strip()
    docs = [json.loads(text)] if text.startswith("{\n") else [json.loads(line) for line in text.splitlines()]
    return [clean(d) for d in docs]


def test_help_is_the_cli_help_and_exits_0(command, capfd, tmp_path):
    for args in (["--help"], ["apply", "--help"], ["eval", "--help"]):
        code, out, _ = run_handler(command, capfd, tmp_path, *args)
        pip = overlap(*args)
        assert code == pip.returncode == EXIT_OK
        assert out.replace("blender -c overlap", "overlap") == pip.stdout


def test_apply_one_file_gives_the_cli_outputs(command, capfd, two):
    ours, theirs = two
    shot = Path("shots") / "sh010.blend"
    code, out, err = run_handler(command, capfd, ours, "apply", "shot.yaml", "-i", shot, "--json")
    pip = overlap("apply", "shot.yaml", "-i", shot, "--json", cwd=theirs)
    assert code == pip.returncode == EXIT_OK, err
    assert normalise(out, ours) == normalise(pip.stdout, theirs)
    assert same_text(err, pip.stderr, two)
    report = ours / "shots" / "sh010.overlap.report.json"
    assert normalise(report.read_text(), ours) == normalise((theirs / report.relative_to(ours)).read_text(), theirs)
    assert same_keys(two, "sh010.overlap.blend")


def same_keys(two, name: str, sub: str = "shots") -> bool:
    a, b = (file_curves(f / sub / name) for f in two)
    return a.keys() == b.keys() and all(
        all(a[k][field].tobytes() == b[k][field].tobytes() for field in a[k]) for k in a)


def test_batch_gives_the_cli_lines_files_and_exit_code(command, capfd, two):
    """A batch runs its workers from the extension's copy of overlap_cli (a Blender binary's Python has no bpy)."""
    ours, theirs = two
    args = ("apply", "shot.yaml", "shots/sh010.blend", "shots/sh020.blend", "--output-dir", "out", "-j", "2", "--json")
    code, out, err = run_handler(command, capfd, ours, *args)
    pip = overlap(*args, cwd=theirs)
    assert code == pip.returncode == EXIT_OK, err
    assert sorted(map(json.dumps, normalise(out, ours))) == sorted(map(json.dumps, normalise(pip.stdout, theirs)))
    for name in ("sh010.overlap.blend", "sh020.overlap.blend"):
        assert same_keys(two, name, "out")
    assert str(command.engine_root()) in command.worker_code()


def test_a_failing_file_fails_the_batch_the_same_way(command, capfd, two):
    ours, theirs = two
    args = ("apply", "shot.yaml", "shots/sh010.blend", "shots/missing.blend", "-j", "1")
    code, out, err = run_handler(command, capfd, ours, *args)
    pip = overlap(*args, cwd=theirs)
    assert code == pip.returncode == EXIT_FAILED
    failed = [line for line in out.splitlines() if line.startswith("failed")]
    assert failed == [line for line in pip.stdout.replace(str(theirs), str(ours)).splitlines()
                      if line.startswith("failed")]
    assert failed and f"{ours / 'shots' / 'missing.blend'}: file not found" in failed[0]


@pytest.mark.parametrize("args, expected", [
    (("apply", "nothere.yaml", "-i", "shots/sh010.blend"), EXIT_USAGE),
    (("apply", "shot.yaml", "-i", "shots/missing.blend"), EXIT_FAILED),
    (("reset", "shots/sh010.blend"), EXIT_FAILED),  # never processed: nothing to reset
    (("frobnicate",), EXIT_USAGE),
    (("eval", "shots/sh010.blend", "--reference-action", "HeadTurn_rf"), EXIT_FAILED),
])
def test_errors_give_the_cli_line_and_exit_code(command, capfd, two, args, expected):
    ours, theirs = two
    code, out, err = run_handler(command, capfd, ours, *args)
    pip = overlap(*args, cwd=theirs)
    assert code == pip.returncode == expected
    assert same_text(out, pip.stdout, two)
    assert same_text(err.replace("blender -c overlap", "overlap"), pip.stderr, two)
    assert len(err.strip().splitlines()) == 1 or args == ("frobnicate",)  # click's usage error: usage + one line


def test_reset_eval_inspect_presets_match(command, capfd, two):
    ours, theirs = two
    for folder in two:
        assert overlap("apply", "shot.yaml", "-i", "shots/sh010.blend", "-q", cwd=folder).returncode == 0
    runs = [("eval", "shots/sh010.overlap.blend", "--reference-action", "HeadTurn_ref", "--json"),
            ("inspect", "shots/sh010.overlap.blend", "--json"),
            ("presets", "--passes", "--json"),
            ("reset", "shots/sh010.overlap.blend", "--json")]
    for args in runs:
        code, out, err = run_handler(command, capfd, ours, *args)
        pip = overlap(*args, cwd=theirs)
        assert code == pip.returncode == EXIT_OK, (args, err)
        assert normalise(out, ours) == normalise(pip.stdout, theirs), args
    assert same_keys(two, "sh010.overlap.reset.blend")
