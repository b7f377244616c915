"""RunOutcome: a run's outcome from the truth, tick by tick."""

from __future__ import annotations

import math

from services.common.outcome import OUTCOME_KEYS, RunOutcome


def _feed(o: RunOutcome, rows: list[tuple]) -> None:
    for i, (x, y, d, c, w, fell) in enumerate(rows):
        o.add(0.002 * (i + 1), x, y, d, c, w, fell)


def test_reached_contacts_and_falls_are_counted_from_the_ticks():
    o = RunOutcome(goal=(2.0, 0.0, 0.0), tolerance=0.15)
    _feed(
        o,
        [
            (0.0, 0.0, 1.0, 0, 0, False),
            (1.0, 0.0, 0.3, 1, 0, False),  # contact episode 1
            (1.5, 0.0, 0.2, 2, 1, False),  # still episode 1; wall episode 1
            (1.7, 0.0, 0.5, 0, 0, False),
            (1.8, 0.0, 0.4, 1, 0, True),  # contact episode 2; fell
            (1.9, 0.0, 0.6, 0, 1, False),  # reached (0.1 m from the goal); wall episode 2
        ],
    )
    d = o.as_dict()
    assert set(d) == set(OUTCOME_KEYS)
    assert d["reached"] is True and math.isclose(d["time_to_goal_s"], 0.012)
    assert (d["collisions"], d["contact_ticks"]) == (2, 3)
    assert (d["wall_collisions"], d["wall_contact_ticks"]) == (2, 2)
    assert d["fell"] is True  # latched: a later upright tick does not undo it
    assert d["min_obstacle_distance_m"] == 0.2
    assert math.isclose(d["final_goal_distance_m"], 0.1)
    assert d["truth_samples"] == 6


def test_a_tick_not_later_than_the_last_is_ignored():
    o = RunOutcome(goal=(5.0, 0.0))
    assert o.add(0.002, 0.0, 0.0, 1.0, 1, 0, False)
    assert not o.add(0.002, 4.9, 0.0, 0.1, 1, 0, True)  # a duplicate of tick 1
    assert not o.add(0.001, 4.9, 0.0, 0.1, 1, 0, True)  # older
    d = o.as_dict()
    assert d["truth_samples"] == 1 and d["fell"] is False and d["reached"] is False and d["contact_ticks"] == 1


def test_no_sample_says_nothing_was_measured():
    d = RunOutcome(goal=(1.0, 1.0)).as_dict()
    assert d["truth_samples"] == 0 and d["reached"] is False
    assert d["fell"] is None and d["collisions"] is None


def test_footprint_contacts_and_clearances():
    o = RunOutcome(goal=(9.0, 0.0))
    for i, (fc, fw) in enumerate([(0.3, 0.5), (-0.01, 0.4), (0.2, -0.02), (-0.05, -0.01), (0.1, 0.2)]):
        o.add(0.002 * (i + 1), 0.0, 0.0, 1.0, 0, 0, False, fc, fw)
    d = o.as_dict()
    assert d["contacts"] == 3  # ticks with an overlap of the footprint with a cylinder or a wall
    assert d["min_clearance_m"] == -0.05 and d["min_wall_clearance_m"] == -0.02
    o = RunOutcome(goal=(9.0, 0.0))
    o.add(0.002, 0.0, 0.0, 1e6, 0, 0, False, 1e6, 1e6)  # nothing near: no figure
    assert o.as_dict()["min_clearance_m"] is None and o.as_dict()["contacts"] == 0
