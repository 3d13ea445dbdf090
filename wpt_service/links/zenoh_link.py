"""Eclipse Zenoh transport: MAVLink 2 frames (pymavlink-encoded) as Zenoh payloads.

The same `Transport` interface as UDP, so the mission protocol, commands, telemetry, signing
and the controller run unchanged over Zenoh. Zenoh adds addressable keys and presence.

Key expressions (version chunk `v1`, then the vehicle id):

| key | what |
|---|---|
| `wpt/v1/vehicle/<id>/tx/<MSG>` | frames from the vehicle, one key per message name |
|  | (`.../tx/ODOMETRY` for the state only, `.../tx/**` for everything) |
| `wpt/v1/vehicle/<id>/rx` | frames into the vehicle, from every client |
| `wpt/v1/vehicle/<id>/alive` | liveliness token of the vehicle process |
| `wpt/v1/service/<id>/alive` | liveliness token of the service controlling vehicle `<id>` |

Quality of service per stream: telemetry (ODOMETRY, ATTITUDE, positions, actuator state,
HEARTBEAT, SYS_STATUS, DEBUG_VECT) and actuator setpoints are latest-value data:
CongestionControl.DROP, express, priority REAL_TIME for ODOMETRY and setpoints, DATA for the
rest. Commands, acknowledgements, mission traffic and STATUSTEXT must not be lost:
CongestionControl.BLOCK, reliable, priority INTERACTIVE_HIGH.

Every sample carries the encoding `application/mavlink2`; a sample with another encoding is
dropped and counted, as is any payload the MAVLink codec cannot decode.

Configuration is Zenoh's own JSON5 (`--zenoh-config FILE`: endpoints, mode, TLS/mTLS,
user/password, ACLs). Without a file: peer mode, multicast scouting off, loopback endpoints
only: the vehicle listens on tcp/127.0.0.1:7447, clients connect to it. The low-latency
profile in config/zenoh/ trades the priority lanes for one thread hand-off less per message.
"""

from __future__ import annotations

import functools
import json
import os
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import zenoh

from wpt_service.wire.codec import LinkError, Peer
from wpt_service.wire.keyfiles import check_zenoh_secrets

if TYPE_CHECKING:
    from wpt_service.links.link import Transport
    from wpt_service.links.registry import LinkOptions

PREFIX = "wpt/v1"
ENCODING = "application/mavlink2"
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
PRESENCE_QUERY_S = 0.3  # s a liveliness query for the vehicles present waits for answers
LATEST_VALUE = frozenset(
    {
        "ODOMETRY",
        "ATTITUDE",
        "LOCAL_POSITION_NED",
        "GLOBAL_POSITION_INT",
        "ACTUATOR_CONTROL_TARGET",
        "SYS_STATUS",
        "HEARTBEAT",
        "DEBUG_VECT",
        "SET_ACTUATOR_CONTROL_TARGET",
    }
)
REAL_TIME = frozenset({"ODOMETRY", "SET_ACTUATOR_CONTROL_TARGET"})
WAKE_ENCODING = "application/x-wpt-wake"  # session-local wake-ups (never leave the process)
CHANNEL_CAPACITY = 4096  # samples buffered between receive() calls
#: Give the CPU to other runnable threads between polls. Zenoh's own threads (socket reader,
#: tx pipeline) must run for a sample to reach the channel; on a 2-core machine two spinning
#: processes starved them: 17 % of lockstep round trips took 1-14 ms, 0.1-1.7 % with the yield.
_yield_cpu = getattr(os, "sched_yield", lambda: time.sleep(0))


def vehicle_key(vehicle_id: str, *parts: str) -> str:
    return "/".join((PREFIX, "vehicle", vehicle_id, *parts))


def service_key(vehicle_id: str) -> str:
    return "/".join((PREFIX, "service", vehicle_id, "alive"))


#: A MAVLink 2 frame is at most 280 bytes (10 header + 255 payload + 2 CRC + 13 signature);
#: every sample carries one. Larger samples are dropped and counted.
MAX_FRAME_BYTES = 280
#: Zenoh's own reassembly cap on our sessions (its default: 1 GiB)
MAX_MESSAGE_BYTES = 65536
ZENOH_DEFAULT_MAX_MESSAGE = 1 << 30


def make_config(
    config_file: str | Path | None = None,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    mode: str = "peer",
) -> zenoh.Config:
    """Zenoh's own JSON5 file if given; otherwise loopback-only peer defaults."""
    if config_file is not None:
        try:
            conf = zenoh.Config.from_file(str(config_file))
        except Exception as exc:
            raise LinkError(
                f"{config_file}: not a usable Zenoh config: {_zenoh_reason(exc)}"
            ) from None
        check_zenoh_secrets(config_file, lambda key: _config_value(conf, key))
        return _bounded(conf)
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    for key, endpoints in (("listen", listen or ["tcp/127.0.0.1:0"]), ("connect", connect or [])):
        try:
            conf.insert_json5(f"{key}/endpoints", json.dumps(endpoints))
        except Exception as exc:  # zenoh.ZError, with Rust source paths in its text
            raise LinkError(
                f"{key} endpoint {', '.join(endpoints)}: {_zenoh_reason(exc)} "
                "(expected e.g. tcp/127.0.0.1:7447)"
            ) from None
    return _bounded(conf)


#: Batches queued per priority lane of a link for the latest-value streams (Zenoh's default
#: is 2). Their samples are sent with CongestionControl.DROP, which drops a sample that finds
#: the lane's batches busy for `wait_before_drop` (1 ms): under a fleet's load on two cores,
#: a pipeline thread that is not scheduled for 1 ms lost states (measured, 16 vehicles
#: through one router: 8 to 32 control instants without a state per 30 s with 2 batches,
#: 0 with 16; benchmarks/bench_fleet.py). Lazily allocated: memory only when queued.
LATEST_VALUE_QUEUE = 16
ZENOH_DEFAULT_QUEUE = 2
_LATEST_VALUE_LANES = ("real_time", "data")


def config_exposure(conf: zenoh.Config) -> str | None:
    """The endpoints of a configuration that reach beyond this host (listen and connect,
    TCP, TLS, UDP, QUIC, ...), and multicast scouting if on; None: loopback alone."""
    far: list[str] = []
    mode = _config_value(conf, "mode") or "peer"
    for key in ("listen/endpoints", "connect/endpoints"):
        if key.startswith("listen") and mode == "client":
            continue  # a client listens on nothing
        value = _config_value(conf, key)
        endpoints = value.get(mode) if isinstance(value, dict) else value  # per mode, or one
        for e in endpoints if isinstance(endpoints, list) else []:
            host = str(e).partition("/")[2].partition("#")[0].rpartition(":")[0]
            if host.strip("[]") not in ("localhost", "::1") and not host.startswith("127."):
                far.append(str(e))
    if _config_value(conf, "scouting/multicast/enabled") is not False:  # unset: Zenoh's on
        far.append("multicast scouting")
    return ", ".join(dict.fromkeys(far)) or None


def _config_value(conf: zenoh.Config, key: str) -> object:
    """A key's value in a loaded configuration; None where unset or unknown to this Zenoh."""
    try:
        return json.loads(conf.get_json(key))
    except Exception:  # zenoh.ZError: a key this version does not have
        return None


def _bounded(conf: zenoh.Config) -> zenoh.Config:
    """Our defaults where the config keeps Zenoh's (a file that sets its own value keeps it):
    cap the size of a message Zenoh reassembles from the link (its default is 1 GiB, so a
    peer could make us buffer gigabytes), and LATEST_VALUE_QUEUE batches for the lanes our
    latest-value streams use."""
    key = "transport/link/rx/max_message_size"
    if json.loads(conf.get_json(key)) == ZENOH_DEFAULT_MAX_MESSAGE:
        conf.insert_json5(key, str(MAX_MESSAGE_BYTES))
    for lane in _LATEST_VALUE_LANES:
        key = f"transport/link/tx/queue/size/{lane}"
        if json.loads(conf.get_json(key)) == ZENOH_DEFAULT_QUEUE:
            conf.insert_json5(key, str(LATEST_VALUE_QUEUE))
    return conf


def _zenoh_reason(exc: Exception) -> str:
    """The human part of a zenoh error: its message without Rust source locations."""
    import re

    text = str(exc)
    m = re.search(r'msg: "([^"]*)"', text)
    if m:
        text = m.group(1)
    return re.sub(r" at /\S+\.rs:\d+\.?", "", text).strip()


def open_session(conf: zenoh.Config) -> zenoh.Session:
    try:
        return zenoh.open(conf)
    except Exception as exc:
        reason = _zenoh_reason(exc)
        if "Address already in use" in reason:
            reason += (
                " (another wpt-sim --zenoh or a Zenoh router listens there: stop it, or give "
                "--zenoh-config FILE with other listen endpoints, docs/sitl.md)"
            )
        raise LinkError(f"cannot open a Zenoh session: {reason}") from None


def _qos(topic: str) -> dict:
    if topic in LATEST_VALUE:
        prio = zenoh.Priority.REAL_TIME if topic in REAL_TIME else zenoh.Priority.DATA
        return dict(congestion_control=zenoh.CongestionControl.DROP, express=True, priority=prio)
    return dict(
        congestion_control=zenoh.CongestionControl.BLOCK,
        priority=zenoh.Priority.INTERACTIVE_HIGH,
        reliability=zenoh.Reliability.RELIABLE,
    )


class _Waker:
    """Ends a blocking `Handler.recv()` at a deadline: zenoh-python's recv() has no timeout,
    so this thread publishes a session-local sample to the blocked subscriber when the armed
    deadline passes. It sleeps on a condition variable otherwise, and needs the GIL only when
    it fires, that is while the owner is blocked and the GIL free."""

    def __init__(self, publisher: zenoh.Publisher) -> None:
        self._pub = publisher
        self.nonce = os.urandom(16)  # a wake-up's payload: anything else is a foreign sample
        self._cond = threading.Condition()
        self._deadline: float | None = None  # armed deadline (time.monotonic)
        self._until: float | None = None  # what the thread sleeps toward; None: no deadline
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="zenoh-waker", daemon=True)
        self._thread.start()

    def arm(self, deadline: float) -> None:
        with self._cond:
            self._deadline = deadline
            if self._until is None or deadline < self._until:
                self._cond.notify()

    def disarm(self) -> None:
        with self._cond:
            self._deadline = None

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(timeout=1.0)

    def _run(self) -> None:
        while True:
            with self._cond:
                if self._closed:
                    return
                deadline, now = self._deadline, time.monotonic()
                if deadline is None:
                    self._until = None
                    self._cond.wait()
                    continue
                if deadline > now:
                    self._until = deadline
                    self._cond.wait(deadline - now)
                    continue
                self._deadline = self._until = None
            # outside the lock: a full channel blocks put() until the owner takes a sample,
            # and the owner takes the lock (disarm) right after it does
            self._pub.put(self.nonce)


class ZenohTransport:
    """One side of a vehicle's Zenoh interface: role "vehicle" (the simulator) or "client".

    Samples are taken from a Zenoh FIFO channel by the caller's thread, not handed to a
    Python callback: callbacks run on Zenoh's threads and need the GIL, which a busy caller
    holds (measured: 5.5 ms round trips with a callback and a polling caller, against
    0.15 ms). receive(0) takes what waits and yields the CPU (a caller expecting an answer
    polls with it); receive(timeout) blocks in the channel's recv(), which releases the GIL
    and wakes on the next sample or on the `_Waker` at the timeout. (Sleeping in 0.5 ms
    slices instead made real-time states 0.3 ms later than over UDP.) With `spin` off
    (Link.wait "block") samples come by callback into a queue that receive() blocks on.
    """

    supports_polling = True
    #: waking a receiver blocked in recv() takes one more thread hand-off than over UDP:
    #: a loop expecting an answer (the simulator after a state) polls for it instead
    poll_for_answers = True

    def __init__(
        self,
        session: zenoh.Session,
        vehicle_id: str,
        role: str,
        token_key: str | None = None,
        owns_session: bool = True,
    ) -> None:
        if role not in ("vehicle", "client"):
            raise ValueError(f"role must be 'vehicle' or 'client', not {role!r}")
        self.session, self.vehicle_id, self.role = session, vehicle_id, role
        #: close() closes the session too (False: the process's one session, shared by a fleet)
        self.owns_session = owns_session
        #: where peers beyond this host reach the session (None: loopback alone), as its
        #: configuration says (config_exposure); set by whoever made the session
        self.exposure: str | None = None
        self.bad_encoding = 0
        self.oversized = 0  # samples larger than one MAVLink 2 frame: dropped, counted
        self.overflow = 0  # samples dropped because CHANNEL_CAPACITY were waiting (block mode)
        #: message names (a key's last chunk) dropped on arrival, undecoded: what the owner
        #: never reads (Link.skip); counted in `skipped`
        self.ignore: frozenset[str] = frozenset()
        self.skipped = 0
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._listen = (
            vehicle_key(vehicle_id, "rx")
            if role == "vehicle"
            else vehicle_key(vehicle_id, "tx", "**")
        )
        self._spin = True
        #: called (on a Zenoh thread) after each sample is queued in block mode: a fleet's
        #: one loop waits on every transport at once (ZenohWaiter)
        self.doorbell: Callable[[], None] | None = None
        self._queue: queue.SimpleQueue[zenoh.Sample] | None = None
        self._sub: zenoh.Subscriber | None = self._subscribe()  # None: fed (`feed`)
        self._waker: _Waker | None = None  # made when a spinning receive first blocks
        if token_key is None and role == "vehicle":
            token_key = vehicle_key(vehicle_id, "alive")
        self._token = session.liveliness().declare_token(token_key) if token_key else None

    @property
    def spin(self) -> bool:
        """True (Link.wait "spin"): samples wait in a FIFO channel that a polling caller
        takes from without the GIL being needed on Zenoh's side. False ("block"): a callback
        puts them in a queue that receive() blocks on (no waker thread, no polling)."""
        return self._spin

    @spin.setter
    def spin(self, on: bool) -> None:
        if on != self._spin and self._sub is not None:  # a fed transport stays fed
            self._spin = on
            self._sub.undeclare()
            self._sub = self._subscribe()

    def feed(self) -> None:
        """From now on samples come from a `ZenohFleetWaiter`'s one subscription (`deliver`)
        rather than from a subscription of this transport's own; receive() blocks on them."""
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None
        self._spin = False
        self._queue = queue.SimpleQueue()

    def deliver(self, sample: zenoh.Sample, name: str | None = None) -> bool:
        """A sample for this transport (fed by a ZenohFleetWaiter; `name`: its key's last
        chunk, if the caller has it); False when skipped or dropped for want of room
        (counted)."""
        q = self._queue
        if q is None or (self.ignore and self._ignored(sample, name)):
            return False
        if q.qsize() >= CHANNEL_CAPACITY:
            self.overflow += 1
            return False
        q.put(sample)
        return True

    def _subscribe(self) -> zenoh.Subscriber:
        if self._spin:
            self._queue = None
            return self.session.declare_subscriber(
                self._listen, zenoh.handlers.FifoChannel(CHANNEL_CAPACITY)
            )
        q: queue.SimpleQueue[zenoh.Sample] = queue.SimpleQueue()
        self._queue = q

        def on_sample(sample: zenoh.Sample) -> None:  # on a Zenoh thread: short
            if self.ignore and self._ignored(sample):
                return
            if q.qsize() < CHANNEL_CAPACITY:
                q.put(sample)
                if self.doorbell is not None:
                    self.doorbell()
            else:
                self.overflow += 1

        return self.session.declare_subscriber(self._listen, on_sample)

    def _make_waker(self) -> _Waker:
        wake_key = vehicle_key(self.vehicle_id, "rx" if self.role == "vehicle" else "tx/_wake")
        return _Waker(
            self.session.declare_publisher(
                wake_key,
                encoding=zenoh.Encoding(WAKE_ENCODING),
                allowed_destination=zenoh.Locality.SESSION_LOCAL,
            )
        )

    def _ignored(self, sample: zenoh.Sample, name: str | None = None) -> bool:
        if name is None:
            name = str(sample.key_expr).rpartition("/")[2]
        if name in self.ignore:
            self.skipped += 1
            return True
        return False

    def _take(self, sample: zenoh.Sample, out: list[tuple[bytes, Peer]]) -> None:
        if self.ignore and self._queue is None and self._ignored(sample):
            return
        if len(sample.payload) > MAX_FRAME_BYTES:  # one MAVLink 2 frame per sample: no more
            self.oversized += 1
            return
        encoding = str(sample.encoding)
        if encoding == ENCODING:
            out.append((sample.payload.to_bytes(), ("zenoh", str(sample.key_expr))))
        elif (
            encoding != WAKE_ENCODING
            or self._waker is None
            or sample.payload.to_bytes() != self._waker.nonce
        ):
            self.bad_encoding += 1  # not a MAVLink 2 frame (nor our wake-up): dropped, counted

    def _publisher(self, topic: str) -> zenoh.Publisher:
        key = topic if self.role == "vehicle" else ("express" if topic in LATEST_VALUE else "")
        pub = self._publishers.get(key)
        if pub is None:
            if self.role == "vehicle":
                where = vehicle_key(self.vehicle_id, "tx", topic or "UNKNOWN")
            else:
                where = vehicle_key(self.vehicle_id, "rx")
            pub = self.session.declare_publisher(
                where, encoding=zenoh.Encoding(ENCODING), **_qos(topic)
            )
            self._publishers[key] = pub
        return pub

    def send(self, data: bytes, topic: str = "") -> None:
        self._publisher(topic).put(data)

    def send_to(self, data: bytes, peer: Peer, topic: str = "") -> None:
        self.send(data, topic)  # Zenoh routes by key, not by address

    def receive(self, timeout: float) -> list[tuple[bytes, Peer]]:
        if self._queue is not None:
            return self._receive_blocking(self._queue, timeout)
        out: list[tuple[bytes, Peer]] = []
        deadline = time.monotonic() + timeout
        sub = self._sub
        assert sub is not None  # only a fed transport has none, and it has a queue
        while True:
            sample = sub.try_recv()
            while sample is not None:
                self._take(sample, out)
                sample = sub.try_recv()
            if out:
                return out
            if self.spin:  # also when polled with timeout 0: the caller's loop is a spin too
                _yield_cpu()
            now = time.monotonic()
            if now >= deadline:
                return out
            if self._waker is None:
                self._waker = self._make_waker()
            self._waker.arm(deadline)
            sample = sub.recv()  # blocks without the GIL: a sample, or the waker's
            self._waker.disarm()
            self._take(sample, out)

    def _receive_blocking(
        self, q: queue.SimpleQueue[zenoh.Sample], timeout: float
    ) -> list[tuple[bytes, Peer]]:
        """Block on the queue until a sample or the timeout, then take what waits."""
        out: list[tuple[bytes, Peer]] = []
        try:
            sample = q.get(timeout=timeout) if timeout > 0 else q.get_nowait()
        except queue.Empty:
            return out
        while True:
            self._take(sample, out)
            try:
                sample = q.get_nowait()
            except queue.Empty:
                break
        return out

    def unreachable(self) -> str | None:
        """For a wait's progress: 'no Zenoh router or peer connected' while the session has
        none (its connect endpoints unreachable, or nobody listening), and, connected, that
        no vehicle of this id has its liveliness token on the network (with those that do)."""
        try:
            info = self.session.info
            if not (list(info.routers_zid()) or list(info.peers_zid())):
                return (
                    "no Zenoh router or peer connected: is one listening where this session "
                    f"connects (--zenoh-config; default {DEFAULT_ENDPOINT})?"
                )
            if self.role == "vehicle":
                return None
            present = self.vehicles_present()
        except zenoh.ZError:
            return None
        if self.vehicle_id in present:
            return None
        others = ", ".join(sorted(present)) if present else "none"
        return f"no vehicle {self.vehicle_id} on the Zenoh network (vehicles present: {others})"

    def vehicles_present(self, timeout: float = PRESENCE_QUERY_S) -> set[str]:
        """The ids of the vehicles whose liveliness token the network holds now."""
        found: set[str] = set()
        for reply in self.session.liveliness().get(vehicle_key("*", "alive"), timeout=timeout):
            sample = reply.ok  # None: an error reply, which names no vehicle
            if sample is not None:
                found.add(str(sample.key_expr).split("/")[-2])
        return found

    def close(self) -> None:
        if self._waker is not None:
            self._waker.close()
        for pub in self._publishers.values():
            pub.undeclare()
        if self._sub is not None:
            self._sub.undeclare()
        if self._token is not None:
            self._token.undeclare()
        if self.owns_session:
            self.session.close()


class ZenohWaiter:
    """One blocking wait over many Zenoh transports in block mode (a fleet served by one
    loop): each added transport rings a shared doorbell with its key as a sample arrives;
    `wait` returns the keys with samples waiting (each is then read with receive(0)).
    `add` and `remove` belong to the waiting thread; `wake` (any thread) ends a wait early."""

    _WAKE = object()

    def __init__(self, transports: list[ZenohTransport] | tuple = ()) -> None:
        self._bell: queue.SimpleQueue[object] = queue.SimpleQueue()
        self._transports: dict[object, ZenohTransport] = {}
        for i, t in enumerate(transports):
            self.add(i, t)

    def add(self, key: object, transport: Transport) -> None:
        if not isinstance(transport, ZenohTransport):
            raise TypeError(
                f"a ZenohWaiter waits on Zenoh transports, not {type(transport).__name__}"
            )
        transport.spin = False
        transport.doorbell = functools.partial(self._bell.put, key)
        self._transports[key] = transport

    def remove(self, key: object) -> None:
        t = self._transports.pop(key, None)
        if t is not None:
            t.doorbell = None

    def wake(self) -> None:
        self._bell.put(self._WAKE)

    def wait(self, timeout: float) -> list:
        try:
            first = self._bell.get(timeout=timeout) if timeout > 0 else self._bell.get_nowait()
        except queue.Empty:
            return []
        ready = [first]
        while True:
            try:
                key = self._bell.get_nowait()
            except queue.Empty:
                break
            if key not in ready:
                ready.append(key)
        return [k for k in ready if k is not self._WAKE and k in self._transports]

    def close(self) -> None:
        for key in list(self._transports):
            self.remove(key)


class ZenohFleetWaiter:
    """One wait over a fleet's transports on one session (all clients or all vehicles),
    through one subscription.

    Every vehicle's frames (`wpt/v1/vehicle/*/tx/**`; the vehicles' side: every vehicle's
    input, `wpt/v1/vehicle/*/rx`) wait in one FIFO channel, which the
    waiting thread blocks on without the GIL; it hands each sample to its vehicle's transport
    (`ZenohTransport.feed`/`deliver`), whose own thread may be blocked on it (a vehicle in
    setup), and returns the keys of the added ones with samples waiting. No Python runs on
    Zenoh's threads, so a burst of states is taken by the loop while it works, rather than
    by a callback per sample taking the GIL from it (measured, 16 vehicles: the service's
    CPU 39 % of a core against 45 % with callbacks, p99 0.82 against 0.97 ms). recv() has no
    timeout: a thread publishes a session-local tick every `tick_s` (the wait's resolution),
    and `wake` publishes one at once. Wait from one thread, from the transports' creation
    on: a fed transport hears only what this waiter hands it."""

    def __init__(self, transports: list[ZenohTransport], tick_s: float) -> None:
        if not transports:
            raise ValueError("a ZenohFleetWaiter needs the fleet's transports")
        session, role = transports[0].session, transports[0].role
        if any(t.session is not session or t.role != role for t in transports):
            raise ValueError("a ZenohFleetWaiter's transports share one session and one role")
        self._by_id = {t.vehicle_id: t for t in transports}
        for t in transports:
            t.feed()
        self._keys: dict[str, object] = {}
        # the fleet's side: clients hear every vehicle's tx, vehicles every vehicle's rx
        listen, tick = (
            (vehicle_key("*", "tx", "**"), vehicle_key("_tick", "tx", "_tick"))
            if role == "client"
            else (vehicle_key("*", "rx"), vehicle_key("_tick", "rx"))
        )
        self._sub = session.declare_subscriber(listen, zenoh.handlers.FifoChannel(CHANNEL_CAPACITY))
        self._tick = session.declare_publisher(
            tick,
            encoding=zenoh.Encoding(WAKE_ENCODING),
            allowed_destination=zenoh.Locality.SESSION_LOCAL,
        )
        self._tick_lock = threading.Lock()  # a Publisher is not for two threads at once
        self._closed = threading.Event()
        self._ticker = threading.Thread(
            target=self._run_ticker, args=(tick_s,), name="zenoh-tick", daemon=True
        )
        self._ticker.start()

    def _run_ticker(self, tick_s: float) -> None:
        while not self._closed.wait(tick_s):
            self.wake()

    def add(self, key: object, transport: Transport) -> None:
        if not isinstance(transport, ZenohTransport) or transport.vehicle_id not in self._by_id:
            raise TypeError("a ZenohFleetWaiter waits on the transports it was made with")
        self._keys[transport.vehicle_id] = key

    def remove(self, key: object) -> None:
        for vid, k in list(self._keys.items()):
            if k == key:
                del self._keys[vid]

    def wake(self) -> None:
        with self._tick_lock:
            if not self._closed.is_set():  # after close: nothing to wake
                self._tick.put(b"")

    def _hand_out(self, sample: zenoh.Sample, ready: list) -> None:
        parts = str(sample.key_expr).split("/")
        t = self._by_id.get(parts[3]) if len(parts) > 3 else None
        if t is not None and t.deliver(sample, parts[-1]):
            key = self._keys.get(t.vehicle_id)
            if key is not None and key not in ready:
                ready.append(key)

    def wait(self, timeout: float) -> list:
        """The added transports' keys with samples waiting: what waits now, else what the
        next sample or tick brings (`timeout` > 0: at most ~tick_s late; 0: no wait)."""
        ready: list = []
        sample = self._sub.try_recv()
        if sample is None and timeout > 0:
            sample = self._sub.recv()  # without the GIL: a sample, a tick or a wake
        while sample is not None:
            self._hand_out(sample, ready)
            sample = self._sub.try_recv()
        return ready

    def close(self) -> None:
        with self._tick_lock:
            self._closed.set()
        self._ticker.join(timeout=1.0)
        self._tick.undeclare()
        self._sub.undeclare()


def open_zenoh(url: str, options: LinkOptions) -> ZenohTransport:
    """The registry's opener (links/registry.py) for zenoh[:ID]: vehicle ID (default 1), on
    the options' session if given (not closed with the link), else on a session of its own;
    a service declares its liveliness token."""
    from wpt_service.wire.contract import vehicle_id_ok

    vehicle_id = url.partition(":")[2] or "1"
    if url.partition(":")[0] != "zenoh" or not vehicle_id_ok(vehicle_id):
        raise LinkError(f"connection {url!r}: the vehicle id must be letters, digits, - or _")
    session, owns = options.session, options.session is None
    exposure = None
    if owns:
        conf = make_config(options.zenoh_config, connect=[DEFAULT_ENDPOINT])
        exposure = config_exposure(conf)
        session = open_session(conf)
    token = service_key(vehicle_id) if options.service else None
    t = ZenohTransport(session, vehicle_id, "client", token_key=token, owns_session=owns)
    t.exposure = exposure
    return t
