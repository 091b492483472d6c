"""Aggregate the workers' raw runs into results (rows, targets) and write results.md. Pure (no bpy)."""

from __future__ import annotations

import math
import statistics
from pathlib import Path

import scenarios

TIMING_KEYS = ("load", "read", "sample", "simulate", "passes", "write_back", "process", "msdeval", "save", "total")

# The targets (2-core machine, medians of >= 5 runs).
TARGETS = {
    "whole_rig_msd_ms": 70.0,
    "whole_rig_msd_speedup": 25.0,  # naive Listing 2 / ours
    "whole_rig_msd_fast_speedup": 8.0,  # FAST-insert add-on loop / ours
    "whole_rig_offset_ms": 15.0,
    "chain5_scenario_ms": 2.0,
    "startup_over_bare_s": 0.15,  # `overlap apply` - bare bpy open + save, cold and warm, both scenes
}


# ----------------------------------------------------------------------------- statistics
def stats(values) -> dict | None:
    values = [float(v) for v in values if v is not None]
    if not values:
        return None
    return {"n": len(values), "mean": statistics.fmean(values),
            "sd": statistics.stdev(values) if len(values) > 1 else 0.0,
            "median": statistics.median(values), "min": min(values), "max": max(values), "runs": values}


def median(s: dict | None) -> float | None:
    return s["median"] if s else None


def ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a is not None and b not in (None, 0.0) else None


def timing_stats(runs: list[dict]) -> dict:
    return {k: stats([r.get(k) for r in runs]) for k in TIMING_KEYS if any(r.get(k) is not None for r in runs)}


def warm_summary(raw: dict) -> dict:
    """A worker's in-process start-up runs (``worker.measure_warm``, seconds) as stats and differences."""
    apply_s, bare = stats(raw["apply_s"]), stats(raw["bare_open_save_s"])
    return {"config": raw["config"], "first_apply_s": raw["first_apply_s"], "apply_s": apply_s,
            "bare_open_save_s": bare, "difference_s": median(apply_s) - median(bare),
            "first_difference_s": raw["first_apply_s"] - median(bare)}


# ----------------------------------------------------------------------------- rows
def config_row(scene: str, name: str, raw: dict, bake: dict | None) -> dict:
    meta = scenarios.BY_CONFIG.get(name)
    ours_t = timing_stats([r["timings_s"] for r in raw["ours"]])
    naive = stats([r["process_s"] for r in raw["naive"]])
    fast = stats([r["process_s"] for r in raw.get("fast", [])])
    bake_s = stats([r["seconds"] for r in bake["runs"]]) if bake else None
    process = median(ours_t.get("process"))
    row = {
        "scene": scene, "config": name,
        "scenario": meta.scenario if meta else name, "mode": meta.mode if meta else name,
        "preset": meta.preset if meta else "", "n": len(raw["ours"]),
        "chains": raw.get("chains"), "frame_range": raw.get("frame_range"), "fcurves": raw.get("fcurves"),
        "fcurves_changed": raw["ours"][0].get("channels_changed") if raw["ours"] else None,
        "keys": stats([r["keys_after"] for r in raw["ours"]]),
        "keys_before": raw["ours"][0]["keys_before"] if raw["ours"] else None,
        "msdeval": stats([r["msdeval"] for r in raw["ours"]]),
        "timings_s": ours_t,
        "naive": {"process_s": naive, "load_s": stats([r["load_s"] for r in raw["naive"]]),
                  "keys": stats([r["keys_after"] for r in raw["naive"]]),
                  "max_abs_diff_vs_ours": raw.get("ours_vs_naive_max_abs")} if raw["naive"] else None,
        "fast": {"process_s": fast, "keys": stats([r["keys_after"] for r in raw["fast"]]),
                 "keys_max_abs_diff_vs_naive": raw.get("fast_vs_naive_keys_max_abs")} if fast else None,
        "bake": ({"seconds": bake_s, "keys": stats([r["keys"] for r in bake["runs"]]),
                  "fcurves": bake["runs"][0]["fcurves"] if bake["runs"] else None,
                  "bones": len(bake["bones"]), "frame_range": bake["frame_range"]} if bake else None),
        "ratios": {"ours_over_naive": ratio(process, median(naive)), "ours_over_fast": ratio(process, median(fast)),
                   "ours_over_bake": ratio(process, median(bake_s)),
                   "ours_over_paper": ratio(process, meta.paper.time_s) if meta else None},
        "peak_rss_mb": raw.get("peak_rss_mb"),
        "warnings": raw.get("warnings", []),
    }
    if meta:
        row["paper"] = {"keys": meta.paper.keys, "msdeval": meta.paper.msdeval, "time": meta.paper.time,
                        "time_s": meta.paper.time_s}
    return row


def scene_rows(scene: str, raw: dict) -> list[dict]:
    bakes = raw.get("bakes", {})
    rows = []
    for name, cfg in raw.get("configs", {}).items():
        meta = scenarios.BY_CONFIG.get(name)
        bake = bakes.get(meta.scenario) if meta else bakes.get(name)
        rows.append(config_row(scene, name, cfg, bake))
    return rows


# ----------------------------------------------------------------------------- targets
def evaluate_targets(results: dict) -> list[dict]:
    out = []

    def add(name, what, measured, limit, op, detail):
        met = None if measured is None else (measured <= limit if op == "<=" else measured >= limit)
        out.append({"name": name, "target": f"{what} {op} {limit:g}", "measured": measured, "limit": limit,
                    "met": met, "detail": detail})

    whole = {r["config"]: r for r in results.get("whole_rig", [])}
    msd = whole.get("whole_rig_msd")
    offset = whole.get("whole_rig_offset")
    if msd:
        p = median(msd["timings_s"].get("process"))
        add("whole_rig_msd_ms", "whole-rig MSD processing (read+sample+simulate+write) [ms]",
            p * 1e3 if p is not None else None, TARGETS["whole_rig_msd_ms"], "<=",
            f"{msd['fcurves_changed']} rotation F-Curves simulated x {msd['frame_range'][1] - msd['frame_range'][0] + 1}"
            f" frames ({msd['fcurves']} read), median of "
            f"{msd['n']} runs")
        speedup = ratio(median(msd["naive"]["process_s"]), p) if msd.get("naive") else None
        add("whole_rig_msd_speedup", "whole-rig MSD: naive Listing 2 / ours [x]", speedup,
            TARGETS["whole_rig_msd_speedup"], ">=",
            f"naive median {_ms(median(msd['naive']['process_s']))} ms vs ours {_ms(p)} ms, same run"
            if msd.get("naive") else "naive not run")
        fast = msd.get("fast")
        add("whole_rig_msd_fast_speedup", "whole-rig MSD: FAST-insert loop / ours [x]",
            ratio(median(fast["process_s"]), p) if fast else None, TARGETS["whole_rig_msd_fast_speedup"], ">=",
            f"FAST-insert median {_ms(median(fast['process_s']))} ms vs ours {_ms(p)} ms, same run; keys "
            f"max abs(FAST − Listing 2) {_g(fast['keys_max_abs_diff_vs_naive'])}" if fast else "FAST loop not run")
    if offset:
        p = median(offset["timings_s"].get("process"))
        add("whole_rig_offset_ms", "whole-rig offset processing [ms]", p * 1e3 if p is not None else None,
            TARGETS["whole_rig_offset_ms"], "<=",
            f"{offset['fcurves_changed']} F-Curves shifted ({offset['fcurves']} read), median of {offset['n']} runs")
    chain5 = results.get("chain5_targets") or {}
    if chain5:
        worst = max(chain5, key=lambda k: chain5[k]["process"]["median"])
        add("chain5_scenario_ms", "slowest paper scenario on the 5-bone chain, processing [ms]",
            chain5[worst]["process"]["median"] * 1e3, TARGETS["chain5_scenario_ms"], "<=",
            f"{worst}, median of {chain5[worst]['process']['n']} runs")
    for scene, cli in ((results.get("cli") or {}).get("scenes") or {}).items():
        add(f"startup_cold_{scene}_s", f"`overlap apply` − bare bpy open+save, {scene}, cold, with bytecode [s]",
            cli["difference_s"], TARGETS["startup_over_bare_s"], "<=",
            f"a process each: overlap apply {cli['overlap_apply_s']['median']:.3f} s vs bare "
            f"{cli['bare_open_save_s']['median']:.3f} s, medians of {cli['overlap_apply_s']['n']} interleaved runs "
            f"(no bytecode: {cli['difference_no_bytecode_s']:+.3f} s"
            + (f"; baseline tree: {cli['difference_baseline_s']:+.3f} s" if "difference_baseline_s" in cli else "")
            + ")")
    for scene, warm in (results.get("warm") or {}).items():
        add(f"startup_warm_{scene}_s", f"`apply` − bare open+save, {scene}, warm (in-process) [s]",
            warm["difference_s"], TARGETS["startup_over_bare_s"], "<=",
            f"later applies {warm['apply_s']['median']:.3f} s vs bare {warm['bare_open_save_s']['median']:.3f} s, "
            f"medians of {warm['apply_s']['n']}; the first apply in the process {warm['first_apply_s']:.3f} s "
            f"({warm['first_difference_s']:+.3f} s)")
    return out


# ----------------------------------------------------------------------------- markdown
def _g(x: float | None) -> str:
    return "–" if x is None else f"{x:.2g}"


def _ms(seconds: float | None) -> str:
    if seconds is None:
        return "–"
    ms = seconds * 1e3
    return f"{ms:.3g}" if ms < 100 else f"{ms:,.0f}"


def _pm(s: dict | None, scale: float = 1.0, digits: str = ".3g", unit: str = "") -> str:
    if not s:
        return "–"
    mean, sd = s["mean"] * scale, s["sd"] * scale
    return f"{mean:{digits}} ± {sd:{digits}}{unit}"


def _keys(s: dict | None) -> str:
    if not s:
        return "–"
    return f"{s['mean']:,.0f} ± {s['sd']:.0f}" if s["sd"] else f"{s['mean']:,.0f}"


def _msd(s: dict | None) -> str:
    if not s:
        return "–"
    return f"{s['mean']:.4f} ± {s['sd']:.4f}" if s["mean"] >= 1e-4 else f"{s['mean']:.2e} ± {s['sd']:.1e}"


def _time_ms(s: dict | None) -> str:
    if not s:
        return "–"
    return f"{_ms(s['mean'])} ± {_ms(s['sd'])} ms"


def _ratio(r: float | None) -> str:
    if r is None:
        return "–"
    if r >= 1:
        return f"{r:.3g} ({r:.3g}x slower)"
    return f"{r:.2g} ({1 / r:,.0f}x faster)" if 1 / r >= 10 else f"{r:.2g} ({1 / r:.2g}x faster)"


def _join_runs(rows: list[dict], field: str) -> dict | None:
    values = [v for r in rows for v in ((r.get(field) or {}).get("runs") or [])]
    return stats(values)


def _join_time(rows: list[dict]) -> dict | None:
    return stats([v for r in rows for v in ((r["timings_s"].get("process") or {}).get("runs") or [])])


TABLE_HEAD = ("| Mode / Preset | Scenario | n | Keys (ours) | Keys (paper) | MSDeval (ours) | MSDeval (paper) "
              "| Time, ours (processing) | Time (paper) | ours/paper | Naive listing | ours/naive | Bake (NLA) "
              "| ours/bake |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")


def table5(rows: list[dict]) -> str:
    """The paper's Table 5 layout: a mode row (aggregate over its sub-rows' runs), then one row per preset."""
    lines = [TABLE_HEAD]
    for mode in scenarios.MODES:
        group = [r for r in rows if r["mode"] == mode]
        if not group:
            continue
        paper = scenarios.PAPER_MODE[mode]
        scen = " / ".join(dict.fromkeys(r["scenario"] for r in group))
        t = _join_time(group)
        lines.append(f"| **{mode}** | {scen} | {sum(r['n'] for r in group)} | **{_keys(_join_runs(group, 'keys'))}** "
                     f"| {paper.keys} | **{_msd(_join_runs(group, 'msdeval'))}** | {paper.msdeval} "
                     f"| **{_time_ms(t)}** | {paper.time} | {_ratio(ratio(median(t), paper.time_s))} | | | | |")
        for r in group:
            naive = r.get("naive") or {}
            bake = r.get("bake") or {}
            lines.append(
                f"| &nbsp;&nbsp;, {r['preset']} | {r['scenario']} | {r['n']} | {_keys(r['keys'])} "
                f"| {r['paper']['keys']} | {_msd(r['msdeval'])} | {r['paper']['msdeval']} "
                f"| {_time_ms(r['timings_s'].get('process'))} | {r['paper']['time']} "
                f"| {_ratio(r['ratios']['ours_over_paper'])} | {_time_ms(naive.get('process_s'))} "
                f"| {_ratio(r['ratios']['ours_over_naive'])} | {_time_ms(bake.get('seconds'))} "
                f"| {_ratio(r['ratios']['ours_over_bake'])} |")
    bakes = {}
    for r in rows:
        if r.get("bake"):
            bakes.setdefault(r["scenario"], r["bake"])
    for scen, bake in bakes.items():
        b = scenarios.PAPER_BAKE
        paper = (b.keys, b.time) if scen == "Quick Bow & Rise" else ("–", "–")
        lines.append(f"| **Baking (NLA)** | {scen} | {bake['seconds']['n']} | {_keys(bake['keys'])} | {paper[0]} | n/a "
                     f"| n/a | {_time_ms(bake['seconds'])} | {paper[1]} "
                     f"| {_ratio(ratio(median(bake['seconds']), b.time_s)) if scen == 'Quick Bow & Rise' else '–'} "
                     "| | | | |")
    return "\n".join(lines)


def breakdown(rows: list[dict]) -> str:
    head = ("| config | F-Curves | load | read | sample | simulate | write-back | **processing** | msdeval | save "
            "| total (load…save) | peak RSS |\n|---|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        t = r["timings_s"]
        cells = [_ms(median(t.get(k))) for k in ("load", "read", "sample", "simulate", "write_back")]
        rss = f"{r['peak_rss_mb']:.0f} MB" if r.get("peak_rss_mb") else "–"
        lines.append(f"| {r['config']} | {r['fcurves']} | " + " | ".join(cells)
                     + f" | **{_ms(median(t.get('process')))}** | {_ms(median(t.get('msdeval')))} "
                       f"| {_ms(median(t.get('save')))} | {_ms(median(t.get('total')))} | {rss} |")
    return "\n".join(lines)


def whole_rig_table(rows: list[dict]) -> str:
    head = ("| run | F-Curves | keys before → after | ours: processing (median) | read | sample | simulate "
            "| write-back | naive Listing 2 (median) | naive / ours | FAST-insert loop (median) | FAST / ours "
            "| bake (NLA, median) | bake / ours | max abs(ours − naive) |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        t = r["timings_s"]
        naive = r.get("naive") or {}
        bake = r.get("bake") or {}
        p = median(t.get("process"))
        nv = median(naive.get("process_s"))
        fs = median((r.get("fast") or {}).get("process_s"))
        bk = median(bake.get("seconds"))
        diff = naive.get("max_abs_diff_vs_ours")
        lines.append(
            f"| {r['config']} | {r['fcurves']} ({r['fcurves_changed']} changed) | {r['keys_before']:,} → "
            f"{median(r['keys']):,.0f} | **{_ms(p)} ms** "
            f"| {_ms(median(t.get('read')))} | {_ms(median(t.get('sample')))} | {_ms(median(t.get('simulate')))} "
            f"| {_ms(median(t.get('write_back')))} | {_ms(nv)} ms | {_x(ratio(nv, p))} | {_ms(fs)} ms "
            f"| {_x(ratio(fs, p))} | {_ms(bk)} ms | {_x(ratio(bk, p))} | {_g(diff)} |")
    return "\n".join(lines)


def _x(r: float | None) -> str:
    return "–" if r is None else f"{r:,.1f}x"


def targets_table(targets: list[dict]) -> str:
    lines = ["| target | measured | met? | how |", "|---|---|---|---|"]
    for t in targets:
        measured = "–" if t["measured"] is None else f"{t['measured']:.3g}"
        met = {True: "**yes**", False: "**NO**", None: "not measured"}[t["met"]]
        lines.append(f"| {t['target']} | {measured} | {met} | {t['detail']} |")
    return "\n".join(lines)


def stat_line(s: dict | None, unit: str = "s") -> str:
    if not s:
        return "–"
    return f"median {s['median']:.3f} {unit} (mean {s['mean']:.3f} ± {s['sd']:.3f}, n={s['n']})"


def verdict(difference: float, limit: float = TARGETS["startup_over_bare_s"]) -> str:
    """``met`` or ``missed: +0.213 s`` for a start-up difference against its limit (seconds)."""
    return "met" if difference <= limit else f"missed: {difference:+.3f} s"


def before_after_lines(cli: dict) -> list[str]:
    """With ``--baseline-src``: each cold start-up of the baseline tree (before) and this one (after), same rounds."""
    scenes, commands = cli.get("scenes") or {}, cli.get("commands") or {}
    if not cli.get("baseline_src"):
        return []
    limit = TARGETS["startup_over_bare_s"]
    lines = [f"### Before / after: `{cli['baseline_src']}` (before) against this tree (after), same interleaved rounds",
             "", f"`overlap apply` − bare `import bpy` + open + save, cold, with bytecode (target ≤ {limit:g} s). Medians, "
             "seconds; *after / before* of the whole commands' wall time.", "",
             "| scene | bare | before: apply | **before − bare** | after: apply | **after − bare** | after / before "
             f"| ≤ {limit:g} s |", "|---|---|---|---|---|---|---|---|"]
    for scene, c in scenes.items():
        before, after, bare = (median(c[k]) for k in ("overlap_apply_baseline_s", "overlap_apply_s", "bare_open_save_s"))
        lines.append(f"| {scene} | {bare:.3f} | {before:.3f} | **{before - bare:+.3f}** | {after:.3f} | "
                     f"**{after - bare:+.3f}** | {after / before:.2f} | {verdict(after - bare)} |")
    if commands:
        python = median(commands["python_s"])
        lines += ["", f"Commands that open no file or only read one, beside `python -P -c pass` ({python:.3f} s): "
                  "*− python* is what overlap adds to a bare interpreter.", "",
                  "| command | before | before − python | after | after − python | after / before |",
                  "|---|---|---|---|---|---|"]
        for name, shown in commands["commands"].items():
            before, after = median(commands[f"{name}_baseline_s"]), median(commands[f"{name}_s"])
            lines.append(f"| `{_short(shown)}` | {before:.3f} | {before - python:+.3f} | {after:.3f} | "
                         f"{after - python:+.3f} | {after / before:.2f} |")
    return lines + [""]


def _short(command: str) -> str:
    """A command line with its folders left out (``overlap check chain5_offset.yaml cli-chain5.blend``)."""
    return " ".join(Path(w).name if "/" in w else w for w in command.split()).replace("python -m overlap_cli", "overlap")


def commands_lines(cli: dict) -> list[str]:
    """The cold start-up of ``--help``, ``presets`` and ``check`` of an up-to-date file (``measure_commands``)."""
    commands = cli.get("commands")
    if not commands:
        return []
    python = median(commands["python_s"])
    lines = ["Commands, cold (a process each, with bytecode, interleaved with `python -P -c pass`, "
             f"{python:.3f} s): `check` of the first scene's apply output, which is up to date. Medians, seconds.", "",
             "| command | wall | − python |", "|---|---|---|"]
    lines += [f"| `{_short(shown)}` | {median(commands[f'{name}_s']):.3f} | {median(commands[f'{name}_s']) - python:+.3f} |"
              for name, shown in commands["commands"].items()]
    return lines + [""]


def startup_section(results: dict) -> list[str]:
    """Cold (a process per run) and warm (in the worker) ``overlap apply`` against bare bpy open + save."""
    cold = (results.get("cli") or {}).get("scenes") or {}
    warm = results.get("warm") or {}
    if not cold and not warm:
        return []
    lines = ["## `overlap apply` start-up vs bare bpy open + save", "",
             "Cold: wall time of a fresh process per run, `overlap apply CONFIG -i FILE -o … --report … -q` against "
             "`python -c \"import bpy; bpy.ops.wm.open_mainfile(…); bpy.ops.wm.save_as_mainfile(…)\"` of the same "
             "file, interleaved. *With bytecode*: overlap_cli compiled first "
             f"(`{(results.get('cli') or {}).get('compileall', 'python -m compileall -q overlap_cli')}`) and "
             "PYTHONDONTWRITEBYTECODE unset, as in a real install; *no bytecode*: a copy without .pyc files and "
             "PYTHONDONTWRITEBYTECODE=1, so every run compiles overlap_cli. Warm: in one process (the scene's "
             "worker, before anything else), `load_config` + `commands.apply.apply` (open, process, save, report) against "
             "an in-process `open_mainfile` + `save_as_mainfile`; the first apply of the process is apart from "
             "the later ones. Medians, seconds.", "",
             "| scene | config | cold: overlap apply | cold: bare | **cold − bare** | cold, no bytecode − bare "
             "| warm: first apply | warm: later applies | warm: bare | **warm − bare** |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for scene in dict.fromkeys([*cold, *warm]):
        c, w = cold.get(scene) or {}, warm.get(scene) or {}
        config = Path(c.get("config") or w.get("config") or "?").name
        cells = ([f"{median(c['overlap_apply_s']):.3f}", f"{median(c['bare_open_save_s']):.3f}",
                  f"**{c['difference_s']:+.3f}**", f"{c['difference_no_bytecode_s']:+.3f}"] if c else ["–"] * 4)
        cells += ([f"{w['first_apply_s']:.3f}", f"{median(w['apply_s']):.3f}", f"{median(w['bare_open_save_s']):.3f}",
                   f"**{w['difference_s']:+.3f}**"] if w else ["–"] * 4)
        lines.append(f"| {scene} | `{config}` | " + " | ".join(cells) + " |")
    cli = results.get("cli") or {}
    runs = {**{f"{scene} {key}": codes for scene, c in cold.items() for key, codes in c["exit_codes"].items()},
            **{key: codes for key, codes in (cli.get("commands") or {}).get("exit_codes", {}).items()}}
    failed = {key: sorted(set(codes)) for key, codes in runs.items() if set(codes) != {0}}
    lines.append("" if not failed else f"\n**Non-zero exit codes**: {failed}")
    return lines + [""] + commands_lines(cli) + before_after_lines(cli)


def startup_markdown(results: dict) -> str:
    """startup.md: ``run.py --startup``'s targets and cold start-ups."""
    env, start = results["environment"], results.get("startup") or {}
    return "\n".join([
        "# overlap benchmark — start-up", "",
        f"Blender {env['blender']} (pip bpy), Python {env['python']}, {env['cpus']} CPUs, {env['platform']}; "
        f"{results['created']}; `{results['command']}`; overlap_cli from `{env['overlap_cli']}`. "
        f"{results['plan']['cli_runs']} interleaved rounds after one untimed round.", "",
        "## Targets", "", targets_table(results["targets"]), "",
        "## Process start and `import bpy`", "",
        f"- `python -c pass`: {stat_line(start.get('python_s'))}",
        f"- `python -c \"import bpy\"`: {stat_line(start.get('import_bpy_s'))}",
        f"- `python -c \"import overlap_cli.commands.apply\"` (bpy + overlap): {stat_line(start.get('import_jobs_s'))}",
        "", *startup_section(results)])


def insert_scaling_lines(rows: list[dict] | None) -> list[str]:
    """Why Listing 2 is quadratic: ``baselines.insert_scaling`` (seconds per n keys) and the exponent between."""
    if not rows or len(rows) < 2:
        return []
    lines = ["## Why Listing 2 is quadratic", "",
             "Keying frames 1..n of an empty F-Curve (medians): a plain `keyframe_points.insert` recalculates "
             "the handles of the whole curve (Blender's `insert_vert_fcurve` calls `BKE_fcurve_handles_recalc` "
             "unless the flag is FAST), so n inserts cost O(n²); with `options={'FAST'}` and one `update()` the "
             "handles are recalculated once. Both still re-allocate and copy the key array for every new key "
             "(`insert_bezt_fcurve`), a cheaper O(n) per insert. Exponent e: time ∝ nᵉ between the first and the "
             "last count.", "",
             "| keys | plain insert | FAST insert + update() | plain / FAST |", "|---|---|---|---|"]
    lines += [f"| {r['keys']:,} | {_ms(r['plain_s'])} ms | {_ms(r['fast_s'])} ms | {_x(ratio(r['plain_s'], r['fast_s']))} |"
              for r in rows]
    a, b = rows[0], rows[-1]
    grow = math.log(b["keys"] / a["keys"])
    lines += ["", f"Exponent e, {a['keys']} → {b['keys']} keys: plain {math.log(b['plain_s'] / a['plain_s']) / grow:.2f}, "
                  f"FAST {math.log(b['fast_s'] / a['fast_s']) / grow:.2f}.", ""]
    return lines


def markdown(results: dict) -> str:
    env = results["environment"]
    plan = results["plan"]
    out = [
        "# overlap benchmark — results",
        "",
        f"Blender {env['blender']} (pip bpy), Python {env['python']}, {env['cpus']} CPUs, {env['platform']}; "
        f"{results['created']}; `{results['command']}`; overlap_cli from `{env['overlap_cli']}`.",
        "",
        f"Protocol: every configuration once untimed (warm-up), then n = {plan['runs']} measured runs (the paper's "
        f"n); ours and the naive listing alternate run by run in one Blender process per scene. Targets use "
        f"medians of {plan['target_runs']} runs. Times are seconds on this machine (shared, noisy: compare the "
        "ratios, which are measured in the same run). *Processing* = the report's `timings_s.process`: everything "
        "between loading and saving (read + passes (sample + simulate) + write-back, and the report's bookkeeping).",
        "",
        "## Targets",
        "",
        targets_table(results["targets"]),
        "",
    ]
    for scene, title in (("chain5", "5-bone chain (`examples/scenes.py` build_chain5, the configs in "
                                    "`examples/paper/` unchanged)"),
                         ("rigify", "rigify human rig (`examples/rigify_scene.py`: ~700 bones, 'Perform' on ~150 "
                                    "controls), the same configs on explicit control-bone chains")):
        rows = [r for r in results["rows"] if r["scene"] == scene]
        if not rows:
            continue
        info = results["scenes"].get(scene, {})
        out += [f"## Table 5 reproduction — {title}", "",
                f"{len(info.get('bones', [])) or '?'} bones, {info.get('fcurves', '?')} F-Curves, "
                f"{info.get('keys', '?')} keys in the scene's action(s). Paper figures are the paper's Tables 4–5 "
                "(Snow v2, Blender 4.1 add-on, their machine); the paper's MSDeval is against an animator's reference, "
                "ours against the scene builder's scripted reference (examples/README.md): compare the trends, not "
                "the digits.", ""]
        if scene == "rigify":
            out += ["Chains: " + "; ".join(f"{s}: " + ", ".join(f"`{c}` = {' → '.join(b)}" for c, b in ch.items())
                                           for s, ch in scenarios.RIGIFY_CHAINS.items() if s != "Impact Reaction")
                    + "; Impact Reaction: spine + both arms.", ""]
        out += [table5(rows), "", "Time broken down (medians, ms):", "", breakdown(rows), ""]
    whole = results.get("whole_rig") or []
    if whole:
        info = results["scenes"].get("rigify", {})
        out += ["## Whole rig (rigify)", "",
                f"Every keyed control ({len(info.get('keyed_bones', []))} bones) in "
                f"{whole[0]['chains'] and len(whole[0]['chains'])} chains along the hierarchy. `whole_rig_msd`: "
                "msd (hair) on every rotation channel over 250 frames; `whole_rig_offset`: linear offset (2 frames) "
                "on every transform channel. Bake: `nla.bake` of the same bones, visual keying, every frame.", "",
                whole_rig_table(whole), "",
                "Time broken down (medians, ms):", "", breakdown(whole), ""]
    start = results.get("startup") or {}
    out += ["## Process start and `import bpy`", "",
            f"- `python -c pass`: {stat_line(start.get('python_s'))}",
            f"- `python -c \"import bpy\"`: {stat_line(start.get('import_bpy_s'))}",
            f"- `python -c \"import overlap_cli.commands.apply\"` (bpy + overlap): {stat_line(start.get('import_jobs_s'))}",
            f"- in-process `overlap_cli.blend.IMPORT_BPY_S`: {start.get('import_bpy_inprocess_s') and round(start['import_bpy_inprocess_s'], 3)} s",
            ""]
    out += startup_section(results)
    diffs = [(r["scene"], r["config"], (r.get("naive") or {}).get("max_abs_diff_vs_ours"),
              (r.get("fast") or {}).get("keys_max_abs_diff_vs_naive")) for r in results["rows"] + whole if r.get("naive")]
    if diffs:
        out += ["## Baselines compute the same curves", "",
                "Max |ours − naive| over every chain channel and frame of the range (radians / Blender units). "
                "The naive MSD does not make quaternions unit length or unwrap Euler angles (the paper's listing "
                "does neither), so on quaternion rigs the two differ by that normalisation. FAST − Listing 2: max "
                "difference over every key's frame, value and both handles (msd configs; inf = key counts differ).",
                "", "| scene | config | max abs(ours − naive) | max abs(FAST − Listing 2), keys |", "|---|---|---|---|"]
        out += [f"| {s} | {c} | {_g(d)} | {_g(f)} |" for s, c, d, f in diffs]
        out += [""]
    out += insert_scaling_lines(results.get("insert_scaling"))
    if results.get("plots"):
        out += ["## Curves", ""] + [f"![{p['title']}]({p['path']})" for p in results["plots"]] + [""]
    notes = results.get("notes") or []
    if notes:
        out += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    return "\n".join(out)


def finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)
