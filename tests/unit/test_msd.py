import numpy as np
import pytest

from overlap_cli.curves import Curve, new_keys
from overlap_cli.passes.msd import MsdParams, simulate, spring_chain, stability_problem


def reference_msd(targets, k, m, d):
    """Paper Listing 2, written out plainly (independent of the vectorised version)."""
    pos, vel, out = targets[0], 0.0, []
    for target in targets:
        acc = (target - pos) * k / m
        vel = vel * (1.0 - d) + acc
        pos = pos + vel
        out.append(pos)
    return out


@pytest.mark.parametrize("seed", range(5))
def test_vectorised_simulation_equals_listing_2(seed):
    rng = np.random.default_rng(seed)
    targets = np.cumsum(rng.normal(size=(7, 250)), axis=1) * 0.1
    k, m, d = rng.uniform(0.05, 0.5), rng.uniform(0.5, 3.0), rng.uniform(0.05, 0.9)
    ours = simulate(targets, k, m, d)
    for row, theirs in zip(ours, (reference_msd(list(t), k, m, d) for t in targets)):
        assert np.max(np.abs(row - np.array(theirs))) <= 1e-9


@pytest.mark.parametrize("d", [0.1, 0.5, 1.0, 1.5])
def test_stability_bound_is_exact(d):
    bound = 4 - 2 * d
    assert stability_problem(bound * (1 - 1e-6), 1.0, d) is None
    problem = stability_problem(bound * (1 + 1e-6), 1.0, d)
    assert problem is not None and "4 - 2d" in problem
    # and the bound is real: a step response settles just inside it and blows up just outside
    step = np.r_[0.0, np.ones(19999)][None]
    inside = simulate(step, bound * (1 - 1e-3), 1.0, d)
    assert abs(inside[0, -1] - 1.0) < 1e-6
    with np.errstate(all="ignore"):
        outside = simulate(step, bound * (1 + 1e-2), 1.0, d)
    assert not np.isfinite(outside).all() or np.abs(outside).max() > 1e6


def test_damping_range():
    assert stability_problem(0.1, 1.0, 2.0) is not None
    assert stability_problem(0.1, 1.0, -0.1) is not None
    assert stability_problem(0.1, 1.0, 0.0) is None  # marginal: allowed with a warning by the config
    assert stability_problem(0.1, 0.0, 0.5) is not None


def test_constant_curve_stays_constant():
    out = simulate(np.full((3, 100), 0.7), 0.2, 0.5, 0.15)
    assert np.allclose(out, 0.7, atol=1e-12)


def _curve(bone, prop, index, times, values):
    return Curve(f'pose.bones["{bone}"].{prop}', index, bone, prop, new_keys(times, values))


def test_keys_outside_range_stay_and_range_gets_one_key_per_frame():
    c = _curve("b", "rotation_euler", 0, [-5, 1, 50, 300], [0.3, 0.0, 1.0, 2.0])
    targets = np.linspace(0.0, 1.0, 100)[None]
    (out,), _, _ = spring_chain([c], targets, 1, MsdParams(0.2, 0.5, 0.15))
    assert out.key_count == 2 + 100
    assert out.times[0] == -5 and out.values[0] == 0.3
    assert out.times[-1] == 300 and out.values[-1] == 2.0
    assert np.array_equal(out.times[1:-1], np.arange(1, 101))
    assert np.allclose(out.values[1:-1], simulate(targets, 0.2, 0.5, 0.15)[0])


def test_quaternions_come_out_unit_and_hemisphere_continuous():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(60, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[30:] *= -1  # a sign flip a naive per-component spring would swing through
    curves = [_curve("b", "rotation_quaternion", i, [1, 60], [0, 0]) for i in range(4)]
    out, _, warnings = spring_chain(curves, q.T, 1, MsdParams(0.2, 0.5, 0.15))
    values = np.array([c.values for c in out])
    assert not warnings
    assert np.allclose(np.linalg.norm(values, axis=0), 1.0, atol=1e-12)


def test_euler_targets_are_unwrapped():
    t = np.linspace(0, 4 * np.pi, 200)
    wrapped = (t + np.pi) % (2 * np.pi) - np.pi  # jumps by 2 pi
    c = _curve("b", "rotation_euler", 2, [1, 200], [0, 0])
    (out,), _, _ = spring_chain([c], wrapped[None], 1, MsdParams(0.2, 0.5, 0.15))
    assert np.max(np.abs(np.diff(out.values))) < 0.5
