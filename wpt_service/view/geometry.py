"""Frames and orientations for the viewer: pure functions, no I/O.

Foxglove's 3-D panel draws a right-handed frame with z up. The vehicle flies in NED (x north,
y east, z down; Fossen 2011, Sec. 2.1), so the scene's root is `map`, an ENU frame (x east,
y north, z up), and `ned` hangs under it by a fixed rotation; the vehicle's body frame
(x forward, y starboard, z down) hangs under `ned`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

#: frame ids
MAP_FRAME = "map"  # ENU: the 3-D panel's display frame (z up)
NED_FRAME = "ned"  # the mission's local frame about the origin
BODY_FRAME = "vehicle"  # the vehicle's body frame (forward, starboard, down)

#: map (ENU) -> ned: a half turn about (1, 1, 0)/sqrt(2), the quaternion (x, y, z, w); its
#: rotation matrix [[0, 1, 0], [1, 0, 0], [0, 0, -1]] maps north to y, east to x, down to -z
ENU_TO_NED = (math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0)


def quaternion_from_euler(
    phi: float, theta: float, psi: float
) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) of the zyx Euler angles (roll phi, pitch theta, yaw psi,
    rad) that rotates the body frame into NED: Fossen (2011), eq. (2.39)-(2.40) (the
    quaternion of R_b^n(Theta))."""
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def los_direction(theta_d: float, psi_d: float) -> tuple[float, float, float]:
    """The unit vector in NED along the LOS angles (15)-(16): pitch theta_d (positive nose up)
    and heading psi_d, rad."""
    c = math.cos(theta_d)
    return (c * math.cos(psi_d), c * math.sin(psi_d), -math.sin(theta_d))


def nanoseconds(t: float) -> int:
    """A time in seconds (the vehicle's clock) as Foxglove's log time, ns (>= 0)."""
    return max(0, round(t * 1e9))


CIRCLE_SEGMENTS = 48  # a fence circle drawn as a polygon of this many sides


def circle_zone(
    inclusion: bool, center: tuple[float, float], radius: float
) -> tuple[bool, list[tuple[float, float]]]:
    """A fence circle (centre north, east and radius, m) as a polygon of CIRCLE_SEGMENTS
    sides: (inclusion, [(north, east), ...])."""
    n, e = center
    return inclusion, [
        (n + radius * math.cos(a), e + radius * math.sin(a))
        for a in (2 * math.pi * k / CIRCLE_SEGMENTS for k in range(CIRCLE_SEGMENTS))
    ]


def fence_zones(fence: Any) -> list[tuple[bool, Sequence[tuple[float, float]]]]:
    """A fence in the local frame (wire.fence.LocalFence: polygons as (inclusion, [(n, e)]),
    circles as (inclusion, (n, e), radius)) as the zones a scene draws, circles as polygons;
    None: no zones."""
    if fence is None:
        return []
    zones: list[tuple[bool, Sequence[tuple[float, float]]]] = list(fence.polygons)
    zones += [circle_zone(inc, centre, radius) for inc, centre, radius in fence.circles]
    return zones
