"""Find a pipeline's parameters that bring its result closest to a reference (``overlap fit``). Pure (no bpy).

A candidate is scored by running the real pipeline (``pipeline.run_pipeline``) on each shot's curves as read and
playing its result at every whole frame of the shot's range (``play.play``, as Blender plays it): the objective is
the mean over the shots of each shot's MSDeval (paper Eq. 7: the mean over its scored channels of the mean square
difference to the reference). A shot's curves as read are sampled once, by the caller (through Blender): a
candidate never touches Blender.

The optimiser is SciPy's bounded Powell (``scipy.optimize.minimize(method="Powell", bounds=...)``): derivative
free, so it copes with objectives that are not smooth (an offset's fractional delays, overshoot's keys that move
between frames and compress when they would reach the next key), bounded, and deterministic. It starts from the
config's values and from a seeded Latin hypercube of further points, each run sharing the evaluation budget; the
best point of all is the result. Coordinates are each parameter's declared range mapped to [0, 1], linearly for a
range of at most ``WIDE`` units and through asinh for a wider one (stiffness and mass, 0..1000, whose useful values
are below 1: the guard bounds are not the scale of the search).

A candidate that breaks a pass's own rules (``PassInfo.check``: msd's stability bound; ``resolve`` raising
ValueError; a value outside its declared range, the open end of a range included) is never run: it scores
``PENALTY`` times the starting objective (a penalty, not a projection: the rules are the passes' and not all of
them say how to project). A candidate whose result the pipeline refuses (a value Blender cannot store) scores the
same.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .config import PassSpec
from .curves import Curve
from .errors import InputError, UsageError, suggest
from .metrics import msdeval
from .params import range_problem
from .passes import PASSES
from .passes.registry import describe
from .pipeline import run_pipeline
from .play import play

WIDE = 100.0  # a range spanning more units than this is searched through asinh
PENALTY = 1e3  # a candidate breaking a pass's rules scores this many times the start's objective (plus one)
SENSITIVITY_STEP = 0.01  # sensitivity: the relative move of a parameter (of its range's span at 0)


@dataclass(frozen=True)
class Free:
    """One free parameter: the pass at ``index`` of the pipeline, the parameter's ``name``, its declared range."""

    index: int
    pass_name: str
    name: str
    low: float
    high: float
    low_open: bool
    choices: tuple[str, ...] = ()  # a choice parameter (falloff): each is tried; a number otherwise
    part: int | None = None  # a pair parameter given as [root, tip]: which of its two numbers (0: the root's)

    @property
    def label(self) -> str:
        return f"{self.pass_name}.{self.name}" + (f"[{self.part}]" if self.part is not None else "")

    def _scale(self) -> float:
        return (self.high - self.low) * 1e-5

    def to_unit(self, value: float) -> float:
        """The value as a coordinate in [0, 1]."""
        if self.high - self.low <= WIDE:
            return (value - self.low) / (self.high - self.low)
        c = self._scale()
        lo, hi = math.asinh(self.low / c), math.asinh(self.high / c)
        return (math.asinh(value / c) - lo) / (hi - lo)

    def from_unit(self, u: float) -> float:
        u = min(max(float(u), 0.0), 1.0)
        if self.high - self.low <= WIDE:
            return self.low + u * (self.high - self.low)
        c = self._scale()
        lo, hi = math.asinh(self.low / c), math.asinh(self.high / c)
        return min(max(c * math.sinh(lo + u * (hi - lo)), self.low), self.high)


def require_scipy() -> None:
    """A UsageError when SciPy is missing (the Blender extension does not bundle it: it is not pure Python)."""
    try:
        import scipy.optimize  # noqa: F401
    except ImportError:
        raise UsageError("overlap fit needs SciPy, which this Python lacks (the Blender extension does not bundle "
                         "it): run it with pip's overlap, or pip install scipy") from None


def free_parameters(pipeline: tuple[PassSpec, ...], names: list[str] | None, where: str = "--params") -> list[Free]:
    """The parameters to fit: ``names`` (``k`` when one pass of the pipeline has it, else ``msd.k``, or
    ``pipeline[1].k``), or, when None, every number each pass of the pipeline declares and does not mark as an
    option. A named choice parameter (offset's ``falloff``) is fitted by trying each of its choices. A pair
    parameter (dynamics' ``stiffness``: a number or ``[root, tip]``) is one number as the pipeline gives one, two
    (``stiffness[0]``, ``stiffness[1]``) as it gives a pair. A name that is not a number or choice parameter of the
    pipeline is a UsageError naming it."""
    numbers = [(spec, p) for spec in pipeline for p in describe(PASSES[spec.name].params)
               if (p.kind in ("number", "pair") and p.low is not None and p.high is not None) or p.kind == "choice"]
    if names is None:
        chosen = [(spec, p) for spec, p in numbers if not p.option and p.kind != "choice"]
    else:
        chosen = []
        for name in names:
            matches = [(s, p) for s, p in numbers
                       if name in (p.name, f"{s.name}.{p.name}", f"pipeline[{s.index}].{p.name}")]
            if len(matches) != 1:
                known = sorted({p.name for _s, p in numbers} | {f"{s.name}.{p.name}" for s, p in numbers})
                why = ("is in several passes: say which, e.g. " + ", ".join(f"pipeline[{s.index}].{p.name}"
                                                                          for s, p in matches)
                       if matches else f"is not a number or choice parameter of the pipeline's passes{suggest(name, known)}")
                raise UsageError(f"{name!r} {why}", where=where)
            if matches[0] in chosen:
                raise UsageError(f"{name!r} is given twice", where=where)
            chosen.append(matches[0])
    if not chosen:
        raise UsageError("no parameter to fit", where=where)
    return [Free(s.index, s.name, p.name, float(p.low or 0.0), float(p.high or 0.0), p.low_open, tuple(p.choices),
                 part)
            for s, p in chosen
            for part in ((0, 1) if isinstance(getattr(s.params, p.name), (tuple, list)) else (None,))]


@dataclass
class Shot:
    """One shot to fit: what the engine hands the pipeline for one target (its curves as read, chains as resolved,
    frame range, frame rate), the ``reference`` values {channel id: array over every whole frame of the range},
    and ``played``: {channel id: array} of its curves as read played over the range (default: ``play`` of them).

    ``rig``: what a world-space pass (dynamics) asks of the rig, answered from one evaluation (``CachedRig``);
    ``colliders``: the collider groups as the shot's target resolved them (``engine.TargetRun.colliders``).

    ``sample`` is what the pipeline samples with: a curve as read over a window sampled before (``samples``,
    {(channel id, start, end): array}: the caller's, through Blender, or played once) comes from there, any other
    is played (``play``)."""

    label: str
    curves: dict[str, Curve]
    chains: dict[str, list[str]]
    frame_range: tuple[int, int]
    reference: dict[str, np.ndarray]
    fps: float = 24.0
    cyclic: bool = False
    samples: dict[tuple[str, int, int], np.ndarray] = field(default_factory=dict)
    played: dict[str, np.ndarray] = field(default_factory=dict)
    rig: CachedRig | None = None
    colliders: dict = field(default_factory=dict)

    def sample(self, curves: list[Curve], start: int, end: int) -> np.ndarray:
        out = np.empty((len(curves), end - start + 1))
        others, as_read = [], []
        for i, curve in enumerate(curves):
            key = (curve.channel_id, start, end)
            if self.curves.get(curve.channel_id) is curve:
                if key in self.samples:
                    out[i] = self.samples[key]
                    continue
                as_read.append(i)
            others.append(i)
        if others:
            out[others] = play([curves[i] for i in others], start, end)
        for i in as_read:  # played once: the next candidates read it
            self.samples[(curves[i].channel_id, start, end)] = out[i].copy()
        return out


class CachedRig:
    """A rig (``engine.RecordedRig`` over ``BlenderRig``) whose answers are kept, so that a world-space pass run
    again and again (a candidate each time) asks Blender once: the body's motion does not depend on the chain's
    parameters (stiffness, drag, gravity, hit_radius), so every run asks the same questions. Until ``freeze``, a
    question is asked of ``rig`` and its answer kept; after it, a kept answer is given again (a copy: the pass
    may change what it gets) and any other question is an error, as is an ``evaluate`` whose ``more`` (adaptive
    evaluation's sub-frames, chosen from the whole frames' samples) asks for other frames than it did."""

    def __init__(self, rig):
        self._rig = rig
        self._answers: dict = {}

    def freeze(self) -> None:
        """From now on, answer only from what was kept (the rig, and the file it reads, may be gone)."""
        self._rig = None

    def __getattr__(self, name):
        raise AttributeError(f"CachedRig does not keep {name!r}: add it (fit.CachedRig)")

    def _kept(self, key: tuple, ask):
        if key not in self._answers:
            if self._rig is None:
                raise RuntimeError(f"the rig was asked {key[0]}{key[1:]!r}, which the first run did not ask: a "
                                   "fitted parameter changes what the pass reads of the body")
            self._answers[key] = ask()
        return copy.deepcopy(self._answers[key])

    @property
    def metres_per_unit(self) -> float:
        return self._kept(("metres_per_unit",), lambda: self._rig.metres_per_unit)

    def chain_rest(self, bones: list[str], where: str):
        return self._kept(("chain_rest", tuple(bones)), lambda: self._rig.chain_rest(bones, where))

    def rotation_value(self, bone: str):
        return self._kept(("rotation_value", bone), lambda: self._rig.rotation_value(bone))

    def check_bones(self, names: list[str], where: str) -> None:
        self._kept(("check_bones", tuple(names)), lambda: self._rig.check_bones(names, where))

    def evaluate(self, frames, world_bones, chain_bones, still=frozenset(), more=None):
        key = ("evaluate", tuple(float(f) for f in frames), tuple(world_bones), tuple(chain_bones),
               tuple(sorted(still)), more is not None)
        if key not in self._answers and self._rig is not None:
            first = {}

            def kept_more(samples):
                first["samples"] = copy.deepcopy(samples)
                first["extra"] = np.array(more(samples), dtype=np.float64)
                return first["extra"]

            sampled = self._rig.evaluate(frames, world_bones, chain_bones, still, kept_more if more else None)
            self._answers[key] = (first.get("samples"), first.get("extra"), copy.deepcopy(sampled))
            return sampled
        whole, extra, sampled = self._kept(key, lambda: None)
        if more is not None:  # the pass learns from the whole frames which steps to evaluate: the same ones
            asked = np.array(more(whole), dtype=np.float64)
            if asked.shape != extra.shape or not np.array_equal(asked, extra):
                raise RuntimeError("the rig was asked other sub-frames than the first run asked: a fitted parameter "
                                   "changes what the pass reads of the body")
        return sampled


def scored_channels(shot: Shot, pipeline: tuple[PassSpec, ...]) -> list[str]:
    """The channels a shot is scored on: every channel as read of a bone of a chain of a pass, of a property the
    pass works on, that the reference has. Fixed for the whole fit, whatever a candidate changes."""
    wanted = {(b, prop) for p in pipeline for c in p.chains if c in shot.chains for b in shot.chains[c]
              for prop in p.channels}
    return sorted(cid for cid, c in shot.curves.items() if (c.bone, c.prop) in wanted and cid in shot.reference)


def with_values(pipeline: tuple[PassSpec, ...], free: list[Free], values) -> tuple[PassSpec, ...]:
    """The pipeline with the free parameters set to ``values``."""
    by_index = {s.index: s for s in pipeline}
    changes: dict[int, dict] = {}
    for f, v in zip(free, values):
        own = changes.setdefault(f.index, {})
        if f.part is None:
            own[f.name] = v if f.choices else float(v)
        else:
            pair = list(own.get(f.name, getattr(by_index[f.index].params, f.name)))
            pair[f.part] = float(v)
            own[f.name] = tuple(pair)
    return tuple(dataclasses.replace(s, params=dataclasses.replace(s.params, **changes[s.index]))
                 if s.index in changes else s for s in pipeline)


def problem(pipeline: tuple[PassSpec, ...], free: list[Free], values) -> str | None:
    """Why these values break a pass's rules (its declared ranges, ``check``, ``resolve``), or None."""
    for f, v in zip(free, values):
        why = range_problem(float(v), f.low, f.high, f.low_open) if not f.choices else None
        if why:
            return f"{f.label} {why}"
    for spec in with_values(pipeline, free, values):
        info = PASSES[spec.name]
        found = info.check(spec.params)
        if found:
            return f"{spec.name}: {found[0][1]}"
        try:
            info.resolve(spec.params)
        except ValueError as exc:
            return f"{spec.name}: {exc}"
    return None


class Objective:
    """MSDeval of the pipeline at given values of the free parameters, averaged over the shots, counting its
    evaluations and remembering the best; raises ``Stop`` once ``max_evaluations`` or ``deadline``
    (``time.perf_counter()`` seconds) is reached."""

    def __init__(self, shots: list[Shot], pipeline: tuple[PassSpec, ...], free: list[Free],
                 max_evaluations: int, deadline: float):
        self.shots, self.pipeline, self.free = shots, pipeline, free
        self.max_evaluations, self.deadline = max_evaluations, deadline
        self.channels = [scored_channels(s, pipeline) for s in shots]
        for shot, ids in zip(shots, self.channels):
            if not ids:
                raise InputError("no channel of the pipeline's chains is in the reference: nothing to fit",
                                 where=shot.label)
            start, end = shot.frame_range
            for cid in ids:
                if cid not in shot.played:
                    shot.played[cid] = play([shot.curves[cid]], start, end)[0]
        self.evaluations = 0
        self.penalty = math.inf
        self.best_value, self.best_values = math.inf, None
        self.rejected = 0

    def per_shot(self, values) -> list[float]:
        """Each shot's MSDeval at ``values`` (the pipeline run for real on each; raises InputError on a result the
        pipeline refuses)."""
        pipeline = with_values(self.pipeline, self.free, values)
        out = []
        for shot, ids in zip(self.shots, self.channels):
            state, _results = run_pipeline(shot.curves, shot.chains, pipeline, shot.frame_range, shot.sample,
                                           fps=shot.fps, rig=shot.rig, collider_groups=shot.colliders,
                                           cyclic=shot.cyclic)
            start, end = shot.frame_range
            changed = [cid for cid in ids if state[cid] is not shot.curves[cid]]
            rows = dict(zip(changed, play([state[c] for c in changed], start, end))) if changed else {}
            result = np.array([rows[c] if c in rows else shot.played[c] for c in ids])
            out.append(float(np.mean(msdeval(result, np.array([shot.reference[c] for c in ids])))))
        return out

    def __call__(self, values) -> float:
        if self.evaluations >= self.max_evaluations or time.perf_counter() >= self.deadline:
            raise Stop
        self.evaluations += 1
        if problem(self.pipeline, self.free, values) is not None:
            self.rejected += 1
            return self.penalty
        try:
            value = float(np.mean(self.per_shot(values)))
        except InputError:
            self.rejected += 1
            return self.penalty
        if value < self.best_value:
            self.best_value, self.best_values = value, list(values)
        return value


def score(shots: list[Shot], pipeline: tuple[PassSpec, ...], free: list[Free], values) -> list[float]:
    """Each shot's MSDeval at ``values`` of the ``free`` parameters, as the search scores it."""
    return Objective(shots, pipeline, free, 1, math.inf).per_shot(values)


class Stop(Exception):
    """The evaluation or time budget ran out."""


@dataclass
class FitResult:
    """What ``fit`` found: ``values`` of the free parameters (their ``free`` order) and the objective at the start
    and at the end; ``sensitivity``: per parameter, how much MSDeval grows (relative) when it moves
    SENSITIVITY_STEP of its value either way (None where neither move is allowed); ``converged``: the best start's
    Powell run ended by its tolerances, not by the budget."""

    free: list[Free]
    start_values: list[float]
    values: list[float]
    start_msdeval: float
    msdeval: float
    start_per_shot: list[float]
    per_shot: list[float]
    sensitivity: list[float | None]
    evaluations: int
    rejected: int
    seconds: float
    converged: bool
    starts: int


def start_values(pipeline: tuple[PassSpec, ...], free: list[Free]) -> list[float]:
    """The free parameters' values in the pipeline as given."""
    by_index = {s.index: s for s in pipeline}
    out = []
    for f in free:
        value = getattr(by_index[f.index].params, f.name)
        out.append(value if f.choices else float(value[f.part] if f.part is not None else value))
    return out


def fit(shots: list[Shot], pipeline: tuple[PassSpec, ...], free: list[Free], *, seed: int = 0, starts: int = 4,
        max_evaluations: int = 2000, budget_s: float = 60.0, xtol: float = 1e-4, ftol: float = 1e-6) -> FitResult:
    """Minimise the mean MSDeval over ``shots`` of ``pipeline`` over the ``free`` parameters within their declared
    ranges (module docstring). ``starts``: Powell runs, the first from the pipeline's values, the others from a
    Latin hypercube seeded by ``seed``, for each combination of the free choice parameters' choices (the
    pipeline's first); they stop at ``max_evaluations`` evaluations in all or ``budget_s`` seconds (the
    sensitivities' evaluations come after). Deterministic for a seed when the evaluations, not the time, run out.
    ``xtol``: Powell's tolerance on the [0, 1] coordinates."""
    from scipy.stats import qmc

    began = time.perf_counter()
    initial = start_values(pipeline, free)
    why = problem(pipeline, free, initial)
    if why:
        raise UsageError(f"the starting parameters break a pass's rules: {why}")
    objective = Objective(shots, pipeline, free, max_evaluations, began + budget_s)
    start_per_shot = objective.per_shot(initial)
    start_value = float(np.mean(start_per_shot))
    objective.penalty = PENALTY * (start_value + 1.0)
    objective.best_value, objective.best_values = start_value, list(initial)
    numbers = [i for i, f in enumerate(free) if not f.choices]
    kinds = [i for i, f in enumerate(free) if f.choices]
    own = tuple(initial[i] for i in kinds)
    combos = [own] + [c for c in itertools.product(*(free[i].choices for i in kinds)) if c != own]
    unit = [free[i].to_unit(initial[i]) for i in numbers]
    extra = qmc.LatinHypercube(d=len(numbers), seed=np.random.default_rng(seed)).random(starts - 1).tolist() \
        if numbers and starts > 1 else []
    runs = [(combo, point) for combo in combos for point in ([unit] + extra if numbers else [[]])]
    converged, best_at, used = False, math.inf, 0
    for n, (combo, point) in enumerate(runs):
        share = (max_evaluations - objective.evaluations) // (len(runs) - n)
        if share < 2 * len(numbers) + 1 or time.perf_counter() >= began + budget_s:
            break
        used += 1
        objective.max_evaluations = objective.evaluations + share

        def values_at(u, combo=combo):
            out = list(initial)
            for i, c in zip(kinds, combo):
                out[i] = c
            for i, x in zip(numbers, u):
                out[i] = free[i].from_unit(x)
            return out

        before = objective.best_value
        ended = _powell(lambda u: objective(values_at(u)), point, xtol, ftol, share)
        if objective.best_value < min(before, best_at) or n == 0:
            converged, best_at = ended, objective.best_value
    values = objective.best_values
    objective.max_evaluations, objective.deadline = math.inf, math.inf
    per_shot = objective.per_shot(values)
    final = float(np.mean(per_shot))
    sensitivity = [None if f.choices else _sensitivity(objective, values, i, final) for i, f in enumerate(free)]
    return FitResult(free, initial, values, start_value, final, start_per_shot, per_shot, sensitivity,
                     objective.evaluations, objective.rejected, time.perf_counter() - began, converged, used)


def _powell(function, point: list[float], xtol: float, ftol: float, evaluations: int) -> bool:
    """SciPy's bounded Powell on [0, 1]^n from ``point`` (no dimensions: one evaluation); True when it ended by its
    tolerances rather than by ``evaluations`` or the objective's ``Stop``."""
    from scipy.optimize import minimize

    try:
        if not point:
            function([])
            return True
        result = minimize(function, point, method="Powell", bounds=[(0.0, 1.0)] * len(point),
                          options={"xtol": xtol, "ftol": ftol, "maxfev": evaluations})
        return bool(result.success)
    except Stop:
        return False


def _sensitivity(objective: Objective, values: list[float], i: int, at: float) -> float | None:
    """How much the objective grows, relative to ``at``, when parameter ``i`` moves SENSITIVITY_STEP of its value
    (of its range's span when it is 0) up or down: the larger growth of the allowed moves."""
    f = objective.free[i]
    step = SENSITIVITY_STEP * (abs(values[i]) or (f.high - f.low))
    grown = []
    for moved in (values[i] - step, values[i] + step):
        trial = list(values)
        trial[i] = moved
        if problem(objective.pipeline, objective.free, trial) is None:
            grown.append(objective(trial))
    if not grown:
        return None
    return (max(grown) - at) / at if at > 0 else max(grown) - at

