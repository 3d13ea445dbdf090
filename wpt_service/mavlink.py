"""MAVLink messages over a transport: pymavlink's codec, the transport interface, UDP.

Every MAVLink byte goes through pymavlink (MAVLink 2, the `common` dialect). A `Transport`
moves datagrams; a `MavCodec` turns messages into bytes and back, with optional signing;
`Link` is the two together. The Zenoh transport plugs in behind the same interface.

Signing (MAVLink 2): when a key is set, unsigned, wrong-key and replayed frames are dropped
and counted. pymavlink stores a stream's timestamp *before* it checks the signature, so one
forged frame with a huge timestamp would lock the genuine sender out; `MavCodec` restores the
stream's timestamp whenever a signature fails.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported anywhere

import hashlib  # noqa: E402
import select  # noqa: E402
import socket  # noqa: E402
import struct  # noqa: E402
import time  # noqa: E402
from collections import OrderedDict  # noqa: E402
from collections.abc import Iterable  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import BinaryIO, Protocol  # noqa: E402

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

Peer = tuple[str, int]
Message = mavlink.MAVLink_message

#: Seconds between the Unix epoch and MAVLink's signing epoch (2015-01-01 00:00:00 UTC).
SIGNING_EPOCH_OFFSET_S = 1420070400


class LinkError(RuntimeError):
    """A transport that cannot be opened (bad URL, port in use, ...)."""


def load_signing_key(path: str | Path) -> bytes:
    """A 32-byte MAVLink 2 secret key: the file's SHA-256 if it is not exactly 32 bytes.

    (MAVProxy derives keys from passphrases with SHA-256 the same way.)
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise LinkError(f"signing key {path}: cannot read: {exc.strerror or exc}") from None
    if len(data) == 32:
        return data
    text = data.strip()
    if not text:
        raise LinkError(f"{path}: empty signing key file")
    return hashlib.sha256(text).digest()


class _SigningMAVLink(mavlink.MAVLink):
    """pymavlink's MAVLink with the stream timestamp restored when a signature fails, and no
    frame signed before this process started accepted (`not_before`, in signing time units).

    pymavlink takes a new stream's first frame if it is at most a minute old; after a restart
    every stream is new, so a frame captured up to a minute before it could be replayed. A
    genuine peer signs with its current clock, which is after our start (peers whose clock
    lags ours are refused until it catches up)."""

    not_before = 0

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        key = (msgbuf[-13], srcSystem, srcComponent)
        if key not in self.signing.stream_timestamps:
            stamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
            if stamp < self.not_before:
                return False  # a new stream must be younger than this process
        before = self.signing.stream_timestamps.get(key)
        ok = super().check_signature(msgbuf, srcSystem, srcComponent)
        if not ok:
            if before is None:
                self.signing.stream_timestamps.pop(key, None)
            else:
                self.signing.stream_timestamps[key] = before
        return ok


@dataclass
class LinkStats:
    received: int = 0  # good messages decoded
    sent: int = 0
    bad_frames: int = 0  # CRC errors, garbage, truncated frames
    bad_signature: int = 0  # unsigned, wrong key or replayed, while signing is on
    lost: int = 0  # frames missing from the senders' sequence numbers
    by_reason: dict[str, int] = field(default_factory=dict)


class MavCodec:
    """Encode for one (system, component); decode per peer (each has its own parse state)."""

    MAX_DECODERS = 256  # peers whose parse state is kept (least recently heard evicted)

    def __init__(
        self,
        system: int,
        component: int,
        signing_key: bytes | None = None,
        link_id: int = 0,
        now_unix: float | None = None,
    ) -> None:
        self.system, self.component = system, component
        self.signing_key = signing_key
        self.link_id = link_id
        self.stats = LinkStats()
        self._clock = now_unix  # a fixed clock (tests); None: the wall clock
        started = time.time() if now_unix is None else now_unix
        self._not_before = int((started - SIGNING_EPOCH_OFFSET_S) * 1e5)
        self._encoder = self._new(now_unix)
        self._decoders: OrderedDict[object, mavlink.MAVLink] = OrderedDict()
        self._last_seq: dict[tuple[int, int], int] = {}  # per sender (system, component)

    def _new(self, now_unix: float | None = None) -> mavlink.MAVLink:
        mav = _SigningMAVLink(None, srcSystem=self.system, srcComponent=self.component)
        mav.robust_parsing = True
        if self.signing_key is not None:
            mav.signing.secret_key = self.signing_key
            mav.signing.link_id = self.link_id
            mav.signing.sign_outgoing = True
            now = time.time() if now_unix is None else now_unix
            mav.signing.timestamp = int((now - SIGNING_EPOCH_OFFSET_S) * 1e5)
            mav.not_before = self._not_before
        return mav

    @property
    def mav(self) -> mavlink.MAVLink:
        """The encoder: use its *_encode methods to build messages."""
        return self._encoder

    def encode(self, msg: Message) -> bytes:
        self.stats.sent += 1
        if self.signing_key is not None and self._clock is None:
            # the spec's signing clock is wall time (10 us since 2015): follow it, so that a
            # long-running sender's frames are never older than a restarted receiver
            sig = self._encoder.signing
            sig.timestamp = max(sig.timestamp, int((time.time() - SIGNING_EPOCH_OFFSET_S) * 1e5))
        data = bytes(msg.pack(self._encoder))
        # pymavlink advances the sequence number only inside MAVLink.send(): do it here, so
        # receivers (MAVProxy's `link`, mavloss) can count loss
        self._encoder.seq = (self._encoder.seq + 1) % 256
        return data

    def decode(self, data: bytes, peer: object = None) -> list[Message]:
        """Messages in a datagram; bad frames are dropped and counted, never raised."""
        dec = self._decoders.get(peer)
        if dec is not None:
            self._decoders.move_to_end(peer)
        else:
            if len(self._decoders) >= self.MAX_DECODERS:  # a flood of sources: forget the
                self._decoders.popitem(last=False)  # least recently heard one's parse state
            dec = self._decoders[peer] = self._new()
            if self.signing_key is not None:
                # share the replay state: a frame replayed to another decoder is still old
                dec.signing.stream_timestamps = self._encoder.signing.stream_timestamps
        try:
            msgs = dec.parse_buffer(data) or []
        except Exception as exc:  # pymavlink raises on some malformed input even when robust
            msgs = []
            self._count_bad(f"exception: {type(exc).__name__}")
        out = []
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self._count_bad(str(getattr(m, "reason", "bad data")))
            else:
                self._count_loss(m)
                out.append(m)
        if self.signing_key is not None:
            # keep our outgoing timestamp ahead of what we have accepted
            self._encoder.signing.timestamp = max(
                self._encoder.signing.timestamp, dec.signing.timestamp
            )
        self.stats.received += len(out)
        return out

    def _count_loss(self, m: Message) -> None:
        """Frames lost on the way, from each sender's sequence numbers (as MAVProxy's `link`
        and mavloss count them): a gap of under half the counter's range is loss, anything
        else a duplicate, a reordering or a restarted sender."""
        key = (m.get_srcSystem(), m.get_srcComponent())
        seq = m.get_seq()
        last = self._last_seq.get(key)
        if last is not None:
            gap = (seq - last - 1) % 256
            if gap < 128:
                self.stats.lost += gap
        elif len(self._last_seq) >= 1024:  # spoofed identities cannot grow it without bound
            self._last_seq.clear()
        self._last_seq[key] = seq

    def _count_bad(self, reason: str) -> None:
        if "sign" in reason.lower():
            self.stats.bad_signature += 1
        else:
            self.stats.bad_frames += 1
        self.stats.by_reason[reason] = self.stats.by_reason.get(reason, 0) + 1


class Transport(Protocol):
    """Moves datagrams. `send` goes to the transport's current peers; `topic` is the message
    name, which a keyed transport (Zenoh) uses to route and to choose the quality of service."""

    #: whether receive(0) in a tight loop is cheap (UDP) or starves the transport (Zenoh)
    supports_polling: bool

    def send(self, data: bytes, topic: str = "") -> None: ...

    def send_to(self, data: bytes, peer: Peer, topic: str = "") -> None: ...

    def receive(self, timeout: float) -> list[tuple[bytes, Peer]]: ...

    def close(self) -> None: ...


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
    return (info[0][4][0], info[0][4][1])


def _is_loopback(host: str) -> bool:
    try:
        return socket.gethostbyname(host).startswith("127.")
    except OSError:
        return False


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
            raise LinkError(f"cannot bind UDP {bind}: {exc.strerror or exc}") from exc
        self.sock.setblocking(False)
        self.target = target
        self.outputs = list(outputs)
        self.peer_timeout = peer_timeout
        self.peers: dict[Peer, float] = {}

    @classmethod
    def from_url(cls, url: str) -> UdpTransport:
        """udpout:HOST:PORT or udpin:HOST:PORT (pymavlink's spelling); MAVSDK's udpout:// and
        udpin:// mean the same and are accepted. The host must resolve (LinkError if not)."""
        kind, sep, rest = url.partition(":")
        if rest.startswith("//"):
            rest = rest[2:]
        if not sep or kind not in ("udpout", "udpin"):
            raise LinkError(
                f"connection {url!r}: expected udpout:HOST:PORT (a vehicle listening there, "
                "e.g. wpt-sim on udpout:127.0.0.1:14560), udpin:HOST:PORT (listen for one) or "
                "zenoh[:ID]; serial and TCP links are not supported"
            )
        try:
            peer = _resolve(parse_hostport(rest, kind))
        except LinkError as exc:
            raise LinkError(f"connection {url!r}: {exc}") from None
        return cls(target=peer) if kind == "udpout" else cls(bind=peer)

    @property
    def local_address(self) -> Peer:
        return self.sock.getsockname()

    def fileno(self) -> int:
        return self.sock.fileno()

    def lock(self, peer: Peer) -> None:
        """Talk to `peer` alone from now on (a client that found its vehicle)."""
        self.locked = peer
        self.peers = {}

    def send(self, data: bytes, topic: str = "") -> None:
        only = self.target or self.locked
        if only is not None:  # a client: its vehicle alone
            self.send_to(data, only)
            return
        dests: dict[Peer, None] = {}  # ordered and without repeats: one copy per peer
        now = time.monotonic()
        stale = [p for p, seen in self.peers.items() if now - seen > self.peer_timeout]
        for p in stale:  # pruned: the table holds the live peers only
            del self.peers[p]
        for p in self.peers:
            dests[p] = None
        for o in self.outputs:
            dests[o] = None
        for d in dests:
            self.send_to(data, d)

    def send_to(self, data: bytes, peer: Peer, topic: str = "") -> None:
        try:
            self.sock.sendto(data, peer)
        except OSError:
            self.send_errors += 1  # e.g. a peer that went away (ICMP port unreachable)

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
            except OSError:  # e.g. ECONNREFUSED reported for an earlier send
                continue
            only = self.target or self.locked
            if only is not None and addr != only:
                self.foreign += 1
                continue
            out.append((data, addr))
        return out

    def note_peer(self, addr: Peer) -> None:
        """`addr` sent a frame that decoded (and passed signing): it is a peer `send` reaches
        for the next peer_timeout seconds. Undecodable datagrams earn nothing, so a stranger
        cannot buy a telemetry stream with garbage, nor without the key when signing is on."""
        if self.target is not None or self.locked is not None:
            return
        if addr not in self.peers and len(self.peers) >= self.MAX_PEERS:
            self._evict_oldest()
        self.peers[addr] = time.monotonic()

    def _evict_oldest(self) -> None:
        oldest = min(self.peers, key=self.peers.__getitem__)
        del self.peers[oldest]

    def close(self) -> None:
        self.sock.close()


class Link:
    """MAVLink messages over a transport; optionally every byte in and out logged to a .tlog.

    A .tlog (the format of MAVProxy, MAVExplorer and pymavlink's mavlogfile) is a sequence of
    8-byte big-endian microseconds since the Unix epoch, each followed by MAVLink frames.
    """

    def __init__(self, transport: Transport, codec: MavCodec, tlog: BinaryIO | None = None) -> None:
        self.transport = transport
        self.codec = codec
        self.tlog = tlog

    def _log(self, data: bytes) -> None:
        if self.tlog is not None:
            self.tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + data)

    @property
    def mav(self) -> mavlink.MAVLink:
        return self.codec.mav

    def poll_timeout(self, quiet: bool, timeout: float) -> float:
        """The receive timeout for a loop that polls while traffic flows: 0 while it flows,
        `timeout` when the link is quiet or the transport must not be polled."""
        return timeout if quiet or not self.transport.supports_polling else 0.0

    def send(self, msg: Message, peer: Peer | None = None) -> None:
        data = self.codec.encode(msg)
        self._log(data)
        if peer is None:
            self.transport.send(data, msg.get_type())
        else:
            self.transport.send_to(data, peer, msg.get_type())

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
