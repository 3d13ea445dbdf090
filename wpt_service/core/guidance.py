"""3-D line-of-sight guidance toward the current way-point, eq. (11)-(17) of the paper.

Pure: no clock, no I/O. Positions are local NED (m).

Direction (docs/paper.md): (12)-(14) put the way-point *ahead* along (theta_d, psi_d):
p_d - p = e (c theta_d c psi_d, c theta_d s psi_d, -s theta_d), so
    psi_d   = atan2(y_d - y, x_d - x)                                     (16, corrected)
    theta_d = atan2(z - z_d, sqrt((x - x_d)^2 + (y - y_d)^2))             (15)
theta_d is bounded smoothly, theta_d = theta_max tanh(theta_los / theta_max), to stay well
inside the Euler singularity at +-90 deg. psi_d lives on a continuous branch: the branch
nearest a reference angle (the previous psi_d, or the vehicle's heading at start and at every
way-point switch), so a leg heading due south does not make the vehicle circle.

The controller's (32) needs theta_d_dot, psi_d_dot and its tau in (36)-(38) needs their second
derivatives, which contain the inertial acceleration and so nu_dot. `los_angles` returns the
second derivatives as an affine function of d/dt nu_1 = (u_dot, v_dot, w_dot):
    theta_d_ddot = theta_dd0 + g_theta . nu1_dot,   psi_d_ddot = psi_dd0 + g_psi . nu1_dot
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import NamedTuple

import numpy as np

from wpt_service.core.kinematics import jit, mat3_apply, rotation, unwrap_near

DEFAULT_ACCEPTANCE_RADIUS_M = 4.0  # sphere of acceptance, paper Sec. V


DEFAULT_SPEED_MPS = 2.0  # u_d, paper Sec. V


#: a way-point as the kernels read it (Waypoint._floats): north, east, down, acceptance radius
#: (m), speed (m/s), the abeam direction (north, east)
WaypointFloats = tuple[float, float, float, float, float, float, float]
#: the floats of WaypointFloats: the columns of the kernels' way-point arrays
WAYPOINT_FLOATS = 7


@dataclass(frozen=True)
class Waypoint:
    """A way-point in local NED (m) with its sphere of acceptance and the surge speed toward it."""

    north: float
    east: float
    down: float
    acceptance_radius: float = DEFAULT_ACCEPTANCE_RADIUS_M
    speed: float = DEFAULT_SPEED_MPS  # u_d on the leg toward this way-point, m/s (> 0)
    seq: int = -1  # the mission item this way-point came from (-1: none)
    #: the horizontal unit direction (north, east) of the leg into this way-point: passing
    #: abeam of it (the plane through the way-point normal to this) also reaches it; (0, 0):
    #: the sphere alone, as the paper (anticipate_turns sets it)
    abeam: tuple[float, float] = (0.0, 0.0)

    @property
    def position(self) -> tuple[float, float, float]:
        return (self.north, self.east, self.down)

    @cached_property
    def _floats(self) -> WaypointFloats:
        """(north, east, down, acceptance radius, speed, abeam north, abeam east) as floats,
        for the kernels (once)."""
        return (
            float(self.north),
            float(self.east),
            float(self.down),
            float(self.acceptance_radius),
            float(self.speed),
            float(self.abeam[0]),
            float(self.abeam[1]),
        )

    def _kernel_rows(self, following: Waypoint | None) -> np.ndarray:
        """This way-point and the one after it (if any) as rows of _floats, the way-points of
        one period of the autopilot's kernel; the last pair asked for is kept."""
        kept = self.__dict__.get("_rows")
        if kept is not None and kept[0] is following:
            rows: np.ndarray = kept[1]
            return rows
        rows = np.array((self._floats,) if following is None else (self._floats, following._floats))
        self.__dict__["_rows"] = (following, rows)  # frozen: a cache, as cached_property keeps
        return rows


DEFAULT_THETA_MAX_RAD = math.radians(30.0)  # bound on |theta_d|


class LosAngles(NamedTuple):
    """LOS angles (15)-(16), their rates and their second derivatives (affine in nu1_dot).

    A NamedTuple rather than a dataclass: built every control period, it must be cheap.
    """

    e: float  # way-point tracking error (11), m
    theta_d: float
    psi_d: float
    theta_d_dot: float
    psi_d_dot: float
    theta_dd0: float
    psi_dd0: float
    g_theta: tuple[float, float, float]
    g_psi: tuple[float, float, float]

    def second_derivatives(self, nu1_dot: Sequence[float]) -> tuple[float, float]:
        gt, gp = self.g_theta, self.g_psi
        a, b, c = nu1_dot
        return (
            self.theta_dd0 + gt[0] * a + gt[1] * b + gt[2] * c,
            self.psi_dd0 + gp[0] * a + gp[1] * b + gp[2] * c,
        )


@jit
def _los(
    wp: np.ndarray, eta: np.ndarray, nu: np.ndarray, psi_reference: float, theta_max: float
) -> LosAngles:
    """Kernel of los_angles: (11), (15)-(16) with the direction of (12)-(14), their rates and
    second derivatives (docs/paper.md, "The controller"; docs/equations.md, 4.1 and 4.4)."""
    # scalars, not small arrays (each a heap allocation: mat3_apply)
    R = rotation(eta[3], eta[4], eta[5])
    dx, dy, dz = wp[0] - eta[0], wp[1] - eta[1], wp[2] - eta[2]  # d = p_d - p, m
    u, v, w, p, q, r = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    p_dot = mat3_apply(R, u, v, w, False)  # d_dot = -p_dot = -R nu_1, (5)-(7)
    ddx, ddy, ddz = -p_dot[0], -p_dot[1], -p_dot[2]
    # d_ddot = d_ddot0 - R nu1_dot, d_ddot0 = -R (omega x nu_1)
    r_omega = mat3_apply(R, q * w - r * v, r * u - p * w, p * v - q * u, False)
    d_ddot0 = (-r_omega[0], -r_omega[1], -r_omega[2])

    # psi_d = atan2(dy, dx), eq. (16) with the direction of (12)-(14)
    hh = dx * dx + dy * dy
    h = math.sqrt(hh)  # horizontal distance, m
    g_psi0, g_psi1 = 0.0, 0.0  # d psi_ddot / d d_ddot (its third element is 0)
    if h < 1e-9:  # way-point straight above or below: psi_d undefined, hold the reference
        psi_d, psi_dot, psi_dd0 = psi_reference, 0.0, 0.0
    else:
        psi_d = unwrap_near(math.atan2(dy, dx), psi_reference)
        psi_dot = (dx * ddy - dy * ddx) / hh
        hh_dot = 2.0 * (dx * ddx + dy * ddy)
        psi_dd0 = (dx * d_ddot0[1] - dy * d_ddot0[0]) / hh - psi_dot * hh_dot / hh
        g_psi0, g_psi1 = -dy / hh, dx / hh

    # theta_los = atan2(b, a) with a = h, b = -dz: eq. (15)
    a, b = h, -dz
    rr = a * a + b * b
    g_a0, g_a1 = 0.0, 0.0  # d a_ddot / d d_ddot (third element 0); g_b = (0, 0, -1)
    if h < 1e-9:
        a_dot, a_dd0 = 0.0, 0.0
    else:
        a_dot = (dx * ddx + dy * ddy) / h
        a_dd0 = (ddx * ddx + ddy * ddy + dx * d_ddot0[0] + dy * d_ddot0[1]) / h - a_dot * a_dot / h
        g_a0, g_a1 = dx / h, dy / h
    b_dot, b_dd0 = -ddz, -d_ddot0[2]
    th = math.atan2(b, a)
    th_dot = (a * b_dot - b * a_dot) / rr
    rr_dot = 2.0 * (a * a_dot + b * b_dot)
    th_dd0 = (a * b_dd0 - b * a_dd0) / rr - th_dot * rr_dot / rr

    # smooth bound theta_d = theta_max tanh(theta_los / theta_max) (docs/equations.md, 4.4)
    tnh = math.tanh(th / theta_max)
    sech2 = 1.0 - tnh * tnh
    # g_th = sech2 (a g_b - b g_a) / rr, element by element as written (0.0: g's zeros)
    g_th0 = sech2 * ((a * 0.0 - b * g_a0) / rr)
    g_th1 = sech2 * ((a * 0.0 - b * g_a1) / rr)
    g_th2 = sech2 * ((a * -1.0 - b * 0.0) / rr)
    # d/d(d_ddot) -> d/d(nu1_dot): d_ddot = d_ddot0 - R nu1_dot
    g_theta = mat3_apply(R, g_th0, g_th1, g_th2, True)  # negated below
    g_psi_nu = mat3_apply(R, g_psi0, g_psi1, 0.0, True)  # likewise
    return LosAngles(
        math.sqrt(rr),  # e, (11)
        theta_max * tnh,  # theta_d
        psi_d,
        sech2 * th_dot,  # theta_d_dot
        psi_dot,
        sech2 * th_dd0 - 2.0 * sech2 * tnh / theta_max * th_dot * th_dot,  # theta_dd0
        psi_dd0,
        (-g_theta[0], -g_theta[1], -g_theta[2]),
        (-g_psi_nu[0], -g_psi_nu[1], -g_psi_nu[2]),
    )


def los_angles(
    wp: Sequence[float],
    eta: Sequence[float],
    nu: Sequence[float],
    psi_reference: float,
    theta_max: float = DEFAULT_THETA_MAX_RAD,
) -> LosAngles:
    """LOS angles (15)-(16) toward wp (NED) from the state (eta, nu), with rates.

    Rates follow from p_dot = R(Theta) nu_1, eq. (5)-(7); second derivatives from
    p_ddot = R (omega x nu_1 + nu1_dot).
    """
    return _los(
        np.asarray(wp, dtype=np.float64),
        np.asarray(eta, dtype=np.float64),
        np.asarray(nu, dtype=np.float64),
        float(psi_reference),
        float(theta_max),
    )


# --------------------------------------------------------------------------- switching


@dataclass(frozen=True)
class GuidanceState:
    """Which way-point is active, the psi_d branch reference, and whether the mission ended."""

    index: int = 0
    psi_reference: float = 0.0
    complete: bool = False
    anchored: bool = False


@dataclass(frozen=True)
class GuidanceEvent:
    reached: int  # index of the way-point just reached
    t: float
    distance: float  # e when the switch happened, m


@jit
def _switch(
    index: int,
    psi_reference: float,
    anchored: bool,
    wp: WaypointFloats,
    has_next: bool,
    eta: np.ndarray,
) -> tuple[int, float, bool, int, float]:
    """Kernel of update_guidance (docs/equations.md, 4.3, 4.6 and 4.11); wp = the active
    way-point's Waypoint._floats (north, east, down, acceptance radius, speed, abeam).

    Returns (index, psi_reference, complete, reached, e): reached is the index of the
    way-point just reached (-1: none), e (m) the distance (11) to the active one.
    """
    if not anchored:  # the psi_d branch starts at the vehicle's heading
        psi_reference = eta[5]
    dx, dy, dz = wp[0] - eta[0], wp[1] - eta[1], wp[2] - eta[2]
    e = math.sqrt(dx * dx + dy * dy + dz * dz)
    # past the plane through the way-point normal to its leg (4.11; NaN: not past)
    past = (wp[5] != 0.0 or wp[6] != 0.0) and -(dx * wp[5] + dy * wp[6]) >= 0.0
    if not (e <= wp[3] or past):  # a NaN distance reaches nothing
        return index, psi_reference, False, -1, e
    if not has_next:
        return index, psi_reference, True, index, e
    # re-anchor the branch on the vehicle's heading for the new leg
    return index + 1, eta[5], False, index, e


def update_guidance(
    state: GuidanceState, waypoints: Sequence[Waypoint], eta: Sequence[float], t: float = 0.0
) -> tuple[GuidanceState, GuidanceEvent | None]:
    """Switch way-points on the sphere of acceptance; re-anchor psi_d at start and at switches.

    End of mission (documented default): when the last way-point's sphere is entered the
    state becomes complete; the caller then commands zero thrust and neutral fins.
    """
    if state.complete or not waypoints:
        return replace(state, complete=True), None
    index, psi_reference, complete, reached, e = _switch(
        state.index,
        float(state.psi_reference),
        bool(state.anchored),
        waypoints[state.index]._floats,
        state.index + 1 < len(waypoints),
        np.asarray(eta, dtype=np.float64),
    )
    gs = GuidanceState(index, psi_reference, complete, True)
    return gs, None if reached < 0 else GuidanceEvent(reached=reached, t=t, distance=e)


def turn_advance(
    before: Sequence[float], at: Sequence[float], after: Sequence[float], turn_radius: float
) -> float:
    """How far before the way-point `at` a turn of radius `turn_radius` (m) from the leg
    before -> at onto the leg at -> after begins, m: R tan(dchi / 2), dchi the horizontal
    course change, where a circle of radius R touches both legs (the fillet of Beard & McLain,
    *Small Unmanned Aircraft*, 2012, Sec. 11.2.2; a ship's "wheel-over" point). At most half
    of either leg's horizontal length, so that the turn fits between its neighbours; 0 where
    either leg has no horizontal length (a pure depth change) or the course goes straight on.
    """
    ax, ay = at[0] - before[0], at[1] - before[1]
    bx, by = after[0] - at[0], after[1] - at[1]
    la, lb = math.hypot(ax, ay), math.hypot(bx, by)
    if turn_radius <= 0.0 or la < 1e-9 or lb < 1e-9:
        return 0.0
    dchi = abs(math.atan2(ax * by - ay * bx, ax * bx + ay * by))  # in [0, pi]
    if dchi >= math.pi - 1e-9:  # a reversal: no circle touches both legs
        return 0.5 * min(la, lb)
    return min(turn_radius * math.tan(0.5 * dchi), 0.5 * la, 0.5 * lb)


def anticipate_turns(
    waypoints: Sequence[Waypoint], turn_radius: float, start: Sequence[float]
) -> list[Waypoint]:
    """Turn anticipation: each way-point's sphere of acceptance widened to the distance
    (turn_advance) at which a turn of radius `turn_radius` (m) onto the next leg begins, so
    the switch of update_guidance comes before the corner instead of after it. The paper
    switches on the sphere alone (Sec. V); a vehicle whose turning radius is larger than its
    sphere then turns after the way-point and overshoots the next leg by about that radius
    less the sphere (docs/robustness.md). The first leg starts at `start` (north, east, m);
    the last way-point has no next leg and keeps its sphere; no sphere shrinks. Every
    way-point after the first is also reached by passing abeam of it (Waypoint.abeam), so
    that an early switch that leaves the next way-point inside the vehicle's turn does not
    make it circle. 0: the paper's switching, the way-points returned as they are.
    """
    if not turn_radius > 0.0:
        return list(waypoints)
    out = []
    for i, wp in enumerate(waypoints):
        before = start if i == 0 else waypoints[i - 1].position
        advance = 0.0
        if i + 1 < len(waypoints):
            advance = turn_advance(before, wp.position, waypoints[i + 1].position, turn_radius)
        radius = max(wp.acceptance_radius, advance)
        abeam = (0.0, 0.0) if i == 0 else _leg_direction(before, wp.position)
        out.append(replace(wp, acceptance_radius=radius, abeam=abeam))
    return out


def anticipation_text(turn_radius: float) -> str:
    """What `wpt simulate` and `wpt run` append to their first line: ", turns anticipated
    (R = ... m)", or "" for the paper's switching."""
    return f", turns anticipated (R = {turn_radius:g} m)" if turn_radius > 0.0 else ""


def _leg_direction(before: Sequence[float], at: Sequence[float]) -> tuple[float, float]:
    """The horizontal unit direction (north, east) from `before` to `at`; (0, 0) for a leg
    with no horizontal length."""
    dn, de = at[0] - before[0], at[1] - before[1]
    length = math.hypot(dn, de)
    return (dn / length, de / length) if length >= 1e-9 else (0.0, 0.0)
