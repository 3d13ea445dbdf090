"""`ardupilot`: an ArduSub vehicle in GUIDED, flown at the guidance level.

Sources (public, ArduPilot's repository): `ArduSub/mode.h` numbers the modes (GUIDED 4);
`ArduSub/GCS_MAVLink_Sub.cpp` takes SET_POSITION_TARGET_LOCAL_NED with a velocity (and yaw)
in GUIDED, and SET_ATTITUDE_TARGET as attitude plus a climb rate (never surge);
`ArduSub/mode_guided.cpp` stops a velocity target after 3 s without an update. ArduPilot
sends no ODOMETRY: the state comes from ATTITUDE, LOCAL_POSITION_NED and GLOBAL_POSITION_INT.
Its mission item 0 is the home position.
"""

from __future__ import annotations

import math

from wpt_service.core.kinematics import wrap_pi
from wpt_service.wire.autopilots.profile import VELOCITY, AutopilotProfile
from wpt_service.wire.codec import Message, mavlink

#: ArduSub's modes (ArduSub/mode.h)
MODES = {
    "STABILIZE": 0,
    "ACRO": 1,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "CIRCLE": 7,
    "SURFACE": 9,
    "POSHOLD": 16,
    "MANUAL": 19,
    "MOTOR_DETECT": 20,
    "SURFTRAK": 21,
}

PROFILE = AutopilotProfile(
    name="ardupilot",
    title="ArduSub",
    mav_autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes=MODES,
    control_mode="GUIDED",
    hold_mode="POSHOLD",
    # mode_guided.cpp: a velocity target that is not renewed for 3 s is dropped and the
    # vehicle stops where it is, still in GUIDED
    timeout_mode="GUIDED",
    setpoint=VELOCITY,
    inner_loops=("heading", "pitch", "speed"),
    setpoint_timeout_s=3.0,
    prestream_s=0.0,
    state_streams=("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"),
    home_at_item0=True,
    timeout_text="guided target timed out ({lost:.1f} s): stopping",
)

#: SET_POSITION_TARGET_LOCAL_NED type_mask: velocity and yaw only
VELOCITY_AND_YAW = (
    mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)


def velocity_target(
    target: tuple[int, int], t_ms: int, speed: float, theta: float, psi: float
) -> Message:
    """SET_POSITION_TARGET_LOCAL_NED: `speed` (m/s) along heading psi and pitch theta (rad,
    nose up positive: a climb is a negative vz), and yaw psi."""
    c = math.cos(theta)
    return mavlink.MAVLink_set_position_target_local_ned_message(
        t_ms & 0xFFFFFFFF,
        target[0],
        target[1],
        mavlink.MAV_FRAME_LOCAL_NED,
        VELOCITY_AND_YAW,
        0.0,
        0.0,
        0.0,
        speed * c * math.cos(psi),
        speed * c * math.sin(psi),
        -speed * math.sin(theta),
        0.0,
        0.0,
        0.0,
        wrap_pi(psi),
        0.0,
    )
