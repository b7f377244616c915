"""Every topic of a run in one MCAP file, with a schema per message type.

Channels are the Zenoh keys (``tandem/go2/go2/low_state``, ...), message encoding
``msgpack`` (the bytes exactly as they crossed the wire), schema encoding
``tandem-msgpack/1``: a JSON description of the message's fields (name, kind, unit, dtype,
shape) from ``shared_msgs``. ``log_time`` is the message's stack time (header.stamp_ns),
so a recording of a lockstep run is the same whatever the machine did.

**Writing** (:class:`McapRecorder`). Only messages of their topic's type are recorded
(``shared_msgs.topics``: one type per topic, ``Health`` on ``health/<service>``); bytes that
do not decode, a valid message of another type and keys that are no topic are rejected and
counted by reason. Chunks are small (``CHUNK_SIZE`` bytes before compression) and
:meth:`McapRecorder.flush` (the node calls it every second of wall time) writes the chunk in
progress, so a recorder killed with SIGKILL loses at most the last second. A write that
fails (a full disk, a file size limit) ends the writing for good: the file is a prefix of
the intended one, every later message is dropped and counted, and :attr:`McapRecorder.write_error`
says why; the recorder goes on running.

**Reading** (:func:`read_run`). The file is walked record by record from its start, without
its index or footer, so a file cut anywhere (SIGKILL, a full disk) reads up to its last
complete record, and the part of a cut chunk that decompresses is recovered too. Records
that cannot be used (undecodable, of the wrong type for their topic, on a channel never
defined, in a damaged chunk) are skipped and counted in a :class:`ReadReport`, never fatal.
"""

from __future__ import annotations

import dataclasses
import io
import json
import logging
import mmap
import struct
import threading
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Literal

import shared_msgs
from shared_msgs import topics as _topics
from shared_msgs.codec import DecodeError

__all__ = [
    "McapRecorder",
    "read_run",
    "ReadReport",
    "SCHEMA_ENCODING",
    "CHUNK_SIZE",
    "schema_of",
    "topic_type",
    "AddResult",
]

SCHEMA_ENCODING = "tandem-msgpack/1"
CHUNK_SIZE = 64 * 1024  # bytes of records per chunk before compression
_KINDS = {0: "float64", 1: "int64", 2: "bool", 3: "string", 4: "string[]", 5: "array"}
_MAGIC = b"\x89MCAP0\r\n"
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_DATA_END = 0x02, 0x03, 0x04, 0x05, 0x06, 0x0F
_OPCODES = frozenset(range(0x01, 0x10))  # the records of the MCAP specification
_TYPES: dict[str, type[Any]] = {t.name: t.type for t in _topics.ALL}

AddResult = Literal["recorded", "undecodable", "wrong_type", "unknown_topic", "dropped"]

log = logging.getLogger("recorder")


def topic_type(name: str) -> type[Any] | None:
    """The message type of a topic (relative name, e.g. ``go2/low_state``); None if no such topic."""
    if name in _TYPES:
        return _TYPES[name]
    if name.startswith(_topics.HEALTH.name + "/") and name.count("/") == 1:
        return shared_msgs.Health
    if name.startswith("clock/hz/"):
        return shared_msgs.Clock
    return None


def _relative(key: str) -> str:
    """``tandem/<robot>/<topic>`` -> ``<topic>``; other keys unchanged."""
    parts = key.split("/", 2)
    return parts[2] if len(parts) == 3 and parts[0] == _topics.PREFIX else key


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
    """Writes validated messages of their topic's type; everything else is counted, never recorded."""

    def __init__(self, path: str | Path, chunk_size: int = CHUNK_SIZE) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.write_error = ""  # why writing stopped ("" while it works)
        self._f: IO[bytes]
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(self.path, "wb")
        except OSError as exc:  # no file at all (a full disk, no inodes, no permission): degraded from the start
            self.write_error = f"cannot create {self.path}: {exc.strerror or exc} (errno {exc.errno})"
            log.error("recording stopped: %s; every message is dropped and counted", self.write_error)
            self._f = io.BytesIO()  # never written: every write is refused while write_error is set
        self._w = Writer(self._f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.count = 0  # messages handed to the writer
        self.per_topic: dict[str, int] = {}
        self.rejected: dict[str, int] = {}  # reason (undecodable, wrong_type, unknown_topic) -> messages
        self.dropped = 0  # valid messages not recorded because writing had failed
        self.unflushed_at_error = 0  # messages added since the last flush when writing failed: at most these are lost
        # messages the senders' header.seq says never reached the recorder (dropped by the router in
        # real time, lost on a link), per (key, source); a sender that restarts from a lower seq is new
        self.gaps = 0
        self.gaps_per_topic: dict[str, int] = {}
        self._last_seq: dict[tuple[str, str], int] = {}
        self._since_flush = 0
        self._finished = False
        self._lock = threading.Lock()  # Zenoh may call back from more than one thread
        with self._lock:
            self._guard(lambda: self._w.start(profile="tandem", library="tandem-recorder"))

    @property
    def bad(self) -> int:
        """Payloads rejected (all reasons)."""
        return sum(self.rejected.values())

    @property
    def degraded(self) -> bool:
        """Writing has failed: the file ends early and later messages are dropped."""
        return bool(self.write_error)

    def add(self, key: str, payload: bytes) -> AddResult:
        """Record one payload on ``key`` if it is a valid message of the key's topic."""
        with self._lock:
            return self._add(key, payload)

    def _reject(self, why: AddResult) -> AddResult:
        self.rejected[why] = self.rejected.get(why, 0) + 1
        return why

    def _add(self, key: str, payload: bytes) -> AddResult:
        cls = topic_type(_relative(key))
        if cls is None:
            return self._reject("unknown_topic")
        try:
            msg: Any = shared_msgs.decode(payload, cls)
        except DecodeError:
            try:
                shared_msgs.decode_any(payload)
            except DecodeError:
                return self._reject("undecodable")
            return self._reject("wrong_type")
        self._count_gap(key, msg.header.source, msg.header.seq)
        if self.write_error:
            self.dropped += 1
            return "dropped"
        ok = self._guard(lambda: self._write(key, cls, msg, payload))
        if not ok:
            self.dropped += 1
            return "dropped"
        self.count += 1
        self._since_flush += 1
        self.per_topic[key] = self.per_topic.get(key, 0) + 1
        return "recorded"

    def _count_gap(self, key: str, source: str, seq: int) -> None:
        last = self._last_seq.get((key, source))
        if last is not None and seq > last + 1:
            self.gaps += seq - last - 1
            self.gaps_per_topic[key] = self.gaps_per_topic.get(key, 0) + seq - last - 1
        self._last_seq[(key, source)] = seq

    def _write(self, key: str, cls: type[Any], msg: Any, payload: bytes) -> None:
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

    def _guard(self, write: Any) -> bool:
        """Run one write; an OSError (a full disk, a size limit) ends writing for good. Under the lock."""
        if self.write_error:
            return False
        try:
            write()
        except OSError as exc:
            self.write_error = f"{exc.strerror or exc} (errno {exc.errno})"
            self.unflushed_at_error = self._since_flush
            log.error(
                "recording stopped: cannot write %s: %s; the %d messages before the last flush stay readable, "
                "every further message is dropped and counted",
                self.path,
                self.write_error,
                self.count - self._since_flush,
            )
            return False
        return True

    def flush(self) -> None:
        """Write the chunk in progress and flush the file to the OS (not fsync)."""
        with self._lock:
            if self._finished or self.write_error:
                return
            if self._guard(self._w.flush):
                self._since_flush = 0

    def close(self) -> bool:
        """Finish the file (its index and footer); True if it was finished, False if writing had failed."""
        with self._lock:
            if self._f.closed:
                return self._finished
            if not self.write_error and self._guard(self._w.finish):
                self._finished = True
                self._since_flush = 0
            try:
                self._f.close()
            except OSError as exc:  # the buffer's tail could not be written either: the file stays a prefix
                log.error("closing %s: %s", self.path, exc)
            return self._finished


# ---- reading ------------------------------------------------------------------------------


@dataclass
class ReadReport:
    """What :func:`read_run` found: messages handed out, what it skipped and why."""

    files: list[str] = field(default_factory=list)
    messages: int = 0  # messages handed out (after the topic filter)
    complete: bool = True  # the data section of every file is whole (the recorder finished it)
    chunks: int = 0
    cut_chunk_messages: int = 0  # messages recovered from the readable part of a cut chunk
    tail_bytes: int = 0  # bytes at the ends of the files that hold no complete record
    skipped: dict[str, int] = field(default_factory=dict)  # reason -> records (or chunks: damaged_chunk)

    def skip(self, why: str, n: int = 1) -> None:
        self.skipped[why] = self.skipped.get(why, 0) + n

    @property
    def skipped_total(self) -> int:
        return sum(self.skipped.values())

    def as_dict(self) -> dict[str, Any]:
        return {
            "files": list(self.files),
            "complete": self.complete,
            "messages_read": self.messages,
            "chunks": self.chunks,
            "recovered_from_cut_chunk": self.cut_chunk_messages,
            "tail_bytes": self.tail_bytes,
            "skipped": dict(sorted(self.skipped.items())),
        }

    def describe(self) -> str:
        s = f"{self.messages} messages from {', '.join(self.files) or 'no file'}"
        if not self.complete:
            s += f" (cut: {self.tail_bytes} bytes at the end hold no complete record"
            s += f", {self.cut_chunk_messages} messages recovered from the cut chunk)"
        if self.skipped:
            s += "; skipped " + ", ".join(f"{n} {k}" for k, n in sorted(self.skipped.items()))
        return s


def _u16(b: bytes, o: int) -> int:
    v: int = struct.unpack_from("<H", b, o)[0]
    return v


def _u32(b: bytes, o: int) -> int:
    v: int = struct.unpack_from("<I", b, o)[0]
    return v


def _u64(b: bytes, o: int) -> int:
    v: int = struct.unpack_from("<Q", b, o)[0]
    return v


def _string(b: bytes, o: int) -> tuple[str, int]:
    n = _u32(b, o)
    if o + 4 + n > len(b):
        raise ValueError("string runs past its record")
    return bytes(b[o + 4 : o + 4 + n]).decode("utf-8"), o + 4 + n


_Raw = tuple[int, int, int, bytes]  # (channel id, sequence, log time, data)


class _Scanner:
    """Walks one file's records; channels by id, raw messages in file order."""

    def __init__(self, report: ReadReport) -> None:
        self.report = report
        self.channels: dict[int, str] = {}

    def records(self, buf: bytes, in_chunk: bool) -> Iterator[_Raw]:
        """Messages of a run of records (the file's data section or a chunk's records)."""
        o, n = 0, len(buf)
        while o < n:
            if o + 9 > n:
                self._cut(n - o, in_chunk)
                return
            op, length = buf[o], _u64(buf, o + 1)
            body_end = o + 9 + length
            if op not in _OPCODES or (in_chunk and body_end > n):
                self._cut(n - o, in_chunk)
                return
            if body_end > n:  # the file ends inside this record
                if op == _OP_CHUNK:
                    yield from self._cut_chunk(bytes(buf[o + 9 : n]))
                self._cut(n - o, in_chunk)
                return
            body = bytes(buf[o + 9 : body_end])
            if op == _OP_FOOTER or op == _OP_DATA_END:  # the data section ends here: nothing is missing
                return
            try:
                if op == _OP_CHANNEL:
                    cid = _u16(body, 0)
                    topic, _ = _string(body, 4)
                    self.channels[cid] = topic
                elif op == _OP_MESSAGE:
                    yield _u16(body, 0), _u32(body, 2), _u64(body, 6), body[22:]
                elif op == _OP_CHUNK:
                    yield from self._chunk(body)
            except (ValueError, struct.error):
                self.report.skip("damaged_record")
            o = body_end
        if not in_chunk:  # no footer: the writer never finished the file
            self.report.complete = False

    def _cut(self, nbytes: int, in_chunk: bool) -> None:
        if not in_chunk:
            self.report.complete = False
            self.report.tail_bytes += nbytes

    def _chunk_header(self, body: bytes) -> tuple[int, int, str, int]:
        """(uncompressed size, crc, compression, offset of the records) of a chunk record."""
        size, crc = _u64(body, 16), _u32(body, 24)
        compression, o = _string(body, 28)
        return size, crc, compression, o + 8

    def _chunk(self, body: bytes) -> Iterator[_Raw]:
        size, crc, compression, o = self._chunk_header(body)
        data_len = _u64(body, o - 8)
        try:
            data = _decompress(body[o : o + data_len], compression, size)
        except (ValueError, RuntimeError) as exc:
            log.warning("skipping a damaged chunk: %s", exc)
            self.report.skip("damaged_chunk")
            return
        if crc and zlib.crc32(data) != crc:
            self.report.skip("damaged_chunk")
            return
        self.report.chunks += 1
        yield from self.records(data, in_chunk=True)

    def _cut_chunk(self, body: bytes) -> Iterator[_Raw]:
        """The readable start of a chunk the file ends in."""
        try:
            size, _, compression, o = self._chunk_header(body)
            data = _decompress_prefix(body[o:], compression, size)
        except (ValueError, RuntimeError, struct.error):
            return
        for raw in self.records(data, in_chunk=True):
            self.report.cut_chunk_messages += 1
            yield raw


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        try:
            out: bytes = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        except zstandard.ZstdError as exc:
            raise ValueError(f"zstd: {exc}") from None
        return out
    if compression == "lz4":
        import lz4.frame

        try:
            out = lz4.frame.decompress(data)
        except RuntimeError as exc:
            raise ValueError(f"lz4: {exc}") from None
        return out
    raise ValueError(f"unknown chunk compression {compression!r}")


def _decompress_prefix(data: bytes, compression: str, size: int) -> bytes:
    """What the start of a compressed chunk gives (whole zstd blocks); raw chunks as they are."""
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        try:
            out: bytes = zstandard.ZstdDecompressor().decompressobj().decompress(data)
        except zstandard.ZstdError:
            return b""
        return out[:size]
    return b""


def _scan_file(path: Path, report: ReadReport) -> Iterator[tuple[str, int, bytes]]:
    """(channel topic, log time, data) of every message record of one file, in file order."""
    report.files.append(str(path))
    scanner = _Scanner(report)
    with open(path, "rb") as f:
        try:
            mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        except ValueError:  # an empty file
            report.complete = False
            return
        with mm:
            if mm[: len(_MAGIC)] != _MAGIC:
                report.complete = False
                report.tail_bytes += len(mm)
                report.skip("not_mcap")
                return
            for cid, _seq, log_time, data in scanner.records(mm[len(_MAGIC) :], in_chunk=False):
                topic = scanner.channels.get(cid)
                if topic is None:
                    report.skip("unknown_channel")
                    continue
                yield topic, log_time, data


def read_run(
    path: str | Path | Iterable[str | Path],
    topics: set[str] | None = None,
    report: ReadReport | None = None,
) -> Iterator[tuple[str, Any]]:
    """(relative topic name, decoded message) in log-time order; ``topics`` filters by name.

    ``path`` is one recording or several (the segments of a run whose recorder restarted);
    each is read record by record, so a file cut short reads up to its last complete record.
    ``report`` (a :class:`ReadReport`) receives what was read and skipped; a summary line is
    logged at the end when anything was skipped or a file was cut.
    """
    paths = [Path(path)] if isinstance(path, (str, Path)) else [Path(p) for p in path]
    rep = report if report is not None else ReadReport()
    raw: list[tuple[int, int, str, bytes]] = []
    for p in paths:
        for topic, log_time, data in _scan_file(p, rep):
            name = _relative(topic)
            if topics is not None and name not in topics and not any(name.startswith(t + "/") for t in topics):
                continue
            raw.append((log_time, len(raw), name, data))
    raw.sort(key=lambda r: (r[0], r[1]))
    for _t, _i, name, data in raw:
        cls = topic_type(name)
        if cls is None:
            rep.skip("unknown_topic")
            continue
        try:
            msg = shared_msgs.decode(data, cls, older=True)  # a recording of an earlier build reads too
        except DecodeError:
            rep.skip("wrong_type" if _decodes(data) else "undecodable")
            continue
        rep.messages += 1
        yield name, msg
    if rep.skipped or not rep.complete:
        log.warning("read %s", rep.describe())


def _decodes(data: bytes) -> bool:
    try:
        shared_msgs.decode_any(data, older=True)
    except DecodeError:
        return False
    return True
