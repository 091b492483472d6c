"""Helpers shared by the tests (importable as ``helpers``)."""


def chain5_config(**overrides) -> dict:
    """A valid offset config for the chain5 scene (head turn)."""
    config = {
        "version": 1,
        "input": "shot.blend",
        "output": "out.blend",
        "report": "out.json",
        "armature": "Rig",
        "action": "HeadTurn",
        "chains": {"neck": {"root": "chain.000"}},
        "pipeline": [{"pass": "offset", "falloff": "linear", "base_delay": 2.0}],
    }
    config.update(overrides)
    return config


# Python source that makes any later ``import bpy`` fail: for subprocess tests of the pure modules.
BLOCK_BPY = (
    "import sys\n"
    "class Block:\n"
    "    def find_spec(self, name, path=None, target=None):\n"
    "        if name == 'bpy' or name.startswith(('bpy.', 'bpy_extras')):\n"
    "            raise ImportError('bpy is blocked in this test')\n"
    "sys.meta_path.insert(0, Block())\n"
)


def file_curves(path) -> dict:
    """Every F-Curve of every action in the .blend at ``path`` (first slot): ``{(action, data_path, index): keys}``.

    Opens the file in the running Blender (real bpy tests only).
    """
    import bpy

    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    return curves_in_memory()


def curves_in_memory() -> dict:
    """Every key attribute of every F-Curve of every action of the open file (first slot), as ``file_curves``."""
    import bpy

    from overlap_cli.blend import compat
    from overlap_cli.blend.fcurves import read_keys

    out = {}
    for action in bpy.data.actions:
        slot = action.slots[0] if compat.LAYERED and len(action.slots) else None
        for fc in compat.action_fcurves(action, slot):
            out[(action.name, fc.data_path, fc.array_index)] = read_keys(fc)
    return out


def run_overlap(*args, cwd=None, env=None, timeout=300):
    """Run ``python -m overlap_cli`` as a subprocess (the console script's code path, os._exit included); a crash
    in it prints its Python stack (faulthandler), as pytest's own does in the test process."""
    import os
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "overlap_cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout, env={**os.environ, "PYTHONFAULTHANDLER": "1", **(env or {})})
