"""Record the XTypes type information of Unitree's own message definitions (run in the SDK venv).

    $(python -m tests.go2_bridge.unitree_sdk.sdk_venv) tests/go2_bridge/unitree_sdk/record_type_info.py \\
        > tests/go2_bridge/fixtures/unitree_type_info.json

For each of the 15 types the bridge shares with the Go2 (``unitree_go::msg::dds_::*`` of
``rt/lowcmd`` / ``rt/lowstate``, ``unitree_api::msg::dds_::*`` of the RPC services) it writes
what cyclonedds of this interpreter announces in discovery: the serialised ``TypeInformation``
(the minimal and complete type identifiers, i.e. hashes, with their dependencies) and the
serialised ``TypeMapping`` (the type objects the hashes are taken over, for diagnosis).
tests/go2_bridge/test_type_info.py compares the project's types against this file.
"""

from __future__ import annotations

import json
import platform
import sys
from importlib.metadata import version

from _sdk import load_sdk

TYPES = {
    "unitree_go.msg.dds_": ["MotorCmd_", "MotorState_", "IMUState_", "BmsCmd_", "BmsState_", "LowCmd_", "LowState_"],
    "unitree_api.msg.dds_": [
        "RequestIdentity_",
        "RequestLease_",
        "RequestPolicy_",
        "RequestHeader_",
        "Request_",
        "ResponseStatus_",
        "ResponseHeader_",
        "Response_",
    ],
}


def _ser(obj) -> str:
    from cyclonedds.idl._support import Endianness

    return obj.serialize(endianness=Endianness.Little, use_version_2=True)[4:].hex()


def main() -> int:
    load_sdk()
    import importlib

    out = {}
    for module, names in TYPES.items():
        mod = importlib.import_module("unitree_sdk2py.idl." + module)
        for name in names:
            cls = getattr(mod, name)
            info = cls.__idl__.get_type_info()
            out[cls.__idl_typename__.replace(".", "::")] = {
                "minimal_hash": bytes(info.minimal.typeid_with_size.type_id.value).hex(),
                "complete_hash": bytes(info.complete.typeid_with_size.type_id.value).hex(),
                "type_information": _ser(info),
                "type_mapping": _ser(cls.__idl__.get_type_mapping()),
            }
    doc = {
        "recorded_with": {
            "unitree-sdk2": version("unitree-sdk2"),
            "cyclonedds": version("cyclonedds"),
            "python": platform.python_version(),
        },
        "recorded_by": "tests/go2_bridge/unitree_sdk/record_type_info.py",
        "types": out,
    }
    json.dump(doc, sys.stdout, indent=1, sort_keys=False)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
