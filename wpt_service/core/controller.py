"""The adaptive backstepping way-point controller of Borhaug & Pettersen, Section IV.

Pure: no clock, no I/O; small frozen dataclasses carry the state between steps.

    z1 = (int u~, theta~, psi~)                                  (17), Sec. IV
    z2 = nu - alpha                                              (31)
    alpha_1,5,6 = A(phi, theta) [(u_d, theta_d_dot, psi_d_dot) - K z1]   (32)
    tau_1,5,6 from (36)-(38); alpha_2,3,4 dynamic states from (39)
    d/dt w_hat = Gamma J^-T(eta) z2, w_hat^b = J^-1(eta) w_hat   (41)

In the nominal case this gives (40): z1_dot = -K z1 + F(eta) z2, M z2_dot = -F^T z1 - C z2,
and V2 = 1/2 z1^T z1 + 1/2 z2^T M z2 has V2_dot = -z1^T K z1 - z2^T C z2.

The two algebraic loops (the paper leaves them open; docs/paper.md, "The controller"):
alpha_dot_1,5,6 contain theta_d_ddot and psi_d_ddot and so nu_dot, which depends on tau; and (39)
needs tau_2..4, which the same propeller and fins make from tau_1,5,6. Two resolutions:

- "exact" (default): with the model's nu_dot = M^-1 (tau - N + w_hat^b) and the actuator
  coupling tau_2,3,4 = G tau_1,5,6 (tau_2 = tau_6/x_r, tau_3 = -tau_5/x_s, tau_4 = kappa tau_1),
  (32), (36)-(39) reduce to one 3x3 linear solve for tau_1,5,6 per step. It is what makes the
  Lyapunov identity hold to numerical precision, so it is the paper's controller proper; the
  tests use it as their oracle.
- "actuator": tau (and so nu_dot and tau_2..4) taken from the actuators' actual state; then
  (32), (39), (36)-(38) are explicit. Useful when the actuators lag far behind the commands.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numba.core import types as nbtypes
from numba.experimental import structref

from wpt_service.core.guidance import (
    DEFAULT_THETA_MAX_RAD,
    LosAngles,
)
from wpt_service.core.kinematics import (
    JIT_DISABLED,
    copy_into,
    j_inverse_apply_into,
    j_inverse_transpose_apply_into,
    jit,
    mat6_vec_into,
)
from wpt_service.core.layout import layout
from wpt_service.core.model import (
    Vehicle,
    VehicleParams,
    _n_vector_into,
    _thrust,
    _torque,
    thrust,
    top_speed,
)
from wpt_service.core.model_names import LOOP_RESOLUTIONS

Vec6 = tuple[float, float, float, float, float, float]

# --------------------------------------------------------------------------- gains


@dataclass(frozen=True)
class Gains:
    """K (3, 1/s), C (6, N s/m or N m s/rad), Gamma (6) of (32), (36)-(39) and (41)."""

    k: tuple[float, float, float]
    c: Vec6
    gamma: Vec6
    rule: str = ""


#: Paper, Sec. V: K = 35 I, C = 50 I, Gamma = 10 I (for HUGIN's unpublished mass matrix).
PAPER_GAINS = Gains(k=(35.0,) * 3, c=(50.0,) * 6, gamma=(10.0,) * 6, rule="paper")

DEFAULT_K = 0.2  # 1/s: z1 channel pole
DEFAULT_LAMBDA = 1.0  # 1/s: z2 channel pole, c_i = lambda m_ii
DEFAULT_GAMMA_RATIO = 0.04  # Gamma_i = 0.04 m_ii (docs/paper.md, "Gains")


def scaled_gains(
    veh: Vehicle,
    k: float = DEFAULT_K,
    lam: float = DEFAULT_LAMBDA,
    gamma_ratio: float = DEFAULT_GAMMA_RATIO,
) -> Gains:
    """The default gains, derived from the mass matrix (the paper's do not transfer: docs/paper.md).

    Each channel of (40) is z1_dot = -k z1 + z2, m z2_dot = -z1 - c z2, with characteristic
    polynomial s^2 + (k + c/m) s + (k c + 1)/m. With c = lambda m it is close to
    (s + k)(s + lambda) for a heavy vehicle: both poles stay where they are put, whatever the
    vehicle's mass. Gamma_i = gamma_ratio m_ii keeps the adaptation rate scale-free too.
    """
    m1, m2, m3, m4, m5, m6 = (float(x) for x in np.diag(veh.m))
    g = gamma_ratio
    return Gains(
        k=(k, k, k),
        c=(lam * m1, lam * m2, lam * m3, lam * m4, lam * m5, lam * m6),
        gamma=(g * m1, g * m2, g * m3, g * m4, g * m5, g * m6),
        rule=f"scaled: k={k}, c=lambda m_ii (lambda={lam}), Gamma={gamma_ratio} m_ii",
    )


# --------------------------------------------------------------------------- state


@dataclass(frozen=True)
class ControllerState:
    """The controller's own states: int u~ (m), alpha_2,3,4 (39) and w_hat (41, inertial)."""

    int_u: float = 0.0
    alpha234: tuple[float, float, float] = (0.0, 0.0, 0.0)
    w_hat: Vec6 = (0.0,) * 6


@dataclass(frozen=True)
class ControllerConfig:
    gains: Gains
    loop: str = "exact"
    adapt: bool = True
    u_guard: float = 0.5  # m/s: fin allocation divides by max(u, u_guard)^2
    # s: the time constant T_f of the fin commands' filter before their rate limit
    # (autopilot.py, "Command shaping"); 0: none
    command_filter_s: float = 0.0
    theta_max: float = DEFAULT_THETA_MAX_RAD
    # box for the projection of w_hat (N, N m); None: no bound
    w_hat_bound: Vec6 | None = None
    # bounds on |int u~| (m) and |alpha_2|, |alpha_3| (m/s), |alpha_4| (rad/s): no single bad
    # sample can wind them up for good (see default_config); None: no bound
    state_bound: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.loop not in LOOP_RESOLUTIONS:
            raise ValueError(f"loop must be one of {LOOP_RESOLUTIONS}, not {self.loop!r}")
        if not (math.isfinite(self.command_filter_s) and self.command_filter_s >= 0.0):
            raise ValueError(f"command_filter_s must be >= 0 s, not {self.command_filter_s}")

    @cached_property
    def _params(self) -> ControllerParams:
        """This configuration as the kernels read it, built on first use (frozen: once)."""
        return controller_params(self)

    @cached_property
    def _flights(self) -> dict[Vehicle, Any]:
        """The autopilot kernel's parameters per vehicle flown with this configuration, with
        the kernel's compiled code (autopilot._flight, built on first use by autopilot_step)."""
        return {}


#: int u~ may hold at most this many seconds of the top speed (m); the case study's peak is
#: 0.07 m on nps-auv2 and 0.7 m on remus100
INT_U_BOUND_S = 60.0
#: alpha_2, alpha_3 (desired sway and heave, m/s) at most this multiple of the top speed
ALPHA_SPEED_FACTOR = 2.0
#: alpha_4 (desired roll rate) at most this, rad/s (remus100 peaks at 1.9 rad/s in its survey)
ALPHA_ROLL_RATE_BOUND = 12.0


@structref.register
class ControllerParamsType(nbtypes.StructRef):
    """numba's type of `ControllerParams`."""

    def preprocess_fields(self, fields: Any) -> tuple[Any, ...]:
        return tuple((name, nbtypes.unliteral(typ)) for name, typ in fields)


class ControllerParams(structref.StructRefProxy):
    """A ControllerConfig by name for the kernels (`cp.k`, `cp.c`, `cp.exact`), one pointer.

    k (3, 1/s), c (6), gamma (6): K, the diagonal of C and of Gamma in (32), (36)-(39), (41)
    exact, adapt: the loop resolution ("exact") and whether (41) runs
    u_guard (m/s), command_filter_s (s), theta_max (rad): ControllerConfig's
    project_w_hat, w_hat_bound (6; N, N m): the box w_hat is projected onto (if project_w_hat)
    bound_states, state_bound (4; m, m/s, m/s, rad/s): the bounds on int u~, alpha_2,3,4
    """

    if TYPE_CHECKING:  # the fields, as numba's structref makes them (for the type checker)
        k: np.ndarray
        c: np.ndarray
        gamma: np.ndarray
        exact: bool
        adapt: bool
        u_guard: float
        command_filter_s: float
        theta_max: float
        project_w_hat: bool
        w_hat_bound: np.ndarray
        bound_states: bool
        state_bound: np.ndarray


CONTROLLER_PARAM_FIELDS = (
    "k",
    "c",
    "gamma",
    "exact",
    "adapt",
    "u_guard",
    "command_filter_s",
    "theta_max",
    "project_w_hat",
    "w_hat_bound",
    "bound_states",
    "state_bound",
)

structref.define_constructor(ControllerParams, ControllerParamsType, CONTROLLER_PARAM_FIELDS)
structref.define_boxing(ControllerParamsType, ControllerParams)


@jit
def _new_controller_params(*values: Any) -> ControllerParams:
    """ControllerParams(*values) compiled once and cached."""
    return ControllerParams(*values)


def controller_params(cfg: ControllerConfig) -> ControllerParams:
    """The kernels' view of cfg (cached on the config as cfg._params)."""

    def f64(x: object, n: int) -> np.ndarray:
        return np.zeros(n) if x is None else np.array(x, dtype=np.float64)

    g = cfg.gains
    named = dict(
        k=f64(g.k, 3),
        c=f64(g.c, 6),
        gamma=f64(g.gamma, 6),
        exact=cfg.loop == "exact",
        adapt=bool(cfg.adapt),
        u_guard=float(cfg.u_guard),
        command_filter_s=float(cfg.command_filter_s),
        theta_max=float(cfg.theta_max),
        project_w_hat=cfg.w_hat_bound is not None,
        w_hat_bound=f64(cfg.w_hat_bound, 6),
        bound_states=cfg.state_bound is not None,
        state_bound=f64(cfg.state_bound, 4),
    )
    if JIT_DISABLED:  # the kernels run as Python: any object with these names
        return SimpleNamespace(**named)  # type: ignore[return-value]  # duck-typed: the same names
    return _new_controller_params(*(named[k] for k in CONTROLLER_PARAM_FIELDS))


def default_config(veh: Vehicle, **overrides: object) -> ControllerConfig:
    """Scaled gains; w_hat projected onto |w_i| <= the largest thrust (forces) and that force
    at half the hull length (moments): the vehicle could not counteract more anyway. The
    integral and the dynamic states (39) are bounded far above their nominal range (tied to
    the vehicle's top speed), so one absurd sample cannot leave them wound up."""
    t_max = thrust(veh, veh.propeller.max_rpm, 0.0)
    bound = (t_max,) * 3 + (0.5 * t_max * veh.hull.length,) * 3
    v = top_speed(veh)
    states = (
        INT_U_BOUND_S * v,
        ALPHA_SPEED_FACTOR * v,
        ALPHA_SPEED_FACTOR * v,
        ALPHA_ROLL_RATE_BOUND,
    )
    cfg = ControllerConfig(gains=scaled_gains(veh), w_hat_bound=bound, state_bound=states)
    return replace(cfg, **overrides)  # type: ignore[arg-type]  # replace() checks the names


class ControlLaw(NamedTuple):
    """One evaluation of the control law: the commanded tau and every internal for logs/tests.

    A NamedTuple rather than a dataclass: built every control period, it must be cheap.
    """

    tau: np.ndarray  # N, N m: tau_1,5,6 of (36)-(38), tau_2,3,4 as the actuators make them
    z1: np.ndarray  # (3)
    z2: np.ndarray  # (6)
    alpha: np.ndarray  # (6)
    alpha_dot: np.ndarray  # (6)
    nu_dot: np.ndarray  # the model's nu_dot used in the loop resolution
    v2: float  # V2 = 1/2 z1^T z1 + 1/2 z2^T M z2
    v2_dot_nominal: float  # -z1^T K z1 - z2^T C z2
    d_int_u: float
    d_alpha234: np.ndarray  # (3)
    d_w_hat: np.ndarray  # (6)


#: The array fields of ControlLaw in order, with their lengths. One array crosses back from
#: compiled code in ~0.4 us, eight in ~2 us: the autopilot's kernel writes them end to end into
#: its record (pack_law) and StepResult.law cuts them apart (unpack_law).
LAW_ARRAYS = (
    ("tau", 6),
    ("z1", 3),
    ("z2", 6),
    ("alpha", 6),
    ("alpha_dot", 6),
    ("nu_dot", 6),
    ("d_alpha234", 3),
    ("d_w_hat", 6),
)
_LAW_ENDS = np.cumsum([n for _, n in LAW_ARRAYS])
_LAW_SLICES = tuple(slice(end - n, end) for (_, n), end in zip(LAW_ARRAYS, _LAW_ENDS))
LAW_SIZE = int(_LAW_ENDS[-1])
#: the floats of workspace _exact_resolution takes (the larger; _actuator_resolution's 24)
RESOLUTION_WORK = 60
# _control_law's workspace (layout.py): the law's arrays first, as pack_law lays them out
# (LAW_ARRAYS), then its intermediates and the loop resolution's workspace
_LW, LAW_WORK = layout((
    *LAW_ARRAYS,
    ("a0", 3), ("B", 9), ("s", 6), ("n", 6), ("w_b", 6), ("Minv_s", 6), ("j_z2", 6),
    ("z1_sq", 3), ("z2_sq", 6), ("m_z2", 6), ("n_work", 12), ("resolution", RESOLUTION_WORK),
))  # fmt: skip
LW_TAU, LW_Z1, LW_Z2, LW_ALPHA = _LW["tau"], _LW["z1"], _LW["z2"], _LW["alpha"]
LW_ALPHA_DOT, LW_NU_DOT = _LW["alpha_dot"], _LW["nu_dot"]
LW_D_ALPHA234, LW_D_W_HAT = _LW["d_alpha234"], _LW["d_w_hat"]
LW_A0, LW_B, LW_S, LW_N, LW_W_B = _LW["a0"], _LW["B"], _LW["s"], _LW["n"], _LW["w_b"]
LW_MINV_S, LW_J_Z2, LW_Z1_SQ, LW_Z2_SQ = _LW["Minv_s"], _LW["j_z2"], _LW["z1_sq"], _LW["z2_sq"]
LW_M_Z2, LW_N_WORK, LW_RESOLUTION = _LW["m_z2"], _LW["n_work"], _LW["resolution"]


def unpack_law(packed: np.ndarray, v2: float, v2_dot: float, d_int_u: float) -> ControlLaw:
    """The ControlLaw whose arrays pack_law packed (views of `packed`)."""
    s = _LAW_SLICES
    return ControlLaw(
        packed[s[0]],
        packed[s[1]],
        packed[s[2]],
        packed[s[3]],
        packed[s[4]],
        packed[s[5]],
        v2,
        v2_dot,
        d_int_u,
        packed[s[6]],
        packed[s[7]],
    )


# --------------------------------------------------------------------------- the law


@jit
def _solve3(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """x with a x = b for a 3x3 a, by Cramer's rule (the one small joint solve per step), as
    three floats."""
    # cofactors c_ij of a
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    c10 = a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]
    c11 = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
    c12 = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
    c20 = a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]
    c21 = a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]
    c22 = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    return (
        (b[0] * c00 + b[1] * c10 + b[2] * c20) / det,
        (b[0] * c01 + b[1] * c11 + b[2] * c21) / det,
        (b[0] * c02 + b[1] * c12 + b[2] * c22) / det,
    )


@jit
def _roll_per_thrust(prm: VehicleParams, rpm: float, u: float) -> float:
    """kappa = Q(n)/T(n) of Sec. V's map at the operating point, m: tau_4 = kappa tau_1."""
    n = max(abs(rpm), 1.0)
    t = _thrust(prm, n, u)
    if abs(t) < 1e-9:
        return prm.propeller_kq0 / (prm.propeller_kt0 * (1.0 - prm.propeller_thrust_deduction))
    return _torque(prm, n, u) / t


def roll_per_thrust(veh: Vehicle, rpm: float, u: float) -> float:
    """kappa = Q(n)/T(n) at the operating point: tau_4 = kappa tau_1 (exact when kt1 = kq1 = 0)."""
    return float(_roll_per_thrust(veh.p, float(rpm), float(u)))


#: the rows 1, 5, 6 of (36)-(38) (0-based): surge, pitch, yaw
_ROWS_156 = (0, 4, 5)


@jit
def _exact_resolution(
    prm: VehicleParams,
    n: np.ndarray,
    w_b: np.ndarray,
    Minv_s: np.ndarray,
    a0: np.ndarray,
    B: np.ndarray,
    kappa: float,
    out: tuple[np.ndarray, np.ndarray, np.ndarray],
    work: np.ndarray,
) -> None:
    """The "exact" loop resolution of _control_law (module docstring; docs/equations.md,
    4.2): (tau, nu_dot, alpha_dot) of (36)-(39) into `out` from one 3x3 solve for
    tau_1,5,6, with alpha_dot_1,5,6 = a0 + B nu1_dot (32) and M alpha_dot = tau - N +
    w_hat^b + s; work: RESOLUTION_WORK floats."""
    Minv, rows = prm.Minv, _ROWS_156
    tau, nu_dot, alpha_dot = out
    # tau = E^T tau_156 with tau_2 = tau_6/x_r, tau_3 = -tau_5/x_s, tau_4 = kappa tau_1;
    # nu_dot = q0 + P^T tau_156 with P[j] = M^-1 E[j], q0 = M^-1 (w_hat^b - N)
    E, P = work[0:18].reshape((3, 6)), work[18:36].reshape((3, 6))
    for i in range(18):
        work[i] = 0.0
    E[0, 0], E[0, 3] = 1.0, kappa
    E[1, 2], E[1, 4] = -1.0 / prm.dive_planes_x, 1.0
    E[2, 1], E[2, 5] = 1.0 / prm.rudder_x, 1.0
    for j in range(3):
        mat6_vec_into(Minv, E[j], P[j])
    w_b_n, q0 = work[36:42], work[42:48]
    for i in range(6):  # vectors element by element (numba compiles each array expression)
        w_b_n[i] = w_b[i] - n[i]
    mat6_vec_into(Minv, w_b_n, q0)
    # rows 1, 5, 6 of alpha_dot = nu_dot + M^-1 s must equal a0 + B nu1_dot
    lhs, rhs = work[48:57].reshape((3, 3)), work[57:60]
    for i in range(3):
        ri = rows[i]
        for j in range(3):
            lhs[i, j] = P[j, ri] - (B[i, 0] * P[j, 0] + B[i, 1] * P[j, 1] + B[i, 2] * P[j, 2])
        rhs[i] = a0[i] - Minv_s[ri] - q0[ri] + B[i, 0] * q0[0] + B[i, 1] * q0[1] + B[i, 2] * q0[2]
    t1, t5, t6 = _solve3(lhs, rhs)
    for i in range(6):
        tau[i] = t1 * E[0, i] + t5 * E[1, i] + t6 * E[2, i]
        nu_dot[i] = q0[i] + t1 * P[0, i] + t5 * P[1, i] + t6 * P[2, i]
        alpha_dot[i] = nu_dot[i] + Minv_s[i]


@jit
def _actuator_resolution(
    prm: VehicleParams,
    c: np.ndarray,
    z2: np.ndarray,
    s: np.ndarray,
    n: np.ndarray,
    w_b: np.ndarray,
    a0: np.ndarray,
    B: np.ndarray,
    tau_actual: np.ndarray,
    out: tuple[np.ndarray, np.ndarray, np.ndarray],
    work: np.ndarray,
) -> None:
    """The "actuator" loop resolution of _control_law (module docstring): tau_2..4 and nu_dot
    (2) from the actuators' actual wrench, then (32), (39) and (36)-(38) explicitly, into
    `out` = (tau, nu_dot, alpha_dot); work: RESOLUTION_WORK floats."""
    M, rows = prm.M, _ROWS_156
    tau, nu_dot, alpha_dot = out
    f = work[0:6]  # vectors element by element (numba compiles each array expression)
    for i in range(6):
        f[i] = tau_actual[i] + w_b[i] - n[i]
    mat6_vec_into(prm.Minv, f, nu_dot)  # (2)
    for i in range(3):
        alpha_dot[rows[i]] = a0[i] + (
            B[i, 0] * nu_dot[0] + B[i, 1] * nu_dot[1] + B[i, 2] * nu_dot[2]
        )
    # (39), rows 2-4: M[1:4, 1:4] alpha_dot[1:4] = (-n + tau + w_hat^b + c z2)[1:4]
    #                 - M[1:4, (0, 4, 5)] alpha_dot[(0, 4, 5)]
    rhs39, m234 = work[6:9], work[9:18].reshape((3, 3))
    for j in range(3):
        i = j + 1
        rhs39[j] = (
            (-n[i] + tau_actual[i] + w_b[i] + c[i] * z2[i])
            - M[i, 0] * alpha_dot[0]
            - M[i, 4] * alpha_dot[4]
            - M[i, 5] * alpha_dot[5]
        )
    for i in range(3):  # M[1:4, 1:4]
        for j in range(3):
            m234[i, j] = M[1 + i, 1 + j]
    alpha_dot[1], alpha_dot[2], alpha_dot[3] = _solve3(m234, rhs39)
    M_alpha_dot = work[18:24]
    mat6_vec_into(M, alpha_dot, M_alpha_dot)
    # (36)-(38): tau_i = n_i + e_i^T M alpha_dot - s_i - w_hat^b_i, i in 1, 5, 6
    copy_into(tau, tau_actual)
    for i in rows:
        tau[i] = n[i] + M_alpha_dot[i] - s[i] - w_b[i]


@jit
def _update_law(
    cp: ControllerParams, eta: np.ndarray, z2: np.ndarray, d_w_hat: np.ndarray, work: np.ndarray
) -> None:
    """(41) into d_w_hat: d/dt w_hat = Gamma J^-T(eta) z2 (zeros when cp.adapt is off);
    work: 6 floats."""
    for i in range(6):
        d_w_hat[i] = 0.0
    if cp.adapt:
        j_inverse_transpose_apply_into(eta, z2, work)
        for i in range(6):
            d_w_hat[i] = cp.gamma[i] * work[i]


@jit
def _control_law(
    prm: VehicleParams,
    cp: ControllerParams,
    int_u: float,
    alpha234: np.ndarray,
    w_hat: np.ndarray,
    eta: np.ndarray,
    nu: np.ndarray,
    los: LosAngles,
    u_d: float,
    kappa: float,
    tau_actual: np.ndarray,
    work: np.ndarray,
) -> ControlLaw:
    """Kernel of control_law: (17), (31)-(32), (36)-(39) and (41) at one state. work:
    LAW_WORK floats, which the law's arrays are views of (its first LAW_SIZE, as pack_law
    lays them out) and its intermediates use: the autopilot's kernel passes one workspace
    for every period and packs each period's law before the next."""
    M, Minv, k, c = prm.M, prm.Minv, cp.k, cp.c
    # the law's arrays, then the intermediates (LW_*)
    tau, z1, z2 = work[LW_TAU : LW_TAU + 6], work[LW_Z1 : LW_Z1 + 3], work[LW_Z2 : LW_Z2 + 6]
    alpha, alpha_dot = work[LW_ALPHA : LW_ALPHA + 6], work[LW_ALPHA_DOT : LW_ALPHA_DOT + 6]
    nu_dot, d_w_hat = work[LW_NU_DOT : LW_NU_DOT + 6], work[LW_D_W_HAT : LW_D_W_HAT + 6]
    d_alpha234 = work[LW_D_ALPHA234 : LW_D_ALPHA234 + 3]
    a0, B = work[LW_A0 : LW_A0 + 3], work[LW_B : LW_B + 9].reshape((3, 3))
    s, n, w_b = work[LW_S : LW_S + 6], work[LW_N : LW_N + 6], work[LW_W_B : LW_W_B + 6]
    Minv_s, j_z2 = work[LW_MINV_S : LW_MINV_S + 6], work[LW_J_Z2 : LW_J_Z2 + 6]
    z1_sq, z2_sq = work[LW_Z1_SQ : LW_Z1_SQ + 3], work[LW_Z2_SQ : LW_Z2_SQ + 6]
    m_z2, n_work = work[LW_M_Z2 : LW_M_Z2 + 6], work[LW_N_WORK : LW_N_WORK + 12]
    resolution_work = work[LW_RESOLUTION:LAW_WORK]
    phi, theta, psi = eta[3], eta[4], eta[5]
    u, p, q, r = nu[0], nu[3], nu[4], nu[5]
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)

    # z1 = (int u~, theta~, psi~) (17) and its derivative from the Euler rates (8)-(10) of nu
    z1[0], z1[1], z1[2] = int_u, theta - los.theta_d, psi - los.psi_d
    phi_dot = p + sf * st / ct * q + cf * st / ct * r
    theta_dot = cf * q - sf * r
    psi_dot = (sf * q + cf * r) / ct
    z1_dot = (u - u_d, theta_dot - los.theta_d_dot, psi_dot - los.psi_d_dot)

    # (32): alpha_1,5,6 = A(phi, theta) b, b = (u_d, theta_d_dot, psi_d_dot) - K z1
    b0, b1, b2 = u_d - k[0] * z1[0], los.theta_d_dot - k[1] * z1[1], los.psi_d_dot - k[2] * z1[2]
    a22, a23, a32, a33 = cf, ct * sf, -sf, ct * cf
    alpha[0] = b0
    alpha[1], alpha[2], alpha[3] = alpha234[0], alpha234[1], alpha234[2]  # states of (39)
    alpha[4] = a22 * b1 + a23 * b2
    alpha[5] = a32 * b1 + a33 * b2
    # vectors element by element below (numba compiles each array expression, ~0.1 s apiece)
    for i in range(6):
        z2[i] = nu[i] - alpha[i]  # (31)

    # d/dt alpha_1,5,6 = A_dot b + A b_dot = a0 + B nu1_dot (theta_d_ddot, psi_d_ddot: guidance)
    da22, da23 = -sf * phi_dot, -st * theta_dot * sf + ct * cf * phi_dot
    da32, da33 = -cf * phi_dot, -st * theta_dot * cf - ct * sf * phi_dot
    bd0 = -k[0] * z1_dot[0]  # u_d is piecewise constant
    bd1, bd2 = los.theta_dd0 - k[1] * z1_dot[1], los.psi_dd0 - k[2] * z1_dot[2]
    a0[0] = bd0
    a0[1] = da22 * b1 + da23 * b2 + a22 * bd1 + a23 * bd2
    a0[2] = da32 * b1 + da33 * b2 + a32 * bd1 + a33 * bd2
    for j in range(3):
        B[0, j] = 0.0
        B[1, j] = a22 * los.g_theta[j] + a23 * los.g_psi[j]
        B[2, j] = a32 * los.g_theta[j] + a33 * los.g_psi[j]

    # s = C z2 + F^T z1: with it, (36)-(39) all read M alpha_dot = tau - N + w_hat^b + s
    for i in range(6):
        s[i] = c[i] * z2[i]
    s[0] += z1[0]
    s[4] += cf * z1[1] + sf / ct * z1[2]
    s[5] += -sf * z1[1] + cf / ct * z1[2]
    _n_vector_into(prm, eta, nu, n, n_work)  # N(eta, nu) of (34)
    j_inverse_apply_into(eta, w_hat, w_b)  # w_hat^b = J^-1(eta) w_hat, (41)
    mat6_vec_into(Minv, s, Minv_s)

    out = (tau, nu_dot, alpha_dot)
    if cp.exact:  # docs/equations.md, 4.2
        _exact_resolution(prm, n, w_b, Minv_s, a0, B, kappa, out, resolution_work)
    else:
        _actuator_resolution(prm, c, z2, s, n, w_b, a0, B, tau_actual, out, resolution_work)

    _update_law(cp, eta, z2, d_w_hat, j_z2)
    for i in range(3):  # z1 * z1, z2 * z2
        z1_sq[i] = z1[i] * z1[i]
    for i in range(6):
        z2_sq[i] = z2[i] * z2[i]
    mat6_vec_into(M, z2, m_z2)
    for i in range(3):  # (39)
        d_alpha234[i] = alpha_dot[1 + i]
    return ControlLaw(
        tau,
        z1,
        z2,
        alpha,
        alpha_dot,
        nu_dot,
        0.5 * (z1 @ z1) + 0.5 * (z2 @ m_z2),  # V2 of (34)
        float(-(k @ z1_sq) - (c @ z2_sq)),  # V2_dot nominal, (40): -z1^T K z1 - z2^T C z2
        z1_dot[0],  # d/dt int u~ = u - u_d
        d_alpha234,
        d_w_hat,
    )


@jit
def pack_law(law: ControlLaw, packed: np.ndarray) -> None:
    """The array fields of law end to end into packed (LAW_SIZE), in the order of LAW_ARRAYS."""
    k = 0
    for a in (
        law.tau,
        law.z1,
        law.z2,
        law.alpha,
        law.alpha_dot,
        law.nu_dot,
        law.d_alpha234,
        law.d_w_hat,
    ):
        for x in a:
            packed[k] = x
            k += 1


_ZERO6 = np.zeros(6)


def control_law(
    veh: Vehicle,
    cfg: ControllerConfig,
    cs: ControllerState,
    eta: Sequence[float],
    nu: Sequence[float],
    los: LosAngles,
    u_d: float,
    kappa: float = 0.0,
    tau_actual: Sequence[float] | None = None,
) -> ControlLaw:
    """Evaluate (32), (36)-(39) and (41) at one state. Pure; the caller integrates d_*.

    kappa: propeller roll torque per thrust (exact loop); tau_actual: the actuators' actual
    wrench (loop = "actuator").
    """
    exact = cfg.loop == "exact"
    if not exact and tau_actual is None:
        raise ValueError('loop "actuator" needs tau_actual')
    e, theta_d, psi_d, theta_d_dot, psi_d_dot, theta_dd0, psi_dd0 = (float(x) for x in los[:7])
    g_theta, g_psi = los.g_theta, los.g_psi
    los_f = LosAngles(
        e,
        theta_d,
        psi_d,
        theta_d_dot,
        psi_d_dot,
        theta_dd0,
        psi_dd0,
        (float(g_theta[0]), float(g_theta[1]), float(g_theta[2])),
        (float(g_psi[0]), float(g_psi[1]), float(g_psi[2])),
    )
    return _control_law(
        veh.p,
        cfg._params,
        float(cs.int_u),
        np.asarray(cs.alpha234, dtype=np.float64),
        np.asarray(cs.w_hat, dtype=np.float64),
        np.asarray(eta, dtype=np.float64),
        np.asarray(nu, dtype=np.float64),
        los_f,
        float(u_d),
        float(kappa),
        _ZERO6 if tau_actual is None else np.asarray(tau_actual, dtype=np.float64),
        np.empty(LAW_WORK),  # its own: the law's arrays are views of it
    )
