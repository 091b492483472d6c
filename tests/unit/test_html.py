"""The review page (overlap_cli/html.py) without Blender: rows, their order, the summary, links and images."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import pytest
from html_page import Page

from overlap_cli import html

PNG = base64.b64decode("iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR4nGNgYGD4DwABBAEAwS2OUAAAAABJRU5ErkJggg==")


def _files(tmp_path: Path, name: str) -> dict:
    """An ok apply record of shot ``name`` and its report, with a trail PNG, a video and the report on disk."""
    out = tmp_path / "out"
    out.mkdir(exist_ok=True)
    trail, video, report_path = out / f"{name}.Rig.trail.png", out / f"{name}.Rig.preview.mp4", out / f"{name}.json"
    trail.write_bytes(PNG)
    video.write_bytes(b"\x00" * 16)
    previews = [{"armature": "Rig", "trail": str(trail), "video": str(video), "frame_range": [1, 10],
                 "moved_m": {"neck": 0.1}}]
    report = {"armatures": [{"armature": "Rig"}], "chains": {"neck": {}, "tail": {}}, "msdeval": {"overall": 0.25},
              "warnings": [], "previews": previews}
    report_path.write_text(json.dumps(report))
    record = {"input": str(tmp_path / f"{name}.blend"), "output": str(out / f"{name}.overlap.blend"),
              "report": str(report_path), "status": "ok", "exit_code": 0, "error": None, "keys_before": 20,
              "keys_after": 28, "warnings": ["a <warning> & more"], "seconds": 1.5, "previews": previews}
    return record


def _parse(path: Path) -> Page:
    page = Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def test_rows_failures_first_with_their_links_and_images(tmp_path):
    ok_a, ok_b = _files(tmp_path, "sh001"), _files(tmp_path, "sh002")
    failed = {"input": str(tmp_path / "sh003.blend"), "output": "x", "report": "y", "status": "failed",
              "exit_code": 1, "error": f"{tmp_path / 'sh003.blend'}: not a .blend file", "keys_before": None,
              "keys_after": None, "warnings": [], "seconds": None}
    skipped = {**failed, "input": str(tmp_path / "sh004.blend"), "status": "skipped", "error": "not processed"}
    shots = [html.shot_from_apply(r, html.read_report(r["report"] if r["status"] == "ok" else None))
             for r in (ok_a, failed, ok_b, skipped)]
    (tmp_path / "site").mkdir()
    page_path = tmp_path / "site" / "index.html"
    html.write(page_path, "overlap apply batch.yaml", shots)
    page = _parse(page_path)
    assert page.summary == "4 files: 2 ok, 2 failed, 0 stale"
    assert page.heads == list(html.COLUMNS)
    assert [r["cells"][1]["key"] for r in page.rows] == [str(tmp_path / n) for n in
                                                          ("sh003.blend", "sh004.blend", "sh001.blend", "sh002.blend")]
    assert [r["class"] for r in page.rows] == ["failed", "failed", "ok", "ok"]
    first = page.rows[0]["cells"]
    assert "not a .blend file" in first[1]["text"] and first[1]["text"].count("sh003.blend") == 1
    assert not first[1]["links"] and not first[8]["images"]
    for row, name in zip(page.rows[2:], ("sh001", "sh002")):
        cells = row["cells"]
        assert [c["text"] for c in cells[3:6]] == ["20", "28", "0.25"]
        assert "Rig" in cells[2]["text"] and "neck, tail" in cells[2]["text"]
        assert cells[6]["text"] == "a <warning> & more"  # escaped in the page, its text as written
        assert cells[8]["images"] == ["data:image/png;base64," + base64.b64encode(PNG).decode()]  # inline
        links = cells[1]["links"] + cells[8]["links"]
        assert links == [f"../out/{name}.json", f"../out/{name}.Rig.preview.mp4"]
        assert all((page_path.parent / link).resolve().is_file() for link in links)  # relative, and there
    assert page.scripts == [{}]  # one inline script, nothing fetched
    text = page_path.read_text()
    assert "http://" not in text and "https://" not in text and "src=\"http" not in text


def test_check_rows_stale_before_up_to_date(tmp_path):
    records = [{"input": "/a.blend", "status": "up_to_date", "message": "", "seconds": 0.1,
                "actions": [{"armature": "Rig", "action": "Walk", "status": "up_to_date", "reasons": []}]},
               {"input": "/b.blend", "status": "edited", "message": "action 'Walk': edited", "seconds": 0.2,
                "actions": []},
               {"input": "/c.blend", "status": "failed", "message": "unreadable", "seconds": 0.0, "actions": []}]
    html.write(tmp_path / "check.html", "overlap check", [html.shot_from_check(r) for r in records])
    page = _parse(tmp_path / "check.html")
    assert page.summary == "3 files: 1 ok, 1 failed, 1 stale"
    assert [r["cells"][1]["key"] for r in page.rows] == ["/c.blend", "/b.blend", "/a.blend"]
    assert [r["cells"][0]["text"] for r in page.rows] == ["failed", "edited", "up to date"]
    assert "action Walk" in page.rows[2]["cells"][2]["text"]


def test_a_missing_folder_is_refused_before_anything_runs(tmp_path):
    from overlap_cli.errors import UsageError

    with pytest.raises(UsageError, match="does not exist"):
        html.check_target(tmp_path / "nowhere" / "page.html")
