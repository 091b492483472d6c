"""Pure stand-ins for the example scenes and for Blender's curve evaluation (no bpy), for the unit tests."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np

from overlap_cli.config import load_presets
from overlap_cli.curves import INTERP_BEZIER, INTERP_CONSTANT, KEY_FIELDS, Curve, new_keys

SCENES = Path(__file__).resolve().parents[2] / "examples" / "scenes.py"
SCENE_FPS = 24.0  # the scenes' key frames are at 24 fps


def load_scenarios() -> dict:
    """``SCENARIOS`` of examples/scenes.py (that module imports bpy, so only its two assignments are run)."""
    tree = ast.parse(SCENES.read_text())
    wanted = [n for n in tree.body if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") in ("_w", "SCENARIOS")]
    namespace: dict = {}
    exec(compile(ast.Module(body=wanted, type_ignores=[]), str(SCENES), "exec"), namespace)
    return namespace["SCENARIOS"]


SCENARIOS = load_scenarios()
PAPER_MSD = {name: p.params for (pass_name, name), p in load_presets().items() if pass_name == "msd"}


def smooth(key_times, key_values, t):
    """Smooth interpolation between keys (flat at every key: smoothstep), held before the first and after the last.

    Blender's auto-clamped handles are flat at extremes and at the ends, which is
    every key of the paper's scenarios.
    """
    key_times, key_values = np.asarray(key_times, dtype=float), np.asarray(key_values, dtype=float)
    t = np.asarray(t, dtype=float)
    j = np.clip(np.searchsorted(key_times, t, side="right") - 1, 0, len(key_times) - 2)
    u = np.clip((t - key_times[j]) / (key_times[j + 1] - key_times[j]), 0.0, 1.0)
    return key_values[j] + (key_values[j + 1] - key_values[j]) * u * u * (3.0 - 2.0 * u)


def scenario_targets(name: str, fps: float) -> np.ndarray:
    """The scenario's five bone curves sampled at whole frames at ``fps``, over the same seconds as at 24 fps."""
    frames, rows = SCENARIOS[name]
    key_s = (np.asarray(frames, dtype=float) - frames[0]) / SCENE_FPS
    count = int(np.floor(key_s[-1] * fps + 1e-9)) + 1
    t = np.arange(count) / fps
    return np.array([smooth(key_s, row, t) for row in rows])


def keys_equal(a: Curve, b: Curve) -> bool:
    """Every key attribute of ``a`` and ``b`` exactly equal."""
    return all(np.array_equal(a.keys[n], b.keys[n]) for n in KEY_FIELDS)


def euler_curve(bone: str, index: int = 0, times=(1.0, 2.0), values=(0.0, 0.0), cyclic: bool = False) -> Curve:
    prop = "rotation_euler"
    return Curve(f'pose.bones["{bone}"].{prop}', index, bone, prop, new_keys(times, values), cyclic=cyclic)


def evaluate(keys: dict, frames) -> np.ndarray:
    """Evaluate key arrays like Blender: per Bezier segment solve x(u) = frame (bisection), then y(u); constant ends."""
    co, right, left = keys["co"], keys["handle_right"], keys["handle_left"]
    out = []
    for f in np.atleast_1d(np.asarray(frames, dtype=float)):
        if f <= co[0, 0]:
            out.append(co[0, 1])
            continue
        if f >= co[-1, 0]:
            out.append(co[-1, 1])
            continue
        j = int(np.searchsorted(co[:, 0], f, side="right") - 1)
        interp = keys["interpolation"][j]
        p0, p1, p2, p3 = co[j], right[j], left[j + 1], co[j + 1]
        if interp == INTERP_CONSTANT:
            out.append(p0[1])
        elif interp != INTERP_BEZIER:
            out.append(p0[1] + (p3[1] - p0[1]) * (f - p0[0]) / (p3[0] - p0[0]))
        else:
            lo, hi = 0.0, 1.0
            for _ in range(80):
                u = 0.5 * (lo + hi)
                x = (1 - u) ** 3 * p0[0] + 3 * (1 - u) ** 2 * u * p1[0] + 3 * (1 - u) * u * u * p2[0] + u**3 * p3[0]
                lo, hi = (u, hi) if x < f else (lo, u)
            u = 0.5 * (lo + hi)
            out.append((1 - u) ** 3 * p0[1] + 3 * (1 - u) ** 2 * u * p1[1] + 3 * (1 - u) * u * u * p2[1] + u**3 * p3[1])
    return np.array(out)
