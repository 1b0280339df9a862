"""Silence the C-level banners PyBullet prints on import and connect ("pybullet build
time", "argv[0]="): they land in users' tables and logs and say nothing useful."""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def c_stdout_silenced():
    """Redirect file descriptor 1 to /dev/null for the duration (Python's sys.stdout is flushed first)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # pytest capture or no real stdout: nothing to do
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)
