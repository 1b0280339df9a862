"""The seven tabletop skills: ids, names and task strings.

The ids follow the SAC-N-GMM paper: A open drawer, B lightbulb on, C slider left,
D LED on, and the reverse skills A', B', C'. ``A'`` is awkward in shells and file
names, so every skill also has a slug (``A_prime``) and a long name; all three are
accepted wherever a skill is named.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from skillgraph.errors import UnknownSkillError


@dataclass(frozen=True)
class SkillInfo:
    skill_id: str  # "A", "A'", ...
    slug: str  # file-name safe: "A", "A_prime"
    name: str  # "open_drawer"
    description: str


SKILLS: tuple[SkillInfo, ...] = (
    SkillInfo("A", "A", "open_drawer", "pull the drawer open by at least 0.12 m"),
    SkillInfo("B", "B", "turn_on_lightbulb", "flip the switch lever until the lightbulb is on"),
    SkillInfo("C", "C", "move_slider_left", "push the sliding door left by at least 0.15 m"),
    SkillInfo("D", "D", "turn_on_led", "press the button until the LED is on"),
    SkillInfo("A'", "A_prime", "close_drawer", "push the drawer closed"),
    SkillInfo("B'", "B_prime", "turn_off_lightbulb", "flip the switch lever until the lightbulb is off"),
    SkillInfo("C'", "C_prime", "move_slider_right", "push the sliding door right by at least 0.15 m"),
)

SKILL_IDS: tuple[str, ...] = tuple(s.skill_id for s in SKILLS)
EVAL_TASKS: tuple[str, ...] = ("ABCD", "BACD", "CBAD", "DCBA", "ACBD", "BADC", "CADB", "DACB")

_LOOKUP: dict[str, SkillInfo] = {}
for _s in SKILLS:
    for _key in (_s.skill_id, _s.slug, _s.name, _s.slug.replace("_prime", "p")):
        _LOOKUP[_key.lower()] = _s


def skill_info(name: object) -> SkillInfo:
    """Look a skill up by id (``A'``), slug (``A_prime``, ``Ap``) or name (``close_drawer``).

    ``name`` may be any value (e.g. a field of a decoded file): UnknownSkillError when it is
    not a string naming a skill."""
    if not isinstance(name, str):
        raise UnknownSkillError(f"skill must be a string, got {type(name).__name__} {name!r}")
    info = _LOOKUP.get(name.strip().lower())
    if info is None:
        valid = ", ".join(f"{s.skill_id} ({s.name})" for s in SKILLS)
        raise UnknownSkillError(f"unknown skill {name!r}; valid skills: {valid}")
    return info


def canonical_skill_id(name: object) -> str:
    """The canonical id (``A'``) of any accepted spelling."""
    return skill_info(name).skill_id


def completed_in_order(successes: Iterable[bool]) -> int:
    """Skills completed before the first failure (the paper's task metric)."""
    n = 0
    for ok in successes:
        if not ok:
            break
        n += 1
    return n


def parse_task(task: str) -> list[str]:
    """Split a task string such as ``"ABCD"`` or ``"AB'C"`` into skill ids.

    A letter followed by ``'`` is the reverse skill. Raises UnknownSkillError naming
    the position of the first character that is not a skill.
    """
    if not isinstance(task, str) or not task.strip():
        raise UnknownSkillError(f"task must be a non-empty string of skill ids, got {task!r}")
    out: list[str] = []
    text = task.strip()
    i = 0
    while i < len(text):
        token = text[i]
        if i + 1 < len(text) and text[i + 1] == "'":
            token += "'"
        if token not in SKILL_IDS:
            raise UnknownSkillError(
                f"task {task!r}: {token!r} at position {i} is not a skill id (valid: {' '.join(SKILL_IDS)})"
            )
        out.append(token)
        i += len(token)
    return out
