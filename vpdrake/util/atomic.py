"""Atomic output: write to a temporary file (or folder) beside the target, then one rename over it.

Temporaries still pending are listed (`pending_temporaries`) so that an interrupt handler that must
end the process at once can remove them.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path (same folder, same suffix) that replaces `path` only on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    _PENDING.add(tmp_path)
    try:
        yield tmp_path
        if tmp_path.exists():  # a writer may have replaced the file; mkstemp made it private (0600)
            os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()
        _PENDING.discard(tmp_path)


_PENDING: set[Path] = set()
_RENAME_EXCHANGE = 2  # linux/fs.h
_AT_FDCWD = -100


def _umask() -> int:
    """The process's file-creation mask (read by setting it and putting it back)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def pending_temporaries() -> list[Path]:
    """Temporary files and folders of atomic writes in progress (for emergency clean-up)."""
    return list(_PENDING)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux renameat2 RENAME_EXCHANGE); False where the system cannot."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (22, 38, 95):  # EINVAL, ENOSYS, EOPNOTSUPP: a kernel or file system without exchange
        return False
    raise OSError(err, os.strerror(err), str(b))


@contextlib.contextmanager
def replace_folder(target: str | Path) -> Iterator[Path]:
    """Yield an empty sibling folder; on success it replaces `target` as a whole, else it is removed.

    A new target is one rename; an existing one is swapped in one step (renameat2), so a reader sees
    the old folder or the new one, never a mix. Without that call the old folder is moved aside first
    (a reader may briefly find no folder, still never a mix).
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    _PENDING.add(tmp)
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it private; the result is an ordinary folder
        if not target.exists():
            os.rename(tmp, target)
        elif not _exchange(tmp, target):
            aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
            _PENDING.add(aside)
            os.replace(target, aside)  # onto the empty folder just made
            os.rename(tmp, target)
            shutil.rmtree(aside, ignore_errors=True)
            _PENDING.discard(aside)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # after a swap this is the old folder
        _PENDING.discard(tmp)


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write a binary file atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write a UTF-8 text file with "\\n" line ends (on every platform) atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="\n")


def write_json_atomic(path: str | Path, data: Any) -> None:
    """Write JSON (indented, UTF-8) atomically."""
    write_text_atomic(path, json.dumps(data, indent=2) + "\n")
