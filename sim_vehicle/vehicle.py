"""The simulated vehicle's MAVLink behaviour, with no sockets and no clock of its own.

`SimVehicle` owns the plant, the mission server, the mode and the telemetry schedule. The
caller (see `sim_vehicle.server`) feeds it messages and the time and sends what it returns.

Identity: system 1, component 1 (MAV_COMP_ID_AUTOPILOT1), MAV_TYPE_SUBMARINE,
MAV_AUTOPILOT_GENERIC. Modes (HEARTBEAT custom_mode, set with MAV_CMD_DO_SET_MODE and
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):

| custom_mode | name | meaning |
|---|---|---|
| 64 | HOLD | thrust zero, fins neutral (the start-up mode) |
| 65 | OFFBOARD | actuator setpoints from SET_ACTUATOR_CONTROL_TARGET are honoured when armed |
| 66 | FAILSAFE | no valid setpoint for SETPOINT_TIMEOUT_S: thrust zero, fins neutral; leave it
  only by a fresh hand-over (DO_SET_MODE to OFFBOARD) |

Actuator setpoints: SET_ACTUATOR_CONTROL_TARGET, group_mlx 0, controls normalised to [-1, 1]:
controls[0] = propeller rpm / max rpm, controls[1] = rudder / max angle, controls[2] =
dive planes / max angle. The actual actuator state is published the same way in
ACTUATOR_CONTROL_TARGET. The vehicle clips whatever it is sent to its own limits.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np

from sim_vehicle.setpoints import make_sink
from wpt_service.core.environment_models import SeaState
from wpt_service.core.inner_loops import InnerGains, inner_gains
from wpt_service.core.kinematics import rotation
from wpt_service.core.model import ActuatorCommand, Vehicle, top_speed
from wpt_service.core.perturbed_loop import Perturbations
from wpt_service.core.plant import Environment, PlantState, step
from wpt_service.core.sensors import NavigationFeed
from wpt_service.wire import param_encoding
from wpt_service.wire.autopilots import PROFILES, AutopilotProfile
from wpt_service.wire.autopilots.profile import ACTUATORS
from wpt_service.wire.codec import Message, mavlink
from wpt_service.wire.contract import (
    VEHICLE_SENSORS,
    VEHICLE_SENSORS_HEALTH,
    controls_from_command,
    odometry_message,
)
from wpt_service.wire.fence import (
    MISSION_TYPE_FENCE,
    MISSION_TYPE_RALLY,
    Envelope,
    Fence,
    fence_from_items,
    fence_item_problem,
    fence_items_problem,
    fence_range_problem,
    rally_item_problem,
    rally_items_problem,
)
from wpt_service.wire.geodesy import DEFAULT_ORIGIN, from_ned, range_problem, to_ned
from wpt_service.wire.mission_commands import FLOWN_TO, Item, VehicleEnvelope, vehicle_problem
from wpt_service.wire.mission_protocol import MissionServer
from wpt_service.wire.missions import MissionItem, item_problem

SETPOINT_TIMEOUT_S = 1.0  # s of vehicle time, as PX4's offboard loss timeout COM_OF_LOSS_T
#: a pause longer than this (vehicle s) ends a run of setpoints (PX4's pre-OFFBOARD stream)
STREAM_GAP_S = 0.5
FIRMWARE_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255  # 0.1.0 release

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
MSG_IDS = {
    name: getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
    for name in [*DEFAULT_INTERVALS, "ODOMETRY", "HEARTBEAT", "AUTOPILOT_VERSION"]
}
MSG_NAMES = {v: k for k, v in MSG_IDS.items()}


#: Stream-rate parameters: name -> (stream, maximum rate in Hz); 0 Hz switches it off
STREAM_PARAMS = {
    "SR_ATTITUDE": ("ATTITUDE", 100.0),
    "SR_LOCAL_POS": ("LOCAL_POSITION_NED", 100.0),
    "SR_GLOBAL_POS": ("GLOBAL_POSITION_INT", 100.0),
    "SR_ACTUATORS": ("ACTUATOR_CONTROL_TARGET", 100.0),
    "SR_SYS_STATUS": ("SYS_STATUS", 10.0),
}
#: The vehicle's tunables (PARAM_* protocol): name -> (default, min, max, meaning). Float32.
PARAMS = {
    "FS_SETPOINT_T": (SETPOINT_TIMEOUT_S, 0.2, 10.0, "s without a setpoint in OFFBOARD: FAILSAFE"),
    **{
        name: (1 / DEFAULT_INTERVALS[stream], 0.0, hi, f"Hz, {stream} (0: off)")
        for name, (stream, hi) in STREAM_PARAMS.items()
    },
}


def _param_name(raw: object) -> str:
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    return text.split("\0")[0]


MIN_INTERVAL_US = 1e3  # SET_MESSAGE_INTERVAL: at most 1 kHz ...
MAX_INTERVAL_US = 3.6e9  # ... and at least once an hour; anything else is DENIED
REQUEST_TIMEOUT_S = 10.0  # s of vehicle time: a silent requester's stream rates lapse
MAX_REQUESTERS = 64  # senders remembered for their stream requests (a silent one's place freed)
_ACCEPTED, _DENIED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED
#: A command handler: (vehicle, COMMAND_LONG/_INT, param1, param2) -> the messages to send
_CommandHandler = Callable[["SimVehicle", Message, float | None, float | None], list[Message]]


def _sender(msg: Message) -> tuple[int, int]:
    return (msg.get_srcSystem(), msg.get_srcComponent())


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _whole(x: float | None, lo: int, hi: int) -> int | None:
    """A command parameter that must be a whole number in [lo, hi]; None if it is not."""
    if x is None or x != int(x) or not lo <= x <= hi:
        return None
    return int(x)


@dataclass
class VehicleCounters:
    setpoints: int = 0
    setpoints_ignored: int = 0  # not armed, not OFFBOARD, or non-finite
    handler_errors: int = 0  # messages whose handling raised (logged and dropped)
    commands_denied: int = 0  # COMMAND_ACK with DENIED or UNSUPPORTED
    replies_throttled: int = 0  # answers not sent: the asker exceeded its reply budget
    requesters_refused: int = 0  # senders not remembered: MAX_REQUESTERS live ones already
    backlog_dropped: int = 0  # received in a burst beyond server.MAX_BACKLOG: not answered
    params_refused: int = 0  # PARAM_SET out of range
    setpoints_foreign: int = 0  # setpoints from another than the controller holding OFFBOARD
    # wall seconds from publishing a state to receiving the setpoint that answers it
    answer_latency: list[float] = field(default_factory=list)
    unanswered: int = 0  # states not answered before the next step (once answers flow)
    commands: dict[int, int] = field(default_factory=dict)


class SimVehicle:
    """Plant + mission server + modes + telemetry, driven by the caller's clock."""

    def __init__(
        self,
        veh: Vehicle,
        env: Environment = Environment(),
        origin: tuple[float, float] = DEFAULT_ORIGIN,
        rate: float = 50.0,
        system: int = 1,
        component: int = 1,
        start: PlantState | None = None,
        perturb: Perturbations | None = None,
        profile: AutopilotProfile = PROFILES["wpt"],
        gains: InnerGains | None = None,
    ) -> None:
        self.veh, self.env, self.origin = veh, env, origin
        self.profile = profile
        self._twist_frame = profile.odometry_twist_frame or mavlink.MAV_FRAME_BODY_FRD
        #: what a setpoint does (the profile's message through its inner loops, if any)
        self.sink = make_sink(profile, veh, gains or inner_gains(veh))
        self.system, self.component = system, component
        self.dt = 1.0 / rate
        self.state = start if start is not None else PlantState()
        # the honest simulator (core/sensors.py, environment_models.py): the state telemetry
        # reports is the navigation solution (errors, latency); the sea may vary
        p = perturb or Perturbations()
        self.feed = NavigationFeed(p.navigation, self.dt, p.seed) if p.navigation.active else None
        varying = (p.current is not None and p.current.active) or (
            p.disturbance is not None and p.disturbance.active
        )
        self.sea = (
            SeaState(env.disturbance, env.current_ned, p.disturbance, p.current, self.dt, p.seed)
            if varying
            else None
        )
        self.seen: np.ndarray | None = None
        if self.feed is not None:
            self.seen = self.feed.observe(self.state.eta, self.state.nu)
        self.mission = MissionServer(system, component, validate=self._item_problem)
        self.top_speed = top_speed(veh)
        self.mission.on_change = self._mission_changed
        # the fence and the rally points: stored and swapped like the mission, each its own
        self.fence_server = MissionServer(
            system,
            component,
            validate=self._fence_item_problem,
            mission_type=MISSION_TYPE_FENCE,
            validate_all=fence_items_problem,
            name="fence",
        )
        self.rally_server = MissionServer(
            system,
            component,
            validate=self._rally_item_problem,
            mission_type=MISSION_TYPE_RALLY,
            validate_all=rally_items_problem,
            name="rally points",
        )
        self.mission.add_type(self.fence_server)
        self.mission.add_type(self.rally_server)
        self.fence_server.on_change = self._fence_changed
        self.fence = Fence()
        #: the geofence action's envelope: the uploaded fence and the vehicle file's max_depth
        self.envelope = Envelope(max_depth=veh.limits.max_depth)
        self.breach: str | None = None  # why the vehicle is outside its envelope now
        #: (vehicle time, s; depth, m) where the hull touched the seabed (env.seabed)
        self.grounded: tuple[float, float] | None = None
        self.breaches: list[dict[str, Any]] = []  # each breach that tripped the failsafe
        self.armed = False
        self.mode = profile.hold
        self.setpoint_time = -math.inf
        self.setpoint_stamp = -1  # the stamp of the state the last setpoint answers
        self._stream_since = -math.inf  # vehicle time the current run of setpoints began
        # ODOMETRY first: in lockstep the controller starts on it while the rest is encoded
        # the default schedule (--rate, the SR_* parameters), for streams nobody asked about
        self.intervals: dict[str, float] = {"ODOMETRY": self.dt, **DEFAULT_INTERVALS}
        if "ODOMETRY" not in profile.state_streams:  # ArduPilot sends none
            del self.intervals["ODOMETRY"]
        # SET_MESSAGE_INTERVAL per stream and per requester (system, component); None: off
        self.requests: dict[str, dict[tuple[int, int], float | None]] = {}
        self._heard: dict[tuple[int, int], float] = {}  # vehicle time each sender last spoke
        self._next_due: dict[str, float] = {}
        self._effective: dict[str, float] = dict(self.intervals)
        self._next_lapse = math.inf  # vehicle time the earliest wish can lapse
        self._below_default = False  # a stream slower than its default (see _reschedule)
        self.counters = VehicleCounters()
        self.params: dict[str, float] = {k: v[0] for k, v in PARAMS.items()}
        self.params["FS_SETPOINT_T"] = profile.setpoint_timeout_s
        self.controller: tuple[int, int] | None = None  # who holds OFFBOARD control
        self._pending: list[Message] = []  # event messages to send with the next telemetry
        self._last_current = 0

    # ------------------------------------------------------------------ helpers
    @property
    def t(self) -> float:
        return self.state.t

    @property
    def stamp(self) -> int:
        """time_usec of the current state, as published in ODOMETRY."""
        return round(self.state.t * 1e6)

    @property
    def answer_stamp(self) -> int:
        """The stamp a setpoint answering the current state carries: ODOMETRY's time_usec
        (SET_ACTUATOR_CONTROL_TARGET.time_usec), or time_boot_ms for the guided profiles'
        setpoints (SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED carry milliseconds)."""
        if self.profile.setpoint == ACTUATORS:
            return self.stamp
        return round(self.state.t * 1e3) & 0xFFFFFFFF

    @property
    def answered(self) -> bool:
        """Has the setpoint that answers the current state arrived?"""
        return self.setpoint_stamp == self.answer_stamp

    @property
    def flying(self) -> bool:
        """Armed and in the profile's control mode: setpoints drive the actuators."""
        return self.armed and self.mode == self.profile.control

    @property
    def setpoint(self) -> ActuatorCommand:
        """What the held setpoint asks of the actuators now (thrust zero when none)."""
        return self.sink.command(self.state, 0.0)

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> Message:
        return mavlink.MAVLink_statustext_message(severity, text[:50].encode())

    def _item_problem(self, item: MissionItem) -> tuple[int, str] | None:
        """The file readers' rules, then this vehicle's own: a speed it can reach, way-points
        inside its local frame."""
        problem = item_problem(item)
        if problem is not None:
            return problem
        return vehicle_problem(item, self._envelope())

    def _envelope(self) -> VehicleEnvelope:
        """What this vehicle allows of a mission (each command's own check, as the file
        readers make it): its top speed, its depth rating, its local frame about the origin."""

        def out_of_range(item: Item) -> str | None:
            n, e, _ = to_ned(item.lat, item.lon, item.alt, self.origin)
            return range_problem(n, e, "way-point", self.origin)  # a STATUSTEXT: 50 characters

        return VehicleEnvelope(
            self.top_speed, self.veh.limits.max_depth, self.veh.name, out_of_range
        )

    def _fence_item_problem(self, item: MissionItem) -> tuple[int, str] | None:
        problem = fence_item_problem(item)
        if problem is None and (text := fence_range_problem(item, self.origin)) is not None:
            return mavlink.MAV_MISSION_INVALID_PARAM5_X, text
        return problem

    def _rally_item_problem(self, item: MissionItem) -> tuple[int, str] | None:
        problem = rally_item_problem(item)
        if problem is None and (text := fence_range_problem(item, self.origin)) is not None:
            return mavlink.MAV_MISSION_INVALID_PARAM5_X, text
        return problem

    def _fence_changed(self) -> None:
        self.fence = fence_from_items(self.fence_server.mission)  # validated on upload
        self.envelope = Envelope(self.fence.local(self.origin), self.veh.limits.max_depth)

    def _check_envelope(self) -> list[Message]:
        """The geofence action, as an autopilot's: a breach in OFFBOARD (outside the fence, or
        deeper than the vehicle file's max_depth) switches to FAILSAFE (thrust zero, fins
        neutral, control free), with a STATUSTEXT; it is recorded for the report."""
        n, e, d = self.state.eta[0:3]
        self.breach = self.envelope.breach(n, e, d)
        if self.breach is None or not self.flying:
            return []
        p = self.profile
        self.mode = p.modes[p.failsafe_mode or p.hold_mode]
        self.controller = None
        self.sink.stop()
        self.breaches.append(
            {"t": self.t, "what": self.breach, "ned_m": [float(n), float(e), float(d)]}
        )
        return [self.statustext(f"BREACH {self.breach}: FAILSAFE", mavlink.MAV_SEVERITY_CRITICAL)]

    def _mission_changed(self) -> None:
        held = self.mission.mission
        if self.profile.home_at_item0 and held:
            # ArduPilot keeps its home in item 0, whatever was uploaded there
            home = MissionItem(
                0, 0, mavlink.MAV_CMD_NAV_WAYPOINT, lat=self.origin[0], lon=self.origin[1]
            )
            self.mission.mission = (home, *held[1:])
        self._last_current = self.mission.current  # a new mission: nothing of it was left
        self._pending.append(self.mission.mission_current())

    def command(self) -> ActuatorCommand:
        """What the actuators are asked for now (the mode decides)."""
        if self.flying:
            return self.sink.command(self.state, self.dt)
        return ActuatorCommand()

    # ------------------------------------------------------------------ physics
    def advance(self) -> list[Message]:
        """One plant step of dt (vehicle time); returns event messages (failsafe)."""
        out: list[Message] = []
        if self.flying and self.t - self.setpoint_time > self.params["FS_SETPOINT_T"]:
            out.append(self._setpoints_lost())
        if self.sea is not None:
            w, current = self.sea.next()
            self.env = Environment(w, current, self.env.seabed)
        if self.grounded is not None:  # resting on the seabed: time goes on, nothing moves
            self.state = replace(self.state, t=self.t + self.dt)
            return out
        self.state = step(self.state, self.command(), self.dt, self.veh, self.env)
        if self.state.eta[2] + self.veh.hull_height >= self.env.seabed:
            out.append(self._grounded())
        if self.feed is not None:
            self.seen = self.feed.observe(self.state.eta, self.state.nu)
        return out + self._check_envelope()

    def _grounded(self) -> Message:
        """The hull touched the seabed (core/sea.py): the vehicle stops there, thrust zero, out
        of control (the profile's failsafe or hold mode), and says so once."""
        t, depth = self.t, float(self.state.eta[2])
        self.grounded = (t, depth)
        self.state = replace(self.state, nu=(0.0,) * 6, rpm=0.0)
        p = self.profile
        self.mode = p.modes[p.failsafe_mode or p.hold_mode]
        self.controller = None
        self.sink.stop()
        text = f"grounded at t = {t:.1f} s, depth {depth:.1f} m"
        return self.statustext(text, mavlink.MAV_SEVERITY_CRITICAL)

    def _setpoints_lost(self) -> Message:
        """No setpoint for FS_SETPOINT_T in the control mode, as the profile's autopilot
        reacts: to its timeout mode with control free (wpt: FAILSAFE, a fresh hand-over takes
        it back; PX4: Hold), or, where that is the control mode itself (ArduSub's GUIDED),
        the target is dropped and the vehicle stops, in the mode, until the next setpoint."""
        p = self.profile
        lost = self.params["FS_SETPOINT_T"]
        text = p.timeout_text.format(lost=lost)
        self.sink.stop()
        if p.timeout_mode == p.control_mode:
            self.setpoint_time = math.inf  # said once: the next setpoint resumes
            return self.statustext(text)
        self.controller = None
        self.mode = p.modes[p.timeout_mode]
        return self.statustext(text, mavlink.MAV_SEVERITY_CRITICAL)

    # ------------------------------------------------------------------ messages in
    def handle(self, msg: Message, now: float, wall: float | None = None) -> list[Message]:
        """A message from a peer; `now` is the vehicle time (s), `wall` the clock the mission
        protocol's timeouts run on (a ground station's clock: real time; default `now`)."""
        kind = msg.get_type()
        self._note_sender(_sender(msg), now)
        if kind.startswith("MISSION_"):
            out = self.mission.handle(msg, now if wall is None else wall)
            out += self._drain_mission_events()
            return out
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            return self._on_command(msg)
        if kind == self.profile.setpoint:
            self._on_setpoint(msg)
        if kind.startswith("PARAM_"):
            return self._on_param(msg)
        return []

    # ------------------------------------------------------------------ parameters
    def _param_value(self, name: str) -> Message:
        index = list(PARAMS).index(name)
        return mavlink.MAVLink_param_value_message(
            name.encode(),
            float(self.params[name]),
            mavlink.MAV_PARAM_TYPE_REAL32,
            len(PARAMS),
            index,
        )

    def _on_param(self, msg: Message) -> list[Message]:
        """The parameter protocol (PARAM_REQUEST_LIST / _READ / _SET) over the vehicle's
        tunables (PARAMS); a SET out of range or of an unknown name is answered with the
        value that stands, as the protocol has no error message."""
        if getattr(msg, "target_system", 0) not in (0, self.system):
            return []
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            return [self._param_value(name) for name in PARAMS]
        name = _param_name(msg.param_id)
        if kind == "PARAM_REQUEST_READ":
            if msg.param_index >= 0:
                if msg.param_index >= len(PARAMS):
                    return []
                name = list(PARAMS)[msg.param_index]
            return [self._param_value(name)] if name in PARAMS else []
        if kind == "PARAM_SET" and name in PARAMS:
            _, lo, hi, _ = PARAMS[name]
            # the value as its param_type says, in this autopilot's encoding (an integer
            # type sets the REAL32 parameter to that integer)
            v = param_encoding.decode(msg.param_value, msg.param_type, self.profile.param_bytewise)
            if v is not None and math.isfinite(v) and lo <= v <= hi:
                self.params[name] = v
                self._apply_param(name)
            else:
                self.counters.params_refused += 1
            return [self._param_value(name)]
        return []

    def _apply_param(self, name: str) -> None:
        if name not in STREAM_PARAMS:
            return
        stream = STREAM_PARAMS[name][0]
        hz = self.params[name]
        if hz == 0:
            self.intervals.pop(stream, None)
        else:
            self.intervals[stream] = 1.0 / hz
        self._reschedule()

    def tick(self, wall: float) -> list[Message]:
        """Time-driven protocol work on the protocol clock (see `handle`): the mission
        server's re-requests every 0.25 s and its give-up after 5 s of silence, which frees
        an abandoned transfer."""
        out = self.mission.tick(wall)
        if out:
            out += self._drain_mission_events()
        return out

    def _drain_mission_events(self) -> list[Message]:
        events = [self.statustext(e) for e in self.mission.events]
        self.mission.events.clear()
        pending, self._pending = self._pending, []
        return events + pending

    def _on_setpoint(self, msg: Message) -> None:
        if msg.target_system not in (0, self.system):
            self.counters.setpoints_ignored += 1
            return
        if self.controller is not None and _sender(msg) != self.controller:
            self.counters.setpoints_foreign += 1  # OFFBOARD belongs to another controller
            return
        # PX4 takes setpoints in any mode (a stream must flow before OFFBOARD is accepted);
        # the others only while flying
        if not (self.flying or self.profile.prestream_s > 0) or not self.sink.take(msg):
            self.counters.setpoints_ignored += 1
            return
        if self.t - self.setpoint_time > STREAM_GAP_S:
            self._stream_since = self.t  # a new run of setpoints
        self.setpoint_time = self.t
        stamp = msg.time_usec if hasattr(msg, "time_usec") else msg.time_boot_ms
        self.setpoint_stamp = int(stamp)
        self.counters.setpoints += 1

    def _ack(self, msg: Message, result: int) -> Message:
        if result != mavlink.MAV_RESULT_ACCEPTED:
            self.counters.commands_denied += 1
        return mavlink.MAVLink_command_ack_message(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )

    def _on_command(self, msg: Message) -> list[Message]:
        """Every command addressed to us gets a COMMAND_ACK; parameters are checked before
        use (non-finite or out of range: MAV_RESULT_DENIED, the spec's answer to invalid
        parameters of a supported command)."""
        if msg.target_system not in (0, self.system):
            return []
        cmd = msg.command
        self.counters.commands[cmd] = self.counters.commands.get(cmd, 0) + 1
        # COMMAND_INT carries param5/6 as integers x, y: only params 1-4 are used here
        p1, p2 = _finite(msg.param1), _finite(msg.param2)
        handler = self._COMMANDS.get(cmd)
        if handler is None:
            return [self._ack(msg, mavlink.MAV_RESULT_UNSUPPORTED)]
        return handler(self, msg, p1, p2)

    # Command handlers: (msg, param1, param2 or None where not finite) -> ACK first, then any
    # answer or event
    def _cmd_request_message(
        self, msg: Message, p1: float | None, p2: float | None
    ) -> list[Message]:
        msg_id = _whole(p1, 0, 2**24 - 1)
        m = None if msg_id is None else self.message_by_id(msg_id)
        if m is None:
            return [self._ack(msg, _DENIED)]
        return [self._ack(msg, _ACCEPTED), m]

    def _cmd_autopilot_capabilities(
        self, msg: Message, p1: float | None, p2: float | None
    ) -> list[Message]:
        return [self._ack(msg, _ACCEPTED), self.autopilot_version()]

    def _cmd_set_message_interval(
        self, msg: Message, p1: float | None, p2: float | None
    ) -> list[Message]:
        msg_id = _whole(p1, 0, 2**24 - 1)
        name = None if msg_id is None else MSG_NAMES.get(msg_id)
        if name is None or name in ("HEARTBEAT", "AUTOPILOT_VERSION") or p2 is None:
            return [self._ack(msg, _DENIED)]
        if _sender(msg) not in self._heard:  # MAX_REQUESTERS live clients already
            return [self._ack(msg, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)]
        # spec: -1 disables, 0 restores the default, else the interval in us; each requester's
        # wish is its own (see `stream_intervals`)
        wishes = self.requests.setdefault(name, {})
        if p2 == -1:
            wishes[_sender(msg)] = None
        elif p2 == 0:
            wishes.pop(_sender(msg), None)
        elif MIN_INTERVAL_US <= p2 <= MAX_INTERVAL_US:
            wishes[_sender(msg)] = p2 * 1e-6
        else:
            return [self._ack(msg, _DENIED)]
        self._reschedule()
        return [self._ack(msg, _ACCEPTED)]

    def _note_sender(self, sender: tuple[int, int], now: float) -> None:
        if sender not in self._heard and len(self._heard) >= MAX_REQUESTERS:
            # only a sender silent past REQUEST_TIMEOUT_S makes room: a live client, however
            # quiet, keeps its place (and its wishes) whatever the number of newcomers
            for s in [s for s in self._heard if not self._live(s)]:
                del self._heard[s]
            if len(self._heard) >= MAX_REQUESTERS:
                self.counters.requesters_refused += 1
                return  # not remembered: its stream wishes do not count
        back = not self._live(sender)
        self._heard[sender] = now
        if back and self._below_default:  # a client (again): the default schedule is its wish
            self._reschedule()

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
        clients = [s for s in self._heard if self._live(s)]
        for name in {**self.intervals, **self.requests}:
            wishes = self.requests.get(name, {})
            live = [v for s, v in wishes.items() if self._live(s)]
            default = self.intervals.get(name)
            if default is not None and (not live or any(c not in wishes for c in clients)):
                live.append(default)  # nobody asked, or someone live did not: the default
            on = [v for v in live if v is not None]
            if on:
                out[name] = min(on)
        # ODOMETRY first: in lockstep the controller starts on it while the rest is encoded
        return dict(sorted(out.items(), key=lambda kv: kv[0] != "ODOMETRY"))

    def _live(self, sender: tuple[int, int]) -> bool:
        """Heard within REQUEST_TIMEOUT_S (vehicle time): its stream wishes stand."""
        return self.t - self._heard.get(sender, -math.inf) <= REQUEST_TIMEOUT_S

    def _reschedule(self) -> None:
        """Forget lapsed wishes, settle every stream's interval, and note when the earliest
        remaining wish can lapse (a sender heard later only moves that later)."""
        for name, wishes in self.requests.items():
            self.requests[name] = {s: v for s, v in wishes.items() if self._live(s)}
        # every client's lapse counts: a silent one's default wish goes with it
        senders = [s for s in self._heard if self._live(s)] if self.requests else []
        self._next_lapse = min(
            (self._heard.get(s, -math.inf) + REQUEST_TIMEOUT_S for s in senders), default=math.inf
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

    def _cmd_arm_disarm(self, msg: Message, p1: float | None, p2: float | None) -> list[Message]:
        if p1 is None:
            return [self._ack(msg, _DENIED)]
        arm = p1 > 0.5  # arming in FAILSAFE is allowed: control needs a hand-over
        if arm and self._held_by_other(msg):
            return [self._ack(msg, _DENIED), self._held_text()]
        self.armed = arm
        if not arm:  # anyone may stop the vehicle
            self.sink.stop()
            self.controller = None
        return [self._ack(msg, _ACCEPTED), self.statustext("armed" if arm else "disarmed")]

    def _requested_mode(self, msg: Message, p1: float | None, p2: float | None) -> int | None:
        """DO_SET_MODE's custom mode, as the profile's firmware reads param2 and param3
        (AutopilotProfile.requested_mode); None unless it is a mode that may be asked for."""
        flags, custom = _whole(p1, 0, 255), _whole(p2, 0, 2**32 - 1)
        if flags is None or custom is None or not flags & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        return self.profile.requested_mode(custom, _whole(_finite(msg.param3), 0, 255))

    def _cmd_set_mode(self, msg: Message, p1: float | None, p2: float | None) -> list[Message]:
        custom = self._requested_mode(msg, p1, p2)
        if custom is None:
            return [self._ack(msg, _DENIED)]
        control = self.profile.control
        if custom == control and self._held_by_other(msg):
            return [self._ack(msg, _DENIED), self._held_text()]
        if custom == control and self.profile.prestream_s > 0 and not self._stream_ready(msg):
            # PX4: OFFBOARD only once setpoints have flowed for about a second
            return [
                self._ack(msg, _DENIED),
                self.statustext(
                    f"{self.profile.control_mode} needs {self.profile.prestream_s:g} s of "
                    "setpoints first",
                    mavlink.MAV_SEVERITY_WARNING,
                ),
            ]
        self.mode = custom
        if custom == control:
            if self.profile.prestream_s == 0:  # the hand-over starts the watchdog
                self.setpoint_time = self.t
            self.controller = _sender(msg)  # one controller at a time: this one
        else:  # any other mode: thrust zero, fins neutral, control free again
            self.sink.stop()
            self.controller = None
        name = self.profile.mode_name(custom)
        return [self._ack(msg, _ACCEPTED), self.statustext(f"mode {name}")]

    def _stream_ready(self, msg: Message) -> bool:
        """Setpoints flowing now, for at least the profile's prestream_s."""
        fresh = self.t - self.setpoint_time <= STREAM_GAP_S
        return fresh and self.t - self._stream_since >= self.profile.prestream_s - 1e-9

    def _cmd_set_mission_current(
        self, msg: Message, p1: float | None, p2: float | None
    ) -> list[Message]:
        seq = _whole(p1, 0, 65535)
        if seq is not None and seq == len(self.mission.mission):
            # one past the last item: the controller reached the last way-point (the `wpt`
            # interface; MAVLink's spec refuses an out-of-range seq, and so does this vehicle)
            done = self.mission.complete()
        else:
            done = seq is not None and self.mission.set_current(seq)
        if not done:
            return [self._ack(msg, _DENIED)]
        return [self._ack(msg, _ACCEPTED), *self._current_changed()]

    #: the supported commands; any other is answered MAV_RESULT_UNSUPPORTED
    _COMMANDS: ClassVar[dict[int, _CommandHandler]] = {
        mavlink.MAV_CMD_REQUEST_MESSAGE: _cmd_request_message,
        mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _cmd_autopilot_capabilities,
        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: _cmd_set_message_interval,
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM: _cmd_arm_disarm,
        mavlink.MAV_CMD_DO_SET_MODE: _cmd_set_mode,
        mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: _cmd_set_mission_current,
    }

    def _held_by_other(self, msg: Message) -> bool:
        """OFFBOARD control is held (armed, in OFFBOARD) by another (system, component)."""
        return self.controller is not None and self.flying and _sender(msg) != self.controller

    def _held_text(self) -> Message:
        sysid, comp = self.controller or (0, 0)
        return self.statustext(f"OFFBOARD held by {sysid}:{comp}", mavlink.MAV_SEVERITY_WARNING)

    def _current_changed(self) -> list[Message]:
        """MISSION_ITEM_REACHED for the item left when it is one that is flown to (a way-point
        or the leg home), as PX4 reports only position items; then MISSION_CURRENT. The
        controller moves the current item on as it reaches way-points, backwards too after a
        DO_JUMP; items passed through are never "reached"."""
        out = []
        new, old = self.mission.current, self._last_current
        items = self.mission.mission
        home = self.profile.home_at_item0 and old == 0  # ArduPilot's item 0: never flown to
        if new != old and old < len(items) and items[old].command in FLOWN_TO and not home:
            out.append(mavlink.MAVLink_mission_item_reached_message(old))
        self._last_current = new
        out.append(self.mission.mission_current())
        return out

    # ------------------------------------------------------------------ messages out
    def heartbeat(self) -> Message:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        failsafe = self.profile.failsafe_mode
        if failsafe is not None and self.mode == self.profile.modes[failsafe]:
            status = mavlink.MAV_STATE_CRITICAL
        elif self.armed:
            status = mavlink.MAV_STATE_ACTIVE
        else:
            status = mavlink.MAV_STATE_STANDBY
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_SUBMARINE, self.profile.mav_autopilot, base, self.mode, status, 3
        )

    def autopilot_version(self) -> Message:
        caps = (
            mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
            | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
            | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
            | param_encoding.capability(self.profile.param_bytewise)
        )
        return mavlink.MAVLink_autopilot_version_message(
            caps,
            FIRMWARE_VERSION,
            0,
            0,
            0,
            self.profile.interface_tag or b"\0" * 8,
            b"\0" * 8,
            b"\0" * 8,
            0,
            0,
            1,
        )

    def message_by_id(self, msg_id: int) -> Message | None:
        name = MSG_NAMES.get(msg_id)
        if name == "AUTOPILOT_VERSION":
            return self.autopilot_version()
        if name == "HEARTBEAT":
            return self.heartbeat()
        if name is None:
            return None
        return self.telemetry_message(name)

    def geodetic(self) -> tuple[float, float, float]:
        """The reported position (the navigation solution), geodetic."""
        n, e, d = self.state.eta[0:3] if self.seen is None else self.seen[0:3].tolist()
        return from_ned(n, e, d, self.origin)

    def _sys_status(self) -> Message:
        """Sensors present, enabled, healthy; the geofence present and enabled when a fence is
        held, healthy unless breached; battery not modelled (-1)."""
        s, health = VEHICLE_SENSORS, VEHICLE_SENSORS_HEALTH
        fence_bit = mavlink.MAV_SYS_STATUS_GEOFENCE
        if not self.fence.empty:
            s |= fence_bit
        if self.breach is not None:
            health &= ~fence_bit
        return mavlink.MAVLink_sys_status_message(s, s, health, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0)

    def telemetry_message(self, name: str) -> Message | None:
        s = self.state
        # the navigation solution (the truth unless the honest simulator is on)
        eta, nu = (
            (s.eta, s.nu)
            if self.seen is None
            else (tuple(self.seen[0:6].tolist()), tuple(self.seen[6:12].tolist()))
        )
        x, y, z, phi, theta, psi = eta
        u, v, w, p, q, r = nu
        t_us = self.stamp
        if name == "ODOMETRY":  # every step: nothing built that it does not carry
            return odometry_message(t_us, eta, nu, self._twist_frame)
        t_ms = round(s.t * 1e3) & 0xFFFFFFFF
        vel = (
            rotation(phi, theta, psi) @ (u, v, w)
            if name in ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT")
            else None
        )
        if name == "ATTITUDE":
            psi_w = math.atan2(math.sin(psi), math.cos(psi))
            return mavlink.MAVLink_attitude_message(t_ms, phi, theta, psi_w, p, q, r)
        if name == "LOCAL_POSITION_NED":
            assert vel is not None
            return mavlink.MAVLink_local_position_ned_message(t_ms, x, y, z, *vel)
        if name == "GLOBAL_POSITION_INT":
            assert vel is not None
            lat, lon, alt = self.geodetic()
            hdg = round(math.degrees(psi) * 100) % 36000
            return mavlink.MAVLink_global_position_int_message(
                t_ms,
                round(lat * 1e7),
                round(lon * 1e7),
                round(alt * 1000),
                round(-z * 1000),
                round(vel[0] * 100),
                round(vel[1] * 100),
                round(vel[2] * 100),
                hdg,
            )
        if name == "ACTUATOR_CONTROL_TARGET":
            actual = ActuatorCommand(rpm=s.rpm, rudder=s.rudder, dive=s.dive)
            controls = controls_from_command(self.veh, actual)
            return mavlink.MAVLink_actuator_control_target_message(t_us, 0, controls)
        if name == "SYS_STATUS":
            return self._sys_status()
        if name == "MISSION_CURRENT":
            return self.mission.mission_current()
        if name == "HOME_POSITION":
            return mavlink.MAVLink_home_position_message(
                round(self.origin[0] * 1e7),
                round(self.origin[1] * 1e7),
                0,
                0.0,
                0.0,
                0.0,
                [1.0, 0.0, 0.0, 0.0],
                0.0,
                0.0,
                0.0,
                t_us,
            )
        if name == "GPS_GLOBAL_ORIGIN":
            return mavlink.MAVLink_gps_global_origin_message(
                round(self.origin[0] * 1e7), round(self.origin[1] * 1e7), 0, t_us
            )
        return None

    def due_telemetry(self) -> Iterator[Message]:
        """Telemetry whose interval has elapsed (vehicle time; each stream at its phase,
        STREAM_PHASES), then pending events; built one at a time, so that the caller sends
        ODOMETRY (first in `intervals`) before the rest is built (GLOBAL_POSITION_INT's
        geodesy alone costs ~0.2 ms: built first, it made the state 0.9 ms late at the p99
        in real time)."""
        t = self.t
        if t > self._next_lapse:
            self._reschedule()  # a requester fell silent: its wishes lapse
        for name, interval in list(self._effective.items()):
            due = self._next_due.get(name)
            if due is None:  # the stream (re)starts: at its phase (STREAM_PHASES)
                due = self._next_due[name] = t + (STREAM_PHASES.get(name, 0) * self.dt) % interval
            if t + 1e-9 >= due:
                # keep the phase: no drift, no burst after a pause
                nxt = due + interval
                self._next_due[name] = nxt if nxt > t else t + interval
                m = self.telemetry_message(name)
                if m is not None:
                    yield m
        yield from self._drain_mission_events()

    def status(self) -> dict[str, Any]:
        return {
            "t": self.t,
            "mode": self.profile.mode_name(self.mode),
            "armed": self.armed,
            "mission_items": len(self.mission.mission),
            "current": self.mission.current,
            "fence_items": len(self.fence_server.mission),
            "rally_points": len(self.rally_server.mission),
            "breaches": list(self.breaches),
            "grounded": None
            if self.grounded is None
            else {"t_s": self.grounded[0], "depth_m": self.grounded[1]},
        }
