"""Safe file writes and hashes. Pure (no bpy).

Every file overlap produces is first written to a temporary file in the target
folder, flushed to disk, then renamed over the target: a reader sees either the
old file or the complete new one, never a partial one.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

TEMP_MARK = ".overlap-tmp-"


def temp_path_for(target: Path, suffix: str = "") -> Path:
    """A hidden temporary name beside ``target`` (same folder, so the rename is atomic)."""
    return target.with_name(f".{target.stem}{TEMP_MARK}{os.getpid()}{suffix or target.suffix}")


def fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def commit(temp: Path, target: Path) -> None:
    """fsync ``temp``, rename it over ``target`` and fsync the folder so the rename survives a crash."""
    fsync_file(temp)
    os.replace(temp, target)
    dir_fd = os.open(target.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def write_text_atomic(target: Path, text: str) -> None:
    temp = temp_path_for(target)
    try:
        with open(temp, "w", encoding="utf-8") as handle:
            handle.write(text)
        commit(temp, target)
    finally:
        temp.unlink(missing_ok=True)


def write_png_atomic(target: Path, figure, dpi: int) -> None:
    """Save a matplotlib ``figure`` as a PNG at ``target``, whole or not at all."""
    temp = temp_path_for(target, ".png")
    try:
        figure.savefig(temp, format="png", dpi=dpi)
        commit(temp, target)
    finally:
        temp.unlink(missing_ok=True)


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
ZSTD_SEEKABLE_FOOTER = b"\xb1\xea\x92\x8f"  # Blender writes zstd in the seekable format, seek table last


def blend_is_complete(path: Path) -> bool | None:
    """Does the .blend end the way a fully written one does?

    Plain files end with an ``ENDB`` block; zstd files with the seek-table footer.
    None when the format cannot be checked this way (old gzip files). Blender itself
    may report success on a write cut short by a file-size limit, so every output
    is checked.
    """
    with open(path, "rb") as handle:
        head = handle.read(7)
        handle.seek(0, os.SEEK_END)
        size = handle.tell()
        handle.seek(max(0, size - 32))
        tail = handle.read()
    if head.startswith(b"BLENDER"):
        return b"ENDB" in tail
    if head.startswith(ZSTD_MAGIC):
        return tail.endswith(ZSTD_SEEKABLE_FOOTER)
    return None
