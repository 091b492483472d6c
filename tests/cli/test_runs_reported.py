"""Issue 21, case 10: runs are reported as they went. A file is "stopped by --timeout" only if it was; SIGINT and
SIGTERM at any moment of any command end it with 130, leaving no output or a complete one; an interrupted batch's
``--json`` has a line for every input. The real CLI runs as a subprocess, as users run it."""

from __future__ import annotations

import json
import os
import select
import shutil
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from helpers import chain5_config
from helpers import run_overlap as overlap
from schema_validation import assert_valid

from overlap_cli.errors import EXIT_INTERRUPTED, EXIT_OK
from overlap_cli.files import TEMP_MARK, blend_is_complete, sha256

SIGTERM_BIT = 1 << (signal.SIGTERM - 1)


def _complete(blend: Path, report: Path | None) -> bool:
    """``blend`` is a whole .blend and ``report`` (if given) the report written with it."""
    if not (blend.is_file() and blend_is_complete(blend)):
        return False
    if report is None:
        return True
    return report.is_file() and json.loads(report.read_text())["output"]["sha256"] == sha256(blend)


def _temp_files(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if TEMP_MARK in p.name]


def _start(args: list, cwd: Path) -> subprocess.Popen:
    """``python -m overlap_cli ARGS`` started, returned once overlap's own code runs (its SIGTERM handler is in
    place: before it, for the interpreter's own few tens of ms of start-up, a signal ends Python as any program)."""
    process = subprocess.Popen([sys.executable, "-m", "overlap_cli", *map(str, args)], cwd=cwd,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and process.poll() is None:
        try:
            status = Path(f"/proc/{process.pid}/status").read_text()
        except OSError:
            break
        caught = int(status.split("SigCgt:")[1].split()[0], 16)
        if caught & SIGTERM_BIT:
            break
        time.sleep(0.002)
    return process


def _lines_around_a_signal(args: list, signum: int) -> tuple[subprocess.Popen, list[str], str]:
    """Run ``args``, send ``signum`` once it printed its first line; returns the process (ended), every line it
    printed and its stderr. stdout is read unbuffered: a buffered ``readline`` can take several lines from the
    pipe at once, which ``communicate`` (reading the pipe itself) then never sees."""
    process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0)
    first = process.stdout.readline()  # files are being processed
    process.send_signal(signum)
    try:
        rest, err = process.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        process.kill()
        raise
    return process, (first + rest).decode().splitlines(), err.decode()


def _signal_after(process: subprocess.Popen, signum: int, delay: float, last: bytes) -> tuple[bool, str, str]:
    """Send ``signum`` ``delay`` s from now, reading what the run prints meanwhile; returns (whether the run was
    still at work when the signal went: it had not printed ``last``, its last output, nor ended; stdout; stderr).

    A run that printed its last line may get the signal as the process is torn down, after its last instruction:
    then 0 is as right as 130 (its outputs are complete either way)."""
    out_fd, err_fd = process.stdout.fileno(), process.stderr.fileno()
    seen = {out_fd: b"", err_fd: b""}
    open_fds = set(seen)
    deadline = time.monotonic() + delay
    while open_fds and (left := deadline - time.monotonic()) > 0:
        for fd in select.select(list(open_fds), [], [], left)[0]:
            chunk = os.read(fd, 1 << 16)
            seen[fd] += chunk
            if not chunk:
                open_fds.discard(fd)
    at_work = bool(open_fds) and process.poll() is None and last not in b"".join(seen.values())
    process.send_signal(signum)
    try:
        out, err = process.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        process.kill()
        process.communicate()
        raise
    return at_work, (seen[out_fd] + out).decode(), (seen[err_fd] + err).decode()


# --------------------------------------------------------------------------- --timeout
def test_a_timeout_is_reported_only_for_files_it_stopped(shots, tmp_path):
    """`--timeout 0.4 -j 1` on files that take ~0.05 s: today every file "took longer" (the worker's start-up,
    importing bpy, was counted) while its output and report were written. Whatever the machine's speed, a file is
    ok exactly when its output and report are complete, and a timed-out one has none."""
    config, paths = shots(4)
    out = tmp_path / "out"
    result = overlap("apply", config, *paths, "--output-dir", out, "--timeout", 0.4, "-j", 1, "--json", timeout=300)
    lines = {Path(r["input"]).name: r for r in map(json.loads, result.stdout.splitlines())}
    assert sorted(lines) == sorted(p.name for p in paths), result.stderr
    for name, record in lines.items():
        blend, report = Path(record["output"]), Path(record["report"])
        if record["status"] == "ok":
            assert _complete(blend, report), name
        else:
            assert "longer than --timeout 0.4 s" in record["error"], record["error"]
            assert not blend.exists() and not report.exists(), f"{name}: {record['error']}"
    assert _temp_files(tmp_path) == []


def test_a_file_finished_when_its_timeout_came_is_ok(shots, tmp_path):
    """The worker hangs once sh001's output and report are written (fault hook): the timeout stops it, but the
    file is done, so its line is ok (and the next file gets a new worker)."""
    config, paths = shots(3)
    out = tmp_path / "out"
    result = overlap("apply", config, *paths, "--output-dir", out, "--timeout", 3, "-j", 1, "--json",
                     env={"OVERLAP_FAULT_HANG_AFTER": "sh001.blend"}, timeout=300)
    assert result.returncode == EXIT_OK, result.stdout + result.stderr
    lines = {Path(r["input"]).name: r for r in map(json.loads, result.stdout.splitlines())}
    assert [r["status"] for r in lines.values()] == ["ok"] * 3
    assert all(_complete(Path(r["output"]), Path(r["report"])) for r in lines.values())


# --------------------------------------------------------------------------- signals at any moment
DELAYS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.3, 1.6, 2.0)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_at_any_moment_of_an_apply_ends_it_with_130_and_no_half_output(work, make_config, signum):
    """From overlap's first line to its exit (importing the CLI, importing bpy, loading, processing, saving):
    130, and the output and report both complete or both absent. Today a signal while bpy is imported (Blender
    runs Python of its own then and swallows the exception) lets the run finish with 0."""
    make_config(chain5_config())
    outcomes = []
    for delay in DELAYS:
        for name in ("out.blend", "out.json"):
            (work / name).unlink(missing_ok=True)
        process = _start(["apply", work / "shot.yaml"], work)
        at_work, _, err = _signal_after(process, signum, delay, b"report ")  # its last line: "report out.json"
        outcomes.append((delay, at_work, process.returncode))
        if at_work:
            assert process.returncode == EXIT_INTERRUPTED, f"signal at {delay} s: exit {process.returncode}\n{err}"
        else:  # the run was over (or ending) before the signal
            assert process.returncode in (EXIT_OK, EXIT_INTERRUPTED), err
        assert "Traceback" not in err, err
        blend, report = work / "out.blend", work / "out.json"
        assert _complete(blend, report) or (not blend.exists() and not report.exists()), f"at {delay} s"
        assert _temp_files(work) == [], f"at {delay} s"
    assert any(at_work for _, at_work, _ in outcomes), outcomes


@pytest.fixture
def processed(work, make_config):
    """shot.yaml, and out.blend processed with it (for reset and check)."""
    config = make_config(chain5_config())
    assert overlap("apply", config, "-q", cwd=work).returncode == EXIT_OK
    return config, work / "out.blend"


COMMANDS = {  # each command's arguments, and the last thing it prints
    "reset": (lambda c, p: ["reset", p, "-o", p.with_name("reset.blend")], b"wrote "),
    "inspect": (lambda c, p: ["inspect", p, "--json"], b"\n}\n"),
    "check": (lambda c, p: ["check", c, p, p], b" files (config "),
    "check -j 2": (lambda c, p: ["check", c, p, p, "-j", 2], b" files (config "),
    "eval": (lambda c, p: ["eval", p, "--reference-action", "HeadTurn_ref"], b"overall "),
    "batch apply": (lambda c, p: ["apply", c, p.with_name("shot.blend"), "--output-dir", p.with_name("b"), "-j", 1],
                    b" files/s, "),
    "presets": (lambda c, p: ["presets", "--json"], b"\n]\n"),
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_signal_at_any_moment_of_any_command_ends_it_with_130(processed, command):
    config, blend = processed
    folder = blend.parent
    arguments, last = COMMANDS[command]
    for delay in (0.0, 0.2, 0.5, 0.8, 1.2):
        (folder / "reset.blend").unlink(missing_ok=True)
        shutil.rmtree(folder / "b", ignore_errors=True)
        process = _start(arguments(config, blend), folder)
        at_work, out, err = _signal_after(process, signal.SIGTERM, delay, last)
        if at_work:
            assert process.returncode == EXIT_INTERRUPTED, f"{command}: SIGTERM at {delay} s: exit " \
                                                           f"{process.returncode}\n{out}\n{err}"
        else:
            assert process.returncode in (EXIT_OK, EXIT_INTERRUPTED), err
        assert "Traceback" not in err, err
        reset = folder / "reset.blend"
        assert not reset.exists() or _complete(reset, None)
        for made in (folder / "b").glob("*.blend"):
            assert _complete(made, made.with_name(made.name.replace(".blend", ".report.json")))
        assert _temp_files(folder) == []


# --------------------------------------------------------------------------- an interrupted batch's --json
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_an_interrupted_batch_has_a_json_line_for_every_input(shots, tmp_path, signum):
    config, paths = shots(30)
    out = tmp_path / "out"
    junit = tmp_path / "junit.xml"
    process, printed, err = _lines_around_a_signal(
        [sys.executable, "-m", "overlap_cli", "apply", str(config), *map(str, paths), "--output-dir", str(out),
         "-j", "2", "--json", "--junit", str(junit)], signum)
    assert process.returncode == EXIT_INTERRUPTED, err
    lines = [json.loads(line) for line in printed]
    for line in lines:
        assert_valid(line, "an interrupted batch's --json")
    assert sorted(r["input"] for r in lines) == sorted(map(str, paths))  # each input once
    statuses = {r["status"] for r in lines}
    assert statuses <= {"ok", "interrupted", "skipped"} and "skipped" in statuses, statuses
    for r in lines:
        blend, report = Path(r["output"]), Path(r["report"])
        if r["status"] == "ok":
            assert _complete(blend, report)
        else:
            assert r["exit_code"] == EXIT_INTERRUPTED and r["error"].startswith(f"{r['input']}: ")
            assert not blend.exists() and not report.exists()
    assert _temp_files(tmp_path) == []
    cases = ET.parse(junit).getroot().iter("testcase")
    skipped = {c.get("name") for c in cases if c.find("skipped") is not None}
    assert skipped == {r["input"] for r in lines if r["status"] != "ok"}


def test_an_interrupted_batch_says_which_files_it_did_not_do_in_plain_lines(shots, tmp_path):
    config, paths = shots(30)
    process, lines, err = _lines_around_a_signal(
        [sys.executable, "-m", "overlap_cli", "apply", str(config), *map(str, paths), "--output-dir",
         str(tmp_path / "out"), "-j", "1"], signal.SIGINT)
    assert process.returncode == EXIT_INTERRUPTED, err
    assert len(lines) == 30 and all(line.split()[0] in ("ok", "interrupted", "skipped") for line in lines), lines
    assert os.path.basename(str(paths[-1])) in "".join(line for line in lines if line.startswith("skipped"))


# --------------------------------------------------------------------------- case 13: make demo prints no warning
def test_the_demo_prints_no_warning_about_its_own_examples(example_tree):
    """Each `overlap apply` of `make demo` (read from the Makefile), run on the example tree: today the fingers
    example warns "armature Rig does not play action 'Fingers'" (chain5.blend plays HeadTurn)."""
    makefile = (Path(__file__).resolve().parents[2] / "Makefile").read_text()
    recipe = makefile.split("\ndemo:")[1].split("\n\n")[0]
    configs = [line.split("overlap apply ")[1].split()[0] for line in recipe.splitlines() if "overlap apply " in line]
    assert "examples/paper/fingers_msd_hair.yaml" in configs and len(configs) >= 4
    for config in configs:
        result = overlap("apply", example_tree / Path(config).relative_to("examples"), "-q", timeout=600)
        assert result.returncode == EXIT_OK, result.stderr
        assert "warning" not in result.stderr, f"{config}: {result.stderr}"


# --------------------------------------------------------------------------- case 13: pip bpy forgets extensions
PROBE_MANIFEST = """schema_version = "1.0.0"
id = "probe21"
version = "0.0.1"
name = "Probe"
tagline = "An extension that only registers"
maintainer = "overlap tests <tests@example.invalid>"
type = "add-on"
blender_version_min = "4.2.0"
license = ["SPDX:GPL-3.0-or-later"]
"""


def test_an_installed_extension_is_disabled_in_each_new_pip_bpy_session_as_the_readme_says(tmp_path):
    """What README "Inside Blender" tells pip-bpy users (enable the extension again in each session), on a
    stand-in extension installed the way it says, with its preferences saved: the next session has it disabled."""
    import zipfile

    with zipfile.ZipFile(tmp_path / "probe.zip", "w") as zipped:
        zipped.writestr("blender_manifest.toml", PROBE_MANIFEST)
        zipped.writestr("__init__.py", "def register():\n    pass\n\n\ndef unregister():\n    pass\n")
    env = {**os.environ, **{f"BLENDER_USER_{k}": str(tmp_path / k.lower()) for k in ("EXTENSIONS", "CONFIG",
                                                                                     "SCRIPTS")}}
    module = "bl_ext.user_default.probe21"
    session = ("import os, sys, bpy\n{}\n"
               f"print('ENABLED' if {module!r} in bpy.context.preferences.addons else 'DISABLED')\n"
               "sys.stdout.flush(); os._exit(0)\n")
    install = (f"bpy.ops.extensions.package_install_files(filepath={str(tmp_path / 'probe.zip')!r}, "
               "repo='user_default', enable_on_install=True); bpy.ops.wm.save_userpref()")
    enable = f"import addon_utils; addon_utils.enable({module!r}, default_set=True)"

    def run(code: str) -> str:
        done = subprocess.run([sys.executable, "-c", session.format(code)], env=env, capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr
        return done.stdout.split()[-1]

    assert run(install) == "ENABLED"
    assert run("") == "DISABLED"  # a new session: installed, but disabled
    assert run(enable) == "ENABLED"  # what the README says to do
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = readme.split("## Inside Blender")[1].split("\n## ")[0]
    assert "each new pip-bpy session" in section
    assert 'addon_utils.enable("bl_ext.user_default.overlap", default_set=True)' in section


@pytest.mark.parametrize("workers", ["1", "2"])
def test_an_interrupted_check_has_a_json_line_for_every_input(shots, tmp_path, workers):
    """`check --json` stopped after its first line still accounts for every input: the files not checked get a
    ``not_checked`` line (exit code 130) and JUnit marks them skipped."""
    config, paths = shots(30)
    junit = tmp_path / "junit.xml"
    process, printed, err = _lines_around_a_signal(
        [sys.executable, "-m", "overlap_cli", "check", str(config), *map(str, paths), "-j", workers, "--json",
         "--junit", str(junit)], signal.SIGTERM)
    assert process.returncode == EXIT_INTERRUPTED, err
    lines = [json.loads(line) for line in printed]
    for line in lines:
        assert_valid(line, "an interrupted check's --json")
    assert [r["input"] for r in lines] == [str(p) for p in paths]  # each input once, in the files' order
    unchecked = [r for r in lines if r["status"] == "not_checked"]
    assert unchecked and all(r["exit_code"] == EXIT_INTERRUPTED for r in unchecked)
    assert {r["status"] for r in lines} <= {"not_processed", "not_checked"}  # the shots were never applied
    cases = ET.parse(junit).getroot().iter("testcase")
    skipped = {c.get("name") for c in cases if c.find("skipped") is not None}
    assert skipped == {r["input"] for r in unchecked}
