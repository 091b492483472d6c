"""Start-up (issue 23 item 4): a command imports what it uses. ``overlap --help`` imports neither Blender nor numpy
nor the config loader, ``overlap presets`` no Blender, and checking an up-to-date file none of apply's work.

Read from ``sys.modules`` at the end of the real CLI run in a fresh interpreter (no timings: speed is bench/'s)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import chain5_config
from helpers import run_overlap as overlap

from overlap_cli.errors import EXIT_OK

# The console script's code (``__main__._run``: import the CLI, run the command), then every module the process
# imported, as JSON, into the file named by the first argument. It leaves with os._exit: bpy may hang at exit.
_MODULES_AFTER = (
    "import json, os, sys\n"
    "out, sys.argv = sys.argv[1], ['overlap', *sys.argv[2:]]\n"
    "from overlap_cli.__main__ import _run\n"
    "code = _run()\n"
    "sys.stdout.flush()\n"
    "with open(out, 'w') as f:\n"
    "    json.dump(sorted(sys.modules), f)\n"
    "os._exit(code)\n"
)
BLENDER_OR_NUMPY = ("bpy", "numpy")


def modules_after(tmp_path: Path, *args) -> set[str]:
    """The modules a run of ``overlap ARGS`` imported (it must exit 0)."""
    out = tmp_path / "modules.json"
    result = subprocess.run([sys.executable, "-c", _MODULES_AFTER, str(out), *map(str, args)], capture_output=True,
                            text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == EXIT_OK, result.stderr[-3000:]
    return set(json.loads(out.read_text()))


def imported(modules: set[str], packages) -> list[str]:
    """The modules of ``modules`` that are one of ``packages`` or inside one."""
    return sorted(m for m in modules if m.split(".")[0] in packages or m in packages)


@pytest.mark.parametrize("args", [["--help"], ["apply", "--help"], ["check", "--help"], ["--version"]])
def test_help_imports_neither_blender_nor_numpy_nor_the_config_loader(tmp_path, args):
    modules = modules_after(tmp_path, *args)
    assert "overlap_cli.cli" in modules  # the run was the CLI's
    assert imported(modules, (*BLENDER_OR_NUMPY, "yaml", "rich")) == []
    assert not {"overlap_cli.config", "overlap_cli.passes", "overlap_cli.engine"} & modules


@pytest.mark.parametrize("args", [["presets"], ["presets", "--json"], ["presets", "--passes", "--json"]])
def test_presets_imports_no_blender(tmp_path, args):
    modules = modules_after(tmp_path, *args)
    assert "overlap_cli.passes" in modules  # the listing read the pass table
    assert imported(modules, ("bpy",)) == []
    assert not {"overlap_cli.blend", "overlap_cli.engine"} & modules


@pytest.mark.parametrize("args", [["presets"], ["presets", "--passes", "--json"]])
def test_presets_imports_no_numpy(tmp_path, args):
    # The pass table is the pass modules; they bind numpy through overlap_cli.lazy, which imports it on first use.
    modules = modules_after(tmp_path, *args)
    assert "overlap_cli.passes.dynamics" in modules
    assert imported(modules, ("numpy",)) == []


def test_checking_an_up_to_date_file_imports_none_of_applys_work(work, make_config, tmp_path):
    config = make_config(chain5_config())
    applied = overlap("apply", config, "-q", cwd=work)
    assert applied.returncode == EXIT_OK, applied.stderr
    modules = modules_after(tmp_path, "check", config, work / "out.blend")
    assert "bpy" in modules  # it opened the file
    assert not {"overlap_cli.commands.apply", "overlap_cli.commands.evaluate"} & modules
    assert imported(modules, ("rich", "matplotlib", "jsonschema")) == []
