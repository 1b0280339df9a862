"""``skillgraph-demos``: scripted expert demonstrations, one rosbag2 (MCAP) bag each.

Examples::

    skillgraph-demos --skill A --count 20 --out recordings/demos
    skillgraph-demos --skill all --count 8 --out recordings/demos --overwrite
    skillgraph-demos --skill all --check 50          # measure expert success, write nothing
    skillgraph-demos --skill "C'" --count 3 --images --out recordings/demos_img

Each bag is ``OUT/<skill slug>/<slug>_seed<N>/`` (``metadata.yaml`` + ``.mcap``) with
standard messages stamped in simulated time: ``/ee_pose`` (PoseStamped),
``/joint_states``, ``/scene/joint_states`` and ``/scene/lights`` (JointState),
``/gripper/command`` (Float64), ``/skill/pose_target`` (PoseStamped), ``/skill/active``
(String), ``/clock`` and, with ``--images``, ``/gripper_camera/image_raw`` (Image rgb8).
The skill, seed, success and software versions are in metadata.yaml's custom_data.
Only successful episodes are kept as demonstrations; failures are counted and reported.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from tqdm import tqdm

from msgs_py import convert, qos
from msgs_py import topics as T
from sim_bridge.robot.panda import JOINT_NAMES
from sim_bridge.tabletop.expert_rollout import EpisodeResult, expert_episode
from sim_bridge.tabletop.layout import SCENE_JOINTS
from sim_bridge.tabletop.skills import SSP_REGION
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.bags.rosbag import BagWriter
from skillgraph.errors import OutputExistsError, SkillgraphError
from skillgraph.seeding import check_seed, versions
from skillgraph.skill_ids import SKILL_IDS, skill_info
from skillgraph.wire.topics import BASE_FRAME
from skillgraph.wire.topics import GRIPPER_CAMERA_FRAME as CAMERA_FRAME

log = logging.getLogger("skillgraph.demos")

DEMO_TOPICS = {
    T.CLOCK: "rosgraph_msgs/msg/Clock",
    T.EE_POSE: "geometry_msgs/msg/PoseStamped",
    T.JOINT_STATES: "sensor_msgs/msg/JointState",
    T.SCENE_JOINTS: "sensor_msgs/msg/JointState",
    T.SCENE_LIGHTS: "sensor_msgs/msg/JointState",
    T.GRIPPER_COMMAND: "std_msgs/msg/Float64",
    T.POSE_TARGET: "geometry_msgs/msg/PoseStamped",
    T.SKILL_ACTIVE: "std_msgs/msg/String",
}


def write_demo_bag(path: Path, result: EpisodeResult, overwrite: bool = False) -> dict[str, int]:
    """Write one episode's frames as a bag at ``path``; returns message counts per topic."""
    with_images = bool(result.frames) and result.frames[0].image is not None
    topics = dict(DEMO_TOPICS)
    if with_images:
        topics[T.GRIPPER_IMAGE] = "sensor_msgs/msg/Image"
    with BagWriter(path, overwrite=overwrite, compress=True) as bag:
        for topic, msgtype in topics.items():
            bag.add_topic(topic, msgtype, offered_qos=qos.offered_qos(topic))
        bag.write(T.SKILL_ACTIVE, 0, convert.to_cdr(convert.string_to_msg(result.skill)))
        for f in result.frames:
            t = f.t_ns
            bag.write(T.CLOCK, t, convert.to_cdr(convert.clock_to_msg(t)))
            bag.write(T.EE_POSE, t, convert.to_cdr(convert.pose_to_msg(f.ee_position, f.ee_quat_xyzw, t, BASE_FRAME)))
            bag.write(T.JOINT_STATES, t, convert.to_cdr(convert.joint_state_to_msg(
                JOINT_NAMES, f.joint_position, f.joint_velocity, f.joint_effort, stamp_ns=t)))
            bag.write(T.SCENE_JOINTS, t, convert.to_cdr(convert.joint_state_to_msg(
                SCENE_JOINTS, f.scene.joint_positions(), stamp_ns=t)))
            bag.write(T.SCENE_LIGHTS, t, convert.to_cdr(convert.lights_to_msg(f.scene.lightbulb, f.scene.led, t)))
            bag.write(T.GRIPPER_COMMAND, t, convert.to_cdr(convert.float64_to_msg(f.gripper_command_m)))
            bag.write(T.POSE_TARGET, t, convert.to_cdr(convert.pose_to_msg(
                f.pose_target[:3], f.pose_target[3:], t, BASE_FRAME)))
            if with_images:
                bag.write(T.GRIPPER_IMAGE, t, convert.to_cdr(convert.image_to_msg(f.image, t, CAMERA_FRAME)))
        meta = {
            "skill": result.skill,
            "seed": str(result.seed),
            "success": str(result.success).lower(),
            "control_steps": str(result.steps),
            "control_hz": "30",
            "start_scene": json.dumps(result.start_scene.as_dict()),
            "final_scene": json.dumps(result.final_scene.as_dict()),
            "ssp_region": json.dumps(asdict(SSP_REGION)),
            "quaternion_order": "xyzw",
            "generator": "skillgraph-demos (scripted noisy waypoint expert)",
            "versions": json.dumps(versions()),
        }
        for key, value in meta.items():
            bag.set_metadata(key, value)
    return bag.counts


@dataclass
class SkillReport:
    skill: str
    name: str
    attempts: int
    successes: int
    mean_steps: float
    bags: str

    @property
    def rate(self) -> float:
        return self.successes / self.attempts if self.attempts else 0.0


def _skills_from_args(values: list[str]) -> list[str]:
    if any(v.lower() == "all" for v in values):
        return list(SKILL_IDS)
    return [skill_info(v).skill_id for v in values]


def _print_table(reports: list[SkillReport], title: str, out=None) -> None:
    out = out or sys.stdout
    print(f"\n{title}", file=out)
    header = f"{'skill':<6} {'name':<20} {'success':>9} {'rate':>7} {'mean steps':>11}  bags"
    print(header, file=out)
    print("-" * len(header), file=out)
    for r in reports:
        print(f"{r.skill:<6} {r.name:<20} {r.successes:>4}/{r.attempts:<4} {100 * r.rate:6.1f}% "
              f"{r.mean_steps:>11.1f}  {r.bags}", file=out)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="skillgraph-demos",
        description="Record scripted expert demonstrations of the tabletop skills as rosbag2 MCAP bags, "
                    "and print the expert's success per skill.",
        epilog="Skills: " + ", ".join(f"{s.skill_id} ({s.name}, slug {s.slug})" for s in map(skill_info, SKILL_IDS)),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--skill", action="append", required=True,
                   help="skill id, slug or name (repeatable), or 'all'")
    p.add_argument("--count", type=int, default=10,
                   help="episodes per skill (seeds SEED .. SEED+COUNT-1); successful ones are saved (default 10)")
    p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--out", type=Path, default=Path("recordings/demos"),
                   help="output directory; bags go to OUT/<slug>/<slug>_seed<N> (default recordings/demos)")
    p.add_argument("--images", action="store_true", help="also record the 64x64 gripper camera every step")
    p.add_argument("--overwrite", action="store_true", help="replace bags that already exist at the output paths")
    p.add_argument("--check", type=int, metavar="N", default=None,
                   help="only measure expert success over N seeds per skill; write no bags")
    p.add_argument("--gui", action="store_true", help="show the PyBullet GUI (needs a display)")
    p.add_argument("-v", "--verbose", action="store_true", help="log every episode")
    return p


def run(args: argparse.Namespace) -> list[SkillReport]:
    skills = _skills_from_args(args.skill)
    first_seed = check_seed(args.seed, "--seed")
    count = args.check if args.check is not None else args.count
    if count < 1:
        raise SkillgraphError(f"--count/--check must be >= 1, got {count}")
    check_seed(first_seed + count - 1, "--seed + --count - 1")
    writing = args.check is None
    if writing and args.out.exists() and not args.overwrite:
        clashes = [args.out / skill_info(s).slug for s in skills if (args.out / skill_info(s).slug).exists()]
        if clashes:
            raise OutputExistsError(f"output {clashes[0]} exists; pass --overwrite to replace its bags "
                                    "or choose another --out")
    world = TabletopWorld(gui=args.gui)
    reports: list[SkillReport] = []
    try:
        for sid in skills:
            info = skill_info(sid)
            skill_dir = args.out / info.slug
            steps: list[int] = []
            successes = 0
            bar = tqdm(range(first_seed, first_seed + count), desc=f"{sid:<2} {info.name}", unit="ep",
                       leave=False, file=sys.stderr, dynamic_ncols=True)
            for seed in bar:
                result = expert_episode(world, sid, seed, with_images=writing and args.images,
                                        keep_frames=writing)
                steps.append(result.steps)
                successes += result.success
                bar.set_postfix(success=f"{successes}/{len(steps)}")
                if result.success and writing:
                    counts = write_demo_bag(skill_dir / f"{info.slug}_seed{seed}", result, overwrite=args.overwrite)
                    log.debug("%s seed %d: %d steps, %s", sid, seed, result.steps, counts)
                elif not result.success:
                    log.info("%s seed %d: expert failed after %d steps (final scene %s)", sid, seed,
                             result.steps, result.final_scene.as_dict())
            bar.close()
            reports.append(SkillReport(sid, info.name, count, successes, sum(steps) / len(steps),
                                       str(skill_dir) if writing else "-"))
    finally:
        world.close()
    return reports


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    t0 = time.perf_counter()
    try:
        reports = run(args)
    except SkillgraphError as exc:
        print(f"skillgraph-demos: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("skillgraph-demos: interrupted; bags written so far are complete", file=sys.stderr)
        return 130
    title = (f"Expert success over {reports[0].attempts} seeds per skill (seeds {args.seed}..)"
             if reports else "no skills")
    _print_table(reports, title)
    elapsed = time.perf_counter() - t0
    if args.check is None:
        summary = {
            "command": " ".join(["skillgraph-demos"] + (argv if argv is not None else sys.argv[1:])),
            "first_seed": args.seed,
            "images": args.images,
            "elapsed_s": round(elapsed, 2),
            "versions": versions(),
            "skills": [asdict(r) | {"rate": r.rate} for r in reports],
        }
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        print(f"\nbags written under {args.out}/ (summary: {args.out / 'summary.json'}) in {elapsed:.1f} s")
        first = next(iter(sorted((args.out / skill_info(reports[0].skill).slug).glob("*_seed*"))), None)
        if first is not None:
            print(f"look at one: skillgraph-bag info {first}")
    else:
        print(f"\nmeasured in {elapsed:.1f} s; no bags written (--check)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
