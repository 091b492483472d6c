"""The Blender extension as a user gets it: the zip built by extension/build.py and validated by the bpy wheel's
own extension tool, installed into a temporary user extensions folder and enabled, with real bpy.

The wheels come from the package index once (build/wheels/, as ``make extension``).
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
REPO = "overlap_test"  # the temporary extensions repository
MODULE = f"bl_ext.{REPO}.overlap"


def load_build():
    """extension/build.py as a module."""
    spec = importlib.util.spec_from_file_location("overlap_extension_build", ROOT / "extension" / "build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def build_module():
    return load_build()


@pytest.fixture(scope="session")
def extension_zip(tmp_path_factory, build_module) -> Path:
    """The extension zip, built and validated by this bpy's extension tool."""
    out = tmp_path_factory.mktemp("dist")
    return build_module.build(out, ROOT / "build" / "wheels", [build_module.bundled_validator()])


@pytest.fixture(scope="session")
def user_extensions(tmp_path_factory) -> Path:
    """A temporary user extensions folder (where Blender installs the extensions' wheels)."""
    folder = tmp_path_factory.mktemp("user_extensions")
    kept = os.environ.get("BLENDER_USER_EXTENSIONS")
    os.environ["BLENDER_USER_EXTENSIONS"] = str(folder)
    yield folder
    if kept is None:
        os.environ.pop("BLENDER_USER_EXTENSIONS", None)
    else:
        os.environ["BLENDER_USER_EXTENSIONS"] = kept


def install(extension_zip: Path, repo_dir: Path):
    """Install the zip with Blender's own operator into the repository ``REPO`` (made when missing), enabled."""
    import bpy

    repos = bpy.context.preferences.extensions.repos
    if not any(r.module == REPO for r in repos):
        repos.new(name=REPO, module=REPO, custom_directory=str(repo_dir), source="USER")
    result = bpy.ops.extensions.package_install_files(filepath=str(extension_zip), repo=REPO, enable_on_install=True)
    assert result == {"FINISHED"}
    assert MODULE in bpy.context.preferences.addons
    return sys.modules[MODULE]


@pytest.fixture(scope="session")
def repo_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("repo")


@pytest.fixture(scope="session")
def installed(extension_zip, user_extensions, repo_dir, chain5_blend, fox_blend, fox_untailed_blend):
    """The extension installed and enabled, once the scenes are built (building one loads the factory settings,
    which forgets extension repositories and disables their add-ons)."""
    import addon_utils
    import bpy

    yield install(extension_zip, repo_dir)
    if MODULE in bpy.context.preferences.addons:
        addon_utils.disable(MODULE, default_set=True)
    repos = bpy.context.preferences.extensions.repos
    for repo in [r for r in repos if r.module == REPO]:
        repos.remove(repo)


@pytest.fixture
def extension(installed, extension_zip, repo_dir):
    """The extension's package, enabled (installed again after a factory reset, or enabled after a test
    disabled it)."""
    import addon_utils
    import bpy

    if not any(r.module == REPO for r in bpy.context.preferences.extensions.repos):
        return install(extension_zip, repo_dir)
    if MODULE not in bpy.context.preferences.addons:
        addon_utils.enable(MODULE, default_set=True)
    return sys.modules[MODULE]


@pytest.fixture
def chain5_shot(tmp_path, chain5_blend) -> Path:
    """A copy of the chain5 scene as tmp_path/shot.blend."""
    path = tmp_path / "shot.blend"
    shutil.copy(chain5_blend, path)
    return path
