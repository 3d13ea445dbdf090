"""A seeded, bounded MAVLink fuzzer: random bytes, truncated frames, MAVLink 1 frames, bad CRCs,
and well-formed frames (valid CRC) with random and extreme field values for every message
either side handles. Frames are encoded by pymavlink, as a peer would send them."""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Iterator

from wpt_service.view.mavlink_json import INTEGER_RANGES
from wpt_service.wire.codec import mavlink

#: What wpt-sim and `wpt run` act on (and a few they only observe)
HANDLED = (
    "HEARTBEAT",
    "COMMAND_LONG",
    "COMMAND_INT",
    "COMMAND_ACK",
    "SET_ACTUATOR_CONTROL_TARGET",
    "ODOMETRY",
    "GPS_GLOBAL_ORIGIN",
    "HOME_POSITION",
    "STATUSTEXT",
    "MISSION_COUNT",
    "MISSION_ITEM_INT",
    "MISSION_ITEM",
    "MISSION_REQUEST_LIST",
    "MISSION_REQUEST_INT",
    "MISSION_REQUEST",
    "MISSION_CLEAR_ALL",
    "MISSION_SET_CURRENT",
    "MISSION_ACK",
    "MISSION_CURRENT",
    "MISSION_ITEM_REACHED",
    "ACTUATOR_CONTROL_TARGET",
    "SYS_STATUS",
)
CLASSES = {
    name: mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{name}")] for name in HANDLED
}
COMMANDS = (
    mavlink.MAV_CMD_REQUEST_MESSAGE,
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
    mavlink.MAV_CMD_DO_SET_MODE,
    mavlink.MAV_CMD_DO_SET_MISSION_CURRENT,
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
)
_INT_RANGES = INTEGER_RANGES  # each integer field's range (one table: view/mavlink_json.py)
_FLOATS = (0.0, -0.0, 1.0, -1.0, math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e-45, 1e30)


class Fuzzer:
    def __init__(self, seed: int, systems: tuple[int, ...] = (1, 42, 245, 255)) -> None:
        self.rng = random.Random(seed)
        self.systems = systems
        self._encoders: dict[tuple[int, int], mavlink.MAVLink] = {}

    def _encoder(self) -> mavlink.MAVLink:
        key = (self.rng.choice(self.systems), self.rng.choice((1, 0, 190, 7)))
        enc = self._encoders.get(key)
        if enc is None:
            enc = self._encoders[key] = mavlink.MAVLink(None, srcSystem=key[0], srcComponent=key[1])
        return enc

    def _value(self, name: str, ftype: str) -> object:
        r = self.rng
        if ftype in ("float", "double"):
            return r.choice(_FLOATS) if r.random() < 0.5 else r.uniform(-1e4, 1e4)
        if ftype == "char":
            return bytes(r.randrange(256) for _ in range(r.randrange(0, 60)))
        lo, hi = _INT_RANGES[ftype]
        if name.startswith("target_") and r.random() < 0.7:
            return r.choice((0, 1)) if lo <= 0 <= 1 <= hi else lo
        if name == "command" and r.random() < 0.7:
            return r.choice(COMMANDS)
        if name in ("seq", "count") and r.random() < 0.6:
            return r.randrange(0, 8)
        return r.choice((lo, hi, 0, 1, r.randint(lo, hi)))

    def message(self, name: str | None = None) -> mavlink.MAVLink_message:
        cls = CLASSES[name or self.rng.choice(HANDLED)]
        types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        args = []
        for f in cls.fieldnames:
            n, t = lengths[f], types[f]
            if n and t != "char":
                args.append([self._value(f, t) for _ in range(n)])
            elif t == "char":
                args.append(self._value(f, t)[:n])  # type: ignore[index]
            else:
                args.append(self._value(f, t))
        return cls(*args)

    def frame(self) -> bytes:
        """One datagram of a random kind."""
        r = self.rng
        kind = r.random()
        if kind < 0.1:
            return bytes(r.randrange(256) for _ in range(r.randrange(1, 300)))
        if kind < 0.15:  # MAVLink 1 framing, random content and CRC
            payload = bytes(r.randrange(256) for _ in range(r.randrange(0, 40)))
            head = struct.pack(
                "<BBBBBB", 0xFE, len(payload), r.randrange(256), 1, 1, r.randrange(256)
            )
            return head + payload + struct.pack("<H", r.randrange(65536))
        try:
            data = bytearray(self.message().pack(self._encoder()))
        except (struct.error, OverflowError, ValueError, TypeError):
            return bytes(r.randrange(256) for _ in range(20))  # pymavlink refused the values
        if kind < 0.25:  # truncated
            return bytes(data[: r.randrange(1, len(data))])
        if kind < 0.35:  # corrupted: the CRC no longer matches
            i = r.randrange(1, len(data))
            data[i] ^= 1 << r.randrange(8)
        return bytes(data)

    def frames(self, n: int) -> Iterator[bytes]:
        for _ in range(n):
            yield self.frame()
