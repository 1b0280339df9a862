"""``skillgraph-bag``: look at rosbag2 bags without a ROS install.

    skillgraph-bag info recordings/demos/A/A_seed0
    skillgraph-bag info recordings/demos/A          # every bag under a folder
    skillgraph-bag echo recordings/demos/A/A_seed0 /ee_pose --limit 3
    skillgraph-bag tf OLD_BAG --out OLD_BAG_tf     # + /tf, /tf_static for a bag recorded without them
    skillgraph-bag gif recordings/runs/RUN/bag --out run.gif   # the static camera as a looping GIF
    skillgraph-bag video recordings/runs/RUN/bag               # an MP4 with the active skill written on it
    skillgraph-bag report recordings/runs/RUN/bag              # an offline HTML report of the run
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader

from skillgraph.bags.rosbag import bag_custom_data, check_bag_chunks, read_bag
from skillgraph.errors import BagError, SkillgraphError


def find_bags(path: Path) -> list[Path]:
    """``path`` itself if it is a bag directory, else every bag directory below it."""
    if (path / "metadata.yaml").is_file():
        return [path]
    if not path.exists():
        raise BagError(f"{path} does not exist")
    bags = sorted(p.parent for p in path.rglob("metadata.yaml"))
    if not bags:
        raise BagError(f"no bag (a directory with metadata.yaml) under {path}")
    return bags


_TIME_LABELS = {"sim": "simulated time", "wall": "wall time, as received"}


def describe(bag: Path) -> str:
    """Topics, types, counts, duration and custom data of one bag, as text.

    The counts are read from the files and checked against metadata.yaml's: a mismatch
    (a damaged bag, or metadata that lies) is printed as a warning per topic. A file with
    a chunk over the size cap is refused by name before rosbags decompresses it.
    """
    custom = bag_custom_data(bag)
    time_label = _TIME_LABELS.get(custom.get("skillgraph.log_time", ""), "log time")
    try:
        check_bag_chunks(bag)
        with AnyReader([bag]) as reader:
            counted = dict.fromkeys((c.id for c in reader.connections), 0)
            for c, _, _ in reader.messages():
                counted[c.id] += 1
            lines = [f"bag:       {bag}",
                     f"duration:  {reader.duration / 1e9:.3f} s ({time_label})",
                     f"messages:  {sum(counted.values())}",
                     "topics:"]
            width = max((len(c.topic) for c in reader.connections), default=0)
            warnings = []
            for c in sorted(reader.connections, key=lambda c: c.topic):
                lines.append(f"  {c.topic:<{width}}  {counted[c.id]:>6}  {c.msgtype}")
                if counted[c.id] != c.msgcount:
                    warnings.append(f"WARNING: {c.topic}: metadata.yaml lists {c.msgcount} messages, the files hold "
                                    f"{counted[c.id]} (skillgraph-reindex {bag} rebuilds the metadata)")
    except BagError:
        raise  # names the file already
    except Exception as exc:  # noqa: BLE001 - any reader failure is reported with the bag's name
        raise BagError(f"cannot read bag {bag}: {type(exc).__name__}: {exc}") from exc
    if custom:
        lines.append("custom_data:")
        lines += [f"  {k}: {v}" for k, v in custom.items()]
    return "\n".join(lines + warnings)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="skillgraph-bag", description="Inspect rosbag2 (MCAP) bags.")
    sub = parser.add_subparsers(dest="command", required=True)
    info = sub.add_parser("info", help="topics, message counts, duration and custom data")
    info.add_argument("path", type=Path, help="a bag directory, or a folder of bags")
    echo = sub.add_parser("echo", help="print the messages of one topic")
    echo.add_argument("path", type=Path, help="a bag directory")
    echo.add_argument("topic")
    echo.add_argument("--limit", type=int, default=10, help="print at most this many (default 10)")
    tf = sub.add_parser("tf", help="write a copy of a bag with /tf and /tf_static computed from its /joint_states",
                        description="Write a copy of BAG with /tf (the URDF's moving joints, one per /joint_states) "
                                    "and /tf_static (its fixed joints and cameras, once), tf2_msgs/msg/TFMessage, "
                                    "computed through the bag's /robot_description as the sim bridge publishes "
                                    "them live: Foxglove and RViz then draw the arm from a bag recorded without "
                                    "them. A bag that holds /tf or /tf_static is refused.")
    tf.add_argument("path", type=Path, help="a bag directory")
    tf.add_argument("--out", type=Path, required=True, help="the new bag directory")
    tf.add_argument("--overwrite", action="store_true", help="replace an existing bag at --out")
    gif = sub.add_parser("gif", help="write a looping GIF from an image topic (the static camera by default)")
    gif.add_argument("path", type=Path, help="a bag directory")
    gif.add_argument("--topic", default="/static_camera/image_raw", help="a sensor_msgs/Image topic "
                                                                         "(default /static_camera/image_raw)")
    gif.add_argument("--out", type=Path, required=True, help="the GIF to write")
    gif.add_argument("--fps", type=float, default=10.0, help="frames per second (default 10)")
    gif.add_argument("--every", type=int, default=1, help="keep one image in N (default 1: all)")
    gif.add_argument("--max-frames", type=int, default=300, help="at most this many frames (default 300)")
    video = sub.add_parser("video", help="write an H.264 MP4 (or --gif) of an image topic with the active skill, "
                                         "step and outcome written on every frame")
    video.add_argument("path", type=Path, help="a bag directory")
    video.add_argument("--topic", default="/static_camera/image_raw",
                       help="a sensor_msgs/Image topic (default /static_camera/image_raw)")
    video.add_argument("--out", type=Path, default=None,
                       help="the file to write (default: video.mp4, or video.gif, beside the bag)")
    video.add_argument("--fps", type=float, default=10.0, help="frames per second of the video (default 10)")
    video.add_argument("--gif", action="store_true", help="a small looping GIF (at most 320 px wide) instead")
    report = sub.add_parser("report", help="write a self-contained HTML run report (video, skill timeline, 3D "
                                           "trajectory, parameter deltas, faults, metadata) that works offline")
    report.add_argument("path", type=Path, help="a bag directory")
    report.add_argument("--out", type=Path, default=None, help="the report folder (default: report/ beside the bag)")
    report.add_argument("--topic", default="/static_camera/image_raw", help="the video's image topic")
    report.add_argument("--fps", type=float, default=10.0, help="frames per second of the video (default 10)")
    compare = sub.add_parser("compare", help="compare two bags message by message (decoded, in order, log times "
                                             "ignored); exit code 1 when they differ")
    compare.add_argument("a", type=Path, help="a bag directory")
    compare.add_argument("b", type=Path, help="the other bag directory")
    compare.add_argument("--prefix", action="store_true",
                         help="compare only the messages both bags have on each topic (a run's tail after its end "
                              "may differ in length)")
    return parser


def _compare(args: argparse.Namespace) -> int:
    from skillgraph.bags.compare import compare_bags, comparison_table

    result = compare_bags(args.a, args.b)
    print(comparison_table(result))
    same = result.equal(prefix=args.prefix)
    print("equal" + (" (messages both have)" if args.prefix else "") if same else "DIFFERENT")
    return 0 if same else 1


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "compare":
            return _compare(args)
        if args.command == "report":
            from skillgraph.views.report import write_report

            res = write_report(args.path, args.out or args.path.parent / "report", args.topic, args.fps)
            missing = [k for k, v in res.sections.items() if not v]
            print(f"wrote {res.path} ({res.video_frames} video frames"
                  + (f"; not in this bag: {', '.join(missing)}" if missing else "") + ")")
        elif args.command == "video":
            from skillgraph.views.video import write_video

            vid = write_video(args.path, args.out, args.topic, args.fps, gif=args.gif)
            print(f"wrote {vid.path}: {vid.frames} frames of {args.topic} ({vid.width}x{vid.height}, {vid.fps:g} fps, "
                  f"overlay: {vid.overlay}) in {vid.encode_s:.2f} s")
        elif args.command == "info":
            print("\n\n".join(describe(b) for b in find_bags(args.path)))
        elif args.command == "gif":
            from skillgraph.views.gif import write_gif

            n = write_gif(args.path, args.topic, args.out, args.fps, args.every, args.max_frames)
            print(f"wrote {args.out}: {n} frames of {args.topic}")
        elif args.command == "tf":
            from skillgraph.bags.tf import add_tf

            n = add_tf(args.path, args.out, overwrite=args.overwrite)
            print(f"wrote {args.out}: every message of {args.path}, {n} /tf messages and one /tf_static")
        else:
            msgs = read_bag(args.path, [args.topic]).get(args.topic)
            if msgs is None:
                raise BagError(f"bag {args.path} has no topic {args.topic}")
            for stamp, msg in msgs[: args.limit]:
                print(f"[{stamp / 1e9:.3f} s] {msg}")
    except (SkillgraphError, ValueError) as exc:  # BagError, an existing --out, a bad --fps
        print(f"skillgraph-bag: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
