"""Runtime inputs take only their topic's message type: another valid message is rejected,
counted and never handed to the core."""

from __future__ import annotations

import shared_msgs as m
from services.runtime.io import LatestInput, QueueInput
from shared_msgs import topics


def _wrong() -> bytes:
    return m.encode(m.CmdVel(header=m.Header(stamp_ns=1, seq=0, source="planner"), v=0.4))


def _right(k: int) -> bytes:
    return m.encode(m.TeleopCommand(header=m.Header(stamp_ns=k, seq=k, source="teleop"), v=0.1, deadman=True))


def test_latest_input_rejects_a_valid_message_of_another_type():
    bad: list[tuple[str, str]] = []
    inp: LatestInput[m.TeleopCommand] = LatestInput(topics.TELEOP_COMMAND, lambda t, why: bad.append((t, why)))
    inp.on_payload(_wrong())
    assert inp.get() is None and inp.bad == 1 and inp.received == 0
    assert bad == [("teleop/command", "expected message 'TeleopCommand', got 'CmdVel'")]
    inp.on_payload(_right(2))
    inp.on_payload(_wrong())
    got = inp.get()
    assert isinstance(got, m.TeleopCommand) and got.header.seq == 2 and inp.bad == 2 and inp.received == 1


def test_queue_input_never_queues_a_message_of_another_type():
    bad: list[tuple[str, str]] = []
    inp: QueueInput[m.TeleopCommand] = QueueInput(topics.TELEOP_COMMAND, lambda t, why: bad.append((t, why)))
    for k in range(3):
        inp.on_payload(_right(k))
        inp.on_payload(_wrong())
    out = inp.drain()
    assert [x.header.seq for x in out] == [0, 1, 2] and all(isinstance(x, m.TeleopCommand) for x in out)
    assert inp.bad == 3 and len(bad) == 3 and {t for t, _ in bad} == {"teleop/command"}
