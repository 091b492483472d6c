"""The extension zip: built from this checkout by extension/build.py, validated by the bpy wheel's extension tool,
carrying the engine as it is here and pure-Python wheels that run it."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_the_zip_passes_blenders_validator(build_module, extension_zip):
    validator = build_module.bundled_validator()
    said = build_module._tool(validator, "validate", str(extension_zip))
    assert "Success" in said


def test_a_bad_manifest_is_refused(build_module, tmp_path):
    """The validator really checks: a tag Blender does not know fails the build."""
    stage = tmp_path / "overlap"
    build_module.stage(stage, build_module.wheels(ROOT / "build" / "wheels"))
    manifest = stage / "blender_manifest.toml"
    manifest.write_text(manifest.read_text().replace('tags = ["Animation"]', 'tags = ["Animaton"]'))
    with pytest.raises(build_module.BuildError, match="build failed"):
        build_module._tool(build_module.bundled_validator(), "build", "--source-dir", str(stage),
                           "--output-filepath", str(tmp_path / "bad.zip"))


def test_the_zip_carries_the_engine_and_presets_of_this_checkout(extension_zip):
    with zipfile.ZipFile(extension_zip) as archive:
        names = set(archive.namelist())
        for folder in ("overlap_cli", "presets"):
            for path in sorted((ROOT / folder).rglob("*")):
                if path.is_file() and "__pycache__" not in path.parts:
                    name = path.relative_to(ROOT).as_posix()
                    assert name in names, name
                    assert archive.read(name) == path.read_bytes(), name  # the same engine, not a copy of it
        manifest = tomllib.loads(archive.read("blender_manifest.toml").decode())
        assert (manifest["id"], manifest["type"], manifest["blender_version_min"]) == ("overlap", "add-on", "4.2.0")
        assert manifest["version"] == __import__("overlap_cli").__version__
        assert manifest["wheels"] and all(w.endswith("-none-any.whl") and w[2:] in names for w in manifest["wheels"])
        (yaml_wheel,) = [w for w in manifest["wheels"] if "pyyaml" in w]
        with zipfile.ZipFile(archive.open(yaml_wheel[2:])) as wheel:
            assert not [n for n in wheel.namelist() if n.endswith((".so", ".pyd"))]  # no compiled part


def test_the_bundled_wheels_run_the_cli(extension, user_extensions):
    """With only the extension's folder and the wheels Blender installed from it (pure-Python PyYAML), the CLI
    reads every example config to the same digest and lists the passes as pip's install does."""
    site = next(user_extensions.glob(".local/lib/python*/site-packages"))
    root = Path(extension.__file__).parent
    configs = sorted(str(p) for p in (ROOT / "examples").rglob("*.yaml"))
    code = (
        f"import sys; sys.path[:0] = [{str(root)!r}, {str(site)!r}]\n"
        "import click, rich, yaml\n"
        f"assert all(m.__file__.startswith({str(site)!r}) for m in (click, rich, yaml)), (click, rich, yaml)\n"
        "assert yaml.__with_libyaml__ is False\n"
        "from pathlib import Path\n"
        "from overlap_cli.config import load_config\n"
        f"print(repr({{p: load_config(Path(p)).digest() for p in {configs!r}}}))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    from overlap_cli.config import load_config

    assert eval(result.stdout) == {p: load_config(Path(p)).digest() for p in configs}  # noqa: S307
    listing = subprocess.run([sys.executable, "-c", f"import sys; sys.path[:0] = [{str(root)!r}, {str(site)!r}]\n"
                              "from overlap_cli.cli import cli; cli.main(['presets', '--passes', '--json'])"],
                             capture_output=True, text=True, timeout=120)
    pip = subprocess.run([sys.executable, "-m", "overlap_cli", "presets", "--passes", "--json"], capture_output=True,
                         text=True, timeout=120)
    assert listing.returncode == pip.returncode == 0, listing.stderr
    assert json.loads(listing.stdout) == json.loads(pip.stdout)
