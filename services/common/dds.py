"""The CycloneDDS participant settings shared by the Go2 bridge and the ROS 2 bridge: the
domain, the network interface, loopback-only discovery for tests, and unicast peers."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["DdsConfig", "cyclonedds_xml"]


@dataclass(frozen=True)
class DdsConfig:
    domain_id: int = 0  # DDS domain (the Go2 uses 0; ROS 2: ROS_DOMAIN_ID)
    interface: str = ""  # NIC, e.g. "eth0" / "enp3s0"; "" = Cyclone's choice
    loopback: bool = False  # True: 127.0.0.1 only, unicast discovery (tests, fake robot)
    peers: tuple[str, ...] = ()  # extra unicast discovery peers (IP addresses)

    def __post_init__(self) -> None:
        if not 0 <= self.domain_id <= 232:
            raise ValueError(f"DDS domain id must be in 0..232, got {self.domain_id}")


def cyclonedds_xml(cfg: DdsConfig) -> str:
    """The CycloneDDS XML configuration for ``cfg`` (what CYCLONEDDS_URI would hold)."""
    if cfg.loopback:
        peers: tuple[str, ...] = ("127.0.0.1", *cfg.peers)
        general = (
            '<Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces><AllowMulticast>false</AllowMulticast>'
        )
    else:
        peers = cfg.peers
        general = f'<Interfaces><NetworkInterface name="{cfg.interface}"/></Interfaces>' if cfg.interface else ""
    disc = ""
    if peers:
        disc = (
            "<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>60</MaxAutoParticipantIndex>"
            "<Peers>" + "".join(f'<Peer address="{p}"/>' for p in peers) + "</Peers></Discovery>"
        )
    return f'<CycloneDDS><Domain id="any"><General>{general}</General>{disc}</Domain></CycloneDDS>'
