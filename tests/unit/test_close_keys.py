"""Keys Blender would merge on writing (less than 0.01 frames apart) are left out by the pipeline, by one rule."""

from __future__ import annotations

import numpy as np

from overlap_cli.config import PassSpec
from overlap_cli.curves import KEY_MERGE_FRAMES, Curve, new_keys, without_close_keys
from overlap_cli.pipeline import run_pipeline


def _times(keys) -> list[float]:
    return keys["co"][:, 0].tolist()


def test_keys_apart_by_the_threshold_stay_and_the_same_arrays_come_back():
    keys = new_keys([1.0, 1.0 + 0.0101, 2.0], [0.0, 1.0, 2.0])
    kept, dropped = without_close_keys(keys)
    assert kept is keys and len(dropped) == 0


def test_of_two_close_keys_the_whole_frame_stays_whichever_comes_first():
    after, dropped = without_close_keys(new_keys([13.0, 14.0, 14.0078125, 16.0], [0.0, 1.0, 2.0, 3.0]))
    assert _times(after) == [13.0, 14.0, 16.0] and dropped.tolist() == [14.0078125]
    assert after["co"][1, 1] == 1.0  # the whole frame's own value, not the merged one Blender would make
    before, dropped = without_close_keys(new_keys([13.0, 13.9921875, 14.0, 16.0], [0.0, 1.0, 2.0, 3.0]))
    assert _times(before) == [13.0, 14.0, 16.0] and dropped.tolist() == [13.9921875]


def test_neither_whole_keeps_the_earlier_and_a_cluster_keeps_one():
    after, dropped = without_close_keys(new_keys([1.5, 1.505, 1.509, 1.512, 3.0], [0.0, 1.0, 2.0, 3.0, 4.0]))
    # 1.505 and 1.509 are within 0.01 of 1.5; 1.512 is 0.012 after it, so it stays
    assert _times(after) == [1.5, 1.512, 3.0]
    assert np.allclose(dropped, [1.505, 1.509], atol=1e-6)  # the frames as Blender stores them (float32)


def test_the_threshold_is_blenders_in_float32():
    just_under = 5.0 + float(np.float32(KEY_MERGE_FRAMES)) * 0.999
    assert len(without_close_keys(new_keys([5.0, just_under], [0.0, 1.0]))[1]) == 1
    assert len(without_close_keys(new_keys([5.0, 5.0 + 2 * KEY_MERGE_FRAMES], [0.0, 1.0]))[1]) == 0


def test_a_pass_that_keys_every_frame_beside_a_key_just_past_the_range_leaves_it_out_and_says_so():
    """The counter-example of tests/blender/test_properties_reset.py, pure: msd keys every frame of [1, 20] and keeps
    the key past the range at 20 + 1/128, which Blender would merge into frame 20's (the report then counted one key
    more than the file held)."""
    from overlap_cli.passes import PASSES

    curve = Curve('pose.bones["a"].rotation_euler', 0, "a", "rotation_euler",
                  new_keys([1.0, 10.0, 20.0078125], [0.0, 1.0, 1.3]))

    def sample(curves, start, end):
        frames = np.arange(start, end + 1, dtype=float)
        return np.array([np.interp(frames, c.times, c.values) for c in curves])

    spec = PassSpec(0, "msd", PASSES["msd"].params(), ("c",), ("rotation_euler",), where="t.yaml:3 pipeline[0]")
    state, (result,) = run_pipeline({curve.channel_id: curve}, {"c": ["a"]}, (spec,), (1, 20), sample)
    times = state[curve.channel_id].times
    assert times.tolist() == [float(f) for f in range(1, 21)]
    assert result.chains["c"]["keys_after"] == 20
    assert any("20.0078" in w and "Blender would merge" in w for w in result.warnings), result.warnings
