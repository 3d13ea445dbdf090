"""The messages the simulated vehicle sends about itself, built from its state: the identity
(HEARTBEAT, AUTOPILOT_VERSION), health (SYS_STATUS) and the state streams. Pure functions:
the vehicle (`sim_vehicle.vehicle`) decides what is due and what its state is."""

from __future__ import annotations

import math
from collections.abc import Sequence

from sim_vehicle.streams import DEFAULT_INTERVALS
from wpt_service.core.kinematics import rotation
from wpt_service.core.model import ActuatorCommand, Vehicle
from wpt_service.wire import param_encoding
from wpt_service.wire.autopilots import AutopilotProfile
from wpt_service.wire.codec import Message, mavlink
from wpt_service.wire.contract import (
    VEHICLE_SENSORS,
    VEHICLE_SENSORS_HEALTH,
    controls_from_command,
    odometry_message,
)
from wpt_service.wire.geodesy import from_ned

FIRMWARE_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255  # 0.1.0 release
#: the messages a peer may ask for by id (MAV_CMD_REQUEST_MESSAGE, SET_MESSAGE_INTERVAL)
MSG_IDS = {
    name: getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
    for name in [*DEFAULT_INTERVALS, "ODOMETRY", "HEARTBEAT", "AUTOPILOT_VERSION"]
}
MSG_NAMES = {v: k for k, v in MSG_IDS.items()}


def heartbeat(profile: AutopilotProfile, armed: bool, mode: int) -> Message:
    """HEARTBEAT: a submarine of the profile's autopilot type; CRITICAL in the failsafe mode,
    ACTIVE armed, STANDBY otherwise."""
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    failsafe = profile.failsafe_mode
    if failsafe is not None and mode == profile.modes[failsafe]:
        status = mavlink.MAV_STATE_CRITICAL
    elif armed:
        status = mavlink.MAV_STATE_ACTIVE
    else:
        status = mavlink.MAV_STATE_STANDBY
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SUBMARINE, profile.mav_autopilot, base, mode, status, 3
    )


def autopilot_version(profile: AutopilotProfile) -> Message:
    """AUTOPILOT_VERSION: the protocols this vehicle speaks, and the profile's tag."""
    caps = (
        mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
        | param_encoding.capability(profile.param_bytewise)
    )
    return mavlink.MAVLink_autopilot_version_message(
        caps,
        FIRMWARE_VERSION,
        0,
        0,
        0,
        profile.interface_tag or b"\0" * 8,
        b"\0" * 8,
        b"\0" * 8,
        0,
        0,
        1,
    )


def sys_status(fence_held: bool, breached: bool) -> Message:
    """SYS_STATUS: sensors present, enabled, healthy; the geofence present and enabled when a
    fence is held, healthy unless breached; battery not modelled (-1)."""
    s, health = VEHICLE_SENSORS, VEHICLE_SENSORS_HEALTH
    fence_bit = mavlink.MAV_SYS_STATUS_GEOFENCE
    if fence_held:
        s |= fence_bit
    if breached:
        health &= ~fence_bit
    return mavlink.MAVLink_sys_status_message(s, s, health, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0)


def state_message(
    name: str,
    t: float,
    eta: Sequence[float],
    nu: Sequence[float],
    actual: ActuatorCommand | None,
    veh: Vehicle,
    origin: tuple[float, float],
    twist_frame: int,
) -> Message | None:
    """Stream `name` at vehicle time t (s) for the reported pose eta and velocity nu (the
    navigation solution), the actuators' actual state (needed for ACTUATOR_CONTROL_TARGET
    only) and the vehicle's geodetic origin; None for a stream that is not a state stream."""
    x, y, z, phi, theta, psi = eta
    u, v, w, p, q, r = nu
    t_us = round(t * 1e6)
    if name == "ODOMETRY":  # every step: nothing built that it does not carry
        return odometry_message(t_us, eta, nu, twist_frame)
    t_ms = round(t * 1e3) & 0xFFFFFFFF
    if name == "ATTITUDE":
        psi_w = math.atan2(math.sin(psi), math.cos(psi))
        return mavlink.MAVLink_attitude_message(t_ms, phi, theta, psi_w, p, q, r)
    if name == "LOCAL_POSITION_NED":
        vel = rotation(phi, theta, psi) @ (u, v, w)
        return mavlink.MAVLink_local_position_ned_message(t_ms, x, y, z, *vel)
    if name == "GLOBAL_POSITION_INT":
        vel = rotation(phi, theta, psi) @ (u, v, w)
        lat, lon, alt = from_ned(x, y, z, origin)
        hdg = round(math.degrees(psi) * 100) % 36000
        return mavlink.MAVLink_global_position_int_message(
            t_ms,
            round(lat * 1e7),
            round(lon * 1e7),
            round(alt * 1000),
            round(-z * 1000),
            round(vel[0] * 100),
            round(vel[1] * 100),
            round(vel[2] * 100),
            hdg,
        )
    if name == "ACTUATOR_CONTROL_TARGET" and actual is not None:
        controls = controls_from_command(veh, actual)
        return mavlink.MAVLink_actuator_control_target_message(t_us, 0, controls)
    if name == "HOME_POSITION":
        return mavlink.MAVLink_home_position_message(
            round(origin[0] * 1e7),
            round(origin[1] * 1e7),
            0,
            0.0,
            0.0,
            0.0,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            t_us,
        )
    if name == "GPS_GLOBAL_ORIGIN":
        return mavlink.MAVLink_gps_global_origin_message(
            round(origin[0] * 1e7), round(origin[1] * 1e7), 0, t_us
        )
    return None
