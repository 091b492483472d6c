"""Previews of a processed file: ``overlap preview FILE`` and ``overlap apply --preview DIR``.

Per processed armature, a motion-trail still (``preview.draw_trails``): its chain joints' world paths before and
after overlap. Sampling the "before" puts the processed actions back to their originals in the open file, so a
preview is made only from a file that is never saved afterwards: ``preview_file`` loads the file and never saves
it; ``preview_applied`` runs once ``apply`` has written its output.
"""

from __future__ import annotations

import time
from pathlib import Path

from .. import __version__, engine
from ..blend import BLENDER_VERSION, scene
from ..blend.preview import TrailTarget, processed_targets, sample_trails, shown_range
from ..config import Config
from ..errors import InputError
from ..preview import draw_trails, trail_path

SCHEMA = "overlap.preview/1"  # overlap preview --json: overlap_cli/schemas/preview-1.json
DEFAULT_STEP = 1  # frames between trail samples: every frame (one evaluation each, ~1 ms on a small rig)


def preview_file(path: Path, folder: Path, *, step: int = DEFAULT_STEP) -> dict:
    """The trail stills of every action overlap processed in ``path`` (on the armature that plays it), written into
    ``folder`` as ``<stem>.<armature>.trail.png``; the file is never written. Returns an ``overlap.preview/1``
    document: ``previews``,
    one entry per armature (``armature``, ``trail`` path, ``frame_range``, ``moved_m``: per chain, the largest
    distance in metres a joint moved between before and after at one frame). A file overlap did not process is
    an InputError."""
    report = {"schema": SCHEMA, "tool": {"name": "overlap", "version": __version__}, "blender": BLENDER_VERSION,
              "input": None, "previews": [], "timings_s": {}}
    report["input"] = engine.open_file(path, report["timings_s"])
    targets = processed_targets(str(path))
    if not targets:
        raise InputError("nothing to preview: overlap processed no action of an armature in it", where=str(path))
    report["previews"] = _draw(targets, folder, path.stem, step, report["timings_s"])
    return report


def preview_applied(config: Config, report: dict, folder: Path, stem: str, *, step: int = DEFAULT_STEP) -> list[dict]:
    """The trail stills of the armatures ``apply`` just processed (``report["armatures"]``, its chains' bones from
    ``report["chains"]``), named after the output ``stem``; call it after the output is saved (the open file is
    changed). Returns the ``previews`` entries, as ``preview_file``."""
    targets = []
    for target, outcome in zip(engine.targets(config), report["armatures"]):
        chains = {name: list(report["chains"][name]["bones"]) for name in outcome["chains"]}
        targets.append(TrailTarget(target.armature, target.action, target.slot, target.label, chains,
                                   shown_range(target.action, tuple(outcome["frame_range"]))))
    return _draw(targets, folder, stem, step, report["timings_s"])


def _draw(targets: list[TrailTarget], folder: Path, stem: str, step: int, timings: dict) -> list[dict]:
    started = time.perf_counter()
    folder.mkdir(parents=True, exist_ok=True)
    entries = []
    for trails, target in zip(sample_trails(targets, step), targets):
        png = draw_trails(trails, trail_path(folder, stem, target.obj.name),
                          f"{stem}: {trails.armature}, frames {target.frame_range[0]}-{target.frame_range[1]} "
                          f"({scene.fps():g} fps): joint paths before (dashed) and after overlap")
        moved = trails.moved_m()
        per_chain = {}
        for (chain, _name), distance in zip(trails.joints, moved):
            per_chain[chain] = max(per_chain.get(chain, 0.0), float(distance))
        entries.append({"armature": trails.armature, "trail": str(png), "video": None,
                        "frame_range": list(target.frame_range),
                        "moved_m": per_chain})
    timings["preview"] = timings.get("preview", 0.0) + time.perf_counter() - started
    return entries
