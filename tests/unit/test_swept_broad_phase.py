"""The swept collision's broad phase (``BroadPhase``, ``chain_extent``): the simulation gives the same tails,
swings and contacts bit for bit with it as without it (every collider swept at every step) on random shots —
chains moving and scaled, fast colliders of every shape grazing and crossing them — while it leaves
most of the work out; and the extent it bounds each joint by holds on the simulated tails."""

from __future__ import annotations

import numpy as np
import pytest

from overlap_cli.model import Capsule, Plane, Sphere
from overlap_cli.passes import dynamics
from overlap_cli.passes.dynamics import chain_extent, simulate
from overlap_cli.rotations import quat_to_matrix

STEPS, CHAINS, JOINTS = 60, 3, 4
DT = 1.0 / 60.0


def _motion(rng, count: int, speed: float, spin: float, scale: tuple[float, float] | None = None,
            hz: tuple[float, float] = (0.5, 3.0)) -> np.ndarray:
    """``count`` smooth random world matrices over the steps ``(STEPS, count, 4, 4)``: positions a sum of two
    sines at ``hz`` (``speed`` m/s at most, roughly), rotations about a random axis at up to ``spin`` rad/s, a uniform
    scale between ``scale`` (None: 1)."""
    t = np.arange(STEPS)[:, None] * DT
    out = np.tile(np.eye(4), (STEPS, count, 1, 1))
    for k in range(count):
        freq, phase = rng.uniform(*hz, (2, 3)), rng.uniform(0, 2 * np.pi, (2, 3))
        amp = speed / (2 * np.pi * freq) / 2.0
        centre = rng.uniform(-0.4, 0.4, 3)
        out[:, k, :3, 3] = centre + (amp[None] * np.sin(2 * np.pi * freq[None] * t[..., None] + phase[None])).sum(1)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(-spin, spin) * t[:, 0] + rng.uniform(0, 2 * np.pi)
        q = np.concatenate([np.cos(angle / 2)[:, None], np.sin(angle / 2)[:, None] * axis[None]], axis=1)
        size = 1.0 if scale is None else rng.uniform(*scale) * (1 + 0.1 * np.sin(3 * t[:, 0]))[:, None, None]
        out[:, k, :3, :3] = quat_to_matrix(q) * size
    return out


def _shot(seed: int):
    """A random shot: 3 chains of up to 4 joints (one shorter, padded) under moving parents, the last chain's
    bones scaled on their own axes, and 6 colliders (2 of each shape) flying through them."""
    rng = np.random.RandomState(seed)
    parent = _motion(rng, CHAINS, speed=3.0, spin=6.0, scale=(0.8, 1.3))
    rest = np.tile(np.eye(4), (CHAINS, JOINTS, 1, 1))
    rest[:, 0, :3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0.0]]  # hanging down
    length = rng.uniform(0.1, 0.3, (CHAINS, JOINTS))
    length[1, 3] = 0.0  # a shorter chain
    for i in range(1, JOINTS):
        rest[:, i, 1, 3] = length[:, i - 1]
        rest[:, i, :3, 3] += rng.uniform(-0.03, 0.03, (CHAINS, 3))  # heads off their parents' tails
    basis = np.tile(np.eye(4), (STEPS, CHAINS, JOINTS, 1, 1))
    basis[:, 2, :, :3, :3] = np.diag([1.2, 0.9, 1.1])  # the scaled-chain path
    basis[:, :, :, :3, 3] = 0.01 * np.sin(np.arange(STEPS))[:, None, None, None]  # animated locations
    shapes = [Sphere(bone="a", offset=(0.05, 0.0, 0.0), radius=0.15), Sphere(bone="b", radius=0.08),
              Capsule(bone="c", offset=(-0.2, 0.0, 0.0), tail=(0.2, 0.05, 0.0), radius=0.06),
              Capsule(bone="d", offset=(0.0, -0.1, 0.0), tail=(0.0, 0.1, 0.1), radius=0.04),
              Plane(bone="e", offset=(0.0, 0.0, -0.9), normal=(0.1, 0.0, 1.0)),
              Plane(bone="f", offset=(0.8, 0.0, 0.0), normal=(-1.0, 0.2, 0.0))]
    world = _motion(rng, len(shapes), speed=12.0, spin=20.0, scale=(0.9, 1.1), hz=(2.0, 4.0))
    world[:, :4, 2, 3] -= 0.4  # the balls and capsules fly through the strands' middles
    world[:, 4:, :3, 3] *= 0.3  # the planes move less and keep their side
    one = np.ones((CHAINS, JOINTS))
    stretch = np.zeros((CHAINS, JOINTS))  # (a stretch turns the broad phase off: the last test)
    params = dict(stiffness=0.6 * one, drag=0.2 * one, gravity=3.0 * one, hit_radius=rng.uniform(0.0, 0.03, (CHAINS, JOINTS)))
    return (parent, rest, basis, length, params, shapes, world), dict(stretch=stretch)


def _run(shot, options, broad_phase: bool, state=None):
    (parent, rest, basis, length, params, shapes, world) = shot
    return simulate(parent, rest, basis, length, params["stiffness"], params["drag"], params["gravity"],
                    params["hit_radius"], (0.0, 0.0, -1.0), np.zeros((STEPS, 3)), DT, shapes, world,
                    np.array([0, 0, 1, 1, 2, 2]), np.ones((CHAINS, 3), dtype=bool), state, swept=True,
                    broad_phase=broad_phase, **options)


@pytest.mark.parametrize("seed", range(3))
def test_the_broad_phase_changes_no_bit_of_the_swept_result(seed, monkeypatch):
    shot, options = _shot(seed)
    calls = {"swept": 0, "culled": 0}
    sweep = dynamics._sweep

    def counting(geometry, *rest):
        calls["swept"] += 1
        calls["culled"] += len(geometry) < len(shot[5])
        return sweep(geometry, *rest)

    monkeypatch.setattr(dynamics, "_sweep", counting)
    every = _run(shot, options, broad_phase=False)
    assert calls["swept"] == STEPS * JOINTS
    calls.update(swept=0, culled=0)
    culled = _run(shot, options, broad_phase=True)
    for field in ("swing", "tail", "contacts", "penetration"):
        assert np.array_equal(getattr(every, field), getattr(culled, field)), field
    assert every.contacts.sum() > 20 and (every.contacts.sum(axis=0) > 0).sum() >= 2  # hit, by two shapes or more
    assert calls["swept"] < 0.8 * STEPS * JOINTS and calls["culled"] > 0  # and much of the sweeping is left out
    if seed == 0:  # from a given state (a loop's)
        again = _run(shot, options, broad_phase=True, state=every.state)
        assert np.array_equal(again.tail, _run(shot, options, broad_phase=False, state=every.state).tail)


def test_a_broad_phase_too_tight_is_caught(monkeypatch):
    """The comparison above can fail: with each joint's extent taken half as far, or no room left for rounding,
    joints that touch a collider are left out and the tails differ."""
    shot, options = _shot(0)
    every = _run(shot, options, broad_phase=False)
    extent = dynamics.chain_extent
    monkeypatch.setattr(dynamics, "chain_extent", lambda *args: extent(*args) * 0.5)
    assert not np.array_equal(every.tail, _run(shot, options, broad_phase=True).tail)
    monkeypatch.setattr(dynamics, "chain_extent", extent)
    monkeypatch.setattr(dynamics, "BROAD_MARGIN", -1e-3)
    assert not np.array_equal(every.tail, _run(shot, options, broad_phase=True).tail)


def test_the_extent_bounds_every_joint_from_its_root_head():
    """``chain_extent`` against the simulated tails: each tail's distance from its chain's root head is at most
    its extent at every step, the reach taken as ``simulate`` does (its world length at step 0 times
    ``1 + stretch``, here 0), and the bound is not loose by orders (within 3x where a tail comes nearest it)."""
    shot, options = _shot(1)
    parent, rest, basis, length, params, shapes, world = shot
    result = _run(shot, options, broad_phase=True)
    moving, scale_m = dynamics._split_basis(basis)
    rigid = rest[None] @ moving
    scale = np.stack([scale_m[..., 0, 0], scale_m[..., 1, 1], scale_m[..., 2, 2]], axis=-1)
    real = length > 0
    frame = parent[0, :, :3, :3]  # joint i's world frame at step 0 (swings none: the animated pose)
    reach = np.zeros(length.shape)
    for i in range(JOINTS):
        f_r = frame @ rigid[0, :, i, :3, :3]
        reach[:, i] = np.linalg.norm(f_r[:, :, 1], axis=-1) * scale[0, :, i, 1] * length[:, i]
        frame = f_r * scale[0, :, i, None, :]
    reach *= 1.0 + options["stretch"]
    extent = chain_extent(parent[..., :3, :3], rigid[..., :3, :3], rigid[..., :3, 3:], scale, reach)
    root = (parent[..., :3, :3] @ rigid[:, :, 0, :3, 3:])[..., 0] + parent[..., :3, 3]
    apart = np.linalg.norm(result.tail - root[:, :, None], axis=-1)
    assert (apart[:, real] <= extent[:, real] * (1 + 1e-12)).all()
    assert (apart[:, real] / extent[:, real]).max() > 1.0 / 3.0


def test_a_stretch_sweeps_every_collider_at_every_step(monkeypatch):
    """A stretch scales the frames below it by factors the extent does not bound: no broad phase then."""
    shot, options = _shot(0)
    options["stretch"][2] = 0.3
    calls = []
    sweep = dynamics._sweep
    monkeypatch.setattr(dynamics, "_sweep", lambda geometry, *rest: calls.append(len(geometry)) or sweep(geometry, *rest))
    result = _run(shot, options, broad_phase=True)
    assert calls == [len(shot[5])] * (STEPS * JOINTS) and result.near is None
