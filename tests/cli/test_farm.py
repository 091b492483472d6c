"""On a render farm: --shard splits one batch into tasks that process every shot exactly once; the job
definitions for Open Job Description, Flamenco and OpenCue are run (or compiled and serialized) with the real
tools and their commands executed on real shots; JUnit results; per-file lines reach a pipe as they finish."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml
from helpers import chain5_config
from helpers import run_overlap as overlap

from overlap_cli.errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE
from overlap_cli.shard import Shard

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent  # the venv's bin: overlap, openjd
# farm tools run `overlap` by name, as on a farm host where it is installed
FARM_ENV = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}"}


@pytest.fixture
def shots(shots, tmp_path):
    """conftest's ``shots``, plus the list of the shots' absolute paths in tmp_path/shots.txt, as a farm gets it."""

    def make(count):
        config, paths = shots(count)
        listing = tmp_path / "shots.txt"
        listing.write_text("".join(f"{p}\n" for p in paths))
        return config, listing, paths

    return make


def ok_inputs(text: str) -> list[str]:
    """The inputs of the ``ok  IN -> OUT`` lines in a log."""
    return re.findall(r"^(?:\S+\t)?ok +(\S+) -> ", text, flags=re.MULTILINE)


# --------------------------------------------------------------------------- --shard
def test_shards_take_every_nth_input_and_together_each_input_once(shots, tmp_path):
    config, listing, paths = shots(7)
    out = tmp_path / "out"
    seen = []
    for index in (1, 2, 3):
        result = overlap("apply", config, "--inputs-from", listing, "--output-dir", out, "--shard", f"{index}/3",
                         "--json", "-j", 1)
        assert result.returncode == EXIT_OK, result.stderr
        done = [json.loads(line)["input"] for line in result.stdout.splitlines()]
        assert sorted(done) == sorted(map(str, paths[index - 1::3]))
        assert f"shard {index}/3 of 7 inputs" in result.stderr
        seen += done
    assert sorted(seen) == sorted(map(str, paths))  # each exactly once
    assert len(list(out.glob("*.overlap.blend"))) == 7 and len(list(out.glob("*.report.json"))) == 7


def test_file_arguments_count_before_the_list(shots, tmp_path):
    config, listing, paths = shots(4)
    listing.write_text("".join(f"{p}\n" for p in paths[2:]))
    result = overlap("apply", config, paths[0], paths[1], "--inputs-from", listing, "--output-dir", tmp_path / "o",
                     "--shard", "2/2", "--json", "-j", 1)
    assert result.returncode == EXIT_OK, result.stderr
    assert sorted(json.loads(ln)["input"] for ln in result.stdout.splitlines()) == [str(paths[1]), str(paths[3])]


def test_a_shard_past_the_list_is_an_empty_batch(shots, tmp_path):
    config, listing, _ = shots(2)
    result = overlap("apply", config, "--inputs-from", listing, "--output-dir", tmp_path / "out", "--shard", "3/3")
    assert result.returncode == EXIT_OK, result.stderr
    assert result.stdout == "" and "0 ok, 0 failed of 0 files (shard 3/3 of 2 inputs)" in result.stderr


def test_every_shard_refuses_a_list_whose_outputs_collide(shots, tmp_path):
    """Two inputs that would write one output are refused by every shard, also those holding neither."""
    config, listing, paths = shots(3)
    other = tmp_path / "elsewhere"
    other.mkdir()
    shutil.copy(paths[0], other / paths[0].name)
    listing.write_text("".join(f"{p}\n" for p in [*paths, other / paths[0].name]))
    for shard in ("1/4", "2/4"):
        result = overlap("apply", config, "--inputs-from", listing, "--output-dir", tmp_path / "out", "--shard", shard)
        assert result.returncode == EXIT_USAGE and "would write the same output" in result.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("text", ["0/2", "3/2", "1/0", "a/b", "2", "-1/2", "1/2/3"])
def test_a_bad_shard_is_one_line_exit_2(shots, tmp_path, text):
    config, listing, _ = shots(1)
    result = overlap("apply", config, "--inputs-from", listing, "--output-dir", tmp_path / "out", "--shard", text)
    assert result.returncode == EXIT_USAGE
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith("overlap: error: --shard: ") and repr(text) in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("flag, value", [("--shard", "1/2"), ("--junit", "r.xml")])
def test_shard_and_junit_need_a_batch(tmp_path, flag, value):
    config = tmp_path / "one.yaml"
    config.write_text(yaml.safe_dump(chain5_config()))
    result = overlap("apply", config, flag, value)
    assert result.returncode == EXIT_USAGE and f"{flag}: needs a batch" in result.stderr


def test_shard_rule_is_every_nth_from_the_ith():
    items = list(range(10))
    assert Shard(1, 3).select(items) == [0, 3, 6, 9] and Shard(3, 3).select(items) == [2, 5, 8]
    assert sorted(sum((Shard(i, 4).select(items) for i in range(1, 5)), [])) == items


# --------------------------------------------------------------------------- JUnit, line-buffered logs
def test_junit_has_one_case_per_input_with_the_one_line_error(shots, tmp_path):
    import junitparser

    config, listing, paths = shots(3)
    (tmp_path / "shots" / "bad.blend").write_bytes(b"")
    listing.write_text(listing.read_text() + f"{tmp_path / 'shots' / 'bad.blend'}\n")
    report = tmp_path / "results.xml"
    result = overlap("apply", config, "--inputs-from", listing, "--json", "--junit", report, "-j", 2)
    assert result.returncode == EXIT_FAILED
    records = {r["input"]: r for r in map(json.loads, result.stdout.splitlines())}
    ET.parse(report)  # well-formed XML
    xml = junitparser.JUnitXml.fromfile(str(report))
    cases = [case for suite in xml for case in suite]
    assert [c.name for c in cases] == [*map(str, paths), str(tmp_path / "shots" / "bad.blend")]  # input order
    assert xml.tests == 4 and xml.failures == 1 and xml.errors == 0
    (failed,) = [c for c in cases if c.result]
    assert failed.result[0].message == records[failed.name]["error"] and "empty file" in failed.result[0].message
    assert all(c.classname == "overlap.apply" and c.time >= 0 for c in cases)
    assert f"-> {tmp_path / 'shots' / 'sh000.overlap.blend'}" in next(c for c in cases if c.name == str(paths[0])).system_out


def test_each_line_reaches_a_pipe_when_its_file_is_done_and_junit_survives_an_interruption(shots, tmp_path):
    """A farm's log sees sh000's line while sh001 is still running (here: hangs); SIGTERM then stops the batch
    and the JUnit report says which files never ran."""
    import junitparser

    config, listing, paths = shots(3)
    report = tmp_path / "results.xml"
    process = subprocess.Popen([sys.executable, "-m", "overlap_cli", "apply", str(config), "--inputs-from",
                                str(listing), "-j", "1", "--junit", str(report)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, env={**os.environ, "OVERLAP_FAULT_HANG": "sh001.blend"})
    try:
        first = process.stdout.readline()
        assert first.startswith(f"ok      {paths[0]} -> ")
        assert process.poll() is None  # still working on sh001: the line did not wait for the end
        process.send_signal(signal.SIGTERM)
        process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == EXIT_INTERRUPTED
    cases = {c.name: c for suite in junitparser.JUnitXml.fromfile(str(report)) for c in suite}
    assert not cases[str(paths[0])].result
    assert all(isinstance(cases[str(p)].result[0], junitparser.Skipped) for p in paths[1:])


# --------------------------------------------------------------------------- Open Job Description
OPENJD_TEMPLATE = ROOT / "farm" / "openjd" / "overlap.yaml"


def openjd(*args):
    return subprocess.run([str(BIN / "openjd"), *map(str, args)], capture_output=True, text=True, timeout=600,
                          env=FARM_ENV)


def test_the_openjd_template_passes_openjd_check():
    result = openjd("check", OPENJD_TEMPLATE)
    assert result.returncode == 0, result.stdout + result.stderr
    template = yaml.safe_load(OPENJD_TEMPLATE.read_text())
    assert [p["name"] for p in template["parameterDefinitions"]][:4] == ["Config", "InputList", "OutputDir", "Shards"]
    assert [s["name"] for s in template["steps"]] == ["Overlap", "Render"]
    assert template["steps"][1]["dependencies"] == [{"dependsOn": "Overlap"}]


def test_openjd_run_processes_every_listed_shot_exactly_once(shots, tmp_path):
    config, listing, paths = shots(5)
    out = tmp_path / "out"
    result = openjd("run", OPENJD_TEMPLATE, "-p", f"Config={config}", "-p", f"InputList={listing}",
                    "-p", f"OutputDir={out}", "-p", "Shards=2")
    log = result.stdout + result.stderr
    assert result.returncode == 0, log
    assert sorted(ok_inputs(log)) == sorted(map(str, paths))  # every shot once, none twice
    assert "shard 1/2 of 5 inputs" in log and "shard 2/2 of 5 inputs" in log
    for path in paths:  # every output and report (the report is validated against its schema after the test)
        assert (out / f"{path.stem}.overlap.blend").is_file()
        report = json.loads((out / f"{path.stem}.overlap.report.json").read_text())
        assert report["input"]["path"] == str(path) and report["totals"]["keys_after"] == 28
    rendered = re.findall(r"render: (\S+)", log)  # the Render step ran after both Overlap tasks
    assert sorted(rendered) == sorted(str(out / f"{p.stem}.overlap.blend") for p in paths)
    assert log.index("Running step 'Render'") > max(log.index("shard 1/2"), log.index("shard 2/2"))


def _header_commands(template: Path) -> list[list[str]]:
    """The commands the template's header comment shows (``#   openjd ...`` lines, ``\\`` continuations joined)."""
    lines = [ln[1:].strip() for ln in template.read_text().splitlines() if ln.startswith("#   ")]
    return [shlex.split(command) for command in re.sub(r"\\\s+", " ", "\n".join(lines)).splitlines()]


def test_the_openjd_header_example_runs_as_shown(shots, tmp_path):
    """The header's `openjd run` with its example values swapped for real ones: every shot processed, then
    rendered, exit 0 (issue 21, case 13: the example had `--step Render`, which runs Render alone: nothing
    processed, exit 1). And what it says of paths: a relative line of InputList is not found."""
    config, listing, paths = shots(3)
    out = tmp_path / "out"
    commands = _header_commands(OPENJD_TEMPLATE)
    assert [c[:2] for c in commands] == [["openjd", "check"], ["openjd", "run"]]
    values = {"/show/cfg/tail.yaml": str(config), "/show/shots.txt": str(listing), "/show/out": str(out),
              "Shards=4": "Shards=2"}
    run = [next((arg.replace(k, v) for k, v in values.items() if k in arg), arg) for arg in commands[1][1:]]
    result = subprocess.run([str(BIN / "openjd"), *run], cwd=ROOT, capture_output=True, text=True, timeout=600,
                            env=FARM_ENV)
    log = result.stdout + result.stderr
    assert result.returncode == 0, log
    assert sorted(ok_inputs(log)) == sorted(map(str, paths))
    assert sorted(re.findall(r"render: (\S+)", log)) == sorted(str(out / f"{p.stem}.overlap.blend") for p in paths)
    header = OPENJD_TEMPLATE.read_text().split("specificationVersion")[0]
    assert "session folder" in header and "--run-dependencies" in header

    relative = tmp_path / "relative.txt"
    relative.write_text(f"{paths[0].relative_to(tmp_path)}\n")
    result = openjd("run", OPENJD_TEMPLATE, "--step", "Overlap", "-p", f"Config={config}",
                    "-p", f"InputList={relative}", "-p", f"OutputDir={out}")
    assert result.returncode != 0 and ": file not found" in result.stdout + result.stderr


def test_openjd_run_fails_when_a_shot_fails_and_does_not_render(shots, tmp_path):
    config, listing, paths = shots(2)
    listing.write_text(listing.read_text() + f"{tmp_path / 'missing.blend'}\n")
    result = openjd("run", OPENJD_TEMPLATE, "-p", f"Config={config}", "-p", f"InputList={listing}",
                    "-p", f"OutputDir={tmp_path / 'out'}", "-p", "Shards=1")
    log = result.stdout + result.stderr
    assert result.returncode != 0, log
    assert f"failed  {tmp_path / 'missing.blend'}: file not found" in log
    assert "render: " not in log


# --------------------------------------------------------------------------- Flamenco (Node, stand-in author API)
FLAMENCO_SCRIPT = ROOT / "farm" / "flamenco" / "overlap_prepass.js"
STAND_IN = Path(__file__).with_name("flamenco_stand_in.js")


def compile_flamenco_job(settings: dict) -> subprocess.CompletedProcess:
    node = shutil.which("node")
    assert node, "node (Node.js 20) is needed to run the Flamenco job compiler script"
    return subprocess.run([node, str(STAND_IN), str(FLAMENCO_SCRIPT), json.dumps(settings)], capture_output=True,
                          text=True, timeout=60)


def test_the_flamenco_job_shards_overlap_and_renders_each_shot_after_its_shard(shots, tmp_path):
    """farm/flamenco/overlap_prepass.js compiled under Node with a stand-in for Flamenco's documented author API
    (no Flamenco Manager here): the tasks, their commands and dependencies; then the exec commands run for real."""
    config, _, paths = shots(5)
    out, renders = tmp_path / "out", tmp_path / "renders"
    compiled = compile_flamenco_job({"config": str(config), "shots": "\n".join(map(str, paths)) + "\n\n",
                                     "output_dir": str(out), "shards": 2, "frames": "1-24",
                                     "render_output_dir": str(renders)})
    assert compiled.returncode == 0, compiled.stderr
    job = json.loads(compiled.stdout)
    tasks = {t["name"]: t for t in job["tasks"]}
    prepass = [tasks["overlap-1-of-2"], tasks["overlap-2-of-2"]]
    assert [t["type"] for t in prepass] == ["overlap", "overlap"] and all(not t["dependencies"] for t in prepass)
    for index, task in enumerate(prepass, start=1):
        (command,) = task["commands"]
        assert command["name"] == "exec" and command["parameters"]["exe"] == "overlap"
        args = command["parameters"]["args"]
        assert args[:4] == ["apply", str(config), "--output-dir", str(out)]
        assert args[args.index("--shard") + 1] == f"{index}/2" and args[-5:] == list(map(str, paths))
    for path in paths:
        render = tasks[f"render-{path.stem}"]
        assert render["type"] == "blender"
        (command,) = render["commands"]
        assert command["name"] == "blender-render"
        assert command["parameters"]["blendfile"] == str(out / f"{path.stem}.overlap.blend")
        args = command["parameters"]["args"]
        assert args[args.index("--render-frame") + 1] == "1..24"
        assert args[args.index("--render-output") + 1] == str(renders / path.stem / "######")
        # the render waits for the overlap task whose shard holds this shot, by overlap's own --shard rule
        (dependency,) = render["dependencies"]
        holder = next(i for i in (1, 2) if path in Shard(i, 2).select(paths))
        assert dependency == f"overlap-{holder}-of-2"
    assert len(job["tasks"]) == 2 + 5

    # run each overlap task's exec command as a Flamenco Worker would (exe + args, no shell)
    done = []
    for task in prepass:
        parameters = task["commands"][0]["parameters"]
        result = subprocess.run([parameters["exe"], *parameters["args"]], capture_output=True, text=True,
                                timeout=300, env=FARM_ENV)
        assert result.returncode == 0, result.stderr
        done += ok_inputs(result.stdout)
    assert sorted(done) == sorted(map(str, paths))
    for path in paths:  # what each render task opens exists once its dependency ran
        assert Path(tasks[f"render-{path.stem}"]["commands"][0]["parameters"]["blendfile"]).is_file()


@pytest.mark.parametrize("settings, says", [
    ({"shards": 0}, "shards must be a whole number of at least 1"),
    ({"shots": " \n"}, "no .blend file given"),
    ({"shots": "/a/sh010.blend\n/b/sh010.blend"}, "would both write sh010.overlap.blend"),
])
def test_the_flamenco_job_refuses_bad_settings(settings, says):
    base = {"config": "/c.yaml", "shots": "/s/a.blend", "output_dir": "/out", "shards": 1, "render_output_dir": "/r"}
    compiled = compile_flamenco_job({**base, **settings})
    assert compiled.returncode == 1 and says in compiled.stderr, compiled.stderr


# --------------------------------------------------------------------------- OpenCue (pyoutline)
def load_outline_script():
    spec = importlib.util.spec_from_file_location("overlap_outline", ROOT / "farm" / "opencue" / "overlap_outline.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_opencue_job_serializes_and_its_commands_run(shots, tmp_path):
    """The PyOutline job serialized by opencue-pyoutline (no Cuebot needed): an overlap layer with a frame per
    shard, a render layer per shot depending on it; the overlap frames' commands run as RQD would run them."""
    script = load_outline_script()
    config, listing, paths = shots(5)
    out = tmp_path / "out"
    ol = script.build_outline(str(config), str(listing), str(out), 2, frames="1-3", name="sh_overlap")
    spec = ET.fromstring(script.job_spec(ol).split("?>", 1)[1].split(">", 1)[1])  # past the XML and DOCTYPE lines
    job = spec.find("job")
    assert job.get("name") == "sh_overlap"
    layers = {layer.get("name"): layer for layer in job.find("layers")}
    assert list(layers) == ["overlap", *(f"render_{p.stem}" for p in paths)]
    prepass = layers["overlap"]
    assert prepass.findtext("range") == "1-2" and prepass.findtext("chunk") == "1"
    command = prepass.findtext("cmd")
    assert shlex.split(command)[:6] == ["overlap", "apply", str(config), "--inputs-from", str(listing), "--output-dir"]
    assert "#IFRAME#/2" in command
    depends = [(d.get("type"), d.findtext("deplayer"), d.findtext("onlayer")) for d in spec.find("depends")]
    assert depends == [("LAYER_ON_LAYER", f"render_{p.stem}", "overlap") for p in paths]
    for path in paths:
        render = layers[f"render_{path.stem}"]
        assert render.findtext("range") == "1-3"
        assert shlex.split(render.findtext("cmd")) == ["echo", "render", str(out / f"{path.stem}.overlap.blend"),
                                                        "frame", "#IFRAME#"]

    done = []
    for frame in (1, 2):  # RQD puts the frame number in #IFRAME# and runs the command in a shell
        result = subprocess.run(["/bin/sh", "-c", command.replace("#IFRAME#", str(frame))], capture_output=True,
                                text=True, timeout=300, env=FARM_ENV)
        assert result.returncode == 0, result.stderr
        done += ok_inputs(result.stdout)
    assert sorted(done) == sorted(map(str, paths))
    first = layers[f"render_{paths[0].stem}"].findtext("cmd").replace("#IFRAME#", "1")
    echoed = subprocess.run(["/bin/sh", "-c", first], capture_output=True, text=True, check=True).stdout
    assert echoed.split()[1] == str(out / f"{paths[0].stem}.overlap.blend") and Path(echoed.split()[1]).is_file()


def test_the_opencue_script_prints_the_job_or_refuses_in_one_line(shots, tmp_path):
    config, listing, _ = shots(2)
    script = ROOT / "farm" / "opencue" / "overlap_outline.py"
    args = [sys.executable, str(script), "--config", str(config), "--input-list", str(listing), "--output-dir",
            str(tmp_path / "out")]
    printed = subprocess.run([*args, "--shards", "2"], capture_output=True, text=True, timeout=60)
    assert printed.returncode == 0, printed.stderr
    assert "<layer name=\"overlap\"" in printed.stdout and "render_sh001" in printed.stdout
    refused = subprocess.run([*args, "--shards", "0"], capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2 and refused.stderr.strip().splitlines() == [
        "overlap_outline: error: shards must be at least 1, not 0"]
