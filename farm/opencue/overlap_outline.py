"""overlap as a render-farm pre-pass on OpenCue: a PyOutline job with an overlap layer and render layers after it.

    python farm/opencue/overlap_outline.py --config /show/cfg/tail.yaml --input-list /show/shots.txt \\
        --output-dir /show/out --shards 4 --frames 1-120 \\
        --render-command 'blender -b {blend} -o /show/renders/{stem}/###### -f {frame}'          # prints the job
    ... --launch                                                                        # submits it to Cuebot

Needs ``opencue-pyoutline`` (PyPI) where it runs; ``--launch`` also a reachable Cuebot (the usual
``opencue.yaml``/``OPENCUE_HOSTS`` settings). Without ``--launch`` it prints the job spec it would submit.

Layer ``overlap`` has one frame per shard: frame I runs ``overlap apply CONFIG --inputs-from LIST --output-dir
OUT --shard I/N`` (OpenCue puts the frame number in ``#IFRAME#``), so the N frames split the list with no
coordination and every shot is processed exactly once (``overlap apply --shard``). A shot that fails fails
its frame (exit code 1), and the frame's log has one line per shot. One layer ``render_<stem>`` per shot
depends on the whole overlap layer (OpenCue's layer-on-layer dependency) and runs ``--render-command`` per
frame of ``--frames`` with ``{blend}`` (the processed file), ``{stem}`` and ``{frame}`` filled in. The default
render command only echoes what it would render: the place a studio's render goes.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import sys
from pathlib import Path

import outline
import outline.cuerun
from outline.backend import cue
from outline.modules.shell import Shell

DEFAULT_RENDER = "echo render {blend} frame {frame}"
OUTPUT_TEMPLATE = "{stem}.overlap.blend"  # overlap apply's default --output-template


def read_shots(input_list: Path) -> list[str]:
    """The .blend paths of the list, one per line (blank lines ignored), as overlap's --inputs-from reads them."""
    return [line.strip() for line in Path(input_list).read_text(encoding="utf-8").splitlines() if line.strip()]


def layer_name(stem: str) -> str:
    """An OpenCue layer name for a shot: letters, digits and underscores."""
    return "render_" + re.sub(r"[^A-Za-z0-9_]", "_", stem)


def build_outline(config: str, input_list: str, output_dir: str, shards: int, *, overlap: str = "overlap",
                  jobs: int = 1, frames: str = "1", render_command: str = DEFAULT_RENDER, name: str = "overlap",
                  show: str | None = None, shot: str | None = None, user: str | None = None) -> outline.Outline:
    """The job: layer ``overlap`` (frames 1..shards) and a ``render_<stem>`` layer per shot of ``input_list``."""
    if shards < 1:
        raise ValueError(f"shards must be at least 1, not {shards}")
    # farm hosts do not share the submitter's working directory: every path goes absolute
    config, input_list, output_dir = (os.path.abspath(p) for p in (config, input_list, output_dir))
    shots = read_shots(Path(input_list))
    names: dict[str, str] = {}
    for path in shots:
        layer = layer_name(Path(path).stem)
        if layer in names:
            raise ValueError(f"{names[layer]} and {path} would both render as layer {layer}")
        names[layer] = path
    ol = outline.Outline(name, show=show, shot=shot, user=user)
    prepass = Shell("overlap", command=shlex.join([
        overlap, "apply", config, "--inputs-from", input_list, "--output-dir", output_dir,
        "--shard", f"#IFRAME#/{shards}", "--jobs", str(jobs)]), range=f"1-{shards}", chunk=1)
    ol.add_layer(prepass)
    for path in shots:
        stem = Path(path).stem
        blend = str(Path(output_dir) / OUTPUT_TEMPLATE.format(stem=stem))
        render = Shell(layer_name(stem), command=render_command.format(
            blend=shlex.quote(blend), stem=shlex.quote(stem), frame="#IFRAME#"), range=frames, chunk=1)
        render.depend_all(prepass)
        ol.add_layer(render)
    return ol


def job_spec(ol: outline.Outline) -> str:
    """The OpenCue job spec (XML) of ``ol``, as Cuebot receives it; the commands run as written (no pycuerun)."""
    return cue.serialize_simple(outline.cuerun.OutlineLauncher(ol))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", required=True, help="overlap config (YAML) applied to every shot")
    parser.add_argument("--input-list", required=True, help="text file with one .blend path per line")
    parser.add_argument("--output-dir", required=True, help="where the processed files and reports go")
    parser.add_argument("--shards", type=int, default=1, help="frames of the overlap layer (default 1)")
    parser.add_argument("--jobs", type=int, default=1, help="Blender processes per overlap frame (default 1)")
    parser.add_argument("--frames", default="1", help="frame range of each render layer (default 1)")
    parser.add_argument("--render-command", default=DEFAULT_RENDER,
                        help="shell command per render frame; {blend}, {stem}, {frame} are filled in")
    parser.add_argument("--overlap", default="overlap", help="the overlap executable on the hosts")
    parser.add_argument("--name", default="overlap", help="job name")
    parser.add_argument("--show")
    parser.add_argument("--shot")
    parser.add_argument("--launch", action="store_true", help="submit to Cuebot instead of printing the job spec")
    args = parser.parse_args(argv)
    try:
        ol = build_outline(args.config, args.input_list, args.output_dir, args.shards, overlap=args.overlap,
                           jobs=args.jobs, frames=args.frames, render_command=args.render_command, name=args.name,
                           show=args.show, shot=args.shot)
    except (OSError, ValueError) as exc:
        print(f"overlap_outline: error: {exc}", file=sys.stderr)
        return 2
    if args.launch:
        outline.cuerun.launch(ol, use_pycuerun=False)
    else:
        print(job_spec(ol))
    return 0


if __name__ == "__main__":
    sys.exit(main())
