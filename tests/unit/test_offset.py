import numpy as np
import pytest
from unit_scenes import keys_equal

from overlap_cli.config import PassSpec
from overlap_cli.curves import KEY_FIELDS, Curve, new_keys
from overlap_cli.passes.offset import OffsetParams, delay_frames, shift_curve
from overlap_cli.pipeline import run_pipeline


def curve(times, values, bone="b"):
    return Curve(f'pose.bones["{bone}"].rotation_euler', 0, bone, "rotation_euler", new_keys(times, values))


@pytest.mark.parametrize(
    "falloff, expected",
    [
        ("linear", [0, 2, 4, 6, 8]),
        ("ease_in", [0, 2 * 1 * 0.25**2, 2 * 2 * 0.5**2, 2 * 3 * 0.75**2, 2 * 4 * 1.0]),
        ("ease_out", [0, 2 * 1 * (1 - 0.75**2), 2 * 2 * (1 - 0.5**2), 2 * 3 * (1 - 0.25**2), 2 * 4]),
    ],
)
def test_delays_follow_paper_equations(falloff, expected):
    assert [delay_frames(i, 5, 2.0, falloff) for i in range(5)] == pytest.approx(expected, abs=1e-12)


def test_single_bone_chain_has_t_zero():
    assert delay_frames(0, 1, 3.0, "ease_in") == 0.0


def test_shift_moves_keys_and_both_handles_only_in_time():
    c = curve([1, 10, 20], [0.0, 1.0, 0.5])
    c.keys["handle_left"][:, 0] -= 2.0
    c.keys["handle_right"][:, 0] += 2.0
    shifted = shift_curve(c, 2.5)
    for name in ("co", "handle_left", "handle_right"):
        assert np.array_equal(shifted.keys[name][:, 0], c.keys[name][:, 0] + 2.5)
        assert np.array_equal(shifted.keys[name][:, 1], c.keys[name][:, 1])
    for name in set(KEY_FIELDS) - {"co", "handle_left", "handle_right"}:
        assert np.array_equal(shifted.keys[name], c.keys[name])
    assert shifted.key_count == c.key_count


def test_shift_does_not_mutate_input():
    c = curve([1, 10], [0.0, 1.0])
    before = c.keys["co"].copy()
    shift_curve(c, 3.0)
    assert np.array_equal(c.keys["co"], before)


def test_the_pass_shifts_each_bone_by_its_delay():
    bones = [f"b{i}" for i in range(5)]
    curves = {c.channel_id: c for c in (curve([1, 10], [0, 1], b) for b in bones)}
    spec = PassSpec(0, "offset", OffsetParams(base_delay=1.5, falloff="linear"), ("c",), ("rotation_euler",))
    state, (result,) = run_pipeline(curves, {"c": bones}, (spec,), (1, 10), lambda *a: None)
    assert list(result.chains["c"]["delay_frames"].values()) == [0.0, 1.5, 3.0, 4.5, 6.0]
    for i, cid in enumerate(curves):
        assert state[cid].times.tolist() == [1 + 1.5 * i, 10 + 1.5 * i]


def test_shift_then_inverse_is_identity():
    c = curve([1, 7.25, 30], [0.0, 2.0, -1.0])
    back = shift_curve(shift_curve(c, 0.75), -0.75)
    assert keys_equal(back, c)
