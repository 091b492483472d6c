"""Fixtures for the tests that need a full production rig (rigify). Tests using them are marked ``slow``."""

from __future__ import annotations

import time
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def rigify_blend(tmp_path_factory) -> Path:
    """The rigify human rig 'Rig' with action 'Perform' (examples/rigify_scene.py), built once per pytest run.

    Read only: tests copy it or write their outputs elsewhere.
    """
    import rigify_scene  # examples/ is put on sys.path by tests/conftest.py

    folder = tmp_path_factory.mktemp("rigify")
    started = time.perf_counter()
    path = rigify_scene.build_rigify(folder / "rigify.blend")
    print(f"\nbuilt {path} in {time.perf_counter() - started:.1f} s")
    return path
