"""Whole-or-nothing file writes: every file wm-bo replaces goes through :func:`atomic_write`.

The content goes to a temporary file of a name no other writer uses, in the target's own
folder (a rename within one file system is atomic), is forced to disk and renamed over the
target. A reader then sees the old file or the new one, never a torn one; two writers of one
file never write into each other's temporary file; a process killed mid-write leaves at most a
stray ``.<name>.*.tmp``, never a damaged target.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

_UMASK = os.umask(0)
os.umask(_UMASK)  # read once, at import: os.umask has no read-only form
"""The process's umask: a file written here gets the mode ``open()`` would give it."""


def atomic_write(path: str | Path, content: str | bytes | Callable[[Path], object]) -> None:
    """Replace ``path`` with ``content`` atomically.

    Args:
        path: The file to write (its folder must exist).
        content: Text (written as UTF-8), bytes, or a function that writes the file it is
            given (a temporary path), such as ``lambda p: frame.to_csv(p, index=False)``.

    """
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    tmp = Path(name)
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), 0o666 & ~_UMASK)  # mkstemp's file is private (0600)
            if not callable(content):
                fh.write(content.encode() if isinstance(content, str) else content)
        if callable(content):
            content(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
