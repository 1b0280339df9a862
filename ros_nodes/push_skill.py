"""``skillgraph-push-skill``: deliver skill files to a running graph's executor (``load_skill``).

    skillgraph-push-skill policies/skills/open_drawer.json --domain-id 7
    skillgraph-fit --demos recordings/demos/A --out A.json --push 7     # fits, then this

Each file is read and checked here like any skill file, sent with its content hash
(``skill_version``), and installed by the executor from the skill's next start on (never
mid-skill; ``ros_nodes.runtime.skill_services``). Prints the executor's answer per file;
exit 0 when every file was accepted, 1 when one was refused, 2 on a bad argument or file.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from skillgraph.errors import SkillgraphError
from skillgraph.skills.skill_file import load_skill, skill_to_dict, skill_version

TIMEOUT_S = 20.0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="skillgraph-push-skill", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", type=Path, nargs="+", help="skill files (.json, as skillgraph-fit writes them)")
    p.add_argument("--domain-id", type=int, default=None, help="the graph's ROS domain (default: ROS_DOMAIN_ID, or 0)")
    p.add_argument("--namespace", default="", help="the graph's namespace, e.g. /robot1 (default: none)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        skills = [load_skill(f) for f in args.files]
    except SkillgraphError as exc:
        print(f"skillgraph-push-skill: error: {exc}", file=sys.stderr)
        return 2
    from skillgraph_interfaces.srv import LoadSkill

    from ros_nodes.runtime.context import RclpyContext
    from ros_nodes.runtime.domains import client_domain

    domain = client_domain(args.domain_id)
    service = f"{args.namespace.rstrip('/')}/load_skill" if args.namespace else "load_skill"
    refused = 0
    with RclpyContext(domain) as ros:
        client = ros.node("skill_pusher").create_client(LoadSkill, service)
        if not client.wait_for_service(timeout_sec=TIMEOUT_S):
            print(f"skillgraph-push-skill: error: no {service} service on ROS domain {domain} (is a graph running?)",
                  file=sys.stderr)
            return 2
        for path, skill in zip(args.files, skills, strict=True):
            future = client.call_async(LoadSkill.Request(skill=skill.skill_id, skill_json=json.dumps(skill_to_dict(
                skill)), version=skill_version(skill)))
            try:
                ros.spin_until(future.done, TIMEOUT_S, "the executor's answer")
            except TimeoutError as exc:
                print(f"skillgraph-push-skill: error: {path}: {exc}", file=sys.stderr)
                return 2
            resp = future.result()
            refused += not resp.accepted
            print(f"{path}: skill {skill.skill_id} " + (f"installed, version {resp.version}" if resp.accepted
                                                        else f"REFUSED: {resp.reason}"), flush=True)
    return 1 if refused else 0


if __name__ == "__main__":
    sys.exit(main())
