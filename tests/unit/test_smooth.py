"""The smooth pass's filter against hand computations and the Gaussian's analytic response."""

import math

import numpy as np
import pytest

from overlap_cli.curves import Curve, new_keys
from overlap_cli.passes.registry import PassContext
from overlap_cli.passes.smooth import KERNEL_SIGMAS, SmoothParams, gain, kernel, run_pass, smooth, smooth_chain


def test_the_kernel_is_a_centred_gaussian_summing_to_one():
    weights = kernel(1.5)
    radius = math.ceil(KERNEL_SIGMAS * 1.5)
    assert len(weights) == 2 * radius + 1 and weights.sum() == pytest.approx(1.0, abs=1e-15)
    assert np.array_equal(weights, weights[::-1])
    assert weights[radius + 1] / weights[radius] == pytest.approx(math.exp(-0.5 / 1.5**2), rel=1e-12)


def test_a_hand_computed_three_tap_filter():
    """width 0.25: radius 1, weights (e^-8, 1, e^-8) / (1 + 2e^-8); an impulse in the middle spreads to them."""
    side = math.exp(-8.0) / (1.0 + 2.0 * math.exp(-8.0))
    out = smooth(np.array([[0.0, 0.0, 1.0, 0.0, 0.0]]), 0.25)
    assert out[0] == pytest.approx([0.0, side, 1.0 - 2.0 * side, side, 0.0], abs=1e-15)


@pytest.mark.parametrize("width", [0.5, 2.0, 6.0])
def test_a_constant_and_a_ramp_pass_unchanged_up_to_the_ends(width):
    """The point reflection at the ends continues a straight line, so nothing bends it; the end values stay."""
    frames = np.arange(40.0)
    lines = np.array([np.full(40, 0.7), 0.3 * frames - 2.0])
    assert np.allclose(smooth(lines, width), lines, atol=1e-12)


def test_the_ends_keep_their_values():
    rng = np.random.default_rng(3)
    noisy = rng.normal(size=(3, 30))
    out = smooth(noisy, 2.0)
    assert np.allclose(out[:, [0, -1]], noisy[:, [0, -1]], atol=1e-12)
    assert np.abs(np.diff(out)).mean() < 0.5 * np.abs(np.diff(noisy)).mean()


@pytest.mark.parametrize("width, period", [(1.0, 8), (2.0, 16), (1.5, 40)])
def test_a_sinusoid_keeps_the_analytic_gain_and_its_phase(width, period):
    """Far from the ends the output is the input scaled by exp(-(width w)^2 / 2), not delayed (zero phase)."""
    w = 2.0 * math.pi / period
    frames = np.arange(400.0)
    wave = np.sin(w * frames + 0.3)
    out = smooth(wave[None], width)[0]
    middle = slice(100, 300)
    expected = gain(width, w) * wave[middle]
    assert np.allclose(out[middle], expected, atol=1e-4)  # the kernel's cut leaves out 6e-5 of its weight
    assert gain(width, w) == pytest.approx(math.exp(-0.5 * (width * w) ** 2))


def test_a_symmetric_bump_stays_centred():
    frames = np.arange(61.0)
    bump = np.exp(-0.5 * ((frames - 30.0) / 3.0) ** 2)
    out = smooth(bump[None], 2.0)[0]
    assert np.argmax(out) == 30 and np.allclose(out, out[::-1], atol=1e-12)
    # two Gaussians convolve into one of the summed variances: the peak drops by 3 / sqrt(3^2 + 2^2)
    assert out[30] == pytest.approx(3.0 / math.sqrt(13.0), rel=1e-4)


def test_a_loop_wraps_its_seam():
    """One period of a sine sampled t0..t1 (last == first): the filter runs around the loop, so every frame,
    the seam included, gets the analytic gain, and the last frame equals the first."""
    period = 24
    w = 2.0 * math.pi / period
    loop = np.sin(w * np.arange(period + 1.0))
    out = smooth(loop[None], 2.0, cyclic=True)[0]
    assert out[-1] == out[0]
    assert np.allclose(out, gain(2.0, w) * loop, atol=1e-4)
    straight = smooth(loop[None], 2.0)[0]  # not looping: the ends keep their values instead
    assert straight[0] == pytest.approx(loop[0], abs=1e-12) and abs(straight[6] - out[6]) < 1e-3


def _curve(prop, index, times, values, bone="b"):
    return Curve(f'pose.bones["{bone}"].{prop}', index, bone, prop, new_keys(times, values))


def test_a_chain_gets_a_key_per_frame_in_the_range_and_keeps_the_keys_outside():
    c = _curve("rotation_euler", 0, [0.0, 5.0, 10.0, 30.0], [0.0, 1.0, 0.0, 2.0])
    samples = np.interp(np.arange(2, 13), c.times, c.values)[None]
    (out,), change = smooth_chain([c], samples, 2, 1.0)
    assert list(out.times) == [0.0, *range(2, 13), 30.0] and out.recalc_handles
    assert out.values[0] == 0.0 and out.values[-1] == 2.0
    assert change == pytest.approx(np.abs(out.values[1:-1] - samples[0]).max())


def test_a_quaternion_is_smoothed_on_one_hemisphere_and_comes_out_unit_length():
    angle = np.linspace(0.0, 1.5, 20) + np.random.default_rng(1).normal(0.0, 0.02, 20)
    q = np.column_stack([np.cos(angle / 2), np.sin(angle / 2), np.zeros(20), np.zeros(20)])
    q[::3] *= -1.0  # the same rotations with the other sign, as keys may hold them
    curves = [_curve("rotation_quaternion", i, np.arange(20.0), q[:, i]) for i in range(4)]
    out, _ = smooth_chain(curves, q.T, 0, 1.0)
    values = np.array([c.values for c in out]).T
    assert np.allclose(np.linalg.norm(values, axis=1), 1.0)
    smoothed_angle = 2.0 * np.arctan2(np.abs(values[:, 1]), np.abs(values[:, 0]))
    assert np.abs(smoothed_angle - np.linspace(0.0, 1.5, 20)).max() < 0.05  # no sign flip pulled it towards zero


def test_the_pass_reports_each_chain_and_warns_when_the_kernel_spans_the_range():
    curves = {f"b{i}:rot": _curve("rotation_euler", 0, [1.0, 6.0], [0.0, 1.0], bone=f"b{i}") for i in range(2)}

    def sample(cs, start, end):
        return np.array([np.interp(np.arange(start, end + 1), c.times, c.values) for c in cs])

    ctx = PassContext(dict(curves), {"tail": ["b0", "b1"]}, {"tail": [["b0:rot"], ["b1:rot"]]}, (1, 6), 24.0, sample)
    spec = type("Spec", (), {"index": 0, "params": SmoothParams(width=2.0)})()
    stats = run_pass(spec, ctx)
    assert stats["tail"]["frames"] == [1, 6] and stats["tail"]["cyclic"] is False
    assert stats["tail"]["max_change"] > 0.0 and ctx.state["b0:rot"].key_count == 6
    assert any("reaches past both ends of its 6 frames" in w for w in ctx.warnings)
