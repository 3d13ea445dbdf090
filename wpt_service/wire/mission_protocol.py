"""The MAVLink mission micro-service, both sides, as state machines with no sockets.

Each side takes messages and the time (`handle(msg, now)`, `tick(now)`) and returns the
messages to send; the caller owns the link and the clock. Messages are pymavlink objects.

Vehicle side (`MissionServer`), as the spec says and as PX4 does where the spec is loose:
- upload: MISSION_COUNT -> MISSION_REQUEST_INT ... -> MISSION_ACK; the vehicle re-requests
  the expected item every 0.25 s and gives up after 5 s of silence; out-of-order items are
  ignored, a duplicate is answered with the request for the expected item; the new mission is
  staged and swapped in atomically only when complete, so a failed or abandoned upload leaves
  the old mission intact; if the final item arrives again the ACCEPTED ACK is re-sent; a
  second uploader during a transfer gets MAV_MISSION_DENIED; count 0 clears;
- download: MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST(_INT) -> MISSION_ITEM(_INT);
- MISSION_CLEAR_ALL; MISSION_SET_CURRENT (legacy) answered by MISSION_CURRENT;
- float MISSION_ITEM / MISSION_REQUEST accepted as well as the _INT forms;
- items judged by `missions.item_problem`, answered with the precise MAV_MISSION_RESULT.

Service side (`MissionClient`): upload, download, clear, set current, with the spec's client
timeouts (1.5 s for a handshake, 0.25 s per downloaded item) and retries (5 for a handshake;
10 per item, since an item retry is cheap and a lossy link needs them). A lost final ACK is
survived by downloading what the vehicle holds and comparing it, instead of reporting a
false failure. Failures raise/hold a `MissionTransferError` carrying the MAV_MISSION_RESULT.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import ClassVar

from wpt_service.wire.codec import Message, mavlink
from wpt_service.wire.missions import MissionItem, item_problem, mission_problem

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
RESULT_NAMES = {
    v: k
    for k, v in vars(mavlink).items()
    if k.startswith("MAV_MISSION_") and isinstance(v, int) and not k.startswith("MAV_MISSION_TYPE")
}


def result_name(code: int | None) -> str:
    return "no result" if code is None else RESULT_NAMES.get(code, f"MAV_MISSION_RESULT {code}")


# --------------------------------------------------------------------------- items <-> wire


def _wire_xy(item: MissionItem) -> tuple[int, int]:
    """MISSION_ITEM_INT's x, y: degrees x 1e7, but the raw parameter values in
    MAV_FRAME_MISSION (the frame of commands that are not positions)."""
    if item.frame == mavlink.MAV_FRAME_MISSION:
        return round(item.lat), round(item.lon)
    return round(item.lat * 1e7), round(item.lon * 1e7)


def item_to_int_msg(
    item: MissionItem, target: tuple[int, int], current: bool, mission_type: int = MISSION
) -> Message:
    x, y = _wire_xy(item)
    return mavlink.MAVLink_mission_item_int_message(
        target[0],
        target[1],
        item.seq,
        item.frame,
        item.command,
        int(current),
        int(item.autocontinue),
        item.param1,
        item.param2,
        item.param3,
        item.param4 if math.isfinite(item.param4) else math.nan,
        x,
        y,
        item.alt,
        mission_type,
    )


def item_to_float_msg(
    item: MissionItem, target: tuple[int, int], current: bool, mission_type: int = MISSION
) -> Message:
    return mavlink.MAVLink_mission_item_message(
        target[0],
        target[1],
        item.seq,
        item.frame,
        item.command,
        int(current),
        int(item.autocontinue),
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        item.lat,
        item.lon,
        item.alt,
        mission_type,
    )


def item_from_msg(msg: Message) -> MissionItem:
    """MISSION_ITEM_INT (x, y in 1e-7 deg) or MISSION_ITEM (x, y in deg) -> MissionItem."""
    ints = msg.get_type() == "MISSION_ITEM_INT"
    scale = 1e-7 if ints and msg.frame != mavlink.MAV_FRAME_MISSION else 1.0
    return MissionItem(
        seq=msg.seq,
        frame=msg.frame,
        command=msg.command,
        param1=msg.param1,
        param2=msg.param2,
        param3=msg.param3,
        param4=msg.param4,
        lat=msg.x * scale,
        lon=msg.y * scale,
        alt=msg.z,
        autocontinue=bool(msg.autocontinue),
        current=bool(msg.current),
    )


def same_items(a: Sequence[MissionItem], b: Sequence[MissionItem]) -> bool:
    """Equal as flown: commands, frames, params and positions to the wire's 1e-7 deg."""
    if len(a) != len(b):
        return False

    def key(i: MissionItem) -> tuple:
        p4 = i.param4 if math.isfinite(i.param4) else None
        return (
            i.seq,
            i.frame,
            i.command,
            round(i.param1, 5),
            round(i.param2, 5),
            round(i.param3, 5),
            None if p4 is None else round(p4, 5),
            *_wire_xy(i),
            round(i.alt, 3),
            i.autocontinue,
        )

    return all(key(x) == key(y) for x, y in zip(a, b, strict=True))


def _whole_mission_problem(items: Sequence[MissionItem]) -> tuple[int, int, str] | None:
    """missions.mission_problem as the server's whole-upload check (seq 0: the mission)."""
    problem = mission_problem(items)
    return None if problem is None else (0, problem[0], problem[1])


def _ack(target: tuple[int, int], result: int, mission_type: int = MISSION) -> Message:
    return mavlink.MAVLink_mission_ack_message(target[0], target[1], result, mission_type)


# --------------------------------------------------------------------------- vehicle side


#: A MissionServer handler: (server, msg, sender, now) -> the messages to send
_ServerHandler = Callable[["MissionServer", Message, tuple[int, int], float], list[Message]]


@dataclass
class _Upload:
    partner: tuple[int, int]
    count: int
    items: list[MissionItem] = field(default_factory=list)
    last_rx: float = 0.0
    last_request: float = 0.0

    @property
    def expect(self) -> int:
        return len(self.items)


class MissionServer:
    """The vehicle's side of the mission protocol (see the module docstring)."""

    REREQUEST_S = 0.25  # PX4
    GIVE_UP_S = 5.0  # PX4
    # a duplicate arriving sooner than this after our last request is the link's echo, not a
    # retry: answering it too would let duplicates multiply round after round
    DUPLICATE_HOLDOFF_S = 0.05
    CAPACITY = 2000  # items
    #: a transfer whose uploader has sent nothing for this long yields to a new uploader (it
    #: is given up entirely after GIVE_UP_S); while it talks, a second uploader is DENIED
    ABANDONED_S = 1.0

    def __init__(
        self,
        system: int = 1,
        component: int = 1,
        validate: Callable[[MissionItem], tuple[int, str] | None] = item_problem,
        mission_type: int = MISSION,
        validate_all: Callable[[Sequence[MissionItem]], tuple[int, int, str] | None] | None = None,
        name: str = "mission",
    ) -> None:
        self.system, self.component = system, component
        self.validate = validate
        #: the whole upload judged before the swap (a fence's vertex counts, a mission's jump
        #: targets): (seq, result, text)
        if validate_all is None and mission_type == MISSION:
            validate_all = _whole_mission_problem
        self.validate_all = validate_all
        self.mission_type = mission_type
        self.name = name  # in the events: "mission", "fence", "rally points"
        #: servers of the other mission types (fence, rally), reached through this one
        self.others: dict[int, MissionServer] = {}
        self.mission: tuple[MissionItem, ...] = ()
        self.current = 0
        self.upload: _Upload | None = None
        self._accepted: tuple[tuple[int, int], int] | None = None  # (partner, count)
        self.events: list[str] = []  # for STATUSTEXT
        self.on_change: Callable[[], None] | None = None

    def add_type(self, server: MissionServer) -> None:
        """Serve another mission type (MAV_MISSION_TYPE_FENCE, _RALLY) through this server:
        its own store, swapped atomically like the mission, its events in this one's list."""
        server.events = self.events
        self.others[server.mission_type] = server

    def _for_us(self, msg: Message) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.system) and tc in (0, self.component)

    def mission_current(self) -> Message:
        total = len(self.mission)
        if total == 0:
            state = mavlink.MISSION_STATE_NO_MISSION
        elif self.current >= total:
            state = mavlink.MISSION_STATE_COMPLETE
        else:
            state = mavlink.MISSION_STATE_ACTIVE
        # spec: total is UINT16_MAX when the vehicle holds no mission (0 means "unsupported")
        return mavlink.MAVLink_mission_current_message(
            min(self.current, max(total - 1, 0)), total or 65535, state, 0
        )

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < max(len(self.mission), 1) or (not self.mission and seq != 0):
            return False
        self.current = seq
        return True

    def complete(self) -> bool:
        """The mission was flown to its end: MISSION_CURRENT says MISSION_STATE_COMPLETE (and
        its seq stays at the last item) until the current item is set again or a mission is
        uploaded. False when there is no mission to complete."""
        if not self.mission:
            return False
        self.current = len(self.mission)
        return True

    def _swap(self, items: Sequence[MissionItem]) -> None:
        self.mission = tuple(items)
        self.current = 0
        if self.on_change is not None:
            self.on_change()

    def handle(self, msg: Message, now: float) -> list[Message]:
        kind = msg.get_type()
        if not kind.startswith("MISSION_") or not self._for_us(msg):
            return []
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", MISSION)
        if mtype == mavlink.MAV_MISSION_TYPE_ALL and kind == "MISSION_CLEAR_ALL":
            return self._clear_every_type(msg, sender, now)
        if mtype != self.mission_type:
            other = self.others.get(mtype)
            if other is None:
                return self._other_mission_type(kind, sender, mtype)
            return other.handle(msg, now)
        handler = self._HANDLERS.get(kind)
        if handler is None:
            return []  # MISSION_ACK from a downloader, MISSION_CURRENT, ...
        return handler(self, msg, sender, now)

    def _clear_every_type(self, msg: Message, sender: tuple[int, int], now: float) -> list[Message]:
        """MISSION_CLEAR_ALL with MAV_MISSION_TYPE_ALL: every type we hold, or none (DENIED
        while another client uploads any of them)."""
        servers = [self, *self.others.values()]
        for srv in servers:
            up = srv.upload
            if up is not None and up.partner != sender and now - up.last_rx < self.ABANDONED_S:
                return [_ack(sender, mavlink.MAV_MISSION_DENIED, mavlink.MAV_MISSION_TYPE_ALL)]
        for srv in servers:
            srv.upload = None
            srv._swap(())
        self.events.append("mission, fence and rally points cleared")
        return [_ack(sender, mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_TYPE_ALL)]

    def _other_mission_type(self, kind: str, sender: tuple[int, int], mtype: int) -> list[Message]:
        """An operation on a mission type we do not serve: we hold none and store none."""
        if kind == "MISSION_REQUEST_LIST":  # no fence or rally points here: report none
            return [mavlink.MAVLink_mission_count_message(sender[0], sender[1], 0, mtype)]
        if kind in ("MISSION_COUNT", "MISSION_CLEAR_ALL"):
            return [
                mavlink.MAVLink_mission_ack_message(
                    sender[0], sender[1], mavlink.MAV_MISSION_UNSUPPORTED, mtype
                )
            ]
        return []

    def _on_request_list(self, msg: Message, sender: tuple[int, int], now: float) -> list[Message]:
        return [
            mavlink.MAVLink_mission_count_message(
                sender[0], sender[1], len(self.mission), self.mission_type
            )
        ]

    def _on_request(self, msg: Message, sender: tuple[int, int], now: float) -> list[Message]:
        if not 0 <= msg.seq < len(self.mission):
            return [self._ack(sender, mavlink.MAV_MISSION_INVALID_SEQUENCE)]
        item = self.mission[msg.seq]
        conv = item_to_int_msg if msg.get_type() == "MISSION_REQUEST_INT" else item_to_float_msg
        current = msg.seq == self.current and self.mission_type == MISSION
        return [conv(item, sender, current, self.mission_type)]

    def _ack(self, target: tuple[int, int], result: int) -> Message:
        return _ack(target, result, self.mission_type)

    def _on_clear_all(self, msg: Message, sender: tuple[int, int], now: float) -> list[Message]:
        up = self.upload
        if up is not None and up.partner != sender and now - up.last_rx < self.ABANDONED_S:
            return [self._ack(sender, mavlink.MAV_MISSION_DENIED)]
        self.upload = None
        self._swap(())
        self.events.append(f"{self.name} cleared")
        return [self._ack(sender, mavlink.MAV_MISSION_ACCEPTED)]

    def _on_set_current(self, msg: Message, sender: tuple[int, int], now: float) -> list[Message]:
        self.set_current(msg.seq)
        return [self.mission_current()]

    def _on_count(self, msg: Message, sender: tuple[int, int], now: float) -> list[Message]:
        out: list[Message] = []
        up = self.upload
        if up is not None and up.partner != sender:
            if now - up.last_rx < self.ABANDONED_S:
                return [self._ack(sender, mavlink.MAV_MISSION_DENIED)]  # a second uploader
            # the first has gone quiet: its transfer is abandoned, the new one goes ahead
            self.upload = None
            self.events.append("silent mission upload cancelled for a new uploader")
            out.append(self._ack(up.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED))
        if msg.count == 0:
            self.upload = None
            self._swap(())
            self._accepted = (sender, 0)
            return [*out, self._ack(sender, mavlink.MAV_MISSION_ACCEPTED)]
        if msg.count > self.CAPACITY:
            self.upload = None
            return [*out, self._ack(sender, mavlink.MAV_MISSION_NO_SPACE)]
        # a new transfer (or the same uploader restarting its own)
        self.upload = _Upload(partner=sender, count=msg.count, last_rx=now, last_request=now)
        self._accepted = None
        return [*out, self._request(now)]

    def _request(self, now: float) -> Message:
        up = self.upload
        assert up is not None
        up.last_request = now
        return mavlink.MAVLink_mission_request_int_message(
            up.partner[0], up.partner[1], up.expect, self.mission_type
        )

    def _on_item(self, msg: Message, sender: tuple[int, int], now: float) -> list[Message]:
        up = self.upload
        if up is None:
            acc = self._accepted
            if acc is not None and acc[0] == sender and msg.seq == acc[1] - 1:
                return [self._ack(sender, mavlink.MAV_MISSION_ACCEPTED)]  # our ACK was lost
            return []
        if sender != up.partner:
            return [self._ack(sender, mavlink.MAV_MISSION_DENIED)]
        up.last_rx = now
        if msg.seq < up.expect:  # a duplicate: ask again for what we need
            if now - up.last_request < self.DUPLICATE_HOLDOFF_S:
                return []
            return [self._request(now)]
        if msg.seq > up.expect:  # out of order: ignore, the re-request will come
            return []
        item = item_from_msg(msg)
        problem = self.validate(item)
        if problem is not None:
            self.upload = None  # the old mission stays
            self.events.append(f"{self.name} seq {msg.seq} rejected: {problem[1]}")
            return [self._ack(sender, problem[0])]
        up.items.append(item)
        if up.expect < up.count:
            return [self._request(now)]
        self.upload = None
        whole = self.validate_all(up.items) if self.validate_all is not None else None
        if whole is not None:  # the old one stays
            self.events.append(f"{self.name} seq {whole[0]} rejected: {whole[2]}")
            return [self._ack(sender, whole[1])]
        self._accepted = (sender, up.count)
        self._swap(up.items)
        self.events.append(f"{self.name} of {up.count} items accepted")
        return [self._ack(sender, mavlink.MAV_MISSION_ACCEPTED)]

    def tick(self, now: float) -> list[Message]:
        out = [m for other in self.others.values() for m in other.tick(now)]
        return out + self._tick(now)

    def _tick(self, now: float) -> list[Message]:
        up = self.upload
        if up is None:
            return []
        if now - up.last_rx >= self.GIVE_UP_S:
            self.upload = None  # abandoned: the old mission stays
            self.events.append(f"{self.name} upload timed out; previous one kept")
            return [self._ack(up.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED)]
        if now - up.last_request >= self.REREQUEST_S:
            return [self._request(now)]
        return []

    #: message kind -> its handler, called as handler(self, msg, sender, now)
    _HANDLERS: ClassVar[dict[str, _ServerHandler]] = {
        "MISSION_COUNT": _on_count,
        "MISSION_ITEM_INT": _on_item,
        "MISSION_ITEM": _on_item,
        "MISSION_REQUEST_LIST": _on_request_list,
        "MISSION_REQUEST_INT": _on_request,
        "MISSION_REQUEST": _on_request,
        "MISSION_CLEAR_ALL": _on_clear_all,
        "MISSION_SET_CURRENT": _on_set_current,
    }


# --------------------------------------------------------------------------- service side


class MissionTransferError(RuntimeError):
    """A mission operation failed; `result` is the MAV_MISSION_RESULT when the vehicle said."""

    def __init__(self, message: str, result: int | None = None, seq: int | None = None) -> None:
        super().__init__(f"{message} ({result_name(result)})" if result is not None else message)
        self.result = result
        #: an upload's item the vehicle rejected (the last it asked for), None if not known
        self.seq = seq


class MissionClient:
    """The service's side: one operation at a time (upload, download, clear, set current)."""

    TIMEOUT_S = 1.5  # spec: default client timeout
    ITEM_TIMEOUT_S = 0.25  # spec: per item
    RETRIES = 5  # spec
    ITEM_RETRIES = 10  # per downloaded item (see the module docstring)
    DUPLICATE_HOLDOFF_S = 0.05  # as MissionServer's: a request repeated sooner is an echo

    def __init__(
        self,
        system: int = 255,
        component: int = 190,
        target: tuple[int, int] = (1, 1),
        mission_type: int = MISSION,
    ) -> None:
        self.system, self.component = system, component
        self.target = target
        self.mission_type = mission_type  # MISSION, FENCE or RALLY (ALL: clear only)
        self.op: str | None = None
        self.done = False
        self.error: MissionTransferError | None = None
        self.items: list[MissionItem] = []  # download result
        self._upload: list[MissionItem] = []
        self._last: Message | None = None
        self._deadline = 0.0
        self._retries = 0
        self._count = 0
        self._final_sent = False
        self._verifying = False
        self._answered: tuple[int, float] = (-1, -math.inf)  # (seq, time) of our last item sent
        self.retransmissions = 0

    # -- starting operations
    def _start(self, op: str, msg: Message, now: float, timeout: float | None = None) -> list:
        self.op, self.done, self.error = op, False, None
        self._retries = 0
        return self._send(msg, now, timeout)

    def _send(self, msg: Message, now: float, timeout: float | None = None) -> list[Message]:
        self._last = msg
        self._deadline = now + (self.TIMEOUT_S if timeout is None else timeout)
        return [msg]

    def upload(self, items: Sequence[MissionItem], now: float) -> list[Message]:
        self._upload = [replace(i, seq=k, current=k == 0) for k, i in enumerate(items)]
        self._final_sent = self._verifying = False
        self._answered = (-1, -math.inf)
        t = self.target
        return self._start(
            "upload",
            mavlink.MAVLink_mission_count_message(t[0], t[1], len(self._upload), self.mission_type),
            now,
        )

    def download(self, now: float) -> list[Message]:
        self.items = []
        t = self.target
        return self._start(
            "download",
            mavlink.MAVLink_mission_request_list_message(t[0], t[1], self.mission_type),
            now,
        )

    def clear(self, now: float) -> list[Message]:
        t = self.target
        return self._start(
            "clear", mavlink.MAVLink_mission_clear_all_message(t[0], t[1], self.mission_type), now
        )

    def set_current(self, seq: int, now: float) -> list[Message]:
        t = self.target
        self._count = seq
        return self._start(
            "set_current",
            mavlink.MAVLink_command_long_message(
                t[0], t[1], mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 0, seq, 0, 0, 0, 0, 0, 0
            ),
            now,
        )

    def _finish(self, error: MissionTransferError | None = None) -> list[Message]:
        self.done, self.error = True, error
        self._last = None
        return []

    # -- incoming
    def handle(self, msg: Message, now: float) -> list[Message]:
        if self.op is None or self.done or not self._from_partner(msg):
            return []
        kind = msg.get_type()
        if self.op == "upload" and not self._verifying:
            return self._upload_handle(kind, msg, now)
        if self.op == "download" or self._verifying:
            return self._download_handle(kind, msg, now)
        if self.op == "clear":
            return self._clear_handle(kind, msg)
        if self.op == "set_current":
            return self._set_current_handle(kind, msg)
        return []

    def _from_partner(self, msg: Message) -> bool:
        """From the vehicle we talk to, about its mission, and for us (or for everyone)."""
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self.target:
            return False
        if getattr(msg, "target_system", self.system) not in (0, self.system):
            return False
        if getattr(msg, "target_component", self.component) not in (0, self.component):
            return False  # for another component of our system (e.g. a second client on 255)
        return getattr(msg, "mission_type", MISSION) == self.mission_type

    def _clear_handle(self, kind: str, msg: Message) -> list[Message]:
        if kind != "MISSION_ACK":
            return []
        if msg.type == mavlink.MAV_MISSION_ACCEPTED:
            return self._finish()
        return self._finish(MissionTransferError("clear refused", msg.type))

    def _set_current_handle(self, kind: str, msg: Message) -> list[Message]:
        if kind != "COMMAND_ACK" or msg.command != mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            return []
        if msg.result == mavlink.MAV_RESULT_ACCEPTED:
            return self._finish()
        return self._finish(MissionTransferError(f"set current refused: MAV_RESULT {msg.result}"))

    def _upload_handle(self, kind: str, msg: Message, now: float) -> list[Message]:
        t = self.target
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if not 0 <= msg.seq < len(self._upload):
                return []
            if self._answered[0] == msg.seq and now - self._answered[1] < self.DUPLICATE_HOLDOFF_S:
                return []  # the link's echo of a request we have just answered
            self._answered = (msg.seq, now)
            self._retries = 0
            self._final_sent = msg.seq == len(self._upload) - 1
            conv = item_to_int_msg if kind == "MISSION_REQUEST_INT" else item_to_float_msg
            current = msg.seq == 0 and self.mission_type == MISSION
            return self._send(conv(self._upload[msg.seq], t, current, self.mission_type), now)
        if kind == "MISSION_ACK":
            if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                if self._final_sent or not self._upload:
                    return self._finish()
                return []  # an ACK for someone else's transfer, or a stale one
            seq = self._answered[0] if self._answered[0] >= 0 else None
            where = "" if seq is None else f" at item {seq}"
            return self._finish(MissionTransferError(f"upload rejected{where}", msg.type, seq))
        return []

    def _download_handle(self, kind: str, msg: Message, now: float) -> list[Message]:
        t = self.target
        if kind == "MISSION_COUNT" and self._count_pending():
            self._count = msg.count
            self._retries = 0
            if msg.count == 0:  # acknowledged like any download (QGC and MAVSDK do)
                return [
                    _ack(t, mavlink.MAV_MISSION_ACCEPTED, self.mission_type),
                    *self._download_done(now),
                ]
            return self._request_item(0, now)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and not self._count_pending():
            if msg.seq != len(self.items):
                return []  # a duplicate or out of order: the pending request stands
            self.items.append(item_from_msg(msg))
            self._retries = 0
            if len(self.items) == self._count:
                out = [_ack(t, mavlink.MAV_MISSION_ACCEPTED, self.mission_type)]
                return out + self._download_done(now)
            return self._request_item(len(self.items), now)
        if kind == "MISSION_ACK" and msg.type != mavlink.MAV_MISSION_ACCEPTED:
            return self._finish(MissionTransferError("download refused", msg.type))
        return []

    def _count_pending(self) -> bool:
        return self._last is not None and self._last.get_type() == "MISSION_REQUEST_LIST"

    def _request_item(self, seq: int, now: float) -> list[Message]:
        t = self.target
        req = mavlink.MAVLink_mission_request_int_message(t[0], t[1], seq, self.mission_type)
        return self._send(req, now, self.ITEM_TIMEOUT_S)

    def _download_done(self, now: float) -> list[Message]:
        if self._verifying:
            # we asked because the final ACK never came: is what the vehicle holds ours?
            self._verifying = False
            if same_items(self.items, self._upload):
                return self._finish()
            return self._finish(
                MissionTransferError("upload unconfirmed: the vehicle holds a different mission")
            )
        return self._finish()

    # -- time
    def tick(self, now: float) -> list[Message]:
        if self.op is None or self.done or self._last is None or now < self._deadline:
            return []
        item_wait = self._last.get_type() == "MISSION_REQUEST_INT" and (
            self.op == "download" or self._verifying
        )
        limit = self.ITEM_RETRIES if item_wait else self.RETRIES
        if self._retries >= limit:
            if self.op == "upload" and self._final_sent and not self._verifying:
                # the final ACK is lost, or the vehicle never answered it: look, don't guess
                self._verifying = True
                self._retries = 0
                self.items = []
                t = self.target
                return self._send(
                    mavlink.MAVLink_mission_request_list_message(t[0], t[1], self.mission_type), now
                )
            return self._finish(
                MissionTransferError(f"{self.op} timed out: no answer from system {self.target[0]}")
            )
        self._retries += 1
        self.retransmissions += 1
        timeout = self.ITEM_TIMEOUT_S if item_wait else self.TIMEOUT_S
        return self._send(self._last, now, timeout)
