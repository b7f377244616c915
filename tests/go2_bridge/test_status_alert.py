"""`tandem status` shows a service's alert (the bridge's CRC refusal) next to its row."""

import json

from deploy.launcher import HealthBoard
from shared_msgs.codec import Header
from shared_msgs.system import Health


def _health(detail: dict) -> Health:
    return Health(header=Header(stamp_ns=1, source="go2_bridge"), service="go2_bridge", detail_json=json.dumps(detail))


def test_alert_in_status_row():
    board = HealthBoard()
    board.latest["go2_bridge"] = _health({"alert": "rt/lowstate CRC failing (12 in a row, 12 total): not arming"})
    (row,) = board.rows()
    assert row.startswith("go2_bridge") and row.endswith(
        "! rt/lowstate CRC failing (12 in a row, 12 total): not arming"
    )
    board.latest["go2_bridge"] = _health({"alert": "", "mode": "damping"})
    assert "!" not in board.rows()[0]
    board.latest["go2_bridge"] = Health(header=Header(stamp_ns=1), service="go2_bridge", detail_json="not json")
    assert "!" not in board.rows()[0]
