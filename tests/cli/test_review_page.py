"""``--html``: the review page of real runs (apply single and batch with previews, check), parsed, and opened in a
real headless browser (Debian's chromium driven by Playwright; skipped only when chromium is not installed)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import chain5_config, run_overlap
from html_page import Page

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def batch_page(tmp_path_factory, chain5_blend) -> Path:
    """``apply --preview --html`` over two chain5 shots and a file that is not a .blend: the page's path."""
    root = tmp_path_factory.mktemp("review")
    shots = []
    for name in ("sh001", "sh002"):
        shutil.copy(chain5_blend, root / f"{name}.blend")
        shots.append(root / f"{name}.blend")
    (root / "sh003.blend").write_text("not a blend file")
    shots.append(root / "sh003.blend")
    cfg = chain5_config(pipeline=[{"pass": "offset", "preset": "linear"}, {"pass": "overshoot", "preset": "hard"}])
    for key in ("input", "output", "report"):
        cfg.pop(key)
    (root / "batch.yaml").write_text(yaml.safe_dump(cfg))
    (root / "site").mkdir()
    result = run_overlap("apply", root / "batch.yaml", *shots, "--output-dir", root / "out", "--preview",
                         root / "prev", "--preview-frames", "2", "--preview-size", "32x18", "--html",
                         root / "site" / "index.html", "-j", "1")
    assert result.returncode == 1, result.stderr  # one file failed
    return root / "site" / "index.html"


def _parse(path: Path) -> Page:
    page = Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def test_the_batch_page_has_a_row_per_shot_failures_first_and_links_that_resolve(batch_page):
    page = _parse(batch_page)
    root = batch_page.parent.parent
    assert page.summary == "3 files: 2 ok, 1 failed, 0 stale"
    assert [r["cells"][1]["key"] for r in page.rows] == [str(root / f"sh00{i}.blend") for i in (3, 1, 2)]
    assert "not a .blend file" in page.rows[0]["cells"][1]["text"]
    for row in page.rows[1:]:
        cells = row["cells"]
        assert [c["text"] for c in cells[3:5]] == ["20", "28"] and cells[8]["images"][0].startswith("data:image/png")
        links = cells[1]["links"] + cells[8]["links"]
        assert [Path(link).suffix for link in links] == [".json", ".mp4"]
        assert all((batch_page.parent / link).resolve().is_file() for link in links)


def test_single_apply_and_check_write_pages(tmp_path, work):
    config = work / "shot.yaml"
    config.write_text(yaml.safe_dump(chain5_config()))
    ok = run_overlap("apply", config, "--html", tmp_path / "one.html", "-q")
    assert ok.returncode == 0, ok.stderr
    (row,) = _parse(tmp_path / "one.html").rows
    assert row["class"] == "ok" and row["cells"][1]["key"] == str(work / "shot.blend")
    assert (tmp_path / row["cells"][1]["links"][0]).resolve() == work / "out.json"
    failed = run_overlap("apply", config, "-i", work / "missing.blend", "--html", tmp_path / "failed.html")
    assert failed.returncode == 1
    (row,) = _parse(tmp_path / "failed.html").rows
    assert row["class"] == "failed" and "missing.blend" in row["cells"][1]["text"]
    checked = run_overlap("check", config, work / "out.blend", work / "shot.blend", "--html", tmp_path / "c.html")
    assert checked.returncode == 1
    page = _parse(tmp_path / "c.html")
    assert page.summary == "2 files: 1 ok, 0 failed, 1 stale"
    assert [r["cells"][0]["text"] for r in page.rows] == ["not processed", "up to date"]


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian: apt-get install chromium; "
                                             "make install does it): the page is not opened in a browser")
def test_the_page_in_a_headless_browser(batch_page, tmp_path):
    from matplotlib.image import imread
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            requests = []
            page.on("request", lambda r: requests.append(r.url))
            page.goto(batch_page.as_uri())
            rows = page.locator("#shots tbody tr")
            assert rows.count() == 3
            assert page.locator("#summary").inner_text() == "3 files: 2 ok, 1 failed, 0 stale"
            images = page.evaluate("Array.from(document.images).map(i => [i.complete, i.naturalWidth])")
            assert images == [[True, 840], [True, 840]]  # both trail stills decoded
            page.screenshot(path=str(tmp_path / "page.png"), full_page=True)
            order = lambda: [rows.nth(i).locator("td").nth(1).get_attribute("data-key") for i in range(3)]  # noqa: E731
            first = order()
            page.locator("th", has_text="shot").click()  # sort by the shot's path
            assert order() == sorted(first)
            page.locator("th", has_text="shot").click()
            assert order() == sorted(first, reverse=True)
        finally:
            browser.close()
    assert all(url.startswith(("file://", "data:")) for url in requests)  # nothing from the network
    shot = imread(tmp_path / "page.png")[..., :3]
    red = np.all(np.abs(shot - np.array([0xF8, 0xD0, 0xD0]) / 255) < 0.02, axis=2)  # a failed row's status
    green = np.all(np.abs(shot - np.array([0xD4, 0xEF, 0xD4]) / 255) < 0.02, axis=2)  # an ok row's
    assert red.sum() > 500 and green.sum() > 2 * 500
    trail_blue = np.all(np.abs(shot - np.array([0.0, 0.0, 0.93])) < 0.1, axis=2)  # links' blue, at least
    assert trail_blue.sum() > 0
