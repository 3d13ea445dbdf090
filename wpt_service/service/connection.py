"""The service's connection to a vehicle: open a link, find the vehicle, run exchanges.

The protocols themselves are socket-free state machines (`MissionClient`, `CommandClient` in
`wpt_service.wire`); `run_exchange` only feeds one the link's messages and a clock's time.
Every wait here is on an injected `Clock` (the system's by default).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol, TypeVar

from wpt_service.links.link import SPIN_S, SYSTEM_CLOCK, Clock, Link
from wpt_service.links.registry import LinkOptions, open_transport
from wpt_service.wire.codec import LinkError, MavCodec, Message, mavlink
from wpt_service.wire.contract import GCS_COMPONENT, GCS_SYSTEM
from wpt_service.wire.keyfiles import unsigned_exposure
from wpt_service.wire.mission_protocol import MissionClient, MissionTransferError
from wpt_service.wire.missions import MissionItem
from wpt_service.wire.statustext import StatusTexts

#: wpt's own identity on the link: not QGroundControl's or MAVProxy's 255:190, nor MAVSDK's
#: 245:190, so a vehicle can tell wpt from the ground stations beside it (`--system-id`,
#: `--component-id` change it). Component 191 is MAVLink's MAV_COMP_ID_ONBOARD_COMPUTER: wpt
#: plays the vehicle's guidance computer.

log = logging.getLogger("wpt")


class VehicleNotFoundError(RuntimeError):
    """No HEARTBEAT from a vehicle within the timeout."""


def open_link(
    url: str,
    signing_key: bytes | None = None,
    system: int = GCS_SYSTEM,
    zenoh_config: str | None = None,
    service: bool = False,
    component: int = GCS_COMPONENT,
    wait: str = "spin",
    session: Any = None,
) -> Link:
    """A Link for a vehicle URL: udpout:HOST:PORT, udpin:HOST:PORT (pymavlink's syntax) or
    zenoh[:ID], each transport found through links/registry.py.

    zenoh[:ID] reaches vehicle ID (default 1) over Eclipse Zenoh, on `session` if given (a
    fleet's one session per process; the link does not close it), else on a session of its
    own; `service` declares the liveliness token of the service controlling it. `wait`: how
    the link's owner waits for datagrams (Link.wait).
    """
    codec = MavCodec(system, component, signing_key)
    options = LinkOptions(zenoh_config=zenoh_config, service=service, session=session)
    transport = open_transport(url, options)
    warning = unsigned_exposure(getattr(transport, "exposure", None), signing_key is not None)
    if warning is not None:
        log.warning("%s", warning)
    return Link(transport, codec, wait=wait)


def gcs_heartbeat() -> Message:
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
    )


def wait_heartbeat(
    link: Link,
    timeout: float = 10.0,
    on_wait: Callable[[float, str | None], None] | None = None,
    clock: Clock = SYSTEM_CLOCK,
) -> tuple[int, int]:
    """The (system, component) of the first vehicle heard (see find_vehicle)."""
    msg = find_vehicle(link, timeout, on_wait, clock)
    return msg.get_srcSystem(), msg.get_srcComponent()


def _silence(link: Link) -> str:
    """What a heartbeat wait that nobody refused can tell of why nothing answered: frames
    that came but failed MAVLink 2 signing, or, with nothing at all, what usually causes it."""
    stats = link.codec.stats
    signed = link.codec.mav.signing.sign_outgoing
    if stats.bad_signature:
        return (
            f": {stats.bad_signature} frames came whose signature does not check with "
            "--signing-key (the vehicle signs with another key, or not at all)"
        )
    if stats.received or stats.bad_frames:
        return ""
    if signed:
        return (
            ": nothing came back (a vehicle that signs with another key ignores every frame "
            "we send: check that --signing-key is the vehicle's; or no vehicle serves that "
            "address)"
        )
    return (
        ": nothing came back (a vehicle that signs its MAVLink ignores a client without its "
        "key: --signing-key FILE; or no vehicle serves that address)"
    )


def find_vehicle(
    link: Link,
    timeout: float = 10.0,
    on_wait: Callable[[float, str | None], None] | None = None,
    clock: Clock = SYSTEM_CLOCK,
) -> Message:
    """Announce ourselves and wait for a vehicle's HEARTBEAT; returns it.

    A vehicle over udpout only learns our address from what we send, so we send a HEARTBEAT
    every second while we wait. `on_wait(elapsed, why)` is called once a second (progress
    text); `why` is what the transport knows of nobody answering (nothing listens at the
    UDP port, no Zenoh peer), else None. The wait goes on even so: a vehicle may still be
    starting (a container stack); the timeout's error says it too.
    """
    start = clock.now()
    next_hb = start
    why: str | None = None
    while True:
        now = clock.now()
        if now - start > timeout:
            told = f": {why}" if why is not None else _silence(link)
            raise VehicleNotFoundError(f"no HEARTBEAT from a vehicle within {timeout:.0f} s{told}")
        if now >= next_hb:
            link.send(gcs_heartbeat())
            # ask for a HEARTBEAT now rather than wait up to a second for the next one
            link.send(
                mavlink.MAVLink_command_long_message(
                    0,
                    0,
                    mavlink.MAV_CMD_REQUEST_MESSAGE,
                    0,
                    mavlink.MAVLINK_MSG_ID_HEARTBEAT,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                )
            )
            if now - start >= 1.0:
                now_why = link.transport.unreachable()  # since the last second's
                why = now_why or why
                if on_wait is not None:
                    on_wait(now - start, now_why)
            next_hb += 1.0
        for msg, peer in link.receive(min(0.1, max(0.0, next_hb - now))):
            if (
                msg.get_type() == "HEARTBEAT"
                and msg.type != mavlink.MAV_TYPE_GCS
                and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID  # not a camera etc.
                and msg.get_srcSystem() != 0
            ):
                link.lock(peer)  # udpin: this address is the vehicle from now on
                return msg


def request_message(
    link: Link, target: tuple[int, int], name: str, timeout: float = 1.5
) -> Message | None:
    """MAV_CMD_REQUEST_MESSAGE for message `name`, resent every 0.5 s; the message or None."""
    msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
    end = time.monotonic() + timeout
    next_send = 0.0
    while time.monotonic() < end:
        if time.monotonic() >= next_send:
            link.send(
                mavlink.MAVLink_command_long_message(
                    target[0],
                    target[1],
                    mavlink.MAV_CMD_REQUEST_MESSAGE,
                    0,
                    msg_id,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                )
            )
            next_send = time.monotonic() + 0.5
        for msg, _ in link.receive(0.05):
            if msg.get_type() == name and msg.get_srcSystem() == target[0]:
                return msg
    return None


class Exchange(Protocol):
    """A socket-free protocol client (MissionClient, CommandClient)."""

    op: str | None
    done: bool

    @property
    def error(self) -> Exception | None: ...

    def handle(self, msg: Message, now: float) -> list[Message]: ...

    def tick(self, now: float) -> list[Message]: ...


E = TypeVar("E", bound=Exchange)


def run_exchange(
    link: Link,
    client: E,
    first: Sequence[Message],
    timeout: float = 60.0,
    other: Callable[[Message], None] | None = None,
    clock: Clock = SYSTEM_CLOCK,
) -> E:
    """Drive `client` on `clock` until its exchange ends; raise its error if any. `other`
    sees every message received meanwhile (the caller's telemetry keeps flowing)."""
    for m in first:
        link.send(m)
    start = clock.now()
    last_rx = start
    while not client.done:
        now = clock.now()
        if now - start > timeout:
            raise MissionTransferError(f"{client.op} did not finish within {timeout:.0f} s")
        for m in client.tick(now):
            link.send(m)
        # poll without sleeping while the vehicle is answering (a transfer is a ping-pong of
        # small datagrams: waking from select costs more than the work); sleep when it is quiet
        batch = link.receive(link.poll_timeout(now - last_rx >= SPIN_S, 0.005))
        if batch:
            last_rx = now
        for msg, _ in batch:
            for m in client.handle(msg, clock.now()):
                link.send(m)
            if other is not None:
                other(msg)
    if client.error is not None:
        raise client.error
    return client


run_mission_operation = run_exchange  # the name the mission commands use


# mission_type: MAV_MISSION_TYPE_MISSION (0), _FENCE (1), _RALLY (2); clear also _ALL (255)


#: s a rejected upload waits for the vehicle's STATUSTEXT saying why (it may follow the NACK)
REJECTION_TEXT_WAIT_S = 0.3


def upload(
    link: Link, target: tuple[int, int], items: Sequence[MissionItem], mission_type: int = 0
) -> None:
    """Upload `items`; a rejection's MissionTransferError carries the item (its seq) and
    what the vehicle said of it meanwhile (its STATUSTEXT, if any)."""
    client = MissionClient(link.codec.system, link.codec.component, target, mission_type)
    said: list[str] = []
    texts = StatusTexts()

    def listen(msg: Message) -> None:
        if msg.get_type() == "STATUSTEXT" and msg.get_srcSystem() == target[0]:
            text = texts.feed(msg)
            if text is not None:
                said.append(text)

    try:
        run_mission_operation(link, client, client.upload(items, time.monotonic()), other=listen)
    except MissionTransferError as exc:
        if exc.result is None:
            raise
        end = time.monotonic() + REJECTION_TEXT_WAIT_S  # the reason may follow the NACK
        while not said and time.monotonic() < end:
            for msg, _ in link.receive(0.02):
                listen(msg)
        if not said:
            raise
        told = MissionTransferError(f"{exc}; the vehicle says: {said[-1]}", seq=exc.seq)
        told.result = exc.result
        raise told from None


def download(link: Link, target: tuple[int, int], mission_type: int = 0) -> list[MissionItem]:
    client = MissionClient(link.codec.system, link.codec.component, target, mission_type)
    run_mission_operation(link, client, client.download(time.monotonic()))
    return client.items


def clear(link: Link, target: tuple[int, int], mission_type: int = 0) -> None:
    client = MissionClient(link.codec.system, link.codec.component, target, mission_type)
    run_mission_operation(link, client, client.clear(time.monotonic()))


__all__ = [
    "LinkError",
    "VehicleNotFoundError",
    "clear",
    "download",
    "open_link",
    "request_message",
    "run_mission_operation",
    "upload",
    "wait_heartbeat",
]
