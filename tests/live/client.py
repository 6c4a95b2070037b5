"""A Foxglove WebSocket client for the tests: subscribe to some topics, decode what comes
with the SDK's schema classes, all waits bounded.

It offers both names of the protocol: ``foxglove.websocket.v1`` (the Foxglove WebSocket
protocol as published) and ``foxglove.sdk.v1``, the name foxglove-sdk 0.30's server
insists on (it refuses a client offering only the old name); the messages are the same."""
from __future__ import annotations

import asyncio
import base64
import json
import socket
import struct
import time

import foxglove.messages
import websockets

from remp_robot.session.reader import protobuf_class

SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _decoder(ch: dict):
    name = ch["schemaName"]
    if ch.get("schemaEncoding") == "protobuf":
        sdk = getattr(foxglove.messages, name.split(".", 1)[1]).get_schema()
        assert base64.b64decode(ch["schema"]) == sdk.data, f"{ch['topic']}: not the SDK's {name} schema"
        return protobuf_class(sdk.name, sdk.data).FromString
    return json.loads


async def _collect(url: str, topics: list[str], want: int, timeout_s: float, alive, decode: bool = True) -> dict:
    """Per topic, ``[(log_time_ns, decoded, alive())]`` until each has ``want`` or time is up
    (``decode=False``: the message's size in bytes instead of the decoded message)."""
    deadline = time.monotonic() + timeout_s
    ws = None
    while ws is None:
        try:
            ws = await websockets.connect(url, subprotocols=SUBPROTOCOLS, open_timeout=5, max_size=1 << 26)
        except (OSError, websockets.InvalidHandshake, asyncio.TimeoutError):
            if time.monotonic() > deadline or not alive():
                raise AssertionError(f"no live view at {url} within {timeout_s} s")
            await asyncio.sleep(0.2)
    got: dict[str, list] = {t: [] for t in topics}
    subs: dict[int, tuple[str, object]] = {}
    info = {}
    async with ws:
        assert ws.subprotocol in SUBPROTOCOLS
        while time.monotonic() < deadline and any(len(v) < want for v in got.values()):
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=max(0.1, deadline - time.monotonic()))
            except (asyncio.TimeoutError, websockets.ConnectionClosed):
                break
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg.get("op") == "serverInfo":
                    info = msg
                if msg.get("op") == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        if ch["topic"] in got:
                            sid = len(subs) + 1
                            subs[sid] = (ch["topic"], _decoder(ch) if decode else len)
                            new.append({"id": sid, "channelId": ch["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            if raw[0] != 0x01:
                continue
            sid, t = struct.unpack_from("<IQ", raw, 1)
            topic, decode = subs[sid]
            got[topic].append((t, decode(raw[13:]), alive()))
    return {"server": info, "messages": got}


def collect(url: str, topics: list[str], want: int = 3, timeout_s: float = 180.0, alive=lambda: True,
            decode: bool = True) -> dict:
    return asyncio.run(_collect(url, topics, want, timeout_s, alive, decode))
