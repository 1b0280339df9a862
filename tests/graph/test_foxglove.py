"""The live view: ``skillgraph run --foxglove PORT`` serves the graph over Foxglove's WebSocket
protocol. A client connects, sees the advertised channels with their ros2msg schemas,
subscribes, and gets messages that decode as those schemas -- /tf included, which the
graph itself cannot publish (computed from /joint_states and the URDF). A foreign robot
description is counted and /tf goes on from the last good one."""

from __future__ import annotations

import asyncio
import os
import socket
import subprocess
import sys
import time

import pytest

from ros_helpers import ros_domain, script  # noqa: F401 - ros_domain is a fixture
from ros_nodes.foxglove_client import watch
from skillgraph.bags.typestore import typestore

pytestmark = pytest.mark.slow  # a graph run
pytest.importorskip("websockets")

WANTED = {"/ee_pose": "geometry_msgs/msg/PoseStamped", "/tf": "tf2_msgs/msg/TFMessage",
          "/static_camera/image_raw": "sensor_msgs/msg/Image", "/skill/pose_target": "geometry_msgs/msg/PoseStamped"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _watched_run(out_dir) -> tuple[int, str, dict, dict]:
    port = _free_port()
    # The launcher reserves a free ROS domain of its own (a subprocess cannot use one held here).
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    proc = subprocess.Popen([sys.executable, "-m", "ros_nodes.launch.launcher", "run", "--task", "ABCD",
                             "--policy", "n-gmm", "--camera-every", "2", "--foxglove", str(port),
                             "--out", str(out_dir), "--timeout", "200"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        advertised, got = asyncio.run(watch(port, time.monotonic() + 120, set(WANTED),
                                            enough=lambda g: all(len(g.get(t, [])) >= 2 for t in WANTED),
                                            alive=lambda: proc.poll() is None))
        out = proc.communicate(timeout=200)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out, advertised, got


def test_a_foxglove_client_gets_the_graph_live_in_the_advertised_schemas(tmp_path):
    """One run, no retry. The client used to get no static camera image in a whole run, now
    and then, every other topic fine: it connects as soon as the server listens, and the node
    made its channels after starting the server, so each came as an advertise of its own, and
    foxglove-sdk refused a subscribe that answered one before it had recorded the channel
    ("Unknown channel ID: 1", the first channel, the camera's). The node now makes every
    channel first, and the client raises on a server error status instead of going on."""
    rc, out, advertised, got = _watched_run(tmp_path)
    assert rc == 0, out
    store = typestore()
    for topic, msgtype in WANTED.items():
        ch = advertised[topic]
        assert ch["encoding"] == "cdr" and ch["schemaName"] == msgtype and ch["schemaEncoding"] == "ros2msg"
        assert len(got[topic]) >= 2, f"no messages on {topic}: {out}"
        msg = store.deserialize_cdr(got[topic][-1], msgtype)  # decodes as the advertised schema
        if topic == "/tf":
            assert {t.child_frame_id for t in msg.transforms} >= {"panda_link1", "panda_hand"}
        if topic == "/ee_pose":
            assert msg.header.frame_id and 0.0 < msg.pose.position.z < 1.5


def test_a_foreign_robot_description_is_counted_and_tf_goes_on(ros_domain):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from msgs_py import convert, qos
    from msgs_py import topics as T
    from sim_bridge.robot.description import panda_urdf

    port = _free_port()
    node = ros_domain.start_node([script("skillgraph-foxglove"), "--ros-args", "-p", f"port:={port}"])
    with ros_domain.context() as ros:
        probe = ros.node("probe")
        desc = probe.create_publisher(String, T.ROBOT_DESCRIPTION, qos.qos_for(T.ROBOT_DESCRIPTION))
        joints = probe.create_publisher(JointState, T.JOINT_STATES, qos.qos_for(T.JOINT_STATES))

        async def client():
            task = asyncio.create_task(watch(port, time.monotonic() + 60, {"/tf"},
                                             enough=lambda g: len(g.get("/tf", [])) >= 40,
                                             alive=lambda: node.poll() is None))
            since = None  # steps since the node subscribed to the description (once a client watches /tf)
            for step in range(600):
                if since is None and desc.get_subscription_count() > 0:
                    since = 0
                    desc.publish(String(data=panda_urdf()))
                elif since is not None:
                    since += 1
                    if since == 10:  # foreign descriptions after the good one (latched, depth 1: apart)
                        desc.publish(String(data="<robot><joint name='j' type='spring'/></robot>"))
                    if since == 15:
                        desc.publish(String(data="not xml at all"))
                joints.publish(convert.joint_state_to_msg(["panda_joint1"], [0.01 * step], stamp_ns=step * 1_000_000))
                ros.spin_for(0.01)
                await asyncio.sleep(0.02)
                if task.done():
                    break
            return await task

        _, got = asyncio.run(client())
    assert len(got["/tf"]) >= 40, node.output()  # /tf from the good URDF, before and after the foreign ones
    assert node.stop() == 0
    log = node.output()
    assert "cannot compute /tf" in log and "'malformed_inputs': 2" in log, log


def test_a_client_that_connects_at_startup_is_advertised_every_channel_at_once(ros_domain):
    """The cause of the camera misses above: a channel made while a client was connected was
    advertised before foxglove-sdk recorded it for that client, so a client subscribing at once
    was refused. The node makes its channels before it listens: the first advertise has them all."""
    import json

    import websockets
    from websockets.typing import Subprotocol

    from ros_nodes.foxglove_client import SUBPROTOCOLS
    from ros_nodes.foxglove_node import LIVE_TOPICS

    port = _free_port()
    node = ros_domain.start_node([script("skillgraph-foxglove"), "--ros-args", "-p", f"port:={port}"])

    async def first_advertise() -> list[str]:
        deadline = time.monotonic() + 60
        while True:  # connect the moment the server listens
            assert node.poll() is None and time.monotonic() < deadline, node.output()
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{port}", max_size=None,
                                              subprotocols=[Subprotocol(s) for s in SUBPROTOCOLS])
                break
            except OSError:
                await asyncio.sleep(0.01)
        async with ws:
            while True:
                msg = json.loads(await asyncio.wait_for(ws.recv(), timeout=30))
                if msg["op"] == "advertise":
                    return [ch["topic"] for ch in msg["channels"]]

    assert sorted(asyncio.run(first_advertise())) == sorted([*LIVE_TOPICS, "/tf"]), node.output()
    assert node.stop() == 0
