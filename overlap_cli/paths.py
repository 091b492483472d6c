"""Where each run reads and writes. Pure (no bpy)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import UsageError

if TYPE_CHECKING:  # annotations only: the CLI imports this module for ``--help`` (DEFAULT_TEMPLATE), without config
    from .config import Config

DEFAULT_TEMPLATE = "{stem}.overlap.blend"


@dataclass(frozen=True)
class Paths:
    input: Path
    output: Path
    report: Path | None


def report_for(output: Path) -> Path:
    return output.with_name(f"{output.stem}.report.json")


def resolve_paths(config: Config, input_: Path | None, output: Path | None, report: Path | None,
                  in_place: bool) -> Paths:
    """One file: command line beats config. Default output ``<stem>.overlap.blend`` beside the input, report beside it."""
    src = input_ or config.input
    if src is None:
        raise UsageError("no input .blend: give -i/--input, FILE arguments or 'input:' in the config",
                         where=str(config.path))
    src = src.resolve()
    dst = output or config.output or (src if in_place else src.with_name(DEFAULT_TEMPLATE.format(stem=src.stem)))
    dst = dst.resolve()
    _check_output(src, dst, in_place)
    rep = (report or config.report or report_for(dst)).resolve()
    if not rep.parent.is_dir():
        raise UsageError("report folder does not exist", where=str(rep.parent))
    return Paths(src, dst, rep)


def plan_batch(inputs: list[Path], output_dir: Path | None, template: str, in_place: bool) -> list[Paths]:
    """Many files: output from ``template`` ({stem}, {name}) in ``output_dir`` or beside each input."""
    plans, seen = [], {}
    if not in_place:
        _check_template(template)
    for src in inputs:
        src = src.resolve()
        try:
            name = src.name if in_place else template.format(stem=src.stem, name=src.name)
        except (KeyError, IndexError, ValueError) as exc:
            raise UsageError(f"bad output template {template!r}: use {{stem}} or {{name}} ({exc})",
                             where="--output-template") from None
        dst = ((output_dir.resolve() if output_dir else src.parent) / name).resolve()
        if dst in seen:
            raise UsageError(f"two inputs would write the same output {dst} ({seen[dst]} and {src})",
                             where="--output-template")
        seen[dst] = src
        _check_output(src, dst, in_place)
        plans.append(Paths(src, dst, report_for(dst)))
    return plans


def _check_template(template: str) -> None:
    """A template names a file, in --output-dir or beside its input: no folder in it (``../``, ``a/``, an absolute
    path), and a ``.blend`` (Blender saves any name, but nothing would open it as one)."""
    try:
        name = template.format(stem="x", name="x.blend")
    except (KeyError, IndexError, ValueError) as exc:
        raise UsageError(f"bad output template {template!r}: use {{stem}} or {{name}} ({exc})",
                         where="--output-template") from None
    if "/" in name or "\\" in name or name in (".", "..") or Path(name).name != name:
        raise UsageError(f"output template {template!r} is not a file name: it may not name a folder (outputs go "
                         "in --output-dir, or beside each input)", where="--output-template")
    if not name.endswith(".blend") or name == ".blend":
        raise UsageError(f"output template {template!r} does not give a name ending in .blend "
                         "(e.g. '{stem}.overlap.blend')", where="--output-template")


def _check_output(src: Path, dst: Path, in_place: bool) -> None:
    if dst == src and not in_place:
        raise UsageError("output is the input file: pass --in-place to overwrite it", where=str(dst))
    if not dst.parent.is_dir():
        raise UsageError("output folder does not exist", where=str(dst.parent))
