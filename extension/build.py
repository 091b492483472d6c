"""Build the Blender extension zip from this checkout and validate it with Blender's own extension tool.

    python extension/build.py [--out dist] [--wheels build/wheels] [--validator blender_ext.py ...]

Stages ``extension/__init__.py``, the manifest (its ``wheels`` filled in), the ``overlap_cli`` package as it is
(no second copy of the engine in the repository), ``presets/`` beside it (where ``config.BUNDLED_PRESETS`` looks)
and the wheels of ``extension/requirements.txt``, then runs ``blender_ext.py build`` and ``blender_ext.py
validate`` from the bpy wheel (``bpy/<version>/scripts/addons_core/bl_pkg/cli/blender_ext.py``, stdlib only) with
Blender's list of valid tags. Stdlib only; wheels are downloaded with pip from the package index once and kept in
``--wheels``.

PyYAML publishes platform wheels only (its C speedups, ``yaml._yaml``). overlap reads configs with the
pure-Python ``yaml.SafeLoader`` and never the C loader, so the extension bundles PyYAML's pure-Python modules
alone, repacked as a ``py3-none-any`` wheel: PyYAML itself falls back to them when ``_yaml`` is missing
(``yaml.__with_libyaml__`` is False). One zip then serves every platform and every Blender's Python (3.11, 3.13),
where per-platform wheels would need one build per platform and Python version for a loader overlap does not use.
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import importlib.util
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HERE = ROOT / "extension"
PURE = "pyyaml"  # the one requirement repacked (module docstring)


class BuildError(Exception):
    """Something the build cannot do: one line, printed, exit 1."""


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "_", name).lower()


def requirements(path: Path = HERE / "requirements.txt") -> list[tuple[str, str]]:
    """``(name, version)`` of every pinned line."""
    out = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        if not sep or not version.strip():
            raise BuildError(f"{path}:{number}: pin an exact version (name==version), got {line!r}")
        out.append((name.strip(), version.strip()))
    return out


def _cached(folder: Path, name: str, version: str, pure: bool) -> Path | None:
    for wheel in sorted(folder.glob("*.whl")):
        parts = wheel.name[:-4].split("-")
        if canonical(parts[0]) == canonical(name) and parts[1] == version and (
                not pure or wheel.name.endswith("-none-any.whl")):
            return wheel
    return None


def _download(name: str, version: str, into: Path) -> Path:
    """The wheel of ``name==version`` for this Python, from the package index (pip)."""
    with tempfile.TemporaryDirectory(dir=into) as scratch:
        result = subprocess.run([sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "--only-binary",
                                 ":all:", "--dest", scratch, f"{name}=={version}"], capture_output=True, text=True)
        if result.returncode:
            last = (result.stderr.strip().splitlines() or ["pip failed"])[-1]
            raise BuildError(f"cannot download {name}=={version}: {last}")
        (wheel,) = Path(scratch).glob("*.whl")
        target = into / wheel.name
        wheel.replace(target)
        return target


def _record_line(name: str, data: bytes) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return f"{name},sha256={digest},{len(data)}"


def repack_pure(platform_wheel: Path, into: Path) -> Path:
    """PyYAML's pure-Python modules and metadata from one of its platform wheels, as ``*-py3-none-any.whl``."""
    name, version = platform_wheel.name.split("-")[:2]
    info = f"{name}-{version}.dist-info"
    target = into / f"{name}-{version}-py3-none-any.whl"
    files: dict[str, bytes] = {}
    with zipfile.ZipFile(platform_wheel) as source:
        for item in source.infolist():
            path = item.filename
            if item.is_dir() or path.endswith("/RECORD"):
                continue
            if path.startswith("yaml/") and path.endswith(".py"):
                files[path] = source.read(item)
            elif path.startswith(info + "/") and not path.endswith("/WHEEL"):
                files[path] = source.read(item)
    if "yaml/__init__.py" not in files:
        raise BuildError(f"{platform_wheel.name}: no yaml/__init__.py (not a PyYAML wheel?)")
    files[f"{info}/top_level.txt"] = b"yaml\n"
    files[f"{info}/WHEEL"] = (b"Wheel-Version: 1.0\nGenerator: overlap extension/build.py (PyYAML's pure-Python "
                              b"modules, without its C speedups)\nRoot-Is-Purelib: true\nTag: py3-none-any\n")
    record = [_record_line(path, data) for path, data in sorted(files.items())] + [f"{info}/RECORD,,"]
    files[f"{info}/RECORD"] = ("\n".join(record) + "\n").encode()
    temp = target.with_suffix(".tmp")
    with zipfile.ZipFile(temp, "w", zipfile.ZIP_DEFLATED) as out:
        for path, data in sorted(files.items()):
            out.writestr(zipfile.ZipInfo(path, date_time=(1980, 1, 1, 0, 0, 0)), data, zipfile.ZIP_DEFLATED)
    temp.replace(target)
    return target


def wheels(cache: Path) -> list[Path]:
    """The pure-Python wheel of every requirement, from ``cache`` or downloaded into it."""
    cache.mkdir(parents=True, exist_ok=True)
    out = []
    for name, version in requirements():
        wheel = _cached(cache, name, version, pure=True)
        if wheel is None:
            if canonical(name) == PURE:
                wheel = repack_pure(_cached(cache, name, version, pure=False) or _download(name, version, cache),
                                    cache)
            else:
                wheel = _download(name, version, cache)
        if not wheel.name.endswith("-none-any.whl"):
            raise BuildError(f"{wheel.name} is not pure Python: the extension bundles one wheel for every platform")
        out.append(wheel)
    return out


def version_of_package() -> str:
    text = (ROOT / "overlap_cli" / "__init__.py").read_text()
    return re.search(r'__version__ = "([^"]+)"', text).group(1)


def stage(folder: Path, wheel_files: list[Path]) -> dict:
    """Lay out the extension in ``folder`` (emptied first); returns its manifest."""
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    manifest_text = (HERE / "blender_manifest.toml").read_text()
    manifest = tomllib.loads(manifest_text)
    if manifest["version"] != version_of_package():
        raise BuildError(f"extension/blender_manifest.toml version {manifest['version']} is not overlap's "
                         f"{version_of_package()} (overlap_cli/__init__.py): make them the same")
    listing = ", ".join(f'"./wheels/{w.name}"' for w in wheel_files)
    manifest_text, count = re.subn(r"(?m)^wheels = \[\]$", f"wheels = [{listing}]", manifest_text)
    if count != 1:
        raise BuildError("extension/blender_manifest.toml: expected one line 'wheels = []' to fill in")
    (folder / "blender_manifest.toml").write_text(manifest_text)
    shutil.copy(HERE / "__init__.py", folder / "__init__.py")
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".*")
    shutil.copytree(ROOT / "overlap_cli", folder / "overlap_cli", ignore=ignore)
    shutil.copytree(ROOT / "presets", folder / "presets", ignore=ignore)
    (folder / "wheels").mkdir()
    for wheel in wheel_files:
        shutil.copy(wheel, folder / "wheels" / wheel.name)
    return tomllib.loads(manifest_text)


def bundled_validator() -> Path:
    """``blender_ext.py`` of the bpy wheel installed for this Python (not imported: bpy is slow to start)."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or spec.origin is None:
        raise BuildError("no bpy wheel in this Python: give --validator PATH/blender_ext.py (or run make install)")
    found = sorted(Path(spec.origin).parent.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        raise BuildError(f"no scripts/addons_core/bl_pkg/cli/blender_ext.py in {Path(spec.origin).parent}")
    return found[-1]


def valid_tags(validator: Path) -> Path:
    """Blender's list of valid extension tags, beside the tool (what ``blender -c extension build`` passes)."""
    scripts = validator.parents[3]  # .../scripts/addons_core/bl_pkg/cli/blender_ext.py
    return scripts / "modules" / "_bpy_internal" / "extensions" / "tags.py"


def _tool(validator: Path, *args: str) -> str:
    result = subprocess.run([sys.executable, str(validator), *args, "--valid-tags", str(valid_tags(validator))],
                            capture_output=True, text=True)
    said = (result.stdout + result.stderr).strip()
    if result.returncode:
        raise BuildError(f"{validator.parents[4].name} blender_ext.py {args[0]} failed: "
                         + " | ".join(said.splitlines()[-3:]))
    return said


def build(out: Path, cache: Path, validators: list[Path], stage_dir: Path | None = None) -> Path:
    """Build ``out/overlap-<version>.zip`` with the first validator's tool and validate it with each."""
    wheel_files = wheels(cache)
    with tempfile.TemporaryDirectory() as scratch:
        folder = stage_dir or Path(scratch) / "overlap"
        manifest = stage(folder, wheel_files)
        out.mkdir(parents=True, exist_ok=True)
        target = out / f"{manifest['id']}-{manifest['version']}.zip"
        _tool(validators[0], "build", "--source-dir", str(folder), "--output-filepath", str(target))
    for validator in validators:
        _tool(validator, "validate", str(target))
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "dist", help="folder of the zip (default: dist/)")
    parser.add_argument("--wheels", type=Path, default=ROOT / "build" / "wheels",
                        help="wheel cache (default: build/wheels/)")
    parser.add_argument("--validator", type=Path, action="append",
                        help="a blender_ext.py to validate with (repeatable; default: this Python's bpy's)")
    args = parser.parse_args(argv)
    try:
        validators = [v.resolve() for v in args.validator] if args.validator else [bundled_validator()]
        target = build(args.out.resolve(), args.wheels.resolve(), validators)
    except BuildError as exc:
        print(f"extension/build.py: error: {exc}", file=sys.stderr)
        return 1
    names = ", ".join(sorted({v.parents[4].name for v in validators}))
    with zipfile.ZipFile(target) as archive:
        count = len(archive.namelist())
    print(f"built {target} ({target.stat().st_size / 1e6:.1f} MB, {count} files); validated by the extension "
          f"tool of Blender {names}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
