"""The authenticated, authorised bus: a real router with the ACL generated from the stack file and
mutual TLS, real processes as the planner, a robot-side listener and intruders.

An intruder without a certificate, with another CA's certificate, with a certificate of our CA
that the router's key directory does not hold, or with a valid certificate of the wrong role
(monitor, operator, a workstation on the robot's keys) puts well-formed messages claiming a
legitimate source on the command keys; none arrives, while the planner's commands (workstation
role) do. Then the whole simulated stack over TLS, with intruders flooding it: the run is
untouched.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from deploy.acl import access_control, client_zenoh_config, role_policy, router_zenoh_config, write_config
from deploy.keys import KeyDir, add_identity
from deploy.stack import load_stack
from tests.conftest import REPO, env, free_port
from tests.integration.bus_agent import FORGED_SEQ, FORGED_VALUE

PY = sys.executable
COMMAND_KEYS = ["planner/cmd_vel", "clock", "clock/hz/10", "mission/stop", "go2/low_cmd"]


def keys_init(d: Path) -> KeyDir:
    out = subprocess.run(
        [PY, "-m", "deploy.cli", "keys", "init", "--dir", str(d)], cwd=REPO, env=env(), capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    return KeyDir(d)


def start_router(conf: Path) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [PY, "-m", "services.runtime.router", "--zenoh-config", str(conf)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        cwd=REPO,
        env=env(),
    )
    assert proc.stdout is not None
    t_end = time.monotonic() + 20
    while time.monotonic() < t_end:
        if "ROUTER READY" in proc.stdout.readline():
            return proc
    proc.kill()
    raise RuntimeError("router did not start")


def agent(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [PY, "-m", "tests.integration.bus_agent", *args],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        env=env(),
    )


def result(p: subprocess.Popen[str]) -> dict:
    out, err = p.communicate("stop\n", timeout=60)
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    assert lines, err[-2000:]
    return json.loads(lines[-1])


@pytest.fixture(scope="module")
def bus(tmp_path_factory):
    d = tmp_path_factory.mktemp("bus")
    keys = keys_init(d / "keys")
    rogue = keys_init(d / "rogue")  # another CA, with certificates of the same names
    port = free_port()
    ep = f"tls/127.0.0.1:{port}"
    acl = access_control(role_policy(load_stack("sim"), "robot"), keys.common_names(), "go2")
    router_conf = write_config(d / "router.json5", router_zenoh_config([ep], keys, acl, keys.usable("robot")))
    # signed by our CA after the router's ACL was made: authenticated, but in no subject
    stray = add_identity(keys.path, "workstation", "stray")
    cfg = {}
    for role in ("robot", "workstation", "operator", "monitor"):
        cfg[role] = write_config(d / f"{role}.json5", client_zenoh_config([ep], keys, keys.usable(role)))
    cfg["stray"] = write_config(d / "stray.json5", client_zenoh_config([ep], keys, stray))
    # another CA's workstation certificate, presented to our router (it trusts our CA for the server)
    rogue_ws = rogue.usable("workstation")
    conf = client_zenoh_config([ep], keys, rogue_ws)
    cfg["rogue_ca"] = write_config(d / "rogue_ca.json5", conf)
    nocert = client_zenoh_config([ep], None, None)
    nocert["transport"] = {"link": {"tls": {"root_ca_certificate": str(keys.ca_cert)}}}
    cfg["no_cert"] = write_config(d / "no_cert.json5", nocert)
    cfg["plain_tcp"] = write_config(d / "plain_tcp.json5", client_zenoh_config([f"tcp/127.0.0.1:{port}"], None, None))
    router = start_router(router_conf)
    yield {"dir": d, "keys": keys, "cfg": cfg, "ep": ep}
    router.terminate()
    router.wait(timeout=10)


INTRUDERS = {
    # who: (config, keys it forges)
    "no_cert": ("no_cert", COMMAND_KEYS),
    "plain_tcp": ("plain_tcp", COMMAND_KEYS),
    "rogue_ca": ("rogue_ca", COMMAND_KEYS),
    "stray_cert": ("stray", COMMAND_KEYS),
    "monitor": ("monitor", COMMAND_KEYS + ["teleop/command", "lockstep/done"]),
    "operator": ("operator", ["planner/cmd_vel", "clock", "clock/hz/10", "go2/low_cmd", "lockstep/done", "sim/truth"]),
    "workstation_on_robot_keys": ("workstation", ["clock", "clock/hz/10", "go2/low_cmd", "sim/truth"]),
}


def test_intruders_put_nothing_while_the_planners_commands_arrive(bus):
    cfg = bus["cfg"]
    listener = agent("listen", "--config", str(cfg["robot"]))
    assert listener.stdout is not None
    assert "LISTENING" in listener.stdout.readline()
    time.sleep(0.5)
    legit = agent(
        "put", "--config", str(cfg["workstation"]), "--who", "planner", "--keys", "planner/cmd_vel,mission/stop",
        "--seconds", "5", "--hz", "50",
    )  # fmt: skip
    # the operator's own key, to show its link is up and the ACL is selective, not closed
    operator_ok = agent(
        "put", "--config", str(cfg["operator"]), "--who", "operator_ok", "--keys", "teleop/command",
        "--seconds", "5", "--hz", "50",
    )  # fmt: skip
    intruders = {
        who: agent(
            "put",
            "--config",
            str(cfg[c]),
            "--who",
            who,
            "--keys",
            ",".join(keys),
            "--seconds",
            "5",
            "--hz",
            "100",
            "--forged",
        )  # fmt: skip
        for who, (c, keys) in INTRUDERS.items()
    }
    sent = {who: result(p) for who, p in intruders.items()}
    legit_r, op_r = result(legit), result(operator_ok)
    heard = result(listener)
    assert heard["opened"], heard
    counts = heard["counts"]
    forged = {k: c.get("forged", 0) for k, c in counts.items()}
    print("sent:", json.dumps(sent), "\nheard:", json.dumps(counts))
    # the unauthenticated cannot even open a session
    for who in ("no_cert", "plain_tcp", "rogue_ca"):
        assert not sent[who]["opened"], (who, sent[who])
    # the authenticated of the wrong role (or of no role) did connect and did send
    for who in ("stray_cert", "monitor", "operator", "workstation_on_robot_keys"):
        assert sent[who]["opened"] and sent[who]["sent"] > 100, (who, sent[who])
    assert sum(forged.values()) == 0, f"forged messages delivered: {forged}"
    assert legit_r["opened"] and legit_r["sent"] > 0
    assert counts.get("planner/cmd_vel", {}).get("legit", 0) > 50, counts
    assert counts.get("mission/stop", {}).get("legit", 0) > 50, counts
    assert op_r["opened"] and counts.get("teleop/command", {}).get("legit", 0) > 50, counts
    assert FORGED_SEQ > 10**9


def test_tandem_up_refuses_plain_tcp_beyond_loopback(tmp_path):
    out = subprocess.run(
        [PY, "-m", "deploy.cli", "up", "--profile", "robot", "--listen", f"tcp/0.0.0.0:{free_port()}",
         "--run-dir", str(tmp_path / "r"), "--quiet"],
        cwd=REPO, env=env(), capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 2
    assert "plain tcp beyond loopback" in out.stderr and "--insecure" in out.stderr and "tls/0.0.0.0" in out.stderr
    assert not (tmp_path / "r" / "logs" / "router.log").exists()  # refused before anything started


def test_workstation_refuses_plain_connect_beyond_loopback(tmp_path):
    out = subprocess.run(
        [PY, "-m", "deploy.cli", "up", "--profile", "workstation", "--connect", "tcp/192.0.2.7:7447",
         "--run-dir", str(tmp_path / "w"), "--quiet"],
        cwd=REPO, env=env(), capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 2 and "tcp/192.0.2.7:7447 is plain tcp beyond loopback" in out.stderr


def test_whole_stack_over_tls_with_intruders_flooding(bus, tmp_path):
    """``tandem up`` on tls/ (lockstep, kinematic): forged cmd_vel, clock stop and mission stop from the
    wrong roles and from no certificate change nothing; every service's messages still flow."""
    keys_dir = tmp_path / "keys"
    shutil.copytree(bus["keys"].path, keys_dir)
    for p in (keys_dir / "workstation").glob("stray.*"):
        p.unlink()
    ep = f"tls/127.0.0.1:{free_port()}"
    run_dir = tmp_path / "run"
    up = subprocess.Popen(
        [PY, "-m", "deploy.cli", "up", "--listen", ep, "--keys", str(keys_dir), "--kinematic", "--duration", "6",
         "--run-dir", str(run_dir), "--quiet", "--json"],
        cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    d = tmp_path / "cfg"
    k = KeyDir(keys_dir)
    intr = {
        "monitor": write_config(d / "m.json5", client_zenoh_config([ep], k, k.usable("monitor"))),
        "operator": write_config(d / "o.json5", client_zenoh_config([ep], k, k.usable("operator"))),
        "rogue_ca": write_config(
            d / "r.json5", client_zenoh_config([ep], k, KeyDir(bus["dir"] / "rogue").usable("workstation"))
        ),
    }
    flood = {
        "monitor": "planner/cmd_vel,clock/hz/10,clock/hz/50,clock,mission/stop,go2/low_cmd",
        "operator": "planner/cmd_vel,clock/hz/10,clock/hz/50,clock,go2/low_cmd",  # it may stop the mission
        "rogue_ca": "planner/cmd_vel,clock/hz/10,clock/hz/50,clock,mission/stop,go2/low_cmd",
    }
    procs = {
        who: agent(
            "put", "--config", str(c), "--who", who, "--keys", flood[who], "--seconds", "25", "--hz", "50", "--forged"
        )  # fmt: skip
        for who, c in intr.items()
    }
    out, err = up.communicate(timeout=240)
    sent = {who: result(p) for who, p in procs.items()}
    assert up.returncode == 0, err[-3000:]
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["failures"] == [] and all(c == 0 for c in summary["exit_codes"].values()), summary
    assert summary["stack_time_s"] >= 5.9, summary  # not stopped by a forged clock or mission stop
    assert "forged" not in json.dumps(summary.get("ended_by", {}))
    assert sent["monitor"]["opened"] and sent["monitor"]["sent"] > 0, sent
    assert sent["operator"]["opened"] and sent["operator"]["sent"] > 0, sent
    assert not sent["rogue_ca"]["opened"], sent
    from services.recorder.core.mcap_io import read_run

    n_legit = 0
    forged: dict[str, int] = {}
    for name, msg in read_run(run_dir / "run.mcap"):
        if getattr(getattr(msg, "header", None), "seq", 0) >= FORGED_SEQ:
            forged[name] = forged.get(name, 0) + 1
        elif name == "planner/cmd_vel":
            n_legit += 1
    print(f"recorded cmd_vel from the planner: {n_legit}, forged messages recorded: {forged}")
    assert forged == {}
    assert n_legit > 30  # 10 Hz for 6 s of stack time


def test_robot_and_workstation_profiles_over_tls(bus, tmp_path):
    """The LAN split (tests/integration/test_lan_split.py) on tls/: the robot's ``tandem up`` runs the
    router with mutual TLS and the ACL, the workstation's connects with its certificate; both sides hear
    each other, and a monitor certificate still cannot put on the workstation's key."""
    from tests.integration.test_lan_split import STACK, wait_running

    stack = STACK.replace('host = "robot"', 'host = "robot"\npublishes = ["toy/onboard"]').replace(
        'host = "workstation"', 'host = "workstation"\npublishes = ["toy/offboard"]'
    )
    (tmp_path / "split.toml").write_text(stack)
    keys_dir = tmp_path / "keys"
    shutil.copytree(bus["keys"].path, keys_dir)
    for p in (keys_dir / "workstation").glob("stray.*"):
        p.unlink()
    ep = f"tls/127.0.0.1:{free_port()}"

    def up(*a: str) -> subprocess.Popen[str]:
        return subprocess.Popen(
            [PY, "-m", "deploy.cli", "up", "--stack", str(tmp_path / "split.toml"), "--keys", str(keys_dir), *a],
            cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip

    robot = up("--profile", "robot", "--listen", ep, "--run-dir", str(tmp_path / "robot"))
    wait_running(tmp_path / "robot" / "logs" / "onboard.log")
    ws = up("--profile", "workstation", "--connect", ep, "--run-dir", str(tmp_path / "ws"))
    wait_running(tmp_path / "ws" / "logs" / "offboard.log")
    k = KeyDir(keys_dir)
    mon = agent(
        "put", "--config", str(write_config(tmp_path / "m.json5", client_zenoh_config([ep], k, k.usable("monitor")))),
        "--who", "monitor", "--keys", "toy/offboard", "--seconds", "6", "--hz", "50", "--forged",
    )  # fmt: skip
    time.sleep(5.0)
    for p in (ws, robot):
        p.send_signal(signal.SIGINT)
    out_r = robot.communicate(timeout=120)
    out_w = ws.communicate(timeout=120)
    sent = result(mon)
    assert robot.returncode == 0, out_r[1][-3000:]
    assert ws.returncode == 0, out_w[1][-3000:]
    assert "mutual TLS" in out_r[1] and "mutual TLS" in out_w[1]
    assert "router up" in out_r[1] and "router up" not in out_w[1]
    onboard = json.load(open(tmp_path / "robot" / "onboard.json"))["rows"]
    offboard = json.load(open(tmp_path / "ws" / "offboard.json"))["rows"]
    assert any(seen["offboard"] is not None for _, seen in onboard)
    assert any(seen["onboard"] is not None for _, seen in offboard)
    assert sent["opened"] and sent["sent"] > 0, sent
    assert not any(seen["offboard"] and seen["offboard"][2] == FORGED_VALUE for _, seen in onboard)
    assert json.loads((tmp_path / "robot" / "zenoh" / "router.json5").read_text())["access_control"]["enabled"]


def test_the_router_itself_refuses_plain_beyond_loopback_unless_insecure():
    ep = f"tcp/0.0.0.0:{free_port()}"
    out = subprocess.run(
        [PY, "-m", "services.runtime.router", "--listen", ep],
        cwd=REPO, env=env(), capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 2 and f"refusing to listen on {ep}" in out.stderr and "--insecure" in out.stderr
    proc = subprocess.Popen(
        [PY, "-m", "services.runtime.router", "--listen", ep, "--insecure"],
        cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    try:
        assert proc.stdout is not None and "ROUTER READY" in proc.stdout.readline()
    finally:  # cleanup (how fast a router stops under load is not what this test is about)
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
