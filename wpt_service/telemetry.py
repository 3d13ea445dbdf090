"""The vehicle's state from its telemetry (ODOMETRY), pure.

ODOMETRY carries the whole state the controller needs: position NED, attitude quaternion,
body velocities and rates, stamped with the vehicle's own clock (time_usec). The heading is
unwrapped across +-180 deg so that the controller's psi~ = psi - psi_d (with psi_d on its
continuous branch) never jumps by 2 pi.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wpt_service.kinematics import euler_from_quaternion


@dataclass(frozen=True)
class VehicleSample:
    t: float  # s, vehicle time
    eta: tuple[float, float, float, float, float, float]
    nu: tuple[float, float, float, float, float, float]


class InvalidSampleError(ValueError):
    """Telemetry that must not drive the controller (non-finite values, a wrong frame)."""


def sample_from_odometry(msg: object, previous_psi: float | None) -> VehicleSample:
    """ODOMETRY (MAV_FRAME_LOCAL_NED pose, MAV_FRAME_BODY_FRD twist) -> VehicleSample."""
    q = tuple(float(x) for x in msg.q)  # type: ignore[attr-defined]
    values = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, msg.rollspeed, msg.pitchspeed,  # type: ignore[attr-defined]
              msg.yawspeed) + q  # type: ignore[attr-defined]  # fmt: skip
    if not all(math.isfinite(v) for v in values):
        raise InvalidSampleError("non-finite value in ODOMETRY")
    norm = math.sqrt(sum(x * x for x in q))
    if not 0.5 < norm < 1.5:
        raise InvalidSampleError(f"ODOMETRY quaternion of norm {norm:.3f}")
    phi, theta, psi = euler_from_quaternion(tuple(x / norm for x in q))  # type: ignore[arg-type]
    if previous_psi is not None:  # unwrap: the branch nearest the previous heading
        psi += 2.0 * math.pi * round((previous_psi - psi) / (2.0 * math.pi))
    return VehicleSample(
        t=msg.time_usec * 1e-6,  # type: ignore[attr-defined]
        eta=(float(msg.x), float(msg.y), float(msg.z), phi, theta, psi),  # type: ignore[attr-defined]
        nu=(
            float(msg.vx),
            float(msg.vy),
            float(msg.vz),
            float(msg.rollspeed),  # type: ignore[attr-defined]
            float(msg.pitchspeed),
            float(msg.yawspeed),
        ),  # type: ignore[attr-defined]  # fmt: skip
    )
