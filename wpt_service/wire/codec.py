"""MAVLink bytes: pymavlink's codec with signing, sequence numbers and loss counting.

Every MAVLink byte goes through pymavlink (MAVLink 2, the `common` dialect). A `MavCodec`
turns messages into bytes and back; it does no I/O (the links in `wpt_service.links` move the
bytes).

Signing (MAVLink 2): when a key is set, unsigned, wrong-key and replayed frames are dropped
and counted. pymavlink stores a stream's timestamp *before* it checks the signature, so one
forged frame with a huge timestamp would lock the genuine sender out; `MavCodec` restores the
stream's timestamp whenever a signature fails.

Frames of the messages its owner never reads (`leave_undecoded`) are left undecoded: their
header names them (MAVLink 2's message id), so pymavlink is not asked to build them; their
sequence numbers are still counted for loss. (pymavlink's decoding is most of what a frame
costs the service: docs/benchmarks.md, "Where a lockstep cycle goes".)
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported anywhere

import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import TypeAlias

from pymavlink.dialects.v20 import common as mavlink

#: Where a datagram came from: (host, port) over UDP, ("zenoh", key) over Zenoh
Peer: TypeAlias = tuple[str, int | str]
Message: TypeAlias = mavlink.MAVLink_message  # pymavlink ships no type information

#: Seconds between the Unix epoch and MAVLink's signing epoch (2015-01-01 00:00:00 UTC).
SIGNING_EPOCH_OFFSET_S = 1420070400

# MAVLink's frames (https://mavlink.io/en/guide/serialization.html). MAVLink 2: magic,
# payload length, incompatibility flags, compatibility flags, sequence, system, component, a
# 3-byte message id (little-endian), the payload, a 2-byte checksum, and the 13-byte signature
# when the first incompatibility flag says it is signed. MAVLink 1: magic, payload length,
# sequence, system, component, a 1-byte message id, the payload, the checksum.
_V2_MAGIC, _V1_MAGIC = 0xFD, 0xFE
_V2_HEADER, _V1_HEADER, _CHECKSUM, _V2_SIGNATURE = 10, 6, 2, 13
_V2_SIGNED = 0x01  # MAVLINK_IFLAG_SIGNED


def frame_spans(data: bytes) -> list[tuple[int, int]] | None:
    """(start, end) of each frame of a datagram that is exactly a sequence of MAVLink frames
    (either version); None for anything else (garbage, a frame cut short), which is left to
    pymavlink's parser whole. Lengths only: nothing is checked."""
    spans, i, n = [], 0, len(data)
    while i < n:
        magic = data[i]
        if magic == _V2_MAGIC and i + _V2_HEADER <= n:
            end = i + _V2_HEADER + data[i + 1] + _CHECKSUM
            if data[i + 2] & _V2_SIGNED:
                end += _V2_SIGNATURE
        elif magic == _V1_MAGIC and i + _V1_HEADER <= n:
            end = i + _V1_HEADER + data[i + 1] + _CHECKSUM
        else:
            return None
        if end > n:
            return None
        spans.append((i, end))
        i = end
    return spans


class LinkError(RuntimeError):
    """A transport that cannot be opened (bad URL, port in use, ...)."""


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
    #: frames of messages the owner never reads, counted and left undecoded (unchecked)
    undecoded: int = 0
    #: False once the link skips some frames undecoded (Link.skip): their sequence numbers
    #: are never seen, so gaps are no longer losses and `lost` is not counted
    counts_loss: bool = True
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
        self._undecoded: frozenset[int] = frozenset()

    def leave_undecoded(self, names: frozenset[str] | set[str]) -> None:
        """Messages (by name) the owner never reads: their MAVLink 2 frames are counted and
        left undecoded, so neither checked (a corrupt one is not counted as bad) nor given
        to the owner. Not while signing is on (every frame's signature is checked), nor in
        a datagram that is not whole frames (pymavlink parses that as before); MAVLink 1
        frames are always decoded."""
        self._undecoded = frozenset(getattr(mavlink, f"MAVLINK_MSG_ID_{n}") for n in names)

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
        spans = None
        if self._undecoded and self.signing_key is None and dec.buf_len() == 0:
            spans = frame_spans(data)
        out: list[Message] = []
        if spans is None:
            self._accept(self._parse(dec, data), out)
        else:  # frame by frame, in order: the sequence numbers are counted as they come
            for start, end in spans:
                v2 = data[start] == _V2_MAGIC
                msgid = data[start + 7] | data[start + 8] << 8 | data[start + 9] << 16 if v2 else -1
                if msgid in self._undecoded:
                    self.stats.undecoded += 1
                    if self.stats.counts_loss:
                        self._count_seq((data[start + 5], data[start + 6]), data[start + 4])
                else:
                    self._accept(self._parse(dec, data[start:end]), out)
        if self.signing_key is not None:
            # keep our outgoing timestamp ahead of what we have accepted
            self._encoder.signing.timestamp = max(
                self._encoder.signing.timestamp, dec.signing.timestamp
            )
        self.stats.received += len(out)
        return out

    def _accept(self, msgs: list[Message], out: list[Message]) -> None:
        """The good messages into `out`, their sequence numbers counted; the bad counted."""
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self._count_bad(str(getattr(m, "reason", "bad data")))
            else:
                if self.stats.counts_loss:
                    self._count_loss(m)
                out.append(m)

    def _parse(self, dec: mavlink.MAVLink, data: bytes) -> list[Message]:
        try:
            return dec.parse_buffer(data) or []
        except Exception as exc:  # pymavlink raises on some malformed input even when robust
            self._count_bad(f"exception: {type(exc).__name__}")
            return []

    def _count_loss(self, m: Message) -> None:
        self._count_seq((m.get_srcSystem(), m.get_srcComponent()), m.get_seq())

    def _count_seq(self, key: tuple[int, int], seq: int) -> None:
        """Frames lost on the way, from each sender's sequence numbers (as MAVProxy's `link`
        and mavloss count them): a gap of under half the counter's range is loss, anything
        else a duplicate, a reordering or a restarted sender."""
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
