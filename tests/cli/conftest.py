"""Fixtures for running the examples as a user would."""

from __future__ import annotations

import shutil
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
    return root
