"""The live view: ``skillgraph run --foxglove PORT`` serves the graph over Foxglove's WebSocket
protocol. A client connects, sees the advertised channels with their ros2msg schemas,
subscribes, and gets messages that decode as those schemas -- /tf included, which the
graph itself cannot publish (computed from /joint_states and the URDF)."""

from __future__ import annotations

import asyncio
import json
import os
import socket
import struct
import subprocess
import sys
import time

import pytest

from skillgraph.bags.typestore import typestore

pytestmark = pytest.mark.slow  # a graph run
websockets = pytest.importorskip("websockets")

WANTED = {"/ee_pose": "geometry_msgs/msg/PoseStamped", "/tf": "tf2_msgs/msg/TFMessage",
          "/static_camera/image_raw": "sensor_msgs/msg/Image", "/skill/pose_target": "geometry_msgs/msg/PoseStamped"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _watch(port: int, deadline: float, proc) -> tuple[dict, dict[str, list[bytes]]]:
    while True:  # the server starts with the graph
        if proc.poll() is not None:
            raise AssertionError(f"the run ended before its Foxglove server answered:\n{proc.stdout.read()}")
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1",
                                                                                  "foxglove.websocket.v1"],
                                          max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.3)
    channels: dict[int, dict] = {}
    got: dict[str, list[bytes]] = {t: [] for t in WANTED}
    subscribed: dict[int, str] = {}
    async with ws:
        while time.monotonic() < deadline and not all(len(v) >= 2 for v in got.values()):
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=1.0)
            except asyncio.TimeoutError:
                continue
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        channels[ch["id"]] = ch
                        if ch["topic"] in WANTED and ch["topic"] not in subscribed.values():
                            sub_id = len(subscribed) + 1
                            subscribed[sub_id] = ch["topic"]
                            new.append({"id": sub_id, "channelId": ch["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            elif frame[0] == 1:  # message data: opcode, subscription id, log time, payload
                sub_id, _ = struct.unpack_from("<IQ", frame, 1)
                got[subscribed[sub_id]].append(bytes(frame[13:]))
    return {ch["topic"]: ch for ch in channels.values()}, got


def test_a_foxglove_client_gets_the_graph_live_in_the_advertised_schemas(tmp_path):
    port = _free_port()
    # The launcher reserves a free ROS domain of its own (a subprocess cannot use one held here).
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    proc = subprocess.Popen([sys.executable, "-m", "ros_nodes.cli.launcher", "run", "--task", "ABCD",
                             "--policy", "n-gmm", "--camera-every", "2", "--foxglove", str(port),
                             "--out", str(tmp_path), "--timeout", "200"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        advertised, got = asyncio.run(_watch(port, time.monotonic() + 120, proc))
        out = proc.communicate(timeout=200)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, out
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
