"""``overlap fit`` of a dynamics pass on a real .blend: known stiffness and drag recovered from a reference overlap
made, with Blender evaluating the body once for the search (``fit.CachedRig``), however many candidates it runs,
and once more to check the fitted values as apply would run them."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

bpy = pytest.importorskip("bpy")
import scenes  # noqa: E402

from overlap_cli.blend import compat  # noqa: E402
from overlap_cli.blend.fcurves import write_keys  # noqa: E402
from overlap_cli.blend.rig import BlenderRig  # noqa: E402
from overlap_cli.commands.apply import apply  # noqa: E402
from overlap_cli.commands.fit import fit_files  # noqa: E402
from overlap_cli.config import Reference, load_config  # noqa: E402
from overlap_cli.curves import new_keys  # noqa: E402
from overlap_cli.paths import Paths  # noqa: E402

KNOWN = {"stiffness": 0.6, "drag": 0.3}  # off the presets (no dynamics preset has either value)
START = {"stiffness": 1.0, "drag": 0.5}  # the pass's defaults
REST = {"rotation_quaternion": (1.0, 0.0, 0.0, 0.0), "rotation_euler": (0.0, 0.0, 0.0),
        "rotation_axis_angle": (0.0, 0.0, 1.0, 0.0)}


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    """A 2 s swinging tail at 24 fps whose tail bones are keyed at rest (the channels a fit scores), and the
    reference: overlap's dynamics at KNOWN on it."""
    folder = tmp_path_factory.mktemp("fit_dynamics")
    shot = scenes.build_swing_tail(folder / "shot.blend", 24)
    bpy.ops.wm.open_mainfile(filepath=str(shot), load_ui=False)
    rig = bpy.data.objects["Rig"]
    writer = compat.ChannelWriter(rig, bpy.data.actions["Swing"])
    for bone, mode in zip(scenes.TAIL4, scenes.TAIL4_MODES):
        prop = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(mode, "rotation_euler")
        for index, value in enumerate(REST[prop]):
            write_keys(writer.new(f'pose.bones["{bone}"].{prop}', index, bone), new_keys([1, 49], [value, value]),
                       recalc_handles=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))
    ref = folder / "ref.blend"
    config = _config(folder, shot, KNOWN, "ref.yaml", output=ref)
    cfg = load_config(config)
    apply(cfg, Paths(cfg.input, cfg.output, cfg.report))
    return folder, shot, ref


def _config(folder, shot, params, name, output=None):
    path = folder / name
    content = {"input": str(shot), "chains": {"tail": scenes.TAIL4},
               "pipeline": [{"pass": "dynamics", **params, "gravity": 1.5}]}
    if output is not None:
        content.update(output=str(output), report=str(output.with_suffix(".json")))
    path.write_text(yaml.safe_dump(content, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def fitted(shots):
    folder, shot, ref = shots
    calls = []
    real = BlenderRig.evaluate

    def counted(self, *args, **kwargs):  # Blender's evaluation, counted
        calls.append(args[0])
        return real(self, *args, **kwargs)

    before = shot.read_bytes()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(BlenderRig, "evaluate", counted)
        report = fit_files(load_config(_config(folder, shot, START, "fit.yaml")), [shot], Reference("Swing", ref),
                           names=["stiffness", "drag"], starts=1, max_evaluations=200, budget_s=600.0,
                           output=folder / "fitted.yaml")
    assert shot.read_bytes() == before
    return report, calls


def test_known_stiffness_and_drag_are_recovered_within_2_percent(fitted):
    report, _calls = fitted
    values = {p["param"]: p["value"] for p in report["params"]}
    for name, known in KNOWN.items():
        assert values[name] == pytest.approx(known, rel=0.02), report["params"]
    assert report["msdeval"] < 1e-3 * report["msdeval_start"]
    assert report["msdeval"] == pytest.approx(report["msdeval_search"], rel=1e-4)  # Blender plays what was scored


def test_blender_evaluates_the_body_once_however_many_candidates_run(fitted):
    """Once to read the shot (every candidate runs the real pass on those answers) and once to verify the fitted
    values as apply would run them."""
    report, calls = fitted
    assert report["evaluations"] > 20
    assert len(calls) == 2
    assert np.array_equal(calls[0], calls[1])


def test_a_pair_is_fitted_as_its_two_numbers_and_written_as_a_pair(shots):
    folder, shot, ref = shots
    start = {"stiffness": [1.0, 0.5], "drag": KNOWN["drag"]}
    report = fit_files(load_config(_config(folder, shot, start, "pair.yaml")), [shot], Reference("Swing", ref),
                       names=["stiffness"], starts=1, max_evaluations=30, budget_s=600.0,
                       output=folder / "pair_fitted.yaml")
    assert [p["name"] for p in report["params"]] == ["dynamics.stiffness[0]", "dynamics.stiffness[1]"]
    assert report["msdeval"] < 0.1 * report["msdeval_start"]
    fitted = load_config(folder / "pair_fitted.yaml").pipeline[0].params
    assert fitted.stiffness == tuple(p["value"] for p in report["params"]) and fitted.drag == KNOWN["drag"]


def test_a_fit_collides_with_the_shapes_the_target_resolves(shots):
    """A collider given as an object's bounds (no shape of its own) is made a shape when the shot is read; the fit's
    candidates and its check through Blender collide with that shape, as apply does."""
    folder, shot, ref = shots
    bpy.ops.wm.open_mainfile(filepath=str(shot), load_ui=False)
    box = bpy.data.meshes.new("Box")
    box.from_pydata([(x, y, z) for x in (-0.1, 0.1) for y in (-0.1, 0.1) for z in (-0.3, 0.3)], [], [])
    ball = bpy.data.objects.new("Box", box)
    ball.location = (0.0, 0.0, 0.5)
    bpy.context.scene.collection.objects.link(ball)
    with_box = folder / "with_box.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(with_box))
    config = _config(folder, with_box, START, "fit_box.yaml")
    content = yaml.safe_load(config.read_text())
    content["colliders"] = {"box": [{"object": "Box"}]}
    content["pipeline"][0]["colliders"] = ["box"]
    config.write_text(yaml.safe_dump(content, sort_keys=False))
    report = fit_files(load_config(config), [with_box], Reference("Swing", ref), names=["stiffness"], starts=1,
                       max_evaluations=8, budget_s=600.0)
    assert not [w for w in report["warnings"] if "not Blender's" in w], report["warnings"]
    assert np.isfinite(report["msdeval"]) and report["evaluations"] > 0
