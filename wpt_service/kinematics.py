"""Kinematics of the paper's model, eq. (1) and (5)-(10).

Conventions (NOTES.md): NED inertial frame, FRD body frame, zyx Euler angles,
eta = (x, y, z, phi, theta, psi), nu = (u, v, w, p, q, r).

Everything here is pure and works on plain floats: the plant calls these
functions four times per RK4 step, and scalar code is several times faster
than small numpy arrays (FACTS.md: ~30 us vs ~180 us per model derivative).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]


def rotation(phi: float, theta: float, psi: float) -> Mat3:
    """R(Theta): body -> NED rotation, the corrected (5)-(7) of NOTES.md."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return (
        (cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st),
        (sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf),
        (-st, ct * sf, ct * cf),
    )


def euler_rate_matrix(phi: float, theta: float) -> Mat3:
    """T(Theta): body rates -> Euler-angle rates, eq. (8)-(10) (8 as corrected in NOTES.md).

    Singular at |theta| = 90 deg; guidance keeps theta_d well inside that.
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, tt = math.cos(theta), math.tan(theta)
    return (
        (1.0, sf * tt, cf * tt),
        (0.0, cf, -sf),
        (0.0, sf / ct, cf / ct),
    )


def euler_rate_matrix_inverse(phi: float, theta: float) -> Mat3:
    """T(Theta)^-1: Euler-angle rates -> body rates (inverse of (8)-(10))."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return (
        (1.0, 0.0, -st),
        (0.0, cf, ct * sf),
        (0.0, -sf, ct * cf),
    )


def mat_vec(a: Mat3, x: Sequence[float]) -> Vec3:
    """a @ x for a 3x3 tuple matrix."""
    return (
        a[0][0] * x[0] + a[0][1] * x[1] + a[0][2] * x[2],
        a[1][0] * x[0] + a[1][1] * x[1] + a[1][2] * x[2],
        a[2][0] * x[0] + a[2][1] * x[1] + a[2][2] * x[2],
    )


def mat_t_vec(a: Mat3, x: Sequence[float]) -> Vec3:
    """a.T @ x for a 3x3 tuple matrix."""
    return (
        a[0][0] * x[0] + a[1][0] * x[1] + a[2][0] * x[2],
        a[0][1] * x[0] + a[1][1] * x[1] + a[2][1] * x[2],
        a[0][2] * x[0] + a[1][2] * x[1] + a[2][2] * x[2],
    )


def eta_dot(eta: Sequence[float], nu: Sequence[float]) -> tuple[float, ...]:
    """Eq. (1): eta_dot = J(eta) nu with J = blockdiag(R(Theta), T(Theta))."""
    phi, theta, psi = eta[3], eta[4], eta[5]
    p_dot = mat_vec(rotation(phi, theta, psi), nu[0:3])
    th_dot = mat_vec(euler_rate_matrix(phi, theta), nu[3:6])
    return p_dot + th_dot


def j_inverse_apply(eta: Sequence[float], w: Sequence[float]) -> tuple[float, ...]:
    """J^-1(eta) w, the body-frame image of an inertial generalized force, eq. (2)."""
    phi, theta, psi = eta[3], eta[4], eta[5]
    f = mat_t_vec(rotation(phi, theta, psi), w[0:3])
    m = mat_vec(euler_rate_matrix_inverse(phi, theta), w[3:6])
    return f + m


def j_inverse_transpose_apply(eta: Sequence[float], z: Sequence[float]) -> tuple[float, ...]:
    """J^-T(eta) z, used by the update law (41): d/dt w_hat = Gamma J^-T z2."""
    phi, theta, psi = eta[3], eta[4], eta[5]
    f = mat_vec(rotation(phi, theta, psi), z[0:3])  # (R^T)^T = R
    m = mat_t_vec(euler_rate_matrix_inverse(phi, theta), z[3:6])
    return f + m


def j_apply(eta: Sequence[float], x: Sequence[float]) -> tuple[float, ...]:
    """J(eta) x: maps a body-frame generalized vector to the inertial frame, eq. (1)."""
    return eta_dot(eta, x)


def wrap_pi(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def quaternion_from_euler(
    phi: float, theta: float, psi: float
) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of the zyx Euler angles (MAVLink's convention)."""
    cf, sf = math.cos(phi / 2), math.sin(phi / 2)
    ct, st = math.cos(theta / 2), math.sin(theta / 2)
    cp, sp = math.cos(psi / 2), math.sin(psi / 2)
    return (
        cf * ct * cp + sf * st * sp,
        sf * ct * cp - cf * st * sp,
        cf * st * cp + sf * ct * sp,
        cf * ct * sp - sf * st * cp,
    )


def euler_from_quaternion(q: Sequence[float]) -> Vec3:
    """zyx Euler angles (phi, theta, psi) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    s = max(-1.0, min(1.0, 2 * (w * y - z * x)))
    theta = math.asin(s)
    psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return (phi, theta, psi)
