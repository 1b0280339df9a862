"""The recorder against real camera rates, and the highest rate it records without loss.

    python bench/recorder_cameras.py                  # ~2.5 min on the 2-core machine
    python bench/recorder_cameras.py --seconds 10     # quick look

Two measurements (issue 18, part 3), both with the project's recorder node
(``ros_nodes.recorder``) as a separate process in its own ROS domain, uncompressed:

1. **Two VGA cameras plus the whole graph.** The lockstep graph runs as fast as it can
   (sim_bridge, skill_executor, sequencer; gripper image every 16 steps, static camera
   every 30, as ``skillgraph run`` does) while a separate camera process publishes two
   640x480 rgb8 ``sensor_msgs/Image`` streams at 30 Hz each (``/camera_left/image_raw``,
   ``/camera_right/image_raw``; ~55 MB/s; reliable, keep last 100, like the graph's
   state topics) for ``--seconds``. Loss per topic = what its publisher says it published
   minus what the recorder's ``stats.json`` says it received; ``seq_gaps`` is the
   recorder's own count of DDS sequence-number gaps, i.e. loss as a counted event. The
   recorder's CPU (all threads, ``/proc``) over the window is reported in cores.
   Goal: zero loss on every topic over the window.
2. **Highest lossless paced rate against the highest offered rate.** A publisher in this
   process offers pre-serialised gripper images and poses (the synthetic load of
   ``bench/graph.py``) as fast as it can: that rate is "offered". Then the same publisher
   paces at fractions of it (``--fractions``), one fresh recorder each; the highest
   fraction whose run lost nothing (published = received, no sequence gap) is the
   lossless rate. Goal: lossless rate >= 0.8 x offered rate.

Results go to ``bench/recorder_cameras.json`` with the machine's load before, during and
after (``bench/machine_load.py``: goals are not judged on a busy machine).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import benchlib  # bench/benchlib.py, first: it puts this checkout on sys.path
import graph as bench_graph  # the graph harness of bench/graph.py

from sim_bridge.tabletop.world import TabletopWorld

GOAL_LOSSLESS_FRACTION = 0.8
CAMERA_TOPICS = ("/camera_left/image_raw", "/camera_right/image_raw")

# The camera process: two paced VGA streams, its counts as JSON on stdout at the end.
_CAMERA_SCRIPT = r"""
import json, sys, time
import numpy as np
import rclpy
from sensor_msgs.msg import Image
from msgs_py import convert, qos
from msgs_py import topics as T
topics, hz, seconds, domain = json.loads(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4])
rclpy.init(domain_id=domain)
node = rclpy.create_node("bench_cameras")
rng = np.random.default_rng(0)
frames = []
for i, topic in enumerate(topics):
    img = rng.integers(0, 255, size=(480, 640, 3), dtype=np.uint8)
    frames.append(bytearray(convert.to_cdr(convert.image_to_msg(img, 1_000_000, f"camera_{i}"))))
pubs = [node.create_publisher(Image, t, qos.qos_for(T.GRIPPER_IMAGE)) for t in topics]
deadline = time.monotonic() + 30
while any(p.get_subscription_count() == 0 for p in pubs):
    if time.monotonic() > deadline:
        print(json.dumps({"error": "the recorder never subscribed"})); sys.exit(1)
    rclpy.spin_once(node, timeout_sec=0.05)
time.sleep(0.5)
sent = {t: 0 for t in topics}
late = 0
t0 = time.monotonic()
k = 0
while True:
    due = t0 + k / hz
    now = time.monotonic()
    if due - t0 >= seconds:
        break
    if due > now:
        time.sleep(due - now)
    elif now - due > 1.0 / hz:
        late += 1
    stamp = int((due - t0) * 1e9) + 1
    for t, frame, pub in zip(topics, frames, pubs):
        frame[4:12] = (int(stamp // 1_000_000_000).to_bytes(4, "little")
                       + int(stamp % 1_000_000_000).to_bytes(4, "little"))
        pub.publish(bytes(frame))
        sent[t] += 1
    k += 1
elapsed = time.monotonic() - t0
time.sleep(2.0)  # keep the writers alive while the recorder takes what is in their history
print(json.dumps({"published": sent, "elapsed_s": elapsed, "late_frames": late,
                  "frame_bytes": len(frames[0])}))
node.destroy_node()
rclpy.shutdown()
"""


def measure_cameras(run_dir: Path, seconds: float, hz: float, seed: int) -> dict:
    """Two VGA cameras at ``hz`` beside the full lockstep graph, recorded, for ``seconds``."""
    from std_msgs.msg import String

    from msgs_py import qos
    from ros_nodes.recorder import STATS_TOPIC

    bag = run_dir / "bag"
    nodes = bench_graph.control_nodes(bench_graph.TASK_UNIT * 200, seed, 16, 30, False)
    nodes["sim_bridge"].update(wait_for_subscribers=2, wait_for_recorder=True)
    nodes["sequencer"].update(expected_subscribers=2, wait_for_recorder=True)
    nodes["recorder"] = {"output": str(bag), "compress": False}
    res: dict = {"camera_topics": list(CAMERA_TOPICS), "camera_hz": hz, "seconds": seconds,
                 "graph": "sim_bridge + skill_executor + sequencer (lockstep, gripper image every 16, "
                          "static every 30) + recorder"}
    with bench_graph.running_graph(nodes, run_dir) as (graph, ctx, info):
        probe = ctx.node("bench_probe")
        stats: list[dict] = []
        probe.create_subscription(String, STATS_TOPIC, lambda m: stats.append(json.loads(m.data)), qos.COMMAND_QOS)
        bench_graph._spin_until(ctx, graph, lambda: stats and stats[-1]["topics"].get("/ee_pose", {}).get(
            "received", 0) > 30, 60, "the graph running and recorded")
        rec_pid = graph.procs["recorder"].proc.pid
        cam = subprocess.Popen([sys.executable, "-c", _CAMERA_SCRIPT, json.dumps(list(CAMERA_TOPICS)), str(hz),
                                str(seconds), str(info["domain_id"])], stdout=subprocess.PIPE, text=True,
                               env=os.environ.copy())
        try:
            # The window: from the recorder's first camera frame to the camera process's end.
            bench_graph._spin_until(ctx, graph, lambda: stats and CAMERA_TOPICS[0] in stats[-1]["topics"], 40,
                                    "the recorder subscribing to the cameras")
            cpu0, t0 = bench_graph._proc_cpu_s(rec_pid), time.monotonic()
            steps0 = stats[-1]["topics"].get("/ee_pose", {}).get("received", 0)
            while cam.poll() is None:
                ctx.spin_once(0.1)
                bench_graph._check_alive(graph)
                if time.monotonic() - t0 > seconds + 60:
                    raise TimeoutError("the camera process did not finish")
            cpu1, t1 = bench_graph._proc_cpu_s(rec_pid), time.monotonic()
            steps1 = stats[-1]["topics"].get("/ee_pose", {}).get("received", 0)
            out = cam.stdout.read()
        finally:
            if cam.poll() is None:
                cam.kill()
                cam.wait(timeout=5)
    cam_res = json.loads(out.strip().splitlines()[-1])
    if "error" in cam_res:
        raise RuntimeError(f"camera process: {cam_res['error']}")
    final = json.loads((bag / "stats.json").read_text())
    logs = run_dir / "logs"
    published = {**bench_graph._published(logs / "sim_bridge.log"),
                 **bench_graph._published(logs / "skill_executor.log"), **cam_res["published"]}
    per_topic = {}
    for topic, n_pub in sorted(published.items()):
        rec = final["topics"].get(topic, {})
        per_topic[topic] = {"published": n_pub, "received": rec.get("received", 0),
                            "lost": n_pub - rec.get("received", 0), "seq_gaps": rec.get("seq_gaps")}
    res["per_topic"] = per_topic
    res["lost_total"] = sum(max(0, v["lost"]) for v in per_topic.values())
    res["camera_lost"] = sum(max(0, per_topic[t]["lost"]) for t in CAMERA_TOPICS)
    res["seq_gaps_total"] = sum(v["seq_gaps"] or 0 for v in per_topic.values())
    res["camera_frame_bytes"] = cam_res["frame_bytes"]
    res["camera_mb_per_s"] = len(CAMERA_TOPICS) * hz * cam_res["frame_bytes"] / 1e6
    res["camera_late_frames"] = cam_res["late_frames"]
    res["window_s"] = t1 - t0
    res["recorder_cpu_cores"] = (cpu1 - cpu0) / (t1 - t0) if cpu0 is not None and cpu1 is not None else None
    res["graph_steps_per_s_during"] = (steps1 - steps0) / (t1 - t0)
    res["exit_codes"] = info["exit_codes"]
    res["bag_bytes"] = sum(f.stat().st_size for f in bag.glob("*.mcap"))
    shutil.rmtree(bag, ignore_errors=True)
    return res


def measure_paced(run_dir: Path, world: TabletopWorld, seconds: float, fractions: list[float]) -> dict:
    """Offered (as fast as the publisher can) and the highest lossless paced fraction of it."""
    runs = []
    top = bench_graph.measure_recorder_synthetic(run_dir / "max", world, seconds, 0.0)
    offered = top["publisher_msgs_per_s"]
    runs.append({"fraction": "max", "offered_msgs_per_s": offered, "published": top["published"],
                 "lost": top["dropped"], "seq_gaps": top["seq_gaps"],
                 "recorder_cpu_us_per_msg": top.get("recorder_cpu_us_per_msg")})
    print(f"  offered (unpaced): {offered:,.0f} msgs/s, lost {top['dropped']} (seq gaps {top['seq_gaps']})",
          flush=True)
    best = 0.0
    for f in sorted(fractions):
        r = bench_graph.measure_recorder_synthetic(run_dir / f"f{f:g}", world, seconds, f * offered)
        lossless = r["dropped"] == 0 and r["seq_gaps"] == 0
        runs.append({"fraction": f, "offered_msgs_per_s": r["publisher_msgs_per_s"], "published": r["published"],
                     "lost": r["dropped"], "seq_gaps": r["seq_gaps"], "lossless": lossless,
                     "recorder_cpu_us_per_msg": r.get("recorder_cpu_us_per_msg")})
        print(f"  paced at {f:.2f} x: {r['publisher_msgs_per_s']:,.0f} msgs/s, lost {r['dropped']} "
              f"(seq gaps {r['seq_gaps']})", flush=True)
        if lossless:
            best = max(best, r["publisher_msgs_per_s"])
    return {"offered_max_msgs_per_s": offered, "lossless_max_msgs_per_s": best,
            "lossless_fraction": best / offered if offered else None, "image_bytes": top["image_bytes"],
            "pose_bytes": top["pose_bytes"], "runs": runs}


def main(argv: list[str] | None = None) -> int:
    ap = benchlib.parser(__doc__, __file__)
    ap.add_argument("--seconds", type=float, default=60.0, help="camera window (s)")
    ap.add_argument("--hz", type=float, default=30.0, help="each camera's frame rate")
    ap.add_argument("--paced-seconds", type=float, default=1.5, help="publishing time of each paced run (s)")
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9],
                    help="paced rates to try, as fractions of the unpaced offered rate")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    bench_graph.prepare_environment()
    work = Path(tempfile.mkdtemp(prefix="skillgraph-bench-recorder-"))
    world = TabletopWorld()
    watch = benchlib.start()
    t_all = time.monotonic()
    try:
        print(f"two {args.hz:g} Hz VGA cameras beside the lockstep graph for {args.seconds:g} s ...", flush=True)
        cams = measure_cameras(work / "cameras", args.seconds, args.hz, args.seed)
        print(f"  lost {cams['lost_total']} messages ({cams['camera_lost']} camera frames), seq gaps "
              f"{cams['seq_gaps_total']}; recorder {cams['recorder_cpu_cores']:.2f} cores; graph "
              f"{cams['graph_steps_per_s_during']:.0f} steps/s during", flush=True)
        print("paced synthetic publisher ...", flush=True)
        paced = measure_paced(work / "paced", world, args.paced_seconds, args.fractions)
    finally:
        world.close()
        shutil.rmtree(work, ignore_errors=True)
    goals = {
        "two_vga_cameras_plus_graph_zero_loss": cams["lost_total"] == 0 and cams["seq_gaps_total"] == 0,
        "lossless_paced_rate_at_least_0.8x_offered": (paced["lossless_fraction"] or 0) >= GOAL_LOSSLESS_FRACTION,
    }
    result = benchlib.header(__file__, bench_graph._ros_versions()) | {
        "params": benchlib.params(args),
        "total_runtime_s": round(time.monotonic() - t_all, 1),
        "cameras": cams,
        "paced": paced,
        "goals_met": goals,
    }
    benchlib.save(result, args.out, watch)
    print(json.dumps({"goals_met": result["goals_met"], "lossless_fraction": paced["lossless_fraction"],
                      "recorder_cpu_cores": cams["recorder_cpu_cores"]}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
