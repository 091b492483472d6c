"""Limits and pins of the dynamics pass (issue 24 item 4): ``angle_limit``, ``stretch`` and ``pin`` on one joint
against a hand integration of the same update written with the bone's angle in its plane of motion (shares no
code with the pass), a ramp root -> tip, and the defaults leaving the spec's update exactly as it was."""

from __future__ import annotations

import math

import numpy as np
import pytest
from swinging_bone import DT, STEPS, swing, swing_by_hand

from overlap_cli.config import load_config
from overlap_cli.errors import ConfigError
from overlap_cli.model import Sphere
from overlap_cli.passes.dynamics import simulate


def simulated(joints: int = 1, **limits):
    """The swinging bones' tails ``(S, N, 3)`` (one joint: ``(S, 3)``); ``limits`` per joint (angle_limit in
    radians)."""
    one = np.ones((1, joints))
    tails = swing(joints, **{name: value * one for name, value in limits.items()}).tail[:, 0]
    return tails[:, 0] if joints == 1 else tails


def by_hand(angle_limit: float = math.pi, stretch: float = 0.0, pin: float = 0.0) -> np.ndarray:
    """The first joint integrated by hand, its pin the same at every step."""
    return swing_by_hand(np.full(STEPS, pin), angle_limit, stretch)


def test_free_the_joint_hangs_far_below_its_animated_direction():
    tails = simulated()
    assert np.allclose(tails, by_hand(), atol=1e-12)
    assert np.degrees(np.arctan2(-tails[:, 2], tails[:, 0])).max() > 60.0


def test_an_angle_limit_keeps_the_swing_inside_its_cone():
    limit = math.radians(30.0)
    tails = simulated(angle_limit=limit)
    assert np.allclose(tails, by_hand(angle_limit=limit), atol=1e-12)
    swing = np.degrees(np.arctan2(-tails[:, 2], tails[:, 0]))
    assert swing.max() == pytest.approx(30.0, abs=1e-9)  # it reaches the cone and stays on it
    assert (swing > 29.999).sum() > STEPS / 2


@pytest.mark.parametrize("pin", [0.25, 0.5, 0.9])
def test_a_pin_scales_the_swing_each_step(pin):
    tails = simulated(pin=pin)
    assert np.allclose(tails, by_hand(pin=pin), atol=1e-12)
    free = np.arctan2(-by_hand()[:, 2], by_hand()[:, 0]).max()
    assert 0.0 < np.arctan2(-tails[:, 2], tails[:, 0]).max() < free


def test_a_full_pin_is_the_animated_pose():
    tails = simulated(pin=1.0)
    assert np.allclose(tails, [1.0, 0.0, 0.0], atol=1e-15)


@pytest.mark.parametrize("stretch", [0.1, 0.3, 1.0])
def test_stretch_lengthens_the_joint_toward_its_rest_length(stretch):
    tails = simulated(stretch=stretch)
    assert np.allclose(tails, by_hand(stretch=stretch), atol=1e-12)
    length = np.linalg.norm(tails, axis=1)
    assert length.min() >= 1.0 - 1e-12 and length.max() <= 1.0 + stretch + 1e-12
    assert length.max() > 1.0 + 0.05 * stretch  # it does lengthen


def test_limits_ramp_from_root_to_tip():
    """A pin ramped [0, 1] over two joints: the root swings freely, the tip keeps its animated direction
    relative to the root (along it), at every step."""
    tails = simulated(joints=2, pin=np.array([[0.0, 1.0]]))  # (S, 2, 3)
    root, tip = tails[:, 0], tails[:, 1]
    assert np.degrees(np.arctan2(-root[:, 2], root[:, 0])).max() > 30.0
    assert np.allclose(tip - root, root, atol=1e-9)  # the tip along the root: its own key wins


def test_the_defaults_are_the_spec_update_bit_for_bit():
    """Given explicitly at their defaults (no limit, rigid, unpinned), as the pass gives them (a shorter chain's
    padding joint 0 throughout), with a collider and gravity: the same numbers as without them."""
    rest = np.tile(np.eye(4), (2, 3, 1, 1))
    rest[:, 0, :3, :3] = [[0, 1, 0], [-1, 0, 0], [0, 0, 1.0]]
    rest[:, 1:, 1, 3] = 0.4
    t = np.arange(STEPS) * DT
    parent = np.tile(np.eye(4), (STEPS, 2, 1, 1))
    parent[:, :, 0, 3], parent[:, :, 2, 3] = 0.5 * np.sin(4 * t)[:, None], 0.2 * np.sin(7 * t)[:, None]
    basis = np.tile(np.eye(4), (STEPS, 2, 3, 1, 1))
    one = np.ones((2, 3))
    length = 0.4 * one
    length[1, 2] = 0.0  # the second chain has two bones
    world = np.tile(np.eye(4), (STEPS, 1, 1, 1))
    args = (parent, rest, basis, length, 0.5 * one, 0.2 * one, 2.0 * one, 0.02 * one, (0, 0, -1),
            np.zeros((STEPS, 3)), DT, [Sphere(bone="b", offset=(0.6, 0.0, -0.3), radius=0.2)], world,
            np.zeros(1, dtype=int), np.ones((2, 1), dtype=bool))
    plain = simulate(*args)
    given = simulate(*args, angle_limit=np.where(length > 0, math.pi, 0.0), stretch=0.0 * one, pin=0.0 * one)
    assert plain.contacts.min() > 0
    for a, b in zip((plain.tail, plain.swing, plain.contacts, plain.penetration),
                    (given.tail, given.swing, given.contacts, given.penetration)):
        assert (a == b).all()


def test_the_config_takes_them_as_numbers_or_pairs_within_their_ranges(make_config):
    head = "version: 1\ninput: shot.blend\nchains:\n  tail: [tail.000, tail.001]\npipeline:\n"
    config = load_config(make_config(head + "  - {pass: dynamics, angle_limit: [20, 60], stretch: 0.2, pin: [1, 0],"
                                            " collision: swept}\n"))
    params = config.pipeline[0].params
    assert params.angle_limit == (20, 60) and params.stretch == 0.2 and params.pin == (1, 0)
    assert params.collision == "swept"
    with pytest.raises(ConfigError, match=r"pipeline\[0\]\.angle_limit: must be between 0 and 180 degrees"):
        load_config(make_config(head + "  - {pass: dynamics, angle_limit: 200}\n"))
    with pytest.raises(ConfigError, match=r"pipeline\[0\]\.pin\[1\]: must be between 0 and 1"):
        load_config(make_config(head + "  - {pass: dynamics, pin: [0, 1.5]}\n"))


@pytest.mark.parametrize("preset", ["skirt", "long_hair"])
def test_the_skirt_and_long_hair_presets_use_swept_collision_limits_and_pins(make_config, preset):
    head = "version: 1\ninput: shot.blend\nchains:\n  tail: [tail.000, tail.001]\npipeline:\n"
    params = load_config(make_config(head + f"  - {{pass: dynamics, preset: {preset}}}\n")).pipeline[0].params
    assert params.collision == "swept"
    assert params.angle_limit[0] < params.angle_limit[1] < 180.0  # firmer at the root
    assert params.pin[0] > params.pin[1] == 0.0 and params.stretch[0] == 0.0 < params.stretch[1]


@pytest.mark.parametrize("swept", [False, True])
def test_at_a_whole_frame_pins_and_limits_win_over_the_push_as_in_a_step(swept):
    """One 1 m bone along +X with a ball on its tail: the frame's push turns it out (up, away from the ball
    below), a full pin keeps the blended pose, a half pin turns it half as far, a 10 degree limit stops it
    there."""
    from overlap_cli.passes.dynamics import _resolve_frames, placed
    from overlap_cli.rotations import angle_of

    rest = np.tile(np.eye(4), (1, 1, 1, 1))
    rest[0, 0, :3, :3] = [[0, 1, 0], [-1, 0, 0], [0, 0, 1.0]]  # bone +Y -> world +X
    parent, basis = np.tile(np.eye(4), (1, 1, 1, 1)), np.tile(np.eye(4), (1, 1, 1, 1, 1))
    swing = np.array([[[[1.0, 0.0, 0.0, 0.0]]]])  # the blended pose: the animated one
    (ball,) = placed([Sphere(bone="b", offset=(1.0, 0.0, -0.3), radius=0.6)], np.tile(np.eye(4), (1, 1, 1, 1)))
    one = np.ones((1, 1))

    def turned(**limits):
        given = {"angle_limit": limits.get("angle_limit", math.pi) * one, "pin": limits.get("pin", 0.0) * one}
        out = _resolve_frames(parent, rest, basis, one, swing, [ball], 0.0 * one, np.ones((1, 1, 1), dtype=bool),
                              np.ones(1, dtype=bool), swept, **given)
        return float(np.degrees(angle_of(out[0, 0, 0])))

    free = turned()
    assert free > 15.0
    assert turned(pin=1.0) == 0.0
    assert turned(pin=0.5) == pytest.approx(free / 2.0, rel=1e-9)
    assert turned(angle_limit=math.radians(10.0)) == pytest.approx(10.0, rel=1e-9)
