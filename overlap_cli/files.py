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


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
