"""`wpt run --dry-run`: everything `wpt run` checks before it flies, and what it would send,
with nothing sent to the vehicle but requests and reads.

It connects, names the autopilot and the profile, checks the interface (wpt) and the model
(the vehicle's WPT_MODEL against --vehicle: a line names the model and its source), learns
the origin, checks the mission against that origin (or downloads the vehicle's), reads the
vehicle's fence, checks the way-points against the envelope, watches the state streams for
`STREAM_WATCH_S`, computes the first setpoint from the newest state, and prints the sequence
of commands and setpoints a flight would send. It arms nothing, uploads nothing, changes no
mode and no stream rate: what goes out is a ground station's HEARTBEAT,
COMMAND_LONG(REQUEST_MESSAGE), PARAM_EXT_REQUEST_READ(WPT_MODEL) and the mission
protocol's download (MISSION_REQUEST_LIST, MISSION_REQUEST_INT, MISSION_ACK).
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

from wpt_service.core.autopilot import AutopilotState, autopilot_step
from wpt_service.core.model import state_problem
from wpt_service.service.base import msg_stamp
from wpt_service.service.setup import SetupPhase
from wpt_service.wire.codec import Message, mavlink
from wpt_service.wire.contract import InvalidSampleError, VehicleSample
from wpt_service.wire.fence import MISSION_TYPE_FENCE, MISSION_TYPE_RALLY, fence_items, rally_items
from wpt_service.wire.mission_protocol import same_items

#: s of wall clock the state streams are watched for
STREAM_WATCH_S = 2.0
#: a stream slower than this fraction of --rate is named (wpt run asks for --rate anyway)
SLOW_STREAM = 0.9
#: s: ATTITUDE and LOCAL_POSITION_NED at their default rates (10 Hz, each at its own phase)
#: pair up within this for the first setpoint (a flight asks for them at --rate first)
DRY_PAIR_WITHIN_S = 0.1


@dataclass(frozen=True)
class StreamRate:
    """One state stream as the dry run saw it: messages per second of wall clock and of
    the vehicle's clock (they differ on a vehicle faster than real time, or in lockstep)."""

    name: str
    count: int
    wall_hz: float
    vehicle_hz: float | None  # None: fewer than two messages


class DryRun(SetupPhase):
    """The setup phase's checks, read-only: `inspect()` says what `wpt run` would do."""

    def inspect(self) -> list[str]:
        """Check everything a flight would check and return the findings that would stop
        or slow it (an empty list: `wpt run` would fly). A check that cannot go on (no
        vehicle, a vehicle another controller holds, no origin, a mission that does not fit)
        raises as it does in `wpt run`."""
        findings: list[str] = []
        hb = self._identify()
        p = self.profile
        state = "armed" if hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED else "disarmed"
        self.out(f"vehicle: {state}, mode {p.mode_name(hb.custom_mode)}")
        origin = self._step("origin (GPS_GLOBAL_ORIGIN)", self._request_origin)
        self.out(f"origin: {origin[0]:.7f}, {origin[1]:.7f}")
        held = self._download_mission()
        upload: list = []
        if self.items is not None:
            self._check_range(origin)
            ours = self._vehicle_items()
            if same_items(held, ours):
                self.out("the vehicle already holds this mission: nothing to upload")
            else:
                upload = ours
        else:
            self.items = p.from_vehicle(held)
        self._plan_waypoints(self.items, origin)
        self._step("fence", lambda: self._setup_fence(upload=False))
        self._check_envelope_before_flight()
        fence = "none" if self.fence.empty else self.fence.describe()
        depth = (
            "none" if math.isinf(self.veh.limits.max_depth) else f"{self.veh.limits.max_depth:g} m"
        )
        self.out(
            f"mission: {len(self.waypoints)} way-points, inside the envelope (fence: {fence}; "
            f"max depth: {depth})"
        )
        sample = self._watch_streams(findings)
        self._print_plan(upload, sample)
        return findings

    def _watch_streams(self, findings: list[str]) -> VehicleSample | None:
        """The state streams' rates over STREAM_WATCH_S, and the newest plausible state."""
        names = sorted(self._state_messages)
        seen: dict[str, list[float]] = {n: [] for n in names}
        start = self.clock.now()
        sample: VehicleSample | None = None
        while self.clock.now() - start < STREAM_WATCH_S:
            for msg, _ in self.link.receive(0.05):
                self._observe(msg)
                kind = msg.get_type()
                if kind not in seen or not self._from_vehicle(msg):
                    continue
                seen[kind].append(self.vehicle_s(msg))
                with contextlib.suppress(InvalidSampleError):
                    got = self._sample_of(msg, DRY_PAIR_WITHIN_S)
                    if got is not None:
                        problem = state_problem(got.eta, got.nu, self.top_speed)
                        if problem is None:
                            sample, self._psi = got, got.eta[5]
                        else:
                            findings.append(f"implausible {kind}: {problem}")
        wall = max(self.clock.now() - start, 1e-9)
        want = 1.0 / self.period
        for name in names:
            rate = _rate(name, seen[name], wall)
            shown = "-" if rate.vehicle_hz is None else f"{rate.vehicle_hz:.1f}"
            self.out(
                f"stream {name}: {rate.count} in {wall:.1f} s ({rate.wall_hz:.1f} Hz of wall "
                f"clock, {shown} Hz of the vehicle's); wpt run asks for {want:g} Hz"
            )
            if rate.count == 0:
                findings.append(
                    f"no {name} from the vehicle in {wall:.1f} s (wpt run asks for it at "
                    f"{want:g} Hz with SET_MESSAGE_INTERVAL; a vehicle that does not send it "
                    "cannot be flown)"
                )
            elif rate.vehicle_hz is not None and rate.vehicle_hz < SLOW_STREAM * want:
                self.out(
                    f"  {name} comes slower than --rate now; wpt run asks for {want:g} Hz "
                    "before it arms"
                )
        if sample is None and all(seen.values()):
            findings.append("no plausible state from the vehicle: wpt run would not arm it")
        return sample

    def _print_plan(self, upload: list, sample: VehicleSample | None) -> None:
        """The commands and setpoints a flight would send, in order."""
        p, target = self.profile, self.target[0]
        self.out("wpt run would send, in order:")
        if upload:
            self.out(f"  mission upload: {len(upload)} items (MISSION_COUNT, MISSION_ITEM_INT)")
        if self.plan_fence is not None:
            n = len(fence_items(self.plan_fence))
            self.out(f"  fence upload: {n} items (mission type {MISSION_TYPE_FENCE})")
        if self.plan_rally:
            n = len(rally_items(self.plan_rally))
            self.out(f"  rally upload: {n} items (mission type {MISSION_TYPE_RALLY})")
        for name in sorted(self._state_messages):
            msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
            self.out(
                f"  COMMAND_LONG MAV_CMD_SET_MESSAGE_INTERVAL({msg_id} {name}, "
                f"{self.period * 1e6:.0f} us)"
            )
        self.out("  COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM(1)")
        first = self._first_setpoint(sample)
        if p.prestream_s > 0:
            self.out(
                f"  {p.setpoint} (neutral: level, present heading, no thrust) answering each "
                f"state for {p.prestream_s:g} s"
            )
        params = ", ".join(f"{x:g}" for x in p.set_mode_params(p.control_mode))
        self.out(f"  COMMAND_LONG MAV_CMD_DO_SET_MODE({params}): {p.control_mode}")
        flying = self.waypoints[0].seq + p.seq_offset
        self.out(f"  COMMAND_LONG MAV_CMD_DO_SET_MISSION_CURRENT({flying})")
        self.out(
            f"  {p.setpoint} at {1 / self.period:g} Hz of the vehicle's clock "
            f"(its timeout: {p.setpoint_timeout_s:g} s), the first from the newest state:"
        )
        self.out(f"    {first}" if first else "    (no state yet: none computed)")
        hold = ", ".join(f"{x:g}" for x in p.set_mode_params(p.hold_mode))
        self.out(
            f"  at the end: neutral {p.setpoint}, MAV_CMD_DO_SET_MODE({hold}): {p.hold_mode}, "
            "MAV_CMD_COMPONENT_ARM_DISARM(0)"
        )
        self.out(f"dry run: nothing was armed, uploaded or changed on system {target}")

    def _first_setpoint(self, sample: VehicleSample | None) -> str | None:
        """The setpoint the first control cycle would send for `sample` (guidance and
        controller from a fresh state, as at the hand-over), as pymavlink prints it."""
        if sample is None:
            return None
        res = autopilot_step(
            self.veh,
            self.cfg,
            AutopilotState(),
            self.waypoints,
            sample.eta,
            sample.nu,
            sample.t,
            self.period,
        )
        self._last_eta = sample.eta
        msg: Message = self.setpoint_message(res.command, msg_stamp(sample.t), res)
        return str(msg)


def _rate(name: str, stamps: list[float], wall_s: float) -> StreamRate:
    """Messages per second of wall clock and of the vehicle's clock (from their stamps)."""
    vehicle_hz = None
    if len(stamps) >= 2 and stamps[-1] > stamps[0]:
        vehicle_hz = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    return StreamRate(name, len(stamps), len(stamps) / wall_s, vehicle_hz)
