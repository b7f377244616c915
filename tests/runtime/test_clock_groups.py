"""The master's per-rate clocks without Zenoh: release ticks only, and everything delivered since."""

from __future__ import annotations

from services.runtime import Schedule
from services.runtime.clock_groups import ClockGroups, RateGroup, clock_message

P = 2_000_000


def test_a_group_starts_at_its_first_release_from_the_join():
    g = RateGroup.starting_at(Schedule.make(10, P), 7)
    assert (g.n, g.next_tick) == (1, 50)
    assert RateGroup.starting_at(Schedule.make(10, P), 0).next_tick == 0


def test_a_rate_is_added_once():
    groups = ClockGroups()
    t = groups.add(Schedule.make(10, P), 0)
    assert t is not None and t.name == "clock/hz/10"
    assert groups.add(Schedule.make(10.0, P), 5) is None
    t3 = groups.add(Schedule.make(200 / 3, P), 0)
    assert t3 is not None and t3.name == "clock/hz/200_3"
    assert list(groups.groups) == ["clock/hz/10", "clock/hz/200_3"]


def test_the_masters_own_rate_has_no_group_its_followers_listen_to_clock():
    """A 500 Hz follower would get, on clock/hz/500, the ticks and deliveries clock already carries."""
    groups = ClockGroups()
    assert groups.add(Schedule.make(500, P), 0) is None
    assert groups.groups == {}
    assert groups.on_tick(0, ["a"], stop=False) == []


def test_clocks_at_release_ticks_with_what_was_delivered_since():
    groups = ClockGroups()
    groups.add(Schedule.make(10, P), 0)
    ten: list[tuple[int, dict[str, int]]] = []
    for k in range(120):
        delivered = ["b"] if k % 9 == 0 and k > 0 else []
        if k == 50:
            delivered.append("c")
        for c in groups.on_tick(k, delivered, stop=False):
            assert c.topic == "clock/hz/10"
            ten.append((k, dict(zip(c.delivered, c.delivered_ticks.tolist(), strict=True))))
    assert [k for k, _ in ten] == [0, 50, 100]
    assert ten[0][1] == {}
    assert ten[1][1] == {"b": 45, "c": 50}  # b delivered at 9..45: the newest deadline only
    assert ten[2][1] == {"b": 99}


def test_stop_flushes_every_group():
    groups = ClockGroups()
    groups.add(Schedule.make(10, P), 0)
    groups.on_tick(0, [], stop=False)
    out = groups.on_tick(3, ["a"], stop=True)
    assert [(c.topic, c.delivered) for c in out] == [("clock/hz/10", ["a"])]


def test_clock_message_is_stamped_with_its_stack_time():
    import numpy as np

    import shared_msgs

    c = clock_message(7, P, True, ["a"], np.array([7], dtype=np.int64), False, "m")
    assert c.header.stamp_ns == 7 * P and c.header.source == "m" and c.tick == 7
    assert shared_msgs.decode(shared_msgs.encode(c), shared_msgs.Clock).delivered == ["a"]
