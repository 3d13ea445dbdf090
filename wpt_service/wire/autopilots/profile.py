"""What a vehicle interface profile says: one autopilot's identity, modes, hand-over, streams,
setpoint and mission conventions, as data both sides read (pure).

`wpt run` picks the profile of the vehicle it hears (`identify`, from HEARTBEAT.autopilot and
type, and AUTOPILOT_VERSION); `wpt-sim --autopilot NAME` behaves as that profile says.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cached_property

from wpt_service.wire.missions import MissionItem

#: Which message carries the controller's output, per profile
ACTUATORS = "SET_ACTUATOR_CONTROL_TARGET"  # normalised rpm, rudder, dive planes (wpt)
ATTITUDE = "SET_ATTITUDE_TARGET"  # attitude quaternion + thrust (PX4 offboard)
VELOCITY = "SET_POSITION_TARGET_LOCAL_NED"  # velocity NED + yaw (ArduSub guided)
CUSTOM_MODE_ENABLED = 1  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: DO_SET_MODE's param1


def pack_main_sub(main: int, sub: int = 0) -> int:
    """A custom_mode of PX4's layout (`px4_custom_mode.h`): main mode in bits 16-23, sub
    mode in bits 24-31; a profile with split_custom_mode numbers its modes so."""
    return (main << 16) | (sub << 24)


def unpack_main_sub(custom: int) -> tuple[int, int]:
    return (custom >> 16) & 0xFF, (custom >> 24) & 0xFF


@dataclass(frozen=True)
class AutopilotProfile:
    """One autopilot's side of the interface. Modes are HEARTBEAT.custom_mode values with
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED; `control_mode` is the one the controller flies in,
    `hold_mode` the one it leaves the vehicle in, `timeout_mode` where the vehicle goes when
    setpoints stop for `setpoint_timeout_s` (the control mode itself: it stays and stops),
    saying `timeout_text`; `failsafe_mode`, if any, is the vehicle's own (a breach, lost
    setpoints), never asked for."""

    name: str  # the registry key and the --autopilot value
    title: str  # for messages: "PX4", "ArduSub"
    mav_autopilot: int  # HEARTBEAT.autopilot (MAV_AUTOPILOT)
    modes: Mapping[str, int]  # name -> custom_mode, as the firmware numbers them
    control_mode: str
    hold_mode: str
    timeout_mode: str
    setpoint: str  # ACTUATORS, ATTITUDE or VELOCITY
    setpoint_timeout_s: float  # vehicle seconds without a setpoint before timeout_mode
    #: seconds of setpoints the vehicle needs before it accepts control_mode (PX4: ~1 s)
    prestream_s: float
    #: telemetry that becomes the controller's state (ODOMETRY alone, or ArduPilot's three)
    state_streams: tuple[str, ...]
    home_at_item0: bool  # mission item 0 is the home position (ArduPilot)
    #: AUTOPILOT_VERSION.flight_custom_version that names this interface (None: not checked)
    interface_tag: bytes | None = None
    #: ODOMETRY.child_frame_id of the twist (MAV_FRAME_BODY_FRD 12, or LOCAL_NED 1 for PX4)
    odometry_twist_frame: int | None = None
    #: DO_SET_MODE carries PX4's main mode in param2 and its sub mode in param3, rather
    #: than the whole custom_mode in param2
    split_custom_mode: bool = False
    failsafe_mode: str | None = None
    #: the STATUSTEXT when setpoints stop, {lost} the timeout in s
    timeout_text: str = "no setpoint for {lost:.1f} s"
    #: PARAM_SET/PARAM_VALUE carry integers bytewise (PX4) rather than cast (ArduPilot,
    #: wpt): wire.param_encoding
    param_bytewise: bool = False
    #: the loops the autopilot closes on the vehicle for a guidance-level setpoint (some of
    #: core.inner_loop_design.LOOPS: "heading", "pitch", "speed"); none for actuator setpoints
    inner_loops: tuple[str, ...] = ()

    @property
    def settable_modes(self) -> frozenset[int]:
        """The custom modes DO_SET_MODE may ask for (all but the failsafe)."""
        return frozenset(v for k, v in self.modes.items() if k != self.failsafe_mode)

    def requested_mode(self, param2: int, param3: int | None) -> int | None:
        """The custom_mode a DO_SET_MODE's whole-number param2 (and, split, param3: None if
        it is not a whole number) asks for, as this firmware reads them; None unless it is a
        settable mode."""
        custom = param2
        if self.split_custom_mode:
            if param3 is None or not 0 <= param2 <= 255:
                return None
            custom = pack_main_sub(param2, param3)
        return custom if custom in self.settable_modes else None

    def mode_name(self, custom_mode: int) -> str:
        for name, number in self.modes.items():
            if number == custom_mode:
                return name
        return f"mode {custom_mode}"

    def mode(self, name: str) -> int:
        return self.modes[name]

    def set_mode_params(self, name: str) -> tuple[float, float, float]:
        """MAV_CMD_DO_SET_MODE's param1-3 that ask for this mode."""
        custom = self.modes[name]
        if self.split_custom_mode:
            return (CUSTOM_MODE_ENABLED, *unpack_main_sub(custom))
        return (CUSTOM_MODE_ENABLED, custom, 0.0)

    @cached_property
    def control_streams(self) -> frozenset[str]:
        """The state streams asked for at the control rate (GLOBAL_POSITION_INT, a position
        LOCAL_POSITION_NED already gives, stays at its default)."""
        return frozenset(self.state_streams) - {"GLOBAL_POSITION_INT"}

    @property
    def seq_offset(self) -> int:
        """The vehicle's seq of the plan's item 0 (1 where item 0 is home)."""
        return 1 if self.home_at_item0 else 0

    def to_vehicle(
        self, items: Sequence[MissionItem], home: tuple[float, float]
    ) -> list[MissionItem]:
        """A plan's items as this vehicle holds them: behind a home item 0 (ArduPilot, which
        keeps its own home there whatever is uploaded), else as they are."""
        if not self.home_at_item0:
            return list(items)
        home_item = MissionItem(seq=0, frame=0, command=16, lat=home[0], lon=home[1], alt=0.0)
        return [home_item, *(replace(it, seq=it.seq + 1, current=False) for it in items)]

    def from_vehicle(self, items: Sequence[MissionItem]) -> list[MissionItem]:
        """The vehicle's items as a plan's: without its home item 0 (ArduPilot)."""
        if not self.home_at_item0 or not items:
            return list(items)
        return [replace(it, seq=it.seq - 1) for it in items[1:]]

    @property
    def control(self) -> int:
        return self.modes[self.control_mode]

    @property
    def hold(self) -> int:
        return self.modes[self.hold_mode]
