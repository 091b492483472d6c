"""The dynamics pass's pure parts: time steps, wind, the simulation core, rotation output, the pass table."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from overlap_cli.model import Sphere, Wind
from overlap_cli.passes import PASSES
from overlap_cli.passes.dynamics import along_chain, rotation_values, simulate, step_frames, wind_force
from overlap_cli.passes.registry import KINDS
from overlap_cli.rotations import (
    EULER_ORDERS,
    angle_of,
    euler_to_matrix,
    matrix_to_euler,
    matrix_to_quat,
    qmul,
    quat_to_axis_angle,
    quat_to_matrix,
    swing,
)


def test_steps_are_fixed_in_seconds_and_a_loop_gets_a_whole_number():
    frames, dt = step_frames(1, 49, 24.0, 60.0, cyclic=False)
    assert dt == pytest.approx(1 / 60) and frames[0] == 1 and frames[-1] >= 49 and frames[-2] < 49
    assert np.allclose(np.diff(frames), 24 / 60)
    frames, dt = step_frames(0, 28, 24.0, 60.0, cyclic=True)  # 28 frames = 70 steps exactly
    assert len(frames) == 71 and frames[-1] == pytest.approx(28) and dt == pytest.approx(28 / 24 / 70)
    frames, dt = step_frames(0, 25, 24.0, 60.0, cyclic=True)  # 62.5 steps: dt stretched to fit 62 (or 63)
    assert frames[-1] == pytest.approx(25) and abs(dt - 1 / 60) < 1 / 60 * 0.01


def test_wind_is_the_same_for_the_same_seed_and_zero_without_strength():
    t = np.linspace(0, 5, 300)
    a = wind_force(Wind(dir=(1, 0, 0), strength=2.0, turbulence=0.5, seed=7), t)
    assert np.array_equal(a, wind_force(Wind(dir=(1, 0, 0), strength=2.0, turbulence=0.5, seed=7), t))
    assert not np.allclose(a, wind_force(Wind(dir=(1, 0, 0), strength=2.0, turbulence=0.5, seed=8), t))
    assert np.allclose(a.mean(axis=0), [2.0, 0, 0], atol=0.6)  # gusts around the steady wind
    assert not wind_force(None, t).any() and not wind_force(Wind(strength=0.0), t).any()


def test_along_chain_is_linear_from_root_to_tip():
    assert np.allclose(along_chain((1.0, 0.0), 5), [1, 0.75, 0.5, 0.25, 0])
    assert np.allclose(along_chain(0.3, 3), 0.3) and np.allclose(along_chain((2.0, 1.0), 1), 2.0)


def _hanging(steps, gravity=0.0, stiffness=0.0, drag=0.5, colliders=(), collider_world=None):
    """One horizontal 2-bone chain (+X) under a parent that never moves."""
    rest = np.tile(np.eye(4), (1, 2, 1, 1))
    turn = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1.0]])  # bone +Y -> world +X
    rest[0, 0, :3, :3] = turn
    rest[0, 1, 1, 3] = 1.0  # the second bone starts at the first one's tail
    parent = np.tile(np.eye(4), (steps, 1, 1, 1))
    basis = np.tile(np.eye(4), (steps, 1, 2, 1, 1))
    ones = np.ones((1, 2))
    world = collider_world if collider_world is not None else np.zeros((steps, 0, 4, 4))
    return simulate(parent, rest, basis, ones, stiffness * ones, drag * ones, gravity * ones, 0.0 * ones,
                    (0, 0, -1), np.zeros((steps, 3)), 1 / 60, list(colliders), world,
                    np.zeros(len(colliders), dtype=int), np.ones((1, 1), dtype=bool))


def test_without_forces_the_chain_stays_in_its_animated_pose():
    result = _hanging(30)
    assert np.allclose(result.tail[:, 0, 0], [1, 0, 0]) and np.allclose(result.tail[:, 0, 1], [2, 0, 0])
    assert np.allclose(angle_of(result.swing), 0.0)


def test_gravity_pulls_the_tail_down_and_keeps_each_bone_rigid():
    result = _hanging(600, gravity=3.0, drag=0.3)
    tip = result.tail[-1, 0]
    assert tip[1, 2] < -1.5  # the tip hangs well below the root
    assert np.linalg.norm(tip[0]) == pytest.approx(1.0) and np.linalg.norm(tip[1] - tip[0]) == pytest.approx(1.0)
    assert result.contacts.sum() == 0


def test_a_sphere_pushes_the_tail_out():
    world = np.tile(np.eye(4), (600, 1, 1, 1))
    sphere = Sphere(bone="x", offset=(0.0, 0.0, -2.25), radius=0.4)  # where the tip would hang
    free = _hanging(600, gravity=3.0, drag=0.3)
    held = _hanging(600, gravity=3.0, drag=0.3, colliders=[sphere], collider_world=world)
    assert held.contacts[0, 0] > 0
    assert not np.allclose(free.tail[-1], held.tail[-1])
    distance = np.linalg.norm(held.tail[-1, 0, 1] - np.array(sphere.offset))
    assert distance >= sphere.radius - held.penetration[0] - 1e-9


def test_euler_matrices_round_trip_and_stay_near_the_previous_angles():
    rng = np.random.default_rng(3)
    for order in EULER_ORDERS:
        angles = rng.uniform(-1.4, 1.4, (50, 3))
        assert np.allclose(matrix_to_euler(euler_to_matrix(angles, order), order), angles)
        wound = angles + 2 * np.pi
        assert np.allclose(matrix_to_euler(euler_to_matrix(angles, order), order, compat=wound), wound)


def test_swing_turns_y_onto_the_target_without_twist():
    rng = np.random.default_rng(4)
    to = rng.normal(size=(100, 3))
    to /= np.linalg.norm(to, axis=1, keepdims=True)
    q = swing(np.array([0.0, 1.0, 0.0]), to)
    assert np.allclose((quat_to_matrix(q) @ np.array([0, 1.0, 0]))[..., :], to)
    assert np.allclose(q[:, 2], 0.0)  # rotation axis perpendicular to +Y: no twist about the bone


@pytest.mark.parametrize("mode", ["QUATERNION", "AXIS_ANGLE", *EULER_ORDERS])
def test_rotation_values_give_back_the_rotation_in_every_mode(mode):
    rng = np.random.default_rng(5)
    q = rng.normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    animated = np.zeros((20, 4))
    animated[:, 0] = 1.0 if mode == "QUATERNION" else 0.0
    if mode == "AXIS_ANGLE":
        animated[:, 2] = 1.0
    values = rotation_values(mode, q, animated)
    if mode == "QUATERNION":
        back = values
    elif mode == "AXIS_ANGLE":
        back = np.column_stack([np.cos(values[:, 0] / 2), values[:, 1:] * np.sin(values[:, 0] / 2)[:, None]])
    else:
        back = matrix_to_quat(euler_to_matrix(values, mode))
    assert np.allclose(np.abs(np.sum(back * q, axis=1)), 1.0)
    assert np.allclose(quat_to_axis_angle(qmul(q, q))[:, 0] >= 0, True)


def test_every_pass_declares_its_parameters_for_the_config_loader():
    assert {"offset", "overshoot", "msd", "dynamics"} <= set(PASSES)
    for info in PASSES.values():
        assert info.summary and info.channels
        for f in fields(info.params):
            assert f.metadata.get("kind") in KINDS, (info.name, f.name)


def test_interpolated_transforms_pass_through_the_frames_and_follow_a_steady_turn():
    from overlap_cli.passes.dynamics import interpolate_matrices

    frames = np.arange(0.0, 12.0)
    angle = 0.3 * frames  # a steady turn about Z and a straight slide
    m = np.tile(np.eye(4), (len(frames), 2, 1, 1))
    m[:, 0, :3, :3] = euler_to_matrix(np.column_stack([0 * angle, 0 * angle, angle]), "XYZ")
    m[:, 0, :3, 3] = np.column_stack([frames, 2 * frames, 0 * frames])
    m[:, 1, :3, :3] *= 2.0  # a scaled one
    at = np.array([1.0, 2.5, 5.25, 10.0])
    out = interpolate_matrices(m, frames, at)
    assert np.allclose(out[[0, 3]], m[[1, 10]])
    expected = euler_to_matrix(np.column_stack([0 * at, 0 * at, 0.3 * at]), "XYZ")
    assert np.allclose(out[:, 0, :3, :3], expected, atol=1e-3)
    assert np.allclose(out[:, 0, :3, 3], np.column_stack([at, 2 * at, 0 * at]))
    assert np.allclose(out[:, 1, :3, :3], 2.0 * np.eye(3))


def test_the_shortcut_for_unscaled_rigs_gives_what_the_general_path_gives():
    """Unscaled chains use transposes for inverses; a hair of scale takes the general path: same result."""
    steps = 200
    rest = np.tile(np.eye(4), (2, 3, 1, 1))
    rest[:, 1:, 1, 3] = 0.5
    parent = np.tile(np.eye(4), (steps, 2, 1, 1))
    t = np.arange(steps) / 60
    parent[:, :, :3, :3] = euler_to_matrix(np.column_stack([np.sin(3 * t), 0 * t, np.cos(2 * t)]), "XYZ")[:, None]
    parent[:, :, 0, 3] = np.sin(4 * t)[:, None]
    basis = np.tile(np.eye(4), (steps, 2, 3, 1, 1))
    ones = np.ones((2, 3))

    def run(b):
        return simulate(parent, rest, b, 0.5 * ones, 0.7 * ones, 0.2 * ones, 0.5 * ones, 0 * ones, (0, 0, -1),
                        np.zeros((steps, 3)), 1 / 60, [], np.zeros((steps, 0, 4, 4)), np.zeros(0, int),
                        np.ones((2, 0), bool))

    nudged = basis.copy()
    nudged[:, 1, 2, :3, :3] *= 1.0 + 1e-9
    fast, general = run(basis), run(nudged)
    assert np.abs(fast.tail - general.tail).max() < 1e-6 and np.abs(fast.tail[-1] - fast.tail[0]).max() > 0.01
