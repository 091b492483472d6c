"""Production follow-through numbers (issue "holds up in production"), each beside its target.

    python bench/production.py            # writes bench/production.{json,md}

- frame-rate independence: RMS between the time solver's 24/30/60 fps results and
  its 120 fps result at common times, on the paper's five scenarios x four presets
  (pure maths, no Blender), next to the per-frame recurrence's; and on blocking
  animation (stepped and linear keys at the same seconds at 24 and 120 fps, the scene
  of tests/unit/test_time_solver.py), 24 vs 120 fps;
- loop seam error and sparse keys: the real CLI on the example scenes; per sparse
  run also the extrema + end points (``sparse.extrema``) of the dense curves the fit
  approximates (the per-frame simulation handed to ``sparse_keys``), and the same
  on a longer whip-like chain (pure maths, the construction of tests/unit/test_sparse.py);
- cascade vs independent: keys, MSDeval, processing time on the fingers (chain5)
  and the fox's tail.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "examples"), str(ROOT / "tests" / "unit")]

from unit_scenes import scenario_targets  # noqa: E402  (pure: the scenes' key data, smooth between keys)

from overlap_cli.config import load_presets  # noqa: E402
from overlap_cli.passes import msd  # noqa: E402
from overlap_cli.passes.sparse import extrema  # noqa: E402
from overlap_cli.passes.msd import MsdParams, simulate, spring_chain  # noqa: E402

PRESETS = ("hair", "cloth", "tail", "body")
SCENARIOS = ("ArmSwing", "BowRise", "HeadTurn", "Fingers", "Impact")


def _time_solve(targets, params, fps):
    from overlap_cli.curves import Curve, new_keys

    curves = [Curve(f'pose.bones["b{i}"].rotation_euler', 0, f"b{i}", "rotation_euler",
                    new_keys([1.0, float(targets.shape[1])], [0.0, 0.0])) for i in range(len(targets))]
    out, _, _ = spring_chain(curves, targets, 1, params.resolved(), fps)
    return np.array([c.values for c in out])


def _rms_common(coarse, fps, fine, fine_fps):
    step = int(round(fine_fps / fps))
    n = min(coarse.shape[1], (fine.shape[1] - 1) // step + 1)
    return float(np.sqrt(np.mean((coarse[:, :n] - fine[:, ::step][:, :n]) ** 2)))


def fps_independence() -> dict:
    presets = {n: p.params for (kind, n), p in load_presets().items() if kind == "msd"}
    rows = {}
    for scenario in SCENARIOS:
        for preset in PRESETS:
            k, m, d = (presets[preset][x] for x in "kmd")
            params = MsdParams(k, m, d, solver="time")
            fine = _time_solve(scenario_targets(scenario, 120.0), params, 120.0)
            paper_fine = simulate(scenario_targets(scenario, 120.0), k, m, d)
            row = {}
            for fps in (24.0, 30.0, 60.0):
                row[f"time_{fps:g}"] = _rms_common(_time_solve(scenario_targets(scenario, fps), params, fps), fps,
                                                   fine, 120.0)
                row[f"per_frame_{fps:g}"] = _rms_common(simulate(scenario_targets(scenario, fps), k, m, d), fps,
                                                        paper_fine, 120.0)
            rows[f"{scenario}/{preset}"] = row
    worst = max(v for r in rows.values() for k, v in r.items() if k.startswith("time"))
    worst_paper = max(r["per_frame_24"] for r in rows.values())
    return {"rows": rows, "worst_time_rms_rad": worst, "worst_per_frame_rms_rad": worst_paper, "target": 1e-3}


def blocking_fps() -> dict:
    """The time solver on blocking animation: stepped holds and linear moves keyed at the same seconds at 24 and
    120 fps (2 Hz, damping ratio 0.3). RMS of the 24 fps result against the 120 fps one at the 24 fps frames and
    the largest swing, radians."""
    from overlap_cli.curves import INTERP_CONSTANT, INTERP_LINEAR, Curve, new_keys
    from overlap_cli.passes import exact

    params = MsdParams(solver="time", frequency_hz=2.0, damping_ratio=0.3)
    seconds, values = [0.0, 0.4, 1.0, 1.3, 1.7, 2.5], [0.0, 0.8, 0.8, -0.5, 0.3, 0.0]
    interpolation = np.array([INTERP_CONSTANT, INTERP_CONSTANT, INTERP_LINEAR, INTERP_CONSTANT, INTERP_LINEAR,
                              INTERP_CONSTANT], dtype=np.int32)
    played = {}
    for fps in (24.0, 120.0):
        keys = new_keys([1 + t * fps for t in seconds], values)
        keys["interpolation"] = interpolation
        curve = Curve('pose.bones["b"].rotation_euler', 0, "b", "rotation_euler", keys)
        targets = np.array([[exact.value_at(curve, 1 + n) for n in range(int(2.5 * fps) + 1)]])
        (out,), _, _ = spring_chain([curve], targets, 1, params, fps)
        played[fps] = out.values[None]
    return {"rms_rad": _rms_common(played[24.0], 24.0, played[120.0], 120.0),
            "peak_rad": float(np.abs(played[24.0]).max()), "target": 1e-4}


def _turns(dense) -> int:
    """Extrema + end points of each dense curve (one row per curve), summed."""
    return sum(len(extrema(np.asarray(row))) for row in dense)


def damping_ratio(preset: str) -> float:
    """The msd preset's damping ratio (``solver: time``'s equivalent): below 0.5 it is a bouncy preset, which
    the sparse-keys target is about."""
    return MsdParams(**load_presets()[("msd", preset)].params, solver="time").resolved().damping_ratio


def whip_sparse(preset: str) -> dict:
    """A preset on a whip-like 6-bone chain (the Impact scenario's root motion, growing 0.3x -> 1.8x down the
    chain), tolerance 1e-3 rad: the sparse keys against the dense curve's extrema + end points."""
    from unit_scenes import euler_curve

    params = load_presets()[("msd", preset)].params
    targets = scenario_targets("Impact", 24.0)[:1] * np.linspace(0.3, 1.8, 6)[:, None]
    curves = [euler_curve(f"chain.{i:03d}", times=(1.0, 250.0)) for i in range(6)]
    _, stats, _ = spring_chain(curves, targets, 1, MsdParams(**params, keys="sparse", tolerance=1e-3))
    return {**stats["sparse"], "turns": _turns(simulate(targets, *(params[x] for x in "kmd"))),
            "damping_ratio": damping_ratio(preset)}


class DenseCurves:
    """Collects the dense curves (per-frame simulation, radians) ``msd`` hands to ``sparse_keys`` meanwhile."""

    def __enter__(self):
        self.rows, original = [], msd.sparse_keys

        def recording(frame_start, values, *args, **kwargs):
            self.rows.append(np.array(values, dtype=np.float64))
            return original(frame_start, values, *args, **kwargs)

        self.original, msd.sparse_keys = original, recording
        return self

    def __exit__(self, *exc):
        msd.sparse_keys = self.original


def _apply(config: dict, work: Path) -> dict:
    import yaml

    from overlap_cli.commands.apply import apply
    from overlap_cli.config import load_config
    from overlap_cli.paths import Paths

    path = work / "bench.yaml"
    path.write_text(yaml.safe_dump(config))
    cfg = load_config(path)
    return apply(cfg, Paths(cfg.input, work / "out.blend", None))


def blender_runs() -> dict:
    import scenes
    import yaml

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        scenes.build_chain5(work / "chain5.blend")
        scenes.build_fox(work / "fox.blend")

        def example(rel, **changes):
            config = yaml.safe_load((ROOT / "examples" / rel).read_text())
            config["input"] = str(work / Path(config["input"]).name)
            config.pop("output", None)
            config.pop("report", None)
            config.update(changes)
            return config

        loop = _apply(example("issue6/walk_loop_msd.yaml"), work)
        out["loop_seam"] = {"seam_error": loop["passes"][1]["chains"]["arm"]["seam_error"], "target": 1e-4}
        sparse = {}
        for scenario, preset in [("fingers", p) for p in PRESETS] + [("impact", "body")]:
            stem = f"paper/{scenario}_msd_{preset}.yaml" if scenario == "fingers" else \
                "paper/impact_msd_body_offset_linear.yaml"
            config = example(stem)
            config["pipeline"][0].update(keys="sparse", tolerance=1e-3)
            with DenseCurves() as dense:
                report = _apply(config, work)
            row = report["passes"][0]["chains"]["chain"]["sparse"]
            if sum(map(len, dense.rows)) != row["dense_keys"]:
                raise RuntimeError(f"{stem}: {len(dense.rows)} dense curves recorded, not the fitted ones")
            sparse[f"{scenario}/{preset}"] = {**row, "turns": _turns(dense.rows), "damping_ratio": damping_ratio(preset)}
        out["sparse"] = {"rows": sparse, "target_ratio": 0.15, "target_max_error": 1e-3, "target_turns": 1.5}
        modes = {}
        for name, rel, chain in (("fingers (chain5, tail preset)", "paper/fingers_msd_tail.yaml", "chain"),
                                 ("fox tail (Survey, tail preset)", "fox_tail.yaml", "tail")):
            for mode in ("independent", "cascade"):
                config = example(rel)
                config["pipeline"] = [{"pass": "msd", "preset": "tail", "mode": mode}]
                runs = [_apply(config, work) for _ in range(5)]
                last = runs[-1]
                modes[f"{name} / {mode}"] = {
                    "keys": last["totals"]["keys_after"],
                    "msdeval": last["msdeval"]["overall"],
                    "processing_ms": statistics.median(r["timings_s"]["process"] for r in runs) * 1000,
                    "lag_frames": last["passes"][0]["chains"][chain].get("lag_frames"),
                    "warnings": last["warnings"],
                }
        out["cascade_vs_independent"] = modes
    return out


def main() -> None:
    results = {"fps_independence": fps_independence(), "blocking_fps": blocking_fps(), **blender_runs()}
    for preset in ("hair", "tail"):  # the two bouncy presets
        results["sparse"]["rows"][f"whip chain (6 bones, {preset}; pure maths)"] = whip_sparse(preset)
    (ROOT / "bench" / "production.json").write_text(json.dumps(results, indent=2) + "\n")
    f, s, seam = results["fps_independence"], results["sparse"], results["loop_seam"]["seam_error"]
    b = results["blocking_fps"]
    lines = ["# Production follow-through: measured against the targets", "",
             f"`python bench/production.py` ({os.uname().sysname}, Python {sys.version.split()[0]}).", "",
             "| measure | measured | target | met? |", "|---|---|---|---|",
             f"| fps independence, worst RMS 24/30/60 vs 120 fps, `solver: time` (5 scenarios x 4 presets) | "
             f"{f['worst_time_rms_rad']:.2e} rad | <= 1e-3 | {'yes' if f['worst_time_rms_rad'] <= 1e-3 else 'NO'} |",
             f"| same, per-frame recurrence (the paper's), worst RMS 24 vs 120 fps | {f['worst_per_frame_rms_rad']:.2e}"
             " rad | (for contrast) | |",
             f"| fps independence on blocking animation (stepped + linear keys), RMS 24 vs 120 fps, `solver: time` "
             f"(largest swing {b['peak_rad']:.2f} rad) | {b['rms_rad']:.2e} rad | <= 1e-4 | "
             f"{'yes' if b['rms_rad'] <= 1e-4 else 'NO'} |",
             f"| loop seam error, walk loop (value / velocity per frame) | {seam['value']:.1e} / "
             f"{seam['velocity_per_frame']:.1e} | <= 1e-4 | "
             f"{'yes' if max(seam.values()) <= 1e-4 else 'NO'} |"]
    for name, row in s["rows"].items():
        ok = row["key_ratio"] <= 0.15 and row["max_error"] <= 1e-3
        lines.append(f"| sparse keys, {name}: keys / per-frame keys, max error | {row['keys']} / {row['dense_keys']}"
                     f" = {row['key_ratio']:.1%}, {row['max_error']:.2e} | <= 15 %, <= 1e-3 | "
                     f"{'yes' if ok else 'NO'} |")
        per_turn, bouncy = row["keys"] / row["turns"], row["damping_ratio"] < 0.5
        lines.append(f"| sparse keys, {name} (damping ratio {row['damping_ratio']:.2f}): keys / (extrema + end points "
                     f"of the dense curves) | {row['keys']} / {row['turns']} = {per_turn:.2f}x | "
                     + (f"<= 1.5x | {'yes' if per_turn <= 1.5 else 'NO'} |" if bouncy else
                        "(not a bouncy preset: for information) | |"))
    lines += ["", "## Cascade vs independent (msd tail preset; processing = median of 5)", "",
              "| chain / mode | keys | MSDeval | processing ms | lag frames root -> tip |", "|---|---|---|---|---|"]
    for name, row in results["cascade_vs_independent"].items():
        lag = " -> ".join(f"{v:.1f}" for v in (row["lag_frames"] or {}).values() if v is not None) or "-"
        msd = "-" if row["msdeval"] is None else f"{row['msdeval']:.5f}"
        lines.append(f"| {name} | {row['keys']} | {msd} | {row['processing_ms']:.2f} | {lag} |")
    (ROOT / "bench" / "production.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
