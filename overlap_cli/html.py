"""``--html FILE``: one self-contained review page for a run of ``apply`` or ``check``. Pure (no bpy).

A row per shot (input): status, armatures and chains, keys before and after, MSDeval, warnings, seconds; its
trail still inlined (a PNG as a data URI), its animated preview and its JSON report linked by paths relative to
the page (ship the page with the folders it links: a CI job uploads them together, docs/ci.md). Failed rows first,
then stale, then ok; a click on a column heading sorts by it (a few lines of inline script, no network, no CDN).
A summary line on top counts ok / failed / stale.
"""

from __future__ import annotations

import base64
import html
import json
import os
from dataclasses import dataclass
from pathlib import Path

from .errors import OutputError, UsageError
from .files import write_text_atomic

# Each status's group: the order of the rows (failures first) and the summary's counts.
FAILED, STALE, OK = "failed", "stale", "ok"
GROUP = {"ok": OK, "up_to_date": OK, "failed": FAILED, "interrupted": FAILED, "skipped": FAILED,
         "not_checked": FAILED, "edited": STALE, "other_config": STALE, "not_processed": STALE,
         "incompatible": STALE}
RANK = {FAILED: 0, STALE: 1, OK: 2}


@dataclass(frozen=True)
class Shot:
    """One row. Paths are absolute (made relative to the page when it is written); None: not known."""

    input: str
    status: str
    message: str | None = None
    armatures: tuple[str, ...] = ()
    chains: tuple[str, ...] = ()
    keys_before: int | None = None
    keys_after: int | None = None
    msdeval: float | None = None
    warnings: tuple[str, ...] = ()
    seconds: float | None = None
    output: str | None = None
    report: str | None = None
    trails: tuple[str, ...] = ()
    videos: tuple[str, ...] = ()

    @property
    def group(self) -> str:
        return GROUP.get(self.status, FAILED)


def shot_from_apply(record: dict, report: dict | None = None) -> Shot:
    """A row from an ``apply`` batch record (``overlap.batch/1``, or the same fields for a single apply) and, when
    it was written, its report (``overlap.report/1``): the report gives armatures, chains, MSDeval and previews."""
    report = report or {}
    previews = report.get("previews") or record.get("previews") or []
    msdeval = (report.get("msdeval") or {}).get("overall")
    ok = record["status"] == "ok"
    return Shot(
        input=record["input"], status=record["status"], message=record.get("error"),
        armatures=tuple(a["armature"] for a in report.get("armatures", [])),
        chains=tuple(report.get("chains", {})),
        keys_before=record.get("keys_before"), keys_after=record.get("keys_after"), msdeval=msdeval,
        warnings=tuple(record.get("warnings") or report.get("warnings") or ()), seconds=record.get("seconds"),
        output=record.get("output") if ok else None, report=record.get("report") if ok else None,
        trails=tuple(p["trail"] for p in previews if p.get("trail")),
        videos=tuple(p["video"] for p in previews if p.get("video")))


def read_report(path: str | None) -> dict | None:
    """The JSON report at ``path``, or None when there is none (a failed file) or it cannot be read."""
    if not path:
        return None
    try:
        with open(path, encoding="utf-8") as handle:
            return json.load(handle)
    except (OSError, ValueError):
        return None


def shot_from_check(record: dict) -> Shot:
    """A row from a ``check`` record (``overlap.check/1``): its status and why; the actions it checked."""
    actions = record.get("actions") or []
    return Shot(input=record["input"], status=record["status"],
                message=None if record["status"] == "up_to_date" else record.get("message"),
                armatures=tuple(dict.fromkeys(a["armature"] for a in actions)),
                chains=tuple(f"action {a['action']}" for a in actions), seconds=record.get("seconds"))


def ordered(shots: list[Shot]) -> list[Shot]:
    """Failures first, then stale, then ok; in each group, in the order given."""
    return sorted(shots, key=lambda s: RANK[s.group])


def summary(shots: list[Shot]) -> dict[str, int]:
    counts = {OK: 0, FAILED: 0, STALE: 0}
    for shot in shots:
        counts[shot.group] += 1
    return counts


def check_target(path: Path) -> Path:
    """Refuse, before anything runs, a page path whose folder does not exist."""
    path = path.resolve()
    if not path.parent.is_dir():
        raise UsageError("HTML page folder does not exist", where=str(path.parent))
    return path


def write(path: Path, title: str, shots: list[Shot]) -> None:
    """Write the page atomically."""
    try:
        write_text_atomic(path, render(title, shots, path.parent))
    except OSError as exc:
        raise OutputError(f"cannot write the HTML page: {exc.strerror}", where=str(path)) from None


_STYLE = """
body { font: 14px/1.4 system-ui, sans-serif; margin: 1.5em; color: #222; }
table { border-collapse: collapse; width: 100%; }
th, td { border-bottom: 1px solid #ddd; padding: 4px 8px; text-align: left; vertical-align: top; }
th { cursor: pointer; background: #f4f4f4; position: sticky; top: 0; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.failed td.status { background: #f8d0d0; } tr.stale td.status { background: #fbe7b5; }
tr.ok td.status { background: #d4efd4; }
img.trail { width: 420px; display: block; }
.summary { font-size: 1.2em; margin-bottom: 1em; } .warn { color: #8a5a00; } .error { color: #a00; }
"""

# Sort by the clicked column (its cells' data-key), a second click reverses: numbers as numbers.
_SCRIPT = """
document.querySelectorAll("th").forEach((th, col) => th.addEventListener("click", () => {
  const body = th.closest("table").tBodies[0], rows = Array.from(body.rows);
  const up = th.dataset.dir !== "up"; th.dataset.dir = up ? "up" : "down";
  const key = r => r.cells[col].dataset.key, num = v => v !== "" && !isNaN(v);
  rows.sort((a, b) => { const x = key(a), y = key(b);
    const c = num(x) && num(y) ? x - y : x.localeCompare(y); return up ? c : -c; });
  rows.forEach(r => body.appendChild(r));
}));
"""

COLUMNS = ("status", "shot", "armatures / chains", "keys before", "keys after", "MSDeval", "warnings", "seconds",
           "preview")


def render(title: str, shots: list[Shot], page_folder: Path) -> str:
    """The page's HTML text; links are relative to ``page_folder`` (where the page goes)."""
    counts = summary(shots)
    rows = "\n".join(_row(shot, Path(page_folder)) for shot in ordered(shots))
    head = "".join(f"<th>{html.escape(c)}</th>" for c in COLUMNS)
    e = html.escape
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{e(title)}</title>"
            f"<style>{_STYLE}</style></head>\n<body>\n<h1>{e(title)}</h1>\n"
            f"<p class=\"summary\" id=\"summary\">{len(shots)} files: {counts[OK]} ok, {counts[FAILED]} failed, "
            f"{counts[STALE]} stale</p>\n"
            f"<table id=\"shots\"><thead><tr>{head}</tr></thead>\n<tbody>\n{rows}\n</tbody></table>\n"
            f"<script>{_SCRIPT}</script>\n</body></html>\n")


def _link(path: str, page_folder: Path) -> str:
    return Path(os.path.relpath(path, page_folder)).as_posix()


def _inline_png(path: str) -> str | None:
    try:
        data = Path(path).read_bytes()
    except OSError:
        return None
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def _cell(content: str, key, css: str = "") -> str:
    key = "" if key is None else key
    return f"<td{f' class={chr(34)}{css}{chr(34)}' if css else ''} data-key=\"{html.escape(str(key))}\">{content}</td>"


def _number(value, digits: str = "") -> str:
    return "" if value is None else html.escape(format(value, digits))


def _row(shot: Shot, page_folder: Path) -> str:
    e = html.escape
    name = e(shot.input)
    links = []
    if shot.output:
        links.append(e(Path(shot.output).name))
    if shot.report:
        links.append(f"<a class=\"report\" href=\"{e(_link(shot.report, page_folder))}\">report</a>")
    shot_cell = f"{name}<br><small>{' · '.join(links)}</small>" if links else name
    if shot.message:  # (a batch error starts with the input path, already in the cell)
        message = shot.message.removeprefix(f"{shot.input}: ")
        shot_cell += f"<div class=\"error\">{e(message)}</div>"
    parts = ", ".join(shot.armatures)
    chains = f"{parts}<br><small>{e(', '.join(shot.chains))}</small>" if parts else e(", ".join(shot.chains))
    warnings = "".join(f"<div class=\"warn\">{e(w)}</div>" for w in shot.warnings)
    preview = ""
    for trail in shot.trails:
        source = _inline_png(trail)
        if source is not None:
            preview += f"<img class=\"trail\" alt=\"motion trails of {name}\" src=\"{source}\">"
    for video in shot.videos:
        preview += f"<a class=\"video\" href=\"{e(_link(video, page_folder))}\">animated preview</a> "
    cells = [
        _cell(e(shot.status.replace("_", " ")), RANK[shot.group], "status"),
        _cell(shot_cell, shot.input),
        _cell(chains, parts or ", ".join(shot.chains)),
        _cell(_number(shot.keys_before), shot.keys_before, "num"),
        _cell(_number(shot.keys_after), shot.keys_after, "num"),
        _cell(_number(shot.msdeval, ".6g"), shot.msdeval, "num"),
        _cell(warnings, len(shot.warnings), ""),
        _cell(_number(shot.seconds, ".2f"), shot.seconds, "num"),
        _cell(preview, len(shot.trails)),
    ]
    return f"<tr class=\"{shot.group}\">{''.join(cells)}</tr>"
