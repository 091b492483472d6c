"""docs/ci.md stays runnable: its CI files are valid YAML, every overlap option they use exists, and the GitHub
job's commands run as written on a repository of shots (names with spaces)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml
from helpers import chain5_config

from overlap_cli.cli import cli

DOC = Path(__file__).resolve().parents[2] / "docs" / "ci.md"


def blocks() -> list[str]:
    return re.findall(r"```yaml\n(.*?)```", DOC.read_text(), flags=re.DOTALL)


def test_the_ci_files_are_yaml():
    parsed = [yaml.safe_load(b) for b in blocks()]
    assert len(parsed) == 5
    github, gitlab, github_review, gitlab_review, precommit = parsed
    assert "overlap check" in github["jobs"]["check"]["steps"][4]["run"]
    assert gitlab["overlap-check"]["artifacts"]["reports"]["junit"] == "overlap-check.xml"
    review_step = next(s["run"] for s in github_review["review"]["steps"] if "--html" in s.get("run", ""))
    assert "--html review/index.html" in review_step and "--preview review/" in review_step
    assert github_review["review"]["steps"][-2]["with"]["path"] == "review"  # the page and what it links
    assert "--html public/index.html" in " ".join(gitlab_review["pages"]["script"])
    assert gitlab_review["pages"]["artifacts"]["paths"] == ["public"]
    assert precommit["repos"][0]["hooks"][0]["id"] == "overlap-check"


def test_every_overlap_option_in_the_doc_exists():
    text = re.sub(r"\\\n\s*", " ", DOC.read_text())  # shell continuation lines joined
    used = re.findall(r"\boverlap (apply|check) ([^\n|;`]*)", text)
    assert len(used) >= 6
    for command, rest in used:
        known = {opt for p in cli.commands[command].params for opt in getattr(p, "opts", [])}
        for option in re.findall(r"(?<!\S)(--?[a-z][a-z-]*)", rest):
            assert option in known, f"overlap {command} has no option {option}"


def _github_step(name: str) -> str:
    github = yaml.safe_load(blocks()[0])
    return next(s["run"] for s in github["jobs"]["check"]["steps"] if s.get("name") == name)


def test_the_github_steps_run_on_file_names_with_spaces(tmp_path, chain5_blend):
    """The doc's own commands, in a git repository whose shots have spaces in their names (issue 21, case 13):
    `$(git ls-files ...)` split ``shots/sh 010.blend`` into two missing files."""
    if shutil.which("git") is None or shutil.which("jq") is None:
        pytest.skip("needs git and jq, as the CI job does")
    repo = tmp_path / "repo"
    (repo / "anim").mkdir(parents=True)
    (repo / "shots").mkdir()
    config = chain5_config()
    for key in ("input", "output", "report"):
        config.pop(key)
    (repo / "anim" / "overlap.yaml").write_text(yaml.safe_dump(config))
    stale, fresh = repo / "shots" / "sh 010.blend", repo / "shots" / "sh 020.blend"
    shutil.copy(chain5_blend, stale)
    shutil.copy(chain5_blend, fresh)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    done = subprocess.run(["overlap", "apply", "anim/overlap.yaml", "-i", fresh, "-o", fresh, "--in-place", "-q",
                           "--report", tmp_path / "r.json"], cwd=repo, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    for git in (["init", "-q"], ["add", "."]):
        subprocess.run(["git", *git], cwd=repo, check=True, timeout=60, capture_output=True)

    def step(name: str) -> subprocess.CompletedProcess:
        return subprocess.run(["bash", "-e", "-c", _github_step(name)], cwd=repo, env=env, capture_output=True,
                              text=True, timeout=600)

    check = step("overlap check")
    assert check.returncode == 1, check.stdout + check.stderr  # one shot is not processed
    cases = {Path(c.get("name")).name: c for c in ET.parse(repo / "overlap-check.xml").getroot().iter("testcase")}
    assert sorted(cases) == ["sh 010.blend", "sh 020.blend"], check.stdout + check.stderr
    assert cases["sh 010.blend"].find("failure") is not None and cases["sh 020.blend"].find("failure") is None
    preview = step("what overlap would write for the stale files")
    assert preview.returncode == 0, preview.stderr
    assert (repo / "preview" / "sh 010.report.json").is_file(), preview.stdout + preview.stderr
    assert not (repo / "preview" / "sh 020.report.json").exists()
    assert list((repo / "preview" / "plots").glob("*.png"))
