"""The simulated vehicle's telemetry schedule: which stream is due when, and who asked.

A stream's interval is the vehicle's default (``DEFAULT_INTERVALS``, ODOMETRY at the vehicle's
rate, the ``SR_*`` parameters) unless a live requester asked otherwise with
MAV_CMD_SET_MESSAGE_INTERVAL (MAVLink's message interval protocol,
https://mavlink.io/en/services/message_interval.html). Time is the vehicle's (s); nothing here
has a clock, a socket or a message of its own.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Iterator
from typing import NamedTuple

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
#: where a requester is: a peer the transport can tell apart (a UDP address), or None for a
#: link every client shares (Zenoh's keys, an in-memory pair): each has its own schedule
LinkId = Hashable | None
Requester = tuple[LinkId, Sender]
_DEFAULT = ("default",)  # the audience key of a stream's default schedule


class Delivery(NamedTuple):
    """Who a due stream goes to: `only` these links (None among them: every peer of a shared
    link), or, with `only` None, every peer but those in `exclude`, which have a schedule of
    their own for it (None in `exclude`: the shared link has one, so nobody else is left)."""

    only: frozenset[LinkId] | None
    exclude: frozenset[LinkId] = frozenset()

    @property
    def shared(self) -> bool:
        """Does it reach the peers of a shared link (all of them, who cannot be told apart)?"""
        if self.only is not None:
            return None in self.only
        return None not in self.exclude


EVERYONE = Delivery(None)


class StreamSchedule:
    """Each stream's interval and next due time, per link, from the defaults and the live
    requesters' wishes. A requester's SET_MESSAGE_INTERVAL changes what its own link receives
    and nothing else, as PX4 and ArduPilot keep their links apart: over UDP each peer address
    is a link (the stream goes to it alone at its rate), over a shared link (Zenoh) every
    client is on one. `clock` reads the vehicle time now (s): the vehicle's own state, never a
    wall clock."""

    def __init__(self, dt: float, clock: Callable[[], float], odometry: bool = True) -> None:
        self.dt, self.clock = dt, clock
        # ODOMETRY first: in lockstep the controller starts on it while the rest is encoded
        #: the default schedule (--rate, the SR_* parameters), for streams nobody asked about
        self.intervals: dict[str, float] = {"ODOMETRY": dt, **DEFAULT_INTERVALS}
        if not odometry:  # ArduPilot sends none
            del self.intervals["ODOMETRY"]
        #: SET_MESSAGE_INTERVAL per stream and per requester (link, sender); None: off
        self.requests: dict[str, dict[Requester, float | None]] = {}
        self.heard: dict[Requester, float] = {}  # vehicle time each requester last spoke
        #: vehicle time a requester on the link was last refused (the table full): a client
        #: nobody remembers is on it, and it wants the default schedule
        self.overflow: dict[LinkId, float] = {}
        self._next_due: dict[tuple[str, object], float] = {}
        self._effective: dict[tuple[str, object], float] = {
            (name, _DEFAULT): v for name, v in self.intervals.items()
        }
        self._delivery: dict[tuple[str, object], Delivery] = {}
        self._next_lapse = math.inf  # vehicle time the earliest wish can lapse
        self._below_default: set[LinkId] = set()  # links with a stream slower than its default

    def note_sender(self, sender: Sender, now: float, link: LinkId = None) -> bool:
        """`sender` spoke on `link` at vehicle time `now`; False if it is not remembered
        (MAX_REQUESTERS live ones already: its stream wishes do not count, and its link keeps
        the default schedule for it)."""
        key = (link, sender)
        if key not in self.heard and len(self.heard) >= MAX_REQUESTERS:
            # only a requester silent past REQUEST_TIMEOUT_S makes room: a live client,
            # however quiet, keeps its place (and its wishes) whatever the number of newcomers
            for r in [r for r in self.heard if not self.live(r)]:
                del self.heard[r]
            if len(self.heard) >= MAX_REQUESTERS:
                fresh = not self._overflowing(link)
                if len(self.overflow) >= MAX_REQUESTERS and link not in self.overflow:
                    del self.overflow[next(iter(self.overflow))]  # the oldest
                self.overflow[link] = now
                if fresh and link in self._below_default:
                    self.reschedule()  # an unknown client wants the default back
                return False
        back = not self.live(key)
        self.heard[key] = now
        if back and link in self._below_default:  # a client (again): the default is its wish
            self.reschedule()
        return True

    def request(self, sender: Sender, name: str, interval_us: float, link: LinkId = None) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL's param2 for stream `name` from `sender` on `link`:
        the MAV_RESULT to answer. Spec: -1 disables, 0 restores the default, else the
        interval in us; each requester's wish is its own (see `stream_intervals`)."""
        key = (link, sender)
        if key not in self.heard:  # MAX_REQUESTERS live clients already
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        wishes = self.requests.setdefault(name, {})
        if interval_us == -1:
            wishes[key] = None
        elif interval_us == 0:
            wishes.pop(key, None)
        elif MIN_INTERVAL_US <= interval_us <= MAX_INTERVAL_US:
            wishes[key] = interval_us * 1e-6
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

    def live(self, requester: Requester) -> bool:
        """Heard within REQUEST_TIMEOUT_S (vehicle time): its stream wishes stand."""
        return self.clock() - self.heard.get(requester, -math.inf) <= REQUEST_TIMEOUT_S

    def _overflowing(self, link: LinkId) -> bool:
        return self.clock() - self.overflow.get(link, -math.inf) <= REQUEST_TIMEOUT_S

    def stream_intervals(self, link: LinkId = None) -> dict[str, float]:
        """The interval each stream reaches `link` at, s. On a link, a stream carries the
        fastest rate any of its live clients wants: a client asking for less cannot slow
        another's stream (wpt run's ODOMETRY stays at its rate whatever a ground station on
        the same link asks), and a live client that asked nothing about a stream wants its
        default schedule, as does one the full table could not remember. A client is live
        while heard within REQUEST_TIMEOUT_S (its wishes lapse after); with no live wish the
        default holds; when every live client of the link wished a stream "off", it stops
        there (a fleet's `wpt run` declines the telemetry it never reads: a ground station
        watching the same vehicle still gets it). Another link's wishes change nothing."""
        out: dict[str, float] = {}
        clients = [r for r in self.heard if r[0] == link and self.live(r)]
        unknown = self._overflowing(link)
        for name in {**self.intervals, **self.requests}:
            wishes = {r: v for r, v in self.requests.get(name, {}).items() if r[0] == link}
            live = [v for r, v in wishes.items() if self.live(r)]
            default = self.intervals.get(name)
            if default is not None and (
                not live or unknown or any(c not in wishes for c in clients)
            ):
                live.append(default)  # nobody asked, or someone live did not: the default
            on = [v for v in live if v is not None]
            if on:
                out[name] = min(on)
        # ODOMETRY first: in lockstep the controller starts on it while the rest is encoded
        return dict(sorted(out.items(), key=lambda kv: kv[0] != "ODOMETRY"))

    def reschedule(self) -> None:
        """Forget lapsed wishes, settle every link's streams (the default schedule for every
        peer but those with their own), and note when the earliest remaining wish can lapse
        (a requester heard later only moves that later)."""
        for name, wishes in self.requests.items():
            self.requests[name] = {r: v for r, v in wishes.items() if self.live(r)}
        self.overflow = {k: t for k, t in self.overflow.items() if self._overflowing(k)}
        wishing = {r[0] for wishes in self.requests.values() for r in wishes}
        # every client's lapse counts on a link with wishes: a silent one's default goes too
        times = [t for r, t in self.heard.items() if r[0] in wishing and self.live(r)]
        times += [t for k, t in self.overflow.items() if k in wishing]
        self._next_lapse = min((t + REQUEST_TIMEOUT_S for t in times), default=math.inf)
        effective: dict[tuple[str, object], float] = {}
        own: dict[str, set[LinkId]] = {}  # per stream, the links with a schedule of their own
        self._below_default = set()
        per_link = {link: self.stream_intervals(link) for link in wishing}
        for link, got in per_link.items():
            for name in set(got) | set(self.intervals):
                mine, default = got.get(name), self.intervals.get(name)
                if mine == default:
                    continue
                own.setdefault(name, set()).add(link)
                if mine is not None:
                    effective[(name, link)] = mine
                if default is not None and (mine is None or mine > default + 1e-12):
                    self._below_default.add(link)
        for name, v in self.intervals.items():
            effective[(name, _DEFAULT)] = v
        # ODOMETRY first: in lockstep the controller starts on it while the rest is encoded
        effective = dict(sorted(effective.items(), key=lambda kv: kv[0][0] != "ODOMETRY"))
        self._delivery = {
            (name, key): Delivery(None, frozenset(own.get(name, ())))
            if key is _DEFAULT
            else Delivery(frozenset({key}))
            for name, key in effective
        }
        for key in set(effective) | set(self._effective):
            if effective.get(key) != self._effective.get(key):
                self._next_due.pop(key, None)
        self._effective = effective

    def due(self) -> Iterator[tuple[str, Delivery]]:
        """The streams whose interval has elapsed now, each at its phase (STREAM_PHASES),
        ODOMETRY first, with who they go to (a stream may be due for several audiences at
        once); yielded one at a time, so that the caller builds and sends each before the
        next is decided."""
        t = self.clock()
        if t > self._next_lapse:
            self.reschedule()  # a requester fell silent: its wishes lapse
        for key, interval in list(self._effective.items()):
            due = self._next_due.get(key)
            if due is None:  # the stream (re)starts: at its phase (STREAM_PHASES)
                phase = STREAM_PHASES.get(key[0], 0) * self.dt
                due = self._next_due[key] = t + phase % interval
            if t + 0.5 * self.dt >= due:  # due at this step, the nearest to its time
                # keep the phase: no drift, no burst after a pause
                nxt = due + interval
                self._next_due[key] = nxt if nxt > t else t + interval
                yield key[0], self._delivery.get(key, EVERYONE)
