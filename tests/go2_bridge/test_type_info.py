"""The XTypes type information of the bridge's 15 DDS types equals Unitree's under cyclonedds 0.10.2.

DDS discovery carries each type's TypeInformation (hashes of its minimal and complete type
objects); a reader and a writer whose type information differs do not exchange samples, and
Unitree's cyclonedds 0.10.2 failed on ours (``invalid type object``) while ``uint8`` members
were announced as 8-bit integers rather than octets. The fixture was recorded from Unitree's
own definitions (``unitree_sdk2py.idl``) under cyclonedds 0.10.2 by
``tests/go2_bridge/unitree_sdk/record_type_info.py``; this test runs under the project's
cyclonedds, so an upgrade that changes what we announce fails here, not on the robot.
"""

import json
from dataclasses import dataclass
from pathlib import Path

import cyclonedds.idl.types as t
import pytest
from cyclonedds.idl import IdlStruct
from cyclonedds.idl._support import Endianness
from cyclonedds.idl.annotations import autoid, final

from services.go2_bridge.core import unitree_api, unitree_idl

FIXTURE = Path(__file__).parent / "fixtures" / "unitree_type_info.json"
DOC = json.loads(FIXTURE.read_text())
PROJECT_TYPES = {
    c.__idl_typename__.replace(".", "::"): c
    for m, names in ((unitree_idl, unitree_idl.__all__), (unitree_api, unitree_api.__all__))
    for c in (getattr(m, n) for n in names)
    if isinstance(c, type) and hasattr(c, "__idl_typename__")
}


@dataclass
@final
@autoid("sequential")
class BmsCmdUint8(IdlStruct, typename="unitree_go.msg.dds_.BmsCmd_"):
    """BmsCmd_ with its octets declared ``uint8``: what cyclonedds 11 announces as 8-bit integers."""

    off: t.uint8 = 0
    reserve: t.array[t.uint8, 3] = b"\x00\x00\x00"


def _ser(obj) -> str:
    return obj.serialize(endianness=Endianness.Little, use_version_2=True)[4:].hex()


def _info(cls) -> dict[str, str]:
    info = cls.__idl__.get_type_info()
    return {
        "minimal_hash": bytes(info.minimal.typeid_with_size.type_id.value).hex(),
        "complete_hash": bytes(info.complete.typeid_with_size.type_id.value).hex(),
        "type_information": _ser(info),
        "type_mapping": _ser(cls.__idl__.get_type_mapping()),
    }


def test_fixture_is_unitrees_under_cyclonedds_0_10_2():
    assert DOC["recorded_with"]["unitree-sdk2"] == "1.0.1"
    assert DOC["recorded_with"]["cyclonedds"] == "0.10.2"
    assert len(DOC["types"]) == 15
    assert set(PROJECT_TYPES) == set(DOC["types"]), "the bridge's types and the recorded ones differ in name"


@pytest.mark.parametrize("name", sorted(DOC["types"]))
def test_type_information_matches(name):
    ours, theirs = _info(PROJECT_TYPES[name]), DOC["types"][name]
    assert ours["minimal_hash"] == theirs["minimal_hash"], f"{name}: minimal type hash differs"
    assert ours["complete_hash"] == theirs["complete_hash"], f"{name}: complete type hash differs"
    assert ours["type_information"] == theirs["type_information"]
    assert ours["type_mapping"] == theirs["type_mapping"]


def test_uint8_members_would_not_match():
    """Positive control: BmsCmd_ with its octets declared uint8 (as before) announces other hashes."""
    ours, theirs = _info(BmsCmdUint8), DOC["types"]["unitree_go::msg::dds_::BmsCmd_"]
    assert ours["minimal_hash"] != theirs["minimal_hash"]
    assert ours["complete_hash"] != theirs["complete_hash"]
