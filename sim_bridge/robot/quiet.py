"""Silence the C-level banners PyBullet prints on import ("pybullet build time", on
stderr) and on connect ("argv[0]=", on stdout): they land in users' tables and logs
and say nothing useful. Python exceptions still propagate once the fds are restored."""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def c_output_silenced(streams=("stdout",)):
    """Point the file descriptors of ``streams`` at /dev/null for the duration."""
    saved: list[tuple[int, int]] = []
    try:
        for name in streams:
            stream = getattr(sys, name)
            try:
                fd = stream.fileno()
            except (AttributeError, OSError, ValueError):  # captured (pytest) or no real fd
                continue
            stream.flush()
            saved.append((fd, os.dup(fd)))
            with open(os.devnull, "w") as devnull:
                os.dup2(devnull.fileno(), fd)
        yield
    finally:
        for fd, copy in reversed(saved):
            os.dup2(copy, fd)
            os.close(copy)
