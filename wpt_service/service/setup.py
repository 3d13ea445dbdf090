"""The setup phase of `wpt run` (and its recovery): find the vehicle and its profile, learn
the origin, give it the mission and fence, check the envelope, ask for the state streams,
arm and hand over. Each step is retried for up to `setup_timeout` s."""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Callable
from dataclasses import replace
from typing import TypeVar

from wpt_service.core.autopilot import NEUTRAL
from wpt_service.core.controller import ControllerState
from wpt_service.core.guidance import anticipation_text
from wpt_service.core.model_names import VEHICLE_NAMES
from wpt_service.service.base import ServiceBase
from wpt_service.service.connection import find_vehicle
from wpt_service.service.errors import (
    MissionRangeError,
    ModelMismatchError,
    ServiceError,
    VehicleBusyError,
)
from wpt_service.service.settings import (
    MODEL_WAIT_S,
    PRESTREAM_MARGIN_S,
    STREAM_WAIT_S,
    UNREAD_TELEMETRY,
)
from wpt_service.wire.autopilots import (
    PROFILES,
    AutopilotProfile,
    UnknownAutopilotError,
    autopilot_name,
    identify,
)
from wpt_service.wire.codec import Message, mavlink
from wpt_service.wire.contract import (
    INTERFACE_TAG,
    InvalidSampleError,
)
from wpt_service.wire.fence import (
    MISSION_TYPE_FENCE,
    MISSION_TYPE_RALLY,
    Envelope,
    fence_from_items,
    fence_items,
    rally_items,
)
from wpt_service.wire.mission_commands import refusal_hint, vehicle_problem
from wpt_service.wire.mission_protocol import MissionTransferError, same_items
from wpt_service.wire.missions import (
    Mission,
    MissionItem,
    mission_problem,
    prepare_flight,
    vehicle_envelope,
)
from wpt_service.wire.vehicle_model import MODEL_PARAM, model_request

log = logging.getLogger("wpt")
T = TypeVar("T")


class SetupPhase(ServiceBase):
    """Setup and recovery: the steps before the flight, and again after a restart."""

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

    def _pick_profile(self, hb: Message) -> AutopilotProfile:
        """The profile `--autopilot` names, or the one the HEARTBEAT names (an autopilot no
        profile knows is refused: its custom modes mean other things, PX4's 1 is MANUAL and
        ArduSub's 1 ACRO, so arming it and asking for a mode would do what nobody asked)."""
        if self.settings.autopilot is not None:
            p = PROFILES[self.settings.autopilot]
            if hb.autopilot != p.mav_autopilot:
                raise VehicleBusyError(
                    f"system {self.target[0]} says it is {autopilot_name(hb.autopilot)}, not "
                    f"{p.title} (MAV_AUTOPILOT {p.mav_autopilot}) as --autopilot "
                    f"{p.name} says: leave --autopilot out to fly it as it says; nothing was sent"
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
                "see docs/interface.md); nothing but requests was sent"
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
        """Every item of our mission as the vehicle about `origin` allows it (each command's own
        vehicle check: a way-point within the vehicle's local frame), before upload."""
        env = vehicle_envelope(self.veh, origin)
        for it in self.items or []:
            problem = vehicle_problem(it, env)
            if problem is not None:
                raise MissionRangeError(
                    f"mission item {it.seq + 1}: {problem[1]} (the vehicle's origin)"
                    f"{refusal_hint(problem[0])}; nothing uploaded"
                )

    def setup(self) -> None:
        """Find the vehicle, learn the origin, give it the mission, arm, hand over."""
        self._identify()
        origin = self._step("origin (GPS_GLOBAL_ORIGIN)", self._request_origin)
        if self.items is not None:
            self._check_range(origin)
            held = self._vehicle_items()
            self._step(
                "mission upload", lambda: self._mission_op(lambda c, now: c.upload(held, now))
            )
            self.out(f"uploaded {len(held)} mission items to system {self.target[0]}")
        else:
            self.items = self.profile.from_vehicle(self._download_mission())
        self._plan_waypoints(self.items, origin)
        self._step("fence", self._setup_fence)
        self._check_envelope_before_flight()
        self._step("telemetry rate (SET_MESSAGE_INTERVAL)", self._request_stream)
        self._step("arm and OFFBOARD", self._hand_over)

    def _identify(self) -> Message:
        """Wait for the vehicle's HEARTBEAT, pick its profile, refuse a vehicle another
        controller holds, check the interface tag (wpt): nothing but requests is sent."""

        def waiting(elapsed: float, why: str | None) -> None:
            self._stopped_in_setup()
            told = "" if why is None else f"; {why}"
            self.out(f"waiting for a vehicle heartbeat ({elapsed:.0f} s{told})")

        hb = find_vehicle(self.link, self.settings.heartbeat_timeout, waiting, self.clock)
        self.target = (hb.get_srcSystem(), hb.get_srcComponent())
        self._last_frame_wall = self.clock.now()
        self.profile = self._pick_profile(hb)
        p = self.profile
        # the telemetry this profile's loop never reads is counted, not decoded (its frames
        # still reach the tlog and are counted for loss)
        self.link.codec.leave_undecoded(UNREAD_TELEMETRY - set(p.state_streams))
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
        self._check_model()
        return hb

    def _check_model(self) -> None:
        """The model the controller flies against the one the vehicle says it is (WPT_MODEL,
        wire.vehicle_model): a vehicle that names another is refused, and so is one that names
        none when no model was given (the default would fly a 5 m, 1.3 t AUV's model)."""
        self._said_model = None
        for _ in range(2):  # once more if the first request or its answer was lost
            self.link.send(model_request(self.target))
            self._wait_for(lambda: self._said_model is not None, MODEL_WAIT_S / 2)
            if self._said_model is not None:
                break
        ours, said = self.veh.table.model, self._said_model
        given = self.settings.model_from
        who = f"system {self.target[0]} ({self.profile.title})"
        if said is None and given is None:
            raise ModelMismatchError(
                f"{who} does not say which vehicle it is (no {MODEL_PARAM} parameter), and "
                f"no --vehicle was given: give --vehicle NAME|FILE.toml, the model the "
                f"controller flies, rather than the default {ours}; nothing was sent"
            )
        if said is not None and said != ours:
            ours_from = f"as {given} says" if given else "the default, as no --vehicle was given"
            fix = said if said in VEHICLE_NAMES else f"FILE.toml (the vehicle file of {said})"
            raise ModelMismatchError(
                f"{who} says it is {said} ({MODEL_PARAM}), but the controller would fly the "
                f"model {ours} ({ours_from}): give --vehicle {fix}; nothing was sent"
            )
        told = "the vehicle does not say" if said is None else f"the vehicle says {said}"
        self.out(f"model: {ours} ({given or 'the default'}; {told})")

    def _download_mission(self) -> list[MissionItem]:
        """The vehicle's mission as it holds it (its numbering: ArduPilot's home at item 0)."""
        client = self._step(
            "mission download", lambda: self._mission_op(lambda c, now: c.download(now))
        )
        self.out(f"downloaded {len(client.items)} mission items from system {self.target[0]}")
        return client.items

    def _plan_waypoints(self, items: list[MissionItem], origin: tuple[float, float]) -> None:
        """The way-points the flight follows: the mission's NAV items in the local frame (and
        a last one at the surface, with end_of_mission = surface)."""
        problem = mission_problem(items)
        if problem is not None:  # a vehicle's own mission we cannot fly
            raise ServiceError(f"the vehicle's mission cannot be flown: {problem[1]}")
        # the vehicle's home is the frame's origin (a one-way-point mission surfaces heading
        # on from it)
        mission = Mission(
            items=tuple(items), home=(*origin, 0.0), cruise_speed=self.settings.cruise_speed
        )
        self.waypoints = prepare_flight(
            mission, origin, self.settings.acceptance_radius, self.settings.end_of_mission,
            self.cfg.theta_max, self.settings.turn_radius,
        ).waypoints  # fmt: skip
        if not self.waypoints:
            raise ServiceError("the mission has no way-points")

    def _setup_fence(self, upload: bool = True) -> None:
        """The plan's fence and rally points to the vehicle (after the mission), or, when the
        plan has no fence, the vehicle's own fence (if it advertises fences); the envelope the
        flight is held to: that fence and the model's max_depth. upload False (a dry run):
        the plan's fence and rally points are held to, not sent."""
        caps = self._version.capabilities if self._version is not None else 0
        if self.plan_fence is not None:
            self.fence = self.plan_fence
            if upload:
                items = fence_items(self.plan_fence)
                self._mission_op(lambda c, now: c.upload(items, now), MISSION_TYPE_FENCE)
                self.out(f"uploaded a fence of {self.fence.describe()} to system {self.target[0]}")
        elif caps & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE:
            held = self._mission_op(lambda c, now: c.download(now), MISSION_TYPE_FENCE).items
            try:
                self.fence = fence_from_items(held)
            except ValueError as exc:
                raise ServiceError(f"the vehicle's {exc}") from None
            if not self.fence.empty:
                self.out(f"the vehicle's fence: {self.fence.describe()}")
        if self.plan_rally and upload:
            rally = rally_items(self.plan_rally)
            self._mission_op(lambda c, now: c.upload(rally, now), MISSION_TYPE_RALLY)
        assert self.origin is not None
        self.envelope = Envelope(self.fence.local(self.origin), self.veh.limits.max_depth)
        if self.fence.empty and math.isinf(self.veh.limits.max_depth):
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

    def _request_stream(self) -> None:
        """The state streams at the control rate, then their first state: the hand-over's
        first setpoint answers a state the vehicle sent us since (a lockstep vehicle waits
        for the answer to its newest state, up to its timeout)."""
        for name in sorted(self._state_messages):
            msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
            r = self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, self.period * 1e6)
            if r != mavlink.MAV_RESULT_ACCEPTED:
                raise ServiceError(
                    f"the vehicle refused {name} at {1 / self.period:g} Hz (MAV_RESULT {r})"
                )
        self._decline_skipped()
        need = self._states_seen + len(self._state_messages)
        self._wait_for(lambda: self._states_seen >= need, STREAM_WAIT_S)
        if self._states_seen < need:
            names = " and ".join(sorted(self._state_messages))
            raise ServiceError(
                f"the vehicle accepted {names} at {1 / self.period:g} Hz but sent none within "
                f"{STREAM_WAIT_S:g} s"
            )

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
        turns = anticipation_text(self.settings.turn_radius)
        self.out(f"armed, {p.control_mode}: flying {len(self.waypoints)} way-points{turns}")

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
                t = self.vehicle_s(msg)
                first = t if first is None else first
                self.send_setpoint(NEUTRAL, self.vehicle_us(msg))
                if t - first >= need + PRESTREAM_MARGIN_S:
                    return
        raise ServiceError(f"no state to answer with setpoints before {self.profile.control_mode}")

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
            if self.progress is not None:  # its patience starts again: drifting is not flying
                self.progress.resume()
        except (MissionTransferError, ServiceError) as exc:
            log.warning("recovery failed, will retry: %s", exc)
