"""Every topic of a run in one MCAP file, with a schema per message type.

Channels are the Zenoh keys (``tandem/go2/go2/low_state``, ...), message encoding
``msgpack`` (the bytes exactly as they crossed the wire), schema encoding
``tandem-msgpack/1``: a JSON description of the message's fields (name, kind, unit, dtype,
shape) from ``shared_msgs``. ``log_time`` is the message's stack time (header.stamp_ns),
so a recording of a lockstep run is the same whatever the machine did.
"""

from __future__ import annotations

import dataclasses
import json
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import shared_msgs
from shared_msgs.codec import DecodeError

__all__ = ["McapRecorder", "read_run", "SCHEMA_ENCODING", "schema_of"]

SCHEMA_ENCODING = "tandem-msgpack/1"
_KINDS = {0: "float64", 1: "int64", 2: "bool", 3: "string", 4: "string[]", 5: "array"}


def schema_of(cls: type[Any]) -> bytes:
    """The JSON schema record of a message class (SCHEMA_ENCODING)."""
    fields: list[dict[str, Any]] = []
    for f in dataclasses.fields(cls):
        if f.name == "header":
            continue
        md = f.metadata
        d: dict[str, Any] = {
            "name": f.name,
            "kind": _KINDS[md["kind"]],
            "unit": md.get("unit", ""),
            "doc": md.get("doc", ""),
        }
        if md["kind"] == 5:
            d["dtype"] = md["dtype"].str
            d["shape"] = list(md["shape"])
        fields.append(d)
    return json.dumps(
        {
            "type": cls._wire_name,
            "schema_version": shared_msgs.SCHEMA_VERSION,
            "header": ["type", "schema", "stamp_ns", "seq", "source"],
            "fields": fields,
        }
    ).encode()


class McapRecorder:
    """Writes validated messages; invalid bytes are counted, never recorded."""

    def __init__(self, path: str | Path) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "wb")
        self._w = Writer(self._f, compression=CompressionType.ZSTD)
        self._w.start(profile="tandem", library="tandem-recorder")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.count = 0
        self.bad = 0
        self.per_topic: dict[str, int] = {}
        self._lock = threading.Lock()  # Zenoh may call back from more than one thread

    def add(self, key: str, payload: bytes, recv_ns: int = 0) -> bool:
        """Record one payload on ``key``; False (and counted) when it is not a valid message."""
        with self._lock:
            return self._add(key, payload)

    def _add(self, key: str, payload: bytes) -> bool:
        try:
            msg: Any = shared_msgs.decode_any(payload)
        except DecodeError:
            self.bad += 1
            return False
        cls: type[Any] = type(msg)
        sid = self._schemas.get(cls._wire_name)
        if sid is None:
            sid = self._w.register_schema(name=cls._wire_name, encoding=SCHEMA_ENCODING, data=schema_of(cls))
            self._schemas[cls._wire_name] = sid
        cid = self._channels.get(key)
        if cid is None:
            cid = self._w.register_channel(topic=key, message_encoding="msgpack", schema_id=sid)
            self._channels[key] = cid
        stamp = max(0, msg.header.stamp_ns)
        self._w.add_message(
            channel_id=cid, log_time=stamp, publish_time=stamp, data=payload, sequence=msg.header.seq & 0xFFFFFFFF
        )
        self.count += 1
        self.per_topic[key] = self.per_topic.get(key, 0) + 1
        return True

    def close(self) -> None:
        with self._lock:
            if self._f.closed:
                return
            self._w.finish()  # type: ignore[no-untyped-call]
            self._f.close()


def read_run(path: str | Path, topics: set[str] | None = None) -> Iterator[tuple[str, Any]]:
    """(relative topic name, decoded message) in log-time order; ``topics`` filters by name."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            parts = channel.topic.split("/", 2)
            name = parts[2] if len(parts) == 3 else channel.topic
            if topics is not None and name not in topics and not any(name.startswith(t + "/") for t in topics):
                continue
            try:
                yield name, shared_msgs.decode_any(message.data, older=True)
            except DecodeError as exc:  # a damaged record must not hide the rest of the run
                import logging

                logging.getLogger("recorder").warning("skipping an undecodable record on %s: %s", channel.topic, exc)
