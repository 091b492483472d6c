"""msd ``keys: sparse``: the per-frame simulation fitted back to a few Bezier keys that Blender plays as fitted."""

import numpy as np
import pytest
from unit_scenes import PAPER_MSD, euler_curve, evaluate, scenario_targets

from overlap_cli.curves import HANDLE_ALIGNED, INTERP_BEZIER, bezier_at
from overlap_cli.passes.msd import MsdParams, simulate, spring_chain
from overlap_cli.passes.sparse import extrema, fit_frames, hermite, sparse_keys

# The paper's msd scenarios (Table 3): relaxed fingers with each preset, impact reaction with body.
PAPER_RUNS = [("Fingers", p) for p in sorted(PAPER_MSD)] + [("Impact", "body")]


def chain_curves(count=5):
    return [euler_curve(f"chain.{i:03d}", times=(1.0, 250.0)) for i in range(count)]


@pytest.mark.parametrize("scenario, preset", PAPER_RUNS)
def test_sparse_keys_on_the_paper_scenarios(scenario, preset):
    targets = scenario_targets(scenario, 24.0)
    params = MsdParams(**PAPER_MSD[preset], keys="sparse", tolerance=1e-3)
    out, stats, _ = spring_chain(chain_curves(), targets, 1, params)
    dense = simulate(targets, *(PAPER_MSD[preset][x] for x in "kmd"))
    frames = 1.0 + np.arange(targets.shape[1])
    # what Blender plays (x(t) = frame solved per segment, independently of the fit's own Hermite)
    played = np.array([evaluate(c.keys, frames) for c in out])
    assert np.abs(played - dense).max() <= 1e-3
    assert stats["sparse"]["max_error"] == pytest.approx(np.abs(played - dense).max(), abs=1e-12)
    assert stats["sparse"]["rms_error"] == pytest.approx(np.sqrt(np.mean((played - dense) ** 2)), abs=1e-12)
    keys = sum(c.key_count for c in out)
    assert stats["sparse"]["keys"] == keys and stats["sparse"]["dense_keys"] == dense.size == 1250
    assert keys <= 0.15 * dense.size, f"{keys} keys = {keys / dense.size:.1%} of the per-frame count"
    if MsdParams(**PAPER_MSD[preset], solver="time").resolved().damping_ratio < 0.5:  # a bouncy preset
        turns = sum(len(extrema(row)) for row in dense)
        assert keys <= 1.5 * turns, f"{keys} keys for {turns} extrema and end points"


def test_keys_have_aligned_handles_inside_their_segments_and_play_as_fitted():
    values = simulate(scenario_targets("Impact", 24.0), 0.2, 0.5, 0.15)[4]
    keys, fitted = sparse_keys(1, values, 1e-3)
    assert (keys["interpolation"] == INTERP_BEZIER).all()
    assert (keys["handle_left_type"] == HANDLE_ALIGNED).all() and (keys["handle_right_type"] == HANDLE_ALIGNED).all()
    t = keys["co"][:, 0]
    out, back = keys["handle_right"][:-1, 0] - t[:-1], t[1:] - keys["handle_left"][1:, 0]
    assert (out > 0).all() and (back > 0).all() and (out + back <= np.diff(t) + 1e-9).all()  # no correction
    # both handles of a key on one line through it: Blender keeps ALIGNED handles as they are
    left, right, co = keys["handle_left"], keys["handle_right"], keys["co"]
    cross = (co[:, 0] - left[:, 0]) * (right[:, 1] - co[:, 1]) - (co[:, 1] - left[:, 1]) * (right[:, 0] - co[:, 0])
    assert np.abs(cross).max() < 1e-12
    assert np.abs(evaluate(keys, 1.0 + np.arange(len(values))) - fitted).max() < 1e-9


BOUNCY = sorted(p for p in PAPER_MSD if MsdParams(**PAPER_MSD[p], solver="time").resolved().damping_ratio < 0.5)


@pytest.mark.parametrize("preset", BOUNCY)
def test_a_bouncy_spring_keeps_about_one_key_per_half_swing(preset):
    """A bouncy preset on a whip-like 6-bone chain, tolerance 1e-3: at most 1.5x the dense curve's extrema and
    end points. (tail needs ``_merge_added``: the greedy cover alone keeps 48 keys for 30.)"""
    weights = np.linspace(0.3, 1.8, 6)[:, None]  # the motion grows down the chain
    targets = scenario_targets("Impact", 24.0)[:1] * weights
    params = MsdParams(**PAPER_MSD[preset], keys="sparse", tolerance=1e-3)
    out, stats, _ = spring_chain(chain_curves(6), targets, 1, params)
    dense = simulate(targets, *(PAPER_MSD[preset][x] for x in "kmd"))
    turns = sum(len(extrema(row)) for row in dense)
    keys = sum(c.key_count for c in out)
    assert keys <= 1.5 * turns, f"{keys} keys for {turns} extrema and end points"
    played = np.array([evaluate(c.keys, 1.0 + np.arange(targets.shape[1])) for c in out])
    assert np.abs(played - dense).max() <= 1e-3


def test_fit_stops_at_the_tolerance_and_keeps_the_ends():
    values = np.sin(np.arange(200) / 9.0) * np.exp(-np.arange(200) / 80.0)
    for tolerance in (1e-2, 1e-3, 1e-5):
        index, slopes = fit_frames(values, tolerance)
        assert index[0] == 0 and index[-1] == 199
        assert np.abs(hermite(index, values, slopes) - values).max() <= tolerance
    assert len(fit_frames(values, 1e-2)[0]) < len(fit_frames(values, 1e-5)[0])


def test_a_straight_line_needs_two_keys():
    index, _ = fit_frames(np.linspace(0.0, 1.0, 100), 1e-9)
    assert list(index) == [0, 99]


def test_a_sparse_loop_is_seamless():
    values = np.sin(np.linspace(0.0, 2 * np.pi, 25)) * 0.5
    values[-1] = values[0]  # one period: the last sample is the first one again
    keys, _ = sparse_keys(1, values, 1e-4, cyclic=True)
    assert keys["co"][0, 1] == keys["co"][-1, 1]
    np.testing.assert_allclose(keys["handle_left"][-1] - keys["handle_left"][0], [24.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(keys["handle_right"][-1] - keys["handle_right"][0], [24.0, 0.0], atol=1e-12)


def test_keys_outside_the_range_stay():
    curve = euler_curve("b", times=(-5.0, 1.0, 100.0, 300.0), values=(0.3, 0.0, 1.0, 2.0))
    targets = np.linspace(0.0, 1.0, 100)[None]
    (out,), stats, _ = spring_chain([curve], targets, 1, MsdParams(keys="sparse", tolerance=1e-3))
    assert out.times[0] == -5.0 and out.times[-1] == 300.0
    assert stats["sparse"]["keys"] == out.key_count - 2 < 20


def test_the_fit_s_bezier_solve_matches_bisection_to_rounding():
    """The fit solves x(u) = frame with 8 halvings and 3 Newton steps (``bezier_at``): on segments with handles
    1% to 99% of their length, as the fit tries them, it plays what 60 halvings play."""
    rng = np.random.default_rng(7)
    f1, f2 = rng.uniform(0.01, 0.99, (2, 2000))
    over = np.maximum(f1 + f2, 1.0)  # handles reaching past each other are scaled back, as the fit keeps them
    f1, f2 = f1 / over, f2 / over
    span = 40.0
    px = [np.zeros((2000, 1)), (f1 * span)[:, None], (span - f2 * span)[:, None], np.full((2000, 1), span)]
    py = [rng.normal(size=(2000, 1)) for _ in range(4)]
    frames = np.linspace(0.25, span - 0.25, 80)
    fast, _ = bezier_at(px, py, frames, iterations=8, newton=3)
    exact, _ = bezier_at(px, py, frames, iterations=60)
    assert np.abs(fast - exact).max() < 1e-9
    assert np.abs(bezier_at(px, py, frames, iterations=8)[0] - exact).max() > 1e-4  # the Newton steps do the work
