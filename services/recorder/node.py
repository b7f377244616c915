"""Recorder node: every topic of the stack into ``<run_dir>/run.mcap``; at the end of the
run (the master's stop clock, or SIGINT/SIGTERM) the summary and the figures.

It listens to ``tandem/<robot>/**`` (except the barrier's own bookkeeping and liveliness)
in arrival order, and joins the lockstep at 1 Hz only so that the clock master waits for it
before tick 0. No Python runs per message on Zenoh's receive thread: the samples wait in a
bounded FIFO (``FIFO_SAMPLES``) that a drain thread empties every ``drain_s`` in batches, off
the stack's critical path. A full FIFO blocks Zenoh's receive thread, as a slow callback did:
in lockstep (congestion control BLOCK) the stack waits for the recorder and nothing is lost;
in real time (DROP) the router drops what the recorder cannot take, and the recording says
how much from the senders' ``seq`` gaps (health ``detail.gaps``, ``gaps_per_topic``).
"""

from __future__ import annotations

import json
import shutil
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

import shared_msgs
from services.common.scenario import Scenario
from services.runtime import Node, RuntimeConfig
from shared_msgs import topics

from .core import McapRecorder, summarize

__all__ = ["RecorderConfig", "RecorderNode"]

FIFO_SAMPLES = 1 << 16  # samples waiting for the drain thread before Zenoh's receive thread blocks
# clock/hz/* and <topic>/hz/*: the clock master's per-rate copies of clock and of its 500 Hz streams
SKIP = ("/lockstep/", "/alive/", "/hz/")
REJECTED = {
    "undecodable": "not a valid message",
    "wrong_type": "a message of another type than the topic's",
    "unknown_topic": "not a topic of the stack",
}


@dataclass
class RecorderConfig:
    run_dir: str = "runs/latest"
    scenario: str = ""  # copied into the run dir; goal and obstacles for the summary
    plots: bool = True  # write the figures at the end
    flush_s: float = 1.0  # write the chunk in progress at least this often [s of wall time]
    drain_s: float = 0.02  # take the waiting samples this often [s of wall time]
    # at the end of a lockstep run, stop waiting for the master's stop clock once no message
    # has been recorded for this long (the master died: nothing more is coming) [s of wall time]
    quiet_s: float = 2.0


class RecorderNode(Node):
    SERVICE = "recorder"

    def __init__(self, cfg: RecorderConfig, rt: RuntimeConfig):
        # A 1 Hz lockstep participant with no outputs: the clock master waits for its join,
        # so the recording starts at tick 0 and is the same on every machine.
        super().__init__(rt, name="recorder", rate_hz=1.0)
        self.cfg = cfg
        self.run_dir = Path(cfg.run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.rec = McapRecorder(self.run_dir / "run.mcap")
        self.scenario: Scenario | None = None
        if cfg.scenario:
            from services.common.scenario import load_scenario

            self.scenario = load_scenario(cfg.scenario)
            if self.scenario.source:
                shutil.copy(self.scenario.source, self.run_dir / "scenario.toml")
        self._sub: Any = None  # the zenoh subscriber while recording
        self._clock_key = self.key(topics.CLOCK)
        self._saw_stop = threading.Event()
        self._last_rx = time.monotonic()  # wall time of the last recorded arrival
        self._closing = threading.Event()
        self._drainer: threading.Thread | None = None

    def on_start(self) -> None:
        self._prefix = f"{topics.PREFIX}/{self.rt.robot}/"
        self._sub = self.session.declare_subscriber(self._prefix + "**", zenoh.handlers.FifoChannel(FIFO_SAMPLES))
        self._drainer = threading.Thread(target=self._drain_loop, name="recorder-drain", daemon=True)
        self._drainer.start()

    def _drain(self) -> int:
        """Record every sample waiting in the FIFO, in arrival order; how many were taken."""
        sub = self._sub
        if sub is None:
            return 0
        n = 0
        cut = len(self._prefix) - 1
        while (smp := sub.try_recv()) is not None:
            n += 1
            key = str(smp.key_expr)
            if any(s in key[cut:] for s in SKIP):
                continue
            try:
                payload = smp.payload.to_bytes()
                res = self.rec.add(key, payload)
                if res in REJECTED:
                    self._count_bad(key, REJECTED[res])
                elif key == self._clock_key and shared_msgs.decode(payload, shared_msgs.Clock).stop:
                    self._saw_stop.set()
            except Exception as exc:  # never the drain thread's end: counted, logged, the next sample taken
                self.counters.count_error(f"recording a sample on {key}", exc)
        if n:
            self._last_rx = time.monotonic()
        return n

    def _drain_loop(self) -> None:
        """Take the waiting samples every ``drain_s`` and write the chunk in progress every ``flush_s``
        of wall time, whatever the clock does."""
        next_flush = time.monotonic() + self.cfg.flush_s
        while not self._closing.wait(self.cfg.drain_s):
            self._drain()
            if time.monotonic() >= next_flush:
                self._flush()
                next_flush = time.monotonic() + self.cfg.flush_s

    def _flush(self) -> None:
        was = self.rec.degraded
        self.rec.flush()
        if self.rec.degraded and not was:
            self.log.error("recording degraded: %s; the service keeps running", self.rec.write_error)

    def step(self, t_ns: int) -> None:
        self._flush()  # once a second of stack time too (lockstep: the same points on every machine)

    def _wait_for_stop_clock(self, limit_s: float) -> bool:
        """Wait for the master's stop clock; give up after ``limit_s``, or sooner once the bus
        has been quiet for ``quiet_s`` (a dead master sends nothing more)."""
        end = time.monotonic() + limit_s
        while not self._saw_stop.wait(timeout=0.05):
            now = time.monotonic()
            if now >= end:
                return False
            if now - self._last_rx >= self.cfg.quiet_s:
                self.log.warning("no message for %.1f s and no stop clock: the clock master is gone", self.cfg.quiet_s)
                return False
        return True

    def on_stop(self) -> None:
        # A stop (SIGTERM from tandem up, or the stop clock) may come while messages are
        # still queued for us: keep recording until the master's stop clock has come
        # through this subscription, which is in order with everything before it.
        if self.rt.clock != "wall" and not self._wait_for_stop_clock(60.0):
            self.log.warning("stopped before the clock master's end of run: the recording may be cut short")
        time.sleep(0.2)
        self._closing.set()
        if self._drainer is not None:
            self._drainer.join()
        self._drain()  # what arrived since the drain thread's last pass
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None
        self.rec.close()
        self.log.info(
            "recorded %d messages on %d topics into %s", self.rec.count, len(self.rec.per_topic), self.rec.path
        )
        if self.rec.degraded:
            self.log.error(
                "the recording ends early: %s; %d messages dropped after it", self.rec.write_error, self.rec.dropped
            )
        if self.scenario is None:
            return
        try:
            sc = self.scenario
            summ = summarize(
                self.rec.path,
                sc.goal.pose,
                sc.goal.tolerance,
                obstacles=sc.obstacles_array(),
                room=sc.world.size if sc.world.walls else None,
            )
            summ["recorded_messages"] = self.rec.count
            summ["recorder"] = self.recording_status()
            summ["recorded_topics"] = {k.split("/", 2)[2]: n for k, n in sorted(self.rec.per_topic.items())}
            (self.run_dir / "summary.json").write_text(json.dumps(summ, indent=2))
            if self.cfg.plots and not self.rec.degraded:  # no figures onto a disk that refused the recording
                from .plot import plot_run

                plot_run(self.run_dir)
        except OSError as exc:  # a full disk refuses the summary and figures as well
            self.log.error("summary/plots not written: %s", exc)
        except Exception:
            self.log.exception("summary/plots failed (the recording is intact)")

    def recording_status(self) -> dict[str, Any]:
        """What was recorded, rejected (by reason) and dropped; why writing stopped, if it did."""
        return {
            "recorded": self.rec.count,
            "topics": len(self.rec.per_topic),
            "rejected": self.rec.bad,
            "rejected_by_reason": dict(sorted(self.rec.rejected.items())),
            "dropped": self.rec.dropped,
            "gaps": self.rec.gaps,  # messages never received, from the senders' seq (real time: the router's drops)
            "gaps_per_topic": dict(sorted(self.rec.gaps_per_topic.items())),
            "unflushed_at_error": self.rec.unflushed_at_error,  # of "recorded": at most these are not in the file
            "degraded": self.rec.degraded,
            "write_error": self.rec.write_error,
        }

    def health_detail(self) -> dict[str, Any]:
        return self.recording_status()

    def health_state(self) -> str:
        return "degraded" if self.rec.degraded else "ok"
