"""One set of rules for the numbers users give and the states vehicles report.

Command-line values (argparse types below), mission contents checked against the vehicle
that will fly them (`check_mission_for_vehicle`), and the plausibility of a vehicle state
(`state_problem`, used to call a simulation diverged and to reject telemetry) are judged
here, so `wpt simulate`, `wpt run`, `wpt-sim` and the file readers agree.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence

#: How far from its origin the local NED frame is used, m. The plant and the controller work
#: in the origin's tangent plane; at 100 km it lies 0.8 km above the surface (d^2 / 2R) and
#: distorts distances by ~0.01 %; beyond, the local frame stops being a fair picture.
MAX_LOCAL_RANGE_M = 100e3

#: A state is implausible (diverged, or corrupt telemetry) beyond these multiples of what the
#: vehicle can do: linear speed over DIVERGED_SPEED_FACTOR x its top speed, or a body rate
#: over MAX_BODY_RATE_RAD_S (~2 turns per second; a 5 m AUV turns at ~0.1 rad/s).
DIVERGED_SPEED_FACTOR = 5.0
MAX_BODY_RATE_RAD_S = 12.0


def number(what: str, lo: float | None = None, hi: float | None = None, lo_open: bool = False):
    """argparse type: one finite number in [lo, hi] (or (lo, hi] with lo_open)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what}: expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{what}: expected a finite number, got {text!r}")
        if lo is not None and (value < lo or (lo_open and value == lo)):
            op = ">" if lo_open else ">="
            raise argparse.ArgumentTypeError(f"{what}: must be {op} {lo:g}, got {text}")
        if hi is not None and value > hi:
            raise argparse.ArgumentTypeError(f"{what}: must be <= {hi:g}, got {text}")
        return value

    return parse


def whole(what: str, lo: int, hi: int):
    """argparse type: a whole number in [lo, hi]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{what}: expected a whole number, got {text!r}"
            ) from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{what}: must be in [{lo}, {hi}], got {value}")
        return value

    return parse


def floats(n: int, what: str):
    """argparse type: n comma-separated finite numbers."""

    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(x) for x in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what}: expected {n} comma-separated numbers, "
                                             f"got {text!r}") from None  # fmt: skip
        if len(values) != n or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"{what}: expected {n} finite numbers, got {text!r}")
        return values

    return parse


def latlon_problem(lat: float, lon: float) -> str | None:
    if not (math.isfinite(lat) and math.isfinite(lon)):
        return "latitude and longitude must be finite"
    if not -90.0 <= lat <= 90.0:
        return f"latitude {lat:g} is outside [-90, 90]"
    if not -180.0 <= lon <= 180.0:
        return f"longitude {lon:g} is outside [-180, 180]"
    return None


def latlon(what: str):
    """argparse type: LAT,LON in degrees, each in range."""
    pair = floats(2, what)

    def parse(text: str) -> tuple[float, ...]:
        lat, lon = pair(text)
        problem = latlon_problem(lat, lon)
        if problem is not None:
            raise argparse.ArgumentTypeError(f"{what}: {problem}")
        return (lat, lon)

    return parse


def range_problem(north: float, east: float, what: str, origin: Sequence[float]) -> str | None:
    """Why a point (m about origin) is too far for the local frame; None if it is not."""
    dist = math.hypot(north, east)
    if dist <= MAX_LOCAL_RANGE_M:
        return None
    return (f"{what} is {dist / 1e3:.0f} km from the origin {origin[0]:.4f},{origin[1]:.4f}; "
            f"the local frame reaches {MAX_LOCAL_RANGE_M / 1e3:.0f} km")  # fmt: skip


def check_mission_for_vehicle(mission: object, veh: object, origin: Sequence[float] | None,
                              path: object) -> None:  # fmt: skip
    """Raise MissionFileError naming the item if `veh` cannot fly `mission` about `origin`:
    a speed (cruise or DO_CHANGE_SPEED) above its top speed, a way-point out of range (not
    checked when origin is None)."""
    from wpt_service.missions import (
        MAV_CMD_DO_CHANGE_SPEED,
        MAV_CMD_NAV_WAYPOINT,
        MissionFileError,
        to_ned,
    )
    from wpt_service.model import top_speed

    vmax = top_speed(veh)  # type: ignore[arg-type]
    name = getattr(veh, "name", "the vehicle")
    cruise = getattr(mission, "cruise_speed", 0.0)
    if cruise > vmax:
        raise MissionFileError(f"{path}: cruiseSpeed {cruise:g} m/s is above {name}'s top "
                               f"speed {vmax:.2f} m/s")  # fmt: skip
    for it in mission.items:  # type: ignore[attr-defined]
        where = f"{path}: mission item {it.seq + 1}"
        if it.command == MAV_CMD_DO_CHANGE_SPEED and it.param2 > vmax:
            raise MissionFileError(f"{where}: DO_CHANGE_SPEED {it.param2:g} m/s is above "
                                   f"{name}'s top speed {vmax:.2f} m/s")  # fmt: skip
        if it.command == MAV_CMD_NAV_WAYPOINT and origin is not None:
            n, e, _ = to_ned(it.lat, it.lon, it.alt, origin)
            problem = range_problem(n, e, "the way-point", origin)
            if problem is not None:
                raise MissionFileError(f"{where}: {problem} (give --origin near the mission)")


def start_speed_problem(u0: float, veh: object) -> str | None:
    """Why an initial surge speed (m/s) cannot be flown by `veh`; None if it can."""
    from wpt_service.model import top_speed

    vmax = top_speed(veh)  # type: ignore[arg-type]
    if u0 > vmax:
        name = getattr(veh, "name", "the vehicle")
        return f"--u0 {u0:g} m/s is above {name}'s top speed {vmax:.2f} m/s"
    return None


def state_problem(eta: Sequence[float], nu: Sequence[float], top: float) -> str | None:
    """Why a vehicle state cannot be real (non-finite, or far beyond what the vehicle can do);
    None if it is plausible. `top` is the vehicle's top speed, m/s."""
    if not all(math.isfinite(x) for x in (*eta, *nu)):
        return "non-finite state"
    speed = math.sqrt(nu[0] ** 2 + nu[1] ** 2 + nu[2] ** 2)
    if speed > DIVERGED_SPEED_FACTOR * top:
        return f"speed {speed:.3g} m/s (top speed {top:.2f} m/s)"
    rate = max(abs(nu[3]), abs(nu[4]), abs(nu[5]))
    if rate > MAX_BODY_RATE_RAD_S:
        return f"body rate {rate:.3g} rad/s"
    if math.hypot(eta[0], eta[1]) > 2 * MAX_LOCAL_RANGE_M or abs(eta[2]) > 20e3:
        return f"position ({eta[0]:.3g}, {eta[1]:.3g}, {eta[2]:.3g}) m"
    return None
