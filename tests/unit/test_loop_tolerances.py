"""Where a loop starts being a loop: the msd chain window's shortest loop, the offset pass's seam tolerance, and
the dynamics warm-up's stopping rule."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from unit_scenes import euler_curve

from overlap_cli.passes.dynamics import simulate_loop
from overlap_cli.passes.msd import chain_window
from overlap_cli.passes.offset import is_seamless


def test_the_shortest_loop_the_msd_window_takes_is_two_frames():
    """A loop over whole frames at least 2 apart is simulated over itself; 1 frame apart is not a loop to simulate."""
    two = euler_curve("a", times=(1.0, 3.0), values=(0.3, 0.3), cyclic=True)
    assert chain_window([two], (1, 100)) == (1, 3, True, None)
    one = euler_curve("a", times=(1.0, 2.0), values=(0.3, 0.3), cyclic=True)
    start, end, loops, why = chain_window([one], (1, 100))
    assert (start, end, loops) == (1, 100, False) and "at least 2 apart" in why


def test_a_loop_is_seamless_within_a_millionth_of_a_channel_unit():
    def loop(last):
        return euler_curve("a", times=(1.0, 25.0), values=(0.3, last), cyclic=True)

    assert is_seamless(loop(0.3)) and is_seamless(loop(0.3 + 5e-7)) and is_seamless(loop(0.3 - 5e-7))
    assert not is_seamless(loop(0.3 + 2e-6)) and not is_seamless(loop(0.3 - 2e-6))
    assert not is_seamless(euler_curve("a", times=(1.0,), values=(0.3,)))  # one key: no loop


def halving(prev_scale: float = 1.0):
    """A fake loop simulation whose start state halves each cycle: 1, 0.5, 0.25, ... (exact in binary)."""
    calls = []

    def run(state):
        tail = 1.0 if state is None else state[0][0] / 2.0
        calls.append(tail)
        return SimpleNamespace(state=(np.array([tail]), np.array([tail * prev_scale])))

    return run, calls


def test_the_warm_up_stops_when_the_start_state_moves_by_at_most_the_tolerance():
    run, calls = halving()
    result, cycles, change = simulate_loop(run, cycles=50, tolerance=0.25)
    # cycle 2 moves the start by 0.5, cycle 3 by 0.25: within the tolerance, so 3 cycles
    assert (cycles, change) == (3, 0.25) and calls == [1.0, 0.5, 0.25] and result.state[0][0] == 0.25


def test_the_warm_up_watches_the_previous_tail_too_and_stops_at_its_cycle_limit():
    run, _ = halving(prev_scale=4.0)  # prev_tail moves 4x as much as tail
    _, cycles, change = simulate_loop(run, cycles=50, tolerance=0.25)
    assert (cycles, change) == (5, 0.25)  # prev moves 2, 1, 0.5, 0.25 in cycles 2..5
    run, _ = halving()
    _, cycles, change = simulate_loop(run, cycles=4, tolerance=0.0)
    assert (cycles, change) == (4, 0.125)
