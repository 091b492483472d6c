"""Build issue 21's Blender-version fixtures: shots processed by one Blender, for the newer ones to apply, check
and reset (tests/blender/test_files_across_versions.py).

Run with the bpy of the version to record, from the repository root::

    .venv-4.2/bin/python tests/data/make_issue21_fixtures.py tests/data

It writes, for that version ``V`` (``4.2``):
- ``issue21_chain5_V.blend``: the paper's 5-bone chain (``examples/scenes.py`` ``build_chain5``) with only actions
  ``HeadTurn`` (played by the rig), ``HeadTurn_ref`` and ``Loose`` (HeadTurn's keys in an action made by a script
  and never played: no ID type), and ``issue21_chain5_offset_V.blend``: that file after
  ``overlap apply issue21_chain5_offset.yaml`` (the demo's config), ``issue21_loose_offset_V.blend``: after
  ``overlap apply issue21_loose_offset.yaml``;
- ``issue21_tail_V.blend``: the swing-tail scene (``build_swing_tail``, 24 fps), and
  ``issue21_tail_dynamics_V.blend``: after ``overlap apply issue21_tail_dynamics.yaml`` (channels created).

The inputs are saved compressed (a fifth of the size); overlap's outputs keep their input's compression, so
they are the files as ``overlap apply`` wrote them.
The committed 4.2 fixtures were made this way with bpy 4.2.23 and overlap 0.1.0 (the working tree of commit b8a8111). The
tests also run this script with ``.venv-4.2`` / ``.venv-4.5`` when present, to test today's code end to end.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import bpy

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
sys.path.insert(0, str(ROOT / "examples"))
import scenes  # noqa: E402

from overlap_cli.blend import compat  # noqa: E402

CASES = {"chain5": "issue21_chain5_offset", "loose": "issue21_loose_offset", "tail": "issue21_tail_dynamics"}


def version_tag() -> str:
    return ".".join(str(v) for v in bpy.app.version[:2])


def _resave_compressed(path: Path) -> None:
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    _save_compressed(path)


def _save_compressed(path: Path) -> None:
    bpy.context.preferences.filepaths.save_version = 0  # no .blend1 beside it
    bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=True, check_existing=False)


def _loose_copy(source, name: str):
    """A new action ``name`` with the keys of ``source``, never assigned to anything (Blender <= 4.3: its ID type
    stays unset, and Blender >= 4.4 gives it a slot of no ID type on load; made on >= 4.4, it has an object slot)."""
    action = bpy.data.actions.new(name)
    action.use_fake_user = True
    slot = action.slots.new(id_type="OBJECT", name=name) if compat.LAYERED else None
    for fc in compat.action_fcurves(source, compat.legacy_slot(source)):
        new = compat.new_fcurve(action, slot, fc.data_path, fc.array_index, fc.group.name if fc.group else "")
        for point in fc.keyframe_points:
            new.keyframe_points.insert(point.co[0], point.co[1])
    return action


def build(out: Path) -> dict[str, tuple[Path, Path]]:
    """Write the inputs and their processed outputs into ``out``: ``{case: (input, output)}``."""
    tag = version_tag()
    out.mkdir(parents=True, exist_ok=True)
    inputs = {"chain5": out / f"issue21_chain5_{tag}.blend", "tail": out / f"issue21_tail_{tag}.blend"}
    inputs["loose"] = inputs["chain5"]
    scenes.build_chain5(inputs["chain5"])
    bpy.ops.wm.open_mainfile(filepath=str(inputs["chain5"]), load_ui=False)
    for action in [a for a in bpy.data.actions if a.name not in ("HeadTurn", "HeadTurn_ref")]:
        bpy.data.actions.remove(action)
    bpy.data.objects["Rig"].animation_data.action = bpy.data.actions["HeadTurn"]
    _loose_copy(bpy.data.actions["HeadTurn"], "Loose")
    _save_compressed(inputs["chain5"])
    scenes.build_swing_tail(inputs["tail"], 24)
    _resave_compressed(inputs["tail"])
    done = {}
    with tempfile.TemporaryDirectory() as reports:
        for case, config in CASES.items():
            output = out / f"{config}_{tag}.blend"
            result = subprocess.run([sys.executable, "-m", "overlap_cli", "apply", str(HERE / f"{config}.yaml"),
                                     "-i", str(inputs[case]), "-o", str(output),
                                     "--report", str(Path(reports) / f"{case}.json"), "-q"],
                                    cwd=ROOT, capture_output=True, text=True, timeout=600)
            if result.returncode != 0:
                raise SystemExit(f"overlap apply {config}.yaml failed:\n{result.stderr}")
            done[case] = (inputs[case], output)
    return done


if __name__ == "__main__":
    for case, (source, processed) in build(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE).items():
        print(f"{case}: {source} -> {processed}")
    sys.stdout.flush()
    os._exit(0)  # Blender 4.2 can crash at interpreter exit
