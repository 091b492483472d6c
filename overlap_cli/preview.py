"""Motion-trail stills: the world-space paths of a chain's joints before and after overlap. Pure (numpy +
matplotlib, no bpy).

A trail is where each joint of a processed chain (every chain bone's head, then the last bone's tail) goes over the
frame range, as Blender plays the rig: the paths before (the originals overlap keeps) and after (the result), drawn
in a front (world X-Z) and a side (world Y-Z) orthographic view on the same scale, with a metre scale bar. The
samples are taken by ``blend/preview.py``; this module only draws them. As in ``plot.py``, matplotlib is imported
only when a picture is drawn, and only its object API is used (no ``pyplot``, no display).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

from .files import write_png_atomic

# (label, horizontal world axis, vertical world axis) of each view; Blender's front view looks along +Y.
VIEWS = (("front (X-Z)", 0, 2), ("side (Y-Z)", 1, 2))
BEFORE_STYLE = {"color": "0.6", "linewidth": 1.0, "linestyle": "--", "zorder": 2}
PANEL_IN = 4.2  # each view's size, inches
PREVIEW_FRAMES = 60  # the MP4's default: frames rendered per side at most
PREVIEW_SIZE = "480x270"  # the MP4's default pixels per side


@dataclass(frozen=True)
class Trails:
    """One armature's sampled joints: ``before[f, j]`` and ``after[f, j]`` are the world position (metres) of joint
    ``j`` at ``frames[f]``; ``joints[j]`` is ``(chain, name)`` (a bone's name for its head, ``"<bone> tail"`` for a
    chain's last tail)."""

    armature: str
    frames: np.ndarray
    joints: tuple[tuple[str, str], ...]
    before: np.ndarray
    after: np.ndarray

    def __post_init__(self):
        import numpy as np  # (here and below: the CLI reads this module's defaults at start-up, without numpy)

        shape = (len(self.frames), len(self.joints), 3)
        for name in ("before", "after"):
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"{name}: shape {np.shape(getattr(self, name))}, expected {shape} "
                                 "(frames, joints, xyz)")

    def moved_m(self) -> np.ndarray:
        """Per joint, the largest distance (metres) between its position after and before at the same frame."""
        import numpy as np

        return np.linalg.norm(self.after - self.before, axis=2).max(axis=0) if len(self.frames) else np.zeros(0)


@dataclass(frozen=True)
class PreviewOptions:
    """What ``--preview`` makes: in ``folder``, a trail still per armature and, unless ``max_frames`` is 0, an
    animated preview of at most ``max_frames`` rendered frames per side (the frame step is the smallest that
    keeps under it) of ``size`` (width, height) pixels per side, seen by the file's camera object named ``camera``
    (None: an orthographic one framed on the character). The defaults keep a 250-frame shot to 50 frames
    per side (step 5) at 480x270."""

    folder: Path
    max_frames: int = PREVIEW_FRAMES
    size: tuple[int, int] = (480, 270)
    camera: str | None = None  # the file's camera object to render from (None: one framed on the character)

    def __post_init__(self):
        if self.max_frames < 0:
            raise ValueError(f"max_frames must be 0 or more (got {self.max_frames})")
        if len(self.size) != 2 or min(self.size) < 16 or any(v % 2 for v in self.size):
            raise ValueError(f"size must be two even numbers of pixels, 16 or more (got {self.size})")

    def step(self, frames: int) -> int:
        """The frame step for a shot of ``frames`` whole frames: ceil(frames / max_frames), at least 1."""
        return max(1, math.ceil(frames / self.max_frames)) if self.max_frames else 1

    def to_dict(self) -> dict:
        return {"folder": str(self.folder), "max_frames": self.max_frames, "size": list(self.size),
                "camera": self.camera}

    @classmethod
    def from_dict(cls, data: dict) -> PreviewOptions:
        return cls(Path(data["folder"]), int(data["max_frames"]), tuple(data["size"]), data.get("camera"))


def parse_size(text: str) -> tuple[int, int]:
    """``"480x270"`` -> ``(480, 270)``; ValueError naming what is wrong."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not match:
        raise ValueError(f"{text!r} is not WIDTHxHEIGHT in pixels (e.g. 480x270)")
    size = int(match.group(1)), int(match.group(2))
    if min(size) < 16 or any(v % 2 for v in size):
        raise ValueError(f"{text!r}: width and height must be even and 16 or more (H.264)")
    return size


def file_stem(text: str) -> str:
    """``text`` as a file-name part: anything but letters, digits, ``.``, ``_`` and ``-`` becomes ``_``."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "armature"


def trail_path(folder: Path, stem: str, armature: str) -> Path:
    """Where the trail still of ``armature`` in the output ``stem`` goes: ``<folder>/<stem>.<armature>.trail.png``."""
    return Path(folder) / f"{stem}.{file_stem(armature)}.trail.png"


def video_path(folder: Path, stem: str, armature: str) -> Path:
    """Where the animated preview goes: ``<folder>/<stem>.<armature>.preview.mp4``."""
    return Path(folder) / f"{stem}.{file_stem(armature)}.preview.mp4"


def scale_bar_m(span_m: float) -> float:
    """A round length (1, 2 or 5 times a power of ten, metres) of about a fifth of ``span_m`` (> 0)."""
    if not span_m > 0 or not math.isfinite(span_m):
        return 1.0
    target = span_m / 5
    power = 10.0 ** math.floor(math.log10(target))
    return max(step * power for step in (1, 2, 5) if step * power <= target)


def format_metres(length_m: float) -> str:
    """``0.05`` -> ``"5 cm"``, ``2.0`` -> ``"2 m"``, ``0.002`` -> ``"2 mm"``."""
    for unit, factor in (("m", 1.0), ("cm", 100.0), ("mm", 1000.0)):
        if length_m >= 1 / factor - 1e-12:
            return f"{length_m * factor:g} {unit}"
    return f"{length_m * 1000:g} mm"


def draw_trails(trails: Trails, path_png: Path | str, title: str) -> Path:
    """Draw ``trails`` (front and side views, before dashed grey, after coloured root to tip, the pose at the first
    frame in black) and write a PNG to ``path_png`` atomically. Returns the path."""
    import numpy as np

    try:
        from matplotlib import colormaps
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise ImportError("drawing trails needs matplotlib: pip install 'overlap[plot]'") from None
    if not len(trails.frames) or not trails.joints:
        raise ValueError(f"armature {trails.armature!r}: nothing to draw (no frames or no joints)")
    both = np.concatenate([trails.before, trails.after])
    low, high = both.min(axis=(0, 1)), both.max(axis=(0, 1))
    span = float(max(np.max(high - low), 1e-6))
    margin = 0.08 * span
    bar = scale_bar_m(span)

    fig = Figure(figsize=(PANEL_IN * len(VIEWS), PANEL_IN + 0.7), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(VIEWS), squeeze=False)[0]
    chains = list(dict.fromkeys(chain for chain, _name in trails.joints))
    colours = colormaps["viridis"]
    for ax, (label, h, v) in zip(axes, VIEWS):
        for chain in chains:
            at = [j for j, (c, _n) in enumerate(trails.joints) if c == chain]
            for k, j in enumerate(at):
                colour = colours(0.15 + 0.75 * k / max(len(at) - 1, 1))
                ax.plot(trails.before[:, j, h], trails.before[:, j, v], **BEFORE_STYLE,
                        label="before" if (chain, k) == (chains[0], 0) else None)
                ax.plot(trails.after[:, j, h], trails.after[:, j, v], color=colour, linewidth=1.4, zorder=3,
                        label="after (root dark, tip light)" if (chain, k) == (chains[0], 0) else None)
            ax.plot(trails.after[0, at, h], trails.after[0, at, v], "-o", color="black", linewidth=0.8,
                    markersize=2.5, zorder=4, label=f"pose at frame {trails.frames[0]:g}" if chain == chains[0]
                    else None)
        centre_h, centre_v = (low[h] + high[h]) / 2, (low[v] + high[v]) / 2
        half = span / 2 + margin
        ax.set_xlim(centre_h - half, centre_h + half)
        ax.set_ylim(centre_v - half, centre_v + half)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(label, fontsize=9)
        # the metre scale: a bar in data units (the views are orthographic and share one scale)
        x0, y0 = centre_h - half + 0.5 * margin, centre_v - half + 0.5 * margin
        ax.plot([x0, x0 + bar], [y0, y0], color="black", linewidth=2.5, solid_capstyle="butt", zorder=5)
        ax.text(x0 + bar / 2, y0 + 0.25 * margin, format_metres(bar), ha="center", va="bottom", fontsize=8)
    axes[0].legend(loc="upper left", fontsize=7)
    fig.suptitle(title, fontsize=10)

    target = Path(path_png)
    write_png_atomic(target, fig, dpi=100)
    return target
