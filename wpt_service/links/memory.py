"""An in-process transport on a simulated clock: two ends of a pipe, no sockets, no waiting.

`MemoryTransport` implements `Transport` for one end. What one end sends is queued for the
other. When `receive(timeout)` finds nothing queued it calls `idle(timeout)`, which the owner
of the simulated world uses to let time pass (advance a `ManualClock`, step a simulated
vehicle) and possibly queue frames; so a service that waits for telemetry drives the world
it waits for, deterministically and as fast as the arithmetic allows.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

from wpt_service.wire.codec import Peer


class ManualClock:
    """A clock that moves only when told: `sleep` and `advance` move it; `on_sleep` (if set)
    is called instead, to let a simulated world run for that long."""

    def __init__(self, start: float = 0.0) -> None:
        self.t = start
        self.on_sleep: Callable[[float], None] | None = None

    def now(self) -> float:
        return self.t

    def advance(self, seconds: float) -> None:
        self.t += max(0.0, seconds)

    def sleep(self, seconds: float) -> None:
        if self.on_sleep is not None:
            self.on_sleep(seconds)
        else:
            self.advance(seconds)


class MemoryTransport:
    """One end of an in-process datagram pipe (see `pair`)."""

    supports_polling = True

    def __init__(self, name: Peer, idle: Callable[[float], None] | None = None) -> None:
        self.name = name  # the address the other end sees this end's datagrams come from
        self.inbox: deque[tuple[bytes, Peer]] = deque()
        self.peer: MemoryTransport | None = None
        self.idle = idle
        self.closed = False

    def send(self, data: bytes, topic: str = "") -> None:
        if self.peer is not None and not self.closed:
            self.peer.inbox.append((bytes(data), self.name))

    def send_to(self, data: bytes, peer: Peer, topic: str = "") -> None:
        self.send(data, topic)

    def receive(self, timeout: float) -> list[tuple[bytes, Peer]]:
        if not self.inbox and self.idle is not None:
            self.idle(timeout)
        out = list(self.inbox)
        self.inbox.clear()
        return out

    def unreachable(self) -> str | None:
        return None  # a pipe: its other end is always there

    def close(self) -> None:
        self.closed = True


def pair(
    a: Peer = ("memory-a", 1), b: Peer = ("memory-b", 2)
) -> tuple[MemoryTransport, MemoryTransport]:
    """Two connected ends."""
    ea, eb = MemoryTransport(a), MemoryTransport(b)
    ea.peer, eb.peer = eb, ea
    return ea, eb
