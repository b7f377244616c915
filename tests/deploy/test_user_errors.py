"""A user's mistake is named at once with what to do, exits non-zero, and shows no traceback."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from tests.conftest import REPO, env, free_port


def _tandem(*args: str, extra_env: dict[str, str | None] | None = None, timeout: float = 60) -> tuple[int, str, float]:
    e = env()
    for k, v in (extra_env or {}).items():
        if v is None:
            e.pop(k, None)
        else:
            e[k] = v
    t0 = time.monotonic()
    r = subprocess.run(
        [sys.executable, "-m", "deploy.cli", *args],
        cwd=REPO,
        env=e,
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )
    return r.returncode, r.stderr + r.stdout, time.monotonic() - t0


def _check(code: int, out: str, *words: str) -> None:
    assert code != 0, out
    assert "Traceback" not in out, out
    for w in words:
        assert w in out, out


def test_status_without_a_stack():
    code, out, _ = _tandem("status", "--connect", f"tcp/127.0.0.1:{free_port()}", "--seconds", "0.5")
    _check(code, out, "no stack reachable", "tandem up", "--connect")


def test_status_with_a_missing_zenoh_config(tmp_path):
    code, out, _ = _tandem("status", "--zenoh-config", str(tmp_path / "none.json5"))
    _check(code, out, "none.json5", "No such file")


def test_eval_with_an_unknown_scenario():
    code, out, _ = _tandem("eval", "planner", "--scenario", "no_such_lab")
    _check(code, out, "tandem eval planner: error", "no_such_lab", "not found", "lab_gA")


def test_viewer_without_a_display(tmp_path):
    code, out, _ = _tandem(
        "up", "--viewer", "--run-dir", str(tmp_path), extra_env={"DISPLAY": None, "WAYLAND_DISPLAY": None}
    )
    _check(code, out, "--viewer needs a display", "xvfb-run")
    assert not (tmp_path / "logs").exists()  # refused before anything started


def test_missing_joystick_is_said_at_once(tmp_path):
    dev = tmp_path / "js7"
    code, out, took = _tandem("up", "--operator", "joystick", "--device", str(dev), "--run-dir", str(tmp_path))
    _check(code, out, f"no joystick at {dev}", "--device", "--operator keyboard")
    assert not (tmp_path / "logs").exists() and not list(tmp_path.glob("*.png"))


def test_a_joystick_map_that_is_missing_or_bad(tmp_path):
    code, out, _ = _tandem("up", "--operator", "joystick", "--joystick-map", str(tmp_path / "pad.toml"))
    _check(code, out, "pad.toml: no such file", "services/teleop/joysticks")
    bad = tmp_path / "bad.toml"
    bad.write_text("axis_v = 1\nbutton_deadmann = 4\n")
    code, out, _ = _tandem("up", "--operator", "joystick", "--joystick-map", str(bad))
    _check(code, out, "unknown key 'button_deadmann'")


def test_keyboard_without_a_terminal(tmp_path):
    code, out, _ = _tandem("up", "--operator", "keyboard", "--run-dir", str(tmp_path))
    _check(code, out, "--operator keyboard reads the keys from a terminal")


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (("up", "--scenario", "/no/such/lab.toml"), ("lab.toml", "not found")),
        (("up", "--stack", "/no/such/stack.toml"), ("stack.toml",)),
        (("plot", "/no/such/run"), ("no recording",)),
        (("scenario", "check", "/no/such/lab.toml"), ("not found",)),
    ],
)
def test_missing_file_arguments(args, words):
    code, out, _ = _tandem(*args)
    _check(code, out, *words)


def test_an_invalid_scenario_file(tmp_path):
    f = tmp_path / "lab.toml"
    f.write_text("this is [not toml")
    code, out, _ = _tandem("eval", "planner", "--scenario", str(f))
    _check(code, out, "lab.toml")


def test_lockstep_and_realtime_together():
    code, out, _ = _tandem("up", "--lockstep", "--realtime")
    _check(code, out, "contradict")


def test_the_human_operators_imply_wall_clock_pacing(tmp_path):
    """The implied pacing is said in one line, before the checks (the run itself is refused here:
    /dev/null is no joystick, and stdin is no terminal for the keyboard)."""
    code, out, _ = _tandem("up", "--operator", "joystick", "--device", "/dev/null", "--run-dir", str(tmp_path))
    _check(code, out, "--operator joystick: paced by the wall clock", "/dev/null is not a joystick")
    code, out, _ = _tandem("up", "--operator", "keyboard", "--run-dir", str(tmp_path))
    _check(code, out, "--operator keyboard: paced by the wall clock", "--lockstep keeps lockstep")
    code, out, _ = _tandem("up", "--operator", "keyboard", "--lockstep", "--run-dir", str(tmp_path))
    _check(code, out, "with --lockstep: the stack runs at the simulation's pace")
    assert not (tmp_path / "logs").exists()
