"""Checks the CLI makes before any work: output and cache folders exist or can be made, and are writable."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from vpdrake.util.errors import VpdrakeError


def _nearest_existing(path: Path) -> Path:
    """path itself or its closest ancestor that exists."""
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe(folder: Path) -> str | None:
    """Why a file cannot be created in folder (it is tried: permission bits do not tell root's truth), or None."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".vpdrake-probe.", dir=folder)
    except OSError as e:
        return e.strerror or type(e).__name__
    os.close(fd)
    os.unlink(tmp)
    return None


def _check_parent(path: Path, option: str, fix: str) -> None:
    """The folder path would be created in is a writable folder."""
    base = _nearest_existing(path.parent)
    if not base.is_dir():
        raise VpdrakeError(f"{option} {path}: {base} is a file, so no folder can be made under it; {fix}")
    problem = _probe(base)
    if problem:
        raise VpdrakeError(f"{option} {path}: cannot write in {base} ({problem}); {fix}")


def check_output_folder(path: str | Path, option: str = "--out") -> Path:
    """path as an output folder (created or replaced): not a file, under a writable folder; raises VpdrakeError."""
    path = Path(path)
    fix = "choose a folder you can write to"
    if path.exists() and not path.is_dir():
        raise VpdrakeError(f"{option} {path}: exists and is not a folder; name a folder (it is created) or remove the file")
    _check_parent(path, option, fix)
    if path.is_dir() and (problem := _probe(path)):
        raise VpdrakeError(f"{option} {path}: cannot write in it ({problem}); {fix}")
    return path


def check_output_file(path: str | Path, option: str = "--json") -> Path:
    """path as an output file (created or replaced): not a folder, in a writable folder; raises VpdrakeError."""
    path = Path(path)
    if path.is_dir():
        raise VpdrakeError(f"{option} {path}: is a folder; name a file")
    _check_parent(path, option, "choose a file in a folder you can write to")
    return path


def check_cache_folder() -> Path:
    """The cache folder (VPDRAKE_CACHE or the default), made if missing and writable; raises VpdrakeError."""
    from vpdrake.util.folders import cache_dir

    fix = "set VPDRAKE_CACHE to a folder you can write to (or unset it)"
    named = os.environ.get("VPDRAKE_CACHE")
    if named and Path(named).exists() and not Path(named).is_dir():
        raise VpdrakeError(f"cache folder {named}: is a file, not a folder; {fix}")
    try:
        root = cache_dir()
    except OSError as e:
        where = e.filename or os.environ.get("VPDRAKE_CACHE", "the cache folder")
        raise VpdrakeError(f"cache folder {where}: {e.strerror or type(e).__name__}; {fix}") from None
    problem = _probe(root)
    if problem:
        raise VpdrakeError(f"cache folder {root}: cannot write in it ({problem}); {fix}")
    return root
