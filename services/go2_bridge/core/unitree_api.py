# cyclonedds annotates IDL members in its own type language (t.array[t.byte, 3], t.sequence[...]),
# which is not Python typing: mypy cannot check those annotations.
# mypy: disable-error-code="type-arg, valid-type, assignment"
"""The Unitree request/response DDS types ``unitree_api::msg::dds_::*`` (Go2 RPC services).

Written from their published field layout; used here for the ``motion_switcher`` service
(topics ``rt/api/motion_switcher/request`` / ``.../response``), which reports and releases
the robot's high-level (sport) mode. A request carries an identity (a unique id and the API
id); the reply repeats the identity, a status code (0 = ok) and JSON data.
"""

import json
from dataclasses import dataclass, field

import cyclonedds.idl.types as t
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.annotations import autoid, final

from shared_msgs.errors import TandemError

__all__ = [
    "RequestIdentity_",
    "RequestLease_",
    "RequestPolicy_",
    "RequestHeader_",
    "Request_",
    "ResponseStatus_",
    "ResponseHeader_",
    "Response_",
    "API_CHECK_MODE",
    "API_SELECT_MODE",
    "API_RELEASE_MODE",
    "SPORT_API_STAND_DOWN",
    "parse_check_mode",
    "MotionSwitcherError",
]

API_CHECK_MODE = 1001  # reply data: {"form": "...", "name": "<mode>"}; name "" = released
API_SELECT_MODE = 1002
API_RELEASE_MODE = 1003
SPORT_API_STAND_DOWN = 1005  # the sport service (rt/api/sport/*): lie down


@dataclass
@final
@autoid("sequential")
class RequestIdentity_(IdlStruct, typename="unitree_api.msg.dds_.RequestIdentity_"):
    id: t.int64 = 0
    api_id: t.int64 = 0


@dataclass
@final
@autoid("sequential")
class RequestLease_(IdlStruct, typename="unitree_api.msg.dds_.RequestLease_"):
    id: t.int64 = 0


@dataclass
@final
@autoid("sequential")
class RequestPolicy_(IdlStruct, typename="unitree_api.msg.dds_.RequestPolicy_"):
    priority: t.int32 = 0
    noreply: bool = False


@dataclass
@final
@autoid("sequential")
class RequestHeader_(IdlStruct, typename="unitree_api.msg.dds_.RequestHeader_"):
    identity: RequestIdentity_ = field(default_factory=RequestIdentity_)
    lease: RequestLease_ = field(default_factory=RequestLease_)
    policy: RequestPolicy_ = field(default_factory=RequestPolicy_)


@dataclass
@final
@autoid("sequential")
class Request_(IdlStruct, typename="unitree_api.msg.dds_.Request_"):
    header: RequestHeader_ = field(default_factory=RequestHeader_)
    parameter: str = ""
    binary: t.sequence[t.byte] = b""


@dataclass
@final
@autoid("sequential")
class ResponseStatus_(IdlStruct, typename="unitree_api.msg.dds_.ResponseStatus_"):
    code: t.int32 = 0


@dataclass
@final
@autoid("sequential")
class ResponseHeader_(IdlStruct, typename="unitree_api.msg.dds_.ResponseHeader_"):
    identity: RequestIdentity_ = field(default_factory=RequestIdentity_)
    status: ResponseStatus_ = field(default_factory=ResponseStatus_)


@dataclass
@final
@autoid("sequential")
class Response_(IdlStruct, typename="unitree_api.msg.dds_.Response_"):
    header: ResponseHeader_ = field(default_factory=ResponseHeader_)
    data: str = ""
    binary: t.sequence[t.byte] = b""


class MotionSwitcherError(TandemError, ValueError):
    """A motion_switcher reply that is not what the Go2 sends."""


def parse_check_mode(data: str) -> str:
    """The mode name of a CheckMode reply ("" = no high-level mode: low-level control allowed).

    Raises MotionSwitcherError (a ValueError) if the reply is not the expected JSON object with a string ``name``.
    """
    try:
        obj = json.loads(data)
    except json.JSONDecodeError as exc:
        raise MotionSwitcherError(f"motion_switcher CheckMode reply is not JSON: {data[:80]!r}") from exc
    if not isinstance(obj, dict) or not isinstance(obj.get("name"), str):
        raise MotionSwitcherError(
            f"motion_switcher CheckMode reply lacks a string 'name' (expected {{\"name\": ...}}): {data[:80]!r}"
        )
    name: str = obj["name"]
    return name
