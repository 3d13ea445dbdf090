"""What the simulated vehicle does with a setpoint, per interface profile (pure).

A sink takes the profile's setpoint message (`take`, after the vehicle checked who sent it and
that it is in the control mode) and gives the actuator command at each step (`command`):

- `ActuatorSink` (wpt): SET_ACTUATOR_CONTROL_TARGET's controls, as they are;
- `AttitudeSink` (px4): SET_ATTITUDE_TARGET's attitude through the fins' PD and its thrust
  (thrust_body[0], surge for a submarine) to the propeller;
- `VelocitySink` (ardupilot): SET_POSITION_TARGET_LOCAL_NED's velocity and yaw through the
  speed PI and the same attitude PD (the climb rate as a pitch).

`stop()` is the setpoint timeout where the vehicle stays in its mode (ArduSub: the guided
velocity target is dropped, thrust zero, heading and pitch held).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from wpt_service.core.inner_loops import InnerGains, _attitude_fins, _speed_rpm, helm_vector
from wpt_service.core.kinematics import clip, euler_from_quaternion
from wpt_service.core.model import ActuatorCommand, Vehicle
from wpt_service.wire.autopilots.profile import ACTUATORS, ATTITUDE, VELOCITY, AutopilotProfile
from wpt_service.wire.codec import Message, mavlink
from wpt_service.wire.contract import command_from_controls

#: SET_POSITION_TARGET_LOCAL_NED type_mask bits
_IGNORE_VELOCITY = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
_IGNORE_YAW = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE


class SetpointSink(Protocol):
    def take(self, msg: Message) -> bool:
        """Hold this setpoint; False if it is unusable (non-finite, a frame not taken)."""
        ...

    def command(self, eta: np.ndarray, nu: np.ndarray, dt: float) -> ActuatorCommand:
        """The actuators' command now, the vehicle's own navigation saying it is at (eta,
        nu); dt: the time since the last call (0: no integration)."""
        ...

    def stop(self) -> None: ...


class ActuatorSink:
    def __init__(self, veh: Vehicle) -> None:
        self.veh = veh
        self.held = ActuatorCommand()

    def take(self, msg: Message) -> bool:
        c = msg.controls
        if msg.group_mlx != 0 or not all(math.isfinite(x) for x in c[0:3]):
            return False
        self.held = command_from_controls(self.veh, c)
        return True

    def command(self, eta: np.ndarray, nu: np.ndarray, dt: float) -> ActuatorCommand:
        return self.held

    def stop(self) -> None:
        self.held = ActuatorCommand()


class AttitudeSink:
    """PX4's UUV attitude control: q -> fins by PD, thrust -> propeller (normalised, as
    PX4's actuator outputs are)."""

    def __init__(self, veh: Vehicle, gains: InnerGains) -> None:
        self.veh, self.gains = veh, gains
        self.helm = helm_vector(veh, gains)  # the loops' kernels read it (core/inner_loops)
        self.target: tuple[float, float, float] | None = None  # (theta, psi, thrust)

    def take(self, msg: Message) -> bool:
        q = [float(x) for x in msg.q]
        # PX4 makes the scalar thrust a submarine's surge (thrust_body[0]); a dialect with
        # the thrust_body extension may carry it there instead
        body = getattr(msg, "thrust_body", None)
        thrust = float(body[0]) if body is not None and any(body) else float(msg.thrust)
        norm = math.sqrt(sum(x * x for x in q))
        if not all(math.isfinite(x) for x in (*q, thrust)) or not 0.5 < norm < 1.5:
            return False
        _, theta, psi = euler_from_quaternion(tuple(x / norm for x in q))  # type: ignore[arg-type]
        self.target = (theta, psi, clip(thrust, 1.0))
        return True

    def command(self, eta: np.ndarray, nu: np.ndarray, dt: float) -> ActuatorCommand:
        if self.target is None:
            return ActuatorCommand()
        theta, psi, thrust = self.target
        rudder, dive, _, _ = _attitude_fins(self.helm, eta, nu, theta, psi)
        return ActuatorCommand(thrust * self.veh.propeller.max_rpm, rudder, dive)

    def stop(self) -> None:
        self.target = None


class VelocitySink:
    """ArduSub's guided velocity control for a finned vehicle: speed along the body, heading
    from yaw (or the velocity's course when yaw is ignored), climb rate as pitch."""

    def __init__(self, veh: Vehicle, gains: InnerGains) -> None:
        self.veh, self.gains = veh, gains
        self.helm = helm_vector(veh, gains)  # the loops' kernels read it (core/inner_loops)
        self.target: tuple[float, float, float] | None = None  # (speed, theta, psi)
        self.integral = 0.0  # the speed PI's, m

    def take(self, msg: Message) -> bool:
        if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED or msg.type_mask & _IGNORE_VELOCITY:
            return False
        vx, vy, vz, yaw = float(msg.vx), float(msg.vy), float(msg.vz), float(msg.yaw)
        use_yaw = not msg.type_mask & _IGNORE_YAW
        if not all(math.isfinite(x) for x in (vx, vy, vz, yaw if use_yaw else 0.0)):
            return False
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        theta = 0.0 if speed < 1e-6 else -math.asin(clip(vz / speed, 1.0))
        theta = clip(theta, self.gains.max_pitch_rad)
        psi = yaw if use_yaw else math.atan2(vy, vx)
        self.target = (speed, theta, psi)
        return True

    def command(self, eta: np.ndarray, nu: np.ndarray, dt: float) -> ActuatorCommand:
        if self.target is None:
            return ActuatorCommand()
        speed, theta, psi = self.target
        if speed > 0.0:
            rpm, self.integral, _ = _speed_rpm(self.helm, self.integral, nu[0], speed, dt)
        else:  # stopped: no thrust (a finned vehicle does not brake on its propeller)
            rpm = 0.0
        rudder, dive, _, _ = _attitude_fins(self.helm, eta, nu, theta, psi)
        return ActuatorCommand(rpm, rudder, dive)

    def stop(self) -> None:
        if self.target is not None:  # hold heading and pitch, no thrust
            _, theta, psi = self.target
            self.target = (0.0, theta, psi)
        self.integral = 0.0


def make_sink(profile: AutopilotProfile, veh: Vehicle, gains: InnerGains) -> SetpointSink:
    if profile.setpoint == ACTUATORS:
        return ActuatorSink(veh)
    if profile.setpoint == ATTITUDE:
        return AttitudeSink(veh, gains)
    if profile.setpoint == VELOCITY:
        return VelocitySink(veh, gains)
    raise ValueError(f"no sink for {profile.setpoint}")
