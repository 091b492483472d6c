"""The paper's experiment as a benchmark: ``python bench/run.py [--quick] [options]`` (``make bench``).

Runs the paper's Table 3 scenarios (the configs in ``examples/paper/``) on the
5-bone chain and on a rigify rig, the naive listings, the FAST-insert MSD loop and a
conventional NLA bake on the same scenes, a whole-rig MSD and offset run,
process-start / ``import bpy`` timings and the ``overlap apply`` start-up (cold: a
process each, with overlap_cli's bytecode compiled first; warm: in the workers) on
both scenes and the start-up of ``overlap --help``, ``presets`` and ``check`` of an
up-to-date file, then writes ``results.json`` and ``results.md`` (and curve PNGs in
``bench/out/``). ``--startup`` measures only the start-ups (``startup.json``,
``startup.md``); ``--baseline-src DIR`` times another overlap_cli tree's commands in
the same interleaved rounds (before / after). See ``bench/README.md``.

Every Blender measurement runs in a child process (``worker.py``, one per scene) of
the interpreter running this script, so ``$(BIN)/python bench/run.py`` measures
that venv's bpy. This script itself never imports bpy.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT))

import scenarios  # noqa: E402
import tables  # noqa: E402

SCHEMA = "overlap.bench/1"
# The `overlap apply` start-up runs (cold: a process each; warm: in the scene's worker).
CHAIN5_CLI_CONFIG = ROOT / "examples" / "chain5_offset.yaml"  # the bundled 5-bone example
RIGIFY_CLI_CONFIG = "impact_msd_body_offset_linear"  # a paper scenario on rigify (spine + arms: msd body, offset)
NOTES = (
    "Baking rows: `nla.bake` keys every location, rotation and scale channel of the baked bones at every frame "
    "(9 F-Curves per Euler bone, 10 per quaternion bone), hence 5,400 keys for 5 bones x 120 frames; the paper's "
    "204 suggests fewer channels or cleaned curves. In a baking row the ours/paper column compares this machine's "
    "bake with the paper's 32 s.",
    "Walk Cycle Arm Swing gets 50 keys on the 5-bone chain, not 28: its 4 keys make 3 transitions per bone, each "
    "getting 2 overshoot keys (20 + 30); the paper's 28 is for 4 transitions in all (Abrupt Head Turn gives 28 here).",
    "Keys on the rigify rig count every key of the chains' channels (every quaternion component, location where "
    "keyed): not comparable with the paper's 5-bone counts.",
    "Processing includes reading the chains' channels, the backup kept for `overlap reset` and writing back; the "
    "naive listings do neither read-back nor backup, so they are the cheaper job.",
)


def _header(python: str, version: str, argv) -> dict:
    """A results file's schema, creation time and the command that made it."""
    return {"schema": SCHEMA, "created": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
            "command": shlex.join([Path(python).name, "bench/run.py", *(argv if argv is not None else sys.argv[1:])])}


def _environment(python: str, version: str) -> dict:
    """Where a run ran: Blender, Python, the machine."""
    return {"blender": version, "python": platform.python_version(), "executable": python, "cpus": os.cpu_count(),
            "platform": platform.platform()}


def log(message: str) -> None:
    print(f"bench: {message}", file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- subprocesses
def child_env(overlap_src: Path | None) -> dict:
    env = dict(os.environ)
    if overlap_src is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(overlap_src), *filter(None, [env.get("PYTHONPATH")])])
    return env


def run_child(cmd: list[str], env: dict, log_path: Path, what: str) -> None:
    with open(log_path, "ab") as sink:
        sink.write(f"\n$ {shlex.join(cmd)}\n".encode())
        sink.flush()
        code = subprocess.call(cmd, stdout=sink, stderr=sink, env=env, cwd=ROOT)
    if code != 0:
        tail = log_path.read_text(errors="replace").splitlines()[-15:]
        raise SystemExit(f"bench: {what} failed (exit {code}); last lines of {log_path}:\n" + "\n".join(tail))


def wall(cmd: list[str], env: dict) -> tuple[float, int]:
    started = time.perf_counter()
    code = subprocess.call(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=ROOT)
    return time.perf_counter() - started, code


def blender_version(python: str, env: dict) -> str:
    out = subprocess.run([python, "-c", "import bpy, sys; sys.stdout.write(bpy.app.version_string); sys.stdout.flush();"
                          " import os; os._exit(0)"], capture_output=True, text=True, env=env, cwd=ROOT)
    if out.returncode != 0 or not out.stdout:
        raise SystemExit(f"bench: cannot import bpy with {python}: {out.stderr.strip()[-500:]}")
    return out.stdout.strip().splitlines()[-1]


def overlap_command(python: str) -> list[str]:
    script = Path(python).with_name("overlap")
    return [str(script)] if script.exists() else [python, "-m", "overlap_cli"]


# ----------------------------------------------------------------------------- steps
def interleaved(cmds: dict[str, tuple[list[str], dict]], runs: int) -> dict:
    """Wall seconds of each ``{key: (command, env)}``, in turn, ``runs`` rounds after one untimed round (file
    cache): ``{key: tables.stats}`` plus ``exit_codes``."""
    for cmd, env in cmds.values():
        wall(cmd, env)
    times = {k: [] for k in cmds}
    codes = {k: [] for k in cmds}
    for _ in range(runs):
        for key, (cmd, env) in cmds.items():
            seconds, code = wall(cmd, env)
            times[key].append(seconds)
            codes[key].append(code)
    return {**{k: tables.stats(v) for k, v in times.items()}, "exit_codes": codes}


def measure_startup(python: str, env: dict, runs: int) -> dict:
    """Subprocess wall seconds of an empty Python, ``import bpy`` and ``import overlap_cli.commands.apply`` (``-P``: not
    the current folder's overlap_cli)."""
    return interleaved({"python_s": ([python, "-P", "-c", "pass"], env),
                        "import_bpy_s": ([python, "-P", "-c", "import bpy"], env),
                        "import_jobs_s": ([python, "-P", "-c", "import overlap_cli.commands.apply"], env)}, runs)


def overlap_package(python: str, env: dict) -> Path:
    """The overlap_cli folder the children import, found without importing it (no bpy)."""
    out = subprocess.run([python, "-P", "-c", "import importlib.util, sys; sys.stdout.write("
                          "importlib.util.find_spec('overlap_cli').submodule_search_locations[0])"],
                         capture_output=True, text=True, env=env, cwd=ROOT)
    if out.returncode != 0 or not out.stdout:
        raise SystemExit(f"bench: cannot find overlap_cli with {python}: {out.stderr.strip()[-500:]}")
    return Path(out.stdout)


def bytecode_envs(python: str, env: dict, package: Path, tmp: Path) -> dict:
    """Compile ``package`` (a real install has bytecode; PYTHONDONTWRITEBYTECODE=1 here means none is written
    otherwise) and return the subprocess environments: ``bytecode`` (PYTHONDONTWRITEBYTECODE unset) and
    ``no_bytecode`` (a copy of ``package`` without .pyc first on PYTHONPATH, PYTHONDONTWRITEBYTECODE=1)."""
    compile_cmd = [python, "-m", "compileall", "-q", str(package)]
    if subprocess.call(compile_cmd, env=env, cwd=ROOT) != 0:
        raise SystemExit(f"bench: {shlex.join(compile_cmd)} failed")
    copy = tmp / "no-bytecode"
    shutil.rmtree(copy, ignore_errors=True)
    shutil.copytree(package, copy / "overlap_cli", ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "presets").symlink_to(package.parent / "presets")
    with_bytecode = {k: v for k, v in env.items() if k != "PYTHONDONTWRITEBYTECODE"}
    without = dict(env, PYTHONDONTWRITEBYTECODE="1",
                   PYTHONPATH=os.pathsep.join([str(copy), *filter(None, [env.get("PYTHONPATH")])]))
    return {"bytecode": with_bytecode, "no_bytecode": without, "compileall": shlex.join(compile_cmd),
            "no_bytecode_copy": str(copy)}


def baseline_env(python: str, envs: dict, baseline: Path) -> dict:
    """The "with bytecode" environment with another tree's overlap_cli first on PYTHONPATH (compiled first):
    ``baseline`` holds ``overlap_cli/`` and ``presets/``, as ``--overlap-src``'s folder."""
    env = envs["bytecode"]
    compile_cmd = [python, "-m", "compileall", "-q", str(baseline / "overlap_cli")]
    if subprocess.call(compile_cmd, env=env, cwd=ROOT) != 0:
        raise SystemExit(f"bench: {shlex.join(compile_cmd)} failed")
    return dict(env, PYTHONPATH=os.pathsep.join([str(baseline), *filter(None, [env.get("PYTHONPATH")])]))


def measure_cli(python: str, envs: dict, scene: str, config: Path, blend: Path, tmp: Path, runs: int) -> dict:
    """Cold start-up on one scene, wall seconds: ``overlap apply CONFIG`` in a fresh process, with and without
    overlap_cli's bytecode (and the ``baseline`` tree's, when given), vs a fresh bare ``import bpy`` + open + save
    of the same file, interleaved."""
    out_blend, bare_blend = tmp / f"cli-{scene}.blend", tmp / f"bare-{scene}.blend"
    ours = overlap_command(python) + ["apply", str(config), "-i", str(blend), "-o", str(out_blend),
                                      "--report", str(tmp / f"cli-{scene}.report.json"), "-q"]
    bare = [python, "-c", f"import bpy; bpy.ops.wm.open_mainfile(filepath={str(blend)!r}); "
                          f"bpy.ops.wm.save_as_mainfile(filepath={str(bare_blend)!r})"]
    cmds = {"overlap_apply_s": (ours, envs["bytecode"]), "bare_open_save_s": (bare, envs["bytecode"]),
            "overlap_apply_no_bytecode_s": (ours, envs["no_bytecode"])}
    if "baseline" in envs:
        cmds["overlap_apply_baseline_s"] = (ours, envs["baseline"])
    result = interleaved(cmds, runs)
    bare_s = tables.median(result["bare_open_save_s"])
    result.update(config=str(config), blend=str(blend), output=str(out_blend), overlap_command=shlex.join(ours),
                  bare_command=shlex.join(bare), difference_s=tables.median(result["overlap_apply_s"]) - bare_s,
                  difference_no_bytecode_s=tables.median(result["overlap_apply_no_bytecode_s"]) - bare_s)
    if "baseline" in envs:
        result["difference_baseline_s"] = tables.median(result["overlap_apply_baseline_s"]) - bare_s
    return result


def measure_commands(python: str, envs: dict, config: Path, up_to_date: Path, runs: int) -> dict:
    """Cold wall seconds of ``overlap --help``, ``overlap presets`` and ``overlap check CONFIG FILE`` of a file
    ``up_to_date`` with ``config`` (and the ``baseline`` tree's, when given) beside ``python -P -c pass``,
    interleaved: what a command costs before it does its work."""
    overlap = overlap_command(python)
    commands = {"help": ["--help"], "presets": ["presets"], "check": ["check", str(config), str(up_to_date)]}
    cmds = {"python_s": ([python, "-P", "-c", "pass"], envs["bytecode"])}
    for name, args in commands.items():
        cmds[f"{name}_s"] = (overlap + args, envs["bytecode"])
        if "baseline" in envs:
            cmds[f"{name}_baseline_s"] = (overlap + args, envs["baseline"])
    result = interleaved(cmds, runs)
    result["commands"] = {name: shlex.join(overlap + args) for name, args in commands.items()}
    return result


def worker_job(scene: str, blend: Path, tmp: Path, plan: scenarios.Plan, configs: list[dict],
               target_configs: list[dict], bakes: list[dict], startup_config: Path) -> dict:
    return {"scene": scene, "blend": str(blend), "tmp": str(tmp / scene), "out": str(tmp / f"{scene}.raw.json"),
            "runs": plan.runs, "target_runs": plan.target_runs, "naive": plan.naive,
            "warm": {"config": str(startup_config), "runs": plan.cli_runs},
            "configs": configs, "target_configs": target_configs, "bakes": bakes}


def run_worker(python: str, env: dict, job: dict, tmp: Path, log_path: Path) -> dict:
    job_path = tmp / f"{job['scene']}.job.json"
    job_path.write_text(json.dumps(job, indent=1))
    started = time.perf_counter()
    run_child([python, str(HERE / "worker.py"), str(job_path)], env, log_path, f"worker {job['scene']}")
    log(f"{job['scene']}: {time.perf_counter() - started:.1f} s")
    return json.loads(Path(job["out"]).read_text())


def bake_items(kind: str, plan: scenarios.Plan, configs_of: dict[str, Path], chains_of) -> list[dict]:
    """One bake per Table 3 scenario (the bones of its chains, its action and frame range)."""
    items = []
    for scenario in scenarios.scenario_names():
        stem = next(s.config for s in scenarios.SCENARIOS if s.scenario == scenario)
        if stem not in configs_of:
            continue
        data = scenarios.paper_config(stem)
        bones = [b for chain in chains_of(scenario).values() for b in chain]
        items.append({"name": scenario, "config": str(configs_of[stem]), "bones": list(dict.fromkeys(bones)),
                      "frame_range": data["frame_range"], "runs": plan.runs})
    return items


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="smoke run: 5-bone chain only, n=1, no rigify, no bake (about 15 s)")
    parser.add_argument("--runs", type=int, help="measured runs per configuration (default 3, the paper's n)")
    parser.add_argument("--target-runs", type=int, help="runs behind each target's median (default 7)")
    parser.add_argument("--cli-runs", type=int, help="runs of the subprocess timings (default 7)")
    parser.add_argument("--no-rigify", action="store_true", help="skip the rigify rig (and the whole-rig runs)")
    parser.add_argument("--no-bake", action="store_true", help="skip the NLA bake baseline")
    parser.add_argument("--no-naive", action="store_true", help="skip the naive listing baselines")
    parser.add_argument("--no-plots", action="store_true", help="do not draw curve PNGs")
    parser.add_argument("--only", nargs="+", metavar="CONFIG", help="only these examples/paper config stems")
    parser.add_argument("--results", type=Path, help="folder for results.json and results.md "
                        "(default bench/, with --quick bench/out/quick/)")
    parser.add_argument("--work", type=Path, help="scratch and picture folder (default bench/out/)")
    parser.add_argument("--overlap-src", type=Path,
                        help="run the workers against the overlap_cli package in this folder (A/B a patch)")
    parser.add_argument("--startup", action="store_true",
                        help="only the cold start-ups (apply vs bare bpy open+save, --help, presets, check): "
                        "startup.json and startup.md")
    parser.add_argument("--baseline-src", type=Path,
                        help="also time the start-ups of the overlap_cli package in this folder, in the same rounds "
                        "(before / after)")
    args = parser.parse_args(argv)

    quick = args.quick
    plan = scenarios.Plan(
        runs=args.runs or (1 if quick else 3),
        target_runs=args.target_runs or (1 if quick else 7),
        cli_runs=args.cli_runs or (1 if quick else 7),
        rigify=not (args.no_rigify or quick), bake=not (args.no_bake or quick), naive=not args.no_naive,
        plots=not args.no_plots,
    )
    if args.only:
        unknown = sorted(set(args.only) - set(scenarios.BY_CONFIG))
        if unknown:
            parser.error(f"unknown config(s) {', '.join(unknown)}; known: {', '.join(scenarios.BY_CONFIG)}")
        plan.configs = tuple(c for c in plan.configs if c in args.only)
    if min(plan.runs, plan.target_runs, plan.cli_runs) < 1:
        parser.error("runs must be >= 1")
    results_dir = (args.results or (HERE / "out" / "quick" if quick else HERE)).resolve()
    work = (args.work or (results_dir if quick else HERE / "out")).resolve()
    python = sys.executable
    env = child_env(args.overlap_src.resolve() if args.overlap_src else None)
    started = time.perf_counter()

    version = blender_version(python, env)
    tag = version.split()[0]
    data = work / f"data-{tag}"
    tmp = work / f"tmp-{tag}"
    for folder in (results_dir, work, data, tmp):
        folder.mkdir(parents=True, exist_ok=True)
    log_path = work / f"bench-{tag}.log"
    log_path.write_text("")
    log(f"Blender {version}, {python}; log: {log_path}")

    log("building scenes")
    run_child([python, str(HERE / "build.py"), "--out", str(data)] + ([] if plan.rigify else ["--no-rigify"]),
              env, log_path, "scene build")
    scene_info = json.loads((data / "scenes.json").read_text())["scenes"]

    package = overlap_package(python, env)
    log(f"precompiling {package}")
    envs = bytecode_envs(python, env, package, tmp)
    if args.baseline_src:
        envs["baseline"] = baseline_env(python, envs, args.baseline_src.resolve())
    log("process start and import bpy")
    startup = measure_startup(python, envs["bytecode"], plan.cli_runs)
    if args.startup:
        return startup_only(python, envs, plan, argv, data, tmp, startup, results_dir, started, version)

    # ---- the 5-bone chain: the paper's configs as they are
    chain5_blend = data / "chain5.blend"
    chain5_configs = {stem: scenarios.PAPER_CONFIGS / f"{stem}.yaml" for stem in plan.configs}
    items = [{"name": stem, "config": str(path), "curves": plan.plots and stem in scenarios.PLOTTED}
             for stem, path in chain5_configs.items()]

    def chain5_chains(_scenario):
        return {"chain": [f"chain.{i:03d}" for i in range(5)]}

    log("5-bone chain: paper scenarios, naive listings" + (", bakes" if plan.bake else ""))
    chain5_job = worker_job("chain5", chain5_blend, tmp, plan, items,
                            [{"name": stem, "config": str(path)} for stem, path in chain5_configs.items()],
                            bake_items("chain5", plan, chain5_configs, chain5_chains) if plan.bake else [],
                            CHAIN5_CLI_CONFIG)
    chain5_job["insert_scaling"] = plan.naive
    raw = {"chain5": run_worker(python, env, chain5_job, tmp, log_path)}
    cli_cases = {"chain5": (CHAIN5_CLI_CONFIG, chain5_blend)}

    # ---- the rigify rig: the same configs on control-bone chains, and the whole rig
    if plan.rigify:
        rig_blend = data / "rigify.blend"
        cfg_dir = work / f"configs-{tag}"
        rig_configs = {stem: scenarios.write_config(scenarios.rigify_config(stem), cfg_dir / f"rigify_{stem}.yaml")
                       for stem in plan.configs}
        info = scene_info["rigify"]
        whole_chains = scenarios.whole_rig_chains(info["bones"], info["parents"], set(info["keyed_bones"]))
        whole = {kind: scenarios.write_config(scenarios.whole_rig_config(kind, whole_chains),
                                              cfg_dir / f"whole_rig_{kind}.yaml") for kind in ("msd", "offset")}
        items = [{"name": stem, "config": str(path), "curves": plan.plots and stem == "fingers_msd_hair"}
                 for stem, path in rig_configs.items()]
        items += [{"name": f"whole_rig_{kind}", "config": str(path), "runs": plan.target_runs}
                  for kind, path in whole.items()]
        bakes = bake_items("rigify", plan, rig_configs, lambda s: scenarios.RIGIFY_CHAINS[s]) if plan.bake else []
        if plan.bake:
            bakes.append({"name": "whole_rig", "config": str(whole["msd"]), "runs": plan.runs,
                          "bones": [b for c in whole_chains.values() for b in c], "frame_range": [1, scenarios.RIG_FRAMES]})
        rig_cli_config = scenarios.write_config(scenarios.rigify_config(RIGIFY_CLI_CONFIG),
                                                cfg_dir / f"rigify_{RIGIFY_CLI_CONFIG}.yaml")
        log("rigify rig: paper scenarios, whole rig, naive and FAST-insert listings"
            + (", bakes" if plan.bake else ""))
        raw["rigify"] = run_worker(python, env, worker_job("rigify", rig_blend, tmp, plan, items, [], bakes,
                                                           rig_cli_config), tmp, log_path)
        cli_cases["rigify"] = (rig_cli_config, rig_blend)

    log("overlap apply wall time vs bare bpy open+save (cold: one process each)")
    cli = cold_startup(python, envs, cli_cases, tmp, plan.cli_runs)
    warm = {scene: tables.warm_summary(r["warm"]) for scene, r in raw.items() if r.get("warm")}

    # ---- aggregate
    rows, whole_rows = [], []
    for scene, data_ in raw.items():
        for row in tables.scene_rows(scene, data_):
            (whole_rows if row["config"].startswith("whole_rig") else rows).append(row)
    for row in whole_rows:
        bake = raw["rigify"]["bakes"].get("whole_rig")
        if bake:
            row["bake"] = {"seconds": tables.stats([r["seconds"] for r in bake["runs"]]),
                           "keys": tables.stats([r["keys"] for r in bake["runs"]]),
                           "fcurves": bake["runs"][0]["fcurves"], "bones": len(bake["bones"]),
                           "frame_range": bake["frame_range"]}
            row["ratios"]["ours_over_bake"] = tables.ratio(tables.median(row["timings_s"]["process"]),
                                                           tables.median(row["bake"]["seconds"]))
    chain5_targets = {name: tables.timing_stats(runs) for name, runs in raw["chain5"]["targets"].items()}
    startup["import_bpy_inprocess_s"] = raw["chain5"]["import_bpy_s"]
    startup["import_overlap_jobs_inprocess_s"] = raw["chain5"]["import_overlap_jobs_s"]
    results = {
        **_header(python, version, argv),
        "environment": {**_environment(python, version), "overlap_cli": raw["chain5"]["overlap_cli"],
                        "sample_timer": raw["chain5"]["sample_timer"]},
        "plan": {"runs": plan.runs, "target_runs": plan.target_runs, "cli_runs": plan.cli_runs,
                 "rigify": plan.rigify, "bake": plan.bake, "naive": plan.naive, "configs": list(plan.configs),
                 "quick": quick},
        "startup": startup,
        "scenes": {name: {k: v for k, v in info.items() if k != "parents"} for name, info in scene_info.items()},
        "peak_rss_mb": {scene: r["rss_mb"] for scene, r in raw.items()},
        "rows": rows,
        "whole_rig": whole_rows,
        "chain5_targets": chain5_targets,
        "cli": cli,
        "warm": warm,
        "insert_scaling": raw["chain5"].get("insert_scaling"),
        "plots": [],
        "notes": list(NOTES),
        "seconds": None,
    }
    if plan.plots:
        results["plots"] = draw(raw, work, results_dir, results["notes"], tag)
    results["targets"] = tables.evaluate_targets(results)
    if not raw["chain5"]["sample_timer"]:
        results["notes"].append("engine.sample_curves was not found: the msd pass is not split into sample/simulate")
    results["seconds"] = time.perf_counter() - started
    (results_dir / "results.json").write_text(json.dumps(results, indent=1))
    (results_dir / "results.md").write_text(tables.markdown(results))
    log(f"wrote {results_dir / 'results.json'} and results.md in {results['seconds']:.0f} s")
    for t in results["targets"]:
        state = {True: "met", False: "MISSED", None: "not measured"}[t["met"]]
        log(f"  target {t['name']}: {state} ({t['measured']:.3g} vs {t['target']})" if t["measured"] is not None
            else f"  target {t['name']}: {state}")
    return 0


def cold_startup(python: str, envs: dict, cases: dict, tmp: Path, runs: int) -> dict:
    """``measure_cli`` on each scene of ``cases`` ({scene: (config, blend)}), then ``measure_commands`` with the
    first scene's apply output (up to date with its config)."""
    scenes_ = {scene: measure_cli(python, envs, scene, config, blend, tmp, runs) for scene, (config, blend) in cases.items()}
    first = next(iter(scenes_.values()))
    log("overlap --help, presets, check of an up-to-date file (cold)")
    return {"compileall": envs["compileall"], "no_bytecode_copy": envs["no_bytecode_copy"],
            "baseline_src": envs["baseline"]["PYTHONPATH"].split(os.pathsep)[0] if "baseline" in envs else None,
            "scenes": scenes_,
            "commands": measure_commands(python, envs, Path(first["config"]), Path(first["output"]), runs)}


def startup_only(python: str, envs: dict, plan: scenarios.Plan, argv: list[str] | None, data: Path, tmp: Path, startup: dict,
                 results_dir: Path, started: float, version: str) -> int:
    """``--startup``: the cold start-ups alone, on the scenes built in ``data``; writes startup.json and startup.md."""
    cases = {"chain5": (CHAIN5_CLI_CONFIG, data / "chain5.blend")}
    if plan.rigify:
        cases["rigify"] = (scenarios.write_config(scenarios.rigify_config(RIGIFY_CLI_CONFIG),
                                                  tmp / f"rigify_{RIGIFY_CLI_CONFIG}.yaml"), data / "rigify.blend")
    log("overlap apply wall time vs bare bpy open+save (cold: one process each)")
    results = {
        **_header(python, version, argv),
        "environment": {**_environment(python, version), "overlap_cli": str(overlap_package(python, envs["bytecode"]))},
        "plan": {"cli_runs": plan.cli_runs, "rigify": plan.rigify},
        "startup": startup,
        "cli": cold_startup(python, envs, cases, tmp, plan.cli_runs),
    }
    results["targets"] = tables.evaluate_targets(results)
    results["seconds"] = time.perf_counter() - started
    (results_dir / "startup.json").write_text(json.dumps(results, indent=1))
    (results_dir / "startup.md").write_text(tables.startup_markdown(results))
    log(f"wrote {results_dir / 'startup.json'} and startup.md in {results['seconds']:.0f} s")
    return 0


def draw(raw: dict, work: Path, results_dir: Path, notes: list[str], tag: str) -> list[dict]:
    """One PNG per mode on the 5-bone chain (and the rigify fingers), with overlap_cli.plot.plot_chain."""
    try:
        import matplotlib  # noqa: F401

        from overlap_cli.plot import plot_chain
    except ImportError:
        notes.append("matplotlib is not installed: no curve pictures (pip install -e '.[plot]')")
        return []
    out = []
    for scene, data in raw.items():
        for name, cfg in data["configs"].items():
            curves = cfg.get("curves")
            if not curves or not curves["bones"]:
                continue
            meta = scenarios.BY_CONFIG.get(name)
            title = f"{scene}: {meta.scenario}, {meta.mode} {meta.preset}" if meta else f"{scene}: {name}"
            path = work / f"{scene}_{name}-{tag}.png"
            plot_chain(path, title, curves["frames"], curves["bones"])
            out.append({"scene": scene, "config": name, "title": title,
                        "path": os.path.relpath(path, results_dir)})
    return out


if __name__ == "__main__":
    sys.exit(main())
