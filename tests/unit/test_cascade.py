"""msd ``mode: cascade``: each bone is driven by its parent's simulated motion, so lag accumulates down the chain."""

import numpy as np
import pytest
from unit_scenes import PAPER_MSD, euler_curve, scenario_targets

from overlap_cli.config import PassSpec
from overlap_cli.curves import Curve, new_keys
from overlap_cli.metrics import lag_frames
from overlap_cli.passes.msd import MsdParams, simulate, spring_chain
from overlap_cli.pipeline import run_pipeline

BONES = [f"chain.{i:03d}" for i in range(5)]


def run_chain(targets, params, fps=24.0):
    curves = [euler_curve(b, times=(1.0, float(targets.shape[1]))) for b in BONES]
    out, stats, _ = spring_chain(curves, targets, 1, params, fps)
    return np.array([c.values for c in out]), stats


def test_lag_frames_measures_a_delay():
    t = np.arange(200.0)
    original = np.tanh((t - 60) / 8)[None]
    delayed = np.tanh((t - 63.4) / 8)[None]
    assert lag_frames(delayed, original, 20)[0] == pytest.approx(3.4, abs=0.05)
    assert np.isnan(lag_frames(original * 0, original * 0, 20)[0])


# Hair is left out of the lag checks: its 5 cascaded springs ring (see the warning test below), and the
# paper's per-frame hair spring runs slightly ahead of its curve (the recurrence's one-frame lead).
DAMPED = ["body", "cloth", "tail"]


@pytest.mark.parametrize("solver", ["per_frame", "time"])
@pytest.mark.parametrize("preset", DAMPED)
def test_lag_grows_down_the_chain_in_cascade_mode(preset, solver):
    targets = np.repeat(scenario_targets("HeadTurn", 24.0)[1:2], 5, axis=0)  # every bone keyed the same turn
    params = MsdParams(**PAPER_MSD[preset], solver=solver, mode="cascade").resolved()
    values, stats = run_chain(targets, params)
    lags = [stats["lag_frames"][b] for b in BONES]
    assert all(b - a > 0.5 for a, b in zip(lags, lags[1:])), lags
    independent = lag_frames(run_chain(targets, MsdParams(**PAPER_MSD[preset], solver=solver).resolved())[0],
                             targets)
    assert independent.max() - independent.min() < 1e-9  # the same spring on the same curve
    assert lags[0] == pytest.approx(independent[0])  # the root has no parent


@pytest.mark.parametrize("preset", DAMPED)
@pytest.mark.parametrize("scenario", ["Fingers", "Impact"])
def test_lag_grows_on_the_paper_scenarios(scenario, preset):
    values, stats = run_chain(scenario_targets(scenario, 24.0), MsdParams(**PAPER_MSD[preset], mode="cascade"))
    lags = [stats["lag_frames"][b] for b in BONES]
    assert all(b > a for a, b in zip(lags, lags[1:])), lags


def test_an_underdamped_cascade_warns_that_it_whips():
    targets = scenario_targets("Impact", 24.0)
    curves = [euler_curve(b) for b in BONES]
    _, _, warnings = spring_chain(curves, targets, 1, MsdParams(**PAPER_MSD["hair"], mode="cascade"))
    assert any("compounds the spring's resonance" in w for w in warnings)
    for preset in ("body", "cloth"):  # damping ratio 1.26 and 0.58: no or little compounding
        assert not spring_chain(curves, targets, 1, MsdParams(**PAPER_MSD[preset], mode="cascade"))[2]


def test_cascade_is_target_plus_parent_lag():
    targets = scenario_targets("Impact", 24.0)
    k, m, d = (PAPER_MSD["tail"][x] for x in "kmd")
    values, _ = run_chain(targets, MsdParams(k, m, d, mode="cascade"))
    expected = [simulate(targets[:1], k, m, d)[0]]
    for i in range(1, 5):
        driven = targets[i] + (expected[-1] - targets[i - 1])
        expected.append(simulate(driven[None], k, m, d)[0])
    assert np.abs(values - np.array(expected)).max() < 1e-12


def test_a_bone_without_the_channel_passes_the_lag_on():
    targets = scenario_targets("Impact", 24.0)[:3]
    curves = [euler_curve("a"), euler_curve("b", index=1), euler_curve("c")]  # b keys another axis
    out, _, _ = spring_chain(curves, targets, 1, MsdParams(mode="cascade"))
    a = simulate(targets[:1], 0.15, 1.0, 0.25)[0]
    c = simulate((targets[2] + a - targets[0])[None], 0.15, 1.0, 0.25)[0]
    assert np.abs(out[2].values - c).max() < 1e-12


def _quat_curves(bone):
    prop = "rotation_quaternion"
    return [Curve(f'pose.bones["{bone}"].{prop}', i, bone, prop, new_keys([1, 120], [0, 0])) for i in range(4)]


def test_quaternion_lag_is_composed_as_a_rotation():
    angle = scenario_targets("HeadTurn", 24.0)[1][:120]
    quat = np.array([np.cos(angle / 2), np.sin(angle / 2), 0 * angle, 0 * angle])  # a turn about x
    curves = [c for b in BONES for c in _quat_curves(b)]
    out, stats, warnings = spring_chain(curves, np.tile(quat, (5, 1)), 1, MsdParams(**PAPER_MSD["tail"], mode="cascade"))
    values = np.array([c.values for c in out]).reshape(5, 4, -1)
    assert len(warnings) == 1 and "resonance" in warnings[0]  # tail: damping ratio 0.34
    assert np.allclose(np.linalg.norm(values, axis=1), 1.0, atol=1e-12)
    assert np.abs(values[:, 2:]).max() < 1e-12  # the lag stays a rotation about x
    lags = [stats["lag_frames"][b] for b in BONES]
    assert all(b > a for a, b in zip(lags, lags[1:])), lags


def test_pipeline_reports_lags_per_bone():
    targets = scenario_targets("Fingers", 24.0)
    curves = {f"c{i}": euler_curve(b, times=(1, 250)) for i, b in enumerate(BONES)}
    spec = PassSpec(0, "msd", MsdParams(**PAPER_MSD["cloth"], mode="cascade"), ("fingers",), ("rotation_euler",))
    _, (result,) = run_pipeline(curves, {"fingers": BONES}, (spec,), (1, 250),
                                lambda cs, s, e: targets[[BONES.index(c.bone) for c in cs]])
    lags = result.chains["fingers"]["lag_frames"]
    assert list(lags) == BONES and all(lags[b] > lags[a] for a, b in zip(BONES, BONES[1:]))
