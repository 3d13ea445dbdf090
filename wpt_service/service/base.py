"""One vehicle's MAVLink peer, under every phase of `wpt run` (service.daemon): the link,
commands and mission transfers, what the vehicle says (its heartbeat, origin, mission
progress, state messages), and the profile's setpoints."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from wpt_service.cmdline.alive import AliveFile
from wpt_service.core.autopilot import AutopilotState, StepResult
from wpt_service.core.closed_loop import Series, TraceRows
from wpt_service.core.controller import ControllerConfig
from wpt_service.core.estimator import EstimatorState
from wpt_service.core.guidance import Waypoint
from wpt_service.core.manoeuvres import turning_radius
from wpt_service.core.model import ActuatorCommand, Vehicle, top_speed
from wpt_service.core.progress import ProgressWatch, Verdict
from wpt_service.links.link import SYSTEM_CLOCK, Clock, Link
from wpt_service.service.connection import run_exchange
from wpt_service.service.errors import (
    ServiceError,
    ServiceStoppedError,
)
from wpt_service.service.settings import (
    Phase,
    ServiceSettings,
)
from wpt_service.wire.autopilots import (
    PROFILES,
    AutopilotProfile,
    ardupilot,
    px4,
)
from wpt_service.wire.autopilots.profile import ACTUATORS, ATTITUDE
from wpt_service.wire.codec import Message, mavlink
from wpt_service.wire.command_protocol import CommandClient, CommandError
from wpt_service.wire.contract import (
    VehicleSample,
    boot_ms_apart,
    controls_from_command,
    extend_boot_ms,
    sample_from_attitude_and_position,
    sample_from_odometry,
)
from wpt_service.wire.fence import (
    Envelope,
    Fence,
    RallyPoint,
)
from wpt_service.wire.geodesy import latlon_problem
from wpt_service.wire.mission_protocol import MissionClient, MissionTransferError
from wpt_service.wire.missions import (
    MissionItem,
)
from wpt_service.wire.statustext import StatusTexts
from wpt_service.wire.vehicle_model import model_of

if TYPE_CHECKING:
    import numpy as np

    from wpt_service.view.flight_view import FlightView

log = logging.getLogger("wpt")

#: latencies a status line's p99 is taken from at most (a uniform sample of its window's)
STATUS_SAMPLES = 1 << 14

#: ATTITUDE and LOCAL_POSITION_NED pair up when their stamps are at most this fraction of a
#: control period apart (less than half: no message can pair with two)
PAIR_WITHIN = 0.4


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


def msg_stamp(t: float) -> int:
    """A vehicle time (s) as a uint64 time_usec, clamped: an absurd stamp echoed back must
    not overflow the field."""
    if not math.isfinite(t) or t <= 0.0:
        return 0
    return min(round(t * 1e6), 2**64 - 1)


class ServiceBase:
    """What every phase of a `Service` uses: its state, and the vehicle's link."""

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
        self.alive = AliveFile.from_env()  # WPT_ALIVE_FILE, touched by the control cycles
        #: the plan's fence, uploaded after the mission; None or empty: the vehicle's own is
        #: downloaded and enforced. `envelope` is what the flight is held to (fence + max depth)
        self.plan_fence = fence if fence is not None and not fence.empty else None
        self.plan_rally = tuple(rally)
        self.fence = Fence()
        self.envelope: Envelope | None = None
        self.breach: str | None = None  # why the flight was aborted for safety
        self.handed_over = False  # armed and in OFFBOARD by us: finish() must undo it
        self.ended: str | None = None  # why the flight ended early (lost, diverged)
        #: the progress watch (core/progress.py), built at the first control cycle from the
        #: vehicle's position then; its verdict when it ended the flight
        self.progress: ProgressWatch | None = None
        self.watched: Verdict | None = None
        #: the vehicle's turning radius for the watch's patience, m: a 240 s manoeuvre on the
        #: model (tens of ms to 0.6 s), flown here and not in the first control cycle, where it
        #: stalled the loop (and a burst of datagrams overflowed the socket meanwhile)
        self.turn_radius_m = turning_radius(veh)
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
        self._est: EstimatorState | None = None  # the state estimate (settings.estimator)
        self._est_gains: np.ndarray | None = None
        #: ArduPilot: the newest ATTITUDE and LOCAL_POSITION_NED, until they pair up
        self._pair: dict[str, Message] = {}
        #: the newest time_boot_ms on the vehicle's unbroken clock, ms (`extend_boot_ms`)
        self._boot_ms: int | None = None
        self.origin: tuple[float, float] | None = None
        self.waypoints: list[Waypoint] = []
        self.ap = AutopilotState()
        self.timing = LoopTiming()
        self.complete = False
        self._stop = False
        #: fly on the newest state of each kind a pass finds, never on one it overtook: set by
        #: a fleet's loop (service.fleet.FlightLoop), which reports the instants so missed
        self.newest_state_only = False
        self._next_t: float | None = None  # the next control instant, vehicle time
        self._instants = (0.0, 0)  # (anchor, instants since): _next_t = anchor + n * period
        self._psi: float | None = None
        self._last_sample_wall = self.clock.now()
        self._sample_gap = math.inf  # wall time between the last two accepted states
        self._next_debug = 0.0
        #: the status line's window (Service._status): its start (vehicle time, cycles,
        #: overruns, stale events) and its latencies, a bounded sample of them
        self._status_from: tuple[float, int, int, int] | None = None
        self._status_latency = Series(STATUS_SAMPLES)
        self._flight_start: float | None = None  # vehicle time of the first control cycle
        #: the flight's clock less the vehicle's, s: 0 until the vehicle's clock goes back (a
        #: reboot), then what makes the flight's go on from its last control cycle
        self._flight_offset = 0.0
        self._heartbeat: Message | None = None
        self._version: Message | None = None  # the vehicle's AUTOPILOT_VERSION
        self._said_model: str | None = None  # the model the vehicle says it is (WPT_MODEL)
        self._texts = StatusTexts()  # the vehicle's STATUSTEXTs, chunks put together
        self._latest_stamp = 0  # time_usec of the newest ODOMETRY seen
        self._states_seen = 0  # state messages (ODOMETRY, or ArduPilot's pair) observed
        self.events: list = []  # GuidanceEvents, as wpt simulate records them
        self.rows = TraceRows()  # the flown samples, as wpt simulate records them (`trace`)
        self.sent_wall = Series()  # (vehicle time, wall time) per setpoint
        self._cpu0 = 0.0  # process CPU time when the statistics began
        self._next_gcs_hb = 0.0  # when our next HEARTBEAT is due (wall clock)
        self._last_rx = 0.0  # when input last came (wall clock)
        #: the flight's viewer (Foxglove live and/or MCAP; view/flight_view.py), or None
        self.view: FlightView | None = None
        self._view_mission = False  # the mission shown to the viewer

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
            if self.view is not None:
                self._note_mode(self._heartbeat, msg)
            self._heartbeat = msg
            self._judge_mission(msg)
        elif kind in ("AUTOPILOT_VERSION", "PARAM_EXT_VALUE"):
            self._observe_identity(msg)
        elif kind == "GPS_GLOBAL_ORIGIN" and self.origin is None:
            lat, lon = msg.latitude * 1e-7, msg.longitude * 1e-7
            if latlon_problem(lat, lon) is None:
                self.origin = (lat, lon)
        elif kind in self._state_messages:  # ODOMETRY, or ArduPilot's pair
            self._latest_stamp = self.vehicle_us(msg)
            self._states_seen += 1
        elif kind == "MISSION_CURRENT":
            self._observe_mission_count(msg)
        elif kind == "STATUSTEXT":
            self._observe_text(msg)

    def show_in(self, view: FlightView) -> None:
        """Show the flight in `view` (Foxglove live, MCAP): its cycles, mode changes, the
        vehicle's STATUSTEXTs and every line `out` prints, on the vehicle's clock."""
        self.view = view
        out = self.out
        self.out = view.tee(out)
        view.vehicle_time = lambda: self._latest_stamp * 1e-6 if self._latest_stamp else None

    def _observe_text(self, msg: Message) -> None:
        """A STATUSTEXT (its chunks put together): logged, and to the viewer."""
        text = self._texts.feed(msg)
        if text is not None:
            log.info("vehicle: %s", text)
            if self.view is not None:
                self.view.note(text, msg.severity, name="vehicle")

    def _note_mode(self, before: Message | None, hb: Message) -> None:
        """A change of the vehicle's mode or arming, to the viewer's log."""
        armed = bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if before is not None:
            was = bool(before.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if (before.custom_mode, was) == (hb.custom_mode, armed):
                return
        assert self.view is not None
        self.view.note(
            f"vehicle mode {self.profile.mode_name(hb.custom_mode)}, "
            f"{'armed' if armed else 'disarmed'}",
            name="vehicle",
        )

    def _observe_identity(self, msg: Message) -> None:
        """What the vehicle says it is: its AUTOPILOT_VERSION, its model (WPT_MODEL)."""
        if msg.get_type() == "AUTOPILOT_VERSION":
            self._version = msg
        else:
            self._said_model = model_of(msg) or self._said_model

    def _observe_mission_count(self, msg: Message) -> None:
        """MISSION_CURRENT's total in flight against the mission we fly (spec: total 0 = not
        reported, UINT16_MAX = no mission). Judged at the next HEARTBEAT: a vehicle that
        restarted (disarmed) is set up again instead."""
        if not self.handed_over or self.items is None:
            return
        held = 0 if msg.total == 65535 else msg.total
        ours = len(self.items) + self.profile.seq_offset
        if msg.total != 0 and held != ours and self._mismatch is None:
            self._mismatch = held
            self._judge_mission(None)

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

    @property
    def _state_messages(self) -> frozenset[str]:
        """The telemetry the controller's state is made of, at the control rate: ODOMETRY,
        or ArduPilot's ATTITUDE and LOCAL_POSITION_NED (GLOBAL_POSITION_INT is not needed)."""
        return self.profile.control_streams

    def _decline_skipped(self) -> None:
        """SET_MESSAGE_INTERVAL(-1), "off", for each stream the link skips on arrival
        (Link.skip: a fleet's services, UNREAD_TELEMETRY): the vehicle need not build nor
        send what this service never reads. Without waiting for the ACKs: a vehicle that
        refuses sends them on, skipped as before. wpt-sim stops a stream only when no other
        live client wants it, so a ground station watching the vehicle still gets its
        telemetry; an autopilot that keeps one rate per link stops it for that link."""
        for name in sorted(self.link.skipping):
            self._set_interval(getattr(mavlink, f"MAVLINK_MSG_ID_{name}"), -1)

    def send_setpoint(
        self, cmd: ActuatorCommand, t_usec: int, res: StepResult | None = None
    ) -> None:
        """The profile's setpoint (`setpoint_message`) to the vehicle."""
        self.link.send(self.setpoint_message(cmd, t_usec, res))

    def setpoint_message(
        self, cmd: ActuatorCommand, t_usec: int, res: StepResult | None = None
    ) -> Message:
        """The profile's setpoint: the actuator command (wpt), or, at the guidance level, the
        LOS angles (15)-(16) of `res` with the surge law (36)'s thrust through the allocation
        (PX4: rpm / max rpm) or the leg's speed u_d (ArduSub). Without LOS angles (neutral):
        level at the present heading, no thrust (docs/equations.md 4.8)."""
        p = self.profile
        if p.setpoint == ACTUATORS:
            controls = controls_from_command(self.veh, cmd)
            return mavlink.MAVLink_set_actuator_control_target_message(
                t_usec, 0, self.target[0], self.target[1], controls
            )
        los = res.los if res is not None else None
        psi_now = self._last_eta[5] if self._last_eta is not None else 0.0
        theta, psi = (los.theta_d, los.psi_d) if los is not None else (0.0, psi_now)
        t_ms = round(t_usec / 1000)
        if p.setpoint == ATTITUDE:
            thrust = cmd.rpm / self.veh.propeller.max_rpm if los is not None else 0.0
            return px4.attitude_target(self.target, t_ms, theta, psi, thrust)
        index = min(self.ap.guidance.index, len(self.waypoints) - 1)
        speed = self.waypoints[index].speed if los is not None and self.waypoints else 0.0
        return ardupilot.velocity_target(self.target, t_ms, speed, theta, psi)

    def _set_mission_current(self, seq: int) -> None:
        """MAV_CMD_DO_SET_MISSION_CURRENT, unacknowledged (a lost one is repaired by the next):
        the vehicle's MISSION_CURRENT names the item being flown and it sends
        MISSION_ITEM_REACHED for the one left, to every peer. seq = the number of items says
        the last was reached: the mission is complete (the `wpt` interface; docs/sitl.md)."""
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

    def _reject(self, kind: str, text: str) -> None:
        """Count a rejected input; log the first of a kind and then at each doubling."""
        n = self._rejections[kind] = self._rejections.get(kind, 0) + 1
        if n & (n - 1) == 0:
            log.warning("ignored %s (%d so far): %s", kind, n, text)

    def vehicle_us(self, msg: Message) -> int:
        """A state message's time on the vehicle's clock, us: time_usec, or time_boot_ms run
        on through its wrap at 49.7 days (`extend_boot_ms`: a clock sent back to 0 by a
        reboot still goes back)."""
        if hasattr(msg, "time_usec"):
            return int(msg.time_usec)
        self._boot_ms = extend_boot_ms(msg.time_boot_ms, self._boot_ms)
        return self._boot_ms * 1000

    def vehicle_s(self, msg: Message) -> float:
        """`vehicle_us` in s."""
        return self.vehicle_us(msg) * 1e-6

    def _sample_of(self, msg: Message, within_s: float | None = None) -> VehicleSample | None:
        """The state a message completes: ODOMETRY alone, or ArduPilot's ATTITUDE and
        LOCAL_POSITION_NED, whichever comes second (they are separate messages, and over
        Zenoh separate keys: either may come first). A pair is two stamps at most
        `within_s` apart (default PAIR_WITHIN of a period: ArduPilot stamps each message as
        it sends it, so one pass of its streams may differ by a few ms). None until both."""
        kind = msg.get_type()
        if kind == "ODOMETRY":
            return sample_from_odometry(msg, self._psi)
        self._pair[kind] = msg
        att, pos = self._pair.get("ATTITUDE"), self._pair.get("LOCAL_POSITION_NED")
        if att is None or pos is None:
            return None
        within_ms = 1e3 * (PAIR_WITHIN * self.period if within_s is None else within_s)
        if boot_ms_apart(att.time_boot_ms, pos.time_boot_ms) > within_ms:
            return None
        self._pair.clear()  # one sample per pair
        t_ms = self.vehicle_us(pos) // 1000
        return sample_from_attitude_and_position(att, pos, self._psi, t_ms)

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
