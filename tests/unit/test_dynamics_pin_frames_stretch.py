"""Pins by frames and stretch as Blender plays it (issue 24 item 4), pure numpy.

``pin_frames``' weight against its formula written out by hand; a joint pinned by a weight that changes per step
against a hand integration in its plane (plain floats, no code shared with the pass); the stretch's Y-scale
factors, posed by forward kinematics written here as Blender composes a pose (parent . rest . basis, the scale
inherited in full), against simulate()'s tails; and the config's frame lists and their one-line errors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from swinging_bone import DT, STEPS, swing, swing_by_hand

from overlap_cli.config import load_config
from overlap_cli.errors import ConfigError
from overlap_cli.passes.dynamics import frame_pin_weights, pin_intervals, simulate


def smoothstep_by_hand(frame: float, pinned: list[tuple[int, int]], fade: float) -> float:
    distance = min(max(first - frame, frame - last, 0.0) for first, last in pinned)
    if fade == 0:
        return 1.0 if distance == 0 else 0.0
    x = min(max(1.0 - distance / fade, 0.0), 1.0)
    return 3 * x ** 2 - 2 * x ** 3


@pytest.mark.parametrize("fade", [0.0, 1.0, 2.0, 3.5])
def test_the_frame_weight_is_one_at_the_pinned_frames_and_eases_out_over_the_fade(fade):
    entries = [12, "40-60", "-3--1"]
    intervals = pin_intervals(entries)
    assert intervals.tolist() == [[12, 12], [40, 60], [-3, -1]]
    frames = np.arange(-8.0, 70.0, 0.25)
    got = frame_pin_weights(frames, intervals, fade)
    expected = [smoothstep_by_hand(f, [(12, 12), (40, 60), (-3, -1)], fade) for f in frames]
    assert np.allclose(got, expected, rtol=0, atol=1e-15)
    assert got[frames == 12.0] == 1.0 and (got[(frames >= 40) & (frames <= 60)] == 1.0).all()
    if fade == 2.0:  # the documented ramp: half way at a frame's distance, nothing at the fade's
        assert got[frames == 11.0] == 0.5 and got[frames == 61.0] == 0.5 and got[frames == 10.0] == 0.0


def test_a_loop_pins_across_its_seam():
    """In a loop of 1..25 a pin at frame 25 is also the pin at frame 1, and reaches back over the seam."""
    intervals = pin_intervals([25])
    assert frame_pin_weights([1.0, 2.0, 24.0], intervals, 2.0, period=24.0).tolist() == [1.0, 0.5, 0.5]
    assert frame_pin_weights([1.0, 2.0], intervals, 2.0).tolist() == [0.0, 0.0]


def _one_joint(pin_per_step, stretch=None):
    """The swinging bone pinned by ``pin_per_step (S,)``, with ``stretch`` (None: rigid)."""
    given = {"pin": np.broadcast_to(np.asarray(pin_per_step, float)[:, None, None], (STEPS, 1, 1))}
    if stretch is not None:
        given["stretch"] = np.full((1, 1), stretch)
    return swing(1, **given)


@pytest.mark.parametrize("stretch", [0.0, 0.4])
def test_a_pin_weight_per_step_holds_the_joint_where_it_is_one_and_eases_it_free(stretch):
    frames = 1.0 + np.arange(STEPS) * DT * 24.0  # a 24 fps shot's frames at the steps
    weight = frame_pin_weights(frames, pin_intervals(["3-4", 7]), 2.0)
    result = _one_joint(weight, stretch=stretch if stretch else None)
    tails = result.tail[:, 0, 0]
    assert np.allclose(tails, swing_by_hand(weight, stretch=stretch), rtol=0, atol=1e-12)
    pinned = weight == 1.0
    assert pinned.sum() >= 3
    assert np.allclose(tails[pinned], [1.0, 0.0, 0.0], rtol=0, atol=1e-15)  # the animated pose, rest length
    free = swing_by_hand(stretch=stretch)
    assert np.abs(tails[frames > 12] - free[frames > 12]).max() > 0.01  # the pins shaped what followed
    if stretch:
        assert np.allclose(result.stretch[pinned, 0, 0], 1.0, rtol=0, atol=1e-15)


def _fk_as_blender(parent, rest, basis, length, result) -> np.ndarray:
    """World tails ``(S, N, 3)`` of chain 0 posed as Blender poses the keys: pose = parent's pose . rest (relative
    to the parent) . basis, the basis location . (rotation . swing) . scale, its Y times the stretch factor; the
    parent's scale inherited in full (a stretched bone shears a bent child's frame)."""
    from overlap_cli.rotations import quat_to_matrix

    steps, _, joints = result.swing.shape[:3]
    factor = np.ones((steps, 1, joints)) if result.stretch is None else result.stretch
    out = np.zeros((steps, joints, 3))
    for s in range(steps):
        world = parent[s, 0]
        for i in range(joints):
            b = basis[s, 0, i]
            size = np.linalg.norm(b[:3, :3], axis=0)
            rotation = np.eye(4)
            rotation[:3, :3] = (b[:3, :3] / size) @ quat_to_matrix(result.swing[s, 0, i])
            rotation[:3, 3] = b[:3, 3]
            world = world @ rest[0, i] @ rotation @ np.diag([size[0], size[1] * factor[s, 0, i], size[2], 1.0])
            out[s, i] = world[:3, 3] + world[:3, 1] * length[0, i]
    return out


def _bent_chain(stretch, pin=None, middle_scale=1.2):
    """Three 0.5 m bones, the last bent 0.4 rad at rest and 0.3 rad by its own animation, under a parent sliding
    and bobbing; the middle one scaled ``middle_scale`` along its Y by its own keys."""
    steps, joints = 200, 3
    rest = np.tile(np.eye(4), (1, joints, 1, 1))
    rest[0, 0, :3, :3] = [[0, 1, 0], [-1, 0, 0], [0, 0, 1.0]]
    rest[0, 1:, 1, 3] = 0.5
    c, s = math.cos(0.4), math.sin(0.4)
    rest[0, 2, :3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    t = np.arange(steps) * DT
    parent = np.tile(np.eye(4), (steps, 1, 1, 1))
    parent[:, 0, 0, 3], parent[:, 0, 2, 3] = 0.5 * np.sin(5 * t), 0.3 * np.sin(3 * t)
    basis = np.tile(np.eye(4), (steps, 1, joints, 1, 1))
    a = 0.3 * np.sin(2 * t)
    basis[:, 0, 2, 0, 0], basis[:, 0, 2, 0, 2], basis[:, 0, 2, 2, 0], basis[:, 0, 2, 2, 2] = (
        np.cos(a), np.sin(a), -np.sin(a), np.cos(a))
    basis[:, 0, 1, :3, 1] *= middle_scale
    one = np.ones((1, joints))
    length = 0.5 * one
    result = simulate(parent, rest, basis, length, 0.3 * one, 0.1 * one, 3.0 * one, 0.0 * one, (0, 0, -1),
                      np.zeros((steps, 3)), DT, [], np.zeros((steps, 0, 4, 4)), np.zeros(0, dtype=int),
                      np.ones((1, 0), dtype=bool), stretch=np.array([stretch]), pin=pin)
    return parent, rest, basis, length, result


def test_blender_posing_the_stretch_factors_plays_the_simulated_joints():
    """The middle bone (scaled 1.2 along its Y by its keys) stretches, the root not: the root gets no factor, the
    middle its stretch, the bent tip (not stretched itself) the factor that keeps its length under the middle's
    sheared frame; posed as Blender would, every joint is where simulate() put it."""
    parent, rest, basis, length, result = _bent_chain([0.0, 0.5, 0.0])
    played = _fk_as_blender(parent, rest, basis, length, result)
    assert np.abs(played - result.tail[:, 0]).max() < 1e-12
    factor = result.stretch[:, 0]
    assert (factor[:, 0] == 1.0).all()
    assert factor[:, 1].max() > 1.05 and factor[:, 1].min() >= 1.0 - 1e-12
    assert np.abs(factor[:, 2] - 1.0).max() > 1e-3  # compensating the shear
    heads = np.concatenate([parent[:, 0, None, :3, 3], result.tail[:, 0, :-1]], axis=1)
    bone = np.linalg.norm(result.tail[:, 0] - heads, axis=-1)
    world = bone[0]  # the animated pose's lengths (the tip's under the middle's scale, inherited in full)
    assert world[1] == pytest.approx(0.6, rel=1e-12)
    assert np.allclose(bone[:, [0, 2]], world[[0, 2]], rtol=1e-12, atol=0)  # the others keep their length
    assert bone[:, 1].max() > 1.05 * world[1] and bone[:, 1].max() <= 1.5 * world[1] * (1 + 1e-12)


def test_without_stretch_there_are_no_factors_and_the_tails_are_the_rigid_ones():
    parent, rest, basis, length, result = _bent_chain([0.0, 0.0, 0.0], middle_scale=1.0)
    assert result.stretch is None
    assert np.abs(_fk_as_blender(parent, rest, basis, length, result) - result.tail[:, 0]).max() < 1e-12


def test_a_full_pin_holds_a_stretched_joint_at_its_rest_length():
    parent, rest, basis, length, free = _bent_chain([0.5, 0.5, 0.5])
    pin = np.zeros((200, 1, 3))
    pin[100:120] = 1.0
    *_, held = _bent_chain([0.5, 0.5, 0.5], pin=pin)
    assert free.stretch[100:120, 0, 0].max() > 1.01
    assert np.allclose(held.stretch[100:120, 0, 0], 1.0, rtol=0, atol=1e-12)
    assert np.abs(_fk_as_blender(parent, rest, basis, length, held) - held.tail[:, 0]).max() < 1e-12


HEAD = "version: 1\ninput: shot.blend\nchains:\n  tail: [tail.000, tail.001]\npipeline:\n"


def test_the_config_takes_frame_lists_and_keyed(make_config):
    params = load_config(make_config(HEAD + "  - {pass: dynamics, pin_frames: [12, '40-60', ' 70 - 72 '], "
                                            "pin_fade: 3}\n")).pipeline[0].params
    assert params.pin_frames == (12, "40-60", "70-72") and params.pin_fade == 3
    params = load_config(make_config(HEAD + "  - {pass: dynamics, pin_frames: keyed}\n")).pipeline[0].params
    assert params.pin_frames == "keyed" and params.pin_fade == 2.0
    params = load_config(make_config(HEAD + "  - {pass: dynamics}\n")).pipeline[0].params
    assert params.pin_frames == () and params.stretch == 0.0


@pytest.mark.parametrize("value, where, message", [
    ("[12, '40-']", r"pipeline\[0\]\.pin_frames\[1\]", "'40-' is not a frame range: give 'first-last'"),
    ("['60-40']", r"pipeline\[0\]\.pin_frames\[0\]", "range '60-40' ends before it starts"),
    ("[12.5]", r"pipeline\[0\]\.pin_frames\[0\]", "expected a whole frame or a 'first-last' range, got 12.5"),
    ("[true]", r"pipeline\[0\]\.pin_frames\[0\]", "expected a whole frame"),
    ("keys", r"pipeline\[0\]\.pin_frames", "expected a list of frames and 'first-last' ranges or 'keyed'"),
    ("12", r"pipeline\[0\]\.pin_frames", "expected a list of frames"),
])
def test_bad_frame_lists_are_one_line_errors_naming_the_entry(make_config, value, where, message):
    with pytest.raises(ConfigError) as caught:
        load_config(make_config(HEAD + f"  - {{pass: dynamics, pin_frames: {value}}}\n"))
    text = str(caught.value)
    assert "\n" not in text and message in text
    assert __import__("re").search(where, caught.value.where), caught.value.where


def test_a_negative_fade_and_stretch_with_sparse_keys_are_refused(make_config):
    with pytest.raises(ConfigError, match=r"pipeline\[0\]\.pin_fade: must be between 0 and 1000 frames"):
        load_config(make_config(HEAD + "  - {pass: dynamics, pin_frames: [3], pin_fade: -1}\n"))
    with pytest.raises(ConfigError, match=r"pipeline\[0\]\.stretch: is written as dense Y-scale keys"):
        load_config(make_config(HEAD + "  - {pass: dynamics, stretch: [0, 0.1], keys: sparse}\n"))
