"""`px4`: a PX4 (>= 1.14) UUV in OFFBOARD, flown at the guidance level.

Sources (public): PX4's custom_mode layout (`px4_custom_mode.h`, also MAVSDK's
`px4_custom_mode.hpp`): custom_mode = main_mode << 16 | sub_mode << 24; its offboard docs
(`flight_modes/offboard.md`): a setpoint stream for about a second before the switch, and
OFFBOARD is left after COM_OF_LOSS_T (default 1 s) without one; `mavlink_receiver.cpp`:
SET_ATTITUDE_TARGET is taken in OFFBOARD, SET_ACTUATOR_CONTROL_TARGET no longer (>= 1.14);
`uuv_att_control`: for a submarine the attitude setpoint's thrust is surge thrust
(thrust_body[0]). ODOMETRY's twist is in LOCAL_NED (child_frame_id 1) since PX4 1.14,
body FRD (12) before.
"""

from __future__ import annotations

from wpt_service.core.kinematics import clip, quaternion_from_euler
from wpt_service.wire.autopilots.profile import ATTITUDE, AutopilotProfile, pack_main_sub
from wpt_service.wire.codec import Message, mavlink

custom_mode = pack_main_sub  # PX4's custom_mode: main mode << 16 | sub mode << 24


MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = (
    1,
    2,
    3,
    4,
    5,
    6,
    7,
)
SUB_AUTO_LOITER, SUB_AUTO_MISSION, SUB_AUTO_RTL = 3, 4, 5

#: the modes a PX4 UUV offers, named as pymavlink and QGroundControl name them
MODES = {
    "MANUAL": custom_mode(MAIN_MANUAL),
    "STABILIZED": custom_mode(MAIN_STABILIZED),
    "ACRO": custom_mode(MAIN_ACRO),
    "ALTCTL": custom_mode(MAIN_ALTCTL),
    "POSCTL": custom_mode(MAIN_POSCTL),
    "LOITER": custom_mode(MAIN_AUTO, SUB_AUTO_LOITER),  # "Hold" in QGroundControl
    "MISSION": custom_mode(MAIN_AUTO, SUB_AUTO_MISSION),
    "RTL": custom_mode(MAIN_AUTO, SUB_AUTO_RTL),
    "OFFBOARD": custom_mode(MAIN_OFFBOARD),
}

PROFILE = AutopilotProfile(
    name="px4",
    title="PX4",
    mav_autopilot=mavlink.MAV_AUTOPILOT_PX4,
    param_bytewise=True,
    modes=MODES,
    control_mode="OFFBOARD",
    hold_mode="LOITER",
    # COM_OBL_RC_ACT picks the mode after an offboard loss; Hold (AUTO.LOITER) is the one a
    # UUV without RC can be in (docs/autopilots.md)
    timeout_mode="LOITER",
    setpoint=ATTITUDE,
    inner_loops=("heading", "pitch"),
    setpoint_timeout_s=1.0,  # COM_OF_LOSS_T default
    prestream_s=1.0,
    state_streams=("ODOMETRY",),
    home_at_item0=False,
    odometry_twist_frame=mavlink.MAV_FRAME_LOCAL_NED,
    split_custom_mode=True,
    timeout_text="Offboard lost ({lost:.1f} s): Hold",
)


def attitude_target(
    target: tuple[int, int], t_ms: int, theta: float, psi: float, thrust: float
) -> Message:
    """SET_ATTITUDE_TARGET: wings level at pitch theta and heading psi (rad), thrust
    normalised to [-1, 1], which PX4 makes the surge thrust (its thrust_body[0]) of a
    submarine; body rates ignored (PX4's attitude controller makes its own). pymavlink's
    common dialect predates the message's thrust_body extension, so the scalar carries it."""
    ignore_rates = (
        mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
        | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
        | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
    )
    thrust = clip(thrust, 1.0)
    return mavlink.MAVLink_set_attitude_target_message(
        t_ms & 0xFFFFFFFF,
        target[0],
        target[1],
        ignore_rates,
        list(quaternion_from_euler(0.0, theta, psi)),
        0.0,
        0.0,
        0.0,
        thrust,
    )
