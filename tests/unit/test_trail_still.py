"""The motion-trail still (overlap_cli/preview.py) without Blender: its scale bar, names, checks and picture."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import BLOCK_BPY

from overlap_cli.preview import (
    PreviewOptions,
    Trails,
    draw_trails,
    file_stem,
    format_metres,
    parse_size,
    scale_bar_m,
    trail_path,
)


def test_imports_without_bpy():
    code = BLOCK_BPY + "import overlap_cli.preview, overlap_cli.html\nassert 'bpy' not in sys.modules\nprint('ok')\n"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0 and result.stdout.strip() == "ok", result.stderr


@pytest.mark.parametrize("span, bar", [(1.0, 0.2), (0.9, 0.1), (3.0, 0.5), (12.0, 2.0), (0.05, 0.01),
                                       (0.26, 0.05), (0.0, 1.0), (float("nan"), 1.0)])
def test_scale_bar_is_the_largest_round_length_within_a_fifth(span, bar):
    assert scale_bar_m(span) == pytest.approx(bar)


def test_scale_bar_against_a_brute_force_search():
    rounds = sorted(m * 10.0 ** p for m in (1, 2, 5) for p in range(-4, 4))
    for span in np.geomspace(1e-3, 500, 97):
        expected = max(r for r in rounds if r <= span / 5 * (1 + 1e-12))
        assert scale_bar_m(float(span)) == pytest.approx(expected)


@pytest.mark.parametrize("length, text", [(2.0, "2 m"), (0.5, "50 cm"), (0.01, "1 cm"), (0.002, "2 mm"),
                                          (0.0005, "0.5 mm")])
def test_format_metres(length, text):
    assert format_metres(length) == text


def test_names(tmp_path):
    assert file_stem("Rig (override of Rig from //../lib/char.blend)") == "Rig_override_of_Rig_from_.._lib_char.blend"
    assert trail_path(tmp_path, "sh010.overlap", "Fox/Rig").name == "sh010.overlap.Fox_Rig.trail.png"
    assert file_stem("***") == "armature"


def _trails(frames=30, moved=0.1):
    t = np.linspace(0, 2 * np.pi, frames)
    joints = (("tail", "a"), ("tail", "b"), ("tail", "b tail"))
    before = np.stack([np.stack([np.zeros(frames), np.sin(t) * k, np.full(frames, -k)], axis=1)
                       for k in (0.0, 0.3, 0.6)], axis=1)
    after = before.copy()
    after[:, 2, 1] += moved * np.sin(t - 0.5)
    return Trails("Rig", np.arange(1.0, frames + 1), joints, before, after)


def test_moved_is_the_largest_distance_per_joint():
    trails = _trails(moved=0.1)
    moved = trails.moved_m()
    assert moved[0] == 0 and moved[1] == 0
    t = np.linspace(0, 2 * np.pi, 30)
    assert moved[2] == pytest.approx(np.max(np.abs(0.1 * np.sin(t - 0.5))))


def test_a_wrong_shape_is_refused():
    good = _trails()
    with pytest.raises(ValueError, match="after: shape"):
        Trails("Rig", good.frames, good.joints, good.before, good.after[:, :2])


def test_draw_writes_a_png_showing_both_paths(tmp_path):
    pytest.importorskip("matplotlib")
    from matplotlib.image import imread

    path = draw_trails(_trails(), tmp_path / "t.png", "title")
    assert path == tmp_path / "t.png" and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    image = imread(path)
    assert image.shape[0] > 300 and image.shape[1] > 2 * image.shape[0] * 0.8  # two square views side by side
    rgb = image[..., :3]
    grey = np.all(np.abs(rgb - 0.6) < 0.05, axis=2)  # the dashed "before" paths
    coloured = (rgb.max(axis=2) - rgb.min(axis=2)) > 0.25  # viridis "after" paths
    assert grey.sum() > 100 and coloured.sum() > 100


def test_draw_refuses_nothing(tmp_path):
    pytest.importorskip("matplotlib")
    empty = Trails("Rig", np.zeros(0), (("c", "a"),), np.zeros((0, 1, 3)), np.zeros((0, 1, 3)))
    with pytest.raises(ValueError, match="nothing to draw"):
        draw_trails(empty, tmp_path / "t.png", "x")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("text, size", [("480x270", (480, 270)), (" 64 X 36 ", (64, 36))])
def test_parse_size(text, size):
    assert parse_size(text) == size


@pytest.mark.parametrize("text", ["480", "481x270", "8x8", "480x270x2", "ax b"])
def test_parse_size_refuses(text):
    with pytest.raises(ValueError, match="480x270|even"):
        parse_size(text)


@pytest.mark.parametrize("frames, max_frames, step", [(250, 60, 5), (60, 60, 1), (61, 60, 2), (29, 60, 1),
                                                      (128, 6, 22), (100, 0, 1)])
def test_the_frame_step_keeps_under_the_cap(frames, max_frames, step):
    options = PreviewOptions(Path("."), max_frames)
    assert options.step(frames) == step
    if max_frames:
        assert len(range(0, frames, step)) <= max_frames  # (the last frame is added when the step skips it)


def test_options_travel_to_a_worker_and_back(tmp_path):
    options = PreviewOptions(tmp_path, 12, (64, 36))
    assert PreviewOptions.from_dict(json.loads(json.dumps(options.to_dict()))) == options
    with pytest.raises(ValueError, match="even"):
        PreviewOptions(tmp_path, 12, (63, 36))
