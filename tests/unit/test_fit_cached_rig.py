"""``overlap fit`` of a world-space pass without Blender: ``fit.CachedRig`` gives back the answers of one run
(copies), refuses a question that run did not ask, and checks that adaptive evaluation's sub-frames are the same;
a pair parameter ([root, tip]) is fitted as its two numbers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from overlap_cli import fit
from overlap_cli.config import PassSpec
from overlap_cli.passes import PASSES


@dataclasses.dataclass
class Samples:
    world: np.ndarray
    frames: np.ndarray


class CountingRig:
    """A rig answering from arrays, counting what it is asked."""

    metres_per_unit = 1.0

    def __init__(self):
        self.asked = []

    def evaluate(self, frames, world_bones, chain_bones, still=frozenset(), more=None):
        self.asked.append(list(frames))
        out = Samples(np.asarray(frames, dtype=np.float64)[:, None] * 2.0, np.asarray(frames, dtype=np.float64))
        extra = more(out) if more is not None else ()
        if len(extra):
            out = Samples(np.concatenate([out.world, np.asarray(extra)[:, None] * 2.0]),
                          np.concatenate([out.frames, extra]))
        return out

    def rotation_value(self, bone):
        return (1.0, 0.0, 0.0, 0.0)


def test_answers_are_kept_copied_and_a_new_question_is_refused():
    rig = CountingRig()
    cached = fit.CachedRig(rig)
    first = cached.evaluate(np.array([1.0, 2.0, 3.0]), ["body"], ["tail"])
    cached.freeze()
    first.world[:] = -1.0  # the pass changes what it gets: the next run gets the answer as Blender gave it
    again = cached.evaluate(np.array([1.0, 2.0, 3.0]), ["body"], ["tail"])
    assert np.array_equal(again.world[:, 0], [2.0, 4.0, 6.0]) and rig.asked == [[1.0, 2.0, 3.0]]
    with pytest.raises(RuntimeError, match="which the first run did not ask"):
        cached.evaluate(np.array([1.0, 2.0, 4.0]), ["body"], ["tail"])
    with pytest.raises(RuntimeError, match="which the first run did not ask"):
        cached.rotation_value("tail")  # not asked before the freeze
    with pytest.raises(AttributeError, match="does not keep 'warnings'"):
        _ = cached.warnings


def test_adaptive_sub_frames_are_asked_again_and_must_be_the_same():
    rig = CountingRig()
    cached = fit.CachedRig(rig)
    seen = []

    def refine(samples):  # as dynamics' adaptive evaluation: the pass learns from the whole frames
        seen.append(samples.frames.copy())
        return np.array([1.5])

    got = cached.evaluate(np.array([1.0, 2.0]), [], ["tail"], more=refine)
    cached.freeze()
    again = cached.evaluate(np.array([1.0, 2.0]), [], ["tail"], more=refine)
    assert np.array_equal(got.frames, again.frames) and np.array_equal(again.frames, [1.0, 2.0, 1.5])
    assert len(seen) == 2 and all(np.array_equal(s, [1.0, 2.0]) for s in seen) and len(rig.asked) == 1
    with pytest.raises(RuntimeError, match="other sub-frames"):
        cached.evaluate(np.array([1.0, 2.0]), [], ["tail"], more=lambda s: np.array([1.25]))


def test_a_pair_is_two_numbers_and_a_number_one():
    info = PASSES["dynamics"]
    pipeline = (PassSpec(0, "dynamics", info.params(stiffness=(0.8, 0.3), drag=0.2), ("tail",), info.channels,
                         where="pipeline[0]"),)
    free = fit.free_parameters(pipeline, ["stiffness", "drag"])
    assert [f.label for f in free] == ["dynamics.stiffness[0]", "dynamics.stiffness[1]", "dynamics.drag"]
    assert fit.start_values(pipeline, free) == [0.8, 0.3, 0.2]
    changed = fit.with_values(pipeline, free, [0.5, 0.1, 0.4])[0].params
    assert changed.stiffness == (0.5, 0.1) and changed.drag == 0.4
    assert fit.problem(pipeline, free, [0.5, -0.1, 0.4]) == "dynamics.stiffness[1] must be between 0 and 1000 (got -0.1)"
    defaults = fit.free_parameters(pipeline, None)
    assert [f.label for f in defaults] == ["dynamics.stiffness[0]", "dynamics.stiffness[1]", "dynamics.drag",
                                           "dynamics.gravity", "dynamics.hit_radius"]
