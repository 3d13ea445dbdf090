"""The progress watch: a flight that goes nowhere ends, by name (pure).

The paper's guidance reaches every way-point if the vehicle can turn onto it; when it cannot (a
sphere inside the turning circle, an inner loop that does not fit the vehicle, a current
stronger than the vehicle) it circles or drifts for ever, and a run that only ends at its
duration looks like a slow one. `wpt simulate`, every sweep scenario and `wpt run` watch each
control period's distance e (11) to the active way-point:

- **no progress**: e has not fallen by PROGRESS_TOL_M below the closest it came since the
  way-point became active, for the way-point's patience: its leg's nominal time (the leg's
  length at the leg's speed) plus the time to fly CIRCLES full turning circles at that speed
  (a vehicle that overshoots may circle back). `progress_rule` derives it per way-point.
- **above the surface**: the depth is above -ABOVE_SURFACE_HEIGHTS hull heights (a vehicle
  cannot fly out of the water: the plant's sea does not let it, a real one's navigation says
  something is wrong);
- **below the envelope**: deeper than the vehicle's depth rating ([limits] max_depth).

`watch` runs over a block of periods (a compiled loop's records, or one sample of the
service's), carrying its state across blocks: the same rule, one kernel, for every runner.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wpt_service.core.guidance import Waypoint
from wpt_service.core.kinematics import jit
from wpt_service.core.model import Vehicle

PROGRESS_TOL_M = 1.0  # m, what counts as getting closer (more than the navigation's noise)
#: turning circles a vehicle may fly before it closes on a way-point it overshot: two (one
#: alone cut short a flight that circled back once at the slower speed of its turn)
CIRCLES = 2.0
ABOVE_SURFACE_HEIGHTS = 2.0  # hull heights above z = 0 (core/sea.py lets it out by less)
MIN_ABOVE_SURFACE_M = 1.0  # m, at least: a GNSS-aided depth wanders near the surface

OK, NO_PROGRESS, ABOVE_SURFACE, BELOW_ENVELOPE = 0, 1, 2, 3
#: the outcome each verdict names (summaries, records, wpt run's outcome)
OUTCOMES = {NO_PROGRESS: "no progress", ABOVE_SURFACE: "above the surface",
            BELOW_ENVELOPE: "below the envelope"}  # fmt: skip


@dataclass(frozen=True)
class ProgressRule:
    """Per way-point (by index) the patience, s; the depth above which the vehicle is out of
    the water (m, negative) and below which it is out of its envelope (m; inf: none)."""

    patience_s: tuple[float, ...]
    legs_m: tuple[float, ...]
    turn_s: tuple[float, ...]
    above_m: float
    below_m: float


@dataclass(frozen=True)
class Verdict:
    """Why and when the watch ended the flight."""

    code: int
    t: float  # s, vehicle time
    index: int  # the active way-point
    closest_m: float  # the closest it came to it
    depth_m: float

    @property
    def outcome(self) -> str:
        return OUTCOMES[self.code]

    def text(self, rule: ProgressRule) -> str:
        """One line: what the watch saw (wpt simulate, wpt run, a sweep's record)."""
        n = self.index + 1
        if self.code == NO_PROGRESS:
            i = min(self.index, len(rule.patience_s) - 1)
            return (
                f"no progress toward way-point {n} at t = {self.t:.1f} s: no closer than "
                f"{self.closest_m:.1f} m for {rule.patience_s[i]:.0f} s (its leg, "
                f"{rule.legs_m[i]:.0f} m, and {CIRCLES:g} turning circles, {rule.turn_s[i]:.0f} "
                "s, at the leg's speed)"
            )
        if self.code == ABOVE_SURFACE:
            return f"above the surface at t = {self.t:.1f} s: depth {self.depth_m:.1f} m"
        return (
            f"below the envelope at t = {self.t:.1f} s: depth {self.depth_m:.1f} m (max depth "
            f"{rule.below_m:g} m)"
        )

    def statustext(self) -> str:
        """At most 50 characters, for a ground station."""
        if self.code == NO_PROGRESS:
            return f"wpt: no progress to wp {self.index + 1}: stop"[:50]
        return f"wpt: {self.outcome}, depth {self.depth_m:.1f} m: stop"[:50]


def progress_rule(
    veh: Vehicle, waypoints: Sequence[Waypoint], start: Sequence[float], turn_radius_m: float
) -> ProgressRule:
    """The watch's rule for a mission flown from `start` (north, east, down), with the vehicle's
    full-rudder turning radius (m; manoeuvres.turning_radius)."""
    legs, turns, patience = [], [], []
    prev = np.asarray(start[0:3], dtype=float)
    for wp in waypoints:
        here = np.asarray(wp.position, dtype=float)
        leg = float(np.linalg.norm(here - prev))
        speed = max(wp.speed, 0.1)
        turn = CIRCLES * 2.0 * math.pi * turn_radius_m / speed
        legs.append(leg)
        turns.append(turn)
        patience.append(leg / speed + turn)
        prev = here
    above = -max(MIN_ABOVE_SURFACE_M, ABOVE_SURFACE_HEIGHTS * veh.hull_height)
    return ProgressRule(
        tuple(patience), tuple(legs), tuple(turns), above, float(veh.limits.max_depth)
    )


class ProgressWatch:
    """The watch over one flight: `observe` a block of periods at a time."""

    def __init__(self, rule: ProgressRule) -> None:
        self.rule = rule
        self._patience = np.array(rule.patience_s or (math.inf,), dtype=np.float64)
        # (active index, the reference distance, when it was last beaten)
        self._state = np.array((-1.0, math.inf, 0.0))
        self.verdict: Verdict | None = None

    def resume(self) -> None:
        """The vehicle is back under control after time out of it (a failsafe, a reboot, a
        link that was down): the active way-point's patience starts again, as if it had just
        become active (the time spent drifting was not the controller's)."""
        self._state[:] = (-1.0, math.inf, 0.0)

    def observe(self, t: np.ndarray, index: np.ndarray, e: np.ndarray, z: np.ndarray) -> int | None:
        """The periods (arrays of one length); the row at which the flight ends (self.verdict
        says why), or None."""
        code, row = _watch(
            np.ascontiguousarray(t, dtype=np.float64),
            np.ascontiguousarray(index, dtype=np.float64),
            np.ascontiguousarray(e, dtype=np.float64),
            np.ascontiguousarray(z, dtype=np.float64),
            self._patience,
            self.rule.above_m,
            self.rule.below_m,
            self._state,
        )
        if code == OK:
            return None
        self.verdict = Verdict(
            code, float(t[row]), int(index[row]), float(self._state[1]), float(z[row])
        )
        return int(row)


@jit
def _watch(
    t: np.ndarray,
    index: np.ndarray,
    e: np.ndarray,
    z: np.ndarray,
    patience: np.ndarray,
    above: float,
    below: float,
    state: np.ndarray,
) -> tuple[int, int]:
    """The rule of the module docstring over the periods, `state` carried in place; (verdict,
    row) at the first period that breaks it, (OK, -1) if none does."""
    for k in range(len(t)):
        i = index[k]
        if z[k] < above:
            return ABOVE_SURFACE, k
        if z[k] > below:
            return BELOW_ENVELOPE, k
        if i >= len(patience) or not math.isfinite(e[k]):
            continue  # the mission's end, or a period that saw no way-point
        if i != state[0]:  # a new way-point (this period's e may still be the last one's)
            state[0], state[1], state[2] = i, math.inf, t[k]
        elif e[k] < state[1] - PROGRESS_TOL_M or state[1] == math.inf:
            state[1], state[2] = e[k], t[k]
        if t[k] - state[2] > patience[int(i)]:
            return NO_PROGRESS, k
    return OK, -1
