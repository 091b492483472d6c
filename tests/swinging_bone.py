"""The scene the dynamics limits, pins and stretch are checked on (tests/unit): 1 m bones from the origin along +X
(their animated direction) under a still parent, gravity pulling them down (-Z), no collider; and its first joint
integrated by hand in its plane, with plain floats (no code shared with the pass). Pure numpy."""

from __future__ import annotations

import math

import numpy as np

from overlap_cli.passes.dynamics import SimResult, simulate

STEPS = 240
DT = 1.0 / 60.0
STIFFNESS, DRAG, GRAVITY = 0.5, 0.1, 6.0


def swing(joints: int = 1, **given) -> SimResult:
    """simulate() on the scene with ``joints`` bones; ``given``: its limit, pin and stretch arrays as it takes them
    (per joint ``(1, N)``; pin also per step ``(S, 1, N)``)."""
    rest = np.tile(np.eye(4), (1, joints, 1, 1))
    rest[0, 0, :3, :3] = [[0, 1, 0], [-1, 0, 0], [0, 0, 1.0]]  # bone +Y -> world +X
    rest[0, 1:, 1, 3] = 1.0
    parent = np.tile(np.eye(4), (STEPS, 1, 1, 1))
    basis = np.tile(np.eye(4), (STEPS, 1, joints, 1, 1))
    one = np.ones((1, joints))
    return simulate(parent, rest, basis, one, STIFFNESS * one, DRAG * one, GRAVITY * one, 0.0 * one, (0, 0, -1),
                    np.zeros((STEPS, 3)), DT, [], np.zeros((STEPS, 0, 4, 4)), np.zeros(0, dtype=int),
                    np.ones((1, 0), dtype=bool), **given)


def swing_by_hand(pins=None, angle_limit: float = math.pi, stretch: float = 0.0) -> np.ndarray:
    """The first joint's tails ``(S, 3)``: Verlet, then the length (rigid, or stretch's share of the change kept,
    within 1 .. 1 + stretch), the angle from +X clamped to the limit, then the step's pin (``pins (S,)``; None:
    0) scaling that angle and the lengthening by 1 - pin."""
    pins = np.zeros(STEPS) if pins is None else pins
    tail, prev = (1.0, 0.0), (1.0, 0.0)
    out = [tail]
    for pin in pins[1:]:
        x = tail[0] + (tail[0] - prev[0]) * (1 - DRAG) + STIFFNESS * DT
        z = tail[1] + (tail[1] - prev[1]) * (1 - DRAG) - GRAVITY * DT
        r = math.hypot(x, z)
        length = min(max(1.0 + stretch * (r - 1.0), 1.0), 1.0 + stretch)
        length = 1.0 + (1.0 - pin) * (length - 1.0)
        angle = max(-angle_limit, min(angle_limit, math.atan2(z, x))) * (1.0 - pin)
        prev, tail = tail, (length * math.cos(angle), length * math.sin(angle))
        out.append(tail)
    return np.array([(x, 0.0, z) for x, z in out])
