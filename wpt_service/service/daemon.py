"""`wpt run`: fly a mission on a vehicle over MAVLink with the paper's controller.

Sequence: find the vehicle (HEARTBEAT), upload the mission (or download the vehicle's), learn
the local origin (GPS_GLOBAL_ORIGIN), arm, hand over to OFFBOARD, then control until the
mission ends: thrust zero, fins neutral, mode HOLD, disarmed.

Time follows the vehicle: the controller runs at control instants k*T of the vehicle's clock
(ODOMETRY time_usec), triggered by the telemetry sample that reaches each instant, with the
controller integrated over exactly T. So a vehicle running X times faster than real time, or
in lockstep, flies the same mission as in real time. Each setpoint carries the time_usec of
the sample it answers (lockstep simulators wait for it).

Observers: every 0.2 s of vehicle time DEBUG_VECT "WPT_LOS" (x = way-point index, y = distance
e in m, z = psi~ in rad), "WPT_WHATF" (w_hat forces, N) and "WPT_WHATM" (w_hat moments, N m);
a way-point switch sends MAV_CMD_DO_SET_MISSION_CURRENT so the vehicle's MISSION_CURRENT and
MISSION_ITEM_REACHED (and any ground station) follow the mission.

Failsafes: telemetry older than STALE_S (wall clock) or implausible (non-finite, or far beyond
what the vehicle can do) drives no control: a neutral setpoint is sent and a line logged (at
0.25 s, then each time the silence doubles); after 1 s the ODOMETRY stream is requested
again; a vehicle silent for `link_timeout` (default 10 s) ends the run ("lost the vehicle").
Samples implausible for over 1 s, or a controller whose output stops being finite, end it as
diverged. A vehicle that reboots (it comes back disarmed or without our mission) is set up
again.

Setup is patient: each step (upload, origin, stream rate, arm, OFFBOARD) is retried for up to
`setup_timeout` seconds (a vehicle may still be booting), with a progress line per failure;
a refusal that retrying cannot change (a mission the vehicle rejects) fails at once.
"""

from __future__ import annotations

import contextlib
import enum
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TypeVar

from wpt_service.analysis.recording import percentile, summarize
from wpt_service.core.autopilot import NEUTRAL, AutopilotState, StepResult, autopilot_step
from wpt_service.core.closed_loop import Series, SimResult, Trace, TraceRows
from wpt_service.core.controller import ControllerConfig, ControllerState
from wpt_service.core.guidance import DEFAULT_ACCEPTANCE_RADIUS_M, DEFAULT_SPEED_MPS, Waypoint
from wpt_service.core.model import ActuatorCommand, Vehicle, state_problem, top_speed
from wpt_service.links.link import SPIN_S, SYSTEM_CLOCK, Clock, Link
from wpt_service.service.connection import find_vehicle, run_exchange
from wpt_service.wire.autopilots import (
    PROFILES,
    AutopilotProfile,
    UnknownAutopilotError,
    ardupilot,
    identify,
    px4,
)
from wpt_service.wire.autopilots.profile import ACTUATORS, ATTITUDE
from wpt_service.wire.codec import Message, mavlink
from wpt_service.wire.command_protocol import CommandClient, CommandError
from wpt_service.wire.contract import (
    INTERFACE_TAG,
    InvalidSampleError,
    VehicleSample,
    controls_from_command,
    sample_from_attitude_and_position,
    sample_from_odometry,
)
from wpt_service.wire.fence import (
    MISSION_TYPE_FENCE,
    MISSION_TYPE_RALLY,
    Envelope,
    Fence,
    RallyPoint,
    fence_from_items,
    fence_items,
    rally_items,
)
from wpt_service.wire.geodesy import latlon_problem, range_problem, to_ned
from wpt_service.wire.mission_protocol import MissionClient, MissionTransferError, same_items
from wpt_service.wire.missions import (
    Mission,
    MissionItem,
    mission_problem,
    mission_waypoints,
    surface_waypoint,
)

log = logging.getLogger("wpt")
T = TypeVar("T")

STALE_S = 0.25  # s of wall clock without ODOMETRY: no control, neutral setpoint
DEBUG_PERIOD_S = 0.2  # s of vehicle time between DEBUG_VECT reports
WAKE_AHEAD_S = 0.001  # and from this long before the next state is due (waking costs more)
BLOCK_WAKE_S = 0.05  # s: a blocking wait wakes at least this often (the link watch's resolution)
REREQUEST_AFTER_S = 1.0  # s without ODOMETRY: ask for the stream again
DIVERGED_AFTER_S = 1.0  # s of implausible samples only: the vehicle's state has diverged
LINK_TIMEOUT_S = 10.0  # s without any frame from the vehicle: the run ends
SETUP_TIMEOUT_S = 60.0  # s each setup step is retried for
MAX_TIME_JUMP_S = 60.0  # s: a sample this far ahead of the last good one (in a flowing
# stream, not after a silence) is not believed
#: a sample this close before the next control instant is that instant's: ODOMETRY carries
#: whole microseconds, and a real vehicle's stamps jitter by a few of them
INSTANT_TOLERANCE_S = 1e-5
RATE_WINDOW_S = 2.0  # s of vehicle time over which the ODOMETRY rate is checked
#: The vehicle's telemetry streams for ground stations that the service never reads (its
#: state is ODOMETRY): a fleet's links skip them on arrival where they can (Link.skip: over
#: Zenoh by key), undecoded: ~40 % of the frames each service was handed; and its services
#: decline them (`Service._decline_skipped`). One vehicle's `wpt run` reads them all, so
#: that its frames lost on the way are counted.
UNREAD_TELEMETRY = frozenset(
    {"ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ACTUATOR_CONTROL_TARGET"}
)


class ServiceError(RuntimeError):
    """The vehicle refused a command or a setup step failed."""


#: vehicle seconds of setpoints sent before asking for the control mode, beyond what the
#: profile says the autopilot needs (PX4: about a second)
PRESTREAM_MARGIN_S = 0.3


class VehicleBusyError(ServiceError):
    """Another controller holds the vehicle (armed, OFFBOARD): nothing was sent to it."""


class MissionRangeError(ServiceError):
    """The mission cannot be flown in the vehicle's local frame (bad input: nothing sent)."""


class ServiceStoppedError(ServiceError):
    """stop() was called during setup (a fleet's SIGINT/SIGTERM): nothing more is tried."""


class FlightEndedError(RuntimeError):
    """The flight ended without completing: the vehicle was lost or its state diverged."""


class SafetyBreachError(FlightEndedError):
    """The flight was aborted: the vehicle left the fence or went below the maximum depth."""


class Phase(enum.Enum):
    """Where the service is: each phase's work is one method of `Service`."""

    SETUP = "setup"  # find the vehicle, origin, mission, stream rate, arm and OFFBOARD
    FLYING = "flying"  # a control cycle per control instant of the vehicle's clock
    RECOVERING = "recovering"  # the vehicle left our control (restart, failsafe): set it up
    FINISHING = "finishing"  # thrust zero, fins neutral, HOLD, disarm
    DONE = "done"


class Flight(enum.Enum):
    """What one pass of the flight loop (`Service.fly_once`) leaves its caller to do."""

    ON = "on"  # flying: pass again
    LOST_CONTROL = "lost control"  # the vehicle left our control: `recover()`, then on
    OVER = "over"  # complete, ended early, or stopped: finish


@dataclass
class LoopTiming:
    """State-to-setpoint latency per cycle (wall clock, s) and overruns (skipped instants)."""

    latency: Series = field(default_factory=Series)
    overruns: int = 0
    stale_events: int = 0
    invalid_samples: int = 0
    foreign_frames: int = 0  # from another system/component than the vehicle's
    #: CPU seconds the process spent while flying (all its threads: the transport's too)
    cpu_s: float = 0.0


def stamp_us(msg: Message) -> int:
    """A state message's time, us of the vehicle's clock (time_usec, or time_boot_ms)."""
    if hasattr(msg, "time_usec"):
        return int(msg.time_usec)
    return int(msg.time_boot_ms) * 1000


def stamp_s(msg: Message) -> float:
    """A state message's time, s of the vehicle's clock."""
    return stamp_us(msg) * 1e-6


def msg_stamp(t: float) -> int:
    """A vehicle time (s) as a uint64 time_usec, clamped: an absurd stamp echoed back must
    not overflow the field."""
    if not math.isfinite(t) or t <= 0.0:
        return 0
    return min(round(t * 1e6), 2**64 - 1)


@dataclass(frozen=True)
class ServiceSettings:
    """What `wpt run` is configured with besides the controller (the configuration file's
    [service] and [guidance] sections, wpt_service.cli.config)."""

    rate: float = 50.0  # Hz, control rate (of the vehicle's clock)
    heartbeat_timeout: float = 30.0  # s to wait for the vehicle's first HEARTBEAT
    setup_timeout: float = SETUP_TIMEOUT_S  # s each setup step is retried for
    link_timeout: float = LINK_TIMEOUT_S  # s of silence that ends the run
    stale_after: float = STALE_S  # s of wall clock without ODOMETRY: neutral setpoint
    acceptance_radius: float = DEFAULT_ACCEPTANCE_RADIUS_M  # m, for items that give none
    end_of_mission: str = "stop"  # or "surface" first (missions.END_ACTIONS)
    #: u_d until a DO_CHANGE_SPEED: the mission file's cruise speed (a vehicle's mission does
    #: not carry one: flying the vehicle's own mission, the default)
    cruise_speed: float = DEFAULT_SPEED_MPS  # m/s
    #: the vehicle interface profile (wire.autopilots.PROFILES); None: as the vehicle says
    autopilot: str | None = None


class Service:
    """One vehicle, one mission. `run()` blocks until the mission ends or `stop()` is called."""

    def __init__(
        self,
        link: Link,
        veh: Vehicle,
        cfg: ControllerConfig,
        items: Sequence[MissionItem] | None,
        settings: ServiceSettings = ServiceSettings(),
        fence: Fence | None = None,
        rally: Sequence[RallyPoint] = (),
        out: Callable[[str], None] = print,
        clock: Clock = SYSTEM_CLOCK,
    ) -> None:
        self.link, self.veh, self.cfg, self.clock = link, veh, cfg, clock
        self.settings = settings
        self.phase = Phase.SETUP
        self.items = list(items) if items is not None else None
        self.period = 1.0 / settings.rate
        self.out = out
        self.top_speed = top_speed(veh)
        #: the plan's fence, uploaded after the mission; None or empty: the vehicle's own is
        #: downloaded and enforced. `envelope` is what the flight is held to (fence + max depth)
        self.plan_fence = fence if fence is not None and not fence.empty else None
        self.plan_rally = tuple(rally)
        self.fence = Fence()
        self.envelope: Envelope | None = None
        self.breach: str | None = None  # why the flight was aborted for safety
        self.handed_over = False  # armed and in OFFBOARD by us: finish() must undo it
        self.ended: str | None = None  # why the flight ended early (lost, diverged)
        self._last_frame_wall = self.clock.now()  # any frame from the vehicle
        self._stale_logged = 0.0  # the silence last reported, s
        self._invalid_since: float | None = None  # wall time implausible samples began
        self._last_good_t: float | None = None  # vehicle time of the last accepted sample
        self._rejections: dict[str, int] = {}  # rejected inputs by kind
        self._rate_window = (0.0, 0)  # (vehicle time, overruns) at the window's start
        self._mismatch: int | None = None  # items the vehicle says it holds, to be judged
        self._continuous = False  # telemetry unbroken (no staleness, no clock jump back)
        self.target = (1, 1)
        #: how this vehicle is flown (identified in setup, or settings.autopilot)
        self.profile: AutopilotProfile = PROFILES[settings.autopilot or "wpt"]
        self._last_eta: tuple[float, ...] | None = None  # the newest accepted state's pose
        #: ArduPilot: the newest ATTITUDE and LOCAL_POSITION_NED, until they pair up
        self._pair: dict[str, Message] = {}
        self.origin: tuple[float, float] | None = None
        self.waypoints: list[Waypoint] = []
        self.ap = AutopilotState()
        self.timing = LoopTiming()
        self.complete = False
        self._stop = False
        self._next_t: float | None = None
        self._psi: float | None = None
        self._last_sample_wall = self.clock.now()
        self._sample_gap = math.inf  # wall time between the last two accepted states
        self._next_debug = 0.0
        self._heartbeat: Message | None = None
        self._version: Message | None = None  # the vehicle's AUTOPILOT_VERSION
        self._latest_stamp = 0  # time_usec of the newest ODOMETRY seen
        self.events: list = []  # GuidanceEvents, as wpt simulate records them
        self.rows = TraceRows()  # the flown samples, as wpt simulate records them (`trace`)
        self.sent_wall = Series()  # (vehicle time, wall time) per setpoint
        self.last_result: StepResult | None = None
        self._cpu0 = 0.0  # process CPU time when the statistics began
        self._next_gcs_hb = 0.0  # when our next HEARTBEAT is due (wall clock)
        self._last_rx = 0.0  # when input last came (wall clock)

    # ------------------------------------------------------------------ plumbing
    def stop(self) -> None:
        self._stop = True

    def _stopped_in_setup(self) -> None:
        if self._stop and not self.handed_over:
            raise ServiceStoppedError("stopped during setup")

    def restart_statistics(self) -> None:
        """The loop's figures (latency, overruns, CPU) count from now on (`wpt run` on
        SIGUSR1: a measurement window that leaves out the start of a fleet)."""
        self.timing.latency = Series()
        self.timing.overruns = 0
        self._cpu0 = time.process_time()

    def _send_gcs_heartbeat(self) -> None:
        self.link.send(
            mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_GCS,
                mavlink.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mavlink.MAV_STATE_ACTIVE,
                3,
            )
        )

    def command(self, cmd: int, *params: float, timeout: float = 1.0, retries: int = 3) -> int:
        """COMMAND_LONG with retries (`CommandClient`); returns the MAV_RESULT of the vehicle's
        COMMAND_ACK. Telemetry arriving meanwhile is observed."""
        client = CommandClient(self.target, timeout, retries)
        try:
            run_exchange(
                self.link,
                client,
                client.send(cmd, params, self.clock.now()),
                timeout=(retries + 1) * timeout + 5.0,
                other=self._observe,
                clock=self.clock,
            )
        except (CommandError, MissionTransferError) as exc:
            raise ServiceError(str(exc)) from None
        assert client.result is not None
        return client.result

    def _enter(self, phase: Phase) -> None:
        if phase is not self.phase:
            log.debug("phase %s -> %s", self.phase.value, phase.value)
            self.phase = phase

    def _judge_mission(self, hb: Message | None) -> None:
        """A mission change seen in MISSION_CURRENT, on a vehicle that did not restart, ends the
        flight. It did not restart if telemetry has flowed without a break since the hand-over
        (judged at once: hb None), or if its next HEARTBEAT shows it armed and in OFFBOARD."""
        if self._mismatch is None or self.ended is not None:
            return
        held = self._mismatch
        if hb is None:
            ours = self._continuous
        else:
            armed = bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            ours = armed and hb.custom_mode == self.profile.control
        if not ours and hb is None:
            return  # wait for the next HEARTBEAT
        self._mismatch = None
        if ours:
            self.ended = (
                f"the vehicle's mission changed during the flight: it holds {held} "
                f"items, we flew {len(self.items or []) + self.profile.seq_offset}; stopped "
                "(another client "
                "uploaded or cleared it?)"
            )

    def _from_vehicle(self, msg: Message) -> bool:
        return (msg.get_srcSystem(), msg.get_srcComponent()) == self.target

    def _observe(self, msg: Message) -> None:
        if not self._from_vehicle(msg):
            self.timing.foreign_frames += 1  # another system or component: not our vehicle
            return
        kind = msg.get_type()
        self._last_frame_wall = self.clock.now()
        if kind == "HEARTBEAT":
            self._heartbeat = msg
            self._judge_mission(msg)
        elif kind == "AUTOPILOT_VERSION":
            self._version = msg
        elif kind == "GPS_GLOBAL_ORIGIN" and self.origin is None:
            lat, lon = msg.latitude * 1e-7, msg.longitude * 1e-7
            if latlon_problem(lat, lon) is None:
                self.origin = (lat, lon)
        elif kind in self._state_messages:  # ODOMETRY, or ArduPilot's pair
            self._latest_stamp = stamp_us(msg)
        elif kind == "MISSION_CURRENT" and self.handed_over and self.items is not None:
            # spec: total 0 = not reported, UINT16_MAX = no mission. Judged at the next
            # HEARTBEAT: a vehicle that restarted (disarmed) is set up again instead
            held = 0 if msg.total == 65535 else msg.total
            ours = len(self.items) + self.profile.seq_offset
            if msg.total != 0 and held != ours and self._mismatch is None:
                self._mismatch = held
                self._judge_mission(None)
        elif kind == "STATUSTEXT":
            log.info("vehicle: %s", msg.text)

    def _mission_op(
        self, start: Callable[[MissionClient, float], list], mission_type: int = 0
    ) -> MissionClient:
        client = MissionClient(
            self.link.codec.system, self.link.codec.component, self.target, mission_type
        )
        return run_exchange(
            self.link,
            client,
            start(client, self.clock.now()),
            other=self._observe,
            clock=self.clock,
        )

    # ------------------------------------------------------------------ setup
    def _step(self, name: str, action: Callable[[], T]) -> T:
        """Run one setup step, retrying for up to setup_timeout s; ServiceError naming the
        step when it gives up. A mission the vehicle refuses (a MAV_MISSION_RESULT other than
        a timeout) fails at once: retrying cannot change it."""
        start = self.clock.now()
        while True:
            self._stopped_in_setup()
            try:
                return action()
            except (ServiceError, MissionTransferError) as exc:
                if isinstance(exc, (MissionRangeError, VehicleBusyError)):
                    raise  # bad input, or not our vehicle: retrying cannot change it
                refused = isinstance(exc, MissionTransferError) and exc.result is not None
                waited = self.clock.now() - start
                limit = self.settings.setup_timeout
                if refused or waited >= limit:
                    raise ServiceError(
                        f"setup step '{name}' failed after {waited:.1f} s: {exc}"
                    ) from exc
                self.out(f"setup: {name}: {exc}; retrying ({waited:.0f} of {limit:.0f} s)")
                self.clock.sleep(0.2)

    def _wait_for(self, what: Callable[[], bool], seconds: float) -> None:
        """Observe the link until `what()` holds or `seconds` have passed."""
        end = self.clock.now() + seconds
        while not what() and self.clock.now() < end:
            self._stopped_in_setup()
            for msg, _ in self.link.receive(0.01):
                self._observe(msg)

    def _vehicle_items(self) -> list[MissionItem]:
        """Our mission as the vehicle holds it (ArduPilot: behind its home at item 0)."""
        assert self.origin is not None
        return self.profile.to_vehicle(self.items or [], self.origin)

    def _pick_profile(self, hb: Message) -> AutopilotProfile:
        """The profile `--autopilot` names, or the one the HEARTBEAT names (an autopilot no
        profile knows is refused: its custom modes mean other things, PX4's 1 is MANUAL and
        ArduSub's 1 ACRO, so arming it and asking for a mode would do what nobody asked)."""
        if self.settings.autopilot is not None:
            p = PROFILES[self.settings.autopilot]
            if hb.autopilot != p.mav_autopilot:
                raise VehicleBusyError(
                    f"system {self.target[0]} says it is autopilot {hb.autopilot}, not "
                    f"{p.title} (MAV_AUTOPILOT {p.mav_autopilot}) as --autopilot "
                    f"{p.name} says; nothing was sent"
                )
        else:
            try:
                p = identify(hb)
            except UnknownAutopilotError as exc:
                raise VehicleBusyError(
                    f"system {self.target[0]}: no vehicle interface profile for {exc} (wpt "
                    f"flies {', '.join(PROFILES)}); nothing was sent"
                ) from None
        skipped = set(p.state_streams) & set(self.link.skipping)
        if skipped:  # a fleet's services skip telemetry that is ArduPilot's state
            raise VehicleBusyError(
                f"system {self.target[0]} runs {p.title}, whose state comes in "
                f"{', '.join(sorted(skipped))}, which a fleet's services skip: fly it alone "
                "(wpt run without --fleet); nothing was sent"
            )
        self.out(f"system {self.target[0]}: {p.title}, flown as profile {p.name}")
        return p

    def _check_interface(self) -> None:
        """AUTOPILOT_VERSION must carry the interface tag: a vehicle that does not say it
        speaks wpt's interface is not armed (its modes and setpoints may mean other things)."""
        self._version = None
        result = self.command(
            mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        )
        self._wait_for(lambda: self._version is not None, 3.0)
        if self._version is None:
            raise ServiceError(f"no AUTOPILOT_VERSION from the vehicle (request: {result})")
        tag = bytes(self._version.flight_custom_version)
        if tag != INTERFACE_TAG:
            raise VehicleBusyError(
                f"system {self.target[0]} does not speak wpt's vehicle interface (its "
                f"AUTOPILOT_VERSION flight_custom_version is {tag!r}, not {INTERFACE_TAG!r}; "
                "see the README's interface table); nothing but requests was sent"
            )

    def _request_origin(self) -> tuple[float, float]:
        self.origin = None
        result = self.command(
            mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN
        )
        self._wait_for(lambda: self.origin is not None, 3.0)
        if self.origin is None:
            raise ServiceError(f"no GPS_GLOBAL_ORIGIN from the vehicle (request: {result})")
        return self.origin

    def _check_range(self, origin: tuple[float, float]) -> None:
        """Every way-point of our mission within the vehicle's local frame (before upload)."""
        for it in self.items or []:
            if it.command != mavlink.MAV_CMD_NAV_WAYPOINT:
                continue
            n, e, _ = to_ned(it.lat, it.lon, it.alt, origin)
            problem = range_problem(n, e, f"mission item {it.seq + 1}", origin)
            if problem is not None:
                raise MissionRangeError(f"{problem} (the vehicle's origin); nothing uploaded")

    def setup(self) -> None:
        """Find the vehicle, learn the origin, give it the mission, arm, hand over."""

        def waiting(elapsed: float) -> None:
            self._stopped_in_setup()
            self.out(f"waiting for a vehicle heartbeat ({elapsed:.0f} s)")

        hb = find_vehicle(self.link, self.settings.heartbeat_timeout, waiting, self.clock)
        self.target = (hb.get_srcSystem(), hb.get_srcComponent())
        self._last_frame_wall = self.clock.now()
        self.profile = self._pick_profile(hb)
        p = self.profile
        armed = hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if armed and hb.custom_mode == p.control:
            # one controller at a time: someone else is flying it; touch nothing
            raise VehicleBusyError(
                f"system {self.target[0]} is armed and in {p.control_mode}: another controller "
                f"holds it (nothing was sent; stop that controller or put the vehicle in "
                f"{p.hold_mode} first)"
            )
        if p.interface_tag is not None:
            self._step("vehicle interface (AUTOPILOT_VERSION)", self._check_interface)
        origin = self._step("origin (GPS_GLOBAL_ORIGIN)", self._request_origin)
        self.origin = origin
        if self.items is not None:
            items: list[MissionItem] = self.items
            self._check_range(origin)
            held = self._vehicle_items()
            self._step(
                "mission upload", lambda: self._mission_op(lambda c, now: c.upload(held, now))
            )
            self.out(f"uploaded {len(held)} mission items to system {self.target[0]}")
        else:
            client = self._step(
                "mission download", lambda: self._mission_op(lambda c, now: c.download(now))
            )
            items = self.items = p.from_vehicle(client.items)
            self.out(f"downloaded {len(client.items)} mission items from system {self.target[0]}")
        problem = mission_problem(items)
        if problem is not None:  # a vehicle's own mission we cannot fly
            raise ServiceError(f"the vehicle's mission cannot be flown: {problem[1]}")
        self.waypoints = mission_waypoints(
            Mission(
                items=tuple(items), home=(*origin, 0.0), cruise_speed=self.settings.cruise_speed
            ),
            origin,
            self.settings.acceptance_radius,
        )
        if not self.waypoints:
            raise ServiceError("the mission has no way-points")
        if self.settings.end_of_mission == "surface":  # a one-way-point mission heads on from home
            self.waypoints.append(surface_waypoint(self.waypoints, (0.0, 0.0), self.cfg.theta_max))
        self._step("fence", self._setup_fence)
        self._check_envelope_before_flight()
        self._step("telemetry rate (SET_MESSAGE_INTERVAL)", self._request_stream)
        self._step("arm and OFFBOARD", self._hand_over)

    def _setup_fence(self) -> None:
        """The plan's fence and rally points to the vehicle (after the mission), or, when the
        plan has no fence, the vehicle's own fence (if it advertises fences); the envelope the
        flight is held to: that fence and the model's max_depth."""
        caps = self._version.capabilities if self._version is not None else 0
        if self.plan_fence is not None:
            items = fence_items(self.plan_fence)
            self._mission_op(lambda c, now: c.upload(items, now), MISSION_TYPE_FENCE)
            self.fence = self.plan_fence
            self.out(f"uploaded a fence of {self.fence.describe()} to system {self.target[0]}")
        elif caps & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE:
            held = self._mission_op(lambda c, now: c.download(now), MISSION_TYPE_FENCE).items
            try:
                self.fence = fence_from_items(held)
            except ValueError as exc:
                raise ServiceError(f"the vehicle's {exc}") from None
            if not self.fence.empty:
                self.out(f"the vehicle's fence: {self.fence.describe()}")
        if self.plan_rally:
            rally = rally_items(self.plan_rally)
            self._mission_op(lambda c, now: c.upload(rally, now), MISSION_TYPE_RALLY)
        assert self.origin is not None
        self.envelope = Envelope(self.fence.local(self.origin), self.veh.max_depth)
        if self.fence.empty and math.isinf(self.veh.max_depth):
            self.envelope = None  # nothing to enforce

    def _check_envelope_before_flight(self) -> None:
        """Every way-point inside the fence and above the maximum depth (a downloaded mission
        or fence was not checked when the file was read)."""
        if self.envelope is None:
            return
        for wp in self.waypoints:
            problem = self.envelope.breach(wp.north, wp.east, wp.down)
            if problem is not None:
                raise ServiceError(
                    f"mission item {wp.seq + 1}: the way-point breaches the safety envelope "
                    f"(the fence and the maximum depth): {problem}; not flown"
                )

    def _within_envelope(self, sample: VehicleSample) -> bool:
        """The sample inside the fence and above the maximum depth; if not, the flight is
        aborted (`_abort_for_safety`)."""
        if self.envelope is None:
            return True
        problem = self.envelope.breach(sample.eta[0], sample.eta[1], sample.eta[2])
        if problem is None:
            return True
        self._abort_for_safety(problem, sample)
        return False

    def _abort_for_safety(self, problem: str, sample: VehicleSample) -> None:
        """A breach: neutral setpoint now, a STATUSTEXT, and the flight ends (finish(): thrust
        zero, fins neutral, HOLD, disarmed)."""
        n, e, d = sample.eta[0:3]
        self.breach = problem
        self.ended = (
            f"safety: {problem} at t = {sample.t:.2f} s (north {n:.1f}, east {e:.1f}, "
            f"depth {d:.1f} m): flight aborted, thrust zero, HOLD"
        )
        self.send_setpoint(NEUTRAL, msg_stamp(sample.t))
        self.link.send(
            mavlink.MAVLink_statustext_message(
                mavlink.MAV_SEVERITY_CRITICAL, f"wpt: BREACH {problem}: abort"[:50].encode()
            )
        )

    @property
    def _state_messages(self) -> frozenset[str]:
        """The telemetry the controller's state is made of, at the control rate: ODOMETRY,
        or ArduPilot's ATTITUDE and LOCAL_POSITION_NED (GLOBAL_POSITION_INT is not needed)."""
        return self.profile.control_streams

    def _request_stream(self) -> None:
        for name in sorted(self._state_messages):
            msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
            r = self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, self.period * 1e6)
            if r != mavlink.MAV_RESULT_ACCEPTED:
                raise ServiceError(
                    f"the vehicle refused {name} at {1 / self.period:g} Hz (MAV_RESULT {r})"
                )
        self._decline_skipped()

    def _decline_skipped(self) -> None:
        """SET_MESSAGE_INTERVAL(-1), "off", for each stream the link skips on arrival
        (Link.skip: a fleet's services, UNREAD_TELEMETRY): the vehicle need not build nor
        send what this service never reads. Without waiting for the ACKs: a vehicle that
        refuses sends them on, skipped as before. wpt-sim stops a stream only when no other
        live client wants it, so a ground station watching the vehicle still gets its
        telemetry; an autopilot that keeps one rate per link stops it for that link."""
        for name in sorted(self.link.skipping):
            self._set_interval(getattr(mavlink, f"MAVLINK_MSG_ID_{name}"), -1)

    def _hand_over(self) -> None:
        r = self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if r != mavlink.MAV_RESULT_ACCEPTED:
            raise ServiceError(f"the vehicle refused to arm (MAV_RESULT {r})")
        self.handed_over = True  # armed: finish() disarms
        self._prestream()
        p = self.profile
        r = self.command(mavlink.MAV_CMD_DO_SET_MODE, *p.set_mode_params(p.control_mode))
        if r != mavlink.MAV_RESULT_ACCEPTED:
            raise ServiceError(f"the vehicle refused {p.control_mode} mode (MAV_RESULT {r})")
        self._continuous = True
        self._mismatch = None  # what the vehicle said before it took our mission is moot
        self._heartbeat = None  # judge the vehicle by heartbeats from after the hand-over
        self._last_sample_wall = self.clock.now()
        # answer the newest state at once: a lockstep vehicle need not wait for its timeout
        self.send_setpoint(NEUTRAL, self._latest_stamp)
        # from the first leg on, the vehicle's current item is the NAV item flown to (item 0
        # may be a DO_CHANGE_SPEED, passed through)
        flying = min(self.ap.guidance.index, len(self.waypoints) - 1)
        self._set_mission_current(self.waypoints[flying].seq + self.profile.seq_offset)
        self.out(f"armed, {p.control_mode}: flying {len(self.waypoints)} way-points")

    def _prestream(self) -> None:
        """Setpoints before the control mode, for the profile's prestream_s of vehicle time
        (PX4 accepts OFFBOARD only once a stream flows): each state answered with the neutral
        setpoint (level at the present heading, no thrust)."""
        need = self.profile.prestream_s
        if need <= 0:
            return
        first: float | None = None
        end = self.clock.now() + max(5.0, 10 * need)
        while self.clock.now() < end:
            self._stopped_in_setup()
            for msg, _ in self.link.receive(0.01):
                self._observe(msg)
                if msg.get_type() not in self._state_messages or not self._from_vehicle(msg):
                    continue
                with contextlib.suppress(InvalidSampleError):
                    sample = self._sample_of(msg)
                    if sample is None:
                        continue  # half of a pair
                    self._last_eta = sample.eta
                t = stamp_s(msg)
                first = t if first is None else first
                self.send_setpoint(NEUTRAL, stamp_us(msg))
                if t - first >= need + PRESTREAM_MARGIN_S:
                    return
        raise ServiceError(f"no state to answer with setpoints before {self.profile.control_mode}")

    # ------------------------------------------------------------------ control
    def send_setpoint(
        self, cmd: ActuatorCommand, t_usec: int, res: StepResult | None = None
    ) -> None:
        """The profile's setpoint: the actuator command (wpt), or, at the guidance level, the
        LOS angles (15)-(16) of `res` with the surge law (36)'s thrust through the allocation
        (PX4: rpm / max rpm) or the leg's speed u_d (ArduSub). Without LOS angles (neutral):
        level at the present heading, no thrust (docs/equations.md 4.8)."""
        p = self.profile
        if p.setpoint == ACTUATORS:
            controls = controls_from_command(self.veh, cmd)
            self.link.send(
                mavlink.MAVLink_set_actuator_control_target_message(
                    t_usec, 0, self.target[0], self.target[1], controls
                )
            )
            return
        los = res.los if res is not None else None
        psi_now = self._last_eta[5] if self._last_eta is not None else 0.0
        theta, psi = (los.theta_d, los.psi_d) if los is not None else (0.0, psi_now)
        t_ms = round(t_usec / 1000)
        if p.setpoint == ATTITUDE:
            thrust = cmd.rpm / self.veh.propeller.max_rpm if los is not None else 0.0
            self.link.send(px4.attitude_target(self.target, t_ms, theta, psi, thrust))
        else:
            index = min(self.ap.guidance.index, len(self.waypoints) - 1)
            speed = self.waypoints[index].speed if los is not None and self.waypoints else 0.0
            self.link.send(ardupilot.velocity_target(self.target, t_ms, speed, theta, psi))

    def control_cycle(self, sample: VehicleSample, received_wall: float) -> None:
        """One control instant: guidance + controller + allocation, setpoint out."""
        res = autopilot_step(
            self.veh,
            self.cfg,
            self.ap,
            self.waypoints,
            sample.eta,
            sample.nu,
            sample.t,
            self.period,
        )
        c = res.command
        if not all(math.isfinite(x) for x in (c.rpm, c.rudder, c.dive)):
            self.ended = f"diverged at t = {sample.t:.2f} s: the controller's output is not finite"
            return
        self.ap = res.state
        self.last_result = res
        self._last_eta = sample.eta
        self.send_setpoint(res.command, msg_stamp(sample.t), res)
        sent = self.clock.now()
        self.timing.latency.append(sent - received_wall)
        self.sent_wall.append((sample.t, sent))
        self._record(sample, res)
        if res.event is not None:
            self._on_reached(res, sample)
        if res.complete:
            self.complete = True
            return
        if sample.t >= self._next_debug and res.law is not None and res.los is not None:
            self._next_debug = sample.t + DEBUG_PERIOD_S
            self._debug(sample, res)

    @property
    def trace(self) -> Trace:
        """The flown samples so far (built from `rows`: not for every control cycle)."""
        return self.rows.trace()

    def _record(self, sample: VehicleSample, res: StepResult) -> None:
        c = res.command  # the service sees its commands, not the actuators
        self.rows.record(
            sample.t, sample.eta, sample.nu, res, (c.rpm, c.rudder, c.dive), self.waypoints
        )

    def _on_reached(self, res: StepResult, sample: VehicleSample) -> None:
        ev = res.event
        assert ev is not None
        self.events.append(ev)
        w = self.ap.controller.w_hat
        self.out(
            f"way-point {ev.reached + 1}/{len(self.waypoints)} reached at t = {ev.t:.1f} s, "
            f"{ev.distance:.2f} m; w_hat = ({w[0]:.0f}, {w[1]:.0f}, {w[2]:.0f}) N"
        )
        nxt = ev.reached + 1
        offset = self.profile.seq_offset
        if nxt < len(self.waypoints):
            self._set_mission_current(self.waypoints[nxt].seq + offset)
        else:  # the last way-point: the mission is complete
            self._set_mission_current(len(self.items or ()) + offset)

    def _set_mission_current(self, seq: int) -> None:
        """MAV_CMD_DO_SET_MISSION_CURRENT, unacknowledged (a lost one is repaired by the next):
        the vehicle's MISSION_CURRENT names the item being flown and it sends
        MISSION_ITEM_REACHED for the one left, to every peer. seq = the number of items says
        the last was reached: the mission is complete (the `wpt` interface; README, `wpt run`)."""
        self.link.send(
            mavlink.MAVLink_command_long_message(
                self.target[0],
                self.target[1],
                mavlink.MAV_CMD_DO_SET_MISSION_CURRENT,
                0,
                seq,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        )

    def _debug(self, sample: VehicleSample, res: StepResult) -> None:
        t_us = msg_stamp(sample.t)
        law, los = res.law, res.los
        assert law is not None and los is not None
        w = self.ap.controller.w_hat
        for name, v in (
            (b"WPT_LOS", (float(self.ap.guidance.index), float(los.e), float(law.z1[2]))),
            (b"WPT_WHATF", w[0:3]),
            (b"WPT_WHATM", w[3:6]),
        ):
            self.link.send(mavlink.MAVLink_debug_vect_message(name, t_us, *map(float, v)))

    def _reject(self, kind: str, text: str) -> None:
        """Count a rejected input; log the first of a kind and then at each doubling."""
        n = self._rejections[kind] = self._rejections.get(kind, 0) + 1
        if n & (n - 1) == 0:
            log.warning("ignored %s (%d so far): %s", kind, n, text)

    def _sample_of(self, msg: Message) -> VehicleSample | None:
        """The state a message completes: ODOMETRY alone, or ArduPilot's ATTITUDE and
        LOCAL_POSITION_NED of one time_boot_ms, whichever comes second (they are separate
        messages, and over Zenoh separate keys: either may come first). None until both."""
        kind = msg.get_type()
        if kind == "ODOMETRY":
            return sample_from_odometry(msg, self._psi)
        self._pair[kind] = msg
        att, pos = self._pair.get("ATTITUDE"), self._pair.get("LOCAL_POSITION_NED")
        if att is None or pos is None or att.time_boot_ms != pos.time_boot_ms:
            return None
        self._pair.clear()  # one sample per pair
        return sample_from_attitude_and_position(att, pos, self._psi)

    def handle_odometry(self, msg: Message, received_wall: float) -> None:
        """A state message (ODOMETRY, or ArduPilot's pair): a control cycle at each instant."""
        try:
            sample = self._sample_of(msg)
            if sample is None:
                return
            problem = state_problem(sample.eta, sample.nu, self.top_speed)
            if problem is not None:
                raise InvalidSampleError(f"implausible {msg.get_type()}: {problem}")
            last = self._last_good_t
            flowing = received_wall - self._last_sample_wall < 1.0  # not after a silence
            if last is not None and flowing and sample.t > last + MAX_TIME_JUMP_S:
                raise InvalidSampleError(
                    f"{msg.get_type()} time jumps {sample.t - last:.3g} s ahead"
                )
        except InvalidSampleError as exc:
            self.timing.invalid_samples += 1
            self._reject(str(exc).split(":")[0], f"{exc}; neutral setpoint")
            if self._invalid_since is None:
                self._invalid_since = received_wall
            elif received_wall - self._invalid_since > DIVERGED_AFTER_S and self.ended is None:
                last = self.rows.last_t
                t = last if last is not None else stamp_s(msg)
                self.ended = (
                    f"diverged at t = {t:.2f} s: {exc} for "
                    f"{received_wall - self._invalid_since:.1f} s"
                )
            self.send_setpoint(NEUTRAL, msg_stamp(stamp_s(msg)))
            return
        self._invalid_since = None
        self._last_good_t = sample.t
        self._psi = sample.eta[5]
        self._sample_gap = received_wall - self._last_sample_wall
        self._last_sample_wall = received_wall
        if not self._within_envelope(sample):
            return
        if self._next_t is None or sample.t < self._next_t - 10 * self.period:
            # first sample, or the vehicle's clock went back (it restarted): re-anchor
            self._continuous = self._continuous and self._next_t is None
            self._next_t = sample.t
            self._rate_window = (sample.t, self.timing.overruns)
        if sample.t + INSTANT_TOLERANCE_S < self._next_t:
            return  # between control instants
        skipped = int((sample.t - self._next_t) / self.period + 1e-6)
        self.timing.overruns += skipped
        self._next_t += (skipped + 1) * self.period
        self._watch_rate(sample.t)
        self.control_cycle(sample, received_wall)

    def _watch_rate(self, t: float) -> None:
        """Every RATE_WINDOW_S of vehicle time: if more than a tenth of the control instants
        had no sample (the stream slowed: another client may have changed its rate), ask for
        the rate again and say so."""
        t0, overruns0 = self._rate_window
        if t - t0 < RATE_WINDOW_S:
            return
        missed = self.timing.overruns - overruns0
        if missed > 0.1 * (t - t0) / self.period:
            self._reject(
                "slow ODOMETRY",
                f"{missed} of {round((t - t0) / self.period)} "
                f"control instants had no sample; asking for {1 / self.period:g} Hz "
                "again",
            )
            self._ask_for_odometry()
        self._rate_window = (t, self.timing.overruns)

    def _ask_for_odometry(self) -> None:
        """SET_MESSAGE_INTERVAL(the state's streams, our period) without waiting for its ACK:
        the stream itself is the answer (setup asks through `command`, which waits)."""
        for name in sorted(self._state_messages):
            self._set_interval(getattr(mavlink, f"MAVLINK_MSG_ID_{name}"), self.period * 1e6)

    def _set_interval(self, msg_id: int, interval_us: float) -> None:
        """SET_MESSAGE_INTERVAL to the vehicle, its ACK not awaited (-1: off)."""
        self.link.send(
            mavlink.MAVLink_command_long_message(
                self.target[0],
                self.target[1],
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                msg_id,
                interval_us,
                0,
                0,
                0,
                0,
                0,
            )
        )

    def _vehicle_lost_control(self) -> bool:
        """Disarmed (it rebooted) or out of OFFBOARD (it failed safe) since our hand-over."""
        hb = self._heartbeat
        if hb is None:
            return False
        return (
            not (hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            or hb.custom_mode != self.profile.control
        )

    def run(self, fly: Callable[[Service], None] | None = None) -> bool:
        """Setup -> Flying (<-> Recovering) -> Finishing -> Done; True when the mission
        completed. Raises FlightEndedError when the flight ended early (lost, diverged).
        `fly` flies the vehicle once it is handed over: by default `Service.fly`, this
        thread's own loop; a fleet passes its shared loop's (service.fleet.FlightLoop)."""
        self._enter(Phase.SETUP)
        self.setup()
        self._enter(Phase.FLYING)
        self._cpu0 = time.process_time()  # a measurement, not a clock the loop waits on
        self._next_gcs_hb = self.clock.now()
        try:
            (fly or Service.fly)(self)
        finally:
            self.timing.cpu_s = time.process_time() - self._cpu0
            self._enter(Phase.FINISHING)
            self.finish()
            self._enter(Phase.DONE)
        if self.ended is not None and not self.complete:
            raise (SafetyBreachError if self.breach else FlightEndedError)(self.ended)
        return self.complete

    def fly(self) -> None:
        """Control instants until the mission completes, the flight ends or stop() is called;
        a vehicle that leaves our control is set up again (Recovering)."""
        while True:
            flight = self.fly_once(self._receive_timeout(self.clock.now()))
            if flight is Flight.OVER:
                return
            if flight is Flight.LOST_CONTROL:
                self.recover()

    def fly_once(self, timeout: float, woke: float | None = None) -> Flight:
        """One pass of the flight loop: the ground station's HEARTBEAT when due, what the
        link holds (waiting up to `timeout`), a control cycle for each ODOMETRY at a control
        instant, then the link watch. `woke`: when the caller woke for this input (a loop
        serving many vehicles), the latency's start; by default when the input is read."""
        if self._stop or self.complete:
            return Flight.OVER
        now = self.clock.now()
        if now >= self._next_gcs_hb:
            self._send_gcs_heartbeat()
            self._next_gcs_hb = now + 1.0
        batch = self.link.receive(timeout)
        received = self.clock.now() if woke is None else woke
        if batch:
            self._last_rx = now
        for msg, _ in batch:
            self._observe(msg)
            kind = msg.get_type()
            if kind in self._state_messages and self._from_vehicle(msg) and not self.breach:
                self.handle_odometry(msg, received)
            if self.complete:
                return Flight.OVER
        self._watch_link(self.clock.now())
        if self.ended is not None:
            return Flight.OVER
        if self._vehicle_lost_control():
            return Flight.LOST_CONTROL
        return Flight.ON

    def recover(self) -> None:
        """The vehicle left our control: set it up again, then fly on."""
        self._enter(Phase.RECOVERING)
        self._recover()
        self._enter(Phase.FLYING)

    def _receive_timeout(self, now: float) -> float:
        """Wait "spin": poll without sleeping just before the next state is due, and while
        states come faster than the period (lockstep: waking from select costs ~0.1 ms, most
        of a cycle); sleep otherwise (the setpoint sent, the next state 20 ms away).
        Wait "block": sleep until a datagram arrives, waking at
        least every BLOCK_WAKE_S to watch the link."""
        if not self.link.spin:
            return max(0.0, min(BLOCK_WAKE_S, self._next_gcs_hb - now))
        wake = self._last_sample_wall + self.period - WAKE_AHEAD_S  # the next state, early
        expecting = wake <= now <= wake + WAKE_AHEAD_S + SPIN_S  # not when it is overdue
        # states faster than the period (a lockstep vehicle): the next follows our setpoint
        paced = self._sample_gap < 0.5 * self.period and now - self._last_rx < SPIN_S
        quiet = not (expecting or paced)
        timeout = min(0.005, wake - now) if now < wake else 0.005
        return self.link.poll_timeout(quiet, timeout)

    def _watch_link(self, now: float) -> None:
        """Stale telemetry: neutral setpoints, a line at 0.25 s and at each doubling of the
        silence, the stream re-requested after 1 s; a silent vehicle ends the run."""
        silent = now - self._last_frame_wall
        if silent > self.settings.link_timeout:
            t = self.rows.last_t or 0.0
            self.ended = f"lost the vehicle at t = {t:.2f} s (silent for {silent:.1f} s)"
            return
        stale = now - self._last_sample_wall
        if stale <= self.settings.stale_after:
            self._stale_logged = 0.0
            return
        if self._stale_logged == 0.0:
            self.timing.stale_events += 1
            self._continuous = False
        if stale >= max(self.settings.stale_after, 2 * self._stale_logged):
            log.warning("telemetry stale for %.2f s: neutral setpoints", stale)
            self._stale_logged = stale
            self.send_setpoint(NEUTRAL, 0)
            if stale >= REREQUEST_AFTER_S:  # the stream may have been stopped: ask again
                self._ask_for_odometry()

    def _recover(self) -> None:
        """The vehicle came back disarmed (rebooted) or failed safe: set it up again."""
        log.warning("vehicle left OFFBOARD control (restart or failsafe): setting it up again")
        self._heartbeat = None
        try:
            ours = self._vehicle_items()
            held = self._mission_op(lambda c, now: c.download(now)).items
            if not same_items(held, ours):
                self._mission_op(lambda c, now: c.upload(ours, now))
            if self.plan_fence is not None:  # a restarted vehicle holds no fence: ours again
                fence = fence_items(self.plan_fence)
                got = self._mission_op(lambda c, now: c.download(now), MISSION_TYPE_FENCE).items
                if not same_items(got, fence):
                    self._mission_op(lambda c, now: c.upload(fence, now), MISSION_TYPE_FENCE)
            self._hand_over()
            self._decline_skipped()  # a restarted vehicle forgot what we declined
            self._next_t = None
            # the integral and the dynamic states start afresh (the vehicle may have been
            # anywhere meanwhile); w_hat, bounded by its projection, keeps what it learned
            cs = self.ap.controller
            self.ap = replace(self.ap, controller=ControllerState(w_hat=cs.w_hat))
        except (MissionTransferError, ServiceError) as exc:
            log.warning("recovery failed, will retry: %s", exc)

    def finish(self) -> None:
        """End of mission or shutdown: thrust zero, fins neutral, HOLD, disarm (best effort)."""
        if not self.handed_over:
            return  # never armed by us: leave the vehicle as we found it
        self.handed_over = False
        for _ in range(3):
            self.send_setpoint(NEUTRAL, 0)
        for cmd, params in (
            (mavlink.MAV_CMD_DO_SET_MODE, self.profile.set_mode_params(self.profile.hold_mode)),
            (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0,)),
        ):
            try:
                self.command(cmd, *params, timeout=0.5, retries=2)
            except ServiceError as exc:
                log.warning("%s", exc)

    def summary(self) -> dict:
        """wpt simulate's summary of the flown samples, plus the loop's timing."""
        lat = sorted(self.timing.latency)
        out: dict = {"reached": len(self.events), "total": len(self.waypoints)}
        trace = self.trace
        if trace.t:
            res = SimResult(
                vehicle=self.veh.name,
                waypoints=self.waypoints,
                start=trace.eta[0],
                trace=trace,
                events=self.events,
                complete=self.complete,
                sim_time_s=trace.t[-1] - trace.t[0],
                # the same span in wall time: first to last control cycle (not setup, not end)
                wall_time_s=self.sent_wall[-1][1] - self.sent_wall[0][1],
                final_w_hat=self.ap.controller.w_hat,
            )
            out = summarize(res)
        out.update(
            cycles=len(lat),
            latency_median_ms=None if not lat else 1e3 * lat[len(lat) // 2],
            latency_p99_ms=None if not lat else 1e3 * percentile(lat, 99),
            overruns=self.timing.overruns,
            # the process's CPU per control cycle while flying, ms (one vehicle per process)
            cpu_per_cycle_ms=1e3 * self.timing.cpu_s / len(lat) if lat else None,
            stale_events=self.timing.stale_events,
            invalid_samples=self.timing.invalid_samples,
            foreign_frames=self.timing.foreign_frames,
        )
        st = self.link.codec.stats
        out["link"] = {
            "received": st.received,
            "lost": st.lost if st.counts_loss else None,  # None: not counted (Link.skip)
            "bad_frames": st.bad_frames,
            "bad_signatures": st.bad_signature,
            "foreign_datagrams": getattr(self.link.transport, "foreign", 0),
            "oversized_samples": getattr(self.link.transport, "oversized", 0),
            "bad_encoding_samples": getattr(self.link.transport, "bad_encoding", 0),
            "skipped_samples": getattr(self.link.transport, "skipped", 0),  # UNREAD_TELEMETRY
        }
        return out
