"""The vehicle model of the paper, eq. (2): M nu_dot + C(nu) nu + D(nu) nu + g(eta) = tau + J^-1 w.

Pure functions over plain floats, plus a frozen `Vehicle` that carries one parameter
set loaded from a TOML data file (``wpt_service/vehicles/*.toml``), in which every number
has its unit and its source.

- M = M_RB + M_A, constant, symmetric positive definite: the paper's assumption (3),
  checked when a vehicle is loaded.
- C(nu) = C_RB(nu) + C_A(nu) in the skew-symmetric parametrisation of Fossen (2021,
  eq. 3.63/6.43), so nu^T C(nu) nu = 0 exactly. A vehicle may drop C_A's off-diagonal
  blocks (Munk moments and their balancing centripetal forces) as remus100 does.
- D(nu) nu = (D_lin + D_ls exp(-k U)) nu + |u| D_lift nu + D_quad |nu| nu, dissipative
  when D_lift's symmetric part is positive semi-definite (checked when loaded).
- g(eta): weight and buoyancy (Fossen 2021, eq. 4.6).
- tau(n, delta_r, delta_s, u): HUGIN's actuator map of Section V as corrected in NOTES.md:
  tau = (T(n), Y_d u^2 d_r, Z_d u^2 d_s, Q(n), -x_s Z_d u^2 d_s, x_r Y_d u^2 d_r).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from wpt_service.kinematics import j_inverse_apply, mat_t_vec, rotation

VEHICLE_NAMES = ("nps-auv2", "remus100")
DEFAULT_VEHICLE = "nps-auv2"

Vec6 = tuple[float, float, float, float, float, float]


class VehicleFileError(ValueError):
    """A vehicle data file is missing a number, a unit or a source, or breaks assumption (3)."""


@dataclass(frozen=True)
class ActuatorCommand:
    """Propeller rpm and fin angles (rad): a command to, or the state of, the actuators."""

    rpm: float = 0.0
    rudder: float = 0.0
    dive: float = 0.0


@dataclass(frozen=True)
class Propeller:
    """T = (1 - t)(kt0 n|n| + kt1 u |n|), Q = kq0 n|n| + kq1 u |n| for n > 0 (n in rev/s).

    For n <= 0 the advance-ratio terms are dropped (as in remus100.py's reverse branch).
    """

    max_rpm: float  # rpm
    time_constant: float  # s
    thrust_deduction: float  # 1
    kt0: float  # N/(rev/s)^2
    kt1: float  # N s/(m rev/s)
    kq0: float  # N m/(rev/s)^2
    kq1: float  # N m s/(m rev/s)


@dataclass(frozen=True)
class Fin:
    """A fin pair whose force is force_coefficient * u^2 * delta, acting at x (m) aft/fore."""

    force_coefficient: float  # N/((m/s)^2 rad)
    x: float  # m, position along the body x axis (negative: aft)
    max_angle: float  # rad
    max_rate: float  # rad/s
    time_constant: float  # s, servo lag


@dataclass(frozen=True)
class Vehicle:
    """One parameter set of the model (2). Matrices are row-major 36-tuples."""

    name: str
    description: str
    length: float  # m
    rho: float  # kg/m^3
    gravity: float  # m/s^2
    mass: float  # kg
    weight: float  # N
    buoyancy: float  # N
    r_g: tuple[float, float, float]  # m
    r_b: tuple[float, float, float]  # m
    m_rb: tuple[float, ...]
    m_a: tuple[float, ...]
    m: tuple[float, ...]
    m_inv: tuple[float, ...]
    munk_moment: bool
    d_linear: Vec6
    d_low_speed: Vec6
    low_speed_decay: float  # s/m
    d_quadratic: Vec6
    # |u|-scaled lift block: (yv, yr, nv, nr, zw, zq, mw, mq, kp)
    d_lift: tuple[float, float, float, float, float, float, float, float, float]
    propeller: Propeller
    rudder: Fin
    dive_planes: Fin

    def mass_matrix(self) -> np.ndarray:
        """M = M_RB + M_A as a 6x6 array."""
        return np.array(self.m).reshape(6, 6)


# --------------------------------------------------------------------------- loading


def _number(table: dict, key: str, where: str) -> float | list[float] | bool:
    try:
        entry = table[key]
    except KeyError as exc:
        raise VehicleFileError(f"{where}: missing '{key}'") from exc
    if not isinstance(entry, dict) or not {"value", "unit", "source"} <= entry.keys():
        raise VehicleFileError(f"{where}.{key}: must be {{value, unit, source}}")
    if not str(entry["source"]).strip():
        raise VehicleFileError(f"{where}.{key}: empty source")
    return entry["value"]


def _skew(a: Sequence[float]) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def vehicle_path(name: str) -> Path:
    """The bundled data file of a named vehicle."""
    if name not in VEHICLE_NAMES:
        raise VehicleFileError(f"unknown vehicle '{name}' (known: {', '.join(VEHICLE_NAMES)})")
    return Path(str(resources.files("wpt_service") / "vehicles" / f"{name}.toml"))


def load_vehicle(name_or_path: str | Path = DEFAULT_VEHICLE) -> Vehicle:
    """Load a bundled vehicle by name, or a TOML file by path, and check assumption (3)."""
    path = Path(name_or_path)
    if str(name_or_path) in VEHICLE_NAMES:
        path = vehicle_path(str(name_or_path))
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise VehicleFileError(f"{path}: {exc}") from exc
    return vehicle_from_dict(data, str(path))


def vehicle_from_dict(data: dict, where: str = "vehicle") -> Vehicle:
    """Build a Vehicle from parsed TOML (see nps-auv2.toml for the layout)."""

    def sect(name: str) -> dict:
        if name not in data:
            raise VehicleFileError(f"{where}: missing section [{name}]")
        return data[name]

    env, rb, am = sect("environment"), sect("rigid_body"), sect("added_mass")
    dmp, prop_t = sect("damping"), sect("propeller")

    def num(t: dict, k: str, s: str) -> float:
        return float(_number(t, k, f"{where}[{s}]"))  # type: ignore[arg-type]

    def vec(t: dict, k: str, s: str, n: int) -> tuple[float, ...]:
        v = _number(t, k, f"{where}[{s}]")
        if not isinstance(v, list) or len(v) != n:
            raise VehicleFileError(f"{where}[{s}].{k}: expected a list of {n} numbers")
        return tuple(float(x) for x in v)

    mass = num(rb, "mass", "rigid_body")
    r_g = vec(rb, "r_g", "rigid_body", 3)
    ix, iy, iz = vec(rb, "inertia", "rigid_body", 3)
    ixy, ixz, iyz = vec(rb, "products", "rigid_body", 3)
    inertia = np.array([[ix, -ixy, -ixz], [-ixy, iy, -iyz], [-ixz, -iyz, iz]])
    s_g = _skew(r_g)
    m_rb = np.block([[mass * np.eye(3), -mass * s_g], [mass * s_g, inertia]])

    a = {k: num(am, k, "added_mass") for k in am}
    m_a = -np.array(
        [
            [a["X_udot"], 0, 0, 0, 0, 0],
            [0, a["Y_vdot"], 0, a["Y_pdot"], 0, a["Y_rdot"]],
            [0, 0, a["Z_wdot"], 0, a["Z_qdot"], 0],
            [0, a["Y_pdot"], 0, a["K_pdot"], 0, a["K_rdot"]],
            [0, 0, a["Z_qdot"], 0, a["M_qdot"], 0],
            [0, a["Y_rdot"], 0, a["K_rdot"], 0, a["N_rdot"]],
        ],
        dtype=float,
    )
    m_total = m_rb + m_a
    # Assumption (3): M constant, symmetric and positive definite.
    if not np.allclose(m_total, m_total.T, rtol=0, atol=1e-9 * np.abs(m_total).max()):
        raise VehicleFileError(f"{where}: M is not symmetric (assumption (3))")
    if np.linalg.eigvalsh(m_total).min() <= 0:
        raise VehicleFileError(f"{where}: M is not positive definite (assumption (3))")

    lift_keys = ("d_yv", "d_yr", "d_nv", "d_nr", "d_zw", "d_zq", "d_mw", "d_mq", "d_kp")
    lift = tuple(num(dmp, k, "damping") for k in lift_keys)
    for block, (i, j, k, l_) in (("sway-yaw", (0, 1, 2, 3)), ("heave-pitch", (4, 5, 6, 7))):
        sym = np.array([[lift[i], (lift[j] + lift[k]) / 2], [(lift[j] + lift[k]) / 2, lift[l_]]])
        if np.linalg.eigvalsh(sym).min() < 0:
            raise VehicleFileError(f"{where}: {block} lift damping is not dissipative")
    d_linear = vec(dmp, "linear", "damping", 6)
    d_ls = vec(dmp, "linear_low_speed", "damping", 6)
    d_quad = vec(dmp, "quadratic", "damping", 6)
    if min(d_linear + d_ls + d_quad + (lift[8],)) < 0:
        raise VehicleFileError(f"{where}: negative damping coefficient")

    def fin(name: str) -> Fin:
        t = sect(name)
        return Fin(
            force_coefficient=num(t, "force_coefficient", name),
            x=num(t, "x", name),
            max_angle=math.radians(num(t, "max_angle", name)),
            max_rate=math.radians(num(t, "max_rate", name)),
            time_constant=num(t, "time_constant", name),
        )

    propeller = Propeller(
        **{
            k: num(prop_t, k, "propeller")
            for k in ("max_rpm", "time_constant", "thrust_deduction", "kt0", "kt1", "kq0", "kq1")
        }
    )
    return Vehicle(
        name=str(data.get("name", where)),
        description=str(data.get("description", "")),
        length=num(sect("hull"), "length", "hull"),
        rho=num(env, "rho", "environment"),
        gravity=num(env, "g", "environment"),
        mass=mass,
        weight=num(rb, "weight", "rigid_body"),
        buoyancy=num(rb, "buoyancy", "rigid_body"),
        r_g=r_g,  # type: ignore[arg-type]
        r_b=vec(rb, "r_b", "rigid_body", 3),  # type: ignore[arg-type]
        m_rb=tuple(m_rb.ravel()),
        m_a=tuple(m_a.ravel()),
        m=tuple(m_total.ravel()),
        m_inv=tuple(np.linalg.inv(m_total).ravel()),
        munk_moment=bool(_number(sect("coriolis"), "munk_moment", f"{where}[coriolis]")),
        d_linear=d_linear,  # type: ignore[arg-type]
        d_low_speed=d_ls,  # type: ignore[arg-type]
        low_speed_decay=num(dmp, "low_speed_decay", "damping"),
        d_quadratic=d_quad,  # type: ignore[arg-type]
        d_lift=lift,  # type: ignore[arg-type]
        propeller=propeller,
        rudder=fin("rudder"),
        dive_planes=fin("dive_planes"),
    )


# --------------------------------------------------------------------------- dynamics


def _m2c_product(mf: Sequence[float], nu: Sequence[float], translational: bool = True) -> Vec6:
    """C(nu) nu for C = [[0, -S(a1)], [-S(a1), -S(a2)]], a = M nu (Fossen 2021, eq. 3.63).

    Rows 1-3 are nu2 x a1, rows 4-6 are nu1 x a1 + nu2 x a2. With translational=False the
    off-diagonal blocks are dropped (C = blockdiag(0, -S(a2))), which is still skew.
    """
    u, v, w, p, q, r = nu
    a1, a2, a3, a4, a5, a6 = mat6_vec(mf, nu)
    m4 = q * a6 - r * a5
    m5 = r * a4 - p * a6
    m6 = p * a5 - q * a4
    if not translational:
        return (0.0, 0.0, 0.0, m4, m5, m6)
    return (
        q * a3 - r * a2,
        r * a1 - p * a3,
        p * a2 - q * a1,
        v * a3 - w * a2 + m4,
        w * a1 - u * a3 + m5,
        u * a2 - v * a1 + m6,
    )


def coriolis_product(
    veh: Vehicle, nu: Sequence[float], nu_r: Sequence[float] | None = None
) -> Vec6:
    """C(nu) nu = C_RB(nu) nu + C_A(nu_r) nu_r; nu_r (relative to a current) defaults to nu."""
    if nu_r is None and veh.munk_moment:
        return _m2c_product(veh.m, nu)  # C is linear in M: C_RB + C_A = C(M_RB + M_A)
    crb = _m2c_product(veh.m_rb, nu)
    ca = _m2c_product(veh.m_a, nu if nu_r is None else nu_r, veh.munk_moment)
    return tuple(x + y for x, y in zip(crb, ca, strict=True))  # type: ignore[return-value]


def coriolis_matrix(veh: Vehicle, nu: Sequence[float]) -> np.ndarray:
    """C(nu) as a 6x6 array (for tests and analysis; the hot path uses coriolis_product)."""
    out = np.zeros((6, 6))

    def blocks(mf: tuple[float, ...], translational: bool) -> np.ndarray:
        mm = np.array(mf).reshape(6, 6)
        a = mm @ np.asarray(nu, dtype=float)
        c = np.zeros((6, 6))
        if translational:
            c[0:3, 3:6] = -_skew(a[0:3])
            c[3:6, 0:3] = -_skew(a[0:3])
        c[3:6, 3:6] = -_skew(a[3:6])
        return c

    out += blocks(veh.m_rb, True)
    out += blocks(veh.m_a, veh.munk_moment)
    return out


def damping_product(veh: Vehicle, nu: Sequence[float]) -> Vec6:
    """D(nu) nu: linear, low-speed linear, |u|-scaled lift and quadratic terms."""
    u, v, w, p, q, r = nu
    dl, ds, dq = veh.d_linear, veh.d_low_speed, veh.d_quadratic
    fade = math.exp(-veh.low_speed_decay * math.sqrt(u * u + v * v + w * w))
    yv, yr, nv, nr, zw, zq, mw, mq, kp = veh.d_lift
    au = abs(u)
    return (
        (dl[0] + ds[0] * fade) * u + dq[0] * abs(u) * u,
        (dl[1] + ds[1] * fade) * v + au * (yv * v + yr * r) + dq[1] * abs(v) * v,
        (dl[2] + ds[2] * fade) * w + au * (zw * w + zq * q) + dq[2] * abs(w) * w,
        (dl[3] + ds[3] * fade) * p + au * kp * p + dq[3] * abs(p) * p,
        (dl[4] + ds[4] * fade) * q + au * (mw * w + mq * q) + dq[4] * abs(q) * q,
        (dl[5] + ds[5] * fade) * r + au * (nv * v + nr * r) + dq[5] * abs(r) * r,
    )


def restoring(veh: Vehicle, eta: Sequence[float]) -> Vec6:
    """g(eta), weight and buoyancy (Fossen 2021, eq. 4.6)."""
    phi, theta = eta[3], eta[4]
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    wt, b = veh.weight, veh.buoyancy
    xg, yg, zg = veh.r_g
    xb, yb, zb = veh.r_b
    dx, dy, dz = xg * wt - xb * b, yg * wt - yb * b, zg * wt - zb * b
    return (
        (wt - b) * st,
        -(wt - b) * ct * sf,
        -(wt - b) * ct * cf,
        -dy * ct * cf + dz * ct * sf,
        dz * st + dx * ct * cf,
        -dx * ct * sf - dy * st,
    )


def potential_energy(veh: Vehicle, eta: Sequence[float]) -> float:
    """U(eta) with g = dU/deta mapped to the body, for W = B (energy checks)."""
    phi, theta = eta[3], eta[4]
    bg = [g - b for g, b in zip(veh.r_g, veh.r_b, strict=True)]
    third_row = (-math.sin(theta), math.cos(theta) * math.sin(phi), math.cos(theta) * math.cos(phi))
    return -veh.weight * sum(a * b for a, b in zip(third_row, bg, strict=True))


def n_vector(veh: Vehicle, eta: Sequence[float], nu: Sequence[float]) -> Vec6:
    """N(eta, nu) = C(nu) nu + D(nu) nu + g(eta), the n_i of (35)-(39)."""
    c1, c2, c3, c4, c5, c6 = coriolis_product(veh, nu)
    d1, d2, d3, d4, d5, d6 = damping_product(veh, nu)
    g1, g2, g3, g4, g5, g6 = restoring(veh, eta)
    return (c1 + d1 + g1, c2 + d2 + g2, c3 + d3 + g3, c4 + d4 + g4, c5 + d5 + g5, c6 + d6 + g6)


def mat6_vec(mf: Sequence[float], x: Sequence[float]) -> Vec6:
    """mf @ x for a row-major 36-tuple matrix (unrolled: this is the plant's hot path)."""
    x0, x1, x2, x3, x4, x5 = x
    (m00, m01, m02, m03, m04, m05, m10, m11, m12, m13, m14, m15,
     m20, m21, m22, m23, m24, m25, m30, m31, m32, m33, m34, m35,
     m40, m41, m42, m43, m44, m45, m50, m51, m52, m53, m54, m55) = mf  # fmt: skip
    return (
        m00 * x0 + m01 * x1 + m02 * x2 + m03 * x3 + m04 * x4 + m05 * x5,
        m10 * x0 + m11 * x1 + m12 * x2 + m13 * x3 + m14 * x4 + m15 * x5,
        m20 * x0 + m21 * x1 + m22 * x2 + m23 * x3 + m24 * x4 + m25 * x5,
        m30 * x0 + m31 * x1 + m32 * x2 + m33 * x3 + m34 * x4 + m35 * x5,
        m40 * x0 + m41 * x1 + m42 * x2 + m43 * x3 + m44 * x4 + m45 * x5,
        m50 * x0 + m51 * x1 + m52 * x2 + m53 * x3 + m54 * x4 + m55 * x5,
    )


def nu_dot(
    veh: Vehicle,
    eta: Sequence[float],
    nu: Sequence[float],
    tau: Sequence[float],
    w: Sequence[float] | None = None,
    current_ned: Sequence[float] | None = None,
    w_body: Sequence[float] | None = None,
) -> Vec6:
    """Eq. (2) solved for nu_dot, with w the constant inertial disturbance (J^-1 w in body).

    `w_body` = J^-1(eta) w may be passed instead of w when the caller already has it.
    With a constant, irrotational current (m/s, NED) the hydrodynamic terms see the relative
    velocity nu_r = nu - nu_c (Fossen 2021, eq. 10.2); the current is not part of the paper's
    model and is the simulator's unmodelled disturbance.
    """
    if w_body is None:
        w_body = j_inverse_apply(eta, w) if w is not None else (0.0,) * 6
    if current_ned is None:
        n = n_vector(veh, eta, nu)
        return mat6_vec(veh.m_inv, [tau[i] + w_body[i] - n[i] for i in range(6)])
    uc, vc, wc = mat_t_vec(rotation(eta[3], eta[4], eta[5]), current_ned)
    nu_r = (nu[0] - uc, nu[1] - vc, nu[2] - wc, nu[3], nu[4], nu[5])
    p, q, r = nu[3], nu[4], nu[5]
    # d/dt of the body-frame current for a constant inertial current: nu_c x omega
    ncd = (vc * r - wc * q, wc * p - uc * r, uc * q - vc * p, 0.0, 0.0, 0.0)
    c = coriolis_product(veh, nu, nu_r)
    d = damping_product(veh, nu_r)
    g = restoring(veh, eta)
    ma_ncd = mat6_vec(veh.m_a, ncd)
    rhs = [tau[i] + w_body[i] - c[i] - d[i] - g[i] + ma_ncd[i] for i in range(6)]
    return mat6_vec(veh.m_inv, rhs)


# --------------------------------------------------------------------------- actuators


def thrust(prop: Propeller, n_rpm: float, u: float) -> float:
    """T(n, u) in N."""
    n = n_rpm / 60.0
    if n > 0.0:
        return (1.0 - prop.thrust_deduction) * (prop.kt0 * n * n + prop.kt1 * u * n)
    return (1.0 - prop.thrust_deduction) * prop.kt0 * n * abs(n)


def propeller_torque(prop: Propeller, n_rpm: float, u: float) -> float:
    """Q(n, u) in N m, the propeller's roll moment on the hull."""
    n = n_rpm / 60.0
    if n > 0.0:
        return prop.kq0 * n * n + prop.kq1 * u * n
    return prop.kq0 * n * abs(n)


def rpm_for_thrust(prop: Propeller, t_des: float, u: float) -> float:
    """The inverse of T(n, u) for tau_1: the rpm that gives t_des at surge u (unsaturated)."""
    t = t_des / (1.0 - prop.thrust_deduction)
    if t <= 0.0:
        return -60.0 * math.sqrt(-t / prop.kt0)
    b = prop.kt1 * u
    n = (-b + math.sqrt(b * b + 4.0 * prop.kt0 * t)) / (2.0 * prop.kt0)
    return 60.0 * n


def actuator_wrench(veh: Vehicle, n_rpm: float, delta_r: float, delta_s: float, u: float) -> Vec6:
    """tau(n, delta_r, delta_s) of Section V with NOTES.md's lever-arm signs.

    Fin forces go as u^2 (paper); tau6 = x_r Y and tau5 = -x_s Z (fins aft: x < 0).
    """
    u2 = u * u
    y = veh.rudder.force_coefficient * u2 * delta_r
    z = veh.dive_planes.force_coefficient * u2 * delta_s
    return (
        thrust(veh.propeller, n_rpm, u),
        y,
        z,
        propeller_torque(veh.propeller, n_rpm, u),
        -veh.dive_planes.x * z,
        veh.rudder.x * y,
    )
