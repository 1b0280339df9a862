"""Each scene's skills: ids, names and task strings, one :class:`SkillTable` per scene.

The tabletop's ids follow the SAC-N-GMM paper: A open drawer, B lightbulb on, C slider
left, D LED on, and the reverse skills A', B', C'. ``A'`` is awkward in shells and file
names, so every skill also has a slug (``A_prime``) and a long name; all three are
accepted wherever a skill is named. A tabletop task is a string of ids (``"AB'C"``).

The kitchen's seven are Franka Kitchen's subtasks, named as the env names them with ``_``
for the space (``bottom_burner``); a kitchen task is their names separated by spaces,
commas or ``->``. Names are unique across scenes, so :func:`skill_info` answers for any.
"""

from __future__ import annotations

import re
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

KITCHEN_SKILL_INFO: tuple[SkillInfo, ...] = (
    SkillInfo("microwave", "microwave", "open_microwave", "pull the microwave door open"),
    SkillInfo("kettle", "kettle", "move_kettle", "lift the kettle from the bottom left burner to the top left one"),
    SkillInfo("bottom_burner", "bottom_burner", "turn_on_bottom_burner", "turn the bottom burner's knob on"),
    SkillInfo("top_burner", "top_burner", "turn_on_top_burner", "turn the top burner's knob on"),
    SkillInfo("light_switch", "light_switch", "turn_on_light", "slide the light switch on"),
    SkillInfo("slide_cabinet", "slide_cabinet", "open_slide_cabinet", "slide the cabinet door open"),
    SkillInfo("hinge_cabinet", "hinge_cabinet", "open_hinge_cabinet", "swing the hinged cabinet's left door open"),
)
# D4RL's kitchen-mixed order, the task SPiRL and SkiMo report on.
KITCHEN_D4RL_TASK = "microwave kettle bottom_burner light_switch"


def _keys(info: SkillInfo) -> tuple[str, ...]:
    return tuple(k.lower() for k in (info.skill_id, info.slug, info.name, info.slug.replace("_prime", "p")))


@dataclass(frozen=True)
class SkillTable:
    """One scene's skills and its task syntax: ``letters`` tasks are id strings (``"AB'C"``),
    the others names separated by spaces, commas or ``->``."""

    scene: str
    skills: tuple[SkillInfo, ...]
    eval_tasks: tuple[str, ...]
    letters: bool

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(s.skill_id for s in self.skills)

    def info(self, name: object) -> SkillInfo:
        """The skill of this scene that ``name`` spells (UnknownSkillError naming the valid ones)."""
        info = skill_info(name)
        if info not in self.skills:
            raise UnknownSkillError(f"skill {name!r} is a skill of another scene; {self.scene} skills: "
                                    + ", ".join(f"{s.skill_id} ({s.name})" for s in self.skills))
        return info

    def parse_task(self, task: str) -> list[str]:
        """A task string as skill ids (UnknownSkillError naming the first bad token and where)."""
        if not isinstance(task, str) or not task.strip():
            raise UnknownSkillError(f"task must be a non-empty string of skill ids, got {task!r}")
        return _parse_letters(task) if self.letters else self._parse_words(task)

    def _parse_words(self, task: str) -> list[str]:
        out = []
        for i, token in enumerate(re.split(r"\s*(?:->|,)\s*|\s+", task.strip())):
            try:
                out.append(self.info(token).skill_id)
            except UnknownSkillError as exc:
                raise UnknownSkillError(f"task {task!r}: skill {i + 1} {token!r}: {exc}") from None
        return out


TABLETOP_SKILLS = SkillTable("tabletop", SKILLS, EVAL_TASKS, letters=True)
KITCHEN_SKILLS = SkillTable("kitchen", KITCHEN_SKILL_INFO, (KITCHEN_D4RL_TASK,), letters=False)
SKILL_TABLES: dict[str, SkillTable] = {t.scene: t for t in (TABLETOP_SKILLS, KITCHEN_SKILLS)}

_LOOKUP: dict[str, SkillInfo] = {}
for _table in SKILL_TABLES.values():
    for _s in _table.skills:
        for _key in _keys(_s):
            if _LOOKUP.setdefault(_key, _s) is not _s:
                raise AssertionError(f"skill name {_key!r} is taken twice")


def skill_info(name: object) -> SkillInfo:
    """Look a skill up by id (``A'``), slug (``A_prime``, ``Ap``) or name (``close_drawer``).

    ``name`` may be any value (e.g. a field of a decoded file): UnknownSkillError when it is
    not a string naming a skill."""
    if not isinstance(name, str):
        raise UnknownSkillError(f"skill must be a string, got {type(name).__name__} {name!r}")
    info = _LOOKUP.get(name.strip().lower())
    if info is None:
        valid = "; ".join(f"{t.scene}: " + ", ".join(f"{s.skill_id} ({s.name})" for s in t.skills)
                          for t in SKILL_TABLES.values())
        raise UnknownSkillError(f"unknown skill {name!r}; valid skills: {valid}")
    return info


def table_of(skill_id: object) -> SkillTable:
    """The scene's table that holds the skill (UnknownSkillError when none does)."""
    info = skill_info(skill_id)
    return next(t for t in SKILL_TABLES.values() if info in t.skills)


def one_hot_index(skill_id: object) -> tuple[int, int]:
    """The skill's position in its scene's table and that table's size: its one-hot code."""
    table = table_of(skill_id)
    return table.skills.index(skill_info(skill_id)), len(table.skills)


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


def parse_task(task: str, table: SkillTable = TABLETOP_SKILLS) -> list[str]:
    """Split a task string such as ``"ABCD"`` or ``"AB'C"`` (or a kitchen task, with its table)
    into skill ids. Raises UnknownSkillError naming the first token that is not a skill."""
    return table.parse_task(task)


def task_length(task: str) -> int:
    """How many skills a task string of any scene names (UnknownSkillError when none parses it)."""
    errors = []
    for table in SKILL_TABLES.values():
        try:
            return len(table.parse_task(task))
        except UnknownSkillError as exc:
            errors.append(str(exc))
    raise UnknownSkillError("; ".join(errors))


def _parse_letters(task: str) -> list[str]:
    """A letter followed by ``'`` is the reverse skill; the error names the character's position."""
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
