"""UDP transport: one socket, as a client (udpout) or a server (udpin)."""

from __future__ import annotations

import contextlib
import errno
import select
import selectors
import socket
import sys
import time
from collections.abc import Iterable
from typing import TYPE_CHECKING

from wpt_service.wire.codec import LinkError, Peer

if TYPE_CHECKING:
    from wpt_service.links.link import Transport
    from wpt_service.links.registry import LinkOptions


def parse_hostport(text: str, what: str = "address") -> Peer:
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise LinkError(f"{what} {text!r}: expected HOST:PORT")
    try:
        p = int(port)
    except ValueError:
        raise LinkError(f"{what} {text!r}: port must be a number") from None
    if not 0 < p < 65536:
        raise LinkError(f"{what} {text!r}: port out of range")
    return host, p


def _resolve(peer: Peer) -> Peer:
    """(host, port) with the host as the IPv4 address datagrams will come from."""
    try:
        info = socket.getaddrinfo(peer[0], peer[1], socket.AF_INET, socket.SOCK_DGRAM)
    except OSError as exc:
        raise LinkError(f"cannot resolve host {peer[0]!r} ({exc.strerror or exc})") from None
    host, port = info[0][4][0], info[0][4][1]
    return (str(host), int(port))


#: Linux's IP_RECVERR (<linux/in.h>; Python's socket module does not name it)
IP_RECVERR = 11


def _is_loopback(host: str) -> bool:
    try:
        return socket.gethostbyname(host).startswith("127.")
    except OSError:
        return False


def exposure_of(ends: Iterable[Peer]) -> str | None:
    """The addresses among `ends` that are not on loopback, as one text (None: none)."""
    far = [f"{h}:{p}" for h, p in ends if not _is_loopback(str(h))]
    return ", ".join(far) or None


def _bind_problem(bind: Peer, exc: OSError) -> str:
    """Why a UDP port could not be bound, and what to do when another process holds it."""
    where = f"{bind[0] or '0.0.0.0'}:{bind[1]}"
    text = f"cannot bind UDP {where}: {exc.strerror or exc}"
    if exc.errno == errno.EADDRINUSE:
        text += (
            " (another process holds it, e.g. a wpt-sim already running: stop it or give "
            f"another port; a vehicle listening there is reached with udpout:{where})"
        )
    return text


class UdpTransport:
    """UDP on one socket. Two modes, named as in pymavlink's URLs:

    - ``udpout:HOST:PORT`` (a client): send to HOST:PORT from an ephemeral local port, and
      accept datagrams from that address only (others are dropped and counted in `foreign`);
    - ``udpin:HOST:PORT`` / server: bind HOST:PORT; `send` goes to every peer heard from in
      the last `peer_timeout` seconds plus the fixed `outputs` (e.g. a GCS on 14550), at most
      MAX_PEERS of them. A client listening this way calls `lock(peer)` once it has found its
      vehicle: from then on it talks to that address alone.
    """

    MAX_PEERS = 64  # a flood of source addresses cannot grow the table without bound

    supports_polling = True
    #: several frames may share a datagram (Link.batch), as ArduPilot sends them
    packs_frames = True

    def __init__(
        self,
        bind: Peer | None = None,
        target: Peer | None = None,
        outputs: Iterable[Peer] = (),
        peer_timeout: float = 10.0,
    ) -> None:
        if target is not None:
            target = _resolve(target)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if bind is None:
            # a client's ephemeral port: on loopback when the target is, otherwise on the
            # interface the kernel routes through (a socket bound to 127.0.0.1 cannot reach
            # another host, e.g. the simulator's container by its service name)
            local = "127.0.0.1" if target is None or _is_loopback(target[0]) else ""
            bind = (local, 0)
        self.send_errors = 0
        self.foreign = 0  # datagrams from an address we do not talk to
        self.locked: Peer | None = None
        try:
            self.sock.bind(bind)
        except OSError as exc:
            self.sock.close()
            raise LinkError(_bind_problem(bind, exc)) from exc
        self.sock.setblocking(False)
        #: ICMP port unreachable for what we sent (Linux reports it to an unconnected socket
        #: with IP_RECVERR: a udpout to a port where nothing listens says so at once)
        self.refused = 0
        self._refused_seen = 0
        if target is not None and sys.platform == "linux":
            self.sock.setsockopt(socket.SOL_IP, IP_RECVERR, 1)
        self.target = target
        self.outputs = list(outputs)
        self.peer_timeout = peer_timeout
        self.peers: dict[Peer, float] = {}
        self.peers_refused = 0  # new senders not served: MAX_PEERS live peers already

    @classmethod
    def from_url(cls, url: str) -> UdpTransport:
        """udpout:HOST:PORT or udpin:HOST:PORT (pymavlink's spelling); MAVSDK's udpout:// and
        udpin:// mean the same and are accepted. The host must resolve (LinkError if not)."""
        kind, sep, rest = url.partition(":")
        if rest.startswith("//"):
            rest = rest[2:]
        if not sep or kind not in ("udpout", "udpin"):
            raise LinkError(f"connection {url!r}: not a udpout: or udpin: URL")
        try:
            peer = _resolve(parse_hostport(rest, kind))
        except LinkError as exc:
            raise LinkError(f"connection {url!r}: {exc}") from None
        return cls(target=peer) if kind == "udpout" else cls(bind=peer)

    @property
    def local_address(self) -> Peer:
        return self.sock.getsockname()

    @property
    def exposure(self) -> str | None:
        """Where peers beyond this host reach the link (None: loopback alone): a client's
        vehicle, a server's bound address and its outputs."""
        ends = [self.target] if self.target is not None else [self.local_address, *self.outputs]
        return exposure_of(ends)

    def fileno(self) -> int:
        return self.sock.fileno()

    def lock(self, peer: Peer) -> None:
        """Talk to `peer` alone from now on (a client that found its vehicle)."""
        self.locked = peer
        self.peers = {}

    @property
    def tells_peers_apart(self) -> bool:
        """A server (udpin, wpt-sim): each peer is its own address, and a stream can go to
        one peer alone (streams.StreamSchedule keeps their requests apart)."""
        return self.target is None and self.locked is None

    def destinations(self) -> list[Peer]:
        """Where `send` goes: the live peers and the fixed outputs, each once, in order."""
        only = self.target or self.locked
        if only is not None:  # a client: its vehicle alone
            return [only]
        dests: dict[Peer, None] = {}  # ordered and without repeats: one copy per peer
        now = time.monotonic()
        stale = [p for p, seen in self.peers.items() if now - seen > self.peer_timeout]
        for p in stale:  # pruned: the table holds the live peers only
            del self.peers[p]
        for p in self.peers:
            dests[p] = None
        for o in self.outputs:
            dests[o] = None
        return list(dests)

    def send(self, data: bytes, topic: str = "") -> None:
        for d in self.destinations():
            self.send_to(data, d)

    def send_to(self, data: bytes, peer: Peer, topic: str = "") -> None:
        try:
            self.sock.sendto(data, peer)
        except ConnectionRefusedError:  # ICMP port unreachable for an earlier datagram
            self.send_errors += 1
            self.refused += 1
            self._drain_errors()
        except OSError:
            self.send_errors += 1  # e.g. a peer that went away

    def receive(self, timeout: float) -> list[tuple[bytes, Peer]]:
        out: list[tuple[bytes, Peer]] = []
        if timeout > 0:
            ready, _, _ = select.select([self.sock], [], [], timeout)
            if not ready:
                return out
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:  # ICMP port unreachable for an earlier send
                self.refused += 1
                self._drain_errors()
                continue
            except OSError:  # another error reported for an earlier send
                self._drain_errors()
                continue
            only = self.target or self.locked
            if only is not None and addr != only:
                self.foreign += 1
                continue
            out.append((data, addr))
        return out

    def _drain_errors(self) -> None:
        """Empty the socket's error queue (IP_RECVERR): each reported error once."""
        if self.target is None or sys.platform != "linux":
            return
        for _ in range(64):
            try:
                self.sock.recvmsg(1, 512, socket.MSG_ERRQUEUE)
            except OSError:
                return

    def unreachable(self) -> str | None:
        """'nothing listens at HOST:PORT' when our datagrams came back port unreachable since
        the last call (a udpout client), else None."""
        if self.target is None or self.refused == self._refused_seen:
            return None
        self._refused_seen = self.refused
        host, port = self.target
        return f"nothing listens at {host}:{port}: ICMP port unreachable"

    def note_peer(self, addr: Peer) -> None:
        """`addr` sent a frame that decoded (and passed signing): it is a peer `send` reaches
        for the next peer_timeout seconds. Undecodable datagrams earn nothing, so a stranger
        cannot buy a telemetry stream with garbage, nor without the key when signing is on."""
        if self.target is not None or self.locked is not None:
            return
        now = time.monotonic()
        if addr not in self.peers and len(self.peers) >= self.MAX_PEERS:
            # only a peer silent past peer_timeout makes room: a live one, however quiet
            # (a ground station's 1 Hz HEARTBEAT), is never evicted by newcomers
            stale = [p for p, seen in self.peers.items() if now - seen > self.peer_timeout]
            for p in stale:
                del self.peers[p]
            if len(self.peers) >= self.MAX_PEERS:
                self.peers_refused += 1  # the table is full of live peers: not served
                return
        self.peers[addr] = now

    def close(self) -> None:
        self.sock.close()


class UdpWaiter:
    """One blocking wait over many UDP transports (a fleet served by one loop): which of
    them have datagrams waiting, by the key each was added with; each is then read with
    receive(0). `add` and `remove` belong to the waiting thread; `wake` (any thread) ends a
    wait early, through a socket pair."""

    def __init__(self, transports: Iterable[UdpTransport] = ()) -> None:
        self._sel = selectors.DefaultSelector()
        self._bell_rx, self._bell_tx = socket.socketpair()
        self._bell_rx.setblocking(False)
        self._bell_tx.setblocking(False)
        self._sel.register(self._bell_rx, selectors.EVENT_READ, None)
        self._socks: dict[object, socket.socket] = {}
        for i, t in enumerate(transports):
            self.add(i, t)

    def add(self, key: object, transport: Transport) -> None:
        if not isinstance(transport, UdpTransport):
            raise TypeError(f"a UdpWaiter waits on UDP transports, not {type(transport).__name__}")
        self._socks[key] = transport.sock
        self._sel.register(transport.sock, selectors.EVENT_READ, key)

    def remove(self, key: object) -> None:
        sock = self._socks.pop(key, None)
        if sock is not None:
            self._sel.unregister(sock)

    def wake(self) -> None:
        with contextlib.suppress(BlockingIOError):  # a full pair: already ringing
            self._bell_tx.send(b"\0")

    def wait(self, timeout: float) -> list:
        ready = []
        for key, _ in self._sel.select(max(0.0, timeout)):
            if key.data is None:
                with contextlib.suppress(BlockingIOError):
                    while self._bell_rx.recv(4096):
                        pass
            else:
                ready.append(key.data)
        return ready

    def close(self) -> None:
        self._sel.close()
        self._bell_rx.close()
        self._bell_tx.close()


def open_udp(url: str, options: LinkOptions) -> UdpTransport:
    """The registry's opener (links/registry.py) for udpout: and udpin: URLs."""
    return UdpTransport.from_url(url)
