"""Which curves the time solver follows exactly (``exact.supported``): only those it evaluates as Blender plays
them. Its values hold the first and last key's value outside the keys, so a curve extrapolated LINEAR is not
one of them (it goes on sloping past its last key)."""

from __future__ import annotations

import numpy as np

from overlap_cli.curves import INTERP_LINEAR, Curve, new_keys
from overlap_cli.passes import exact


def linear_ramp(extrapolation: str) -> Curve:
    keys = new_keys([0.0, 10.0], [0.0, 1.0])
    keys["interpolation"] = np.full(2, INTERP_LINEAR, dtype=np.int32)
    return Curve('pose.bones["b"].rotation_euler', 0, "b", "rotation_euler", keys, extrapolation=extrapolation)


def test_a_constant_extrapolated_curve_is_followed_and_holds_its_last_value():
    curve = linear_ramp("CONSTANT")
    assert exact.supported(curve)
    assert exact.value_at(curve, 5.0) == 0.5 and exact.value_at(curve, 14.0) == 1.0 and exact.value_at(curve, -3.0) == 0.0


def test_a_linear_extrapolated_curve_is_left_to_the_sampled_hermite():
    curve = linear_ramp("LINEAR")
    assert not exact.supported(curve)
    # even where its samples inside the keys agree with the exact values
    assert not exact.follows(curve, 0, np.linspace(0.0, 1.0, 11))
    assert exact.follows(linear_ramp("CONSTANT"), 0, np.linspace(0.0, 1.0, 11))
