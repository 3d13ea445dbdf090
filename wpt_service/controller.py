"""The adaptive backstepping way-point controller of Borhaug & Pettersen, Section IV.

Pure: no clock, no I/O; small frozen dataclasses carry the state between steps.

    z1 = (int u~, theta~, psi~)                                  (17), Sec. IV
    z2 = nu - alpha                                              (31)
    alpha_1,5,6 = A(phi, theta) [(u_d, theta_d_dot, psi_d_dot) - K z1]   (32)
    tau_1,5,6 from (36)-(38); alpha_2,3,4 dynamic states from (39)
    d/dt w_hat = Gamma J^-T(eta) z2, w_hat^b = J^-1(eta) w_hat   (41)

In the nominal case this gives (40): z1_dot = -K z1 + F(eta) z2, M z2_dot = -F^T z1 - C z2,
and V2 = 1/2 z1^T z1 + 1/2 z2^T M z2 has V2_dot = -z1^T K z1 - z2^T C z2.

The two algebraic loops (NOTES.md): alpha_dot_1,5,6 contain theta_d_ddot and psi_d_ddot and so
nu_dot, which depends on tau; and (39) needs tau_2..4, which the same propeller and fins make
from tau_1,5,6. Two resolutions:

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

from wpt_service.guidance import (
    DEFAULT_THETA_MAX_RAD,
    LosAngles,
)
from wpt_service.kinematics import j_inverse_apply, j_inverse_transpose_apply
from wpt_service.model import (
    Vehicle,
    mat6_vec,
    n_vector,
    propeller_torque,
    thrust,
)

Vec6 = tuple[float, float, float, float, float, float]
LOOP_RESOLUTIONS = ("exact", "actuator")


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
DEFAULT_GAMMA_RATIO = 0.04  # Gamma_i = 0.04 m_ii (NOTES.md)


def scaled_gains(
    veh: Vehicle,
    k: float = DEFAULT_K,
    lam: float = DEFAULT_LAMBDA,
    gamma_ratio: float = DEFAULT_GAMMA_RATIO,
) -> Gains:
    """The default gains, derived from the mass matrix (NOTES.md, "Gains do not transfer").

    Each channel of (40) is z1_dot = -k z1 + z2, m z2_dot = -z1 - c z2, with characteristic
    polynomial s^2 + (k + c/m) s + (k c + 1)/m. With c = lambda m it is close to
    (s + k)(s + lambda) for a heavy vehicle: both poles stay where they are put, whatever the
    vehicle's mass. Gamma_i = gamma_ratio m_ii keeps the adaptation rate scale-free too.
    """
    m = veh.m
    diag = tuple(m[7 * i] for i in range(6))
    return Gains(
        k=(k, k, k),
        c=tuple(lam * d for d in diag),  # type: ignore[arg-type]
        gamma=tuple(gamma_ratio * d for d in diag),  # type: ignore[arg-type]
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
    theta_max: float = DEFAULT_THETA_MAX_RAD
    # box for the projection of w_hat (N, N m); None: no bound
    w_hat_bound: Vec6 | None = None

    def __post_init__(self) -> None:
        if self.loop not in LOOP_RESOLUTIONS:
            raise ValueError(f"loop must be one of {LOOP_RESOLUTIONS}, not {self.loop!r}")


def default_config(veh: Vehicle, **overrides: object) -> ControllerConfig:
    """Scaled gains; w_hat projected onto |w_i| <= the largest thrust (forces) and that force
    at half the hull length (moments): the vehicle could not counteract more anyway."""
    t_max = thrust(veh.propeller, veh.propeller.max_rpm, 0.0)
    bound = (t_max,) * 3 + (0.5 * t_max * veh.length,) * 3
    cfg = ControllerConfig(gains=scaled_gains(veh), w_hat_bound=bound)  # type: ignore[arg-type]
    return replace(cfg, **overrides)  # type: ignore[arg-type]


@dataclass(frozen=True)
class ControlLaw:
    """One evaluation of the control law: the commanded tau and every internal for logs/tests."""

    tau: Vec6  # N, N m: tau_1,5,6 from (36)-(38), tau_2,3,4 as the actuators will make them
    z1: tuple[float, float, float]
    z2: Vec6
    alpha: Vec6
    alpha_dot: Vec6
    nu_dot: Vec6  # the model's nu_dot used in the loop resolution
    v2: float  # V2 = 1/2 z1^T z1 + 1/2 z2^T M z2
    v2_dot_nominal: float  # -z1^T K z1 - z2^T C z2
    d_int_u: float
    d_alpha234: tuple[float, float, float]
    d_w_hat: Vec6


# --------------------------------------------------------------------------- the law


def _solve3(a: Sequence[Sequence[float]], b: Sequence[float]) -> tuple[float, float, float]:
    """Cramer's rule for a 3x3 system (a small, well-conditioned solve per step)."""
    (a11, a12, a13), (a21, a22, a23), (a31, a32, a33) = a
    c11 = a22 * a33 - a23 * a32
    c12 = a23 * a31 - a21 * a33
    c13 = a21 * a32 - a22 * a31
    det = a11 * c11 + a12 * c12 + a13 * c13
    b1, b2, b3 = b
    x1 = (b1 * c11 + b2 * (a13 * a32 - a12 * a33) + b3 * (a12 * a23 - a13 * a22)) / det
    x2 = (b1 * c12 + b2 * (a11 * a33 - a13 * a31) + b3 * (a13 * a21 - a11 * a23)) / det
    x3 = (b1 * c13 + b2 * (a12 * a31 - a11 * a32) + b3 * (a11 * a22 - a12 * a21)) / det
    return (x1, x2, x3)


def roll_per_thrust(veh: Vehicle, rpm: float, u: float) -> float:
    """kappa = Q(n)/T(n) at the operating point: tau_4 = kappa tau_1 (exact when kt1 = kq1 = 0)."""
    prop = veh.propeller
    n = max(abs(rpm), 1.0)
    t = thrust(prop, n, u)
    if abs(t) < 1e-9:
        return prop.kq0 / (prop.kt0 * (1.0 - prop.thrust_deduction))
    return propeller_torque(prop, n, u) / t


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
    g = cfg.gains
    m, minv = veh.m, veh.m_inv
    phi, theta = eta[3], eta[4]
    u, v, w, p, q, r = nu
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    k1, k2, k3 = g.k

    # z1 and its derivative (the Euler rates (8)-(10) of the measured nu)
    z1 = (cs.int_u, theta - los.theta_d, eta[5] - los.psi_d)
    phi_dot = p + sf * st / ct * q + cf * st / ct * r
    theta_dot = cf * q - sf * r
    psi_dot = (sf * q + cf * r) / ct
    z1_dot = (u - u_d, theta_dot - los.theta_d_dot, psi_dot - los.psi_d_dot)

    # (32): alpha_1,5,6 = A [b], b = (u_d, theta_d_dot, psi_d_dot) - K z1
    b = (u_d - k1 * z1[0], los.theta_d_dot - k2 * z1[1], los.psi_d_dot - k3 * z1[2])
    a22, a23, a32, a33 = cf, ct * sf, -sf, ct * cf
    alpha1 = b[0]
    alpha5 = a22 * b[1] + a23 * b[2]
    alpha6 = a32 * b[1] + a33 * b[2]
    a2, a3, a4 = cs.alpha234
    alpha = (alpha1, a2, a3, a4, alpha5, alpha6)
    z2 = tuple(nu[i] - alpha[i] for i in range(6))

    # d/dt alpha_1,5,6 = A_dot b + A b_dot, b_dot affine in nu1_dot via theta_d_ddot, psi_d_ddot
    da22, da23 = -sf * phi_dot, -st * theta_dot * sf + ct * cf * phi_dot
    da32, da33 = -cf * phi_dot, -st * theta_dot * cf - ct * sf * phi_dot
    bd = (0.0 - k1 * z1_dot[0], los.theta_dd0 - k2 * z1_dot[1], los.psi_dd0 - k3 * z1_dot[2])
    a0 = (
        bd[0],
        da22 * b[1] + da23 * b[2] + a22 * bd[1] + a23 * bd[2],
        da32 * b[1] + da33 * b[2] + a32 * bd[1] + a33 * bd[2],
    )
    gt, gp = los.g_theta, los.g_psi
    bmat = (
        (0.0, 0.0, 0.0),
        tuple(a22 * gt[j] + a23 * gp[j] for j in range(3)),
        tuple(a32 * gt[j] + a33 * gp[j] for j in range(3)),
    )

    # s = C z2 + F^T z1: with it, (36)-(39) read M alpha_dot = tau - N + w_hat^b + s
    c = g.c
    s = [c[i] * z2[i] for i in range(6)]
    s[0] += z1[0]
    s[4] += cf * z1[1] + sf / ct * z1[2]
    s[5] += -sf * z1[1] + cf / ct * z1[2]
    n = n_vector(veh, eta, nu)
    wb = j_inverse_apply(eta, cs.w_hat)
    minv_s = mat6_vec(minv, s)

    if cfg.loop == "exact":
        # tau = E tau156: columns tau_1 -> (1,0,0,kappa,0,0), tau_5 -> (0,0,-1/x_s,0,1,0),
        # tau_6 -> (0,1/x_r,0,0,0,1). nu_dot = P tau156 + q0, P = M^-1 E, q0 = M^-1 (wb - N).
        xs, xr = veh.dive_planes.x, veh.rudder.x
        cols = (
            (1.0, 0.0, 0.0, kappa, 0.0, 0.0),
            (0.0, 0.0, -1.0 / xs, 0.0, 1.0, 0.0),
            (0.0, 1.0 / xr, 0.0, 0.0, 0.0, 1.0),
        )
        pcols = [mat6_vec(minv, col) for col in cols]
        q0 = mat6_vec(minv, [wb[i] - n[i] for i in range(6)])
        # rows 1,5,6 of alpha_dot = nu_dot + M^-1 s must equal a0 + B nu_dot_1,2,3
        rows = (0, 4, 5)
        lhs = [
            [pcols[j][rows[i]] - sum(bmat[i][k] * pcols[j][k] for k in range(3)) for j in range(3)]
            for i in range(3)
        ]
        rhs = [
            a0[i] - minv_s[rows[i]] - q0[rows[i]] + sum(bmat[i][k] * q0[k] for k in range(3))
            for i in range(3)
        ]
        t1, t5, t6 = _solve3(lhs, rhs)
        tau = tuple(cols[0][i] * t1 + cols[1][i] * t5 + cols[2][i] * t6 for i in range(6))
        nu_dot = tuple(
            q0[i] + pcols[0][i] * t1 + pcols[1][i] * t5 + pcols[2][i] * t6 for i in range(6)
        )
        alpha_dot = tuple(nu_dot[i] + minv_s[i] for i in range(6))
    else:
        if tau_actual is None:
            raise ValueError('loop "actuator" needs tau_actual')
        nu_dot = mat6_vec(minv, [tau_actual[i] + wb[i] - n[i] for i in range(6)])
        ad156 = [a0[i] + sum(bmat[i][k] * nu_dot[k] for k in range(3)) for i in range(3)]
        # (39): M_{234,234} alpha_dot_234 = -n + tau + w_hat^b + c z2 - M_{234,156} alpha_dot_156
        idx, oth = (1, 2, 3), (0, 4, 5)
        m234 = [[m[6 * i + j] for j in idx] for i in idx]
        rhs39 = [
            -n[i]
            + tau_actual[i]
            + wb[i]
            + c[i] * z2[i]
            - sum(m[6 * i + oth[k]] * ad156[k] for k in range(3))
            for i in idx
        ]
        ad234 = _solve3(m234, rhs39)
        alpha_dot = (ad156[0], ad234[0], ad234[1], ad234[2], ad156[1], ad156[2])
        m_ad = mat6_vec(m, alpha_dot)
        # (36)-(38): tau_i = n_i + e_i^T M alpha_dot - s_i - w_hat^b_i for i in 1, 5, 6
        tau_l = list(tau_actual)
        for i in oth:
            tau_l[i] = n[i] + m_ad[i] - s[i] - wb[i]
        tau = tuple(tau_l)

    # (41): d/dt w_hat = Gamma J^-T z2
    jt = j_inverse_transpose_apply(eta, z2)
    d_w_hat = tuple(g.gamma[i] * jt[i] for i in range(6)) if cfg.adapt else (0.0,) * 6
    mz2 = mat6_vec(m, z2)
    v2 = 0.5 * (z1[0] ** 2 + z1[1] ** 2 + z1[2] ** 2) + 0.5 * sum(z2[i] * mz2[i] for i in range(6))
    v2_dot = -(k1 * z1[0] ** 2 + k2 * z1[1] ** 2 + k3 * z1[2] ** 2) - sum(
        c[i] * z2[i] ** 2 for i in range(6)
    )
    return ControlLaw(
        tau=tau,  # type: ignore[arg-type]
        z1=z1,
        z2=z2,  # type: ignore[arg-type]
        alpha=alpha,
        alpha_dot=alpha_dot,  # type: ignore[arg-type]
        nu_dot=nu_dot,  # type: ignore[arg-type]
        v2=v2,
        v2_dot_nominal=v2_dot,
        d_int_u=z1_dot[0],
        d_alpha234=(alpha_dot[1], alpha_dot[2], alpha_dot[3]),
        d_w_hat=d_w_hat,  # type: ignore[arg-type]
    )
