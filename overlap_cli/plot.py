"""Curve pictures: one panel per bone with its original, result and reference curves. Pure (numpy + matplotlib, no bpy).

matplotlib is an optional extra (``pip install 'overlap[plot]'``); it is imported
only when a picture is drawn, and only its object API is used (``Figure`` +
the Agg canvas, no ``pyplot``), so drawing never changes global matplotlib state
or needs a display.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .files import write_png_atomic

# How each known series is drawn; other labels get matplotlib's colour cycle.
STYLES = {
    "original": {"color": "0.55", "linewidth": 1.2, "linestyle": "--", "zorder": 2},
    "result": {"color": "C0", "linewidth": 1.8, "zorder": 3},
    "reference": {"color": "C3", "linewidth": 1.0, "linestyle": ":", "zorder": 4},
}
PANEL_HEIGHT_IN = 1.7
WIDTH_IN = 8.0


def plot_chain(path_png: Path | str, title: str, frames: Sequence[float] | np.ndarray,
               bones: Mapping[str, Mapping[str, Sequence[float] | np.ndarray]]) -> Path:
    """Draw one panel per bone (root first, in ``bones`` order) and write a PNG to ``path_png``.

    ``frames`` are the x values shared by every series; ``bones[bone][label]`` are the
    values of one series (e.g. ``"original"``, ``"result"``, ``"reference"``) at those
    frames, in the channel's units. The file is written atomically (temporary file in
    the same folder, then renamed). Returns the path.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise ImportError("drawing curves needs matplotlib: pip install 'overlap[plot]'") from None
    x = np.asarray(frames, dtype=np.float64)
    if x.ndim != 1 or not len(x):
        raise ValueError(f"frames must be a non-empty 1-D sequence (got shape {x.shape})")
    if not bones:
        raise ValueError("nothing to draw: no bones")
    series = {}
    for bone, curves in bones.items():
        if not curves:
            raise ValueError(f"bone {bone!r}: no curves")
        series[bone] = {}
        for label, values in curves.items():
            y = np.asarray(values, dtype=np.float64)
            if y.shape != x.shape:
                raise ValueError(f"bone {bone!r}, {label!r}: {y.size} values for {x.size} frames")
            series[bone][label] = y

    fig = Figure(figsize=(WIDTH_IN, 0.9 + PANEL_HEIGHT_IN * len(series)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(series), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (bone, curves) in zip(axes, series.items()):
        for label, y in curves.items():
            ax.plot(x, y, label=label, **STYLES.get(label, {}))
        ax.set_title(bone, loc="left", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
    axes[0].legend(loc="upper right", fontsize=8, ncols=len(next(iter(series.values()))))
    axes[-1].set_xlabel("frame")
    fig.suptitle(title, fontsize=10)

    target = Path(path_png)
    write_png_atomic(target, fig, dpi=110)
    return target
