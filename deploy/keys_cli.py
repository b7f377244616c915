"""``tandem keys``: make the stack's CA and certificates, show the router's access-control list.

tandem keys init [--dir DIR] [--host ADDR]...    a CA and one certificate per role
tandem keys add ROLE NAME [--dir DIR] [--host ADDR]...
tandem keys list [--dir DIR]                     the certificates the router would admit
tandem keys acl [--stack sim] [--profile robot] [--dir DIR] [--robot go2]
"""

from __future__ import annotations

import argparse
import json
import sys

from .acl import AclError, access_control, role_policy, role_table
from .keys import ROLES, KeyDir, KeysError, add_identity, default_key_dir, init_keys
from .stack import PROFILES, StackError, load_stack

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="tandem keys", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    dir_help = f"key directory (default $TANDEM_KEYS or {default_key_dir()})"
    host_help = "an address the robot's router is reached at (IP or DNS name; repeatable), for its certificate"
    i = sub.add_parser("init", help="a new CA and one certificate per role (" + ", ".join(ROLES) + ")")
    i.add_argument("--dir", default="", help=dir_help)
    i.add_argument("--host", action="append", default=[], help=host_help)
    i.add_argument("--force", action="store_true", help="replace an existing CA (its certificates stop working)")
    a = sub.add_parser("add", help="one more certificate")
    a.add_argument("role", choices=ROLES)
    a.add_argument("name", help="lower-case letters, digits, '-': the certificate is NAME.ROLE")
    a.add_argument("--dir", default="", help=dir_help)
    a.add_argument("--host", action="append", default=[], help=host_help + " (robot role only)")
    a.add_argument("--force", action="store_true", help="replace an existing certificate of that name")
    ls = sub.add_parser("list", help="the certificates in the key directory, by role")
    ls.add_argument("--dir", default="", help=dir_help)
    c = sub.add_parser("acl", help="print the router's access-control list for a stack (JSON), or its table")
    c.add_argument("--stack", default="sim")
    c.add_argument("--profile", default="robot", choices=PROFILES)
    c.add_argument("--dir", default="", help=dir_help)
    c.add_argument("--robot", default="go2")
    c.add_argument("--table", action="store_true", help="the role table (markdown) instead of the JSON")
    ns = p.parse_args(argv)
    path = ns.dir or str(default_key_dir())
    try:
        if ns.action == "init":
            made = init_keys(path, ns.host, force=ns.force)
            print(f"CA: {KeyDir(path).ca_cert} (its key {KeyDir(path).ca_key} never leaves this machine)")
            for ident in made:
                print(f"{ident.role:<12} {ident.common_name:<20} {ident.cert}")
            return 0
        if ns.action == "add":
            ident = add_identity(path, ns.role, ns.name, ns.host, force=ns.force)
            print(f"{ident.role:<12} {ident.common_name:<20} {ident.cert}")
            return 0
        if ns.action == "list":
            for role, cns in KeyDir(path).common_names().items():
                print(f"{role:<12} {', '.join(cns) or '-'}")
            return 0
        policy = role_policy(load_stack(ns.stack), ns.profile)
        if ns.table:
            print(role_table(policy))
        else:
            print(json.dumps(access_control(policy, KeyDir(path).common_names(), ns.robot), indent=2))
        return 0
    except (KeysError, AclError, StackError, OSError) as exc:
        print(f"tandem keys: error: {exc}", file=sys.stderr)
        return 2
