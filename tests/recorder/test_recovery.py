"""Recordings that survive: a file cut anywhere reads up to its last complete record, a
failing disk stops the writing without stopping the recorder, and messages of the wrong
type for their topic are never recorded."""

from __future__ import annotations

import logging
import os
import struct
import subprocess
import sys

import numpy as np
import pytest

import shared_msgs as m
from services.recorder.core import McapRecorder, read_run, summarize
from services.recorder.core.mcap_io import ReadReport, topic_type
from tests.conftest import REPO, env

ROBOT = "tandem/go2/"


def _truth(k: int) -> m.SimTruth:
    return m.SimTruth(
        header=m.Header(stamp_ns=k * 2_000_000, seq=k, source="sim"),
        position=np.array([0.01 * k, 1.0, 0.3]),
        quat=np.array([1.0, 0, 0, 0]),
        min_obstacle_distance=1.0,
    )


def _teleop(k: int) -> m.TeleopCommand:
    return m.TeleopCommand(header=m.Header(stamp_ns=k * 2_000_000 + 1, seq=k, source="teleop"), v=0.1, deadman=True)


def _cmd(k: int) -> m.CmdVel:
    return m.CmdVel(header=m.Header(stamp_ns=k * 2_000_000, seq=k, source="planner"), v=0.01 * k)


def _write_small(path, n: int = 60, chunk_size: int = 600, small: bool = False) -> list[tuple[str, bytes]]:
    """A small recording with several chunks and flushes; the (topic, payload) written, in log-time order.

    ``small``: cmd_vel instead of sim/truth (short messages and schemas: a file of a few kB)."""
    rec = McapRecorder(path, chunk_size=chunk_size)
    out: list[tuple[str, bytes]] = []
    for k in range(n):
        topic, p = ("planner/cmd_vel", m.encode(_cmd(k))) if small else ("sim/truth", m.encode(_truth(k)))
        assert rec.add(ROBOT + topic, p) == "recorded"
        out.append((topic, p))
        if k % 3 == 0:
            q = m.encode(_teleop(k))
            assert rec.add(ROBOT + "teleop/command", q) == "recorded"
            out.append(("teleop/command", q))
        if k % 17 == 0:
            rec.flush()
    assert rec.close()
    return out


def _mcap_stream_messages(data: bytes) -> list[tuple[str, bytes]]:
    """Every message the mcap package's own stream reader gives before it stops (independent reader)."""
    import io

    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    chans: dict[int, str] = {}
    out: list[tuple[str, bytes]] = []
    try:
        for r in StreamReader(io.BytesIO(data), record_size_limit=None).records:
            if isinstance(r, Channel):
                chans[r.id] = r.topic
            elif isinstance(r, Message):
                out.append((chans[r.channel_id].split("/", 2)[2], bytes(r.data)))
    except Exception:  # the reader stops at the cut: what it gave so far is its recovery
        pass
    return out


def _top_level_ends(data: bytes) -> list[int]:
    """Offsets at which a top-level record of a whole file ends (after the magic)."""
    o, ends = 8, [8]
    while o + 9 <= len(data):
        (length,) = struct.unpack_from("<Q", data, o + 1)
        o += 9 + length
        ends.append(o)
    return ends


def test_a_cut_at_every_byte_reads_every_complete_record(tmp_path, caplog):
    caplog.set_level(logging.ERROR, logger="recorder")
    full = tmp_path / "full.mcap"
    written = _write_small(full, n=30, chunk_size=400, small=True)  # 11 chunks, 40 messages, 6.6 kB
    data = full.read_bytes()
    assert [(n, m.encode(x)) for n, x in read_run(full)] == written
    ends = _top_level_ends(data)
    data_end = next(nxt for e, nxt in zip(ends, ends[1:], strict=False) if data[e] == 0x0F)  # after DataEnd
    cut = tmp_path / "cut.mcap"
    for n in range(len(data) + 1):
        cut.write_bytes(data[:n])
        rep = ReadReport()
        got = [(name, m.encode(x)) for name, x in read_run(cut, report=rep)]
        ref = _mcap_stream_messages(data[:n]) if n <= data_end else written  # past the data: all of it
        assert got[: len(ref)] == ref, n  # everything the independent reader recovers, the same bytes
        assert got == written[: len(got)], n  # a prefix of the run, nothing invented
        assert rep.messages == len(got)
        whole = n >= data_end
        assert rep.complete == whole, n
        if not whole:
            last = max((e for e in ends if e <= n), default=0)
            assert rep.tail_bytes == n - last, n  # the bytes after the last complete record
        else:
            assert got == written
        assert len(got) >= len(ref)
    assert len(_mcap_stream_messages(data)) == len(written)


def test_uncompressed_cut_chunk_gives_its_complete_messages(tmp_path):
    """A chunk cut in the middle still gives every message record it holds whole."""
    from mcap.writer import CompressionType, Writer

    path = tmp_path / "raw.mcap"
    payloads = [m.encode(_truth(k)) for k in range(10)]
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=1 << 20, compression=CompressionType.NONE)
        w.start()
        sid = w.register_schema("SimTruth", "tandem-msgpack/1", b"{}")
        cid = w.register_channel(ROBOT + "sim/truth", "msgpack", sid)
        for k, p in enumerate(payloads):
            w.add_message(cid, k * 2_000_000, p, k * 2_000_000)
        w.finish()
    data = path.read_bytes()
    # the chunk's records: 6 whole messages, then a cut one
    path.write_bytes(data[: data.index(payloads[6]) + 10])
    rep = ReadReport()
    got = [m.encode(x) for _, x in read_run(path, report=rep)]
    assert got == payloads[:6] and rep.cut_chunk_messages == 6 and not rep.complete
    assert "6 messages recovered from the cut chunk" in rep.describe()


def test_wrong_type_on_a_topic_is_rejected_counted_and_not_recorded(tmp_path):
    rec = McapRecorder(tmp_path / "run.mcap")
    cmd = m.CmdVel(header=m.Header(stamp_ns=5, source="planner"), v=0.4)
    assert rec.add(ROBOT + "teleop/command", m.encode(cmd)) == "wrong_type"
    assert rec.add(ROBOT + "teleop/command", b"\x00junk") == "undecodable"
    assert rec.add(ROBOT + "no/such/topic", m.encode(cmd)) == "unknown_topic"
    assert rec.add(ROBOT + "teleop/command", m.encode(_teleop(1))) == "recorded"
    assert rec.add(ROBOT + "sim/truth", m.encode(_truth(2))) == "recorded"
    rec.close()
    assert rec.rejected == {"wrong_type": 1, "undecodable": 1, "unknown_topic": 1} and rec.bad == 3
    assert rec.count == 2 and rec.per_topic == {ROBOT + "teleop/command": 1, ROBOT + "sim/truth": 1}
    got = list(read_run(tmp_path / "run.mcap"))
    assert [(n, type(x)) for n, x in got] == [("teleop/command", m.TeleopCommand), ("sim/truth", m.SimTruth)]
    s = summarize(tmp_path / "run.mcap", goal=(5.0, 5.0, 0.0))  # used to crash on a CmdVel in the teleop series
    assert s["recorded_truth_samples"] == 1
    assert topic_type("health/wbc") is m.Health and topic_type("health/a/b") is None


def test_reader_rejects_a_wrong_type_record_written_by_another_tool(tmp_path):
    """A file from elsewhere holding a CmdVel on teleop/command: skipped and counted, the rest read."""
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "tandem-msgpack/1", b"{}")
        cid = w.register_channel(ROBOT + "teleop/command", "msgpack", sid)
        w.add_message(cid, 1, m.encode(m.CmdVel(header=m.Header(stamp_ns=1), v=0.4)), 1)
        w.add_message(cid, 2, m.encode(_teleop(0)), 2)
        w.add_message(cid, 3, b"\xc1", 3)
        w.finish()
    rep = ReadReport()
    got = list(read_run(path, report=rep))
    assert [type(x) for _, x in got] == [m.TeleopCommand]
    assert rep.skipped == {"wrong_type": 1, "undecodable": 1} and rep.complete
    s = summarize(path, goal=(1.0, 1.0, 0.0))
    assert s["recording"]["skipped"] == {"undecodable": 1, "wrong_type": 1}


def test_not_an_mcap_file_and_an_empty_file(tmp_path):
    (tmp_path / "e.mcap").write_bytes(b"")
    (tmp_path / "x.mcap").write_bytes(b"hello world, not mcap")
    rep = ReadReport()
    assert list(read_run([tmp_path / "e.mcap", tmp_path / "x.mcap"], report=rep)) == []
    assert not rep.complete and rep.skipped == {"not_mcap": 1} and rep.tail_bytes == 21


_FSIZE_CHILD = r"""
import resource, signal, sys, json
import numpy as np
import shared_msgs as m
from services.recorder.core import McapRecorder
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[2]), int(sys.argv[2])))
rec = McapRecorder(sys.argv[1], chunk_size=4096)
results = []
for k in range(3000):
    h = m.Header(stamp_ns=k * 2_000_000, seq=k, source="sim")
    t = m.SimTruth(header=h, position=np.array([0.01 * k, 1.0, 0.3]), quat=np.array([1.0, 0, 0, 0]))
    results.append(rec.add("tandem/go2/sim/truth", m.encode(t)))
    if k % 50 == 49:
        rec.flush()
finished = rec.close()
print(json.dumps({"results": results, "count": rec.count, "dropped": rec.dropped, "error": rec.write_error,
                  "degraded": rec.degraded, "finished": finished}))
"""


def _in_child(code: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code, *args], cwd=REPO, env=env(), capture_output=True, text=True, timeout=120
    )


def test_file_size_limit_stops_writing_keeps_running_and_the_file_reads(tmp_path):
    """The OS refuses the writes (RLIMIT_FSIZE: EFBIG, the same path as a full disk's ENOSPC)."""
    import json

    path = tmp_path / "run.mcap"
    r = _in_child(_FSIZE_CHILD, str(path), str(40_000))
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout)
    assert out["degraded"] and "errno 27" in out["error"] and not out["finished"]  # EFBIG
    assert out["results"].count("dropped") == out["dropped"] > 0
    assert "recording stopped" in r.stderr
    assert path.stat().st_size <= 40_000
    rep = ReadReport()
    got = [x.header.seq for _, x in read_run(path, report=rep)]
    assert not rep.complete and got == list(range(len(got)))  # a prefix of the run
    ref = _mcap_stream_messages(path.read_bytes())
    assert len(got) >= len(ref) > 0
    # at most the messages since the last flush before the failure are lost
    flushed_before_error = (out["count"] // 50) * 50
    assert len(got) >= flushed_before_error - 50, (len(got), out["count"])


def test_full_device_enospc(tmp_path):
    """/dev/full: every write fails with ENOSPC; the recorder counts and drops, never raises."""
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    path = tmp_path / "run.mcap"
    path.symlink_to("/dev/full")
    rec = McapRecorder(path, chunk_size=1024)
    res = [rec.add(ROBOT + "sim/truth", m.encode(_truth(k))) for k in range(200)]
    rec.flush()
    res.append(rec.add(ROBOT + "sim/truth", m.encode(_truth(200))))
    assert rec.close() is False
    assert rec.degraded and "errno 28" in rec.write_error  # ENOSPC
    assert res[-1] == "dropped" and rec.dropped >= 1 and rec.count + rec.dropped == 201


def test_export_of_a_cut_recording_is_a_finished_file_any_mcap_reader_reads(tmp_path, capsys):
    import json

    from mcap.reader import make_reader

    from deploy.cli import main

    full = tmp_path / "run" / "run.mcap"
    full.parent.mkdir()
    written = _write_small(full, n=200, chunk_size=2000)
    data = full.read_bytes()
    full.write_bytes(data[: len(data) * 2 // 3])  # cut inside the data
    cut = [(n, m.encode(x)) for n, x in read_run(full)]
    assert 0 < len(cut) < len(written) and cut == written[: len(cut)]
    out = tmp_path / "fixed.mcap"
    assert main(["export", str(full.parent), "--out", str(out), "--report", str(tmp_path / "rep.json")]) == 0
    assert f"{len(cut)} messages" in capsys.readouterr().err
    rep = json.loads((tmp_path / "rep.json").read_text())
    assert rep["complete"] is False and rep["messages_read"] == len(cut) and rep["tail_bytes"] > 0
    with open(out, "rb") as f:  # indexed reading: needs the summary and footer the export wrote
        r = make_reader(f)
        got = [(c.topic.split("/", 2)[2], bytes(msg.data)) for _, c, msg in r.iter_messages(log_time_order=True)]
    assert got == cut
    rep2 = ReadReport()
    assert [(n, m.encode(x)) for n, x in read_run(out, report=rep2)] == cut and rep2.complete
    jl = tmp_path / "t.jsonl"
    assert main(["export", str(full), "--out", str(jl), "--topics", "teleop/command"]) == 0
    lines = [json.loads(s) for s in jl.read_text().splitlines()]
    assert lines and all(d["topic"] == "teleop/command" and d["type"] == "TeleopCommand" for d in lines)
    assert len(lines) == sum(1 for n, _ in cut if n == "teleop/command") and lines[0]["header"]["source"] == "teleop"
    assert main(["export", str(tmp_path / "nothing"), "--out", str(jl)]) == 2


def test_a_file_that_cannot_be_created_degrades_from_the_start(tmp_path):
    (tmp_path / "ro").mkdir()
    (tmp_path / "ro" / "run.mcap").mkdir()  # a directory where the file should be: open() fails (EISDIR)
    rec = McapRecorder(tmp_path / "ro" / "run.mcap")
    assert rec.degraded and "cannot create" in rec.write_error and "errno 21" in rec.write_error
    assert rec.add(ROBOT + "sim/truth", m.encode(_truth(0))) == "dropped"
    rec.flush()
    assert rec.close() is False and rec.dropped == 1 and rec.count == 0
