"""``overlap fit`` end to end (real bpy, the chain5 scene's Fingers and its reference Fingers_ref): the fitted
config reads back and, applied, scores what the fit reported; several shots fit one set; user errors are one line
with their documented exit code and nothing written."""

from __future__ import annotations

import json
import shutil

import pytest
import yaml
from click.testing import CliRunner
from helpers import chain5_config

from overlap_cli.cli import cli
from overlap_cli.config import load_config
from overlap_cli.errors import EXIT_FAILED, EXIT_OK, EXIT_USAGE

FINGERS = chain5_config(action="Fingers", frame_range=[1, 250], reference={"action": "Fingers_ref"},
                        chains={"chain": {"root": "chain.000"}}, pipeline=[{"pass": "msd", "preset": "hair"}])
FAST = ["--evaluations", "150", "--starts", "2"]  # a short search: these tests check the command, not the search


def invoke(*args):
    return CliRunner().invoke(cli, ["fit", *map(str, args)], catch_exceptions=False)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory, chain5_blend):
    """One fit of k and d on the Fingers shot, with its outputs."""
    work = tmp_path_factory.mktemp("fit")
    shutil.copy(chain5_blend, work / "shot.blend")
    (work / "shot.yaml").write_text(yaml.safe_dump(FINGERS, sort_keys=False))
    (work / "styles").mkdir()
    before = (work / "shot.blend").read_bytes()
    result = invoke(work / "shot.yaml", "--reference-action", "Fingers_ref", "--params", "k,d",
                    "-o", work / "styles" / "fitted.yaml", "--report", work / "fit.json", *FAST)
    assert result.exit_code == EXIT_OK, result.output
    assert (work / "shot.blend").read_bytes() == before  # the shot is never written
    return work, json.loads((work / "fit.json").read_text()), result.output


def test_the_fitted_config_reads_back_with_the_fitted_values(fitted):
    work, report, output = fitted
    text = (work / "styles" / "fitted.yaml").read_text()
    config = load_config(work / "styles" / "fitted.yaml")
    params = config.pipeline[0].params
    values = {p["param"]: p["value"] for p in report["params"]}
    assert (params.k, params.d, params.m) == (values["k"], values["d"], 0.5)  # m stays the preset's
    assert config.input == work / "shot.blend"  # its paths said from its own folder
    assert f"MSDeval before: {report['msdeval_start']:.6g}, after: {report['msdeval']:.6g}" in text
    assert report["msdeval"] < report["msdeval_start"] / 2 and report["evaluations"] <= 150 + 4
    assert report["msdeval"] == pytest.approx(report["msdeval_search"], rel=1e-6)  # the search saw what Blender plays
    assert [p["name"] for p in report["params"]] == ["msd.k", "msd.d"]
    assert all(p["sensitivity"] > 0 for p in report["params"])  # the fit is a minimum: a move either way is worse
    assert f"MSDeval {report['msdeval_start']:.6g} -> {report['msdeval']:.6g}" in output


def test_applying_the_fitted_config_scores_what_the_fit_reported(fitted):
    work, report, _ = fitted
    result = CliRunner().invoke(cli, ["apply", str(work / "styles" / "fitted.yaml"), "-o", str(work / "out.blend"),
                                      "--report", str(work / "apply.json"), "-q"], catch_exceptions=False)
    assert result.exit_code == EXIT_OK, result.output
    applied = json.loads((work / "apply.json").read_text())
    assert applied["msdeval"]["overall"] == pytest.approx(report["msdeval"], rel=1e-9)
    assert len(applied["msdeval"]["channels"]) == report["shots"][0]["channels"] == 5


def test_several_shots_fit_one_set_and_report_each(tmp_path, chain5_blend):
    for name in ("a.blend", "b.blend"):
        shutil.copy(chain5_blend, tmp_path / name)
    (tmp_path / "shot.yaml").write_text(yaml.safe_dump(FINGERS, sort_keys=False))
    result = invoke(tmp_path / "shot.yaml", tmp_path / "a.blend", "-i", tmp_path / "b.blend", "--reference-action",
                    "Fingers_ref", "--params", "msd.k", "--json", *FAST)
    assert result.exit_code == EXIT_OK, result.output
    report = json.loads(result.output[result.output.index("{"):])
    assert [s["input"]["path"] for s in report["shots"]] == [str(tmp_path / "b.blend"), str(tmp_path / "a.blend")]
    assert [s["msdeval"] for s in report["shots"]] == pytest.approx([report["msdeval"]] * 2, rel=1e-12)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.blend", "b.blend", "shot.yaml"]  # no -o: none written


@pytest.mark.parametrize("args, code, expected", [
    (["--params", "stiffness"], EXIT_USAGE, "--params: 'stiffness' is not a number or choice parameter"),
    (["--params", "k,,d"], EXIT_USAGE, "--params: empty parameter name"),
    (["--reference-action", "NoSuchRef"], EXIT_FAILED, "no reference action 'NoSuchRef'"),
    (["-o", "missing/fitted.yaml"], EXIT_USAGE, "not a file in an existing folder"),
    (["-o", "fitted.txt"], EXIT_USAGE, "the fitted config must be a .yaml or .yml file"),
    (["-o", "shot.yaml"], EXIT_USAGE, "would overwrite the config being fitted"),
    (["-i", "nothere.blend"], EXIT_FAILED, "nothere.blend"),
])
def test_user_errors_are_one_line_and_write_nothing(tmp_path, chain5_blend, monkeypatch, args, code, expected):
    shutil.copy(chain5_blend, tmp_path / "shot.blend")
    (tmp_path / "shot.yaml").write_text(yaml.safe_dump(FINGERS, sort_keys=False))
    monkeypatch.chdir(tmp_path)
    listing = sorted(p.name for p in tmp_path.iterdir())
    before = (tmp_path / "shot.blend").read_bytes()
    if "--reference-action" not in args:
        args = [*args, "--reference-action", "Fingers_ref"]
    if "-o" not in args:
        args = [*args, "-o", "fitted.yaml"]
    result = invoke("shot.yaml", *args, "--report", "fit.json", *FAST)
    lines = [ln for ln in result.output.splitlines() if ln.strip() and "warning" not in ln]
    assert result.exit_code == code and len(lines) == 1 and expected in lines[0], result.output
    assert "Traceback" not in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == listing  # no fitted config, report or temporary file
    assert (tmp_path / "shot.blend").read_bytes() == before


def test_a_processed_shot_and_a_dynamics_evaluation_parameter_are_refused(tmp_path, chain5_blend):
    shutil.copy(chain5_blend, tmp_path / "shot.blend")
    (tmp_path / "shot.yaml").write_text(yaml.safe_dump(FINGERS, sort_keys=False))
    applied = CliRunner().invoke(cli, ["apply", str(tmp_path / "shot.yaml"), "--in-place", "-o",
                                       str(tmp_path / "shot.blend"), "-q"], catch_exceptions=False)
    assert applied.exit_code == EXIT_OK, applied.output
    result = invoke(tmp_path / "shot.yaml", "--reference-action", "Fingers_ref", *FAST)
    assert result.exit_code == EXIT_FAILED and "action 'Fingers' was processed by overlap" in result.output
    dynamics = {**FINGERS, "pipeline": [{"pass": "dynamics", "preset": "tail"}]}
    (tmp_path / "dynamics.yaml").write_text(yaml.safe_dump(dynamics, sort_keys=False))
    result = invoke(tmp_path / "dynamics.yaml", "--reference-action", "Fingers_ref", "--params", "step_hz", *FAST)
    assert result.exit_code == EXIT_USAGE and "dynamics.step_hz changes when Blender evaluates the rig" in \
        result.output, result.output
