"""Previews of a processed file: ``overlap preview FILE`` and ``overlap apply --preview DIR``.

Per processed armature, a motion-trail still (``preview.draw_trails``): its chain joints' world paths before and
after overlap; and an animated preview (``blend/video.py``): before and after side by side, an MP4. Sampling the "before" puts the processed actions back to their originals in the open file, so a
preview is made only from a file that is never saved afterwards: ``preview_file`` loads the file and never saves
it; ``preview_applied`` runs once ``apply`` has written its output.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from .. import __version__, engine
from ..blend import BLENDER_VERSION, scene
from ..blend.preview import TrailTarget, frame_steps, processed_targets, sample_trails, shown_range
from ..config import Config
from ..errors import InputError
from ..preview import PreviewOptions, draw_trails, trail_path, video_path

SCHEMA = "overlap.preview/1"  # overlap preview --json: overlap_cli/schemas/preview-1.json
DEFAULT_STEP = 1  # frames between trail samples: every frame (one evaluation each, ~1 ms on a small rig)


def preview_file(path: Path, options: PreviewOptions) -> dict:
    """The previews of every action overlap processed in ``path`` (on the armature that plays it), written into
    ``options.folder`` as ``<stem>.<armature>.trail.png`` (and ``.preview.mp4``); the file is never written.
    Returns an ``overlap.preview/1`` document: ``previews``, one entry per armature (``armature``, ``trail`` and
    ``video`` paths, ``frame_range``, ``moved_m``: per chain, the largest distance in metres a joint moved between
    before and after at one frame). A file overlap did not process is an InputError."""
    report = {"schema": SCHEMA, "tool": {"name": "overlap", "version": __version__}, "blender": BLENDER_VERSION,
              "input": None, "previews": [], "timings_s": {}}
    report["input"] = engine.open_file(path, report["timings_s"])
    check_camera(options, f"{path} --camera")
    targets = processed_targets(str(path))
    if not targets:
        raise InputError("nothing to preview: overlap processed no action of an armature in it", where=str(path))
    report["previews"] = _make(targets, options, path.stem, report["timings_s"])
    return report


def preview_applied(config: Config, report: dict, options: PreviewOptions, stem: str) -> list[dict]:
    """The previews of the armatures ``apply`` just processed (``report["armatures"]``, its chains' bones from
    ``report["chains"]``), named after the output ``stem``; call it after the output is saved (the open file is
    changed). Returns the ``previews`` entries, as ``preview_file``."""
    targets = []
    for target, outcome in zip(engine.targets(config), report["armatures"]):
        chains = {name: list(report["chains"][name]["bones"]) for name in outcome["chains"]}
        targets.append(TrailTarget(target.armature, target.action, target.slot, target.label, chains,
                                   shown_range(target.action, tuple(outcome["frame_range"]))))
    return _make(targets, options, stem, report["timings_s"])


def check_camera(options: PreviewOptions | None, where: str) -> None:
    """Refuse (InputError, naming ``where``) a camera the open file lacks, before anything is processed."""
    if options is not None and options.camera and options.max_frames:
        from ..blend.video import find_camera

        find_camera(options.camera, where)


def _make(targets: list[TrailTarget], options: PreviewOptions, stem: str, timings: dict) -> list[dict]:
    started = time.perf_counter()
    folder = options.folder
    folder.mkdir(parents=True, exist_ok=True)
    movies = [_Movie(t, options, video_path(folder, stem, t.obj.name)) for t in targets] if options.max_frames else []
    try:
        all_trails = sample_trails(targets, DEFAULT_STEP, phase=lambda name: [m.render(name) for m in movies])
        for movie in movies:
            movie.finish()
    finally:
        for movie in movies:
            movie.clean()
    entries = []
    for i, (trails, target) in enumerate(zip(all_trails, targets)):
        png = draw_trails(trails, trail_path(folder, stem, target.obj.name),
                          f"{stem}: {trails.armature}, frames {target.frame_range[0]}-{target.frame_range[1]} "
                          f"({scene.fps():g} fps): joint paths before (dashed) and after overlap")
        per_chain = {}
        for (chain, _name), distance in zip(trails.joints, trails.moved_m()):
            per_chain[chain] = max(per_chain.get(chain, 0.0), float(distance))
        entries.append({"armature": trails.armature, "trail": str(png),
                        "video": str(movies[i].target) if movies else None,
                        "frame_range": list(target.frame_range), "moved_m": per_chain})
    timings["preview"] = timings.get("preview", 0.0) + time.perf_counter() - started
    return entries


class _Movie:
    """One armature's animated preview: its frames rendered after and before (``render``), then the MP4."""

    def __init__(self, target: TrailTarget, options: PreviewOptions, path: Path):
        from ..blend import video

        self.video, self.target, self.options = video, path, options
        self.rig = target
        start, end = target.frame_range
        self.step = options.step(end - start + 1)
        self.frames = frame_steps(target.frame_range, self.step)
        self.bones = list(dict.fromkeys(b for names in target.chains.values() for b in names))
        self.folder = video.scratch_folder(path)
        self.view = None
        self.camera = video.find_camera(options.camera, str(path)) if options.camera else None  # (checked before)
        self.rendered: dict[str, list[Path]] = {}

    def render(self, phase: str) -> None:
        t = self.rig
        if self.view is None and self.camera is None:  # framed on the result's motion (the originals' is close)
            width, height = self.options.size
            self.view = self.video.framing(t.obj, t.action, t.slot, self.frames, width / height)
        self.rendered[phase] = self.video.render_phase(t.obj, t.action, t.slot, self.bones, self.frames, self.folder,
                                                       phase, self.options.size, self.view, self.camera)

    def finish(self) -> None:
        self.video.side_by_side(self.rendered["before"], self.rendered["after"], self.options.size,
                                scene.fps() / self.step, self.target)

    def clean(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)
