"""The live view serves the robot description's ``package://`` meshes: Foxglove's 3D panel asks
the server for them (``fetchAsset``, the ``assets`` capability) when it has no ROS package path
of its own. Only this package's files are served."""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import time

import pytest

from ros_helpers import ros_domain, script  # noqa: F401 - ros_domain is a fixture
from ros_nodes.foxglove_client import SUBPROTOCOLS
from sim_bridge.robot.description import mesh_source, mesh_uris, panda_urdf

pytestmark = pytest.mark.slow  # a node process
pytest.importorskip("websockets")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _fetch(port: int, uris: list[str], alive) -> tuple[list[str], dict[str, tuple[int, bytes]]]:
    """(the server's capabilities, uri -> (status, data)) of one fetchAsset per URI."""
    import websockets
    from websockets.typing import Subprotocol

    deadline = time.monotonic() + 60
    while True:
        assert alive() and time.monotonic() < deadline, "no Foxglove server"
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", max_size=None,
                                          subprotocols=[Subprotocol(s) for s in SUBPROTOCOLS])
            break
        except OSError:
            await asyncio.sleep(0.05)
    out: dict[str, tuple[int, bytes]] = {}
    async with ws:
        info = json.loads(await asyncio.wait_for(ws.recv(), timeout=30))
        assert info["op"] == "serverInfo"
        for request_id, uri in enumerate(uris):
            await ws.send(json.dumps({"op": "fetchAsset", "uri": uri, "requestId": request_id}))
            while True:
                frame = await asyncio.wait_for(ws.recv(), timeout=30)
                if isinstance(frame, bytes) and frame[0] == 4:  # fetch asset response
                    _, got_id, status, n = struct.unpack_from("<BIBI", frame)
                    assert got_id == request_id
                    out[uri] = (status, bytes(frame[10 + n:]) if status == 0 else b"")
                    break
    return info["capabilities"], out


def test_the_live_view_serves_the_descriptions_meshes_and_nothing_else(ros_domain):
    port = _free_port()
    node = ros_domain.start_node([script("skillgraph-foxglove"), "--ros-args", "-p", f"port:={port}"])
    meshes = sorted(set(mesh_uris(panda_urdf())))[:3]
    refused = ["package://skillgraph/../../../../etc/hostname", "package://rclpy/package.xml",
               "file:///etc/hostname", "package://skillgraph/meshes/panda/visual/nope.obj"]
    capabilities, got = asyncio.run(_fetch(port, meshes + refused, lambda: node.poll() is None))
    assert "assets" in capabilities
    for uri in meshes:
        assert got[uri] == (0, mesh_source(uri).read_bytes()), uri
    for uri in refused:
        assert got[uri][0] == 1, uri  # an error status, no data
    assert node.stop() == 0
