"""A batch holds SIGINT/SIGTERM while its main thread waits on the worker pool (real signals, this process)."""

import signal
import threading

import pytest

from overlap_cli.batch import _DeferredSignals


class Stop(Exception):
    pass


def _raise(signum, _frame):
    raise Stop(signal.Signals(signum).name)


@pytest.fixture
def raising_handlers():
    previous = {s: signal.signal(s, _raise) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, handler in previous.items():
        signal.signal(s, handler)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_is_held_then_raised_by_the_handler_there_was(raising_handlers, signum):
    held = _DeferredSignals()
    signal.raise_signal(signum)  # what would have raised inside Queue.get
    signal.raise_signal(signal.SIGINT)
    assert held.pending == [signum, signal.SIGINT]
    held.restore()
    assert signal.getsignal(signum) is _raise
    with pytest.raises(Stop, match=signal.Signals(signum).name):
        held.deliver()


def test_nothing_is_held_outside_the_main_thread(raising_handlers):
    made = []
    thread = threading.Thread(target=lambda: made.append(_DeferredSignals()))
    thread.start()
    thread.join()
    assert made[0].previous == {} and signal.getsignal(signal.SIGINT) is _raise
    made[0].restore()
    made[0].deliver()  # nothing pending: no-op
