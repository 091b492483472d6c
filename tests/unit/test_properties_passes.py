"""Property tests (hypothesis) on the pure passes over random curves."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from overlap_cli.curves import KEY_FIELDS, Curve, new_keys
from overlap_cli.passes.msd import simulate, stability_problem
from overlap_cli.passes.offset import shift_curve
from overlap_cli.passes.overshoot import OvershootParams, overshoot_curve

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@st.composite
def curves(draw, min_keys=1, max_keys=12):
    count = draw(st.integers(min_keys, max_keys))
    gaps = draw(st.lists(st.floats(0.25, 40.0), min_size=count, max_size=count))
    times = np.cumsum(gaps) + draw(st.floats(-100, 100))
    values = draw(st.lists(finite, min_size=count, max_size=count))
    keys = new_keys(times, values)
    keys["interpolation"] = np.array(draw(st.lists(st.integers(0, 12), min_size=count, max_size=count)), dtype=np.int32)
    keys["handle_left_type"] = np.array(draw(st.lists(st.integers(0, 4), min_size=count, max_size=count)), dtype=np.int32)
    keys["handle_right_type"] = keys["handle_left_type"].copy()
    keys["handle_left"][:, 0] -= draw(st.floats(0, 5))
    keys["handle_right"][:, 0] += draw(st.floats(0, 5))
    return Curve('pose.bones["b"].rotation_euler', 0, "b", "rotation_euler", keys)


@given(curves(), st.floats(-50, 50, allow_nan=False))
def test_offset_then_inverse_is_identity(curve, delay):
    back = shift_curve(shift_curve(curve, delay), -delay)
    for name in KEY_FIELDS:
        assert np.allclose(back.keys[name], curve.keys[name], rtol=0, atol=1e-9)
    assert back.key_count == curve.key_count


@given(curves(min_keys=2), st.floats(0.01, 1.0), st.floats(0.5, 10), st.floats(0, 1))
def test_overshoot_keys_never_cross_the_next_key(curve, strength, frames, decay):
    out, stats = overshoot_curve(curve, OvershootParams(strength, frames, decay))
    assert out.key_count == curve.key_count + stats.keys_added
    assert stats.keys_added == 2 * (stats.transitions - len(stats.skipped))
    original = curve.times
    inserted = out.times[~np.isin(out.times, original)] if stats.keys_added else np.array([])
    for t in inserted:  # each inserted key lies strictly inside the gap after its arrival key
        after = original[original > t]
        before = original[original < t]
        assert before.size and (not after.size or t < after[0])
    assert np.all(np.diff(out.times) >= 0)


@st.composite
def stable_params(draw):
    d = draw(st.floats(1e-3, 1.999))
    kappa = draw(st.floats(1e-4, 1.0)) * (4 - 2 * d) * 0.999
    m = draw(st.floats(0.1, 10))
    return kappa * m, m, d


@given(stable_params(), st.floats(-1e3, 1e3), st.integers(2, 300))
def test_msd_of_a_constant_is_that_constant(params, value, frames):
    k, m, d = params
    assert stability_problem(k, m, d) is None
    out = simulate(np.full((1, frames), value), k, m, d)
    assert np.allclose(out, value, rtol=1e-12, atol=1e-9)


@settings(max_examples=200)
@given(stable_params(), st.lists(finite, min_size=2, max_size=400))
def test_msd_never_produces_nan_inside_the_stability_region(params, targets):
    out = simulate(np.array([targets]), *params)
    assert np.isfinite(out).all()
