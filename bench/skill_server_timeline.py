"""The skill server's action timeline, measured from a plain rclpy client (SkillCommander).

    python bench/skill_server_timeline.py            # -> bench/skill_server_timeline.json

Starts ``skillgraph serve --policy n-gmm`` and, from the client, times (wall clock, seconds
from the goal's send): a goal ABCD seed 3 (accepted, first feedback, each skill's start and
end as the feedback shows them, the result); a cancel of CD seed 2 (sent, answered, the
result; and in sim steps, from the last pose the client had seen when the cancel was
answered to the sequencer's stop, and from the stop to the first held target); a preempt
(ABCD seed 5, then BA seed 4 after 1 s: the first goal's end, the second's first feedback).
Not a speed goal: what a client sees, on this machine, with the versions recorded.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

import benchlib  # the checkout on sys.path

STEP_NS = 33_333_333


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _watch(sc: Any) -> dict[str, list]:
    from geometry_msgs.msg import PoseStamped
    from skillgraph_interfaces.msg import SequencerProgress

    from msgs_py import qos
    from msgs_py import topics as T

    seen: dict[str, list] = {"pose": [], "target": [], "progress": []}
    for key, typ, topic in (("pose", PoseStamped, T.EE_POSE), ("target", PoseStamped, T.POSE_TARGET),
                            ("progress", SequencerProgress, T.SEQUENCER_PROGRESS)):
        sc.node.create_subscription(typ, topic, seen[key].append, qos.qos_for(topic))
    return seen


def goal_timeline(sc: Any) -> dict:
    marks: dict[str, float] = {}
    t0 = time.monotonic()
    last = {"skill": None}

    def on_feedback(f: Any) -> None:
        now = round(time.monotonic() - t0, 3)
        marks.setdefault("first_feedback", now)
        if f.skill != last["skill"]:
            marks[f"{f.skill or 'end'}_seen"] = now
            last["skill"] = f.skill

    run = sc.send_task("ABCD", seed=3, feedback=on_feedback)
    marks["accepted"] = round(time.monotonic() - t0, 3)
    result = sc.wait(run, 120)
    marks["result"] = round(time.monotonic() - t0, 3)
    return {"goal": "ABCD seed 3", "wall_s": marks, "status": run.status, "message": result.message,
            "outcomes": [[o.skill, o.success, o.steps] for o in result.outcomes], "feedback_msgs": len(run.feedback)}


def cancel_timeline(sc: Any, seen: dict[str, list]) -> dict:
    run = sc.send_task("CD", seed=2)
    sc.spin(1.5)
    t0 = time.monotonic()
    accepted = sc.cancel(run)
    answered = round(time.monotonic() - t0, 3)
    last_pose = _ns(seen["pose"][-1].header.stamp)
    result = sc.wait(run, 30)
    done = round(time.monotonic() - t0, 3)
    sc.spin(1.0)
    stop = max(_ns(p.header.stamp) for p in seen["progress"] if p.state == "done" and not p.ended_skill)
    held = min(_ns(t.header.stamp) for t in seen["target"] if _ns(t.header.stamp) > stop)
    return {"goal": "CD seed 2, canceled after 1.5 s", "accepted": accepted, "status": run.status,
            "message": result.message, "wall_s": {"cancel_answered": answered, "result": done},
            "steps_from_last_seen_pose_to_stop": (stop - last_pose) / STEP_NS,
            "steps_from_stop_to_first_held_target": (held - stop) / STEP_NS}


def preempt_timeline(sc: Any) -> dict:
    first = sc.send_task("ABCD", seed=5)
    sc.spin(1.0)
    t0 = time.monotonic()
    marks: dict[str, float] = {}
    second = sc.send_task("BA", seed=4, feedback=lambda f: marks.setdefault(
        "second_first_feedback", round(time.monotonic() - t0, 3)))
    marks["second_accepted"] = round(time.monotonic() - t0, 3)
    r1 = sc.wait(first, 30)
    marks["first_result"] = round(time.monotonic() - t0, 3)
    r2 = sc.wait(second, 60)
    marks["second_result"] = round(time.monotonic() - t0, 3)
    return {"goals": "ABCD seed 5, then BA seed 4 after 1 s", "wall_s": marks,
            "first": {"status": first.status, "message": r1.message},
            "second": {"status": second.status, "message": r2.message,
                       "outcomes": [[o.skill, o.success, o.steps] for o in r2.outcomes]}}


def main(argv: list[str] | None = None) -> int:
    from ros_nodes.commander import SkillCommander
    from ros_nodes.launch.serve import ServerProcess

    p = benchlib.parser(__doc__, __file__)
    p.add_argument("--runs-dir", type=Path, default=Path(tempfile.gettempdir()) / "skillgraph-serve-timeline",
                   help="the server's run folder goes here")
    args = p.parse_args(argv)
    server = ServerProcess("--policy", "n-gmm", "--out", str(args.runs_dir))
    try:
        with SkillCommander(domain_id=server.domain()) as sc:
            seen = _watch(sc)
            sc.spin(0.5)
            out = {**benchlib.header(__file__), "goal": goal_timeline(sc), "cancel": cancel_timeline(sc, seen),
                   "preempt": preempt_timeline(sc)}
    finally:
        out_code = server.stop()
    out["server_exit_code"] = out_code
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
