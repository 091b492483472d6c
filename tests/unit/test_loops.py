"""Looping channels (``Curve.cyclic``): offset wraps around the loop, msd starts in the periodic steady state."""

import json

import numpy as np
import pytest
from unit_scenes import PAPER_MSD, euler_curve, evaluate, keys_equal, smooth

from overlap_cli.config import PassSpec
from overlap_cli.curves import HANDLE_ALIGNED, INTERP_CONSTANT, INTERP_LINEAR, Curve, new_keys, split_segment
from overlap_cli.metrics import seam_error
from overlap_cli.passes.msd import MsdParams, chain_window, simulate, spring_chain
from overlap_cli.passes.offset import OffsetParams, shift_curve, shift_cyclic_curve
from overlap_cli.passes.solvers import per_frame_step, run
from overlap_cli.pipeline import run_pipeline

# A walk-cycle-like loop: 24 frames (1..25), a swing with an uneven rhythm; first key == last key.
WALK_TIMES = [1.0, 7.0, 13.0, 19.0, 25.0]
WALK_VALUES = [0.3, 0.5, -0.2, -0.5, 0.3]
PERIOD = 24.0


def loop_curve(times=WALK_TIMES, values=WALK_VALUES, slopes=(0.02, 0.0, -0.1, 0.0, 0.02), bone="b"):
    """A loop with explicit (ALIGNED) handles whose ends mirror each other, as Blender makes them under a Cycles modifier."""
    times, values, slopes = (np.asarray(x, dtype=float) for x in (times, values, slopes))
    keys = new_keys(times, values)
    seg = np.diff(times)
    before, after = np.r_[seg[-1], seg], np.r_[seg, seg[0]]
    keys["handle_left"] = np.column_stack([times - before / 3, values - slopes * before / 3])
    keys["handle_right"] = np.column_stack([times + after / 3, values + slopes * after / 3])
    keys["handle_left_type"] = np.full(len(times), HANDLE_ALIGNED, dtype=np.int32)  # new arrays: defaults are shared
    keys["handle_right_type"] = keys["handle_left_type"].copy()
    return Curve(f'pose.bones["{bone}"].rotation_euler', 0, bone, "rotation_euler", keys, cyclic=True)


def played(curve, frames):
    """What Blender plays with a Cycles modifier: the first-to-last-key span repeated."""
    t0, t1 = curve.times[0], curve.times[-1]
    return evaluate(curve.keys, t0 + (np.asarray(frames) - t0) % (t1 - t0))


FRAMES = np.linspace(1.0, 25.0, 2401)


@pytest.mark.parametrize("delay", [2.5, 6.0, 11.75, 30.25, -3.7])
def test_offset_wraps_around_the_loop_and_keeps_it_seamless(delay):
    original = loop_curve()
    out = shift_cyclic_curve(original, delay)
    assert np.abs(played(out, FRAMES) - played(original, FRAMES - delay)).max() < 1e-12  # the same loop, later
    assert (out.times[0], out.times[-1]) == (1.0, 25.0)  # same period, same frames
    assert out.values[0] == out.values[-1]  # first == last key
    np.testing.assert_allclose(out.keys["handle_left"][-1] - out.keys["handle_left"][0], [PERIOD, 0.0], atol=1e-12)
    np.testing.assert_allclose(out.keys["handle_right"][-1] - out.keys["handle_right"][0], [PERIOD, 0.0], atol=1e-12)
    on_boundary = (delay % PERIOD) % 6.0 == 0.0
    assert out.key_count == original.key_count + (0 if on_boundary else 1)
    assert np.all(np.diff(out.times) > 0)


def test_offset_by_whole_periods_changes_nothing():
    original = loop_curve()
    assert shift_cyclic_curve(original, 48.0) is original


def test_offset_wraps_only_cyclic_curves():
    loop, plain = loop_curve(bone="b"), euler_curve("b", index=1, times=(1, 25), values=(0.0, 1.0))
    spec = PassSpec(0, "offset", OffsetParams(3.0), ("c",), ("rotation_euler",))
    curves = {c.channel_id: c for c in (loop_curve(bone="a"), loop, plain)}
    state, (result,) = run_pipeline(curves, {"c": ["a", "b"]}, (spec,), (1, 25), lambda *a: None)
    assert result.chains["c"]["delay_frames"] == {"a": 0.0, "b": 3.0}
    loop_out = state[loop.channel_id]
    assert (loop_out.times[0], loop_out.times[-1]) == (1.0, 25.0)  # wrapped around the loop
    assert keys_equal(state[plain.channel_id], shift_curve(plain, 3.0))  # shifted plainly


def test_a_loop_whose_ends_differ_is_shifted_plainly_with_a_warning():
    broken = loop_curve(values=[0.3, 0.5, -0.2, -0.5, 0.1])
    assert keys_equal(shift_cyclic_curve(broken, 2.0), shift_curve(broken, 2.0))
    spec = PassSpec(0, "offset", OffsetParams(2.0), ("c",), ("rotation_euler",))
    curves = {c.channel_id: c for c in (broken, loop_curve(bone="c"))}
    _, (result,) = run_pipeline(curves, {"c": ["c", "b"]}, (spec,), (1, 25), lambda *a: None)
    assert [w for w in result.warnings if "shifted without wrapping" in w] == [
        "pipeline[0] (offset): chain 'c': looping channels whose first and last keys differ were shifted without "
        'wrapping: pose.bones["b"].rotation_euler[0]']


@pytest.mark.parametrize("interp", [INTERP_LINEAR, INTERP_CONSTANT, None])
def test_split_segment_keeps_the_shape(interp):
    curve = loop_curve()
    keys = {n: a.copy() for n, a in curve.keys.items()}
    if interp is not None:
        keys["interpolation"][:] = interp
    split = split_segment(keys, 1, 9.3)
    assert len(split["co"]) == 6 and split["co"][2, 0] == 9.3
    assert np.abs(evaluate(split, FRAMES) - evaluate(keys, FRAMES)).max() < 1e-12


# --------------------------------------------------------------------------- msd on loops
def walk_target(count=25):
    """The walk loop sampled at frames 1..25 (smooth, flat at the keys)."""
    return smooth(WALK_TIMES, WALK_VALUES, np.arange(1.0, 1.0 + count))[None]


@pytest.mark.parametrize("solver", ["per_frame", "time"])
@pytest.mark.parametrize("preset", sorted(PAPER_MSD))
def test_msd_loop_starts_in_its_periodic_steady_state(preset, solver):
    params = MsdParams(**PAPER_MSD[preset], solver=solver).resolved()
    target = walk_target()
    (out,), stats, _ = spring_chain([loop_curve()], target, 1, params, 24.0, cyclic=True)
    # seamless: no jump in value or velocity where the loop wraps (the simulation's own velocity)
    assert stats["seam_error"]["value"] <= 1e-4 and stats["seam_error"]["velocity_per_frame"] <= 1e-4
    assert out.values[0] == out.values[-1] and (out.times[0], out.times[-1]) == (1.0, 25.0)
    # and it is the motion the loop settles into: run 60 loops from the paper's start, keep the 59th
    # (the last one's final frame sees the end of the run, not the next loop)
    many = np.concatenate([target[:, :-1]] * 60 + [target[:, :1]], axis=1)
    if solver == "per_frame":
        settled = simulate(many, params.k, params.m, params.d)[:, -49:-24]
    else:
        settled = spring_chain([euler_curve("b")], many, 1, params, 24.0)[0][0].values[None, -49:-24]
    assert np.abs(out.values - settled[0]).max() < 1e-9


def test_seam_error_tells_a_seam_from_none():
    k, m, d = (PAPER_MSD["hair"][x] for x in "kmd")
    target = walk_target()
    a, b = per_frame_step(k, m, d)
    states = run(a, b, target[:, 1:, None], np.column_stack([target[:, 0], [0.0]]))  # the paper's start: p0 = x0, v0 = 0
    value_jump, velocity_jump = seam_error(states[..., 0], states[..., 1])
    assert value_jump[0] > 1e-2 or velocity_jump[0] > 1e-2  # a visible hitch at the wrap
    _, stats, _ = spring_chain([loop_curve()], target, 1, MsdParams(k, m, d), 24.0, cyclic=True)
    assert max(stats["seam_error"].values()) < 1e-12
    # estimated velocities (values only) still see the hitch, and are small on the smooth target itself
    assert max(seam_error(states[0, :, 0])) > 1e-2
    assert max(seam_error(np.sin(np.linspace(0, 2 * np.pi, 25)))) < 2e-3


def test_chain_window():
    loops = [loop_curve(bone="a"), loop_curve(bone="b")]
    assert chain_window(loops, (1, 100)) == (1, 25, True, None)
    assert chain_window([euler_curve("a")], (1, 100)) == (1, 100, False, None)
    mixed = chain_window([loops[0], euler_curve("b")], (1, 100))
    assert mixed[:3] == (1, 100, False) and "do not loop" in mixed[3]
    odd = loop_curve(times=[1.0, 7.0, 13.0, 19.0, 24.5])
    assert chain_window([odd], (1, 100))[:3] == (1, 100, False) and "not whole frames" in chain_window([odd], (1, 100))[3]


def test_pipeline_simulates_a_looping_chain_over_its_loop_and_reports_the_seam():
    curves = {"a": loop_curve(bone="a"), "b": loop_curve(bone="b")}
    windows = []

    def sample(cs, start, end):
        windows.append((start, end))
        return np.repeat(walk_target(end - start + 1), len(cs), axis=0)

    spec = PassSpec(0, "msd", MsdParams(**PAPER_MSD["hair"], mode="cascade"), ("legs",), ("rotation_euler",))
    state, (result,) = run_pipeline(curves, {"legs": ["a", "b"]}, (spec,), (1, 250), sample)
    assert windows == [(1, 25)]  # the loop, not the frame range
    stats = result.chains["legs"]
    assert stats["cyclic"] is True and stats["frames"] == [1, 25]
    assert stats["seam_error"]["value"] < 1e-4 and stats["keys_after"] == 2 * 25
    json.dumps(result.chains)  # plain numbers, ready for the report
