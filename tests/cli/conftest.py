"""Fixtures for running the examples as a user would."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="session")
def example_tree(tmp_path_factory, chain5_blend, fox_blend, fox_untailed_blend, mocap_blend):
    """A copy of examples/ with the built scene, so the run writes nothing into the checkout."""
    root = tmp_path_factory.mktemp("examples")
    shutil.copytree(EXAMPLES, root, dirs_exist_ok=True, ignore=shutil.ignore_patterns("out", "data"))
    (root / "data").mkdir()
    (root / "out").mkdir()
    shutil.copy(chain5_blend, root / "data" / "chain5.blend")
    shutil.copy(fox_blend, root / "data" / "fox.blend")
    shutil.copy(fox_untailed_blend, root / "data" / "fox_untailed.blend")
    shutil.copy(mocap_blend, root / "data" / "mocap.blend")
    # chain5 playing each action an example processes, as examples/build_scenes.py writes them: in a fresh
    # Python, so that opening and saving leaves this process's open file alone
    code = ("import os, sys; sys.path.insert(0, sys.argv[1]); import scenes; from pathlib import Path; "
            "scenes.played_copies(Path(sys.argv[2]), Path(sys.argv[3])); sys.stdout.flush(); os._exit(0)")
    made = subprocess.run([sys.executable, "-c", code, str(EXAMPLES), str(root / "data" / "chain5.blend"),
                           str(root / "data")], capture_output=True, text=True, timeout=300)
    assert made.returncode == 0, made.stderr[-3000:]
    return root
