"""The dynamics pass's clock, wind and axis-angle output, against hand computations (SPEC pass 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from overlap_cli.model import Wind
from overlap_cli.passes.dynamics import rotation_values, step_frames, wind_force


@pytest.mark.parametrize("start, end, fps", [(0, 10, 24.0), (3, 17, 25.0), (0, 100, 24.0), (1, 49, 30.0)])
def test_with_step_hz_the_frame_rate_the_steps_are_the_whole_frames(start, end, fps):
    """SPEC: with step_hz = fps, frame f is the state after f - first updates of dt = 1/fps: exactly one step per
    frame, none past the last (10/24 / (1/24) is 10.000000000000002 in floating point: still 10 steps)."""
    frames, dt = step_frames(start, end, fps, fps, cyclic=False)
    assert dt == 1.0 / fps
    assert len(frames) == end - start + 1
    assert np.allclose(frames, np.arange(start, end + 1), rtol=0, atol=1e-9)


@pytest.mark.parametrize("start, end, fps, step_hz, steps", [
    (0, 1, 24.0, 60.0, 3),  # 2.5 steps' worth: 3 steps, the last one past frame 1
    (0, 10, 24.0, 48.0, 20),  # 20 exactly (20.000000000000004 in floating point)
    (0, 10, 24.0, 50.0, 21),  # 20.83
    (5, 6, 24.0, 30.0, 2),  # 1.25
])
def test_the_steps_are_the_fewest_that_reach_the_last_frame(start, end, fps, step_hz, steps):
    frames, dt = step_frames(start, end, fps, step_hz, cyclic=False)
    assert len(frames) == steps + 1 and dt == 1.0 / step_hz
    assert np.allclose(frames, start + np.arange(steps + 1) * fps / step_hz)
    assert frames[-1] >= end - 1e-9 and frames[-2] < end - 1e-9


def test_steady_wind_is_its_strength_along_its_unit_direction():
    t = np.linspace(0.0, 3.0, 50)
    force = wind_force(Wind(dir=(0.0, 3.0, 4.0), strength=2.0), t)
    assert np.allclose(force, [0.0, 1.2, 1.6], rtol=0, atol=1e-15)


def test_gusts_are_a_fraction_of_the_strength():
    """turbulence is a fraction of the strength: the gusts scale with strength x turbulence, for one seed."""
    t = np.linspace(0.0, 5.0, 300)
    direction = np.array([0.6, 0.0, 0.8])

    def gusts(strength, turbulence):
        return wind_force(Wind(dir=tuple(direction), strength=strength, turbulence=turbulence, seed=3), t) - (
            strength * direction)

    unit = gusts(1.0, 1.0)
    assert np.abs(unit).max() > 0.1
    for strength, turbulence in [(2.0, 0.5), (4.0, 0.5), (0.5, 3.0), (10.0, 0.1)]:
        assert np.allclose(gusts(strength, turbulence), strength * turbulence * unit, rtol=1e-12, atol=1e-12)


def rotation_about_z(angle: float) -> np.ndarray:
    return np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


@pytest.mark.parametrize("turns", [-2, -1, 0, 1, 2])
@pytest.mark.parametrize("base, delta", [(0.3, 0.05), (3.0, 0.2), (6.0, 0.1), (-2.9, -0.3)])
def test_an_axis_angle_channel_keeps_the_turn_of_its_animation(turns, base, delta):
    """The written angle is the one of the rotation's equivalents (angle + 2 pi k, or the flipped axis) nearest the
    animated angle: an animation wound past a whole turn stays wound, a small change stays small."""
    animated_angle = base + 2.0 * math.pi * turns
    animated = np.array([[animated_angle, 0.0, 0.0, 1.0]])
    q = rotation_about_z(base + delta)[None]  # the simulated rotation: a little further about +Z
    values = rotation_values("AXIS_ANGLE", q, animated)
    assert values[0, 0] == pytest.approx(animated_angle + delta, abs=1e-9)
    assert np.allclose(values[0, 1:], [0.0, 0.0, 1.0], atol=1e-9)


# --------------------------------------------------------------------------- lengths in metres
class StillRig:
    """``ctx.rig`` for a two-bone chain lying along +X under an armature that never moves, modelled in units of
    ``metres_per_unit`` m (Scene > Units > Unit Scale): each bone is 0.5 m long."""

    def __init__(self, metres_per_unit: float):
        self.metres_per_unit = metres_per_unit
        self.size = 0.5 / metres_per_unit  # a bone's length in the rig's units

    def chain_rest(self, bones, where):
        from overlap_cli.model import ChainRest

        rest = np.tile(np.eye(4), (2, 1, 1))
        rest[0, :3, :3] = [[0, 1, 0], [-1, 0, 0], [0, 0, 1.0]]  # bone +Y -> world +X
        rest[1, 1, 3] = self.size  # the second bone starts at the first one's tail
        return ChainRest(None, rest, np.full(2, self.size), ("QUATERNION", "QUATERNION"))

    def check_bones(self, names, where):
        pass

    def rotation_value(self, bone):
        return (1.0, 0.0, 0.0, 0.0)

    def evaluate(self, frames, world_bones, chain_bones, still=frozenset(), more=None):
        from types import SimpleNamespace

        count = len(frames)
        samples = SimpleNamespace(world=np.tile(np.eye(4), (count, len(world_bones), 1, 1)),
                                  basis=np.tile(np.eye(4), (count, len(chain_bones), 1, 1)),
                                  obj=np.tile(np.eye(4), (count, 1, 1)))
        assert more is None or len(more(samples)) == 0  # a still rig: no step to evaluate besides the frames
        return samples


def run_dynamics(metres_per_unit: float, cyclic: bool):
    from types import SimpleNamespace

    from overlap_cli.passes.dynamics import DynamicsParams, run_pass

    params = DynamicsParams(stiffness=0.5, drag=0.2, gravity=2.0,
                            wind=Wind(dir=(0.0, 1.0, 0.0), strength=1.5, turbulence=0.5, seed=2), cyclic=cyclic)
    ctx = SimpleNamespace(rig=StillRig(metres_per_unit), frame_range=(1, 25), cyclic=False, fps=24.0,
                          chains={"tail": ["a", "b"]}, collider_groups={}, state={}, warnings=[], timings={},
                          sample=None)
    stats = run_pass(SimpleNamespace(params=params, where="pipeline[0]", chains=("tail",)), ctx)["tail"]
    keys = np.array([ctx.state[f'pose.bones["{b}"].rotation_quaternion[{j}]'].values for b in "ab" for j in range(4)])
    return keys, stats


@pytest.mark.parametrize("cyclic", [False, True])
def test_a_rig_modelled_in_centimetres_takes_the_same_settings_in_metres(cyclic):
    """SPEC pass 4 and the module's rule: every length of the config (stiffness, gravity, wind, the loop's settle
    tolerance) is in metres; the scene's unit scale converts them, so the same rig in centimetres turns the same."""
    metres, stats_m = run_dynamics(1.0, cyclic)
    centimetres, stats_cm = run_dynamics(0.01, cyclic)
    rest = np.array([1.0, 0, 0, 0, 1.0, 0, 0, 0])[:, None]
    assert np.abs(metres - rest).max() > 0.05  # the wind and gravity do turn it
    assert np.allclose(centimetres, metres, rtol=0, atol=1e-9)
    if cyclic:
        assert stats_cm["warmup_cycles"] == stats_m["warmup_cycles"] > 2
        assert stats_cm["start_state_change_m"] == pytest.approx(stats_m["start_state_change_m"], rel=1e-6)
