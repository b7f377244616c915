"""A Foxglove WebSocket client (protocol foxglove.websocket.v1) written with ``websockets``, and
decoding by the schemas the server advertises (protobuf FileDescriptorSets, JSON).

The protocol is foxglove.websocket.v1; foxglove-sdk's server names it ``foxglove.sdk.v1`` (the
same messages under a new subprotocol name) and refuses a handshake that offers only the old
name, so the client offers both. Independent of foxglove-sdk: it speaks the protocol from its
specification (text ops
``serverInfo``, ``advertise``, ``subscribe``; binary opcode 0x01 = message data: subscription id
u32, log time u64, payload) and decodes with Google's protobuf runtime.
"""

from __future__ import annotations

import asyncio
import base64
import json
import struct
import time
from dataclasses import dataclass, field
from typing import Any

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


@dataclass
class Received:
    channels: dict[str, dict[str, Any]] = field(default_factory=dict)  # topic -> advertised channel
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)  # topic -> (log time, payload)
    server_info: dict[str, Any] = field(default_factory=dict)


def message_class(channel: dict[str, Any]) -> Any:
    """The protobuf class of an advertised protobuf channel, built from its FileDescriptorSet."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    assert channel["schemaEncoding"] == "protobuf", channel
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


def decode(channel: dict[str, Any], payload: bytes) -> Any:
    if channel["encoding"] == "json":
        return json.loads(payload)
    return message_class(channel).FromString(payload)


async def _collect(url: str, until: Any, timeout_s: float) -> Received:
    import websockets

    rec = Received()
    subs: dict[int, str] = {}
    t_end = time.monotonic() + timeout_s
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:  # type: ignore[arg-type]
        assert ws.subprotocol in SUBPROTOCOLS, ws.subprotocol
        while time.monotonic() < t_end and not until(rec):
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=max(0.05, t_end - time.monotonic()))
            except (asyncio.TimeoutError, websockets.ConnectionClosed):  # the run ended: keep what came
                break
            if isinstance(raw, str):
                op = json.loads(raw)
                if op["op"] == "serverInfo":
                    rec.server_info = op
                elif op["op"] == "advertise":
                    new = []
                    for ch in op["channels"]:
                        rec.channels[ch["topic"]] = ch
                        sid = len(subs) + 1
                        subs[sid] = ch["topic"]
                        new.append({"id": sid, "channelId": ch["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            if raw[0] != 0x01:
                continue
            sid, log_time = struct.unpack_from("<IQ", raw, 1)
            rec.messages.setdefault(subs[sid], []).append((log_time, bytes(raw[13:])))
    return rec


def collect(url: str, until: Any, timeout_s: float, connect_for_s: float = 60.0) -> Received:
    """Connect (retrying until the server is up), subscribe to every channel advertised, and keep
    what arrives until ``until(received)`` or ``timeout_s`` after the connection."""
    t_end = time.monotonic() + connect_for_s
    while True:
        try:
            return asyncio.run(_collect(url, until, timeout_s))
        except OSError:
            if time.monotonic() > t_end:
                raise
            time.sleep(0.2)
