"""The wheel ``pip install overlap`` makes (a render farm installs it so, not editable) holds every package and
the bundled presets, and a config finds them there."""

import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_wheel_carries_every_package_and_preset(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path), str(ROOT)],
                   check=True, capture_output=True, timeout=600)
    wheel, = tmp_path.glob("overlap-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    packages = {p.parent.relative_to(ROOT).as_posix() for p in (ROOT / "overlap_cli").rglob("__init__.py")
                if "__pycache__" not in p.parts}
    assert {f"{p}/__init__.py" for p in packages} <= names
    presets = {p.relative_to(ROOT).as_posix() for p in (ROOT / "presets").rglob("*.yaml")}
    assert presets and {f"overlap_cli/{p}" for p in presets} <= names
    assert "overlap_cli/schemas/report-1.json" in names

    unpacked = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(unpacked)
    found = subprocess.run(
        [sys.executable, "-c", "import sys; sys.path.insert(0, sys.argv[1]); import overlap_cli.config as c; "
         "print(c.__file__); print(c.BUNDLED_PRESETS); print(len(c.load_presets()))", str(unpacked)],
        check=True, capture_output=True, text=True, cwd=tmp_path).stdout.split("\n")
    assert Path(found[0]).is_relative_to(unpacked)  # the installed copy, not the repository's
    assert Path(found[1]) == unpacked / "overlap_cli" / "presets"
    assert int(found[2]) == len(presets)
