"""Property tests with real bpy: random curves and pipelines, then reset gives back every key exactly."""

from __future__ import annotations

import json

import bpy
import numpy as np
import yaml
from click.testing import CliRunner
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from test_apply_reset import assert_same, snapshot

from overlap_cli.blend import compat
from overlap_cli.cli import cli

INTERPOLATIONS = ["CONSTANT", "LINEAR", "BEZIER", "SINE", "BACK", "ELASTIC", "BOUNCE"]
HANDLES = ["FREE", "ALIGNED", "VECTOR", "AUTO", "AUTO_CLAMPED"]
PASSES = [
    {"pass": "offset", "preset": "linear"}, {"pass": "offset", "preset": "ease_in", "base_delay": 3.5},
    {"pass": "overshoot", "preset": "soft"}, {"pass": "overshoot", "preset": "hard"},
    {"pass": "msd", "preset": "hair"}, {"pass": "msd", "preset": "body", "channels": ["rotation_euler", "location"]},
]


@st.composite
def scene(draw):
    bones = []
    for _ in range(5):
        count = draw(st.integers(1, 8))
        times = np.cumsum(draw(st.lists(st.floats(0.5, 30), min_size=count, max_size=count)))
        values = draw(st.lists(st.floats(-3, 3), min_size=count, max_size=count))
        interp = draw(st.lists(st.sampled_from(INTERPOLATIONS), min_size=count, max_size=count))
        handles = draw(st.lists(st.sampled_from(HANDLES), min_size=count, max_size=count))
        bones.append((times, values, interp, handles))
    pipeline = draw(st.lists(st.sampled_from(PASSES), min_size=1, max_size=3))
    return bones, pipeline


# The counter-example random runs found: overshoot then msd, a key 1/128 frame past the frame range beside msd's key
# at its end, which Blender merged on writing (the report counted one key more than the file held).
COUNTER_EXAMPLE = (
    [([1.0, 2.28125, 4.0625, 5.15625, 7.109375, 8.65625, 10.015625, 12.0078125], [0.0] * 7 + [1.0])]
    + [(list(map(float, range(1, n + 1))), [0.0] * n) for n in (6, 3, 8, 3)],
    [{"pass": "overshoot", "preset": "hard"}, {"pass": "msd", "preset": "hair"}],
)


# Seeded, as the generated shots are in `make test` (a fixed set of examples in CI).
@settings(max_examples=15, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(scene())
@example(([(np.array(t), v, ["CONSTANT"] * len(t), ["FREE"] * len(t)) for t, v in COUNTER_EXAMPLE[0]],
          COUNTER_EXAMPLE[1]))
def test_reset_after_any_pipeline_is_identity_and_counts_match(work, case):
    bones, pipeline = case
    bpy.ops.wm.open_mainfile(filepath=str(work / "shot.blend"), load_ui=False)
    rig = bpy.data.objects["Rig"]
    action = bpy.data.actions.new("Random")
    writer = compat.ChannelWriter(rig, action)
    for pb, (times, values, interp, handles) in zip(rig.pose.bones, bones):
        for prop, index in (("rotation_euler", 0), ("location", 2)):
            fc = writer.new(f'pose.bones["{pb.name}"].{prop}', index, pb.name)
            fc.keyframe_points.add(len(times))
            for kp, t, v, i, h in zip(fc.keyframe_points, times, values, interp, handles):
                kp.co = (t, v)
                kp.interpolation, kp.handle_left_type, kp.handle_right_type = i, h, h
                kp.handle_left, kp.handle_right = (t - 1, v + 0.3), (t + 1, v - 0.2)
            fc.update()
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "random.blend"))
    end = int(max(t[-1] for t, *_ in bones)) + 2
    config = work / "random.yaml"
    config.write_text(yaml.safe_dump({"input": "random.blend", "output": "out.blend", "report": "out.json",
                                      "action": "Random", "frame_range": [0, end],
                                      "chains": {"all": [f"chain.{i:03d}" for i in range(5)]},
                                      "pipeline": pipeline}))
    original, _ = snapshot(work / "random.blend", "Random")
    result = CliRunner().invoke(cli, ["apply", str(config), "-q"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    report = json.loads((work / "out.json").read_text())
    processed, _ = snapshot(work / "out.blend", "Random")
    assert report["totals"]["keys_after"] == sum(len(k["co"]) for k, _, _ in processed.values())
    assert report["totals"]["keys_before"] == sum(len(k["co"]) for k, _, _ in original.values())
    if report["totals"]["channels_changed"] == 0:  # e.g. overshoot on curves without transitions
        assert_same(original, processed)
        return
    result = CliRunner().invoke(cli, ["reset", str(work / "out.blend"), "-o", str(work / "reset.blend")],
                                catch_exceptions=False)
    assert result.exit_code == 0, result.output
    restored, has_backup = snapshot(work / "reset.blend", "Random")
    assert not has_backup
    assert_same(original, restored)
