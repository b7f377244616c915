"""Every service runs alone with --help; tandem's subcommands explain themselves; bad input is named."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.conftest import REPO, env

SERVICES = [
    "sim_bridge",
    "perception",
    "planner",
    "srb_mpc",
    "wbc",
    "teleop",
    "recorder",
    "go2_bridge",
    "runtime.router",
]


@pytest.mark.parametrize("svc", SERVICES)
def test_service_help(svc):
    r = subprocess.run(
        [sys.executable, "-m", f"services.{svc}", "--help"],
        cwd=REPO,
        env=env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "usage:" in r.stdout


def _tandem(*args, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "deploy.cli", *args],
        cwd=REPO,
        env=env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_tandem_help_and_dispatch():
    assert "tandem up" in _tandem("--help").stdout
    r = _tandem("bench", "nosuch")
    assert r.returncode == 2 and "unknown part 'nosuch'" in r.stderr
    r = _tandem("up", "--scenario", "does_not_exist")
    assert r.returncode == 2 and "not found" in r.stderr and "lab_gA" in r.stderr


def test_tandem_go2_check_explains_itself():
    r = _tandem("go2")
    assert r.returncode == 2 and "tandem go2 check" in r.stderr
    r = _tandem("go2", "check", "--help")
    assert r.returncode == 0 and "--interface" in r.stdout and "read-only" in r.stdout


def test_bad_scenario_is_rejected_with_the_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        "[world]\nobstacles = [[1.0, 1.0, -0.1]]\n[robot]\nstart = [0.5, 0.5, 0]\n[goal]\npose = [2, 2, 0]\n"
    )
    r = _tandem("scenario", "check", str(bad))
    assert r.returncode == 2 and "world.obstacles[0]: radius -0.1 is out of range [0.01, 5] m" in r.stderr


def test_bad_service_flag_is_rejected_cleanly():
    r = subprocess.run(
        [sys.executable, "-m", "services.teleop", "--operator", "drunk"],
        cwd=REPO,
        env=env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "operator: 'drunk' is not one of" in r.stderr and "Traceback" not in r.stderr
