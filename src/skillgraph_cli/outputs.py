"""Output folders of the training commands: a previous run is never overwritten silently."""

from __future__ import annotations

from pathlib import Path

from skillgraph.errors import OutputExistsError

__all__ = ["refuse_previous_run"]


def refuse_previous_run(out: Path, overwrite: bool, resume: Path | None = None) -> None:
    """OutputExistsError when ``out`` holds a previous run (its ``summary.json`` or ``agent/``),
    unless ``overwrite``, or ``resume`` continues that very run (an agent folder inside ``out``)."""
    if not ((out / "summary.json").exists() or (out / "agent").exists()):
        return
    if overwrite:
        return
    if resume is not None and out.resolve() in Path(resume).resolve().parents:
        return
    raise OutputExistsError(f"{out} holds a previous run (summary.json / agent/); pass --overwrite to replace "
                            "it, or another --out")
