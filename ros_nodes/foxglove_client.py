"""A minimal client of the Foxglove WebSocket protocol, to check the live view from code.

What the Foxglove app does when it connects to ``skillgraph run --foxglove``: read the
server's ``advertise`` messages, subscribe to channels, receive binary message frames
(opcode 1, subscription id, log time, payload). Used by the live view's test and benchmark;
a user watches with the Foxglove app itself.
"""

from __future__ import annotations

import asyncio
import json
import struct
import time
from collections.abc import Callable

__all__ = ["watch"]

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


async def watch(port: int, deadline: float, topics: set[str] | None = None,
                enough: Callable[[dict[str, list[bytes]]], bool] | None = None,
                alive: Callable[[], bool] | None = None, host: str = "127.0.0.1",
                ) -> tuple[dict[str, dict], dict[str, list[bytes]]]:
    """Connect (retrying until the server is up), subscribe to ``topics`` (every advertised
    channel when None) and collect the payloads per topic until ``enough(got)``, ``alive()``
    turns false, or ``time.monotonic()`` passes ``deadline``. Returns (advertised channels
    by topic, payloads by topic). ConnectionError when no server answered in time;
    RuntimeError when the server reports an error (a ``status`` of level 2, e.g. a refused
    subscription: "Unknown channel ID"), which would otherwise look like a silent topic."""
    import websockets
    from websockets.typing import Subprotocol

    while True:
        if alive is not None and not alive():
            raise ConnectionError(f"the server's process ended before ws://{host}:{port} answered")
        try:
            ws = await websockets.connect(f"ws://{host}:{port}", subprotocols=[Subprotocol(s) for s in SUBPROTOCOLS],
                                          max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise ConnectionError(f"no Foxglove server answered on ws://{host}:{port}") from None
            await asyncio.sleep(0.2)
    advertised: dict[str, dict] = {}
    got: dict[str, list[bytes]] = {}
    by_sub: dict[int, str] = {}
    async with ws:
        while time.monotonic() < deadline and (alive is None or alive()) and not (enough and enough(got)):
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=0.5)
            except TimeoutError:
                continue
            except websockets.ConnectionClosed:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "status" and msg.get("level") == 2:
                    raise RuntimeError(f"the Foxglove server on port {port} reported: {msg.get('message')}")
                if msg.get("op") != "advertise":
                    continue
                subs = []
                for ch in msg["channels"]:
                    advertised[ch["topic"]] = ch
                    if (topics is None or ch["topic"] in topics) and ch["topic"] not in by_sub.values():
                        by_sub[len(by_sub) + 1] = ch["topic"]
                        got.setdefault(ch["topic"], [])
                        subs.append({"id": len(by_sub), "channelId": ch["id"]})
                if subs:
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif frame[0] == 1:  # message data: opcode, subscription id (u32), log time (u64), payload
                sub_id, _ = struct.unpack_from("<IQ", frame, 1)
                got[by_sub[sub_id]].append(bytes(frame[13:]))
    return advertised, got
