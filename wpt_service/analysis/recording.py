"""What a flight is judged by: the summary of a recorded trajectory (`wpt simulate --json`,
`wpt run`'s summary)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from wpt_service.core.closed_loop import SimResult


def percentile(values: Sequence[float], q: float) -> float:
    """The q-th percentile (0..100) of values, linearly interpolated (numpy's default): the
    one definition behind every median and p99 the project prints."""
    return float(np.percentile(np.asarray(values, dtype=float), q))


CONVERGENCE_TIME_S = 30.0  # surge rms is taken from this long into the flight (in the JSON)


def _cross_track(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points p (n x 3) from the straight line a -> b."""
    d = b - a
    norm = np.linalg.norm(d)
    if norm < 1e-9:
        return np.linalg.norm(p - a, axis=1)
    return np.linalg.norm(np.cross(p - a, d / norm), axis=1)


def leg_cross_tracks(
    res: SimResult, tr: dict[str, np.ndarray]
) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """Each leg of the flight `tr` (res.arrays()): (the index of the way-point it flies to, the
    mask of its samples, their cross-track from the leg's line, m), the first leg from the
    start."""
    eta, idx = tr["eta"], tr["index"].astype(int)
    prev = np.array(res.start[0:3])
    for i, wp in enumerate(res.waypoints):
        target = np.array(wp.position)
        mask = idx == i
        xt = _cross_track(eta[mask, 0:3], prev, target) if mask.any() else np.array([])
        yield i, mask, xt
        prev = target


def summarize(res: SimResult, tr: dict[str, np.ndarray] | None = None) -> dict:
    """The JSON summary of a run (see `wpt simulate --help`); tr: res.arrays(), if the
    caller has them already."""
    tr = res.arrays() if tr is None else tr
    t, nu, idx = tr["t"], tr["nu"], tr["index"].astype(int)
    reached = {ev.reached: ev for ev in res.events}
    per_wp = []
    for i, wp in enumerate(res.waypoints):
        ev = reached.get(i)
        per_wp.append(
            {
                "index": i,
                "seq": wp.seq,
                "ned_m": [wp.north, wp.east, wp.down],
                "acceptance_radius_m": wp.acceptance_radius,
                "reached": ev is not None,
                "t_reached_s": None if ev is None else round(ev.t, 3),
                "passing_distance_m": None if ev is None else round(ev.distance, 3),
            }
        )
    legs = [
        {
            "to_index": i,
            "max_cross_track_m": None if xt.size == 0 else round(float(xt.max()), 3),
            "samples": int(mask.sum()),
        }
        for i, mask, xt in leg_cross_tracks(res, tr)
    ]
    active = idx < len(res.waypoints)
    # from the flight's start: a vehicle's clock counts from its boot, hours or days before
    conv = active & (t - (t[0] if t.size else 0.0) >= CONVERGENCE_TIME_S)
    err_all = nu[conv, 0] - tr["u_d"][conv]
    # the speed the controller can hold: leave out samples with the thrust at its limit
    # (in sharp turns the hull's drag exceeds the propeller's maximum thrust)
    held = conv & (tr["thrust_saturated"] == 0)
    err = nu[held, 0] - tr["u_d"][held]

    def rms(x: np.ndarray) -> float | None:
        return None if x.size == 0 else round(float(np.sqrt(np.mean(x**2))), 5)

    return {
        "vehicle": res.vehicle,
        "reached": len(res.events),
        "total": len(res.waypoints),
        "complete": res.complete,
        "diverged_at_s": None if res.diverged_at is None else round(res.diverged_at, 3),
        "grounded": None
        if res.grounded is None
        else {"t_s": round(res.grounded[0], 3), "depth_m": round(res.grounded[1], 3)},
        "watch": None
        if res.watched is None
        else {
            "outcome": res.watched.outcome,
            "t_s": round(res.watched.t, 3),
            "reason": res.watched_because,
        },
        "waypoints": per_wp,
        "legs": legs,
        "surge_rms_mps": rms(err),
        "surge_rms_all_mps": rms(err_all),
        "surge_rms_after_s": CONVERGENCE_TIME_S,
        "thrust_saturation_fraction": round(float(tr["thrust_saturated"][active].mean()), 4)
        if active.any()
        else 0.0,
        "saturation_fraction": round(float(tr["saturated"][active].mean()), 4)
        if active.any()
        else 0.0,
        "w_hat": [round(float(x), 3) for x in res.final_w_hat],
        "sim_time_s": round(res.sim_time_s, 3),
        "wall_time_s": round(res.wall_time_s, 3),
    }


#: a leg's samples in its last half (by time) are its steady part, when it has this many
STEADY_MIN_SAMPLES = 10


def effort(tr: dict[str, np.ndarray], max_rpm: float, rudder_max: float, dive_max: float) -> dict:
    """The actuators' effort over the flight `tr` (SimResult.arrays()), from their actual
    state (what the vehicle did, whoever commanded it): thrust, the integral of |n| / n_max
    dt (s); fins, the integral of |d delta_r/dt| / delta_r,max + |d delta_s/dt| /
    delta_s,max dt (the fins' travel in full deflections)."""
    t, actual = tr["t"], tr["actual"]
    if t.size < 2:
        return {"effort_thrust_s": 0.0, "effort_fins": 0.0}
    dt = np.diff(t)
    thrust = float(np.sum(np.abs(actual[:-1, 0]) / max_rpm * dt))
    fins = float(
        np.sum(np.abs(np.diff(actual[:, 1]))) / rudder_max
        + np.sum(np.abs(np.diff(actual[:, 2]))) / dive_max
    )
    return {"effort_thrust_s": round(thrust, 3), "effort_fins": round(fins, 4)}


def steady_cross_track(res: SimResult, tr: dict[str, np.ndarray]) -> float | None:
    """The disturbance-rejection figure of the flight `tr` (res.arrays()): the median over
    the legs of each leg's mean cross-track (m) over the last half (in time) of its samples,
    legs with STEADY_MIN_SAMPLES or more there (None if none has): what remains of the error
    once a constant current or disturbance has been learnt or fought."""
    means = []
    for _, mask, xt in leg_cross_tracks(res, tr):
        if mask.sum() >= 2 * STEADY_MIN_SAMPLES:
            ts = tr["t"][mask]
            late = xt[ts >= 0.5 * (ts[0] + ts[-1])]
            if late.size >= STEADY_MIN_SAMPLES:
                means.append(float(late.mean()))
    return round(float(np.median(means)), 4) if means else None
