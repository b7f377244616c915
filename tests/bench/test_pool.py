"""The experiments' worker pool stops when asked: a SIGTERM or Ctrl-C to the parent cancels the
queue, stops the running jobs (as a trial's launcher stops on SIGINT) and leaves no process."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from bench.pool import pool_map

# a job like a study trial: it starts a child process, stops it and returns on SIGINT
_SCRIPT = textwrap.dedent(
    """
    import os, signal, subprocess, sys, time
    from pathlib import Path
    from bench.pool import pool_map

    out = Path(sys.argv[1])

    def trial(i):
        (out / f"started-{i}").write_text(str(os.getpid()))
        child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)"])
        (out / f"child-{i}").write_text(str(child.pid))
        stop = []
        old = signal.signal(signal.SIGINT, lambda *_: stop.append(1))
        try:
            for _ in range(600):
                if stop:
                    break
                time.sleep(0.05)
        finally:
            child.terminate()
            child.wait()
            signal.signal(signal.SIGINT, old)
        (out / f"ended-{i}").write_text("stopped" if stop else "finished")
        return i

    def quick(i):
        return i

    try:
        print(list(pool_map(quick, range(3), 2)), flush=True)
        for r in pool_map(trial, range(8), 2, ordered=False, grace_s=10.0, label="test"):
            print("result", r, flush=True)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
        sys.exit(130)
    """
)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as fh:  # a zombie is gone for our purpose
        return fh.read().split()[2] != "Z"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_the_parent_cancels_the_queue_and_stops_every_running_job(tmp_path: Path, sig) -> None:
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.Popen(
        [sys.executable, "-c", _SCRIPT, str(tmp_path)],
        cwd=root,
        env={**os.environ, "PYTHONPATH": str(root)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while len(list(tmp_path.glob("child-*"))) < 2:  # both workers are in a trial
        assert time.monotonic() < deadline and proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    os.kill(proc.pid, sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, (out, err)
    assert "[0, 1, 2]" in out and "interrupted" in out  # the pool before: results in order
    started = sorted(p.name for p in tmp_path.glob("started-*"))
    assert len(started) == 2, started  # no queued trial started after the stop
    assert sorted(p.read_text() for p in tmp_path.glob("ended-*")) == ["stopped", "stopped"]
    pids = [int(p.read_text()) for p in tmp_path.glob("started-*")] + [
        int(p.read_text()) for p in tmp_path.glob("child-*")
    ]
    time.sleep(0.5)
    assert not [p for p in pids if _alive(p)], "a worker or a job's child outlived the stop"
    assert "worker(s) asked to stop" in err


def test_results_come_in_job_order_or_as_finished() -> None:
    assert list(pool_map(abs, [-3, 1, -2], 2)) == [3, 1, 2]
    assert sorted(pool_map(abs, [-3, 1, -2], 2, ordered=False)) == [1, 2, 3]
