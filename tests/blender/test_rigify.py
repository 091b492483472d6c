"""The CLI on a production rig: rigify's human rig, ~150 keyed controls with mechanism bones between them.

Real bpy and real files throughout: the rig is generated once per run (``rigify_blend``),
``overlap apply`` / ``overlap reset`` run in-process through click's CliRunner, and the
outputs are opened again with ``bpy.ops.wm.open_mainfile`` and read key by key.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

bpy = pytest.importorskip("bpy")

from overlap_cli.blend import compat  # noqa: E402
from overlap_cli.blend.fcurves import read_keys  # noqa: E402
from overlap_cli.cli import cli  # noqa: E402
from overlap_cli.curves import KEY_FIELDS, parse_bone_path  # noqa: E402

pytestmark = pytest.mark.slow

FINGER = ["f_index.01.L", "f_index.02.L", "f_index.03.L"]
ROTATIONS = ("rotation_euler", "rotation_quaternion", "rotation_axis_angle")


# --------------------------------------------------------------------------- helpers
def run(*args) -> object:
    """``overlap ARGS`` in-process; returns click's Result (exit_code, stdout, stderr)."""
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def config_for(input_: Path, chains: dict, pipeline: list, **extra) -> dict:
    config = {"version": 1, "input": str(input_), "output": "out.blend", "report": "out.json",
              "armature": "Rig", "action": "Perform", "chains": chains, "pipeline": pipeline}
    config.update(extra)
    return config


def open_file(path: Path) -> None:
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)


def perform_fcurves():
    """The F-Curves of 'Perform' on the slot 'Rig' plays, in the currently open file."""
    rig = bpy.data.objects["Rig"]
    anim = rig.animation_data
    assert anim.action is not None and anim.action.name == "Perform"
    return compat.action_fcurves(anim.action, compat.assigned_slot(anim))


def snapshot(path: Path) -> dict[tuple[str, int], dict]:
    """Open ``path``; every F-Curve of 'Perform' as {(data_path, index): {"keys": arrays, "extrapolation": str}}."""
    open_file(path)
    out = {}
    for fc in perform_fcurves():
        out[(fc.data_path, fc.array_index)] = {"keys": read_keys(fc), "extrapolation": fc.extrapolation}
    return out


def same_curve(a: dict, b: dict) -> bool:
    return a["extrapolation"] == b["extrapolation"] and all(
        np.array_equal(a["keys"][name], b["keys"][name]) for name in KEY_FIELDS)


def bone_of(channel: tuple[str, int]) -> tuple[str, str]:
    parsed = parse_bone_path(channel[0])
    assert parsed is not None, channel
    return parsed


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def as_float32(values: np.ndarray) -> np.ndarray:
    """What Blender stores for float64 ``values`` (key data is float32), read back as float64."""
    return values.astype(np.float32).astype(np.float64)


@pytest.fixture(scope="module")
def original(rigify_blend) -> dict:
    return snapshot(rigify_blend)


# --------------------------------------------------------------------------- the scene itself
def test_scene_is_a_rigify_rig_with_controls_keyed(rigify_blend, original):
    open_file(rigify_blend)
    rig = bpy.data.objects["Rig"]
    armatures = [ob.name for ob in bpy.data.objects if ob.type == "ARMATURE"]
    assert armatures == ["Rig"]  # the metarig is gone
    keyed = {bone_of(c)[0] for c in original}
    assert 140 <= len(keyed) <= 160
    assert not {b for b in keyed if b.startswith(("ORG-", "DEF-", "MCH-"))}
    for bone in [*FINGER, "neck", "head", "spine_fk.002", "spine_fk.003", "upper_arm_fk.L", "forearm_fk.L",
                 "hand_fk.L", "upper_arm_fk.R", "forearm_fk.R", "hand_fk.R"]:
        assert bone in keyed, bone
        assert rig.pose.bones[bone].rotation_mode == "QUATERNION"
        assert {i for (p, i) in original if p == f'pose.bones["{bone}"].rotation_quaternion'} == {0, 1, 2, 3}
    # the premise of the finger test: MCH bones sit between the finger controls
    for parent, child in zip(FINGER, FINGER[1:]):
        assert rig.data.bones[child].parent.name.startswith("MCH-")
        assert rig.data.bones[child].parent.parent.name == parent


# --------------------------------------------------------------------------- a. explicit finger chain
def test_explicit_finger_chain_offset(rigify_blend, original, make_config, tmp_path):
    config = make_config(config_for(rigify_blend, {"index_l": FINGER},
                                    [{"pass": "offset", "falloff": "linear", "base_delay": 2.5}]))
    result = run("apply", config, "-q")
    assert result.exit_code == 0, result.stderr
    report = json.loads((tmp_path / "out.json").read_text())
    expected_delay = dict(zip(FINGER, [0.0, 2.5, 5.0]))
    assert report["passes"][0]["chains"]["index_l"]["delay_frames"] == expected_delay
    assert list(report["chains"]["index_l"]["bones"]) == FINGER

    out = snapshot(tmp_path / "out.blend")
    assert set(out) == set(original)
    shifted = 0
    for channel, before in original.items():
        after = out[channel]
        bone, _prop = bone_of(channel)
        delay = expected_delay.get(bone, 0.0)
        if delay == 0.0:
            assert same_curve(before, after), channel
            continue
        shifted += 1
        assert len(after["keys"]["co"]) == len(before["keys"]["co"]), channel
        assert after["extrapolation"] == before["extrapolation"]
        for name in ("co", "handle_left", "handle_right"):
            expect = before["keys"][name].copy()
            expect[:, 0] = as_float32(expect[:, 0] + delay)
            assert np.array_equal(after["keys"][name], expect), (channel, name)
        for name in KEY_FIELDS:
            if name not in ("co", "handle_left", "handle_right"):
                assert np.array_equal(after["keys"][name], before["keys"][name]), (channel, name)
    assert shifted == 8  # the quaternions of f_index.02.L and f_index.03.L


# --------------------------------------------------------------------------- b. root: walks
@pytest.mark.parametrize("spec, bones", [
    # passes over MCH-hand_fk.L between forearm_fk.L and hand_fk.L
    ({"root": "upper_arm_fk.L"}, ["upper_arm_fk.L", "forearm_fk.L", "hand_fk.L"]),
    # over the MCH-*_drv bones; the keyed (location-only) tip control is excluded by pattern
    ({"root": "f_index.01.L", "exclude": ["f_*.01.?.001"]}, FINGER),
    ({"root": "f_index.01.L"}, [*FINGER, "f_index.01.L.001"]),
    # up from 'end' through MCH-spine.002/.003 and MCH-ROT-neck/head, the root itself excluded
    ({"root": "torso", "end": "head", "exclude": ["torso"]}, ["spine_fk.002", "spine_fk.003", "neck", "head"]),
    # the tweak branches excluded: no fork left below the neck
    ({"root": "neck", "exclude": ["tweak_*"]}, ["neck", "head"]),
], ids=["arm-fk", "finger-exclude-tip", "finger-with-tip", "spine-end", "neck-exclude-tweaks"])
def test_walk_finds_the_control_bones(rigify_blend, make_config, tmp_path, spec, bones):
    config = make_config(config_for(rigify_blend, {"walk": spec},
                                    [{"pass": "offset", "falloff": "linear", "base_delay": 1.0}]))
    result = run("apply", config, "-q")
    assert result.exit_code == 0, result.stderr
    report = json.loads((tmp_path / "out.json").read_text())
    assert list(report["chains"]["walk"]["bones"]) == bones
    assert report["passes"][0]["chains"]["walk"]["delay_frames"] == {b: float(i) for i, b in enumerate(bones)}


def test_walk_into_a_fork_is_a_one_line_error(rigify_blend, make_config, tmp_path):
    config = make_config(config_for(rigify_blend, {"neck": {"root": "neck"}},
                                    [{"pass": "offset", "base_delay": 1.0}]))
    result = run("apply", config)
    assert result.exit_code == 1
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, result.stderr
    line = lines[0]
    assert line.startswith("overlap: error: ") and "chains.neck" in line
    match = re.search(r"forks at 'neck' into (.+?): add 'end:", line)
    assert match, line
    branches = {b.strip().strip("'") for b in match.group(1).split(",")}
    assert branches == {"MCH-ROT-head", "tweak_spine.004", "MCH-STR-neck"}
    assert not (tmp_path / "out.blend").exists()
    assert not (tmp_path / "out.json").exists()


# --------------------------------------------------------------------------- c. touch only what was named
TOUCH_CHAINS = {"neck": ["neck", "head"], "arm_r": {"root": "upper_arm_fk.R"}}
TOUCH_BONES = {"neck": ["neck", "head"], "arm_r": ["upper_arm_fk.R", "forearm_fk.R", "hand_fk.R"]}
TOUCH_PIPELINE = [
    {"pass": "msd", "preset": "hair"},  # default channels: the rotations
    {"pass": "offset", "falloff": "linear", "base_delay": 2.0, "channels": ["rotation_quaternion", "rotation_euler"]},
]


@pytest.fixture(scope="module")
def processed(rigify_blend, tmp_path_factory) -> dict:
    """One ``apply`` of msd (hair) + offset on the neck and right-arm chains; shared by tests c and d."""
    folder = tmp_path_factory.mktemp("touch")
    config = folder / "shot.yaml"
    config.write_text(yaml.safe_dump(config_for(rigify_blend, TOUCH_CHAINS, TOUCH_PIPELINE), sort_keys=False))
    input_digest = sha(rigify_blend)
    result = run("apply", config, "-q")
    assert result.exit_code == 0, result.stderr
    return {"folder": folder, "output": folder / "out.blend", "report": json.loads((folder / "out.json").read_text()),
            "input_digest": input_digest}


def test_apply_touches_only_the_named_bones_and_channels(rigify_blend, original, processed):
    assert sha(rigify_blend) == processed["input_digest"]  # the input is never written
    report = processed["report"]
    assert {c: list(r["bones"]) for c, r in report["chains"].items()} == TOUCH_BONES
    named_bones = {b for bones in TOUCH_BONES.values() for b in bones}
    named_props = set(ROTATIONS)  # msd's default channels and the offset's explicit ones
    assert named_props >= {"rotation_quaternion", "rotation_euler"}

    out = snapshot(processed["output"])
    assert set(out) == set(original)  # no F-Curve added or removed
    inside = {c for c in original if bone_of(c)[0] in named_bones and bone_of(c)[1] in named_props}
    outside = set(original) - inside
    assert len(outside) == len(original) - 20
    # the chains' own location channels (head, forearm_fk.R) are outside the named channels
    assert {c for c in outside if bone_of(c)[0] in named_bones} == {
        (f'pose.bones["{b}"].location', i) for b in ("head", "forearm_fk.R") for i in range(3)}
    changed_outside = sorted(c for c in outside if not same_curve(original[c], out[c]))
    assert changed_outside == []
    # everything named was processed: 4 quaternion channels x 5 bones, one key per frame (then shifted)
    assert len(inside) == 20
    delays = {"neck": 0.0, "head": 2.0, "upper_arm_fk.R": 0.0, "forearm_fk.R": 2.0, "hand_fk.R": 4.0}
    for channel in inside:
        bone, prop = bone_of(channel)
        assert prop == "rotation_quaternion"
        assert not same_curve(original[channel], out[channel]), channel
        times = out[channel]["keys"]["co"][:, 0]
        assert np.array_equal(times, np.arange(1, 251) + delays[bone]), channel


def test_processed_quaternions_are_unit_length_every_frame(processed):
    open_file(processed["output"])
    fcurves = perform_fcurves()
    frames = range(1, 251)
    for bone in (b for bones in TOUCH_BONES.values() for b in bones):
        path = f'pose.bones["{bone}"].rotation_quaternion'
        comps = sorted((fc for fc in fcurves if fc.data_path == path), key=lambda fc: fc.array_index)
        assert [fc.array_index for fc in comps] == [0, 1, 2, 3]
        quats = np.array([[fc.evaluate(f) for fc in comps] for f in frames])
        norms = np.linalg.norm(quats, axis=1)
        assert np.allclose(norms, 1.0, atol=1e-5), (bone, float(np.abs(norms - 1.0).max()))


# --------------------------------------------------------------------------- d. reset
def test_reset_restores_every_fcurve_exactly(original, processed):
    reset_path = processed["folder"] / "reset.blend"
    result = run("reset", processed["output"], "-o", reset_path)
    assert result.exit_code == 0, result.stderr
    back = snapshot(reset_path)
    assert "overlap" not in bpy.data.actions["Perform"].keys()
    assert set(back) == set(original)
    differ = sorted(c for c in original if not same_curve(original[c], back[c]))
    assert differ == []
