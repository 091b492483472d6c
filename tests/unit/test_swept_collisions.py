"""Continuous (swept) collision (issue 24 item 1): each placed shape's earliest contact along a straight path and
its projection onto a bone's reach outside it, against dense sampling of the path or of the reach sphere; and the
simulation with ``swept=True`` against a collider moving through a strand far faster than a step resolves, checked by sub-sampling every step's motion relative to the collider in the collider's own
space (sharing nothing with the code under test but the shapes' signed distances, tested by hand elsewhere)."""

from __future__ import annotations

import numpy as np
import pytest

from overlap_cli.model import Capsule, Plane, Sphere
from overlap_cli.passes.dynamics import placed, simulate

SAMPLES = np.linspace(0.0, 1.0, 5001)  # a path sub-sampled every 1/5000 of its length


def _shapes():
    """One of each shape, placed at a single step: a sphere, a capsule, a tilted plane."""
    world = np.tile(np.eye(4), (1, 3, 1, 1))
    turn = np.array([[0.8, -0.6, 0.0], [0.6, 0.8, 0.0], [0.0, 0.0, 1.0]])
    world[0, 1, :3, :3], world[0, 1, :3, 3] = turn, [0.1, -0.2, 0.05]
    world[0, 2, :3, :3] = turn @ np.array([[1.0, 0.0, 0.0], [0.0, 0.6, -0.8], [0.0, 0.8, 0.6]])
    shapes = [Sphere(bone="a", offset=(0.1, 0.0, 0.2), radius=0.3),
              Capsule(bone="b", offset=(-0.4, 0.0, 0.0), tail=(0.5, 0.3, 0.1), radius=0.2),
              Plane(bone="c", offset=(0.0, 0.0, -0.1), normal=(0.0, 0.3, 1.0))]
    return list(zip(("sphere", "capsule", "plane"), placed(shapes, world)))


def _reference_contact(shape, a, b, hit):
    """The first sample of each path strictly inside (grown by ``hit``), and its least distance: (t, depth)."""
    points = a[:, None] + SAMPLES[None, :, None] * (b - a)[:, None]  # (P, T, 3)
    dist = shape.signed_distance(points.reshape(-1, 3), hit, step=0)[0].reshape(len(a), len(SAMPLES))
    inside = dist < 0.0
    return np.where(inside.any(axis=1), SAMPLES[np.argmax(inside, axis=1)], np.inf), dist.min(axis=1)


@pytest.mark.parametrize("index", range(3))
def test_the_first_contact_of_a_path_is_where_sampling_it_first_finds_it_inside(index):
    name, shape = _shapes()[index]
    rng = np.random.RandomState(7 + index)
    a, b = rng.uniform(-1.0, 1.0, (300, 3)), rng.uniform(-1.0, 1.0, (300, 3))
    hit = 0.05
    got = shape.first_contact(a, b, hit, step=0)
    expected, least = _reference_contact(shape, a, b, hit)
    clear = np.abs(least) > 1e-6  # not a graze the sampling cannot call
    assert clear.sum() > 250
    assert (np.isfinite(got) == np.isfinite(expected))[clear].all(), name
    both = clear & np.isfinite(got)
    assert both.sum() > 40 and (~np.isfinite(got) & clear).sum() > 30, name  # both kinds of path are tested
    step = SAMPLES[1]
    assert (got[both] <= expected[both] + 1e-12).all() and (expected[both] - got[both] < step + 1e-9).all(), name
    starts_inside = shape.signed_distance(a, hit, step=0)[0] < 0.0
    assert (got[starts_inside] == 0.0).all() and starts_inside.any()


def _sphere_points(count: int) -> np.ndarray:
    """``count`` nearly even unit vectors (a Fibonacci sphere)."""
    i = np.arange(count) + 0.5
    z = 1.0 - 2.0 * i / count
    angle = np.pi * (1.0 + 5 ** 0.5) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(angle), r * np.sin(angle), z], axis=1)


@pytest.mark.parametrize("index", range(3))
def test_a_point_is_put_at_its_reach_outside_the_shape_as_near_as_any(index):
    """Against 60000 directions of the reach sphere: the projection is outside, at the reach, and no sampled
    point at the reach outside the shape is nearer the original point (within the sampling's spacing)."""
    name, shape = _shapes()[index]
    rng = np.random.RandomState(27 + index)
    directions = _sphere_points(60000)
    hit, checked = 0.05, 0
    for _ in range(150):
        head = rng.uniform(-0.6, 0.6, 3)
        reach = rng.uniform(0.2, 0.8)
        point = head + reach * directions[rng.randint(len(directions))]
        if shape.signed_distance(point[None], hit, step=0)[0][0] >= 0.0:
            continue
        candidates = head + reach * directions
        outside = shape.signed_distance(candidates, hit, step=0)[0] >= 0.0
        if not outside.any():
            continue
        moved = shape.project_out(point[None], head[None], np.array([reach]), hit, step=0)[0]
        assert np.linalg.norm(moved - head) == pytest.approx(reach, rel=1e-9), name
        assert shape.signed_distance(moved[None], hit, step=0)[0][0] > -1e-9, name
        best = np.linalg.norm(candidates[outside] - point, axis=1).min()
        spacing = reach * np.sqrt(4.0 * np.pi / len(directions))
        assert np.linalg.norm(moved - point) <= best + 1e-9, name  # the nearest, not just some point outside
        assert np.linalg.norm(moved - point) >= best - 2.0 * spacing, name
        checked += 1
    assert checked >= 10, name


def test_a_point_outside_stays_where_it_is():
    for name, shape in _shapes():
        point, head = np.array([[3.0, 3.0, 3.0]]), np.array([[3.0, 3.0, 2.5]])
        assert (shape.project_out(point, head, np.array([0.5]), 0.05, step=0) == point).all(), name


# --------------------------------------------------------------------------- a strand hit by a fast collider
STEPS = 120
DT = 1.0 / 60.0


def bat(speed: float, low=(-1.0, 0.0, -0.55), high=(1.0, 0.0, -0.55)) -> np.ndarray:
    """World matrices ``(STEPS, 1, 4, 4)`` of a bone moving to and fro between ``low`` and ``high`` at ``speed``
    m/s (a triangle wave)."""
    low, high = np.asarray(low), np.asarray(high)
    period = 2.0 * np.linalg.norm(high - low) / speed
    t = np.arange(STEPS) * DT + 0.3 * period
    u = 1.0 - 2.0 / period * np.abs((t % period) - period / 2.0)
    world = np.tile(np.eye(4), (STEPS, 1, 1, 1))
    world[:, 0, :3, 3] = low + u[:, None] * (high - low)
    return world


def _strand_and_bat(shape, swept: bool, speed: float = 12.0, world=None, gravity_dir=(0.0, 0.0, -1.0), hit=0.02):
    """A still 4-joint strand hanging from the origin (0.25 m bones, gravity), a collider ``shape`` on a bone
    that sweeps through it at ``speed`` m/s (a bat swung to and fro along x between -1 and 1 m, 0.55 m down),
    60 Hz steps, or on a bone with the world matrices ``world``. Returns the result and the collider's world
    matrices."""
    joints = 4
    rest = np.tile(np.eye(4), (1, joints, 1, 1))
    rest[0, 0, :3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0.0]]  # +Y -> world -Z
    rest[0, 1:, 1, 3] = 0.25  # each head at its parent's tail
    parent = np.tile(np.eye(4), (STEPS, 1, 1, 1))
    basis = np.tile(np.eye(4), (STEPS, 1, joints, 1, 1))
    length = np.full((1, joints), 0.25)
    one = np.ones((1, joints))
    if world is None:
        world = bat(speed)
    result = simulate(parent, rest, basis, length, 0.5 * one, 0.2 * one, 2.0 * one, hit * one, gravity_dir,
                      np.zeros((STEPS, 3)), DT, [shape], world, np.zeros(1, dtype=int), np.ones((1, 1), dtype=bool),
                      swept=swept)
    return result, world


def _through(result, world, shape, hit=0.02) -> tuple[float, float]:
    """How far the joints get inside the collider: the deepest a tail ends a step inside it, and the most any
    step's path goes deeper than sliding on its surface can (the path: each step's motion in the collider's own
    space, its previous and new world matrices undone, a straight line sub-sampled 400 times; a slide between
    two points of a ball's surface ``l`` apart cuts in at most ``r - sqrt(r^2 - l^2 / 4)``, a capsule's too, a
    plane's not at all)."""
    (fixed,) = placed([shape], np.tile(np.eye(4), (1, 1, 1, 1)))  # the shape in its bone's space
    radius = getattr(shape, "radius", None)
    tails = result.tail[:, 0]  # (S, N, 3)
    ends, through = 0.0, 0.0
    u = np.linspace(0.0, 1.0, 401)[:, None, None]
    for s in range(1, STEPS):
        before = (np.linalg.inv(world[s - 1, 0]) @ np.c_[tails[s - 1], np.ones(4)].T).T[:, :3]
        after = (np.linalg.inv(world[s, 0]) @ np.c_[tails[s], np.ones(4)].T).T[:, :3]
        path = before + u * (after - before)  # (401, N, 3)
        depth = -fixed.signed_distance(path.reshape(-1, 3), hit, step=0)[0].reshape(401, -1).min(axis=0)
        ends = max(ends, float(-fixed.signed_distance(after, hit, step=0)[0].min()))
        if radius is None:
            slide = np.zeros(len(depth))
        else:
            r, apart = radius + hit, np.linalg.norm(after - before, axis=1)
            slide = r - np.sqrt(np.maximum(r * r - apart * apart / 4.0, 0.0))
        through = max(through, float((depth - slide).max()))
    return ends, through


@pytest.mark.parametrize("shape, motion", [
    (Sphere(bone="bat", radius=0.12), bat(12.0)),
    (Sphere(bone="bat", radius=0.12), bat(12.0, (-1.0, 0.0, -1.05), (1.0, 0.0, -1.05))),
    (Capsule(bone="bat", offset=(0.0, -0.3, 0.0), tail=(0.0, 0.3, 0.0), radius=0.06),
     bat(12.0, (-1.0, 0.0, -0.95), (1.0, 0.0, -0.95))),
    (Plane(bone="floor", normal=(0.3, 0.0, 1.0)), bat(8.0, (0.0, 0.0, -1.3), (0.0, 0.0, -0.6))),  # a floor bouncing
], ids=["sphere between joints", "sphere at the tip", "capsule", "plane"])
def test_a_fast_collider_never_passes_through_a_swept_strand(shape, motion):
    """A bat at 12 m/s (0.2 m a step) through a hanging strand, a floor bouncing up into it at 8 m/s: the spec's
    discrete push leaves tails inside or lets the bat through; swept, no tail ends a step inside and no step's
    path cuts in deeper than sliding on the surface."""
    old, world = _strand_and_bat(shape, swept=False, world=motion)
    assert max(_through(old, world, shape)) > 0.02  # the discrete update lets it in, or through
    new, _ = _strand_and_bat(shape, swept=True, world=motion)
    ends, through = _through(new, world, shape)
    assert ends < 1e-6 and through < 1e-6, (ends, through)
    assert new.penetration[0] < 1e-6 and new.contacts[0, 0] > 5
    bones = np.diff(np.concatenate([np.zeros((STEPS, 1, 3)), new.tail[:, 0]], axis=1), axis=1)
    assert np.allclose(np.linalg.norm(bones, axis=-1), 0.25)  # rigid still


def test_swept_is_the_spec_where_nothing_is_left_inside_or_passed_through():
    """Gravity pulls the strand onto a still wall through its root: the spec's push puts each tail on the wall
    and its length keeps it there (every head is on the wall too), so nothing is left inside and nothing passes
    through: swept gives the spec's result bit for bit, contacts included."""
    wall = Plane(bone="wall", normal=(1.0, 0.0, 0.0))
    still = np.tile(np.eye(4), (STEPS, 1, 1, 1))
    old, _ = _strand_and_bat(wall, swept=False, world=still, gravity_dir=(-1.0, 0.0, -1.0), hit=0.0)
    assert old.contacts[0, 0] > STEPS / 2 and old.penetration[0] == 0.0
    new, _ = _strand_and_bat(wall, swept=True, world=still, gravity_dir=(-1.0, 0.0, -1.0), hit=0.0)
    assert (new.tail == old.tail).all() and (new.swing == old.swing).all()
    assert (new.contacts == old.contacts).all() and new.penetration[0] == 0.0


@pytest.mark.parametrize("index", range(2))
def test_a_head_at_a_round_shapes_centre_keeps_its_point_which_no_way_out_beats(index):
    """A bone whose head sits at a sphere's centre and whose reach is shorter than the radius is as deep pointing
    any way: the point is kept (a way out computed from the zero vector between head and centre put it onto the
    head: a zero-length bone, not a number downstream). At a capsule's end the balls further along still give a
    way: the point goes there, at its reach, finite."""
    _name, shape = _shapes()[index]
    centre = shape.centre[0] if index == 0 else shape.a[0]
    rng = np.random.RandomState(3)
    directions = rng.normal(size=(64, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    reach = np.full(64, 0.1)
    points = centre + reach[:, None] * directions
    head = np.tile(centre, (64, 1))
    out = shape.project_out(points, head, reach, 0.0, step=0)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(np.linalg.norm(out - head, axis=1), reach, rtol=1e-9)
    if index == 0:
        np.testing.assert_array_equal(out, points)
