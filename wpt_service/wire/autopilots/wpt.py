"""`wpt`: wpt-sim's own interface (wire/contract.py), the actuator level: the paper's whole
controller runs in `wpt run` and sends rpm, rudder and dive-plane angles."""

from __future__ import annotations

from wpt_service.wire.autopilots.profile import ACTUATORS, AutopilotProfile
from wpt_service.wire.codec import mavlink
from wpt_service.wire.contract import (
    INTERFACE_TAG,
    MODE_FAILSAFE,
    MODE_HOLD,
    MODE_NAMES,
    MODE_OFFBOARD,
)

PROFILE = AutopilotProfile(
    name="wpt",
    title="wpt-sim's interface",
    mav_autopilot=mavlink.MAV_AUTOPILOT_GENERIC,
    modes={name: number for number, name in MODE_NAMES.items()},
    control_mode=MODE_NAMES[MODE_OFFBOARD],
    hold_mode=MODE_NAMES[MODE_HOLD],
    timeout_mode=MODE_NAMES[MODE_FAILSAFE],
    setpoint=ACTUATORS,
    setpoint_timeout_s=1.0,  # as PX4's COM_OF_LOSS_T (the vehicle's FS_SETPOINT_T)
    prestream_s=0.0,
    state_streams=("ODOMETRY",),
    home_at_item0=False,
    interface_tag=INTERFACE_TAG,
    odometry_twist_frame=mavlink.MAV_FRAME_BODY_FRD,
    failsafe_mode=MODE_NAMES[MODE_FAILSAFE],
    timeout_text="FAILSAFE: no setpoint for {lost:.1f} s, thrust zero",
)
