"""Reading a .tlog written by `wpt run --log` (pymavlink's mavlogfile) and plotting it."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from wpt_service.core.guidance import Waypoint
from wpt_service.core.input_file import readable_problem
from wpt_service.wire.codec import mavlink  # (also sets MAVLINK20 before mavutil)
from wpt_service.wire.contract import InvalidSampleError, sample_from_odometry
from wpt_service.wire.mission_protocol import item_from_msg
from wpt_service.wire.missions import Mission, MissionItem, prepare_flight


class TlogError(ValueError):
    """A file that is not a readable .tlog of a flight: the message names it."""


def read_tlog(path: str | Path) -> dict:
    """Vehicle samples, actual actuator state, the mission items sent, the origin, and the
    service's way-point index and u_d over time (its DEBUG_VECT WPT_LOS x = index, WPT_SPEED
    x = u_d)."""
    from pymavlink import mavutil

    path = Path(path)
    _check_readable(path)
    mlog = mavutil.mavlink_connection(str(path), dialect="common")
    t, eta, nu, act_t, act = [], [], [], [], []
    reports: dict[str, list[tuple[float, float]]] = {}
    items: dict[int, MissionItem] = {}
    origin = None
    psi = None
    vehicle: int | None = None  # its system id, from its first HEARTBEAT
    while True:
        m = mlog.recv_match(blocking=False)
        if m is None:
            break
        kind = m.get_type()
        if kind == "HEARTBEAT" and vehicle is None and m.type != mavlink.MAV_TYPE_GCS:
            vehicle = m.get_srcSystem()  # the vehicle's system id (a fleet's are not all 1)
        elif kind == "ODOMETRY" and m.get_srcSystem() == vehicle:
            try:
                s = sample_from_odometry(m, psi)
            except InvalidSampleError:
                continue  # the service ignored it too
            psi = s.eta[5]
            t.append(s.t)
            eta.append(s.eta)
            nu.append(s.nu)
        elif kind == "ACTUATOR_CONTROL_TARGET":
            act_t.append(m.time_usec * 1e-6)
            act.append(tuple(m.controls[0:3]))
        elif kind == "MISSION_ITEM_INT" and m.get_srcSystem() != vehicle:
            items[m.seq] = item_from_msg(m)
        elif kind == "DEBUG_VECT":  # the service's reports, by name: (t, x)
            reports.setdefault(m.name, []).append((m.time_usec * 1e-6, float(m.x)))
        elif kind == "GPS_GLOBAL_ORIGIN":
            origin = (m.latitude * 1e-7, m.longitude * 1e-7)
    los = np.array(reports.get("WPT_LOS", []), dtype=float).reshape(-1, 2)
    speed = np.array(reports.get("WPT_SPEED", []), dtype=float).reshape(-1, 2)  # since 12-22
    return {
        "t": np.array(t),
        "eta": np.array(eta),
        "nu": np.array(nu),
        "actuator_t": np.array(act_t),
        "actuator": np.array(act),
        "items": [items[k] for k in sorted(items)],
        "origin": origin,
        "wp_index_t": los[:, 0],
        "wp_index": np.round(los[:, 1]).astype(int),
        "u_d_t": speed[:, 0],
        "u_d": speed[:, 1],
    }


def _check_readable(path: Path) -> None:
    """TlogError unless `path` is a regular file we can open."""
    problem = readable_problem(path)  # pymavlink would take any other name for a serial port
    if problem is not None:
        raise TlogError(f"{path}: {problem}")


def desired_speed(
    t: np.ndarray, index_t: np.ndarray, index: np.ndarray, waypoints: Sequence[Waypoint]
) -> np.ndarray:
    """u_d at each time: the speed of the way-point the service was steering for (its last
    report at or before t; before the first report, the first way-point's)."""
    if not waypoints:
        return np.zeros(len(t))
    speeds = np.array([w.speed for w in waypoints])
    if len(index_t) == 0:
        return np.full(len(t), speeds[0])
    k = np.searchsorted(index_t, t, side="right") - 1
    idx = np.where(k >= 0, index[np.clip(k, 0, None)], 0)
    return speeds[np.clip(idx, 0, len(speeds) - 1)]


def logged_speed(t: np.ndarray, u_d_t: np.ndarray, u_d: np.ndarray) -> np.ndarray:
    """u_d at each time from the service's own reports (its last at or before t; before the
    first, the first)."""
    k = np.clip(np.searchsorted(u_d_t, t, side="right") - 1, 0, len(u_d) - 1)
    return u_d[k]


def plot_tlog(
    path: str | Path,
    output: str | Path,
    vehicle: str | None = None,
    note: Callable[[str], None] = print,
) -> None:
    """The Fig.-2-style plot of a `wpt run --log`. u_d as the service reported it (WPT_SPEED;
    an older log: from the mission's items, whose cruise speed the log does not hold). The
    actuators are scaled with `vehicle`'s limits; the log does not name its vehicle, so
    without one nps-auv2's are taken and `note` says so."""
    from wpt_service.analysis.plotting import plot_run
    from wpt_service.core.model import load_vehicle
    from wpt_service.core.model_names import DEFAULT_VEHICLE

    d = read_tlog(path)
    if len(d["t"]) == 0:
        raise TlogError(f"{path}: no vehicle ODOMETRY in it: not a .tlog of a wpt run")
    wps = []
    if d["items"] and d["origin"] is not None:
        wps = prepare_flight(
            Mission(items=tuple(d["items"]), home=(0, 0, 0)), d["origin"]
        ).waypoints
    if vehicle is None:
        vehicle = DEFAULT_VEHICLE
        note(
            f"wpt plot: {Path(path).name} does not name its vehicle: the actuators are drawn "
            f"with {vehicle}'s limits (--vehicle NAME|FILE.toml names the one flown)"
        )
    veh = load_vehicle(vehicle)
    # actuators (normalised) back to rpm and radians, resampled on the ODOMETRY times
    act = np.zeros((len(d["t"]), 3))
    if len(d["actuator_t"]):
        scale = (veh.propeller.max_rpm, veh.rudder.max_angle, veh.dive_planes.max_angle)
        for k in range(3):
            act[:, k] = np.interp(d["t"], d["actuator_t"], d["actuator"][:, k]) * scale[k]
    if len(d["u_d"]):
        u_d = logged_speed(d["t"], d["u_d_t"], d["u_d"])
    else:
        u_d = desired_speed(d["t"], d["wp_index_t"], d["wp_index"], wps)
        note(
            f"wpt plot: {Path(path).name} holds no u_d reports (a log from before WPT_SPEED): "
            "u_d drawn from the mission's speed items, the plan's cruise speed not known"
        )
    plot_run(output, d["t"], d["eta"], d["nu"], u_d, act, wps, title=Path(path).name)
