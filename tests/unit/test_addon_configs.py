"""The panel's settings as a config (overlap_cli/addon/configs.py): pure, read back by the CLI's own loader."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from helpers import BLOCK_BPY

from overlap_cli.addon import configs
from overlap_cli.config import load_config
from overlap_cli.errors import InputError
from overlap_cli.passes import PASSES


def test_the_addon_package_and_its_pure_part_import_without_bpy():
    code = BLOCK_BPY + ("import overlap_cli.addon, overlap_cli.addon.configs\n"
                        "assert 'bpy' not in sys.modules\nprint('ok')\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


@pytest.mark.parametrize("typed", [0.2, 0.15, 1e-6, 3.5, 2.56, 0.1 + 0.2, 1234.5678])
def test_a_float32_is_written_as_the_number_typed(typed):
    held = float(np.float32(typed))  # what a Blender float property keeps
    text = configs.float32_text(held)
    assert np.float32(text) == np.float32(typed)
    assert len(repr(text)) <= len(repr(typed))  # no float32 noise (0.20000000298023224)


def test_only_what_differs_from_the_preset_is_written():
    hair = {"k": 0.2, "m": 0.5, "d": 0.15}
    held = {**configs.baseline("msd", hair)}
    held.update(k=float(np.float32(0.2)), d=float(np.float32(0.15)))  # as the panel holds the preset's values
    assert configs.overrides("msd", hair, held) == {}
    held.update(k=float(np.float32(0.3)), mode="cascade")
    assert configs.overrides("msd", hair, held) == {"k": 0.3, "mode": "cascade"}


def test_pairs_vectors_and_wind_are_compared_whole():
    base = configs.baseline("dynamics", {"stiffness": [0.5, 0.2]})
    held = {**base, "stiffness": [float(np.float32(0.5)), float(np.float32(0.2))]}
    assert configs.overrides("dynamics", {"stiffness": [0.5, 0.2]}, held) == {}
    held.update(stiffness=0.5, wind={"dir": [0.0, 1.0, 0.0], "strength": float(np.float32(0.4)),
                                     "turbulence": 0.0, "seed": 3})
    assert configs.overrides("dynamics", {"stiffness": [0.5, 0.2]}, held) == {
        "stiffness": 0.5, "wind": {"dir": [0.0, 1.0, 0.0], "strength": 0.4, "turbulence": 0.0, "seed": 3}}


def test_selected_bones_become_a_chain_root_first():
    parents = {"hips": None, "tail.1": "hips", "tail.2": "tail.1", "tail.3": "tail.2", "leg": "hips"}
    assert configs.chain_from_selection(["tail.3", "hips", "tail.1"], parents, "Rig") == ["hips", "tail.1", "tail.3"]
    with pytest.raises(InputError, match="branch: 'leg' and 'tail.1'|branch: 'tail.1' and 'leg'"):
        configs.chain_from_selection(["leg", "tail.1"], parents, "Rig")
    with pytest.raises(InputError, match="no bones selected"):
        configs.chain_from_selection([], parents, "Rig")


def test_a_config_chain_is_taken_as_written_without_its_armature():
    raw = {"chains": {"tail": {"root": "t.1", "exclude": ["MCH-*"], "armature": "Other"}, "arm": ["a", "b"]}}
    assert configs.config_chain(raw, "tail", "shot.yaml") == {"root": "t.1", "exclude": ["MCH-*"]}
    assert configs.config_chain(raw, "arm", "shot.yaml") == ["a", "b"]
    with pytest.raises(InputError, match="no chain 'tial'.*did you mean 'tail'"):
        configs.config_chain(raw, "tial", "shot.yaml")


def test_the_panel_config_reads_back_as_the_panel_said(tmp_path):
    data = configs.panel_config(armature="Rig", action="Walk", chain_name="tail", chain=["t.1", "t.2"],
                                pass_name="msd", preset="hair", params={"k": 0.3, "mode": "cascade"},
                                frame_range=(1, 48), cyclic=True)
    path = tmp_path / "panel.yaml"
    path.write_text(configs.to_yaml(data))
    config = load_config(path)
    (step,) = config.pipeline
    assert (config.armature, config.action, config.frame_range, config.cyclic) == ("Rig", "Walk", (1, 48), True)
    assert config.chains["tail"].bones == ("t.1", "t.2")
    assert (step.name, step.preset, step.params.k, step.params.m, step.params.d, step.params.mode) == (
        "msd", "hair", 0.3, 0.5, 0.15, "cascade")


@pytest.mark.parametrize("pass_name", list(PASSES))
def test_every_parameter_has_a_tooltip_with_its_unit(pass_name):
    for p in configs.panel_params(pass_name):
        assert p.help and p.help in p.description
        assert not p.unit or (p.unit in p.description and p.unit in p.label)
