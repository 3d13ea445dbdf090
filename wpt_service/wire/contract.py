"""The wire contract between a controller and a vehicle, each rule defined once (pure).

Both sides (`wpt run` in `wpt_service.service`, the simulator in `sim_vehicle`) use these:

- identities: the vehicle is system 1, component 1 (MAV_COMP_ID_AUTOPILOT1); wpt is
  240:191 (MAV_COMP_ID_ONBOARD_COMPUTER) unless told otherwise;
- the interface tag: AUTOPILOT_VERSION.flight_custom_version carries INTERFACE_TAG; `wpt run`
  flies only a vehicle that says it speaks this interface;
- modes (HEARTBEAT custom_mode with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED): HOLD, OFFBOARD,
  FAILSAFE, numbered outside every table a ground station applies to a submarine (ArduSub's
  0..21, read by pymavlink and MAVProxy for any MAV_TYPE_SUBMARINE) so that none of them shows
  ours as its own modes or maps its mode names onto ours; PX4's table is applied only to
  MAV_AUTOPILOT_PX4, which this vehicle is not;
- actuator setpoints: SET_ACTUATOR_CONTROL_TARGET (and ACTUATOR_CONTROL_TARGET for the actual
  state), group 0, controls[0..2] = rpm / max rpm, rudder / max angle, dive planes / max angle,
  each in [-1, 1];
- the state: ODOMETRY, MAV_FRAME_LOCAL_NED pose with attitude quaternion and MAV_FRAME_BODY_FRD
  twist, stamped with the vehicle's own clock (time_usec). The heading read from it is
  unwrapped across +-180 deg so that the controller's psi~ = psi - psi_d (psi_d on its
  continuous branch) never jumps by 2 pi.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from wpt_service.core.kinematics import (
    euler_from_quaternion,
    quaternion_from_euler,
    rotation_rows,
    unwrap_near,
)
from wpt_service.core.model import ActuatorCommand, Vehicle
from wpt_service.wire.codec import Message, mavlink


def vehicle_id_ok(vehicle_id: str) -> bool:
    """A vehicle id (the `<id>` of the Zenoh keys wpt/v1/vehicle/<id>/...): ASCII letters,
    digits, - or _, at least one."""
    return vehicle_id.isascii() and vehicle_id.replace("-", "").replace("_", "").isalnum()


GCS_SYSTEM = 240  # wpt's own system id: not QGroundControl's 255, not a vehicle's 1
GCS_COMPONENT = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # 191

#: AUTOPILOT_VERSION.flight_custom_version of a vehicle that speaks this interface (8 bytes)
INTERFACE_TAG = b"wpt-if01"

MODE_HOLD, MODE_OFFBOARD, MODE_FAILSAFE = 64, 65, 66
MODE_NAMES = {MODE_HOLD: "HOLD", MODE_OFFBOARD: "OFFBOARD", MODE_FAILSAFE: "FAILSAFE"}
N_CONTROLS = 8  # SET_ACTUATOR_CONTROL_TARGET.controls

#: SYS_STATUS sensor bits for what the simulated vehicle has, all present, enabled and healthy:
#: gyro, accelerometer and compass (its INS), depth (absolute pressure), the attitude and
#: position estimate, the propeller and fin outputs. No GPS (submerged), no fence, no RC.
VEHICLE_SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)
#: ... and their health, plus the geofence's: no fence is present, so none is breached
#: (ArduPilot reports it the same way; MAVProxy announces "fence breach" when the bit is 0)
VEHICLE_SENSORS_HEALTH = VEHICLE_SENSORS | mavlink.MAV_SYS_STATUS_GEOFENCE


def controls_from_command(veh: Vehicle, cmd: ActuatorCommand) -> list[float]:
    """An actuator command (rpm, rad, rad) as normalised controls, unclipped."""
    return [
        cmd.rpm / veh.propeller.max_rpm,
        cmd.rudder / veh.rudder.max_angle,
        cmd.dive / veh.dive_planes.max_angle,
    ] + [0.0] * (N_CONTROLS - 3)


def command_from_controls(veh: Vehicle, controls: Sequence[float]) -> ActuatorCommand:
    """Normalised controls (each clipped to [-1, 1]) as an actuator command; the caller checks
    that they are finite."""
    c = [max(-1.0, min(1.0, float(x))) for x in controls[0:3]]
    return ActuatorCommand(
        rpm=c[0] * veh.propeller.max_rpm,
        rudder=c[1] * veh.rudder.max_angle,
        dive=c[2] * veh.dive_planes.max_angle,
    )


def odometry_message(
    t_usec: int,
    eta: Sequence[float],
    nu: Sequence[float],
    twist_frame: int = mavlink.MAV_FRAME_BODY_FRD,
) -> Message:
    """The state (eta NED/Euler, nu body) as ODOMETRY; covariances unknown (NaN), as the
    message's definition asks. The linear velocity in the body frame (child_frame_id
    MAV_FRAME_BODY_FRD), or in NED (MAV_FRAME_LOCAL_NED, as PX4 >= 1.14 sends it); the
    angular rates are the body's in both."""
    x, y, z, phi, theta, psi = eta
    u, v, w, p, q, r = nu
    if twist_frame == mavlink.MAV_FRAME_LOCAL_NED:
        u, v, w = (a * u + b * v + c * w for a, b, c in rotation_rows(phi, theta, psi))
    unknown = [math.nan] + [0.0] * 20
    return mavlink.MAVLink_odometry_message(
        t_usec,
        mavlink.MAV_FRAME_LOCAL_NED,
        twist_frame,
        x,
        y,
        z,
        list(quaternion_from_euler(phi, theta, psi)),
        u,
        v,
        w,
        p,
        q,
        r,
        unknown,
        unknown,
        0,
        mavlink.MAV_ESTIMATOR_TYPE_NAIVE,
        100,
    )


@dataclass(frozen=True)
class VehicleSample:
    t: float  # s, vehicle time
    eta: tuple[float, float, float, float, float, float]
    nu: tuple[float, float, float, float, float, float]


class InvalidSampleError(ValueError):
    """Telemetry that must not drive the controller (non-finite values, a wrong frame)."""


def sample_from_odometry(msg: Message, previous_psi: float | None) -> VehicleSample:
    """ODOMETRY (MAV_FRAME_LOCAL_NED pose; twist in MAV_FRAME_BODY_FRD, or in LOCAL_NED as
    PX4 >= 1.14 sends it, rotated into the body here) -> VehicleSample."""
    q = tuple(float(x) for x in msg.q)
    values = (
        msg.x,
        msg.y,
        msg.z,
        msg.vx,
        msg.vy,
        msg.vz,
        msg.rollspeed,
        msg.pitchspeed,
        msg.yawspeed,
        *q,
    )
    if not all(math.isfinite(v) for v in values):
        raise InvalidSampleError("non-finite value in ODOMETRY")
    norm = math.sqrt(sum(x * x for x in q))
    if not 0.5 < norm < 1.5:
        raise InvalidSampleError(f"ODOMETRY quaternion of norm {norm:.3f}")
    qw, qx, qy, qz = (x / norm for x in q)  # ODOMETRY.q has four entries
    phi, theta, psi = euler_from_quaternion((qw, qx, qy, qz))
    if previous_psi is not None:
        psi = unwrap_near(psi, previous_psi)
    u, v, w = float(msg.vx), float(msg.vy), float(msg.vz)
    if msg.child_frame_id == mavlink.MAV_FRAME_LOCAL_NED:  # R^T v: NED into the body
        rows = rotation_rows(phi, theta, psi)
        u, v, w = (rows[0][k] * u + rows[1][k] * v + rows[2][k] * w for k in range(3))
    elif msg.child_frame_id != mavlink.MAV_FRAME_BODY_FRD:
        raise InvalidSampleError(f"ODOMETRY twist in frame {msg.child_frame_id}")
    return VehicleSample(
        t=msg.time_usec * 1e-6,
        eta=(float(msg.x), float(msg.y), float(msg.z), phi, theta, psi),
        nu=(
            u,
            v,
            w,
            float(msg.rollspeed),
            float(msg.pitchspeed),
            float(msg.yawspeed),
        ),
    )


#: time_boot_ms is a uint32 of milliseconds: it wraps to 0 after 2**32 ms (49.7 days)
BOOT_MS_WRAP = 1 << 32
#: A step of time_boot_ms read modulo the wrap when it is at most this long either way (ms):
#: ahead across the wrap, or back across it (a frame reordered on the link). Longer steps are
#: read as they are: a vehicle whose clock went back to 0 rebooted.
BOOT_MS_WINDOW = 60_000


def extend_boot_ms(raw: int, last: int | None) -> int:
    """time_boot_ms `raw` (uint32, ms) on the vehicle's unbroken clock, given the last
    extended stamp (None: the first): a step of at most BOOT_MS_WINDOW either way is taken
    modulo 2**32, so the clock runs on through the wrap; a longer one is not (a reboot sends
    the clock back to 0). Repeating a stamp gives the same value. Pure."""
    raw = int(raw) % BOOT_MS_WRAP
    if last is None:
        return raw
    step = (raw - last + BOOT_MS_WRAP // 2) % BOOT_MS_WRAP - BOOT_MS_WRAP // 2
    if abs(step) <= BOOT_MS_WINDOW:
        return last + step
    return last - last % BOOT_MS_WRAP + raw


def boot_ms_apart(a: int, b: int) -> int:
    """How far apart two time_boot_ms stamps are, ms, across the wrap too."""
    d = (int(a) - int(b)) % BOOT_MS_WRAP
    return min(d, BOOT_MS_WRAP - d)


def sample_from_attitude_and_position(
    att: Message, pos: Message, previous_psi: float | None, t_ms: int | None = None
) -> VehicleSample:
    """ATTITUDE (Euler angles, body rates) and LOCAL_POSITION_NED (NED position and velocity)
    of one time_boot_ms -> VehicleSample, the velocity rotated into the body: the state as
    ArduPilot streams it (it sends no ODOMETRY). `t_ms`: the position's stamp on the
    vehicle's unbroken clock (`extend_boot_ms`), by default its time_boot_ms as sent."""
    values = (
        att.roll,
        att.pitch,
        att.yaw,
        att.rollspeed,
        att.pitchspeed,
        att.yawspeed,
        pos.x,
        pos.y,
        pos.z,
        pos.vx,
        pos.vy,
        pos.vz,
    )
    if not all(math.isfinite(v) for v in values):
        raise InvalidSampleError("non-finite value in ATTITUDE or LOCAL_POSITION_NED")
    phi, theta, psi = float(att.roll), float(att.pitch), float(att.yaw)
    if previous_psi is not None:
        psi = unwrap_near(psi, previous_psi)
    rows = rotation_rows(phi, theta, psi)
    vn, ve, vd = float(pos.vx), float(pos.vy), float(pos.vz)
    u, v, w = (rows[0][k] * vn + rows[1][k] * ve + rows[2][k] * vd for k in range(3))
    return VehicleSample(
        t=(pos.time_boot_ms if t_ms is None else t_ms) * 1e-3,
        eta=(float(pos.x), float(pos.y), float(pos.z), phi, theta, psi),
        nu=(u, v, w, float(att.rollspeed), float(att.pitchspeed), float(att.yawspeed)),
    )
