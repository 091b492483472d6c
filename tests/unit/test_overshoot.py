import numpy as np
import pytest

from overlap_cli.curves import KEYTYPE_BREAKDOWN, Curve, new_keys
from overlap_cli.passes.overshoot import SAME_FRAME, OvershootParams, overshoot_curve


def curve(times, values):
    return Curve('pose.bones["b"].rotation_euler', 0, "b", "rotation_euler", new_keys(times, values))


def test_two_keys_after_each_significant_transition():
    c = curve([1, 20, 60], [0.0, 1.0, 1.0])  # one transition (0 -> 1), one hold
    out, stats = overshoot_curve(c, OvershootParams(strength=0.35, frames=2, decay=0.8))
    assert stats.transitions == 1 and stats.keys_added == 2
    assert out.times.tolist() == [1, 20, 22, 24, 60]
    assert out.values[2] == 1.0 + 0.35 * 1.0
    assert out.values[3] == 1.0 - 0.35 * (1 - 0.8) * 1.0
    assert (out.keys["type"][[2, 3]] == KEYTYPE_BREAKDOWN).all()
    assert out.recalc_handles


def test_20_keys_with_4_transitions_become_28():
    # the paper's head turn: 5 bones x 4 keys, the root holds, 4 bones turn once
    curves = [curve([1, 24, 48, 120], [0, 0, 0, 0])] + [curve([1, 24, 48, 120], [0, 0, 1, 1]) for _ in range(4)]
    total = sum(overshoot_curve(c, OvershootParams(0.35, 2, 0.8))[0].key_count for c in curves)
    assert sum(c.key_count for c in curves) == 20
    assert total == 28


def test_threshold_is_configurable():
    c = curve([1, 10], [0.0, 1e-4])
    assert overshoot_curve(c, OvershootParams())[1].transitions == 1
    assert overshoot_curve(c, OvershootParams(threshold=1e-3))[1].transitions == 0


def test_keys_compress_into_a_short_gap_and_never_cross_the_next_key():
    c = curve([1, 10, 14, 40], [0.0, 1.0, 0.0, 0.0])
    out, stats = overshoot_curve(c, OvershootParams(strength=0.1, frames=4, decay=0.5))
    assert stats.compressed == 1
    inserted = out.times[(out.keys["type"] == KEYTYPE_BREAKDOWN)]
    assert np.allclose(inserted[:2], [10 + 4 / 3, 10 + 8 / 3])
    assert (inserted[:2] < 14).all()


def test_gap_under_two_frames_is_skipped_and_reported():
    c = curve([1, 10, 11.5], [0.0, 1.0, 0.0])
    out, stats = overshoot_curve(c, OvershootParams(frames=3))
    assert stats.skipped == [10.0]
    assert out.times.tolist()[:3] == [1, 10, 11.5]


def test_keys_after_the_last_key_are_listed():
    c = curve([1, 10], [0.0, 1.0])
    _, stats = overshoot_curve(c, OvershootParams(frames=3))
    assert stats.past_end == [13.0, 16.0]


def test_input_not_mutated():
    c = curve([1, 10], [0.0, 1.0])
    overshoot_curve(c, OvershootParams())
    assert c.key_count == 2


@pytest.mark.parametrize("frames", [3 - 1e-7, 3 - 1e-4, 3 - 0.004, 3.0, 2.9, 5.0])
def test_inserted_keys_never_land_on_the_next_key_frame(frames):
    # 10 + 2 * (3 - 1e-7) is below 16 as a double but is frame 16 as Blender stores it (float32):
    # the rebound would sit on the next key's frame ([1, 10, 13, 16, 16])
    c = curve([1, 10, 16], [0.0, 1.0, 0.0])
    out, _ = overshoot_curve(c, OvershootParams(frames=frames))
    stored = out.times.astype(np.float32)
    assert np.diff(stored).min() >= SAME_FRAME, stored
    assert out.key_count == 3 + 4 and (stored[:5] < 16).sum() == 4
