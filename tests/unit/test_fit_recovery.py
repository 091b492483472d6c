"""``overlap fit``'s search (overlap_cli/fit.py), without Blender: references made by overlap itself with known
parameters off the presets (several shots, two chains each, Gaussian noise of 1e-3 rad) give the parameters back
within 2 %; where a parameter is not identifiable (msd's k and m: the spring depends on k/m only) the fit's
MSDeval is within 1 % of the known parameters' and k/m within 2 %. A reference keyed by hand here (not by
overlap) is fitted closer than every bundled preset of the pass. The curves are played by ``play.play``, which
tests/blender/test_play.py checks against Blender."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from helpers import BLOCK_BPY
from unit_scenes import SCENARIOS

from overlap_cli import fit
from overlap_cli.config import PassSpec, load_presets
from overlap_cli.curves import Curve, new_keys
from overlap_cli.errors import UsageError
from overlap_cli.passes import PASSES
from overlap_cli.pipeline import run_pipeline
from overlap_cli.play import play

NOISE = 1e-3  # rad, the reference's noise (its MSDeval floor is NOISE**2)
CHAINS = ("a", "b")


def spec(name: str, index: int = 0, **params) -> PassSpec:
    info = PASSES[name]
    return PassSpec(index, name, info.params(**params), CHAINS, info.channels, where=f"pipeline[{index}]")


def preset_spec(name: str, preset: str, **changes) -> PassSpec:
    params = load_presets()[(name, preset)].params
    return spec(name, **{**params, **changes})


def chain_curves(chain: str, keys: dict[str, tuple[list[float], list[float]]]) -> dict[str, Curve]:
    """One Euler X channel per bone of ``chain`` (``{bone suffix: (times, values)}``), Bezier auto-clamped."""
    out = {}
    for suffix, (times, values) in keys.items():
        bone = f"{chain}.{suffix}"
        curve = Curve(f'pose.bones["{bone}"].rotation_euler', 0, bone, "rotation_euler", new_keys(times, values),
                      recalc_handles=True)
        out[curve.channel_id] = curve
    return out


def scenario_shot(label: str, scenarios: tuple[str, str], reference=None, seed: int = 0) -> fit.Shot:
    """Chains ``a`` and ``b`` playing two of the paper's scenarios (their 5 bones' keys); the reference is
    ``reference`` (a pipeline, run for real) with noise, or the curves as keyed."""
    curves, chains = {}, {}
    for chain, name in zip(CHAINS, scenarios):
        frames, rows = SCENARIOS[name]
        chains[chain] = [f"{chain}.{i}" for i in range(len(rows))]
        curves.update(chain_curves(chain, {str(i): (frames, row) for i, row in enumerate(rows)}))
    frame_range = (1, max(SCENARIOS[n][0][-1] for n in scenarios))
    shot = fit.Shot(label, curves, chains, frame_range, reference={})
    if reference is not None:
        state, _ = run_pipeline(curves, chains, reference, frame_range, shot.sample)
        ids = sorted(curves)
        values = play([state[c] for c in ids], *frame_range)
        values += np.random.default_rng(seed).normal(0.0, NOISE, values.shape)
        shot.reference = dict(zip(ids, values))
    return shot


SHOTS = (("ArmSwing", "HeadTurn"), ("Impact", "BowRise"))


def recovered(truth, start, names, **options):
    shots = [scenario_shot(f"shot{i}", pair, truth, seed=i) for i, pair in enumerate(SHOTS)]
    free = fit.free_parameters(start, names)
    result = fit.fit(shots, start, free, **options)
    known = fit.Objective(shots, truth, free, 1, float("inf")).per_shot(fit.start_values(truth, free))
    return result, float(np.mean(known)), dict(zip(names, result.values))


def close(value: float, expected: float, within: float = 0.02) -> bool:
    return abs(value - expected) <= within * abs(expected)


def test_msd_stiffness_and_damping_are_recovered():
    truth = (preset_spec("msd", "tail", k=0.11, d=0.21),)  # off the tail preset (k 0.15, d 0.25)
    result, known, values = recovered(truth, (preset_spec("msd", "tail"),), ["k", "d"], starts=1,
                                      max_evaluations=300)
    assert close(values["k"], 0.11) and close(values["d"], 0.21), values
    assert result.msdeval <= known * 1.01 and result.msdeval < result.start_msdeval / 10
    assert result.msdeval == pytest.approx(NOISE ** 2, rel=0.1)  # down to the noise


def test_msd_mass_is_not_identifiable_but_its_ratio_is():
    truth = (preset_spec("msd", "cloth", k=0.16, m=1.3, d=0.38),)  # off cloth (k 0.12, m 1.5, d 0.3)
    result, known, values = recovered(truth, (preset_spec("msd", "cloth"),), ["k", "m", "d"], starts=1,
                                      max_evaluations=400)
    assert result.msdeval <= known * 1.01, (result.msdeval, known)
    assert close(values["k"] / values["m"], 0.16 / 1.3) and close(values["d"], 0.38), values


def test_offset_delay_is_recovered():
    truth = (preset_spec("offset", "ease_out", base_delay=2.7),)
    result, known, values = recovered(truth, (preset_spec("offset", "ease_out"),), ["base_delay"], starts=2,
                                      max_evaluations=200)
    assert close(values["base_delay"], 2.7), values
    assert result.msdeval <= known * 1.01


def test_overshoot_parameters_are_recovered():
    truth = (preset_spec("overshoot", "medium", strength=0.22, frames=3.4, decay=0.6),)
    result, known, values = recovered(truth, (preset_spec("overshoot", "medium"),), ["strength", "frames", "decay"],
                                      starts=1, max_evaluations=500)
    assert close(values["strength"], 0.22) and close(values["frames"], 3.4) and close(values["decay"], 0.6), values
    assert result.msdeval <= known * 1.01


def hand_keyed_shot() -> fit.Shot:
    """The arm swing and the head turn, the reference keyed the way an animator blocks follow-through: each
    bone's keys 1.6 frames per bone later than the one above, an overshoot key 3 frames after each arrival at
    +15 % of the move, and a settle key 3 frames later at -5 %."""
    shot = scenario_shot("hand", ("ArmSwing", "HeadTurn"))
    for chain, name in zip(CHAINS, ("ArmSwing", "HeadTurn")):
        frames, rows = SCENARIOS[name]
        keyed = {}
        for i, row in enumerate(rows):
            times, values = [], []
            for j, (t, v) in enumerate(zip(frames, row)):
                t = t + 1.6 * i
                times.append(t)
                values.append(v)
                move = v - row[j - 1] if j else 0.0
                if abs(move) > 0.05 and (j + 1 == len(frames) or t + 7 < frames[j + 1] + 1.6 * i):
                    times += [t + 3, t + 6]
                    values += [v + 0.15 * move, v - 0.05 * move]
            keyed[str(i)] = (times, values)
        reference = chain_curves(chain, keyed)
        ids = sorted(reference)
        shot.reference.update(zip(ids, play([reference[c] for c in ids], *shot.frame_range)))
    return shot


@pytest.mark.parametrize("pass_name, names", [
    ("msd", ["k", "m", "d"]),
    ("offset", ["falloff", "base_delay"]),  # each falloff tried
    ("overshoot", ["strength", "frames", "decay"]),
])
def test_a_hand_keyed_reference_is_fitted_closer_than_every_preset(pass_name, names):
    shot = hand_keyed_shot()
    presets = {name: preset_spec(pass_name, name) for (p, name) in load_presets() if p == pass_name}
    scores = {}
    for name, one in presets.items():
        objective = fit.Objective([shot], (one,), fit.free_parameters((one,), names), 1, float("inf"))
        scores[name] = objective.per_shot(fit.start_values((one,), objective.free))[0]
    first = next(iter(presets.values()))
    result = fit.fit([shot], (first,), fit.free_parameters((first,), names), starts=3, max_evaluations=400)
    assert result.msdeval < min(scores.values()), (result.msdeval, scores)
    assert result.per_shot == [result.msdeval]


def test_an_unstable_candidate_is_never_run(monkeypatch):
    """msd's stability bound (k/m < 4 - 2d) is a constraint: candidates beyond it score the penalty and the
    pipeline never sees them; the result is within it."""
    ran = []
    real = fit.run_pipeline

    def recording(curves, chains, passes, *args, **kwargs):
        ran.append(passes[0].params)
        return real(curves, chains, passes, *args, **kwargs)

    monkeypatch.setattr(fit, "run_pipeline", recording)
    truth = (preset_spec("msd", "hair", k=1.2, m=0.5, d=0.3),)  # k/m 2.4, near the bound 3.4
    shot = scenario_shot("shot", SHOTS[0], truth)
    start = (preset_spec("msd", "hair"),)
    result = fit.fit([shot], start, fit.free_parameters(start, ["k", "d"]), starts=3, max_evaluations=150)
    assert ran and all(p.k / p.m < 4 - 2 * p.d for p in ran)
    assert result.rejected > 0  # the search did reach beyond the bound
    k, d = result.values
    assert k / 0.5 < 4 - 2 * d


def test_the_budget_stops_the_search_and_a_seed_repeats_it():
    truth = (preset_spec("overshoot", "medium", strength=0.2),)
    shot = scenario_shot("shot", SHOTS[0], truth)
    start = (preset_spec("overshoot", "medium"),)
    free = fit.free_parameters(start, ["strength", "decay"])
    one, two = (fit.fit([shot], start, free, seed=3, starts=2, max_evaluations=40) for _ in range(2))
    assert one.evaluations - 2 * len(free) <= 40 and not one.converged
    assert one.values == two.values and one.msdeval == two.msdeval and one.evaluations == two.evaluations


def test_a_spent_time_budget_returns_the_start():
    truth = (preset_spec("overshoot", "medium", strength=0.2),)
    shot = scenario_shot("shot", SHOTS[0], truth)
    start = (preset_spec("overshoot", "medium"),)
    result = fit.fit([shot], start, fit.free_parameters(start, ["strength"]), budget_s=1e-9)
    assert result.values == result.start_values and result.starts == 0 and not result.converged
    assert result.evaluations <= 2  # the sensitivity's two moves only


def test_parameters_are_named_by_name_pass_or_position():
    pipeline = (spec("offset", 0), spec("overshoot", 1), spec("msd", 2))
    assert [f.label for f in fit.free_parameters(pipeline, ["base_delay", "msd.k", "pipeline[1].frames"])] == \
        ["offset.base_delay", "msd.k", "overshoot.frames"]
    assert [f.label for f in fit.free_parameters(pipeline, None)] == [
        "offset.base_delay", "overshoot.strength", "overshoot.frames", "overshoot.decay", "overshoot.threshold",
        "msd.k", "msd.m", "msd.d"]
    with pytest.raises(UsageError, match="'stiffness' is not a number or choice parameter"):
        fit.free_parameters(pipeline, ["stiffness"])
    with pytest.raises(UsageError, match="'tail' is not a number or choice parameter"):
        fit.free_parameters(pipeline, ["tail"])
    assert fit.free_parameters(pipeline, ["falloff"])[0].choices == ("linear", "ease_in", "ease_out")
    twice = (spec("offset", 0), dataclasses.replace(spec("offset", 1), chains=("b",)))
    with pytest.raises(UsageError, match=r"several passes: say which, e.g. pipeline\[0\].base_delay"):
        fit.free_parameters(twice, ["base_delay"])


def test_coordinates_cover_each_range_and_come_back():
    for f in fit.free_parameters((spec("msd"), spec("offset", 1)), ["k", "m", "d", "base_delay"]):
        assert f.from_unit(0.0) == f.low and f.from_unit(1.0) == pytest.approx(f.high)
        for value in (f.low, f.low + 0.013 * (f.high - f.low), 0.15 if f.low <= 0.15 else f.low, f.high):
            assert f.from_unit(f.to_unit(value)) == pytest.approx(value, rel=1e-9, abs=1e-12)


def test_the_fit_imports_without_bpy():
    code = BLOCK_BPY + "import overlap_cli.fit, overlap_cli.play\nassert 'bpy' not in sys.modules\nprint('ok')\n"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0 and result.stdout.strip() == "ok", result.stderr


def test_without_scipy_the_fit_is_a_usage_error():
    code = ("import sys; sys.modules['scipy'] = None\n"
            "from overlap_cli import fit\n"
            "from overlap_cli.errors import UsageError\n"
            "try:\n    fit.require_scipy()\nexcept UsageError as exc:\n    print(exc.exit_code, exc)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.stdout.startswith("2 overlap fit needs SciPy"), result.stdout + result.stderr
