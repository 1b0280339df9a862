"""``skillgraph-demos``: scripted expert demonstrations, one rosbag2 (MCAP) bag each.

Examples::

    skillgraph-demos --skill A --count 20 --out recordings/demos
    skillgraph-demos --skill all --count 8 --out recordings/demos --overwrite
    skillgraph-demos --skill all --check 50          # measure expert success, write nothing
    skillgraph-demos --skill "C'" --count 3 --images --out recordings/demos_img
    skillgraph-demos --skill all --check 20 --starts transitions   # per pair (X, Y)
    skillgraph-demos --skill all --count 2 --starts transitions --out recordings/demos_transitions
    skillgraph-demos --skill all --count 4 --starts wide --out recordings/demos_transitions

Starts (``--starts``): ``ssp`` (default) resets into the SSP box with the scene in the
skill's precondition, seeds from 0; ``wide`` resets anywhere above the desk clear of it
(``expert_rollout.WIDE_REGION``), seeds from 50000; ``transitions`` starts skill Y where
the expert for X left the world (``expert_rollout.transition_episode``), for every X != Y,
seeds 40000 + 100 * (index of (X, Y) in ``transitions.TRANSITION_PAIRS``) + i. A
transition start where X failed or Y's precondition does not hold is infeasible: skipped,
counted and reported with its reason, never a failure of Y.

Each bag is ``OUT/<skill slug>/<slug>_seed<N>/`` (``_wide_seed<N>``, ``_after_<X slug>_seed<N>``)
(``metadata.yaml`` + ``.mcap``) with
standard messages stamped in simulated time: ``/ee_pose`` (PoseStamped),
``/joint_states``, ``/scene/joint_states`` and ``/scene/lights`` (JointState),
``/gripper/command`` (Float64), ``/skill/pose_target`` (PoseStamped), ``/skill/active``
(String), ``/clock`` and, with ``--images``, ``/gripper_camera/image_raw`` (Image rgb8).
The skill, seed, success and software versions are in metadata.yaml's custom_data; wide
and transition bags add ``start_kind`` (and ``start_region``, or ``prefix_skill``,
``prefix_steps`` and ``prefix_start_scene``: X and its run).
Only successful episodes are kept as demonstrations; failures are counted and reported.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections import Counter
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path

from tqdm import tqdm

from msgs_py import convert, qos
from msgs_py import topics as T
from sim_bridge.robot.panda import JOINT_NAMES
from sim_bridge.tabletop.expert_rollout import WIDE_REGION, EpisodeResult, expert_episode, transition_episode
from sim_bridge.tabletop.layout import SCENE_JOINTS
from sim_bridge.tabletop.skills import SSP_REGION
from sim_bridge.tabletop.transitions import TRANSITION_PAIRS
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.bags.rosbag import BagWriter
from skillgraph.errors import OutputExistsError, SkillgraphError
from skillgraph.seeding import check_seed, versions
from skillgraph.skill_ids import SKILL_IDS, skill_info
from skillgraph.wire.topics import BASE_FRAME
from skillgraph.wire.topics import GRIPPER_CAMERA_FRAME as CAMERA_FRAME

log = logging.getLogger("skillgraph.demos")

START_KINDS = ("ssp", "transitions", "wide")
# First seeds per start kind, disjoint from the demo (0-7), test (1000-1019), skill-eval
# (10_000+), task-eval (20_000+) and transition-eval (30_000+) seeds.
FIRST_SEED = {"ssp": 0, "transitions": 40_000, "wide": 50_000}
PAIR_SEED_STRIDE = 100  # transition seeds: FIRST + STRIDE * pair index + i, so --count <= STRIDE
SSP_START_METADATA = {"ssp_region": json.dumps(asdict(SSP_REGION))}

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


def write_demo_bag(path: Path, result: EpisodeResult, overwrite: bool = False,
                   start_metadata: Mapping[str, str] = SSP_START_METADATA) -> dict[str, int]:
    """Write one episode's frames as a bag at ``path``; returns message counts per topic.
    ``start_metadata``: the custom_data keys that say how the start was made (the default,
    an SSP start, writes exactly what the bags always held)."""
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
                assert f.image is not None  # an episode's frames all have an image or none has
                bag.write(T.GRIPPER_IMAGE, t, convert.to_cdr(convert.image_to_msg(f.image, t, CAMERA_FRAME)))
        meta = {
            "skill": result.skill,
            "seed": str(result.seed),
            "success": str(result.success).lower(),
            "control_steps": str(result.steps),
            "control_hz": "30",
            "start_scene": json.dumps(result.start_scene.as_dict()),
            "final_scene": json.dumps(result.final_scene.as_dict()),
            **start_metadata,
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
    attempts: int  # feasible starts the expert was run from
    successes: int
    mean_steps: float
    bags: str
    prev: str = ""  # the prefix skill X of a transition report; "" otherwise
    infeasible: dict[str, int] = field(default_factory=dict)  # why -> count (transitions)

    @property
    def rate(self) -> float:
        return self.successes / self.attempts if self.attempts else 0.0


def _skills_from_args(values: list[str] | None) -> list[str]:
    if values is None or any(v.lower() == "all" for v in values):
        return list(SKILL_IDS)
    return [skill_info(v).skill_id for v in values]


def _print_table(reports: list[SkillReport], title: str, out=None, infeasible_column: bool = False) -> None:
    out = out or sys.stdout
    pairs = any(r.prev for r in reports)
    infeasible_column = infeasible_column or pairs
    print(f"\n{title}", file=out)
    first = f"{'X > Y':<8}" if pairs else f"{'skill':<6} {'name':<20}"
    last = "infeasible" if infeasible_column else "bags"
    header = f"{first} {'success':>9} {'rate':>7} {'mean steps':>11}  {last}"
    print(header, file=out)
    print("-" * len(header), file=out)
    for r in reports:
        first = f"{r.prev + ' > ' + r.skill:<8}" if pairs else f"{r.skill:<6} {r.name:<20}"
        last = (", ".join(f"{n} ({why})" for why, n in r.infeasible.items()) or "0") if infeasible_column else r.bags
        print(f"{first} {r.successes:>4}/{r.attempts:<4} {100 * r.rate:6.1f}% {r.mean_steps:>11.1f}  {last}", file=out)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="skillgraph-demos",
        description="Record scripted expert demonstrations of the tabletop skills as rosbag2 MCAP bags, "
                    "and print the expert's success per skill (or per transition X > Y).",
        epilog="Skills: " + ", ".join(f"{s.skill_id} ({s.name}, slug {s.slug})" for s in map(skill_info, SKILL_IDS)),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--skill", action="append", required=True,
                   help="skill id, slug or name (repeatable), or 'all'")
    p.add_argument("--count", type=int, default=10,
                   help="episodes per skill, or per transition (X, Y) with --starts transitions "
                        "(seeds SEED .. SEED+COUNT-1); successful ones are saved (default 10)")
    p.add_argument("--seed", type=int, default=None,
                   help="first seed (default: 0 for ssp, 40000 for transitions, 50000 for wide starts)")
    p.add_argument("--starts", choices=START_KINDS, default="ssp",
                   help="where episodes start: ssp (the SSP box, default), transitions (where the expert "
                        "for every other skill X left the world) or wide (anywhere above the desk)")
    p.add_argument("--prev", action="append", default=None,
                   help="with --starts transitions: only these prefix skills X (repeatable; default all)")
    p.add_argument("--out", type=Path, default=Path("recordings/demos"),
                   help="output directory; bags go to OUT/<slug>/<slug>_seed<N> (default recordings/demos)")
    p.add_argument("--images", action="store_true", help="also record the 64x64 gripper camera every step")
    p.add_argument("--overwrite", action="store_true", help="replace bags that already exist at the output paths")
    p.add_argument("--check", type=int, metavar="N", default=None,
                   help="only measure expert success over N seeds per skill (or pair); write no bags")
    p.add_argument("--gui", action="store_true", help="show the PyBullet GUI (needs a display)")
    p.add_argument("-v", "--verbose", action="store_true", help="log every episode")
    return p


@dataclass(frozen=True)
class _Job:
    """The episodes of one report row: skill Y (after X for a transition) over ``seeds``."""

    skill: str
    prev: str  # X of a transition; "" otherwise
    seeds: range
    starts: str = "ssp"

    def bag_name(self, seed: int) -> str:
        slug = skill_info(self.skill).slug
        if self.prev:
            return f"{slug}_after_{skill_info(self.prev).slug}_seed{seed}"
        return f"{slug}_wide_seed{seed}" if self.starts == "wide" else f"{slug}_seed{seed}"


def _jobs(args: argparse.Namespace, skills: list[str], first_seed: int, count: int) -> list[_Job]:
    if args.starts != "transitions":
        return [_Job(sid, "", range(first_seed, first_seed + count), args.starts) for sid in skills]
    if count > PAIR_SEED_STRIDE:
        raise SkillgraphError(f"--count/--check must be <= {PAIR_SEED_STRIDE} with --starts transitions, got {count}")
    prevs = set(_skills_from_args(args.prev))
    jobs = []
    for y in skills:
        for x in SKILL_IDS:
            if x != y and x in prevs:
                base = first_seed + PAIR_SEED_STRIDE * TRANSITION_PAIRS.index((x, y))
                jobs.append(_Job(y, x, range(base, base + count), args.starts))
    return jobs


def _episodes(world: TabletopWorld, kind: str, job: _Job, images: bool,
              keep_frames: bool) -> Iterator[tuple[int, EpisodeResult | None, str, dict[str, str]]]:
    """Per seed: (seed, the expert's episode or None if the start was infeasible, why, start metadata)."""
    for seed in job.seeds:
        if kind == "transitions":
            ep = transition_episode(world, job.prev, job.skill, seed, with_images=images, keep_frames=keep_frames)
            meta = {"start_kind": "transitions", "prefix_skill": job.prev, "prefix_steps": str(ep.start.prefix.steps),
                    "prefix_start_scene": json.dumps(ep.start.prefix.start_scene.as_dict()), **SSP_START_METADATA}
            yield seed, ep.result, ep.start.why_infeasible, meta
        elif kind == "wide":
            result = expert_episode(world, job.skill, seed, WIDE_REGION, with_images=images, keep_frames=keep_frames)
            yield seed, result, "", {"start_kind": "wide", "start_region": json.dumps(asdict(WIDE_REGION))}
        else:
            yield seed, expert_episode(world, job.skill, seed, with_images=images, keep_frames=keep_frames), "", \
                SSP_START_METADATA


def run(args: argparse.Namespace) -> list[SkillReport]:
    skills = _skills_from_args(args.skill)
    first_seed = check_seed(FIRST_SEED[args.starts] if args.seed is None else args.seed, "--seed")
    count = args.check if args.check is not None else args.count
    if count < 1:
        raise SkillgraphError(f"--count/--check must be >= 1, got {count}")
    if args.prev is not None and args.starts != "transitions":
        raise SkillgraphError("--prev needs --starts transitions")
    jobs = _jobs(args, skills, first_seed, count)
    if not jobs:
        raise SkillgraphError("no transition to record: a skill does not follow itself (check --prev)")
    check_seed(max(job.seeds[-1] for job in jobs), "--seed + --count - 1")
    writing = args.check is None
    if writing and not args.overwrite:
        clashes = [args.out / skill_info(j.skill).slug / j.bag_name(s) for j in jobs for s in j.seeds
                   if (args.out / skill_info(j.skill).slug / j.bag_name(s)).exists()]
        if clashes:
            raise OutputExistsError(f"output {clashes[0]} exists; pass --overwrite to replace its bags "
                                    "or choose another --out")
    world = TabletopWorld(gui=args.gui)
    reports: list[SkillReport] = []
    try:
        for job in jobs:
            info = skill_info(job.skill)
            skill_dir = args.out / info.slug
            steps: list[int] = []
            successes = 0
            infeasible: Counter[str] = Counter()
            label = f"{job.prev} > {job.skill}" if job.prev else f"{job.skill:<2} {info.name}"
            bar = tqdm(_episodes(world, args.starts, job, writing and args.images, writing), total=len(job.seeds),
                       desc=label, unit="ep", leave=False, file=sys.stderr, dynamic_ncols=True)
            for seed, result, why, start_meta in bar:
                if result is None:
                    infeasible[why] += 1
                    log.info("%s seed %d: infeasible start (%s)", label, seed, why)
                    continue
                steps.append(result.steps)
                successes += result.success
                bar.set_postfix(success=f"{successes}/{len(steps)}")
                if result.success and writing:
                    counts = write_demo_bag(skill_dir / job.bag_name(seed), result, args.overwrite, start_meta)
                    log.debug("%s seed %d: %d steps, %s", label, seed, result.steps, counts)
                elif not result.success:
                    log.info("%s seed %d: expert failed after %d steps (final scene %s)", label, seed,
                             result.steps, result.final_scene.as_dict())
            bar.close()
            reports.append(SkillReport(job.skill, info.name, len(steps), successes,
                                       sum(steps) / len(steps) if steps else 0.0,
                                       str(skill_dir) if writing else "-", job.prev, dict(infeasible)))
    finally:
        world.close()
    return reports


def _per_skill(reports: list[SkillReport]) -> list[SkillReport]:
    """Transition reports summed per skill Y (over every X)."""
    out = []
    for sid in dict.fromkeys(r.skill for r in reports):
        rows = [r for r in reports if r.skill == sid]
        n = sum(r.attempts for r in rows)
        infeasible: Counter[str] = Counter()
        for r in rows:
            infeasible.update(r.infeasible)
        out.append(SkillReport(sid, rows[0].name, n, sum(r.successes for r in rows),
                               sum(r.mean_steps * r.attempts for r in rows) / n if n else 0.0, rows[0].bags,
                               infeasible={"over every X": sum(infeasible.values())} if infeasible else {}))
    return out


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
    first_seed = FIRST_SEED[args.starts] if args.seed is None else args.seed
    count = args.check if args.check is not None else args.count
    if args.starts == "transitions" and reports:
        _print_table(reports, f"Expert success per transition X > Y over {count} seeds each "
                              f"(seeds {first_seed} + {PAIR_SEED_STRIDE} * pair index + 0..{count - 1}; "
                              "infeasible starts are not attempts)")
        per_skill = _per_skill(reports)
        _print_table(per_skill, "Summed per skill Y over every X", infeasible_column=True)
        infeasible = sum(sum(r.infeasible.values()) for r in reports)
        print(f"\ninfeasible starts: {infeasible} of {count * len(reports)}", file=sys.stdout)
    else:
        title = (f"Expert success over {reports[0].attempts} seeds per skill from {args.starts} starts "
                 f"(seeds {first_seed}..)" if reports else "no skills")
        _print_table(reports, title)
    elapsed = time.perf_counter() - t0
    if args.check is None:
        summary = {
            "command": " ".join(["skillgraph-demos"] + (argv if argv is not None else sys.argv[1:])),
            "starts": args.starts,
            "first_seed": first_seed,
            "images": args.images,
            "elapsed_s": round(elapsed, 2),
            "versions": versions(),
            "skills": [asdict(r) | {"rate": r.rate} for r in reports],
        }
        args.out.mkdir(parents=True, exist_ok=True)
        summary_path = args.out / ("summary.json" if args.starts == "ssp" else f"summary_{args.starts}.json")
        summary_path.write_text(json.dumps(summary, indent=2) + "\n")
        print(f"\nbags written under {args.out}/ (summary: {summary_path}) in {elapsed:.1f} s")
        first = next(iter(sorted((args.out / skill_info(reports[0].skill).slug).glob("*_seed*"))), None)
        if first is not None:
            print(f"look at one: skillgraph-bag info {first}")
    else:
        print(f"\nmeasured in {elapsed:.1f} s; no bags written (--check)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
