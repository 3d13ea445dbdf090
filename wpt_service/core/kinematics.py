"""Kinematics of the paper's model, eq. (1) and (5)-(10).

Conventions (docs/paper.md): NED inertial frame, FRD body frame, zyx Euler angles,
eta = (x, y, z, phi, theta, psi), nu = (u, v, w, p, q, r).

Pure functions, compiled with numba (`jit` below) because the plant and the controller call
them several times per step; with NUMBA_DISABLE_JIT=1 the same code runs as plain Python.
Vectors are float64 numpy arrays; scalars are floats.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, TypeVar, cast

import numba
import numpy as np

F = TypeVar("F", bound=Callable[..., Any])

#: NUMBA_DISABLE_JIT=1: the kernels run as plain Python (numba.config sets its attributes
#: from the environment at import, which its type information does not show)
JIT_DISABLED: bool = bool(numba.config.DISABLE_JIT)  # type: ignore[attr-defined]


def jit(fn: F) -> F:
    """numba's nopython compilation, cached on disk next to the module. Typed as the function
    it compiles: a dispatcher is called as the function is."""
    options: dict[str, Any] = {"cache": True, "fastmath": False, "no_cfunc_wrapper": True}
    return cast(F, numba.njit(**options)(fn))


def compiled_entry(kernel: F, *example: Any) -> F:
    """The compiled code of `kernel` for the argument types of `example` (compiled, or loaded
    from the cache, if need be), to be called without numba's dispatch: the dispatcher types
    every argument of every call to pick the compiled code (~0.6 us a call for the autopilot's
    and the plant's kernels, measured; most of it for the parameter structref). For callers
    that pass arguments of exactly these types on every call (arrays they build themselves):
    the entry converts each argument to its type without checking it. Under
    NUMBA_DISABLE_JIT=1 the function itself."""
    if JIT_DISABLED:
        return kernel
    dispatcher = cast(Any, kernel)
    return cast(F, dispatcher.compile(tuple(numba.typeof(a) for a in example)))


@jit
def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """R(Theta): body -> NED, (5)-(7) as the standard zyx rotation (docs/paper.md)."""
    rows = rotation_rows(phi, theta, psi)
    r = np.empty((3, 3))
    for i in range(3):
        r[i, 0], r[i, 1], r[i, 2] = rows[i][0], rows[i][1], rows[i][2]
    return r


Rows3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


@jit
def rotation_rows(phi: float, theta: float, psi: float) -> Rows3:
    """R(Theta) of (5)-(7) as three rows of floats (no array: the kernels' eq. (1) and J^-1
    use it; each small array is a heap allocation, ~30 ns, measured)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return (
        (cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st),
        (sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf),
        (-st, ct * sf, ct * cf),
    )


def euler_rate_matrix(phi: float, theta: float) -> np.ndarray:
    """T(Theta): body rates -> Euler-angle rates, eq. (8)-(10) ((8) as read in docs/paper.md).

    Singular at |theta| = 90 deg; guidance keeps theta_d well inside that. Plain Python: the
    kernels apply (8)-(10) row by row (eta_dot, the control law), not as a matrix.
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, tt = math.cos(theta), math.tan(theta)
    t = np.empty((3, 3))
    t[0, 0], t[0, 1], t[0, 2] = 1.0, sf * tt, cf * tt
    t[1, 0], t[1, 1], t[1, 2] = 0.0, cf, -sf
    t[2, 0], t[2, 1], t[2, 2] = 0.0, sf / ct, cf / ct
    return t


def euler_rate_matrix_inverse(phi: float, theta: float) -> np.ndarray:
    """T(Theta)^-1: Euler-angle rates -> body rates (the inverse of (8)-(10)); plain Python,
    as euler_rate_matrix (j_inverse_apply applies it row by row)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    t = np.empty((3, 3))
    t[0, 0], t[0, 1], t[0, 2] = 1.0, 0.0, -st
    t[1, 0], t[1, 1], t[1, 2] = 0.0, cf, ct * sf
    t[2, 0], t[2, 1], t[2, 2] = 0.0, -sf, ct * cf
    return t


@jit
def mat3_apply(
    a: np.ndarray, x0: float, x1: float, x2: float, transpose: bool
) -> tuple[float, float, float]:
    """a @ (x0, x1, x2) (or a.T @ it) for a 3x3 matrix, as three floats, without an array
    (each small array is a heap allocation, ~30 ns, measured)."""
    if transpose:
        return (
            a[0, 0] * x0 + a[1, 0] * x1 + a[2, 0] * x2,
            a[0, 1] * x0 + a[1, 1] * x1 + a[2, 1] * x2,
            a[0, 2] * x0 + a[1, 2] * x1 + a[2, 2] * x2,
        )
    return (
        a[0, 0] * x0 + a[0, 1] * x1 + a[0, 2] * x2,
        a[1, 0] * x0 + a[1, 1] * x1 + a[1, 2] * x2,
        a[2, 0] * x0 + a[2, 1] * x1 + a[2, 2] * x2,
    )


if JIT_DISABLED:  # plain Python: numpy's product, not a Python double loop

    def mat6_vec_into(a: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
        """out[:] = a @ x for a 6x6 matrix and 6-vectors."""
        out[:] = a @ x

    def mat6_row_vec(a: np.ndarray, i: int, x: np.ndarray) -> float:
        """(a @ x)[i] for a 6x6 matrix and a 6-vector."""
        return float(a[i] @ x)

else:

    @jit
    def mat6_vec_into(a: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
        """out[:] = a @ x for a 6x6 matrix and 6-vectors, written out: numba's `@` calls BLAS,
        ~0.2 us a product against 0.05 us here (measured; the plant makes 16 per RK4 step).
        out must not be x."""
        for i in range(6):
            s = 0.0
            for j in range(6):
                s += a[i, j] * x[j]
            out[i] = s

    @jit
    def mat6_row_vec(a: np.ndarray, i: int, x: np.ndarray) -> float:
        """(a @ x)[i] as mat6_vec_into sums it, in the same order, without the array (each small
        array is a heap allocation, ~30 ns, measured)."""
        s = 0.0
        for j in range(6):
            s += a[i, j] * x[j]
        return s


def eta_dot(eta: Sequence[float] | np.ndarray, nu: Sequence[float] | np.ndarray) -> np.ndarray:
    """Eq. (1): eta_dot = J(eta) nu (eta_dot_into, in a new array; for Python callers)."""
    out = np.empty(6)
    eta_dot_into(np.asarray(eta, dtype=np.float64), np.asarray(nu, dtype=np.float64), out)
    return out


@jit
def eta_dot_into(eta: np.ndarray, nu: np.ndarray, out: np.ndarray) -> None:
    """Eq. (1) into out (6): eta_dot = J(eta) nu with J = blockdiag(R(Theta), T(Theta)):
    p_dot = R nu_1, (5)-(7), and the Euler-angle rates (8)-(10) as the paper writes them
    (one by one). The plant's RK4 writes into its own workspace: each small array is a heap
    allocation, ~30 ns."""
    R = rotation_rows(eta[3], eta[4], eta[5])
    cf, sf = math.cos(eta[3]), math.sin(eta[3])
    ct, tt = math.cos(eta[4]), math.tan(eta[4])
    p, q, r = nu[3], nu[4], nu[5]
    for i in range(3):
        out[i] = R[i][0] * nu[0] + R[i][1] * nu[1] + R[i][2] * nu[2]
    out[3] = p + sf * tt * q + cf * tt * r  # (8)
    out[4] = cf * q - sf * r  # (9)
    out[5] = sf / ct * q + cf / ct * r  # (10)


def j_inverse_apply(
    eta: Sequence[float] | np.ndarray, w: Sequence[float] | np.ndarray
) -> np.ndarray:
    """J^-1(eta) w, eq. (2) (j_inverse_apply_into, in a new array; for Python callers)."""
    out = np.empty(6)
    j_inverse_apply_into(np.asarray(eta, dtype=np.float64), np.asarray(w, dtype=np.float64), out)
    return out


@jit
def j_inverse_apply_into(eta: np.ndarray, w: np.ndarray, out: np.ndarray) -> None:
    """J^-1(eta) w into out (6): the body-frame image of an inertial generalized force,
    eq. (2): (R^T w_1, T^-1 w_2) with T^-1 = euler_rate_matrix_inverse. out must not be w."""
    R = rotation_rows(eta[3], eta[4], eta[5])
    cf, sf = math.cos(eta[3]), math.sin(eta[3])
    ct, st = math.cos(eta[4]), math.sin(eta[4])
    for i in range(3):
        out[i] = R[0][i] * w[0] + R[1][i] * w[1] + R[2][i] * w[2]
    out[3] = w[3] - st * w[5]
    out[4] = cf * w[4] + ct * sf * w[5]
    out[5] = -sf * w[4] + ct * cf * w[5]


@jit
def j_inverse_transpose_apply_into(eta: np.ndarray, z: np.ndarray, out: np.ndarray) -> None:
    """J^-T(eta) z = (R z_1, T^-T z_2) into out, used by the update law (41):
    d/dt w_hat = Gamma J^-T z2. out must not be z."""
    R = rotation_rows(eta[3], eta[4], eta[5])
    cf, sf = math.cos(eta[3]), math.sin(eta[3])
    ct, st = math.cos(eta[4]), math.sin(eta[4])
    for i in range(3):
        out[i] = R[i][0] * z[0] + R[i][1] * z[1] + R[i][2] * z[2]  # (R^T)^T = R
    out[3] = z[3]
    out[4] = cf * z[4] - sf * z[5]
    out[5] = -st * z[3] + ct * sf * z[4] + ct * cf * z[5]


@jit
def copy_into(dst: np.ndarray, src: np.ndarray) -> None:
    """dst[:] = src[: len(dst)], element by element (a slice assignment compiles numba's shape
    checks and their error messages, ~1 s of LLVM; views, not offsets, as the arguments:
    numba compiles a kernel again for every constant int it is passed)."""
    for i in range(len(dst)):
        dst[i] = src[i]


@jit
def clip(x: float, lim: float) -> float:
    """x clipped to [-lim, lim] (Python's max/min: a NaN x gives lim)."""
    return max(-lim, min(lim, x))


@jit
def unwrap_near(angle: float, reference: float) -> float:
    """angle + 2 pi k closest to reference: one heading branch for telemetry and guidance."""
    return angle + 2.0 * math.pi * np.rint((reference - angle) / (2.0 * math.pi))  # half to even


@jit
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


def euler_from_quaternion(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """zyx Euler angles (phi, theta, psi) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    s = max(-1.0, min(1.0, 2 * (w * y - z * x)))
    theta = math.asin(s)
    psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return (phi, theta, psi)
