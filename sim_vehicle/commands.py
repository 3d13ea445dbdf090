"""The simulated vehicle's commands (COMMAND_LONG and COMMAND_INT,
https://mavlink.io/en/services/command.html): arming, modes and the hand-over of control, the
mission's current item, message requests and stream intervals.

`CommandHandling` is the part of `sim_vehicle.vehicle.SimVehicle` that answers them; it holds
no state of its own. Every command addressed to the vehicle gets a COMMAND_ACK, first; its
parameters are checked before use (non-finite or out of range: MAV_RESULT_DENIED, the spec's
answer to invalid parameters of a supported command); an unknown command is UNSUPPORTED.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, ClassVar

from sim_vehicle.counters import VehicleCounters
from sim_vehicle.streams import LinkId, StreamSchedule
from sim_vehicle.telemetry import MSG_NAMES, autopilot_version
from wpt_service.core.plant import PlantState
from wpt_service.wire.autopilots import AutopilotProfile
from wpt_service.wire.codec import Message, mavlink
from wpt_service.wire.mission_commands import FLOWN_TO
from wpt_service.wire.statustext import statustext_chunks

if TYPE_CHECKING:
    from sim_vehicle.setpoints import SetpointSink
    from sim_vehicle.stores import PlanStores

#: a pause longer than this (vehicle s) ends a run of setpoints (PX4's pre-OFFBOARD stream)
STREAM_GAP_S = 0.5
_ACCEPTED, _DENIED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED
#: A command handler: (vehicle, COMMAND_LONG/_INT, param1, param2) -> the messages to send
_CommandHandler = Callable[["CommandHandling", Message, float | None, float | None], list[Message]]


def sender_of(msg: Message) -> tuple[int, int]:
    return (msg.get_srcSystem(), msg.get_srcComponent())


def finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _whole(x: float | None, lo: int, hi: int) -> int | None:
    """A command parameter that must be a whole number in [lo, hi]; None if it is not."""
    if x is None or x != int(x) or not lo <= x <= hi:
        return None
    return int(x)


class CommandHandling:
    """COMMAND_LONG/_INT for the vehicle whose state these attributes are."""

    # the vehicle's state the commands read and change (sim_vehicle.vehicle.SimVehicle)
    system: int
    profile: AutopilotProfile
    armed: bool
    mode: int
    controller: tuple[int, int] | None
    setpoint_time: float
    _stream_since: float
    _last_current: int
    sink: SetpointSink
    plans: PlanStores
    streams: StreamSchedule
    link_now: LinkId  # the link of the message being handled (streams.LinkId)
    counters: VehicleCounters

    state: PlantState

    @property
    def t(self) -> float:
        return self.state.t

    @property
    def flying(self) -> bool:
        """Armed and in the profile's control mode: setpoints drive the actuators."""
        return self.armed and self.mode == self.profile.control

    _text_id = 0  # the id of the last chunked STATUSTEXT (1-65535, then round again)

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> Message:
        """One STATUSTEXT: a text known to fit its 50 characters (cut there otherwise)."""
        return mavlink.MAVLink_statustext_message(severity, text[:50].encode())

    def statustexts(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> list[Message]:
        """A text of any length: in chunks when it does not fit one (wire/statustext.py)."""
        self._text_id = self._text_id % 65535 + 1
        return statustext_chunks(text, severity, self._text_id)

    def autopilot_version(self) -> Message:
        return autopilot_version(self.profile)

    #: the message MAV_CMD_REQUEST_MESSAGE asks for by id, or None (the vehicle builds it:
    #: SimVehicle.message_by_id)
    message_by_id: Callable[[int], Message | None]

    # ------------------------------------------------------------------ dispatch
    def _ack(self, msg: Message, result: int) -> Message:
        if result != mavlink.MAV_RESULT_ACCEPTED:
            self.counters.commands_denied += 1
        return mavlink.MAVLink_command_ack_message(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )

    def _on_command(self, msg: Message) -> list[Message]:
        if msg.target_system not in (0, self.system):
            return []
        cmd = msg.command
        self.counters.commands[cmd] = self.counters.commands.get(cmd, 0) + 1
        # COMMAND_INT carries param5/6 as integers x, y: only params 1-4 are used here
        p1, p2 = finite(msg.param1), finite(msg.param2)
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
        result = self.streams.request(sender_of(msg), name, p2, self.link_now)
        return [self._ack(msg, result)]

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
        return self.profile.requested_mode(custom, _whole(finite(msg.param3), 0, 255))

    def _cmd_set_mode(self, msg: Message, p1: float | None, p2: float | None) -> list[Message]:
        custom = self._requested_mode(msg, p1, p2)
        if custom is None:
            return [self._ack(msg, _DENIED)]
        control = self.profile.control
        if custom == control and self._held_by_other(msg):
            return [self._ack(msg, _DENIED), self._held_text()]
        if custom == control and self.profile.prestream_s > 0 and not self._stream_ready():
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
            self.controller = sender_of(msg)  # one controller at a time: this one
        else:  # any other mode: thrust zero, fins neutral, control free again
            self.sink.stop()
            self.controller = None
        name = self.profile.mode_name(custom)
        return [self._ack(msg, _ACCEPTED), self.statustext(f"mode {name}")]

    def _stream_ready(self) -> bool:
        """Setpoints flowing now, for at least the profile's prestream_s."""
        fresh = self.t - self.setpoint_time <= STREAM_GAP_S
        return fresh and self.t - self._stream_since >= self.profile.prestream_s - 1e-9

    def _cmd_set_mission_current(
        self, msg: Message, p1: float | None, p2: float | None
    ) -> list[Message]:
        seq = _whole(p1, 0, 65535)
        if seq is not None and seq == len(self.plans.mission.mission):
            # one past the last item: the controller reached the last way-point (the `wpt`
            # interface; MAVLink's spec refuses an out-of-range seq, and so does this vehicle)
            done = self.plans.mission.complete()
        else:
            done = seq is not None and self.plans.mission.set_current(seq)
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
        return self.controller is not None and self.flying and sender_of(msg) != self.controller

    def _held_text(self) -> Message:
        sysid, comp = self.controller or (0, 0)
        return self.statustext(f"OFFBOARD held by {sysid}:{comp}", mavlink.MAV_SEVERITY_WARNING)

    def _current_changed(self) -> list[Message]:
        """MISSION_ITEM_REACHED for the item left when it is one that is flown to (a way-point
        or the leg home), as PX4 reports only position items; then MISSION_CURRENT. The
        controller moves the current item on as it reaches way-points, backwards too after a
        DO_JUMP; items passed through are never "reached"."""
        out = []
        new, old = self.plans.mission.current, self._last_current
        items = self.plans.mission.mission
        home = self.profile.home_at_item0 and old == 0  # ArduPilot's item 0: never flown to
        if new != old and old < len(items) and items[old].command in FLOWN_TO and not home:
            out.append(mavlink.MAVLink_mission_item_reached_message(old))
        self._last_current = new
        out.append(self.plans.mission.mission_current())
        return out
