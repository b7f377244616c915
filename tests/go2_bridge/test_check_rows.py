"""The judgement rows of `tandem go2 check` and its verdict (the DDS part runs against Unitree's SDK robot)."""

from services.go2_bridge.check import CheckReport, Row, battery_row, temperature_row


def test_battery_and_temperature_thresholds():
    assert battery_row(87, 28.6).status == "OK"
    assert battery_row(19, 25.0).status == "WARN" and "20 %" in battery_row(19, 25.0).note
    temps = [30] * 12
    assert temperature_row(temps).status == "OK"
    temps[7] = 70
    r = temperature_row(temps)
    assert r.status == "WARN" and "motor 7" in r.value
    temps[2] = 90
    r = temperature_row(temps)
    assert r.status == "FAIL" and "max 90 C (motor 2)" == r.value


def test_verdict_fails_on_any_fail_and_names_it():
    rep = CheckReport(rows=[Row("samples", "10", "OK"), battery_row(10, 24.0)])
    assert rep.verdict().startswith("OK") and "battery" in rep.verdict() and not rep.failed
    rep.rows.append(temperature_row([95] + [30] * 11))
    assert rep.verdict().startswith("FAIL") and "motor temperatures" in rep.verdict()
    assert "motor temperatures" in rep.table()
