"""A vehicle's Zenoh transport with MAVLink over UDP beside it, for a ground station.

`wpt-sim --zenoh --gcs HOST:PORT` serves its service over Zenoh and, at the same time, a
ground station (QGroundControl, MAVProxy) over UDP, as a vehicle with a telemetry radio
beside its Zenoh link would: everything the vehicle broadcasts (HEARTBEAT, its telemetry,
STATUSTEXT) goes to both; an answer goes to the peer that asked, on its own transport; what
either side sends reaches the vehicle. The UDP side is a server (`UdpTransport(bind=...)`):
a ground station is served once it has sent a datagram (a HEARTBEAT), as a vehicle's UDP
port is.
"""

from __future__ import annotations

from wpt_service.links.link import Transport
from wpt_service.links.udp import UdpTransport
from wpt_service.wire.codec import Peer


class GroundMirror:
    """`primary` (Zenoh) and `ground` (UDP) as one transport. Peers are told apart by their
    transport (a Zenoh peer is ("zenoh", key)), never within one: streams are shared, as on
    the primary alone."""

    def __init__(self, primary: Transport, ground: UdpTransport) -> None:
        self.primary, self.ground = primary, ground
        self.supports_polling = primary.supports_polling

    @property
    def spin(self) -> bool:
        return bool(getattr(self.primary, "spin", False))

    @spin.setter
    def spin(self, on: bool) -> None:
        if hasattr(self.primary, "spin"):
            self.primary.spin = on

    def _is_primary(self, peer: Peer) -> bool:
        return peer[0] == "zenoh"

    def send(self, data: bytes, topic: str = "") -> None:
        self.primary.send(data, topic)
        self.ground.send(data, topic)

    def send_to(self, data: bytes, peer: Peer, topic: str = "") -> None:
        (self.primary if self._is_primary(peer) else self.ground).send_to(data, peer, topic)

    def note_peer(self, peer: Peer) -> None:
        """A ground station whose datagram decoded is served from now on."""
        if not self._is_primary(peer):
            self.ground.note_peer(peer)

    def receive(self, timeout: float) -> list[tuple[bytes, Peer]]:
        """What waits on the UDP side at once; else the primary's wait (up to `timeout`),
        then what reached the UDP side meanwhile (a ground station waits at most one wait)."""
        out = self.ground.receive(0.0)
        out += self.primary.receive(0.0 if out else timeout)
        if not out:
            out = self.ground.receive(0.0)
        return out

    def unreachable(self) -> str | None:
        return self.primary.unreachable()

    def close(self) -> None:
        try:
            self.primary.close()
        finally:
            self.ground.close()
