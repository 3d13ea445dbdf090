"""The one narrow interface between the service (or the simulator) and the network.

A `Transport` moves datagrams (UDP in `udp.py`, Zenoh in `zenoh_link.py`, in-process in
`memory.py`); a `Link` is a transport with the MAVLink codec (`wpt_service.wire.codec`),
optionally logging every byte to a .tlog. A `Clock` is what a loop around a link waits on:
the system's monotonic clock in production, a simulated one in tests (see `memory.py`).
"""

from __future__ import annotations

import struct
import time
from collections.abc import Collection
from typing import BinaryIO, Protocol

from wpt_service.wire.codec import MavCodec, Message, Peer, frame_spans, mavlink

#: A loop that waits for datagrams polls without sleeping for this long after the last one in
#: or out (an answer is likely imminent; waking from a blocking wait costs ~0.1 ms more).
SPIN_S = 0.002

#: How a loop waits for its next datagram: "spin" polls while an answer is imminent (the
#: lowest latency, for one vehicle on a machine with a core to spare); "block" sleeps in the
#: kernel until a datagram or the deadline (the least CPU: for fleets and busy machines).
WAIT_MODES = ("spin", "block")


class Clock(Protocol):
    """Monotonic seconds, and a way to let them pass."""

    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...


class SystemClock:
    """time.monotonic and time.sleep."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        time.sleep(max(0.0, seconds))


SYSTEM_CLOCK = SystemClock()


class Transport(Protocol):
    """Moves datagrams. `send` goes to the transport's current peers; `topic` is the message
    name, which a keyed transport (Zenoh) uses to route and to choose the quality of service."""

    #: whether receive(0) in a tight loop is cheap (UDP) or starves the transport (Zenoh)
    supports_polling: bool

    def send(self, data: bytes, topic: str = "") -> None: ...

    def send_to(self, data: bytes, peer: Peer, topic: str = "") -> None: ...

    def receive(self, timeout: float) -> list[tuple[bytes, Peer]]: ...

    def unreachable(self) -> str | None:
        """Why nobody can be answering, when the transport knows (UDP: the peer's port is
        closed; Zenoh: no router or peer connected), else None: for a wait's progress."""
        ...

    def close(self) -> None: ...


class Waiter(Protocol):
    """One blocking wait over many transports (a fleet served by one loop): `wait` returns
    the keys (given to `add`) of those with input waiting, each then read with receive(0).
    `add` and `remove` belong to the waiting thread; `wake`, from any thread, ends a wait
    early. UDP: `udp.UdpWaiter`; Zenoh: `zenoh_link.ZenohWaiter` (a doorbell per transport)
    and `zenoh_link.ZenohFleetWaiter` (one subscription for a fleet)."""

    def add(self, key: object, transport: Transport) -> None: ...

    def remove(self, key: object) -> None: ...

    def wake(self) -> None: ...

    def wait(self, timeout: float) -> list: ...

    def close(self) -> None: ...


class Link:
    """MAVLink messages over a transport; optionally every byte in and out logged to a .tlog.

    A .tlog (the format of MAVProxy, MAVExplorer and pymavlink's mavlogfile) is a sequence of
    8-byte big-endian microseconds since the Unix epoch, each followed by MAVLink frames.
    """

    def __init__(
        self,
        transport: Transport,
        codec: MavCodec,
        tlog: BinaryIO | None = None,
        wait: str = "spin",
    ) -> None:
        self.transport = transport
        self.codec = codec
        self.tlog = tlog
        self.wait = wait
        self.skipping: frozenset[str] = frozenset()  # what `skip` drops on arrival

    @property
    def wait(self) -> str:
        """ "spin" or "block" (WAIT_MODES); a transport that polls by itself follows it."""
        return "spin" if self.spin else "block"

    @wait.setter
    def wait(self, mode: str) -> None:
        if mode not in WAIT_MODES:
            raise ValueError(f"wait must be one of {', '.join(WAIT_MODES)}, not {mode!r}")
        self.spin = mode == "spin" and self.transport.supports_polling
        if hasattr(self.transport, "spin"):
            self.transport.spin = self.spin

    def _log(self, data: bytes) -> None:
        """A datagram into the tlog: each of its frames after its own timestamp (a reader
        takes one frame per timestamp: a datagram of several frames, as ArduPilot packs
        them, written whole reads back as one frame and garbage); a datagram that is not
        whole frames is written whole."""
        if self.tlog is None:
            return
        stamp = struct.pack(">Q", int(time.time() * 1e6))
        spans = frame_spans(data)
        if spans is None or len(spans) == 1:
            self.tlog.write(stamp + data)
        else:
            self.tlog.write(b"".join(stamp + data[a:b] for a, b in spans))

    @property
    def mav(self) -> mavlink.MAVLink:
        return self.codec.mav

    def poll_timeout(self, quiet: bool, timeout: float) -> float:
        """The receive timeout for a loop that polls while traffic flows: 0 while it flows,
        `timeout` when the link is quiet, blocks (wait "block") or must not be polled."""
        return timeout if quiet or not self.spin else 0.0

    def send(self, msg: Message, peer: Peer | None = None) -> None:
        data = self.codec.encode(msg)
        self._log(data)
        if peer is None:
            self.transport.send(data, msg.get_type())
        else:
            self.transport.send_to(data, peer, msg.get_type())

    def send_except(self, msg: Message, exclude: Collection[Peer]) -> None:
        """`msg` to every peer but those in `exclude`, where the transport tells peers apart
        (a UDP server: `destinations`); elsewhere to every peer, as `send`."""
        destinations = getattr(self.transport, "destinations", None)
        if not exclude or destinations is None:
            self.send(msg)
            return
        peers = [peer for peer in destinations() if peer not in exclude]
        if not peers:
            return  # nobody: not encoded (a sequence number spent on no one reads as a loss)
        data = self.codec.encode(msg)
        self._log(data)
        for peer in peers:
            self.transport.send_to(data, peer, msg.get_type())

    def batch(self) -> FrameBatch:
        """Frames sent through the batch reach each peer in one datagram per `flush` (as
        ArduPilot packs its telemetry); where the transport routes each message on its own
        (Zenoh's keys) or cannot list its peers, they are sent at once, as `send` does."""
        return FrameBatch(self)

    def skip(self, names: frozenset[str]) -> bool:
        """Messages (by name) the owner never reads: a keyed transport (Zenoh: the name is
        the key's last chunk) drops them on arrival, before any decoding or wake-up; True if
        it does. Not while every byte is logged (a .tlog keeps them all), nor where a
        datagram does not say what it holds (UDP). Frames lost on the way are no longer
        counted then (the skipped frames' sequence numbers are never seen)."""
        if self.tlog is not None or not hasattr(self.transport, "ignore"):
            return False
        self.transport.ignore = self.skipping = frozenset(names)
        self.codec.stats.counts_loss = False
        return True

    def lock(self, peer: Peer) -> None:
        """Talk to this peer alone (where the transport can tell peers apart)."""
        lock = getattr(self.transport, "lock", None)
        if lock is not None:
            lock(peer)

    def receive(self, timeout: float) -> list[tuple[Message, Peer]]:
        out = []
        note = getattr(self.transport, "note_peer", None)
        for data, peer in self.transport.receive(timeout):
            self._log(data)
            msgs = self.codec.decode(data, peer)
            if msgs and note is not None:
                note(peer)
            for m in msgs:
                out.append((m, peer))
        return out

    def close(self) -> None:
        self.transport.close()
        if self.tlog is not None:
            self.tlog.flush()


#: a batch's datagram to one peer holds at most this many bytes (a frame that would take it
#: beyond starts the next one), under a common path MTU of 1500 with the IP and UDP headers
BATCH_BYTES = 1400


class FrameBatch:
    """Encoded frames per peer until `flush`, then each peer's frames in one datagram, in the
    order they were encoded (so a peer's sequence numbers never run backwards). Frames are
    what `Link.send` makes of each message: the same bytes, logged the same way."""

    def __init__(self, link: Link) -> None:
        self.link = link
        self.destinations = getattr(link.transport, "destinations", None)
        if not getattr(link.transport, "packs_frames", False):
            self.destinations = None  # each message on its own: sent at once
        self._frames: dict[Peer, list[bytes]] = {}

    def send(self, msg: Message, peer: Peer | None = None) -> None:
        if self.destinations is None:
            self.link.send(msg, peer)
            return
        self._add(msg, [peer] if peer is not None else self.destinations())

    def send_except(self, msg: Message, exclude: Collection[Peer]) -> None:
        if self.destinations is None:
            self.link.send_except(msg, exclude)
            return
        self._add(msg, [p for p in self.destinations() if p not in exclude])

    def _add(self, msg: Message, peers: list[Peer]) -> None:
        if not peers:
            return  # nobody: not encoded (a sequence number spent on no one reads as a loss)
        data = self.link.codec.encode(msg)
        self.link._log(data)
        for peer in peers:
            waiting = self._frames.get(peer, ())
            if sum(map(len, waiting)) + len(data) > BATCH_BYTES:
                self._flush_one(peer)  # full: this frame starts the peer's next datagram
            self._frames.setdefault(peer, []).append(data)

    def _flush_one(self, peer: Peer) -> None:
        frames = self._frames.pop(peer, None)
        if frames:
            self.link.transport.send_to(b"".join(frames), peer)

    def flush(self) -> None:
        """Each peer's frames so far, in one datagram each."""
        for peer in list(self._frames):
            self._flush_one(peer)
