"""The skill executor's services: ``load_skill`` and ``list_skills`` (skills swapped while
running) and ``estop`` (std_srvs/SetBool: true holds the arm, false releases it).

``load_skill`` (skillgraph_interfaces/LoadSkill) takes a skill as JSON, checks it like a skill
file (``skillgraph.skills.skill_file.skill_from_dict``: every field, shapes, SPD covariances,
unit quaternions), refuses a sender's version that is not the content hash, a skill id other
than the one named, and a skill that would change the component count, and installs it
through :meth:`skillgraph.executor_machine.ExecutorMachine.load`: from the skill's next start
on, never mid-skill. Each install goes out on ``/skill/loaded`` (``SkillLoaded``, with the
JSON) so a bag says which version ran; a refused load is counted (``skill_loads_refused``)
and logged with the reason, and changes nothing. ``list_skills`` answers ids and versions.
``estop`` engages the safety layer's hold (``skillgraph.safety``): from the next target on every
target is the measured pose, counted as ``safety_estop_holds``, until it is released.
"""

from __future__ import annotations

import json
from typing import Any

from skillgraph_interfaces.msg import SkillLoaded
from skillgraph_interfaces.srv import ListSkills, LoadSkill
from std_srvs.srv import SetBool

from msgs_py import qos
from msgs_py import topics as T
from msgs_py.convert import stamp_from_ns
from skillgraph.errors import SkillgraphError
from skillgraph.executor_machine import ExecutorMachine
from skillgraph.skills.skill_file import skill_from_dict, skill_version

__all__ = ["ESTOP_SERVICE", "LIST_SERVICE", "LOAD_SERVICE", "MAX_SKILL_JSON_BYTES", "SkillServices"]

# Relative names: they move with the node's namespace.
LOAD_SERVICE, LIST_SERVICE, ESTOP_SERVICE = "load_skill", "list_skills", "estop"
MAX_SKILL_JSON_BYTES = 1 << 20  # a K = 8 skill is ~10 kB; far larger is not a skill


class SkillServices:
    """The two services on ``node`` (the executor) over its ``machine``."""

    def __init__(self, node: Any, machine: ExecutorMachine) -> None:
        self.node, self.machine = node, machine
        machine.counters.setdefault("skill_loads_refused", 0)
        self.pub = node.create_publisher(SkillLoaded, T.relative(T.SKILL_LOADED), qos.qos_for(T.SKILL_LOADED))
        node.create_service(LoadSkill, LOAD_SERVICE, self._load)
        node.create_service(ListSkills, LIST_SERVICE, self._list)
        node.create_service(SetBool, ESTOP_SERVICE, self._estop)

    def _estop(self, req: SetBool.Request, resp: SetBool.Response) -> SetBool.Response:
        self.machine.safety.engage(req.data)
        resp.success = True
        resp.message = "e-stop engaged: holding the measured pose" if req.data else "e-stop released"
        if req.data:  # rclpy refuses two severities from one call site
            self.node.get_logger().error(resp.message)
        else:
            self.node.get_logger().warning(resp.message)
        return resp

    def _load(self, req: LoadSkill.Request, resp: LoadSkill.Response) -> LoadSkill.Response:
        try:
            skill = self._parse(req)
            version = skill_version(skill)
            if req.version and req.version != version:
                raise SkillgraphError(f"version {req.version!r} is not the content hash {version!r} "
                                      "(forged or corrupted on the way)")
            previous = self.machine.load(skill, version)
        except Exception as exc:  # noqa: BLE001 - any bad input is refused and counted; the node runs on
            self.machine.counters["skill_loads_refused"] += 1
            resp.accepted, resp.reason = False, f"load_skill {req.skill!r} refused: {exc}"
            resp.version = self.machine.versions.get(req.skill, "")
            self.node.get_logger().warning(resp.reason)
            return resp
        when = "at its next start" if skill.skill_id == self.machine.active else "now"
        self.node.get_logger().info(f"skill {skill.skill_id}: version {version} replaces {previous}, {when}")
        self.pub.publish(SkillLoaded(stamp=stamp_from_ns(max(self.machine.join.newest, 0)), skill=skill.skill_id,
                                     version=version, previous_version=previous, skill_json=req.skill_json))
        resp.accepted, resp.version, resp.reason = True, version, ""
        return resp

    @staticmethod
    def _parse(req: LoadSkill.Request) -> Any:
        if len(req.skill_json) > MAX_SKILL_JSON_BYTES:
            raise SkillgraphError(f"{len(req.skill_json)} bytes of JSON, more than {MAX_SKILL_JSON_BYTES}")
        try:
            doc = json.loads(req.skill_json)
        except (ValueError, RecursionError) as exc:
            raise SkillgraphError(f"not JSON: {exc}") from None
        skill = skill_from_dict(doc, where=f"load_skill {req.skill!r}")
        if skill.skill_id != req.skill:
            raise SkillgraphError(f"the JSON is skill {skill.skill_id!r}, not {req.skill!r}")
        return skill

    def _list(self, _req: ListSkills.Request, resp: ListSkills.Response) -> ListSkills.Response:
        ids = sorted(self.machine.skills)
        resp.skills, resp.versions = ids, [self.machine.next_version(s) for s in ids]
        return resp
