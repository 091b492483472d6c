"""``overlap check``: CI on an animation repository tells an up-to-date file from a stale, edited, unprocessed
or foreign one, one line per file, exit 0/1; JUnit for the CI's test view; the pre-commit hook runs it."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from helpers import chain5_config
from helpers import run_overlap as overlap

from overlap_cli.errors import EXIT_FAILED, EXIT_OK, EXIT_USAGE

ROOT = Path(__file__).resolve().parents[2]
PROCESSED = ('pose.bones["chain.003"].rotation_euler', 0)


def check(*args):
    """``overlap check ...`` in this process (click's CliRunner; bpy is imported once): most cases here run it
    this way to keep the suite quick, the JSON, JUnit, exit-2 and pre-commit cases as subprocesses."""
    from click.testing import CliRunner

    from overlap_cli.cli import cli

    result = CliRunner().invoke(cli, ["check", *map(str, args)], catch_exceptions=False)
    return subprocess.CompletedProcess(args, result.exit_code, result.stdout, result.stderr)


def config_file(folder: Path, name: str = "anim.yaml", **overrides) -> Path:
    cfg = chain5_config(**{"pipeline": [{"pass": "offset", "preset": "linear"}, {"pass": "overshoot", "preset": "hard"}],
                           **overrides})
    for key in ("input", "output", "report"):
        cfg.pop(key, None)
    path = folder / name
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


@pytest.fixture(scope="session")
def processed_repo(tmp_path_factory, chain5_blend):
    """An animation repository: ``anim.yaml`` and shots sh000-sh002 processed in place with it, sh003 never."""
    folder = tmp_path_factory.mktemp("anim_repo")
    for i in range(4):
        shutil.copy(chain5_blend, folder / f"sh{i:03d}.blend")
    config = config_file(folder)
    done = overlap("apply", config, *(folder / f"sh{i:03d}.blend" for i in range(3)), "--in-place", "-j", 1)
    assert done.returncode == EXIT_OK, done.stderr
    return folder


@pytest.fixture
def repo(tmp_path, processed_repo):
    """A fresh copy of the processed repository (the files record the original's config path)."""
    shutil.copytree(processed_repo, tmp_path, dirs_exist_ok=True)
    return tmp_path


def lines(result) -> dict[str, str]:
    """stdout lines by file name."""
    out = {}
    for line in result.stdout.splitlines():
        name = next(part for part in line.replace(":", " ").split() if part.endswith(".blend"))
        out[Path(name).name] = line
    return out


def edit_key(path: Path, target=PROCESSED, frame_index=1, delta=0.25):
    """Move one key of a processed channel by hand, as an animator would, and save."""
    import bpy

    from overlap_cli.blend import compat

    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    action = bpy.data.actions["HeadTurn"]
    fcurves = compat.action_fcurves(action, action.slots[0] if compat.LAYERED else None)
    fc = next(f for f in fcurves if (f.data_path, f.array_index) == target)
    fc.keyframe_points[frame_index].co.y += delta
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


def set_backup(path: Path, **values):
    """Rewrite fields of what overlap stored in the file (a file from another overlap version)."""
    import bpy

    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    data = bpy.data.actions["HeadTurn"]["overlap"]
    for key, value in values.items():
        data[key] = value
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


def test_processed_files_are_up_to_date_and_exit_0(repo):
    result = check(repo / "anim.yaml", *(repo / f"sh{i:03d}.blend" for i in range(3)))
    assert result.returncode == EXIT_OK, result.stdout + result.stderr
    assert sorted(lines(result)) == ["sh000.blend", "sh001.blend", "sh002.blend"]
    assert all(line.startswith("up to date ") for line in lines(result).values())
    assert "3 up to date, 0 not up to date of 3 files" in result.stderr


def test_each_kind_of_stale_file_gets_its_one_line_and_exit_1(repo, tmp_path):
    edit_key(repo / "sh001.blend")
    set_backup(repo / "sh002.blend", tool_version="0.0.9")
    (repo / "junk.blend").write_bytes(b"not a blend file at all")
    files = [repo / f"sh{i:03d}.blend" for i in range(4)] + [repo / "junk.blend", repo / "missing.blend"]
    result = check(repo / "anim.yaml", *files)
    assert result.returncode == EXIT_FAILED, result.stderr
    got = lines(result)
    assert len(result.stdout.splitlines()) == len(files)  # one line per file, in order
    assert [Path(next(p for p in ln.replace(':', ' ').split() if p.endswith('.blend'))).name
            for ln in result.stdout.splitlines()] == [f.name for f in files]
    assert got["sh000.blend"].startswith("up to date ")
    assert got["sh001.blend"].startswith(f"edited         {repo / 'sh001.blend'}: action 'HeadTurn': 1 processed "
                                         "channel(s) edited since overlap wrote them: ")
    assert f"{PROCESSED[0]}[0] (keys at frames" in got["sh001.blend"]
    assert got["sh002.blend"].startswith("incompatible ") and "overlap 0.0.9" in got["sh002.blend"]
    assert got["sh003.blend"].startswith("not processed ") and "not processed by overlap" in got["sh003.blend"]
    assert got["junk.blend"].startswith("failed ") and "not a .blend file" in got["junk.blend"]
    assert got["missing.blend"].startswith("failed ") and "file not found" in got["missing.blend"]
    assert "1 up to date, 5 not up to date of 6 files" in result.stderr
    for f in files[:4]:  # check never writes
        assert not list(repo.glob(f".{f.stem}*tmp*"))


def test_another_config_is_told_apart_but_a_moved_or_renamed_one_is_not(repo, tmp_path, processed_repo):
    other = tmp_path / "other"
    other.mkdir()
    moved = config_file(other, "renamed.yaml")  # same content elsewhere: same digest
    changed = config_file(other, "changed.yaml", pipeline=[{"pass": "offset", "preset": "ease_out"}])
    assert check(moved, repo / "sh000.blend").returncode == EXIT_OK
    result = check(changed, repo / "sh000.blend")
    assert result.returncode == EXIT_FAILED
    (line,) = result.stdout.splitlines()
    assert line.startswith("other config ") and str(processed_repo / "anim.yaml") in line  # where it was


def test_a_preset_that_changed_makes_the_file_stale(repo, tmp_path):
    """The digest holds the presets expanded: the same config with another 'hard' overshoot is another config."""
    presets = tmp_path / "presets" / "overshoot"
    presets.mkdir(parents=True)
    (presets / "hard.yaml").write_text(yaml.safe_dump({"pass": "overshoot", "description": "harder",
                                                        "params": {"strength": 0.4, "frames": 3, "decay": 0.5}}))
    assert check(repo / "anim.yaml", repo / "sh000.blend").returncode == EXIT_OK
    result = check(repo / "anim.yaml", repo / "sh000.blend", "--presets", tmp_path / "presets")
    assert result.returncode == EXIT_FAILED and result.stdout.startswith("other config ")


@pytest.mark.parametrize("values, says", [
    ({"tool_version": "9.0.0"}, "overlap 9.0.0 (newer)"),
    ({"tool_version": "0.2.0"}, "overlap 0.2.0 (newer)"),
    ({"tool_version": ""}, "did not record its version"),
    ({"schema": "overlap.backup/3"}, "'overlap.backup/3'"),
])
def test_a_file_from_an_incompatible_overlap(repo, values, says):
    set_backup(repo / "sh000.blend", **values)
    result = check(repo / "anim.yaml", repo / "sh000.blend")
    assert result.returncode == EXIT_FAILED
    assert result.stdout.startswith("incompatible ") and says in result.stdout, result.stdout


def test_a_patch_release_of_the_same_series_is_compatible(repo):
    from overlap_cli import __version__

    major, minor, *_ = __version__.split(".")
    set_backup(repo / "sh000.blend", tool_version=f"{major}.{minor}.99")
    assert check(repo / "anim.yaml", repo / "sh000.blend").returncode == EXIT_OK


def test_json_lines_and_junit(repo, tmp_path):
    import junitparser

    edit_key(repo / "sh001.blend")
    listing = tmp_path / "files.txt"
    listing.write_text("".join(f"{repo / f'sh{i:03d}.blend'}\n" for i in (0, 1, 3)))
    report = tmp_path / "ci" / "check.xml"
    report.parent.mkdir()
    result = overlap("check", repo / "anim.yaml", "--inputs-from", listing, "--json", "--junit", report)
    assert result.returncode == EXIT_FAILED, result.stderr
    records = [json.loads(line) for line in result.stdout.splitlines()]  # each validated by conftest's schema hook
    assert [r["status"] for r in records] == ["up_to_date", "edited", "not_processed"]
    assert [r["exit_code"] for r in records] == [0, 1, 1]
    assert records[1]["actions"][0]["edited_channels"][0].startswith(f"{PROCESSED[0]}[0] (keys at frames")
    assert records[0]["actions"][0]["recorded"]["config_digest"] == records[0]["config_digest"]

    suite = junitparser.JUnitXml.fromfile(str(report))
    cases = [case for s in suite for case in s]
    assert [c.name for c in cases] == [r["input"] for r in records]
    assert [bool(c.result) for c in cases] == [False, True, True]
    failure = cases[1].result[0]
    assert isinstance(failure, junitparser.Failure) and failure.type == "edited"
    assert failure.message == f"{records[1]['input']}: {records[1]['message']}" and "\n" not in failure.message
    assert suite.tests == 3 and suite.failures == 2


def test_quiet_leaves_out_up_to_date_lines(repo):
    result = check(repo / "anim.yaml", repo / "sh000.blend", repo / "sh003.blend", "-q")
    assert result.returncode == EXIT_FAILED
    assert [Path(ln.split()[2].rstrip(":")).name for ln in result.stdout.splitlines()] == ["sh003.blend"]


@pytest.mark.parametrize("args, says", [
    (["--junit", "/nonexistent/folder/x.xml"], "JUnit report folder does not exist"),
    (["--presets", "/nonexistent/presets"], "presets folder not found: /nonexistent/presets"),
])
def test_usage_errors_are_one_line_exit_2(repo, args, says):
    result = overlap("check", repo / "anim.yaml", repo / "sh000.blend", *args)
    assert result.returncode == EXIT_USAGE and says in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and result.stdout == ""


def test_a_bad_config_is_exit_2_before_any_file_is_read(repo):
    bad = repo / "bad.yaml"
    bad.write_text(yaml.safe_dump(chain5_config(pipeline=[{"pass": "offset", "falloff": "ease-out"}])))
    result = overlap("check", bad, repo / "sh000.blend")
    assert result.returncode == EXIT_USAGE and "did you mean 'ease_out'" in result.stderr and result.stdout == ""


def test_the_pre_commit_hook_runs_check_on_the_committed_blend_files(repo, tmp_path):
    """pre-commit itself (try-repo on this checkout) runs the hook from .pre-commit-hooks.yaml on staged files."""
    from pre_commit.clientlib import load_manifest

    hooks = {h["id"]: h for h in load_manifest(str(ROOT / ".pre-commit-hooks.yaml"))}  # pre-commit's own validation
    assert set(hooks) == {"overlap-check", "overlap-check-system"}
    assert all(h["entry"].split()[:2] == ["overlap", "check"] and h["files"] == r"\.blend$" for h in hooks.values())
    edit_key(repo / "sh001.blend")
    shutil.copy(repo / "anim.yaml", repo / "overlap.yaml")  # the hooks' default config (same content: same digest)
    git = {"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@t",
           "PRE_COMMIT_HOME": str(tmp_path / "pre-commit-home"),
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    for cmd in (["git", "init", "-q"], ["git", "add", "overlap.yaml", "sh000.blend", "sh001.blend"]):
        subprocess.run(cmd, cwd=repo, check=True, env={**os.environ, **git})
    # the hooks as published: a repository holding this checkout's .pre-commit-hooks.yaml, whatever git state
    # the checkout is in (try-repo clones a repository; a 'system' hook installs nothing from it)
    published = tmp_path / "hooks-repo"
    published.mkdir()
    shutil.copy(ROOT / ".pre-commit-hooks.yaml", published)
    for cmd in (["git", "init", "-q"], ["git", "add", "."], ["git", "commit", "-q", "-m", "hooks"]):
        subprocess.run(cmd, cwd=published, check=True, env={**os.environ, **git})

    def run_hook(*files):
        return subprocess.run([sys.executable, "-m", "pre_commit", "try-repo", str(published), "overlap-check-system",
                               "--verbose", "--files", *files], cwd=repo, capture_output=True, text=True,
                              timeout=300, env={**os.environ, **git})

    ok = run_hook("sh000.blend")
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "up to date" in ok.stdout
    stale = run_hook("sh000.blend", "sh001.blend", "overlap.yaml")  # the yaml is filtered out by the hook's files:
    assert stale.returncode == 1, stale.stdout + stale.stderr
    assert "edited" in stale.stdout and "sh001.blend" in stale.stdout and "Failed" in stale.stdout


def test_a_shot_with_two_characters_names_the_action_that_is_stale(shot):
    """The production-shaped shot (library override, NLA, a second character): each processed action is checked,
    and the line names only the one whose channels were edited."""
    import bpy

    from overlap_cli.blend import compat

    config = shot.parent / "cfg.yaml"
    config.write_text(yaml.safe_dump({"chains": {"neck": {"root": "chain.000", "armature": "Rig", "action": "Shot"},
                                                 "tail": {"root": "tail.000", "armature": "Fox"}},
                                      "pipeline": [{"pass": "offset", "base_delay": 2.0}]}))
    assert overlap("apply", config, shot, "--in-place", "-j", 1).returncode == EXIT_OK
    assert check(config, shot).returncode == EXIT_OK
    bpy.ops.wm.open_mainfile(filepath=str(shot), load_ui=False)
    action = bpy.data.actions["FoxWag"]
    fc = next(f for f in compat.action_fcurves(action, action.slots[0] if compat.LAYERED else None)
              if '"tail.002"' in f.data_path)  # the root's delay is 0: tail.000 is left as it was
    fc.keyframe_points[1].co.y += 0.3
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))
    result = check(config, shot, "--json")
    assert result.returncode == EXIT_FAILED
    (record,) = [json.loads(line) for line in result.stdout.splitlines()]
    assert [(a["action"], a["status"]) for a in record["actions"]] == [("Shot", "up_to_date"), ("FoxWag", "edited")]
    assert record["status"] == "edited" and record["message"].startswith("action 'FoxWag': 1 processed channel(s)")
    assert "'Shot'" not in record["message"]
    from schema_validation import assert_valid

    assert_valid(record, "check --json in process")


def _comparable(record: dict) -> dict:
    return {k: v for k, v in record.items() if k != "seconds"}


def test_parallel_check_gives_the_same_records_in_the_files_order(repo):
    """``-j 2`` checks on worker processes (which finish in any order) and prints the records of ``-j 1``, in the
    order of the files given."""
    edit_key(repo / "sh001.blend")
    (repo / "junk.blend").write_bytes(b"not a blend file at all")
    files = [repo / "sh003.blend", repo / "sh001.blend", repo / "junk.blend", repo / "sh000.blend", repo / "sh002.blend"]
    one = overlap("check", repo / "anim.yaml", *files, "--json")
    two = overlap("check", repo / "anim.yaml", *files, "--json", "-j", 2)
    assert one.returncode == two.returncode == EXIT_FAILED, two.stderr
    records = [json.loads(line) for line in two.stdout.splitlines()]
    assert [r["input"] for r in records] == [str(f) for f in files]
    assert [_comparable(r) for r in records] == [_comparable(json.loads(line)) for line in one.stdout.splitlines()]
    assert [r["status"] for r in records] == ["not_processed", "edited", "failed", "up_to_date", "up_to_date"]
    assert "2 up to date, 3 not up to date of 5 files" in two.stderr


def test_a_worker_that_crashes_fails_its_file_only(repo, tmp_path):
    import junitparser

    report = tmp_path / "check.xml"
    files = [repo / f"sh{i:03d}.blend" for i in range(3)]
    result = overlap("check", repo / "anim.yaml", *files, "--json", "-j", 2, "--junit", report,
                     env={"OVERLAP_FAULT_CRASH": "sh001.blend"})
    assert result.returncode == EXIT_FAILED, result.stderr
    records = [json.loads(line) for line in result.stdout.splitlines()]  # each validated by conftest's schema hook
    assert [r["status"] for r in records] == ["up_to_date", "failed", "up_to_date"]
    assert records[1]["message"].startswith("checking this file crashed Blender (killed by SIGABRT")
    cases = [case for suite in junitparser.JUnitXml.fromfile(str(report)) for case in suite]
    assert [bool(c.result) for c in cases] == [False, True, False]
