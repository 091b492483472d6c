"""Capsule and plane colliders (SPEC pass 4): the distances by hand, a chain simulated onto each, and the config's
check of a plane's normal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from overlap_cli.config import load_config
from overlap_cli.errors import ConfigError
from overlap_cli.model import Capsule, PlacedCapsule, PlacedPlane, Plane
from overlap_cli.passes.dynamics import placed, simulate


@pytest.mark.parametrize("point, distance, direction", [
    ((1.0, 0.0, 1.0), 0.5, (1.0, 0.0, 0.0)),  # beside the segment: from the nearest point on it
    ((0.0, 0.0, 3.0), 0.5, (0.0, 0.0, 1.0)),  # past its tail: from the tail end (a round cap)
    ((0.0, 0.6, -0.8), 0.5, (0.0, 0.6, -0.8)),  # before its offset end
    ((0.2, 0.0, 0.5), -0.3, (1.0, 0.0, 0.0)),  # inside: negative
])
def test_a_capsule_is_the_points_within_its_radius_of_the_segment(point, distance, direction):
    a, b = np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 2.0])
    capsule = PlacedCapsule(a[None], b[None], np.array([0.5]))  # one step
    dist, push = capsule.signed_distance(np.array([point]), 0.0, step=0)
    assert dist[0] == pytest.approx(distance) and np.allclose(push[0], direction)
    dist, _ = capsule.signed_distance(np.array([point]), 0.1, step=0)  # a joint radius adds to it
    assert dist[0] == pytest.approx(distance - 0.1)


def test_a_plane_is_solid_behind_its_normal():
    offset, normal = np.array([0.0, 0.0, -0.5]), np.array([0.0, 0.0, 1.0])
    points = np.array([[3.0, 1.0, 1.5], [0.0, 0.0, -0.5], [0.0, -2.0, -1.0]])
    dist, push = PlacedPlane(offset[None], normal[None]).signed_distance(points, 0.1, step=0)
    assert np.allclose(dist, [1.9, -0.1, -0.6]) and np.allclose(push, normal)


def test_a_plane_normal_turns_with_its_bone():
    """In the collider bone's local space: a bone turned 90 degrees about Y takes the local normal +X to world -Z."""
    world = np.tile(np.eye(4), (2, 1, 1, 1))
    world[:, 0, :3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]
    world[:, 0, :3, 3] = [0.0, 0.0, -0.5]
    (plane,) = placed([Plane(bone="floor", normal=(2.0, 0.0, 0.0))], world)
    assert isinstance(plane, PlacedPlane)
    assert np.allclose(plane.point, [0.0, 0.0, -0.5]) and np.allclose(plane.normal, [0.0, 0.0, -1.0])


STEPS = 900


def one_bone(colliders=(), hit_radius=0.0, collider_world=None):
    """A 1 m bone from the origin along +X under a parent that never moves, falling under gravity (drag 0.3)."""
    rest = np.tile(np.eye(4), (1, 1, 1, 1))
    rest[0, 0, :3, :3] = [[0, 1, 0], [-1, 0, 0], [0, 0, 1.0]]  # bone +Y -> world +X
    parent = np.tile(np.eye(4), (STEPS, 1, 1, 1))
    basis = np.tile(np.eye(4), (STEPS, 1, 1, 1, 1))
    one = np.ones((1, 1))
    world = collider_world if collider_world is not None else np.tile(np.eye(4), (STEPS, len(colliders), 1, 1))
    return simulate(parent, rest, basis, one, 0.0 * one, 0.3 * one, 3.0 * one, hit_radius * one, (0, 0, -1),
                    np.zeros((STEPS, 3)), 1 / 60, list(colliders), world, np.zeros(len(colliders), dtype=int),
                    np.ones((1, 1), dtype=bool))


def test_without_a_collider_the_bone_hangs_straight_down():
    tail = one_bone().tail[-1, 0, 0]
    assert np.allclose(tail, [0.0, 0.0, -1.0], atol=1e-3)


def test_a_floor_holds_the_tail_at_its_joint_radius_above_it():
    """Floor at z = -0.5, joint radius 0.1: the tail comes to rest on the 1 m circle where z = -0.4 (a little
    below: each step pushes it out, then back to the bone's length, and gravity pulls it in again)."""
    floor = Plane(bone="floor", offset=(0.0, 0.0, -0.5), normal=(0.0, 0.0, 1.0))
    result = one_bone([floor], hit_radius=0.1)
    tail = result.tail[-1, 0, 0]
    assert tail[2] == pytest.approx(-0.4, abs=0.02) and tail[0] == pytest.approx(math.sqrt(1 - 0.16), abs=0.02)
    assert np.linalg.norm(tail) == pytest.approx(1.0)  # still rigid
    assert result.contacts[0, 0] > STEPS / 2 and -0.4 - tail[2] <= result.penetration[0] + 1e-12 < 0.05


def test_a_turned_floor_holds_the_tail_the_same():
    """The same floor as a plane whose local normal +X the bone's matrix turns to world +Z."""
    world = np.tile(np.eye(4), (STEPS, 1, 1, 1))
    world[:, 0, :3, :3] = [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]  # local +X -> world +Z
    world[:, 0, :3, 3] = [0.0, 0.0, -0.5]
    turned = one_bone([Plane(bone="floor", normal=(1.0, 0.0, 0.0))], hit_radius=0.1, collider_world=world)
    floor = one_bone([Plane(bone="floor", offset=(0.0, 0.0, -0.5), normal=(0.0, 0.0, 1.0))], hit_radius=0.1)
    assert np.allclose(turned.tail, floor.tail, atol=1e-12)


def test_a_capsule_holds_the_tail_on_its_surface():
    """A bar along Y at x = 0.6, z = -0.9 (radius 0.2) lies across the tail's fall: the tail rests on it, 0.2 from
    the bar's axis (a little less, as on the floor), on the 1 m circle."""
    bar = Capsule(bone="bar", offset=(0.6, -1.0, -0.9), tail=(0.6, 1.0, -0.9), radius=0.2)
    result = one_bone([bar])
    tail = result.tail[-1, 0, 0]
    depth = 0.2 - np.hypot(tail[0] - 0.6, tail[2] + 0.9)
    assert 0.0 <= depth <= result.penetration[0] + 1e-12 < 0.05
    assert np.linalg.norm(tail) == pytest.approx(1.0) and tail[1] == pytest.approx(0.0, abs=1e-12)
    assert tail[0] > 0.0 and result.contacts[0, 0] > STEPS / 2


HEAD = """\
version: 1
input: shot.blend
chains:
  tail: [tail.000, tail.001]
pipeline:
  - {pass: dynamics, colliders: [floor]}
colliders:
"""


@pytest.mark.parametrize("normal", ["[0, 0, 0]", "[0.0, -0.0, 0]"])
def test_a_plane_without_a_normal_direction_is_refused(make_config, normal):
    with pytest.raises(ConfigError) as info:
        load_config(make_config(HEAD + f"  floor: [{{bone: b, normal: {normal}}}]\n"))
    assert "colliders.floor[0].normal: must not be the zero vector" in str(info.value)


def test_a_plane_normal_of_any_length_loads(make_config):
    config = load_config(make_config(HEAD + "  floor: [{bone: b, normal: [0, 0, 1.0e-6]}]\n"))
    assert config.colliders["floor"][0].kind == "plane"
