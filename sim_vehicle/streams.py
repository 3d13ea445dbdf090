"""The simulated vehicle's telemetry schedule: which stream is due when, and who asked.

A stream's interval is the vehicle's default (``DEFAULT_INTERVALS``, ODOMETRY at the vehicle's
rate, the ``SR_*`` parameters) unless a live requester asked otherwise with
MAV_CMD_SET_MESSAGE_INTERVAL (MAVLink's message interval protocol,
https://mavlink.io/en/services/message_interval.html). Time is the vehicle's (s); nothing here
has a clock, a socket or a message of its own.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

from wpt_service.wire.codec import mavlink

#: Default telemetry intervals in seconds of vehicle time (ODOMETRY follows --rate).
DEFAULT_INTERVALS = {
    "ATTITUDE": 0.1,
    "LOCAL_POSITION_NED": 0.1,
    "GLOBAL_POSITION_INT": 0.2,
    "ACTUATOR_CONTROL_TARGET": 0.1,
    "SYS_STATUS": 1.0,
    "MISSION_CURRENT": 1.0,
    "HOME_POSITION": 5.0,
    "GPS_GLOBAL_ORIGIN": 5.0,
}
#: Each stream's phase, in steps: stream k is first due k steps after it starts (modulo its
#: interval), so that the 10 Hz streams of a 50 Hz vehicle fall on different steps rather
#: than all on one. Sent together (ATTITUDE, LOCAL_POSITION_NED, ACTUATOR_CONTROL_TARGET and
#: GLOBAL_POSITION_INT, whose geodesy costs ~0.2 ms), they made every fifth step of a fleet's
#: vehicle ~0.4 ms longer and the vehicles after it late: at 32 vehicles in one `wpt-sim
#: --fleet`, the services' state-to-setpoint p99 was 4.3-4.9 ms with one phase, 2.0-2.5 ms
#: with these (benchmarks/bench_fleet.py).
STREAM_PHASES = {"ODOMETRY": 0, **{name: k for k, name in enumerate(DEFAULT_INTERVALS, 1)}}

MIN_INTERVAL_US = 1e3  # SET_MESSAGE_INTERVAL: at most 1 kHz ...
MAX_INTERVAL_US = 3.6e9  # ... and at least once an hour; anything else is DENIED
REQUEST_TIMEOUT_S = 10.0  # s of vehicle time: a silent requester's stream rates lapse
MAX_REQUESTERS = 64  # senders remembered for their stream requests (a silent one's place freed)

Sender = tuple[int, int]  # (system id, component id)


class StreamSchedule:
    """Each stream's interval and next due time, from the defaults and the live requesters'
    wishes. `clock` reads the vehicle time now (s): the vehicle's own state, never a wall
    clock."""

    def __init__(self, dt: float, clock: Callable[[], float], odometry: bool = True) -> None:
        self.dt, self.clock = dt, clock
        # ODOMETRY first: in lockstep the controller starts on it while the rest is encoded
        #: the default schedule (--rate, the SR_* parameters), for streams nobody asked about
        self.intervals: dict[str, float] = {"ODOMETRY": dt, **DEFAULT_INTERVALS}
        if not odometry:  # ArduPilot sends none
            del self.intervals["ODOMETRY"]
        #: SET_MESSAGE_INTERVAL per stream and per requester (system, component); None: off
        self.requests: dict[str, dict[Sender, float | None]] = {}
        self.heard: dict[Sender, float] = {}  # vehicle time each sender last spoke
        self._next_due: dict[str, float] = {}
        self._effective: dict[str, float] = dict(self.intervals)
        self._next_lapse = math.inf  # vehicle time the earliest wish can lapse
        self._below_default = False  # a stream slower than its default (see reschedule)

    def note_sender(self, sender: Sender, now: float) -> bool:
        """`sender` spoke at vehicle time `now`; False if it is not remembered (MAX_REQUESTERS
        live ones already: its stream wishes do not count)."""
        if sender not in self.heard and len(self.heard) >= MAX_REQUESTERS:
            # only a sender silent past REQUEST_TIMEOUT_S makes room: a live client, however
            # quiet, keeps its place (and its wishes) whatever the number of newcomers
            for s in [s for s in self.heard if not self.live(s)]:
                del self.heard[s]
            if len(self.heard) >= MAX_REQUESTERS:
                return False
        back = not self.live(sender)
        self.heard[sender] = now
        if back and self._below_default:  # a client (again): the default schedule is its wish
            self.reschedule()
        return True

    def request(self, sender: Sender, name: str, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL's param2 for stream `name` from `sender`: the
        MAV_RESULT to answer. Spec: -1 disables, 0 restores the default, else the interval
        in us; each requester's wish is its own (see `stream_intervals`)."""
        if sender not in self.heard:  # MAX_REQUESTERS live clients already
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        wishes = self.requests.setdefault(name, {})
        if interval_us == -1:
            wishes[sender] = None
        elif interval_us == 0:
            wishes.pop(sender, None)
        elif MIN_INTERVAL_US <= interval_us <= MAX_INTERVAL_US:
            wishes[sender] = interval_us * 1e-6
        else:
            return mavlink.MAV_RESULT_DENIED
        self.reschedule()
        return mavlink.MAV_RESULT_ACCEPTED

    def set_default(self, name: str, hz: float) -> None:
        """The default rate of stream `name` (an SR_* parameter); 0 Hz: off."""
        if hz == 0:
            self.intervals.pop(name, None)
        else:
            self.intervals[name] = 1.0 / hz
        self.reschedule()

    def live(self, sender: Sender) -> bool:
        """Heard within REQUEST_TIMEOUT_S (vehicle time): its stream wishes stand."""
        return self.clock() - self.heard.get(sender, -math.inf) <= REQUEST_TIMEOUT_S

    def stream_intervals(self) -> dict[str, float]:
        """The interval each stream is sent at, s. One link serves every client (one socket,
        or Zenoh's shared keys), so a stream carries the fastest rate any live client wants:
        a client asking for less cannot slow another's stream (wpt run's ODOMETRY stays at
        its rate whatever a ground station asks), and a live client that asked nothing about
        a stream wants its default schedule. A client is live while heard within
        REQUEST_TIMEOUT_S (its wishes lapse after); with no live wish the default holds; when
        every live client wished a stream "off", it stops (a fleet's `wpt run` declines the
        telemetry it never reads: a ground station watching the same vehicle still gets it)."""
        out: dict[str, float] = {}
        clients = [s for s in self.heard if self.live(s)]
        for name in {**self.intervals, **self.requests}:
            wishes = self.requests.get(name, {})
            live = [v for s, v in wishes.items() if self.live(s)]
            default = self.intervals.get(name)
            if default is not None and (not live or any(c not in wishes for c in clients)):
                live.append(default)  # nobody asked, or someone live did not: the default
            on = [v for v in live if v is not None]
            if on:
                out[name] = min(on)
        # ODOMETRY first: in lockstep the controller starts on it while the rest is encoded
        return dict(sorted(out.items(), key=lambda kv: kv[0] != "ODOMETRY"))

    def reschedule(self) -> None:
        """Forget lapsed wishes, settle every stream's interval, and note when the earliest
        remaining wish can lapse (a sender heard later only moves that later)."""
        for name, wishes in self.requests.items():
            self.requests[name] = {s: v for s, v in wishes.items() if self.live(s)}
        # every client's lapse counts: a silent one's default wish goes with it
        senders = [s for s in self.heard if self.live(s)] if self.requests else []
        self._next_lapse = min(
            (self.heard.get(s, -math.inf) + REQUEST_TIMEOUT_S for s in senders), default=math.inf
        )
        effective = self.stream_intervals()
        # some stream slower than its default (or off): a new client would change that
        self._below_default = any(
            effective.get(name, math.inf) > v + 1e-12 for name, v in self.intervals.items()
        )
        for name in set(effective) | set(self._effective):
            if effective.get(name) != self._effective.get(name):
                self._next_due.pop(name, None)
        self._effective = effective

    def due(self) -> Iterator[str]:
        """The streams whose interval has elapsed now, each at its phase (STREAM_PHASES),
        ODOMETRY first; yielded one at a time, so that the caller builds and sends each
        before the next is decided."""
        t = self.clock()
        if t > self._next_lapse:
            self.reschedule()  # a requester fell silent: its wishes lapse
        for name, interval in list(self._effective.items()):
            due = self._next_due.get(name)
            if due is None:  # the stream (re)starts: at its phase (STREAM_PHASES)
                due = self._next_due[name] = t + (STREAM_PHASES.get(name, 0) * self.dt) % interval
            if t + 1e-9 >= due:
                # keep the phase: no drift, no burst after a pause
                nxt = due + interval
                self._next_due[name] = nxt if nxt > t else t + interval
                yield name
