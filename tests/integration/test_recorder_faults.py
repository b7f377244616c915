"""The recorder under faults, real processes over a real router in lockstep: kill -9 in the
middle of a run leaves a file read_run reads up to the last second; a valid message of
another type on a topic is rejected, counted and not recorded; a file size limit (the OS
refusing writes, as on a full disk) degrades the recorder, and `tandem up` still prints
its summary and names the failure."""

from __future__ import annotations

import collections
import io
import json
import os
import resource
import signal
import subprocess
import sys
import threading
import time

import zenoh

import shared_msgs as m
from services.recorder.core.mcap_io import ReadReport, read_run
from services.runtime import RuntimeConfig, zenoh_config
from tests.conftest import REPO, env, free_port, spawn


def _stream_reader_messages(data: bytes) -> list[tuple[str, bytes]]:
    """What the mcap package's stream reader recovers before it stops (an independent reader)."""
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
    except Exception:
        pass
    return out


def _recorder_and_sim(router, tmp_path):
    """A recorder and a kinematic sim bridge (its lockstep master, waiting for the recorder), as processes."""
    rec = spawn(
        ["-m", "services.recorder", "--run-dir", str(tmp_path), "--connect", router.endpoint], tmp_path / "r.log"
    )
    sim = spawn(
        ["-m", "services.sim_bridge", "--kinematic", "--kinematic-cmd-schedule", "0:0.1:0", "--scenario",
         "short_corridor", "--expect", "recorder", "--duration", "600", "--connect", router.endpoint],
        tmp_path / "sim.log",
    )  # fmt: skip
    return rec, sim


def test_recorder_kill_9_leaves_a_file_read_run_reads(router, tmp_path):
    rec, sim = _recorder_and_sim(router, tmp_path)
    s = zenoh.open(zenoh_config(RuntimeConfig(connect=[router.endpoint])))
    health: list[tuple[float, dict]] = []
    lock = threading.Lock()

    def on_health(smp: zenoh.Sample) -> None:
        h = m.decode(smp.payload.to_bytes(), m.Health)
        with lock:
            health.append((time.monotonic(), json.loads(h.detail_json)))

    s.declare_subscriber("tandem/go2/health/recorder", on_health)
    wrong = s.declare_publisher("tandem/go2/teleop/command")
    try:
        t_end = time.monotonic() + 180
        while time.monotonic() < t_end:
            with lock:
                n_ok = sum(1 for _, d in health if d["recorded"] > 1000)
            if n_ok >= 6:
                break
            wrong.put(m.encode(m.CmdVel(header=m.Header(stamp_ns=1, source="planner"), v=0.4)))
            time.sleep(0.3)
        assert n_ok >= 6, f"the recorder did not record: {health[-3:]}"
        assert rec.poll() is None and sim.poll() is None
        os.kill(rec.pid, signal.SIGKILL)
        t_kill = time.monotonic()
        assert rec.wait(timeout=10) == -signal.SIGKILL
    finally:
        sim.send_signal(signal.SIGTERM)
        try:
            sim.wait(timeout=60)
        except subprocess.TimeoutExpired:
            sim.kill()
        s.close()
    with lock:
        before = [d for t, d in health if t <= t_kill - 3.0]  # flushed at least twice since (1 s of wall time)
        last = health[-1][1]
    assert before, health
    assert last["rejected_by_reason"].get("wrong_type", 0) >= 1 and not last["degraded"]

    path = tmp_path / "run.mcap"
    rep = ReadReport()
    got = [(name, msg) for name, msg in read_run(path, report=rep)]
    assert not rep.complete  # killed: no footer
    assert len(got) >= before[-1]["recorded"], (len(got), before[-1]["recorded"], rep.describe())
    assert rep.describe().startswith(f"{len(got)} messages")
    assert {"go2/low_state", "sim/truth", "go2/lidar", "health/recorder"} <= {n for n, _ in got}
    tele = [x for n, x in got if n == "teleop/command"]
    assert all(isinstance(x, m.TeleopCommand) for x in tele)  # the CmdVel on teleop/command was never recorded
    # the independent reader recovers the same messages (it stops at the first cut chunk; we also read past none)
    ref = collections.Counter(_stream_reader_messages(path.read_bytes()))
    ours = collections.Counter((n, m.encode(x)) for n, x in got)
    assert ref and not (ref - ours), sum((ref - ours).values())
    assert sum(ours.values()) - sum(ref.values()) == rep.cut_chunk_messages
    assert "Traceback" not in (tmp_path / "sim.log").read_text()


def test_tandem_up_with_a_refusing_disk_degrades_the_recorder_and_prints_the_summary(tmp_path):
    """`tandem up` under a file size limit of 300 kB: run.mcap hits it, every other file stays below."""
    limit = 300_000

    def limit_files() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG from write() instead of a kill
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "deploy.cli",
            "up",
            "--scenario",
            "short_corridor",
            "--kinematic",
            "--duration",
            "8",
            "--json",
            "--quiet",
            "--port",
            str(free_port()),
            "--run-dir",
            str(tmp_path),
        ],
        cwd=REPO,
        env=env(),
        capture_output=True,
        text=True,
        timeout=900,
        preexec_fn=limit_files,
    )
    assert "Traceback" not in r.stderr, r.stderr[-4000:]
    s = json.loads(r.stdout)
    assert r.returncode != 0
    rec = s["recorder"]
    assert rec["degraded"] and "errno 27" in rec["write_error"] and rec["dropped"] > 0, rec
    assert any(f.startswith("recorder: recording stopped") for f in s["failures"]), s["failures"]
    assert s["exit_codes"].get("recorder") == 0  # it kept running to the end of the run
    rep = ReadReport()
    n = sum(1 for _ in read_run(tmp_path / "run.mcap", report=rep))
    assert n > 0 and not rep.complete and (tmp_path / "run.mcap").stat().st_size <= limit
    assert n >= len(_stream_reader_messages((tmp_path / "run.mcap").read_bytes()))


def test_recorder_stops_soon_after_its_clock_master_is_killed(router, tmp_path):
    """kill -9 of the lockstep clock master (sim_bridge): no stop clock will ever come, so the
    recorder, told to stop, gives up waiting once the bus has been quiet, says why, and keeps
    every message it recorded."""
    rec, sim = _recorder_and_sim(router, tmp_path)
    s = zenoh.open(zenoh_config(RuntimeConfig(connect=[router.endpoint])))
    recorded: list[int] = []
    s.declare_subscriber(
        "tandem/go2/health/recorder",
        lambda smp: recorded.append(json.loads(m.decode(smp.payload.to_bytes(), m.Health).detail_json)["recorded"]),
    )
    try:
        t_end = time.monotonic() + 180
        while time.monotonic() < t_end and not (recorded and recorded[-1] > 1000):
            time.sleep(0.2)
        assert recorded and recorded[-1] > 1000, recorded
        os.kill(sim.pid, signal.SIGKILL)
        assert sim.wait(timeout=10) == -signal.SIGKILL
        time.sleep(0.5)
        rec.send_signal(signal.SIGTERM)
        # before, it waited 60 s for the stop clock; 45 s is only the test's patience
        assert rec.wait(timeout=45) == 0
    finally:
        for p in (rec, sim):
            if p.poll() is None:
                p.kill()
        s.close()
    log = (tmp_path / "r.log").read_text()
    assert "the clock master is gone" in log, log[-3000:]
    assert "Traceback" not in log
    rep = ReadReport()
    n = sum(1 for _ in read_run(tmp_path / "run.mcap", report=rep))
    assert rep.complete and n >= recorded[-1], (n, recorded[-1], rep.describe())
