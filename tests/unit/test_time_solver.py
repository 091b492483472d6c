"""msd ``solver: time``: a spring in seconds gives the same motion at any frame rate."""

import math

import numpy as np
import pytest
from unit_scenes import PAPER_MSD, SCENARIOS, euler_curve, scenario_targets

from overlap_cli.config import PassSpec
from overlap_cli.passes.msd import MsdParams, simulate, spring_chain
from overlap_cli.passes.solvers import (
    expm,
    frame_slopes,
    hermite_inputs,
    per_frame_step,
    run,
    time_constants,
    time_step,
)
from overlap_cli.pipeline import run_pipeline


def time_solve(targets, params, fps):
    curves = [euler_curve(f"b{i}") for i in range(len(targets))]
    out, _, _ = spring_chain(curves, targets, 0, params, fps)
    return np.array([c.values for c in out])


def rms_at_common_times(a, fps_a, b, fps_b):
    """RMS of a - b at the times both sample (a is the coarser: every fps_b/fps_a-th frame of b)."""
    step = round(fps_b / fps_a) if fps_b % fps_a == 0 else None
    if step:
        n = min(a.shape[1], (b.shape[1] - 1) // step + 1)
        return float(np.sqrt(np.mean((a[:, :n] - b[:, : n * step : step]) ** 2)))
    g = math.gcd(int(fps_a), int(fps_b))  # common times are multiples of 1/g s
    ia, ib = int(fps_a) // g, int(fps_b) // g
    n = min((a.shape[1] - 1) // ia, (b.shape[1] - 1) // ib) + 1
    return float(np.sqrt(np.mean((a[:, : n * ia : ia] - b[:, : n * ib : ib]) ** 2)))


@pytest.mark.parametrize("preset", sorted(PAPER_MSD))
def test_time_constants_match_the_recurrences_poles(preset):
    k, m, d = (PAPER_MSD[preset][x] for x in "kmd")
    frequency_hz, zeta = time_constants(k, m, d)
    # The free motion of the time spring sampled at 24 fps obeys the recurrence's characteristic
    # equation p_{n+1} = (2 - kappa - d) p_n - (1 - d) p_{n-1} exactly when the poles match.
    a, b = time_step(frequency_hz, zeta, 24.0)
    free = run(a, b, np.zeros((1, 60, 4)), np.array([[1.0, 0.3]]))[0, :, 0]
    trace, det = 2 - k / m - d, 1 - d
    assert np.abs(free[2:] - trace * free[1:-1] + det * free[:-2]).max() < 1e-12


def test_paper_presets_in_seconds():
    got = {p: time_constants(**PAPER_MSD[p]) for p in PAPER_MSD}
    assert got["hair"] == pytest.approx((2.5623, 0.12113), rel=1e-4)  # underdamped, the springiest
    assert got["body"] == pytest.approx((0.77348, 1.2613), rel=1e-4)  # overdamped: two real poles
    assert got["cloth"][1] == pytest.approx(0.57596, rel=1e-4) and got["tail"][1] == pytest.approx(0.34370, rel=1e-4)


@pytest.mark.parametrize("k, m, d", [(0.5, 1.0, 1.0), (0.5, 1.0, 1.5), (3.595, 1.0, 0.2)])
def test_no_time_equivalent_is_an_error(k, m, d):
    with pytest.raises(ValueError, match="pole"):
        time_constants(k, m, d)


@pytest.mark.parametrize("zeta", [0.0, 0.12, 0.7])
def test_exact_step_is_the_closed_form_oscillator(zeta):
    f, fps = 2.0, 24.0
    a, _ = time_step(f, zeta, fps)
    w = 2 * math.pi * f / fps  # rad per frame
    wd = w * math.sqrt(1 - zeta**2)
    t = np.arange(40)
    closed = np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta * w / wd * np.sin(wd * t))
    free = run(a, np.zeros((2, 4)), np.zeros((1, 39, 4)), np.array([[1.0, 0.0]]))[0, :, 0]
    assert np.abs(free - closed).max() < 1e-12


def test_expm_of_a_rotation():
    angle = 2.5
    assert np.allclose(expm(np.array([[0.0, -angle], [angle, 0.0]])),
                       [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]], atol=1e-14)


def test_a_ramp_is_followed_with_the_textbook_lag():
    # x'' = w^2 (u - x) - 2 zeta w x' with u = c t has the steady lag 2 zeta c / w (here per frame).
    f, zeta, fps, rate = 1.5, 0.6, 30.0, 0.02
    targets = (rate * np.arange(300.0))[None]
    out = time_solve(targets, MsdParams(solver="time", frequency_hz=f, damping_ratio=zeta), fps)
    w = 2 * math.pi * f / fps
    assert out[0, -1] - targets[0, -1] == pytest.approx(-2 * zeta * rate / w, abs=1e-9)


def test_hermite_inputs_are_exact_for_cubics():
    t = np.arange(12.0)
    y = (0.3 - 0.2 * t + 0.05 * t**2 - 0.004 * t**3)[None]
    inputs = hermite_inputs(y)[0, 2:-2]  # five-point slopes inside: exact for quartics
    assert np.allclose(inputs[:, 1], -0.2 + 0.1 * t[2:-3] - 0.012 * t[2:-3] ** 2, atol=1e-12)
    assert np.allclose(inputs[:, 3], -0.024, atol=1e-12)  # so each step's cubic is the target itself
    assert np.allclose(frame_slopes(np.sin(t / 3)[None], cyclic=False)[0, 2:-2], np.cos(t / 3)[2:-2] / 3, atol=2e-4)


def test_per_frame_step_is_the_recurrence():
    rng = np.random.default_rng(1)
    targets = np.cumsum(rng.normal(size=(3, 80)), axis=1) * 0.1
    a, b = per_frame_step(0.2, 0.5, 0.15)
    states = run(a, b, targets[:, 1:, None], np.column_stack([targets[:, 0], np.zeros(3)]))
    assert np.abs(states[..., 0] - simulate(targets, 0.2, 0.5, 0.15)).max() < 1e-12


@pytest.mark.parametrize("preset", sorted(PAPER_MSD))
@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_same_spring_same_motion_at_24_30_60_and_120_fps(scenario, preset):
    params = MsdParams(**PAPER_MSD[preset], solver="time")
    fine = time_solve(scenario_targets(scenario, 120.0), params, 120.0)
    for fps in (24.0, 30.0, 60.0):
        coarse = time_solve(scenario_targets(scenario, fps), params, fps)
        assert rms_at_common_times(coarse, fps, fine, 120.0) <= 1e-3, (fps, scenario, preset)
    # and it is the frame rate that no longer matters: the per-frame recurrence at 120 fps is 5x as fast
    k, m, d = (PAPER_MSD[preset][x] for x in "kmd")
    paper24 = simulate(scenario_targets(scenario, 24.0), k, m, d)
    paper120 = simulate(scenario_targets(scenario, 120.0), k, m, d)
    assert rms_at_common_times(paper24, 24.0, paper120, 120.0) > 3 * rms_at_common_times(
        time_solve(scenario_targets(scenario, 24.0), params, 24.0), 24.0, fine, 120.0)


def test_time_solver_at_24_fps_is_the_paper_one_frame_later():
    # Same poles; the recurrence reacts to x_t within the step that makes p_t, a one-frame lead.
    k, m, d = (PAPER_MSD["hair"][x] for x in "kmd")
    targets = scenario_targets("Fingers", 24.0)
    ours = time_solve(targets, MsdParams(k, m, d, solver="time"), 24.0)
    paper = simulate(targets, k, m, d)
    assert np.sqrt(np.mean((ours[:, 1:] - paper[:, :-1]) ** 2)) < 1e-3
    assert np.sqrt(np.mean((ours - paper) ** 2)) > 3e-3


def test_pipeline_passes_fps_to_the_time_solver():
    spec = PassSpec(0, "msd", MsdParams(**PAPER_MSD["hair"], solver="time").resolved(), ("chain",),
                    ("rotation_euler",))
    results = {}
    for fps in (24.0, 120.0):
        targets = scenario_targets("Impact", fps)
        curves = {f"c{i}": euler_curve(f"b{i}", times=(1, targets.shape[1])) for i in range(5)}

        def sample(cs, start, end, targets=targets):
            assert (start, end) == (1, targets.shape[1])
            return targets[[int(c.bone[1:]) for c in cs]]

        state, _ = run_pipeline(curves, {"chain": [f"b{i}" for i in range(5)]}, (spec,), (1, targets.shape[1]),
                                sample, fps=fps)
        results[fps] = np.array([state[f"c{i}"].values for i in range(5)])
    assert rms_at_common_times(results[24.0], 24.0, results[120.0], 120.0) <= 1e-3


def test_frequency_above_nyquist_warns():
    targets = np.zeros((1, 30))
    _, _, warnings = spring_chain([euler_curve("b")], targets, 0,
                                  MsdParams(solver="time", frequency_hz=15.0, damping_ratio=0.5), 24.0)
    assert any("above half the frame rate" in w for w in warnings)


def _blocking(fps: float):
    """Blocking animation (stepped holds, one linear move) with keys at the same seconds at any ``fps``."""
    from overlap_cli.curves import INTERP_CONSTANT, INTERP_LINEAR, Curve, new_keys

    seconds = [0.0, 0.4, 1.0, 1.3, 1.7, 2.5]
    keys = new_keys([1 + t * fps for t in seconds], [0.0, 0.8, 0.8, -0.5, 0.3, 0.0])
    keys["interpolation"] = np.array([INTERP_CONSTANT, INTERP_CONSTANT, INTERP_LINEAR, INTERP_CONSTANT,
                                      INTERP_LINEAR, INTERP_CONSTANT], dtype=np.int32)
    return Curve('pose.bones["b"].rotation_euler', 0, "b", "rotation_euler", keys)


def test_stepped_and_linear_keys_give_the_same_motion_at_24_and_120_fps():
    """The time solver follows the curve itself between frames: a step lands at its own time, not a frame's."""
    from overlap_cli.passes import exact
    from overlap_cli.passes.msd import spring_chain

    params = MsdParams(solver="time", frequency_hz=2.0, damping_ratio=0.3)
    played = {}
    for fps in (24.0, 120.0):
        curve = _blocking(fps)
        frames = int(2.5 * fps) + 1
        targets = np.array([[exact.value_at(curve, 1 + n) for n in range(frames)]])
        (out,), _stats, _warnings = spring_chain([curve], targets, 1, params, fps)
        played[fps] = out.values
    rms = np.sqrt(np.mean((played[24.0] - played[120.0][::5]) ** 2))
    assert rms <= 1e-4, rms
    assert np.abs(played[24.0]).max() > 0.5  # it moved


def test_the_exact_forcing_is_the_hermite_one_on_a_cubic_whole_frame_curve():
    """Where both are exact (a Bezier with handles at the thirds is a cubic; keys on whole frames), they agree."""
    from overlap_cli.curves import Curve, new_keys
    from overlap_cli.passes import exact
    from overlap_cli.passes.solvers import hermite_inputs, time_step

    keys = new_keys([1.0, 31.0], [0.0, 1.0])
    keys["handle_left"] = np.array([[-9.0, 0.0], [21.0, 1.0]])
    keys["handle_right"] = np.array([[11.0, 0.0], [41.0, 1.0]])
    curve = Curve('pose.bones["b"].rotation_euler', 0, "b", "rotation_euler", keys)
    samples = np.array([[exact.value_at(curve, 1 + n) for n in range(31)]])
    a, b = time_step(1.0, 0.5, 24.0)
    ours = exact.forcing(curve, 1, 30, 2 * math.pi * 1.0 / 24.0, 0.5)
    inner = slice(3, 27)  # away from the ends, where the sampled slopes are one-sided
    assert np.allclose(ours[inner], (hermite_inputs(samples) @ b.T)[0, inner], atol=1e-6)
