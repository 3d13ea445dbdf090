"""The simulated vehicle's MAVLink behaviour, with no sockets and no clock of its own.

`SimVehicle` owns the plant and, through its interface profile (`wpt_service.wire.autopilots`:
`wpt`, `px4`, `ardupilot`), its identity, modes and the setpoint it takes. The caller (see
`sim_vehicle.server`) feeds it messages and the time and sends what it returns. Its parts:

- `sim_vehicle.vehicle`: the plant step, the failsafes (setpoint loss, geofence breach, the
  seabed) and messages in;
- `sim_vehicle.commands`: COMMAND_LONG/_INT (arming, modes and the hand-over, the current
  item, message requests and intervals);
- `sim_vehicle.setpoints`: what a setpoint does (the actuators for wpt, through the inner
  loops for px4 and ardupilot);
- `sim_vehicle.stores`: the mission, fence and rally servers, each item checked against this
  vehicle;
- `sim_vehicle.streams`: the telemetry schedule (the defaults and each requester's
  SET_MESSAGE_INTERVAL);
- `sim_vehicle.params`: the tunables (FS_SETPOINT_T, SR_*) and the parameter protocol;
- `sim_vehicle.telemetry`: the messages built from the state (HEARTBEAT, SYS_STATUS, the
  state streams).

Identity: system 1, component 1 (MAV_COMP_ID_AUTOPILOT1), MAV_TYPE_SUBMARINE, the profile's
MAV_AUTOPILOT. Modes (HEARTBEAT custom_mode, set with MAV_CMD_DO_SET_MODE) are the profile's:
a hold mode (thrust zero, fins neutral; the start-up mode), a control mode in which the
profile's setpoints are honoured when armed (wpt and PX4 OFFBOARD, ArduSub GUIDED), and what
the vehicle does when setpoints stop for FS_SETPOINT_T (wpt: FAILSAFE, left only by a fresh
hand-over; PX4: Hold; ArduSub: stops in GUIDED). docs/autopilots.md has the table.

The `wpt` profile's setpoint is SET_ACTUATOR_CONTROL_TARGET, group_mlx 0, controls normalised
to [-1, 1]: controls[0] = propeller rpm / max rpm, controls[1] = rudder / max angle,
controls[2] = dive planes / max angle. The actual actuator state is published the same way in
ACTUATOR_CONTROL_TARGET. The vehicle clips whatever it is sent to its own limits.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

import numpy as np

from sim_vehicle import telemetry
from sim_vehicle.commands import STREAM_GAP_S, CommandHandling, sender_of
from sim_vehicle.counters import VehicleCounters
from sim_vehicle.params import STREAM_PARAMS, ParamTable
from sim_vehicle.setpoints import make_sink
from sim_vehicle.stores import PlanStores
from sim_vehicle.streams import EVERYONE, Delivery, LinkId, StreamSchedule
from wpt_service.core.environment_models import SeaState
from wpt_service.core.inner_loops import InnerGains, inner_gains
from wpt_service.core.model import ActuatorCommand, Vehicle, top_speed
from wpt_service.core.perturbed_loop import Perturbations
from wpt_service.core.plant import Environment, PlantState, step
from wpt_service.core.sensors import NavigationFeed
from wpt_service.wire.autopilots import PROFILES, AutopilotProfile
from wpt_service.wire.autopilots.profile import ACTUATORS
from wpt_service.wire.codec import Message, mavlink
from wpt_service.wire.fence import Envelope, Fence
from wpt_service.wire.geodesy import DEFAULT_ORIGIN, from_ned
from wpt_service.wire.mission_protocol import MissionServer
from wpt_service.wire.missions import MissionItem


class SimVehicle(CommandHandling):
    """Plant + plans + modes + telemetry, driven by the caller's clock."""

    #: what a controller sends that the vehicle never reads (`handle` ignores it): its reports
    #: for ground stations and logs (DEBUG_VECT), left undecoded on arrival
    #: (MavCodec.leave_undecoded)
    UNREAD = frozenset({"DEBUG_VECT"})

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
        model: str | None = None,
    ) -> None:
        self.veh, self.env, self.origin = veh, env, origin
        self.profile = profile
        self._twist_frame = profile.odometry_twist_frame or mavlink.MAV_FRAME_BODY_FRD
        #: what a setpoint does (the profile's message through its inner loops, if any)
        self.sink = make_sink(profile, veh, gains or inner_gains(veh))
        self.system, self.component = system, component
        self.dt = 1.0 / rate
        self.state = start if start is not None else PlantState()
        #: the clock as (anchor, steps since): t = anchor + steps * dt, one rounding however
        #: long the flight (summing dt drifts by ms over a day, and the stamps echoed back in
        #: milliseconds and in microseconds would no longer agree); re-anchored when the
        #: state is replaced from outside
        self._clock = (self.state.t, 0)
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
        self.top_speed = top_speed(veh)
        #: the mission, the fence and the rally points: stored and swapped each its own
        self.plans = PlanStores(system, component, veh, origin, self.top_speed, env.seabed)
        self.mission.on_change = self._mission_changed
        self.breach: str | None = None  # why the vehicle is outside its envelope now
        #: (vehicle time, s; depth, m) where the hull touched the seabed (env.seabed)
        self.grounded: tuple[float, float] | None = None
        self.breaches: list[dict[str, Any]] = []  # each breach that tripped the failsafe
        self.armed = False
        self.mode = profile.hold
        self.setpoint_time = -math.inf
        self.setpoint_stamp = -1  # the stamp of the state the last setpoint answers
        self._stream_since = -math.inf  # vehicle time the current run of setpoints began
        self.streams = StreamSchedule(
            self.dt, lambda: self.state.t, odometry="ODOMETRY" in profile.state_streams
        )
        self.counters = VehicleCounters()
        self.link_now: LinkId = None  # the link of the message being handled
        #: the model it says it is (WPT_MODEL): the vehicle file's name unless told
        self.model = model if model is not None else veh.table.model
        self.params = ParamTable(
            profile.param_bytewise, self._apply_param, self._param_refused, self.model
        )
        self.params["FS_SETPOINT_T"] = profile.setpoint_timeout_s
        self.controller: tuple[int, int] | None = None  # who holds OFFBOARD control
        self._pending: list[Message] = []  # event messages to send with the next telemetry
        self._last_current = 0

    # ------------------------------------------------------------------ the parts' state
    @property
    def mission(self) -> MissionServer:
        return self.plans.mission

    @property
    def fence_server(self) -> MissionServer:
        return self.plans.fence_server

    @property
    def rally_server(self) -> MissionServer:
        return self.plans.rally_server

    @property
    def fence(self) -> Fence:
        return self.plans.fence

    @property
    def envelope(self) -> Envelope:
        return self.plans.envelope

    @property
    def intervals(self) -> dict[str, float]:
        """The default schedule (--rate, the SR_* parameters), s per stream."""
        return self.streams.intervals

    def stream_intervals(self, link: LinkId = None) -> dict[str, float]:
        """The interval each stream reaches `link` at now, s (None: the shared link;
        StreamSchedule.stream_intervals)."""
        return self.streams.stream_intervals(link)

    # ------------------------------------------------------------------ helpers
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
    def setpoint(self) -> ActuatorCommand:
        """What the held setpoint asks of the actuators now (thrust zero when none)."""
        return self.sink.command(*self._navigation(), 0.0)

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
            return self.sink.command(*self._navigation(), self.dt)
        return ActuatorCommand()

    def _navigation(self) -> tuple[np.ndarray, np.ndarray]:
        """(eta, nu) as the vehicle's own navigation has them, which its inner loops fly on
        (sim_vehicle/setpoints.py): the navigation solution the honest simulator reports, or
        the truth."""
        if self.seen is not None:
            return self.seen[0:6], self.seen[6:12]
        return np.asarray(self.state.eta), np.asarray(self.state.nu)

    # ------------------------------------------------------------------ physics
    def advance(self) -> list[Message]:
        """One plant step of dt (vehicle time); returns event messages (failsafe)."""
        out: list[Message] = []
        if self.flying and self.t - self.setpoint_time > self.params["FS_SETPOINT_T"]:
            out.append(self._setpoints_lost())
        if self.sea is not None:
            w, current = self.sea.next()
            self.env = Environment(w, current, self.env.seabed)
        t_next = self._next_t()
        if self.grounded is not None:  # resting on the seabed: time goes on, nothing moves
            self.state = replace(self.state, t=t_next)
            return out
        self.state = replace(
            step(self.state, self.command(), self.dt, self.veh, self.env), t=t_next
        )
        if self.state.eta[2] + self.veh.hull_height >= self.env.seabed:
            out.append(self._grounded())
        if self.feed is not None:
            self.seen = self.feed.observe(self.state.eta, self.state.nu)
        return out + self._check_envelope()

    def _next_t(self) -> float:
        """The vehicle time one step on (`_clock`)."""
        anchor, n = self._clock
        if self.state.t != anchor + n * self.dt:  # the state was replaced: its time anchors
            anchor, n = self.state.t, 0
        self._clock = (anchor, n + 1)
        return anchor + (n + 1) * self.dt

    def _out_of_control(self) -> None:
        """To the profile's failsafe (or hold) mode: thrust zero, fins neutral, control free."""
        p = self.profile
        self.mode = p.modes[p.failsafe_mode or p.hold_mode]
        self.controller = None
        self.sink.stop()

    def _check_envelope(self) -> list[Message]:
        """The geofence action, as an autopilot's: a breach in OFFBOARD (outside the fence, or
        deeper than the vehicle file's max_depth) switches to FAILSAFE (thrust zero, fins
        neutral, control free), with a STATUSTEXT; it is recorded for the report."""
        n, e, d = self.state.eta[0:3]
        self.breach = self.envelope.breach(n, e, d)
        if self.breach is None or not self.flying:
            return []
        self._out_of_control()
        self.breaches.append(
            {"t": self.t, "what": self.breach, "ned_m": [float(n), float(e), float(d)]}
        )
        return self.statustexts(f"BREACH {self.breach}: FAILSAFE", mavlink.MAV_SEVERITY_CRITICAL)

    def _grounded(self) -> Message:
        """The hull touched the seabed (core/sea.py): the vehicle stops there, thrust zero, out
        of control (the profile's failsafe or hold mode), and says so once."""
        t, depth = self.t, float(self.state.eta[2])
        self.grounded = (t, depth)
        self.state = replace(self.state, nu=(0.0,) * 6, rpm=0.0)
        self._out_of_control()
        text = f"grounded at t = {t:.1f} s, depth {depth:.1f} m"
        return self.statustext(text, mavlink.MAV_SEVERITY_CRITICAL)

    def _setpoints_lost(self) -> Message:
        """No setpoint for FS_SETPOINT_T in the control mode, as the profile's autopilot
        reacts: to its timeout mode with control free (wpt: FAILSAFE, a fresh hand-over takes
        it back; PX4: Hold), or, where that is the control mode itself (ArduSub's GUIDED),
        the target is dropped and the vehicle stops, in the mode, until the next setpoint."""
        p = self.profile
        self.counters.setpoint_failsafes += 1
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
    def handle(
        self, msg: Message, now: float, wall: float | None = None, link: LinkId = None
    ) -> list[Message]:
        """A message from a peer; `now` is the vehicle time (s), `wall` the clock the mission
        protocol's timeouts run on (a ground station's clock: real time; default `now`),
        `link` the peer as the transport tells peers apart (a UDP address; None: a link every
        client shares), whose streams its requests change (streams.StreamSchedule)."""
        kind = msg.get_type()
        self.link_now = link
        if not self.streams.note_sender(sender_of(msg), now, link):
            self.counters.requesters_refused += 1
        if kind.startswith("MISSION_"):
            out = self.mission.handle(msg, now if wall is None else wall)
            out += self._drain_mission_events()
            return out
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            return self._on_command(msg)
        if kind == self.profile.setpoint:
            self._on_setpoint(msg)
        if kind.startswith("PARAM_"):
            if getattr(msg, "target_system", 0) not in (0, self.system):
                return []
            return self.params.handle(msg)
        return []

    def _apply_param(self, name: str) -> None:
        if name in STREAM_PARAMS:
            self.streams.set_default(STREAM_PARAMS[name][0], self.params[name])

    def _param_refused(self) -> None:
        self.counters.params_refused += 1

    def tick(self, wall: float) -> list[Message]:
        """Time-driven protocol work on the protocol clock (see `handle`): the mission
        server's re-requests every 0.25 s and its give-up after 5 s of silence, which frees
        an abandoned transfer."""
        out = self.mission.tick(wall)
        if out:
            out += self._drain_mission_events()
        return out

    def _drain_mission_events(self) -> list[Message]:
        events = [m for e in self.mission.events for m in self.statustexts(e)]
        self.mission.events.clear()
        pending, self._pending = self._pending, []
        return events + pending

    def _on_setpoint(self, msg: Message) -> None:
        if msg.target_system not in (0, self.system):
            self.counters.setpoints_ignored += 1
            return
        if self.controller is not None and sender_of(msg) != self.controller:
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

    # ------------------------------------------------------------------ messages out
    def heartbeat(self) -> Message:
        return telemetry.heartbeat(self.profile, self.armed, self.mode)

    def message_by_id(self, msg_id: int) -> Message | None:
        name = telemetry.MSG_NAMES.get(msg_id)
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

    def telemetry_message(self, name: str) -> Message | None:
        """Stream `name` now: the state streams report the navigation solution (the truth
        unless the honest simulator is on) and the actuators' actual state."""
        if name == "SYS_STATUS":
            return telemetry.sys_status(not self.fence.empty, self.breach is not None)
        if name == "MISSION_CURRENT":
            return self.mission.mission_current()
        s = self.state
        eta, nu = (
            (s.eta, s.nu)
            if self.seen is None
            else (tuple(self.seen[0:6].tolist()), tuple(self.seen[6:12].tolist()))
        )
        actual = (
            ActuatorCommand(rpm=s.rpm, rudder=s.rudder, dive=s.dive)
            if name == "ACTUATOR_CONTROL_TARGET"
            else None
        )
        return telemetry.state_message(
            name, s.t, eta, nu, actual, self.veh, self.origin, self._twist_frame
        )

    def due_telemetry(self) -> Iterator[Message]:
        """Telemetry whose interval has elapsed (vehicle time; each stream at its phase),
        then pending events; built one at a time, so that the caller sends ODOMETRY (first
        in the schedule) before the rest is built (GLOBAL_POSITION_INT's geodesy cost ~0.2 ms
        through pymap3d: built first, it made the state 0.9 ms late at the p99). These
        are what the peers of a shared link receive (`due_deliveries` says who gets each)."""
        for m, delivery in self.due_deliveries():
            if delivery.shared:
                yield m

    def due_deliveries(self) -> Iterator[tuple[Message, Delivery]]:
        """As `due_telemetry`, each message with who it goes to (a stream due for several
        audiences at once is built once); events go to everyone."""
        built: dict[str, Message | None] = {}
        for name, delivery in self.streams.due():
            if name not in built:
                built[name] = self.telemetry_message(name)
            m = built[name]
            if m is not None:
                yield m, delivery
        for m in self._drain_mission_events():
            yield m, EVERYONE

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
