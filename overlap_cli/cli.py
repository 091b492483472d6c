"""Command line: parse, call, print. The only place that turns OverlapError into an exit code.

Each command imports what it uses when it runs: the config loader (with numpy, PyYAML and the pass table) and
Blender are not imported for ``--help``, and Blender only by the commands that open .blend files. Those imports
hold SIGINT/SIGTERM (``held_signals``): a C extension (numpy) turns an exception raised in its import into an
ImportError, which would end the run as a bug instead of exit code 130.
"""

from __future__ import annotations

import functools
import json
import os
import signal
import sys
import time
from pathlib import Path

import click

from . import __version__
from .allocator import keep_freed_memory
from .errors import EXIT_BUG, EXIT_INTERRUPTED, EXIT_OK, OverlapError, UsageError
from .paths import DEFAULT_TEMPLATE, plan_batch, resolve_paths
from .preview import PREVIEW_FRAMES, PREVIEW_SIZE
from .shard import parse_shard
from .stdio import Interrupted, held_signals, raise_interrupted


def _say(line: str) -> None:
    """One plain line on stderr (errors, warnings, summaries)."""
    click.echo(line, err=True)


def _rich():
    """rich's console and table, imported only when a table or progress bar is shown (keeps start-up short)."""
    from rich.console import Console
    from rich.table import Table

    return Console(highlight=False, soft_wrap=True), Table


class BatchFailed(OverlapError):
    """Some files of a batch failed (each was reported as it finished)."""


_on_signal = raise_interrupted  # SIGINT/SIGTERM raise Interrupted (stdio.py; __main__ installs it first)


def guarded(command):
    """Run a command body; map user errors to one line + exit code, bugs to a traceback + EXIT_BUG."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            command(*args, **kwargs)
            code = EXIT_OK
        except BatchFailed:
            code = BatchFailed.exit_code
        except OverlapError as exc:
            _say(f"overlap: error: {exc}")
            code = exc.exit_code
        except (Interrupted, KeyboardInterrupt) as exc:
            _say(f"overlap: interrupted ({exc or 'SIGINT'}): unfinished outputs were removed, finished ones are "
                 "complete; rerun to finish")
            code = EXIT_INTERRUPTED
        except click.exceptions.Exit:
            raise
        except Exception:  # a bug: keep the traceback
            import traceback  # here: a run without a bug need not import it

            traceback.print_exc()
            _say("overlap: internal error (a bug in overlap): please report it with the traceback above")
            code = EXIT_BUG
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)
        sys.stdout.flush()
        sys.stderr.flush()
        click.get_current_context().exit(code)

    return wrapper


def _print_json(data) -> None:
    click.echo(json.dumps(data, indent=2))


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="overlap")
def cli():
    """Follow-through and overlapping action on Blender bone chains, from a YAML config."""
    keep_freed_memory()  # each command is a process that runs jobs and exits (allocator.py)


@cli.command()
@click.argument("config", type=click.Path(path_type=Path, dir_okay=False))
@click.argument("files", nargs=-1, type=click.Path(path_type=Path))
@click.option("-i", "--input", "input_", type=click.Path(path_type=Path), help="Input .blend (overrides 'input:').")
@click.option("-o", "--output", type=click.Path(path_type=Path), help="Output .blend (overrides 'output:').")
@click.option("--report", type=click.Path(path_type=Path), help="JSON report path (overrides 'report:').")
@click.option("--inputs-from", type=click.File("r"), help="Read input paths from this file, one per line ('-': stdin).")
@click.option("--output-dir", type=click.Path(path_type=Path, file_okay=False),
              help="Batch: write outputs here (default: beside each input).")
@click.option("--output-template", default=DEFAULT_TEMPLATE, show_default=True,
              help="Batch: output file name; {stem} and {name} are the input's.")
@click.option("-j", "--jobs", "workers", type=click.IntRange(min=1), default=os.cpu_count() or 1,
              show_default="number of cores", help="Batch: parallel Blender worker processes.")
@click.option("--timeout", type=click.FloatRange(min=0, min_open=True),
              help="Batch: seconds one file may take before its worker is stopped and the file reported failed.")
@click.option("--in-place", is_flag=True, help="Allow the output to be the input file.")
@click.option("--presets", "preset_dirs", multiple=True, type=click.Path(path_type=Path, file_okay=False),
              help="Extra presets folder (repeatable); overrides bundled presets of the same name.")
@click.option("--plot", "plot_dir", type=click.Path(path_type=Path, file_okay=False),
              help="Write PNGs of the changed curves (original, result, reference) into this folder (needs matplotlib).")
@click.option("--preview", "preview_dir", type=click.Path(path_type=Path, file_okay=False),
              help="Also write previews into this folder: per armature a motion-trail PNG and a before/after MP4 "
                   "(needs matplotlib); the .blend outputs are the same with or without.")
@click.option("--preview-frames", type=click.IntRange(min=0), default=PREVIEW_FRAMES, show_default=True,
              help="Frames rendered per side of the MP4 at most (the frame step keeps under it); 0: no MP4.")
@click.option("--preview-size", default=PREVIEW_SIZE, show_default=True, metavar="WxH",
              help="Pixels per side of the MP4.")
@click.option("--preview-camera", metavar="NAME",
              help="Render the MP4 from this camera object of the file (default: one framed on the character).")
@click.option("--json", "as_json", is_flag=True, help="Print the report (batch: one JSON line per file) on stdout.")
@click.option("-q", "--quiet", is_flag=True, help="Print nothing on success.")
@click.option("--discard-edits", is_flag=True,
              help="Re-apply even where processed channels were edited since overlap wrote them (the edits are lost).")
@click.option("--shard", "shard_text", metavar="I/N",
              help="Batch: process only every N-th input starting at the I-th (1-based), for N farm tasks.")
@click.option("--junit", "junit_path", type=click.Path(path_type=Path, dir_okay=False),
              help="Batch: also write a JUnit XML report, one test case per input.")
@click.option("--html", "html_path", type=click.Path(path_type=Path, dir_okay=False),
              help="Also write a review page: a row per file (failures first, sortable), trail stills inline.")
@guarded
def apply(config, files, input_, output, report, inputs_from, output_dir, output_template, workers, timeout,
          in_place, preset_dirs, plot_dir, as_json, quiet, discard_edits, shard_text=None, junit_path=None,
          preview_dir=None, preview_frames=PREVIEW_FRAMES, preview_size=PREVIEW_SIZE, html_path=None,
          preview_camera=None):
    """Apply CONFIG's pipeline to its input (or to each FILE) and write new .blend files and JSON reports."""
    preset_dirs = tuple(p.resolve() for p in preset_dirs)
    with held_signals():
        from .config import load_config

    cfg = load_config(config, preset_dirs)
    # The mode, not the number of files, decides the output: FILE arguments or --inputs-from are a batch
    # (one line or JSON line per file) even for one file or none, so a farm's log reads the same every time.
    batch = bool(files) or inputs_from is not None
    inputs = list(files) + ([Path(ln.strip()) for ln in inputs_from if ln.strip()] if inputs_from else [])
    if plot_dir is not None:
        _check_plotting(plot_dir, batch)
    if html_path is not None:
        from . import html

        html_path = html.check_target(html_path)
    preview = None
    if preview_dir is not None:
        preview = _preview_options(preview_dir, "--preview", preview_frames, preview_size, "--preview-size",
                                   preview_camera)
    if not batch:
        for given, flag in ((shard_text, "--shard"), (junit_path, "--junit")):
            if given is not None:
                raise UsageError("needs a batch: give FILE arguments or --inputs-from", where=flag)
        _apply_one(cfg, resolve_paths(cfg, input_, output, report, in_place), as_json, quiet, plot_dir, discard_edits,
                   preview, html_path)
        return
    shard = parse_shard(shard_text) if shard_text is not None else None
    if junit_path is not None:
        from . import junit

        junit_path = junit.check_target(junit_path)
    if input_ or output or report:
        raise UsageError("-i/-o/--report name one file: with FILE arguments use --output-dir/--output-template",
                         where="apply")
    created = _make_folder(output_dir)
    try:
        plans = plan_batch(inputs, output_dir, output_template, in_place)  # the whole list: every shard checks it
    except UsageError:
        for folder in created:  # a usage error writes nothing, not even the folder
            folder.rmdir()
        raise
    of = f" (shard {shard} of {len(plans)} inputs)" if shard else ""
    _apply_many(config.resolve(), preset_dirs, shard.select(plans) if shard else plans, workers, timeout, as_json,
                quiet, discard_edits, junit_path, of, preview, html_path)


def _make_folder(folder: Path | None) -> list[Path]:
    """Create ``folder`` and its missing parents; returns the folders it created, deepest first."""
    if folder is None:
        return []
    folder = folder.resolve()
    created = [p for p in (folder, *folder.parents) if not p.exists()]
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create the output folder: {exc.strerror}", where=str(folder)) from None
    return created


def _check_plotting(plot_dir: Path, batch: bool) -> None:
    if batch:
        raise UsageError("--plot draws one file's curves: use it without FILE arguments or --inputs-from",
                         where="--plot")
    try:
        with held_signals():  # a signal in a C extension's import would come out as an ImportError
            import matplotlib  # noqa: F401
    except ImportError:
        raise UsageError("--plot needs matplotlib: pip install 'overlap[plot]'", where="--plot") from None
    plot_dir.mkdir(parents=True, exist_ok=True)


def _preview_options(folder: Path, flag: str, frames: int, size: str, size_flag: str, camera: str | None = None):
    """``PreviewOptions`` for ``folder`` (created, absolute); a usage error without matplotlib or for a bad size
    (nothing processed)."""
    from .preview import PreviewOptions, parse_size

    try:
        pixels = parse_size(size)
    except ValueError as exc:
        raise UsageError(str(exc), where=size_flag) from None
    try:
        with held_signals():  # a signal in a C extension's import would come out as an ImportError
            import matplotlib  # noqa: F401
    except ImportError:
        raise UsageError(f"{flag} needs matplotlib: pip install 'overlap[plot]'", where=flag) from None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create the preview folder: {exc.strerror}", where=str(folder)) from None
    return PreviewOptions(folder.resolve(), frames, pixels, camera)


def _apply_one(cfg, paths, as_json: bool, quiet: bool, plot_dir: Path | None = None,
               discard_edits: bool = False, preview=None, html_path: Path | None = None) -> None:
    with held_signals():
        from .commands.apply import apply

    started = time.perf_counter()
    job = {"input": str(paths.input), "output": str(paths.output), "report": str(paths.report) if paths.report
           else None}
    try:
        result = apply(cfg, paths, plot_dir=plot_dir.resolve() if plot_dir else None, discard_edits=discard_edits,
                       preview=preview)
    except OverlapError as exc:
        if html_path is not None:
            from .batch import failed_result

            _write_html(html_path, "overlap apply", [failed_result(job, exc.exit_code, str(exc),
                                                                    time.perf_counter() - started)], {})
        raise
    if html_path is not None:
        record = {**job, "status": "ok", "error": None, "keys_before": result["totals"]["keys_before"],
                  "keys_after": result["totals"]["keys_after"], "warnings": result["warnings"],
                  "seconds": time.perf_counter() - started}
        _write_html(html_path, "overlap apply", [record], {record["input"]: result})
    for warning in result["warnings"]:
        _say(f"overlap: warning: {warning}")
    if as_json:
        _print_json(result)
    elif not quiet:
        _print_apply_summary(result, paths.report)


def _apply_many(config: Path, preset_dirs, plans, workers: int, timeout: float | None, as_json: bool,
                quiet: bool, discard_edits: bool = False, junit_path: Path | None = None, of: str = "",
                preview=None, html_path: Path | None = None) -> None:
    """Run a batch; per-file lines (or JSON lines) on stdout, a progress bar on a terminal, a summary on stderr.

    ``junit_path``: also a JUnit report (written when the batch ends, interrupted or not); ``of`` says which
    shard of how many inputs ``plans`` is, for the summary; ``preview``: each file's previews (``PreviewOptions``);
    ``html_path``: also a review page (written when the batch ends, interrupted or not)."""
    from .batch import run_batch

    started = time.perf_counter()
    progress = None
    if sys.stderr.isatty() and not quiet:
        from rich.console import Console
        from rich.progress import Progress, TextColumn

        progress = Progress(*Progress.get_default_columns(), TextColumn("{task.fields[last]}"),
                            console=Console(stderr=True))
        task = progress.add_task("overlap", total=len(plans), last="")
        progress.start()

    finished = {}

    def show(result: dict) -> None:
        finished[result["input"]] = result
        if as_json:
            click.echo(json.dumps(result))
        elif result["status"] == "ok":
            if not quiet and progress is None:
                click.echo(f"ok      {result['input']} -> {result['output']} "
                           f"({result['keys_before']} -> {result['keys_after']} keys, {result['seconds']:.2f}s)")
        else:  # failed, or interrupted / skipped (an interruption left it undone)
            line = f"{result['status']:<7} {result['error']}"
            (progress.console.print(line, markup=False) if progress else click.echo(line))
        if progress is not None:
            progress.update(task, advance=1, last=Path(result["input"]).name)

    try:
        results = run_batch(config, preset_dirs, plans, workers, show, timeout, discard_edits,
                            preview) if plans else []
    except (Interrupted, KeyboardInterrupt):  # run_batch gave each input its line; one interrupted before the
        _skip_the_rest(plans, finished, show)  # workers started has none yet
        raise
    finally:
        if progress is not None:
            progress.stop()
        if junit_path is not None:
            _write_junit(junit_path, "overlap apply", [str(p.input) for p in plans], finished,
                         time.perf_counter() - started)
        if html_path is not None:
            from .batch import LINE_SCHEMA, not_done_result

            records = [finished.get(str(p.input)) or {"schema": LINE_SCHEMA, **not_done_result(
                {"input": str(p.input), "output": str(p.output), "report": str(p.report)}, "skipped")} for p in plans]
            _write_html(html_path, f"overlap apply {config.name}", records, None)
    failed = [r for r in results if r["status"] != "ok"]
    seconds = time.perf_counter() - started
    _say(f"overlap: {len(results) - len(failed)} ok, {len(failed)} failed of {len(plans)} files{of} in "
         f"{seconds:.1f}s ({len(results) / seconds:.2f} files/s, {min(workers, len(plans))} workers)")
    if failed:
        raise BatchFailed(f"{len(failed)} of {len(plans)} files failed")


def _skip_the_rest(plans, finished: dict, show) -> None:
    """A ``skipped`` batch line for each input of ``plans`` that has none in ``finished`` (an interruption)."""
    from .batch import LINE_SCHEMA, not_done_result

    for plan in plans:
        if str(plan.input) not in finished:
            job = {"input": str(plan.input), "output": str(plan.output), "report": str(plan.report)}
            show({"schema": LINE_SCHEMA, **not_done_result(job, "skipped")})


def _write_html(path: Path, title: str, records: list[dict], reports: dict | None, check: bool = False) -> None:
    """The review page of ``records`` (batch or check records, in the order given; the page puts failures
    first); ``reports``: each ok apply record's report by input (None: read from the report files)."""
    from . import html

    if check:
        shots = [html.shot_from_check(r) for r in records]
    else:
        shots = [html.shot_from_apply(r, reports.get(r["input"]) if reports is not None else
                                      html.read_report(r["report"] if r["status"] == "ok" else None))
                 for r in records]
    html.write(path, title, shots)


def _write_junit(path: Path, suite: str, inputs: list[str], finished: dict, seconds: float) -> None:
    """One case per input: failed with its one-line error, ok with its warnings, skipped if it never finished."""
    from . import junit  # here, not at the top: a single ``apply`` need not import XML

    cases = []
    for name in inputs:
        r = finished.get(name)
        if r is None:
            cases.append(junit.Case(name, skipped="not processed: the run stopped before this file"))
        elif r["status"] in ("skipped", "interrupted", "not_checked"):  # a file an interruption left undone
            cases.append(junit.Case(name, skipped=r.get("error") or r["message"]))
        elif r["status"] in ("ok", "up_to_date"):
            text = r.get("output") and f"{r['input']} -> {r['output']}"
            cases.append(junit.Case(name, r.get("seconds"), output="\n".join(filter(None, [text, *r.get("warnings", [])]))))
        else:
            error = r.get("error") or f"{r['input']}: {r['message']}"
            cases.append(junit.Case(name, r.get("seconds"), failure=error, failure_type=r["status"]))
    junit.write(path, suite, suite.replace(" ", "."), cases, seconds)


def _print_apply_summary(report: dict, report_path: Path) -> None:
    out, Table = _rich()
    table = Table(title=f"{report['armature']} / {report['action']}  frames {report['frame_range']}", box=None)
    for column in ("chain", "bones", "keys before", "keys after", "MSDeval"):
        table.add_column(column, justify="left" if column == "chain" else "right")
    for name, chain in report["chains"].items():
        msd = chain["msdeval"]
        table.add_row(name, str(len(chain["bones"])), str(chain["keys_before"]), str(chain["keys_after"]),
                      "-" if msd is None else f"{msd:.6f}")
    out.print(table)
    t = report["timings_s"]
    click.echo(f"load {t['load']:.3f}s  process {t['process'] * 1000:.1f}ms  save {t['save']:.3f}s  "
           f"total {t['total']:.3f}s")
    click.echo(f"wrote {report['output']['path']}")
    click.echo(f"report {report_path}")


@cli.command()
@click.argument("file", type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), help="Output .blend (default: <stem>.reset.blend).")
@click.option("--in-place", is_flag=True, help="Overwrite FILE itself.")
@click.option("--action", "action_name", help="Reset only this action (default: every processed action).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@click.option("-q", "--quiet", is_flag=True, help="Print nothing on success.")
@click.option("--discard-edits", is_flag=True,
              help="Reset even where processed channels were edited since overlap wrote them (the edits are lost).")
@guarded
def reset(file, output, in_place, action_name, as_json, quiet, discard_edits):
    """Restore the original curves of a file overlap processed and remove overlap's data."""
    src = file.resolve()
    dst = (output.resolve() if output else (src if in_place else src.with_name(f"{src.stem}.reset.blend")))
    if dst == src and not in_place:
        raise UsageError("output is the input file: pass --in-place to overwrite it", where=str(dst))
    with held_signals():
        from .commands.reset import reset as reset_file

    result = reset_file(src, dst, action=action_name, discard_edits=discard_edits)
    for warning in result["warnings"]:  # the hand edits --discard-edits threw away, as apply says its warnings
        _say(f"overlap: warning: {warning}")
    if as_json:
        _print_json(result)
    elif not quiet:
        for action, channels in result["restored"].items():
            click.echo(f"{action}: restored {len(channels)} channels")
        click.echo(f"wrote {dst}")


@cli.command()
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@guarded
def inspect(file, as_json):
    """Show armatures, actions, bone chains and keyed channels of FILE (never changes it)."""
    with held_signals():
        from .commands.inspect import inspect as inspect_file

    info = inspect_file(file.resolve())
    if as_json:
        _print_json(info)
        return
    out, Table = _rich()
    out.print(f"[bold]{info['file']}[/]  (Blender {info['blender']}, {info['fps']:g} fps)")
    actions = Table(title="actions", box=None)
    for column in ("action", "slots", "frames", "channels", "keys", "overlap"):
        actions.add_column(column)
    for a in info["actions"]:
        state = f"processed ({a['overlap']['channels']} channels kept)" if a["overlap"] else "-"
        actions.add_row(a["name"], ", ".join(a["slots"]) or "-", f"{a['frame_range'][0]}-{a['frame_range'][1]}",
                        str(a["channels"]), str(a["keys"]), state)
    out.print(actions)
    for arm in info["armatures"]:
        out.print(f"\n[bold]armature {arm['name']}[/]: {arm['bones']} bones, active action "
                  f"{arm['active_action'] or '-'}, {len(arm['keyed_bones'])} keyed bones")
        chains = Table(title="candidate chains (unbranched runs)", box=None)
        chains.add_column("root")
        chains.add_column("bones")
        chains.add_column("keyed")
        keyed = set(arm["keyed_bones"])
        for run in arm["candidate_chains"]:
            chains.add_row(run[0], " > ".join(run), str(sum(b in keyed for b in run)))
        out.print(chains)


@cli.command()
@click.argument("file", type=click.Path(path_type=Path))
@click.option("-o", "--output-dir", "folder", type=click.Path(path_type=Path, file_okay=False),
              help="Write the previews here (default: beside FILE).")
@click.option("--frames", "max_frames", type=click.IntRange(min=0), default=PREVIEW_FRAMES, show_default=True,
              help="Frames rendered per side of the MP4 at most (the frame step keeps under it); 0: no MP4.")
@click.option("--size", default=PREVIEW_SIZE, show_default=True, metavar="WxH", help="Pixels per side of the MP4.")
@click.option("--camera", metavar="NAME",
              help="Render the MP4 from this camera object of the file (default: one framed on the character).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@click.option("-q", "--quiet", is_flag=True, help="Print nothing on success.")
@guarded
def preview(file, folder, max_frames, size, camera, as_json, quiet):
    """Previews of a file overlap processed (never changes it): per processed armature, a PNG of its chain
    joints' paths before and after overlap (front and side views) and an MP4 of both side by side."""
    src = file.resolve()
    options = _preview_options(folder if folder is not None else src.parent, "--output-dir", max_frames, size,
                               "--size", camera)
    from .commands.preview import preview_file

    result = preview_file(src, options)
    if as_json:
        _print_json(result)
    elif not quiet:
        for entry in result["previews"]:
            moved = ", ".join(f"{chain} {m * 100:.1f} cm" for chain, m in entry["moved_m"].items())
            video = f", {entry['video']}" if entry["video"] else ""
            click.echo(f"{entry['armature']}: {entry['trail']}{video} (largest change: {moved})")


@cli.command(name="eval")
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--reference-action", required=True, help="Name of the reference action.")
@click.option("--reference-file", type=click.Path(path_type=Path), help="Take the reference from this .blend.")
@click.option("--armature", help="Armature object (default: the only one).")
@click.option("--action", "action_name", help="Action to score (default: the armature's active action).")
@click.option("--frame-range", nargs=2, type=int, help="START END in whole frames (default: the action's range).")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@guarded
def eval_(file, reference_action, reference_file, armature, action_name, frame_range, as_json):
    """Score FILE with MSDeval against a reference action (paper Eq. 7), without changing it."""
    with held_signals():
        from .config import Reference
        from .passes.registry import FRAME_MAX, FRAME_MIN

    if frame_range and frame_range[1] <= frame_range[0]:
        raise UsageError(f"empty or reversed frame range {list(frame_range)}: end must be after start",
                         where="--frame-range")
    if frame_range and not (FRAME_MIN <= frame_range[0] and frame_range[1] <= FRAME_MAX):
        raise UsageError(f"frame range {list(frame_range)} reaches beyond Blender's frame limits, {FRAME_MIN} to "
                         f"{FRAME_MAX}", where="--frame-range")
    with held_signals():
        from .commands.evaluate import evaluate

    reference = Reference(reference_action, reference_file.resolve() if reference_file else None)
    result = evaluate(file.resolve(), reference, armature=armature, action=action_name,
                      frame_range=tuple(frame_range) if frame_range else None)
    if as_json:
        _print_json(result)
        return
    block = result["msdeval"]
    out, Table = _rich()
    table = Table(title=f"MSDeval of {result['action']} against {reference_action}, frames {result['frame_range']}",
                  box=None)
    table.add_column("bone")
    table.add_column("MSDeval", justify="right")
    for bone, value in sorted(block["bones"].items()):
        table.add_row(bone, f"{value:.6g}")
    out.print(table)
    overall = block["overall"]
    click.echo(f"overall {overall:.6g}" if overall is not None else "overall -")
    if block["missing_in_reference"]:
        click.echo(f"missing in the reference: {', '.join(block['missing_in_reference'])}")


@cli.command()
@click.option("--presets", "preset_dirs", multiple=True, type=click.Path(path_type=Path, file_okay=False),
              help="Extra presets folder (repeatable).")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@click.option("--passes", is_flag=True, help="List every pass's parameters (defaults, units, ranges) instead.")
@guarded
def presets(preset_dirs, as_json, passes):
    """List the presets (bundled and from --presets folders) with their parameters; --passes: every pass's
    parameters with their defaults, units and ranges."""
    if passes:
        _print_passes(as_json)
        return
    with held_signals():
        from .config import load_presets

    found = load_presets(tuple(p.resolve() for p in preset_dirs))
    rows = [{"pass": p.pass_name, "name": p.name, "params": p.params, "description": p.description,
             "source": str(p.source)} for p in found.values()]
    if as_json:
        _print_json(rows)
        return
    _print_table(("pass", "preset", "parameters", "description", "source"), [
        (r["pass"], r["name"], ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                                         for k, v in r["params"].items()), r["description"], r["source"])
        for r in rows])


def _print_passes(as_json: bool) -> None:
    with held_signals():
        from .passes import PASSES
        from .passes.registry import describe

    listing = {}
    for info in PASSES.values():
        params = [{"name": p.name, "kind": p.kind, "default": p.default, "unit": p.unit, "range": p.bounds,
                   "choices": list(p.choices), "help": p.help} for p in describe(info.params)]
        listing[info.name] = {"summary": info.summary, "channels": list(info.channels), "params": params}
    if as_json:
        _print_json(listing)
        return
    _print_table(("pass", "parameter", "default", "unit / range", "meaning"), [
        (name, p["name"], str(p["default"]), " ".join(x for x in (p["unit"], p["range"], " | ".join(p["choices"])) if x),
         p["help"])
        for name, entry in listing.items() for p in entry["params"]])


def _print_table(columns: tuple[str, ...], rows: list[tuple[str, ...]]) -> None:
    """A plain table on stdout (rich, no box): the ``presets`` listings."""
    out, Table = _rich()
    table = Table(box=None)
    for column in columns:
        table.add_column(column)
    for row in rows:
        table.add_row(*row)
    out.print(table)


@cli.command()
@click.argument("config", type=click.Path(path_type=Path, dir_okay=False))
@click.argument("files", nargs=-1, type=click.Path(path_type=Path))
@click.option("--inputs-from", type=click.File("r"), help="Read file paths from this file, one per line ('-': stdin).")
@click.option("--presets", "preset_dirs", multiple=True, type=click.Path(path_type=Path, file_okay=False),
              help="Extra presets folder (repeatable), as given to apply.")
@click.option("--junit", "junit_path", type=click.Path(path_type=Path, dir_okay=False),
              help="Also write a JUnit XML report, one test case per file.")
@click.option("--json", "as_json", is_flag=True, help="One JSON object per file on stdout.")
@click.option("-q", "--quiet", is_flag=True, help="Leave out the lines of files that are up to date.")
@click.option("-j", "--jobs", "workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Blender worker processes checking files in parallel (the lines keep the files' order).")
@click.option("--html", "html_path", type=click.Path(path_type=Path, dir_okay=False),
              help="Also write a review page: a row per file, the ones not up to date first, sortable.")
@guarded
def check(config, files, inputs_from, preset_dirs, junit_path, as_json, quiet, workers, html_path=None):
    """Exit 0 when every FILE is up to date with CONFIG (processed with it by a compatible overlap, its processed
    channels unchanged since); otherwise 1, with one line per file saying why. The files are never written."""
    preset_dirs = tuple(p.resolve() for p in preset_dirs)
    with held_signals():
        from .config import load_config

    cfg = load_config(config, preset_dirs)
    inputs = [p.resolve() for p in list(files) + ([Path(ln.strip()) for ln in inputs_from if ln.strip()]
                                                  if inputs_from else [])]
    if junit_path is not None:
        from . import junit

        junit_path = junit.check_target(junit_path)
    if html_path is not None:
        from . import html

        html_path = html.check_target(html_path)
    with held_signals():
        from .commands.check import LABELS, UP_TO_DATE

    started = time.perf_counter()
    finished = {}  # input -> its record, for the JUnit report
    waiting: dict[int, dict] = {}  # records by position: shown in the files' order, which workers need not keep
    shown = 0

    def show(index: int, record: dict) -> None:
        nonlocal shown
        waiting[index] = record
        while shown in waiting:
            record = waiting.pop(shown)
            shown += 1
            finished[record["input"]] = record
            if as_json:
                click.echo(json.dumps(record))
            elif record["status"] == UP_TO_DATE:
                if not quiet:
                    click.echo(f"{LABELS[UP_TO_DATE]:<15}{record['input']}")
            else:
                click.echo(f"{LABELS[record['status']]:<15}{record['input']}: {record['message']}")

    try:
        if workers > 1 and len(inputs) > 1:
            from .batch import run_checks

            run_checks(config.resolve(), preset_dirs, cfg.digest(), inputs, workers, show)
        else:
            from .commands.check import check_file

            for index, path in enumerate(inputs):
                began = time.perf_counter()
                show(index, {**check_file(cfg, path), "seconds": time.perf_counter() - began})
    except (Interrupted, KeyboardInterrupt):  # every input gets its line: the ones not checked say so
        from .commands.check import not_checked_record

        unchecked = [i for i in range(shown, len(inputs)) if i not in waiting]
        for index in unchecked:
            show(index, not_checked_record(cfg, inputs[index]))
        raise
    finally:
        if junit_path is not None:
            _write_junit(junit_path, "overlap check", [str(p) for p in inputs], finished,
                         time.perf_counter() - started)
        if html_path is not None:
            _write_html(html_path, f"overlap check {config.name}", [finished[str(p)] for p in inputs
                                                                     if str(p) in finished], None, check=True)
    stale = [r for r in finished.values() if r["status"] != UP_TO_DATE]
    _say(f"overlap: {len(finished) - len(stale)} up to date, {len(stale)} not up to date of {len(inputs)} files "
         f"(config {cfg.path})")
    if stale:
        raise BatchFailed(f"{len(stale)} of {len(inputs)} files are not up to date")


@cli.command("fit")
@click.argument("config", type=click.Path(path_type=Path, dir_okay=False))
@click.argument("files", nargs=-1, type=click.Path(path_type=Path))
@click.option("-i", "--input", "inputs", multiple=True, type=click.Path(path_type=Path),
              help="A shot .blend (repeatable; default: the config's 'input:').")
@click.option("--reference-action", required=True, help="The reference action (in each shot, or --reference-file).")
@click.option("--reference-file", type=click.Path(path_type=Path), help="Take the reference from this .blend.")
@click.option("-o", "--output", type=click.Path(path_type=Path, dir_okay=False),
              help="Write the config with the fitted values here (.yaml).")
@click.option("--report", "report_path", type=click.Path(path_type=Path, dir_okay=False),
              help="Write the JSON report (schema overlap.fit/1) here.")
@click.option("--params", "params_text", metavar="A,B",
              help="The parameters to fit (k, msd.k or pipeline[0].k; default: every number of the passes that is "
                   "not an option); the others stay as the config gives them.")
@click.option("--budget", "budget_s", type=click.FloatRange(min=0, min_open=True), default=60.0, show_default=True,
              help="Stop the search after this many seconds.")
@click.option("--evaluations", type=click.IntRange(min=1), default=2000, show_default=True,
              help="Stop the search after this many runs of the pipeline.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seeds the search's further starting points.")
@click.option("--starts", type=click.IntRange(min=1), default=4, show_default=True,
              help="Starting points: the config's values and a seeded Latin hypercube.")
@click.option("--presets", "preset_dirs", multiple=True, type=click.Path(path_type=Path, file_okay=False),
              help="Extra presets folder (repeatable).")
@click.option("--json", "as_json", is_flag=True, help="Print the report on stdout.")
@guarded
def fit_(config, files, inputs, reference_action, reference_file, output, report_path, params_text, budget_s,
         evaluations, seed, starts, preset_dirs, as_json):
    """Fit CONFIG's parameters to a reference action: those within each parameter's range that bring the result
    closest to it (lowest MSDeval), over one or several shots (FILE..., -i); the shots are never written."""
    with held_signals():
        from .config import load_config

    cfg = load_config(config, tuple(p.resolve() for p in preset_dirs))
    shots = [p.resolve() for p in list(inputs) + list(files)] or ([cfg.input] if cfg.input else [])
    if not shots:
        raise UsageError("no shot to fit: give -i FILE or FILE..., or 'input:' in the config", where=str(config))
    names = [n.strip() for n in params_text.split(",")] if params_text is not None else None
    if names is not None and not all(names):
        raise UsageError(f"empty parameter name in {params_text!r}", where="--params")
    from .commands.fit import fit_files
    from .config import Reference

    reference = Reference(reference_action, reference_file.resolve() if reference_file else None)
    report = fit_files(cfg, shots, reference, names=names, budget_s=budget_s, max_evaluations=evaluations,
                       seed=seed, starts=starts, output=output.resolve() if output else None,
                       report_path=report_path.resolve() if report_path else None)
    for warning in report["warnings"]:
        _say(f"overlap: warning: {warning}")
    if as_json:
        _print_json(report)
        return
    for p in report["params"]:
        growth = "-" if p["sensitivity"] is None else f"{p['sensitivity']:+.3g}"
        click.echo(f"{p['name']:<24} {p['start']!s:>10} -> {p['value']!s:<12} sensitivity {growth}")
    for shot in report["shots"]:
        click.echo(f"{shot['input']['path']}: MSDeval {shot['msdeval_start']:.6g} -> {shot['msdeval']:.6g}")
    click.echo(f"MSDeval {report['msdeval_start']:.6g} -> {report['msdeval']:.6g} ({report['evaluations']} "
               f"evaluations, {report['search_s']:.2f} s, {'converged' if report['converged'] else 'stopped'})"
               + (f"; wrote {report['output']}" if report["output"] else ""))


@cli.command()
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--armature", help="Armature object (default: the only one).")
@click.option("-o", "--output", type=click.Path(path_type=Path, dir_okay=False),
              help="Write the YAML here (default: stdout).")
@click.option("--group", default="body", show_default=True, help="The collider group's name in the YAML.")
@click.option("--include", multiple=True, metavar="PATTERN",
              help="Fit only deform bones matching this pattern (fnmatch; repeatable; default: every one).")
@click.option("--exclude", multiple=True, metavar="PATTERN", help="Leave out bones matching this pattern (repeatable).")
@click.option("--percentile", type=click.FloatRange(0, 100, min_open=True), default=90.0, show_default=True,
              help="Radius: this percentile of the bone's vertices' distances to its capsule's segment (and that "
                   "segment's ends along the vertices' axis).")
@click.option("--min-weight", type=click.FloatRange(0, 1, min_open=True), default=0.5, show_default=True,
              help="A vertex counts for the bones that move it at least this much (their share of it).")
@guarded
def colliders(file, armature, output, group, include, exclude, percentile, min_weight):
    """Fit one capsule per deform bone of FILE's armature to the meshes skinned to it, and write them as a
    config's 'colliders:' YAML to review, edit and paste (what 'colliders: {GROUP: auto}' fits at each run).
    FILE is never changed."""
    from .config import AutoColliders

    if output is not None and not output.resolve().parent.is_dir():
        raise UsageError("output folder does not exist", where=str(output.parent))
    spec = AutoColliders(include=tuple(include) or ("*",), exclude=tuple(exclude), percentile=percentile,
                         min_weight=min_weight)
    from .commands.colliders import fit_colliders

    text, fits = fit_colliders(file.resolve(), armature=armature, spec=spec, group=group)
    if output is None:
        click.echo(text, nl=False)
        return
    from .errors import OutputError
    from .files import write_text_atomic

    try:
        write_text_atomic(output.resolve(), text)
    except OSError as exc:
        raise OutputError(f"cannot write the colliders: {exc.strerror or exc}", where=str(output)) from None
    _say(f"wrote {output}: {sum(f.capsule is not None for f in fits)} capsules, "
         f"{sum(f.capsule is None for f in fits)} bones skipped")
