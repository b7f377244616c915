"""The keys and the access-control list, without a router: what each role may put, what is refused."""

from __future__ import annotations

import re
import shutil
import stat
from pathlib import Path

import pytest

from deploy.acl import (
    AclError,
    access_control,
    declared_publishes,
    insecure_reason,
    may_put,
    role_policy,
    role_table,
)
from deploy.bus import BusError, BusOptions, local_endpoint, plan_bus
from deploy.keys import KeyDir, KeysError, add_identity, init_keys
from deploy.stack import load_stack

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def keys(tmp_path_factory) -> KeyDir:
    d = tmp_path_factory.mktemp("k") / "keys"
    init_keys(d, ["192.0.2.10", "go2.local"])
    return KeyDir(d)


def test_init_makes_a_ca_and_one_private_certificate_per_role(keys):
    assert keys.common_names() == {
        "robot": ["main.robot"],
        "workstation": ["main.workstation"],
        "operator": ["main.operator"],
        "monitor": ["main.monitor"],
    }
    for role in ("robot", "workstation", "operator", "monitor"):
        ident = keys.usable(role)
        assert stat.S_IMODE(ident.key.stat().st_mode) == 0o600
    assert stat.S_IMODE(keys.ca_key.stat().st_mode) == 0o600
    with pytest.raises(KeysError, match="exists"):
        init_keys(keys.path)  # a second CA would orphan every certificate


def test_the_robot_certificate_names_the_routers_hosts(keys):
    from cryptography import x509

    cert = x509.load_pem_x509_certificate(keys.usable("robot").cert.read_bytes())
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    names = {str(n.value) for n in san}
    assert {"localhost", "127.0.0.1", "::1", "192.0.2.10", "go2.local"} <= names


def test_add_checks_role_and_name_and_refuses_to_replace(keys):
    ident = add_identity(keys.path, "operator", "pendant-2")
    assert ident.common_name == "pendant-2.operator" and keys.usable("operator", "pendant-2") == ident
    with pytest.raises(KeysError, match="exists"):
        add_identity(keys.path, "operator", "pendant-2")
    with pytest.raises(KeysError, match="role 'admin'"):
        add_identity(keys.path, "admin", "x")
    with pytest.raises(KeysError, match="name 'Bad Name'"):
        add_identity(keys.path, "monitor", "Bad Name")
    with pytest.raises(KeysError, match="--host is for robot"):
        add_identity(keys.path, "monitor", "m2", ["10.0.0.1"])
    (ident.cert).unlink()
    ident.key.unlink()


def test_a_certificate_of_another_ca_is_refused(keys, tmp_path):
    other = init_keys(tmp_path / "other")
    mixed = tmp_path / "mixed"
    shutil.copytree(keys.path, mixed)
    shutil.copy(other[1].cert, mixed / "workstation" / "main.pem")
    with pytest.raises(KeysError, match="not signed by the CA"):
        KeyDir(mixed).usable("workstation")
    with pytest.raises(KeysError, match="not signed by the CA"):
        KeyDir(mixed).common_names()  # the router would not list it either
    shutil.copy(keys.path / "monitor" / "main.pem", mixed / "operator" / "main.pem")
    shutil.copy(keys.path / "workstation" / "main.pem", mixed / "workstation" / "main.pem")
    with pytest.raises(KeysError, match="a monitor certificate in the operator directory"):
        KeyDir(mixed).common_names()


def test_role_rights_of_the_sim_stack_in_the_lan_split():
    pol = role_policy(load_stack("sim"), "robot")
    ws = ["planner/cmd_vel", "planner/status", "teleop/command", "mission/stop", "mission/goal", "health/planner"]
    robot_only = ["clock", "clock/hz/10", "lockstep/done", "lockstep/join", "go2/low_cmd", "go2/low_state", "sim/truth"]
    for k in ws:
        assert may_put(pol, "workstation", k), k
    for k in robot_only + ["perception/obstacles", "loco/plan", "health/wbc"]:
        assert may_put(pol, "robot", k), k
        assert not may_put(pol, "workstation", k), k
        assert not may_put(pol, "operator", k), k
    assert may_put(pol, "operator", "teleop/command") and may_put(pol, "operator", "mission/stop")
    assert not may_put(pol, "operator", "planner/cmd_vel") and not may_put(pol, "operator", "mission/goal")
    assert pol.put["monitor"] == () and pol.tokens["monitor"] == ()
    assert not may_put(pol, "robot", "planner/cmd_vel")  # nothing on the robot publishes it
    # the viewer (tandem up --foxglove) is a workstation service too: the ACL covers every service of the stack
    assert pol.tokens["workstation"] == ("alive/planner", "alive/ros2_bridge", "alive/teleop", "alive/viewer")
    assert may_put(pol, "workstation", "health/viewer") and not may_put(pol, "workstation", "perception/odometry")


def test_on_one_machine_the_workstation_services_follow_the_lockstep_barrier():
    pol = role_policy(load_stack("sim"), "sim")
    assert may_put(pol, "workstation", "lockstep/done") and may_put(pol, "workstation", "lockstep/join")
    assert not may_put(pol, "workstation", "clock") and not may_put(pol, "workstation", "go2/low_cmd")


def test_the_rights_are_derived_from_the_services_code():
    assert declared_publishes("services.planner") == (("planner/cmd_vel", "planner/status"), [])
    assert declared_publishes("services.wbc") == (("go2/low_cmd",), [])
    assert declared_publishes("services.teleop") == (("mission/stop", "teleop/command"), [])
    keys, unresolved = declared_publishes("services.runtime.toy")
    assert keys == () and unresolved and "toy_topic" in unresolved[0]


def _stack(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text('name = "s"\n' + body)
    return p


def test_a_workstation_service_publishing_robot_keys_is_refused(tmp_path):
    st = load_stack(_stack(tmp_path, '[[service]]\nname = "wbc"\nmodule = "services.wbc"\nhost = "workstation"\n'))
    with pytest.raises(AclError, match=r"service wbc \(host workstation\) publishes go2/low_cmd"):
        role_policy(st, "robot")
    st = load_stack(
        _stack(
            tmp_path,
            '[[service]]\nname = "x"\nmodule = "services.runtime.toy"\nhost = "workstation"\n'
            'publishes = ["sim/truth"]\n',
        )
    )
    with pytest.raises(AclError, match="publishes sim/truth"):
        role_policy(st, "robot")


def test_a_service_whose_keys_cannot_be_derived_must_list_them(tmp_path):
    body = '[[service]]\nname = "a"\nmodule = "services.runtime.toy"\n'
    with pytest.raises(AclError, match=r"service a: cannot derive .* publishes = \[\.\.\.\]"):
        role_policy(load_stack(_stack(tmp_path, body)))
    pol = role_policy(load_stack(_stack(tmp_path, body + 'publishes = ["toy/a"]\n')))
    assert may_put(pol, "robot", "toy/a") and not may_put(pol, "robot", "toy/b")


def test_the_acl_denies_by_default_and_names_every_certificate(keys):
    acl = access_control(role_policy(load_stack("sim"), "robot"), keys.common_names(), "go2")
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    subjects = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    assert subjects == {r: [f"main.{r}"] for r in ("robot", "workstation", "operator", "monitor")}
    rules = {r["id"]: r for r in acl["rules"]}
    assert "monitor_put" not in rules
    assert "tandem/go2/planner/cmd_vel" in rules["workstation_put"]["key_exprs"]
    assert all(k.startswith("tandem/go2/") for r in acl["rules"] for k in r["key_exprs"])
    with pytest.raises(AclError, match="no certificate"):
        access_control(role_policy(load_stack("sim"), "robot"), {}, "go2")


@pytest.mark.parametrize(
    "ep, refused",
    [
        ("tcp/0.0.0.0:7447", True),
        ("tcp/192.168.123.18:7447", True),
        ("udp/0.0.0.0:7447", True),
        ("tcp/[::]:7447", True),
        ("tcp/127.0.0.1:7447", False),
        ("tcp/127.0.0.5:7447", False),
        ("tcp/localhost:7447", False),
        ("tcp/[::1]:7447", False),
        ("tls/0.0.0.0:7447", False),
        ("tls/192.168.123.18:7447", False),
        ("unixsock-stream//tmp/z.sock", False),
    ],
)
def test_plain_endpoints_beyond_loopback_need_insecure(ep, refused):
    why = insecure_reason(ep)
    assert bool(why) == refused, why
    if refused:
        assert ep in why and "--insecure" in why


def test_local_services_reach_a_router_on_all_interfaces_by_loopback():
    assert local_endpoint("tls/0.0.0.0:7447") == "tls/127.0.0.1:7447"
    assert local_endpoint("tls/[::]:7447") == "tls/127.0.0.1:7447"
    assert local_endpoint("tls/192.0.2.10:7447") == "tls/192.0.2.10:7447"


def test_plan_bus_writes_tls_configs_and_refuses_what_it_must(keys, tmp_path):
    st = load_stack("sim")
    opts = BusOptions(keys_dir=str(keys.path))
    plan = plan_bus(st, "robot", "tls/0.0.0.0:7447", "", "go2", tmp_path / "z", opts, ["robot"])
    assert plan.secure and plan.router_args[0] == "--zenoh-config" and plan.endpoint == "tls/127.0.0.1:7447"
    assert plan.args_for("robot")[0] == "--zenoh-config" and plan.monitor_file
    assert (tmp_path / "z" / "router.json5").is_file() and (tmp_path / "z" / "robot.json5").is_file()
    plain = plan_bus(st, "sim", "tcp/127.0.0.1:7447", "", "go2", tmp_path / "p", BusOptions(), ["robot"])
    assert not plain.secure and plain.args_for("robot") == ["--connect", "tcp/127.0.0.1:7447"]
    with pytest.raises(BusError, match="plain tcp beyond loopback"):
        plan_bus(st, "robot", "tcp/0.0.0.0:7447", "", "go2", tmp_path / "q", BusOptions(), ["robot"])
    ok = plan_bus(st, "robot", "tcp/0.0.0.0:7447", "", "go2", tmp_path / "q", BusOptions(insecure=True), ["robot"])
    assert ok.warnings and not ok.secure
    with pytest.raises(BusError, match="not found"):
        plan_bus(
            st,
            "robot",
            "tls/0.0.0.0:7447",
            "",
            "go2",
            tmp_path / "r",
            BusOptions(keys_dir=str(tmp_path / "none")),
            ["robot"],
        )
    with pytest.raises(BusError, match="peer"):
        plan_bus(st, "workstation", "", "tls/192.0.2.10:7447", "go2", tmp_path / "s", opts, ["workstation"], "peer")


def test_docs_security_holds_the_generated_role_table():
    doc = (REPO / "docs" / "security.md").read_text()
    for profile in ("robot", "sim"):
        table = role_table(role_policy(load_stack("sim"), profile))
        assert table in doc, f"docs/security.md: the role table of the sim stack ({profile}) is out of date:\n{table}"
    assert re.search(r"tandem keys init", doc)


def test_user_zenoh_configs_are_passed_through_and_their_endpoints_checked(tmp_path):
    import json

    st = load_stack("sim")
    plain = tmp_path / "plain.json5"
    plain.write_text(json.dumps({"mode": "client", "connect": {"endpoints": ["tcp/192.0.2.7:7447"]}}))
    with pytest.raises(BusError, match="--zenoh-config: tcp/192.0.2.7:7447 is plain tcp beyond loopback"):
        plan_bus(
            st,
            "workstation",
            "",
            "tls/192.0.2.7:7447",
            "go2",
            tmp_path / "a",
            BusOptions(zenoh_config=str(plain)),
            ["workstation"],
        )
    tls = tmp_path / "tls.json5"
    tls.write_text(json.dumps({"mode": "client", "connect": {"endpoints": ["tls/192.0.2.7:7447"]}}))
    plan = plan_bus(
        st,
        "workstation",
        "",
        "tls/192.0.2.7:7447",
        "go2",
        tmp_path / "b",
        BusOptions(zenoh_config=str(tls)),
        ["workstation"],
    )
    assert plan.args_for("workstation") == ["--zenoh-config", str(tls)] and plan.monitor_file == str(tls)
    router = tmp_path / "router.json5"
    router.write_text(json.dumps({"mode": "router", "listen": {"endpoints": ["tcp/0.0.0.0:7447"]}}))
    with pytest.raises(BusError, match="router: tcp/0.0.0.0:7447 is plain"):
        plan_bus(
            st,
            "robot",
            "tcp/127.0.0.1:7447",
            "",
            "go2",
            tmp_path / "c",
            BusOptions(router_zenoh_config=str(router)),
            ["robot"],
        )
    ok = plan_bus(
        st,
        "robot",
        "tcp/127.0.0.1:7447",
        "",
        "go2",
        tmp_path / "d",
        BusOptions(insecure=True, router_zenoh_config=str(router)),
        ["robot"],
    )
    assert ok.router_args == ["--zenoh-config", str(router)] and ok.warnings
