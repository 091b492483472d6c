"""Shared fixtures: test scenes are built once per pytest run; configs are written per test."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from helpers import chain5_config

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "examples"))

_exit_status = 0


def pytest_sessionfinish(session, exitstatus):
    global _exit_status
    _exit_status = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    # Blender 4.2 can segfault and 4.5 hang while the interpreter shuts down after
    # rigify: once pytest has reported everything, leave without those exit handlers.
    if "bpy" in sys.modules:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_exit_status)


@pytest.fixture(scope="session")
def scenes_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("scenes")


@pytest.fixture(scope="session")
def chain5_blend(scenes_dir) -> Path:
    """The paper's 5-bone chain with one action per scenario (examples/scenes.py)."""
    import scenes

    return scenes.build_chain5(scenes_dir / "chain5.blend")


def _built_apart(builder: str, path: Path) -> Path:
    """``scenes.<builder>(path)`` in a fresh Python: Blender 4.2's importers can crash in a process that has run
    rigify and other tests before (seen in CI: the glTF importer, segfault in create_bones)."""
    code = ("import os, sys; sys.path.insert(0, sys.argv[1]); import scenes; from pathlib import Path; "
            f"scenes.{builder}(Path(sys.argv[2])); sys.stdout.flush(); os._exit(0)")
    result = subprocess.run([sys.executable, "-c", code, str(ROOT / "examples"), str(path)], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0 and path.is_file(), f"building {path.name} failed:\n{result.stderr[-3000:]}"
    return path


@pytest.fixture(scope="session")
def fox_blend(scenes_dir) -> Path:
    """The Khronos glTF Fox imported into a .blend (examples/scenes.py build_fox)."""
    return _built_apart("build_fox", scenes_dir / "fox.blend")


@pytest.fixture(scope="session")
def fox_untailed_blend(scenes_dir) -> Path:
    """The Fox with its tail keys removed and Unit Scale 0.01 (examples/scenes.py build_fox_untailed)."""
    return _built_apart("build_fox_untailed", scenes_dir / "fox_untailed.blend")


@pytest.fixture(scope="session")
def shot_tree(tmp_path_factory) -> Path:
    """A production-shaped shot (examples/shot_scene.py): ``lib/char.blend`` and ``shots/sh010.blend`` with the
    character linked (relative path) and overridden, playing through NLA, and a second character ``Fox``."""
    import shot_scene

    folder = tmp_path_factory.mktemp("shot")
    shot_scene.build_shot(folder)
    return folder


@pytest.fixture
def shot(tmp_path, shot_tree) -> Path:
    """A fresh copy of the shot tree (the library travels with it); returns the shot's path."""
    shutil.copytree(shot_tree, tmp_path / "tree")
    return tmp_path / "tree" / "shots" / "sh010.blend"


@pytest.fixture(scope="session")
def mocap_blend(scenes_dir) -> Path:
    """CMU mocap 131_03 imported from BVH: 120 fps, Euler joints, one key per frame (examples/scenes.py)."""
    return _built_apart("build_mocap", scenes_dir / "mocap.blend")


@pytest.fixture
def work(tmp_path, chain5_blend) -> Path:
    """A fresh folder holding a copy of chain5.blend as ``shot.blend``."""
    shutil.copy(chain5_blend, tmp_path / "shot.blend")
    return tmp_path


@pytest.fixture
def make_config(tmp_path):
    """Write a config (a dict, or YAML text) to ``tmp_path/name`` and return its path."""

    def make(content, name: str = "shot.yaml") -> Path:
        path = tmp_path / name
        path.write_text(content if isinstance(content, str) else yaml.safe_dump(content, sort_keys=False))
        return path

    return make


# --------------------------------------------------------------------------- every JSON output matches its schema
_validated: dict[Path, int] = {}  # output file -> the mtime (ns) it was validated at
_done_test_dirs: set[Path] = set()  # tmp_path of finished tests: nothing writes there any more


def _runs_overlap_json(argv: list[str]) -> bool:
    return "--json" in argv and any(a == "overlap_cli" or os.path.basename(a) == "overlap" for a in argv)


@pytest.fixture(autouse=True)
def _outputs_match_their_schemas(request, tmp_path_factory, monkeypatch):
    """Every overlap JSON output a test produces is validated against its schema (tests/schema_validation.py):
    the stdout of each ``overlap ... --json`` subprocess as it returns (the real command runs: this only
    reads what it printed), and after the test every report or JSON-lines file under pytest's temporary folder."""
    import subprocess

    from schema_validation import assert_valid, documents

    real_run = subprocess.run

    def run(args, *more, **options):
        result = real_run(args, *more, **options)
        argv = [str(a) for a in args] if isinstance(args, (list, tuple)) else []
        if _runs_overlap_json(argv) and result.stdout:
            text = result.stdout if isinstance(result.stdout, str) else result.stdout.decode("utf-8", "replace")
            for doc in documents(text):
                assert_valid(doc, "the stdout of " + " ".join(argv[1:6]))
        return result

    monkeypatch.setattr(subprocess, "run", run)
    own = request.getfixturevalue("tmp_path") if "tmp_path" in request.fixturenames else None
    yield
    base = tmp_path_factory.getbasetemp()
    outputs = [p for top in base.iterdir() if top not in _done_test_dirs for p in top.rglob("*.json*")]
    if own is not None:  # this test's folder is done; session folders are looked at after every test
        _done_test_dirs.add(own)
    for path in outputs:
        try:
            stamp = path.stat().st_mtime_ns
            if not path.is_file() or _validated.get(path) == stamp:
                continue
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            continue
        _validated[path] = stamp
        for doc in documents(text):
            assert_valid(doc, str(path))


@pytest.fixture
def shots(tmp_path, chain5_blend):
    """``shots(count)``: that many copies of the chain5 scene in tmp_path/shots (their paths), and a config for
    them (offset + overshoot, no input/output: a batch names its files)."""

    def make(count):
        folder = tmp_path / "shots"
        folder.mkdir(exist_ok=True)
        paths = []
        for i in range(count):
            path = folder / f"sh{i:03d}.blend"
            shutil.copy(chain5_blend, path)
            paths.append(path)
        config = tmp_path / "batch.yaml"
        cfg = chain5_config(pipeline=[{"pass": "offset", "preset": "linear"}, {"pass": "overshoot", "preset": "hard"}])
        for key in ("input", "output", "report"):
            cfg.pop(key)
        config.write_text(yaml.safe_dump(cfg))
        return config, paths

    return make
