"""Reading the project's JSON files: every way a file can fail to decode is one line naming it.

A file handed to a loader may come from anywhere: missing, unreadable, not UTF-8, not JSON,
NaN where JSON has none, or nested so deeply (``"[" * 100000``) that the decoder raises
RecursionError. ``read_json`` turns each into the caller's error type, naming the file and
what it was read as, so no loader prints a traceback for a bad file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from skillgraph.errors import SkillgraphError


def read_json(path: str | Path, what: str, error: type[SkillgraphError] = SkillgraphError,
              allow_constants: bool = False) -> Any:
    """The decoded JSON of ``path`` (a ``what``: "skill file", "SAC-Q scheduler", ...).

    ``error`` is raised, with a one-line message naming ``what`` and the file, when it cannot
    be read or decoded. ``allow_constants``: accept NaN/Infinity (Python's json writes them;
    JSON has none) -- only for files whose free-form provenance may hold one.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{what} {p} is not valid JSON: not UTF-8 ({exc.reason} at byte {exc.start})") from exc
    except OSError as exc:
        if not p.exists():
            raise error(f"{what} {p} does not exist") from exc
        raise error(f"{what} {p} cannot be read: {exc.strerror or exc}") from exc
    try:
        return json.loads(text, parse_constant=None if allow_constants else _reject_constant)
    except RecursionError:
        # from None: the chained traceback would be thousands of frames deep
        raise error(f"{what} {p}: JSON nested too deeply to be a {what}") from None
    except _ConstantError as exc:
        raise error(f"{what} {p}: {exc}") from exc
    except ValueError as exc:  # JSONDecodeError, and an integer of over 4300 digits
        raise error(f"{what} {p} is not valid JSON: {exc}") from exc


class _ConstantError(ValueError):
    """NaN/Infinity in a file that must hold finite numbers only."""


def _reject_constant(name: str) -> float:
    # JSON has no NaN/Infinity; Python's json accepts them unless told not to.
    raise _ConstantError(f"non-standard JSON constant {name}")
