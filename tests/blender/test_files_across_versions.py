"""Issue 21, case 8: a file processed under one Blender is applied, checked and reset by the newer ones.

Blender >= 4.4 turns a legacy action (4.2) into a layered one with a slot when it loads the file, while overlap's
backup recorded no slot there; Blender >= 5.0 also copies every ID property of an older file into its "system
properties", where the copy keeps overlap's originals alive. The shots (the demo's chain5 offset, the same on an
action a script made and nothing played, whose 4.2 file gives it a slot of no ID type, and a dynamics tail whose
channels overlap created) come from:
- ``fixture-4.2``: committed files, processed by bpy 4.2 (``tests/data/make_issue21_fixtures.py`` says how);
- ``venv-4.2`` / ``venv-4.5``: made now by that script under ``.venv-4.2`` / ``.venv-4.5`` in a subprocess, with
  today's code, when that venv exists and is older than the running Blender (CI's 5.2 run has ``.venv-4.5``).
Everything is read back from real .blend files in the running Blender.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
from helpers import file_curves, run_overlap  # noqa: E402

from overlap_cli.commands import check as checks  # noqa: E402
from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.commands.reset import reset as reset_file  # noqa: E402
from overlap_cli.config import load_config  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
CONFIGS = {"chain5": "issue21_chain5_offset", "loose": "issue21_loose_offset", "tail": "issue21_tail_dynamics"}
INPUTS = {"chain5": "issue21_chain5", "loose": "issue21_chain5", "tail": "issue21_tail"}
ACTIONS = {"chain5": "HeadTurn", "loose": "Loose", "tail": "Swing"}
CURRENT = tuple(bpy.app.version[:2])
SOURCES = ("fixture-4.2", "venv-4.2", "venv-4.5")


@pytest.fixture(scope="module", params=SOURCES)
def shots(request, tmp_path_factory) -> tuple[str, dict[str, tuple[Path, Path]]]:
    """(source, {case: (input, processed)}) as the older Blender wrote them."""
    source = request.param
    kind, version = source.split("-")
    if kind == "fixture":
        return source, {c: (DATA / f"{INPUTS[c]}_{version}.blend", DATA / f"{CONFIGS[c]}_{version}.blend")
                        for c in CONFIGS}
    python = ROOT / f".venv-{version}" / "bin" / "python"
    if not python.exists():
        pytest.skip(f"no .venv-{version} here to make a file with bpy {version}")
    if tuple(int(v) for v in version.split(".")) >= CURRENT:
        pytest.skip(f"this is bpy {'.'.join(map(str, CURRENT))}: a file of {version} is not from an older Blender")
    folder = tmp_path_factory.mktemp(source)
    made = subprocess.run([str(python), str(DATA / "make_issue21_fixtures.py"), str(folder)], cwd=ROOT,
                          capture_output=True, text=True, timeout=900)
    assert made.returncode == 0, made.stderr[-3000:]
    return source, {c: (folder / f"{INPUTS[c]}_{version}.blend", folder / f"{CONFIGS[c]}_{version}.blend")
                    for c in CONFIGS}


def _config(case: str, tmp_path: Path):
    path = tmp_path / f"{CONFIGS[case]}.yaml"
    shutil.copy(DATA / path.name, path)
    return load_config(path)


def _apply(case: str, source_file: Path, out: Path, tmp_path: Path) -> dict:
    cfg = _config(case, tmp_path)
    return apply(cfg, Paths(source_file, out, out.with_suffix(".json")))


def _same_curves(a: Path, b: Path, what: str) -> None:
    """Every key attribute of every F-Curve of every action the same in ``a`` and ``b`` (read back here)."""
    first, second = file_curves(a), file_curves(b)
    assert set(first) == set(second), f"{what}: {sorted(set(first) ^ set(second))[:4]}"
    for key, keys in first.items():
        differ = [n for n in keys if not np.array_equal(keys[n], second[key][n])]
        assert not differ, f"{what}: {key} differs in {differ}"


def _no_overlap_data(path: Path) -> None:
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    hidden = [a.name for a in bpy.data.actions if a.name.startswith(".overlap")]
    assert not hidden, f"overlap's actions left in {path.name}: {hidden}"
    for action in bpy.data.actions:
        assert "overlap" not in action.keys(), action.name
        system = getattr(action, "bl_system_properties_get", lambda: None)()  # Blender >= 5.0
        assert system is None or "overlap" not in system.keys(), f"{action.name}: a system copy of overlap's data"


@pytest.mark.parametrize("case", list(CONFIGS))
def test_reset_gives_back_the_older_blenders_input(shots, case, tmp_path):
    source, files = shots
    original, processed = files[case]
    out = tmp_path / "reset.blend"
    report = reset_file(processed, out)
    assert list(report["restored"]) == [ACTIONS[case]]
    _same_curves(out, original, f"{source} {case}: reset is not the input")
    _no_overlap_data(out)


def test_the_cli_resets_the_demos_own_file_without_a_traceback(shots, tmp_path):
    source, files = shots
    out = tmp_path / "demo.reset.blend"
    result = run_overlap("reset", files["chain5"][1], "-o", out, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "Traceback" not in result.stderr and out.is_file()


@pytest.mark.parametrize("case", list(CONFIGS))
def test_apply_on_the_older_blenders_output_is_apply_on_its_input(shots, case, tmp_path):
    source, files = shots
    original, processed = files[case]
    again, fresh = tmp_path / "again.blend", tmp_path / "fresh.blend"
    report = _apply(case, processed, again, tmp_path)
    assert report["reapplied"] is True
    _apply(case, original, fresh, tmp_path)
    _same_curves(again, fresh, f"{source} {case}")
    cfg = _config(case, tmp_path)
    assert checks.check_file(cfg, again)["status"] == checks.UP_TO_DATE


@pytest.mark.parametrize("case", list(CONFIGS))
def test_check_on_the_older_blenders_output(shots, case, tmp_path):
    """Up to date when re-applying here writes the keys the older Blender wrote (measured: bit for bit, on both
    shots, 4.2 and 4.5 -> 5.2). The committed fixture was made by the code of its day: its record may say another
    config or release later, never the slot."""
    source, files = shots
    original, processed = files[case]
    cfg = _config(case, tmp_path)
    record = checks.check_file(cfg, processed)
    assert "slot" not in record["message"] and record["status"] != checks.FAILED, record["message"]
    if source.startswith("venv"):
        fresh = tmp_path / "fresh.blend"
        _apply(case, original, fresh, tmp_path)
        _same_curves(processed, fresh, f"{source} {case}: re-applying writes other keys")
        assert record["status"] == checks.UP_TO_DATE, record["message"]
