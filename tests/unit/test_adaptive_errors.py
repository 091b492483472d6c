"""The adaptive evaluation's error estimate (dynamics ``interval_errors``, ``adaptive_steps``, ``jump_intervals``)
against the interpolation's real error on motions whose in-between is known exactly.

The reference is a Catmull-Rom spline written out here from its definition (tangents (p2 - p0) / 2 at whole
frames, Hermite basis), on piecewise-linear motion, whose error follows by hand: one kink of slope change s at
a whole frame leaves the segments either side off by at most 2 s / 27 (at a third of the segment from the kink).
"""

from __future__ import annotations

import numpy as np
import pytest

from overlap_cli.passes.dynamics import (
    adaptive_steps,
    interpolate_matrices,
    interval_errors,
    jump_intervals,
    step_frames,
)

U = np.linspace(0.0, 1.0, 601)[1:-1]  # inside a segment


def catmull_rom(p0, p1, p2, p3, u):
    """The uniform Catmull-Rom segment p1 -> p2 at u in [0, 1], from its Hermite form."""
    m1, m2 = (p2 - p0) / 2.0, (p3 - p1) / 2.0
    h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    return h00 * p1 + h10 * m1 + h01 * p2 + h11 * m2


def translations(x: np.ndarray) -> np.ndarray:
    """Transforms (F, 1, 4, 4) moving along world x by ``x`` (F,)."""
    out = np.tile(np.eye(4), (len(x), 1, 1, 1))
    out[:, 0, 0, 3] = x
    return out


def kinked(t, at: float, slope: float = 1.0):
    """Still, then moving at ``slope`` per frame from frame ``at`` on."""
    return slope * np.maximum(0.0, np.asarray(t, dtype=np.float64) - at)


def true_errors(motion, frames: np.ndarray) -> np.ndarray:
    """Per segment k (frames k..k+1) of consecutive whole ``frames``, the most the reference spline through
    ``motion`` at those frames is off ``motion`` itself (segments without a full stencil: 0)."""
    v = motion(frames)
    out = np.zeros(len(frames) - 1)
    for k in range(1, len(frames) - 2):
        out[k] = np.abs(catmull_rom(v[k - 1], v[k], v[k + 1], v[k + 2], U) - motion(frames[k] + U)).max()
    return out


FRAMES = np.arange(0.0, 16.0)


def test_the_reference_spline_gives_the_hand_computed_kink_error():
    errors = true_errors(lambda t: kinked(t, 8.0, 0.3), FRAMES)
    assert errors[7] == pytest.approx(2 * 0.3 / 27, rel=1e-4)  # the segment before the kink, and the one after
    assert errors[8] == pytest.approx(2 * 0.3 / 27, rel=1e-4)
    assert errors[:6].max() == 0.0 and errors[10:].max() == pytest.approx(0.0, abs=1e-15)


def test_the_module_interpolates_as_the_reference_spline():
    motion = lambda t: kinked(t, 8.0, 0.3) + 0.02 * np.sin(t)  # noqa: E731
    at = 6.0 + U
    got = interpolate_matrices(translations(motion(FRAMES)), FRAMES, at)[:, 0, 0, 3]
    v = motion(FRAMES)
    assert got == pytest.approx(catmull_rom(v[5], v[6], v[7], v[8], U), abs=1e-12)


@pytest.mark.parametrize("where", [8.0, 8.25, 8.5, 8.75, 9.0])
def test_a_kink_anywhere_in_time_is_not_underestimated(where):
    motion = lambda t: kinked(t, where, 0.3)  # noqa: E731
    estimate = interval_errors(translations(motion(FRAMES)), np.zeros(1))[:, 0]
    real = true_errors(motion, FRAMES)
    assert (estimate[1:-1] >= real[1:-1] - 1e-12).all(), (estimate, real)
    assert estimate.max() <= 4.0 * real.max()  # and not far over it
    # the bare third difference would not do: halfway between frames the kink's own segment has none
    k = int(np.floor(where))
    v = motion(FRAMES)
    third = abs(v[k + 2] - 3 * v[k + 1] + 3 * v[k] - v[k - 1])
    if where == 8.5:
        assert 2.0 / 27.0 * third < real[k] / 10


def test_constant_velocity_and_stillness_estimate_nothing():
    for x in (np.zeros(len(FRAMES)), 0.04 * FRAMES - 0.3):
        # (the end segments, which are never interpolated, have no whole stencil)
        assert interval_errors(translations(x), np.ones(1))[1:-1].max() == pytest.approx(0.0, abs=1e-14)


def spin(frames: np.ndarray, rate) -> np.ndarray:
    """Transforms (F, 1, 4, 4) turning about world z by ``rate(frames)`` radians (the angle at each frame)."""
    angle = rate(frames)
    out = np.tile(np.eye(4), (len(frames), 1, 1, 1))
    out[:, 0, 0, 0], out[:, 0, 0, 1] = np.cos(angle), -np.sin(angle)
    out[:, 0, 1, 0], out[:, 0, 1, 1] = np.sin(angle), np.cos(angle)
    return out


@pytest.mark.parametrize("where", [7.0, 7.5])
def test_a_turn_that_starts_at_once_is_not_underestimated_at_the_lever(where):
    """A bone at rest, then spinning at 0.4 rad a frame: a point 0.5 from its origin, interpolated by the
    module, against the exact turn."""
    rate = lambda t: 0.4 * np.maximum(0.0, t - where)  # noqa: E731
    lever = 0.5
    estimate = interval_errors(spin(FRAMES, rate), np.array([lever]))[:, 0]
    point = np.array([0.0, lever, 0.0, 1.0])
    for k in range(1, len(FRAMES) - 2):
        at = FRAMES[k] + U
        interpolated = interpolate_matrices(spin(FRAMES, rate), FRAMES, at)[:, 0] @ point
        exact = spin(at, rate)[:, 0] @ point
        real = np.linalg.norm(interpolated - exact, axis=-1).max()
        assert estimate[k] >= real, f"segment {k}: estimate {estimate[k]:.3g} < real {real:.3g}"


def test_a_constant_key_step_counts_in_full_where_it_is_said_to_be():
    """Held at 0, then 0.05 from frame 9 on (a constant key at frame 9): the steps before frame 9 hold 0."""
    motion = lambda t: np.where(np.asarray(t) >= 9.0 - 1e-12, 0.05, 0.0)  # noqa: E731
    matrices = translations(motion(FRAMES))
    jumps = jump_intervals(FRAMES, [9.0])
    assert np.flatnonzero(jumps).tolist() == [8]  # frames 8..9
    real = true_errors(motion, FRAMES)
    assert real[8] > 0.04
    blind = interval_errors(matrices, np.zeros(1))[:, 0]
    assert blind[8] < real[8] / 3  # whole frames alone cannot tell a step from a quick move
    told = interval_errors(matrices, np.zeros(1), jumps)[:, 0]
    assert (told[1:-1] >= real[1:-1] - 1e-12).all()


def test_jump_intervals_between_whole_frames():
    frames = np.arange(3.0, 10.0)
    assert np.flatnonzero(jump_intervals(frames, [5.0, 7.5, 2.0, 40.0])).tolist() == [1, 4]
    assert jump_intervals(frames, []) is None


def test_adaptive_steps_are_the_steps_inside_the_intervals_over_the_tolerance():
    frames_step, _ = step_frames(1, 6, 24.0, 60.0, False)  # 1, 1.4, 1.8, 2.2, ...
    at = np.arange(0.0, 8.0)
    errors = np.zeros((len(at) - 1, 2))
    errors[3, 1] = 3e-4  # frames 3..4, chain 1
    errors[4, 0] = 1e-4  # under the tolerance
    exact = adaptive_steps(frames_step, at, errors, 2e-4)
    assert frames_step[exact].tolist() == pytest.approx([3.4, 3.8])
    assert not adaptive_steps(frames_step, at, errors, 5e-4).any()
    errors[:] = 1.0  # everywhere: every step but those at whole frames
    exact = adaptive_steps(frames_step, at, errors, 2e-4)
    whole = np.abs(frames_step - np.round(frames_step)) < 1e-9
    assert (exact == ~whole).all()


def test_kinks_three_frames_apart_or_more_are_not_underestimated():
    """Random piecewise-linear motions (seeded): kinks anywhere in time, at least three frames apart."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        kinks = 2.0 + np.cumsum(rng.uniform(3.0, 6.0, 5))
        slopes = rng.normal(size=6)

        def motion(t, kinks=kinks, slopes=slopes):
            t = np.asarray(t, dtype=np.float64)
            return slopes[0] * t + sum((b - a) * np.maximum(0.0, t - k)
                                       for k, a, b in zip(kinks, slopes[:-1], slopes[1:]))

        frames = np.arange(0.0, np.ceil(kinks[-1]) + 5.0)
        estimate = interval_errors(translations(motion(frames)), np.zeros(1))[:, 0]
        real = true_errors(motion, frames)
        assert (estimate[1:-1] >= real[1:-1] - 1e-12).all()
