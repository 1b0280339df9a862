"""Write a small file whole or not at all: a reader (or a full disk) never leaves half of one.

The text goes to ``<name>.tmp<pid>`` beside the target and is renamed over it; when any
step fails (no space left, a read-only folder) the temporary file is removed and an
``OSError`` naming the target is raised, so the caller can say what was lost in one line.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

__all__ = ["write_text_atomic"]


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file and a rename; returns the path."""
    target = Path(path)
    tmp = target.with_name(f"{target.name}.tmp{os.getpid()}")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            _write_all(fd, text.encode("utf-8"))
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise OSError(exc.errno, f"cannot write {target}: {exc.strerror or exc}") from None
    return target
