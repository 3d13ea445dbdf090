"""The vehicle model of the paper, eq. (2): M nu_dot + C(nu) nu + D(nu) nu + g(eta) = tau + J^-1 w.

Pure functions, plus a frozen `Vehicle` that carries one parameter set loaded from a TOML
data file (``wpt_service/vehicles/*.toml``), in which every number has its unit and its
source. The numeric kernels (leading underscore) are compiled with numba and read the
parameters by name from `Vehicle.p`, a `VehicleParams` built once per vehicle (`prm.M`,
`prm.rudder_x`, ...); the public functions take a `Vehicle` and arrays or sequences of floats.

- M = M_RB + M_A, constant, symmetric positive definite: the paper's assumption (3),
  checked when a vehicle is loaded.
- C(nu) = C_RB(nu) + C_A(nu) in the skew-symmetric parametrisation of Fossen (2021,
  eq. 3.63/6.43), so nu^T C(nu) nu = 0 exactly. A vehicle may drop C_A's off-diagonal
  blocks (Munk moments and their balancing centripetal forces) as remus100 does.
- D(nu) nu = (D_lin + D_ls exp(-k U)) nu + |u| D_lift nu + D_quad |nu| nu, dissipative
  when D_lift's symmetric part is positive semi-definite (checked when loaded).
- g(eta): weight and buoyancy (Fossen 2021, eq. 4.6).
- tau(n, delta_r, delta_s, u): HUGIN's actuator map of Section V (docs/paper.md):
  tau = (T(n), Y_d u^2 d_r, Z_d u^2 d_s, Q(n), -x_s Z_d u^2 d_s, x_r Y_d u^2 d_r).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from numba.core import types as nbtypes
from numba.experimental import structref

from wpt_service.core.input_file import read_toml
from wpt_service.core.kinematics import (
    JIT_DISABLED,
    j_inverse_apply,
    jit,
    mat6_row_vec,
    mat6_vec_into,
    rotation_rows,
)
from wpt_service.core.model_names import (
    DEFAULT_VEHICLE,
    MAX_LOCAL_RANGE_M,
    VEHICLE_NAMES,
    VehicleFileError,
)
from wpt_service.core.vehicle_file import (
    VEHICLE_KEYS,
    Value,
    VehicleTable,
    read_vehicle_table,
    scaled_table,
)

Vec6 = tuple[float, float, float, float, float, float]
T = TypeVar("T")


_object_new, _object_setattr = object.__new__, object.__setattr__


def make_frozen(cls: type[T], fields: dict[str, object]) -> T:
    """cls(**fields) for a frozen dataclass without __post_init__, in a third of the time
    (~0.4 us against ~1 us, measured): its __init__ sets each field through
    object.__setattr__. For the results of every control period and plant step."""
    obj = _object_new(cls)
    _object_setattr(obj, "__dict__", fields)
    return obj


@dataclass(frozen=True)
class ActuatorCommand:
    """Propeller rpm and fin angles (rad): a command to, or the state of, the actuators."""

    rpm: float = 0.0
    rudder: float = 0.0
    dive: float = 0.0


class Section:
    """One section of a vehicle file (`veh.propeller`, `veh.rudder`, ...): its values by key
    name, in SI units (vehicle_file.Key.si: angles in rad), read-only."""

    __slots__ = ("_name", "_values")

    def __init__(self, name: str, values: dict[str, Any]) -> None:
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_values", values)

    def __getattr__(self, key: str) -> Any:
        if key.startswith("__"):
            raise AttributeError(key)
        try:
            return self._values[key]
        except KeyError:
            raise AttributeError(f"[{self._name}] has no key {key!r}") from None

    def __setattr__(self, key: str, value: object) -> None:
        raise AttributeError(f"[{self._name}] {key}: a vehicle's parameters are read-only")

    def __reduce__(self) -> tuple[Any, ...]:
        return (Section, (self._name, self._values))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Section):
            return NotImplemented
        return self._name == other._name and self._values == other._values

    __hash__ = None  # type: ignore[assignment]  # compared by value, as a dict is

    def __repr__(self) -> str:
        return f"Section({self._name!r}, {self._values!r})"


#: the [damping] lift coefficients (N s^2/m^2 ...) in the order vehicle_params takes them
LIFT_KEYS = ("d_yv", "d_yr", "d_nv", "d_nr", "d_zw", "d_zq", "d_mw", "d_mq", "d_kp")


@dataclass(frozen=True, eq=False)
class Vehicle:
    """One parameter set of the model (2). Every key of the vehicle file is
    `veh.SECTION.KEY` in SI units (`veh.propeller.max_rpm`, `veh.rudder.max_angle` in rad):
    vehicle_file.VEHICLE_KEYS is the one table. The matrices of (2)-(3) are 6x6 arrays, and
    `p` holds the same parameters for the kernels."""

    name: str
    description: str
    sections: dict[str, Section]
    m_rb: np.ndarray
    m_a: np.ndarray
    m: np.ndarray
    m_inv: np.ndarray
    table: VehicleTable  # the file's checked values, for scaled copies and `wpt vehicle check`

    @cached_property
    def p(self) -> VehicleParams:
        """The same parameters by name, for the kernels (vehicle_params), built when first
        read: a process that only checks a vehicle (`wpt sweep`'s parent) loads no kernel."""
        lift = tuple(getattr(self.sections["damping"], k) for k in LIFT_KEYS)
        return vehicle_params(self.sections, lift, self.m_rb, self.m_a, self.m, self.m_inv)

    @cached_property
    def hull_height(self) -> float:
        """m, where the hull meets the surface or the seabed (hull_height; core/sea.py)."""
        return hull_height(self.sections)

    def __getattr__(self, section: str) -> Section:
        sections = self.__dict__.get("sections")
        if sections is not None and section in sections:
            return sections[section]
        raise AttributeError(f"a Vehicle has no section or field {section!r}")

    def mass_matrix(self) -> np.ndarray:
        """M = M_RB + M_A as a 6x6 array."""
        return self.m.copy()


# --------------------------------------------------------------------------- loading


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
    elif path.suffix != ".toml":
        raise VehicleFileError(
            f"unknown vehicle '{name_or_path}' (bundled: {', '.join(VEHICLE_NAMES)}; "
            "or a vehicle file FILE.toml)"
        )
    _, data = read_toml(path, "a vehicle file", error=VehicleFileError)
    return vehicle_from_dict(data, str(path))


def _check_mass(m: np.ndarray, where: str) -> None:
    """Assumption (3): M = M_RB + M_A constant, symmetric and positive definite."""
    if not np.allclose(m, m.T, rtol=0, atol=1e-9 * np.abs(m).max()):
        raise VehicleFileError(f"{where}: M = M_RB + M_A is not symmetric (assumption (3))")
    lowest = float(np.linalg.eigvalsh(m).min())
    if lowest <= 0:
        raise VehicleFileError(
            f"{where}: M = M_RB + M_A is not positive definite (assumption (3)): its smallest "
            f"eigenvalue is {lowest:.4g}; check [added_mass] (SNAME signs: X_udot <= 0, ...) "
            "and the coupling terms against [rigid_body]"
        )


def _check_damping(lift: tuple[float, ...], diagonal: tuple[float, ...], where: str) -> None:
    """D(nu) dissipative: each coupled lift block's symmetric part positive semi-definite
    (the diagonal coefficients' signs are checked per key)."""
    blocks = (("d_yv, d_yr, d_nv, d_nr", (0, 1, 2, 3)), ("d_zw, d_zq, d_mw, d_mq", (4, 5, 6, 7)))
    for keys, (i, j, k, l_) in blocks:
        sym = np.array([[lift[i], (lift[j] + lift[k]) / 2], [(lift[j] + lift[k]) / 2, lift[l_]]])
        lowest = float(np.linalg.eigvalsh(sym).min())
        if lowest < 0:
            raise VehicleFileError(
                f"{where}: [damping] {keys}: the lift block is not dissipative (the symmetric "
                f"part of [[{lift[i]:g}, {lift[j]:g}], [{lift[k]:g}, {lift[l_]:g}]] has the "
                f"eigenvalue {lowest:.4g} < 0; D(nu) must take energy out)"
            )
    if min(diagonal) < 0:  # the per-key sign checks make this unreachable from a file
        raise VehicleFileError(f"{where}: negative damping coefficient")


def _check_layout(t: VehicleTable, where: str) -> None:
    """Checks across keys: W = m g, the fins within the hull's length, the centre of gravity
    below the centre of buoyancy (roll and pitch are unactuated: only the restoring moments
    of g(eta) hold them)."""
    mass, weight, g = (
        t.number("rigid_body", "mass"),
        t.number("rigid_body", "weight"),
        t.number("environment", "g"),
    )
    if abs(weight - mass * g) > 0.01 * weight:
        raise VehicleFileError(
            f"{where}: [rigid_body] weight {weight:g} N is not mass x g = {mass * g:g} N "
            "(within 1 %)"
        )
    length = t.number("hull", "length")
    for fin in ("rudder", "dive_planes"):
        x = t.number(fin, "x")
        if abs(x) > length:
            raise VehicleFileError(
                f"{where}: [{fin}] x = {x:g} m lies beyond the hull's length {length:g} m "
                "(a lever arm in m from the body origin)"
            )
    z_g, z_b = t.vector("rigid_body", "r_g")[2], t.vector("rigid_body", "r_b")[2]
    if z_g <= z_b:
        raise VehicleFileError(
            f"{where}: [rigid_body] r_g z = {z_g:g} m is not below r_b z = {z_b:g} m (z down): "
            "roll and pitch, unactuated, need the centre of gravity below the centre of buoyancy"
        )


def vehicle_from_dict(data: dict[str, Any], where: str = "vehicle") -> Vehicle:
    """Build a Vehicle from a parsed vehicle file (docs/vehicle-files.md; the keys and their
    units, shapes and signs are wpt_service.core.vehicle_file.VEHICLE_KEYS)."""
    return vehicle_from_table(read_vehicle_table(data, where), where)


def scaled_vehicle(veh: Vehicle, scales: dict[str, float]) -> Vehicle:
    """The vehicle with its coefficients scaled by group (vehicle_file.SCALE_GROUPS), e.g. a
    plant that differs from the controller's model; the physics checks apply again."""
    return vehicle_from_table(scaled_table(veh.table, scales), veh.name)


def vehicle_with(veh: Vehicle, values: Mapping[tuple[str, str], Value]) -> Vehicle:
    """The vehicle with some of its file's values replaced, by (section, key), in the file's
    units (e.g. {("limits", "max_depth"): 4.0}); the physics checks apply again."""
    unknown = [k for k in values if k not in veh.table.values]
    if unknown:
        raise KeyError(f"not keys of a vehicle file: {unknown}")
    t = veh.table
    changed = VehicleTable(t.name, t.description, {**t.values, **values}, t.defaulted, t.base)
    return vehicle_from_table(changed, veh.name)


def vehicle_from_table(t: VehicleTable, where: str) -> Vehicle:
    """Build a Vehicle from checked values, and check what needs matrices: assumption (3)
    and dissipative damping."""
    _check_layout(t, where)
    mass = t.number("rigid_body", "mass")
    r_g = t.vector("rigid_body", "r_g")
    ix, iy, iz = t.vector("rigid_body", "inertia")
    ixy, ixz, iyz = t.vector("rigid_body", "products")
    inertia = np.array([[ix, -ixy, -ixz], [-ixy, iy, -iyz], [-ixz, -iyz, iz]])
    s_g = _skew(r_g)
    m_rb = np.block([[mass * np.eye(3), -mass * s_g], [mass * s_g, inertia]])

    def a(k: str) -> float:
        return t.number("added_mass", k)

    m_a = -np.array(
        [
            [a("X_udot"), 0, 0, 0, 0, 0],
            [0, a("Y_vdot"), 0, a("Y_pdot"), 0, a("Y_rdot")],
            [0, 0, a("Z_wdot"), 0, a("Z_qdot"), 0],
            [0, a("Y_pdot"), 0, a("K_pdot"), 0, a("K_rdot")],
            [0, 0, a("Z_qdot"), 0, a("M_qdot"), 0],
            [0, a("Y_rdot"), 0, a("K_rdot"), 0, a("N_rdot")],
        ],
        dtype=float,
    )
    m_total = m_rb + m_a
    _check_mass(m_total, where)
    lift = tuple(t.number("damping", k) for k in LIFT_KEYS)
    d_linear = t.vector("damping", "linear")
    d_ls = t.vector("damping", "linear_low_speed")
    d_quad = t.vector("damping", "quadratic")
    _check_damping(lift, d_linear + d_ls + d_quad, where)
    values: dict[str, dict[str, Any]] = {}
    for key in VEHICLE_KEYS:
        values.setdefault(key.section, {})[key.name] = key.si(t[key.section, key.name])
    m_inv = np.linalg.inv(m_total)
    sections = {name: Section(name, v) for name, v in values.items()}
    return Vehicle(
        name=t.name,
        description=t.description,
        sections=sections,
        m_rb=m_rb,
        m_a=m_a,
        m=m_total,
        m_inv=m_inv,
        table=t,
    )


# --------------------------------------------------------------------------- named parameters


@structref.register
class VehicleParamsType(nbtypes.StructRef):
    """numba's type of `VehicleParams` (its fields typed from the values it is built with)."""

    def preprocess_fields(self, fields: Any) -> tuple[Any, ...]:
        return tuple((name, nbtypes.unliteral(typ)) for name, typ in fields)


class VehicleParams(structref.StructRefProxy):
    """One vehicle's parameters by name, as the compiled kernels read them.

    A numba structref: one pointer crosses into compiled code, whatever the number of fields,
    and kernels that take it are cached on disk (measured for issue #16: a NamedTuple of the
    same fields costs 4-6 us a call to type and unbox, a structref ~0.6 us, and functions that
    take a jitclass are compiled again by every process). Built once per vehicle by
    `vehicle_params` (`Vehicle.p`); Python code reads the `Vehicle` instead. Under
    NUMBA_DISABLE_JIT it is a SimpleNamespace of the same names.

    Its fields (PARAM_FIELDS) are every key of the vehicle file, named `section_key` in SI
    units (vehicle_file.Key.param, Key.si: `prm.propeller_kt0`, `prm.rudder_max_angle` in rad),
    and the matrices derived from them (DERIVED_FIELDS):

    M, Minv, M_RB, M_A    6x6: M = M_RB + M_A of (2)-(3) and its inverse (kg, kg m, kg m^2)
    D_lift                6x6: the [damping] lift coefficients d_yv ... d_kp in place, times
                          |u| (N s^2/m^2 ...): D_lift[1, 1] = d_yv, [1, 5] = d_yr,
                          [5, 1] = d_nv, [5, 5] = d_nr, [2, 2] = d_zw, ...
    hull_height           m: the height of the hull where it meets the surface or the seabed
                          (hull_height(): the cylinder of the hull's length that displaces its
                          buoyancy)
    """

    if TYPE_CHECKING:  # numba's structref makes the fields (PARAM_FIELDS), by name

        def __getattr__(self, name: str) -> Any: ...


#: the matrices the kernels read that no single key holds (VehicleParams' docstring)
DERIVED_FIELDS = ("M", "Minv", "M_RB", "M_A", "D_lift", "hull_height")
#: the fields of VehicleParams, in the constructor's order: the derived matrices, then every
#: key of the vehicle file (vehicle_file.VEHICLE_KEYS)
PARAM_FIELDS = DERIVED_FIELDS + tuple(k.param for k in VEHICLE_KEYS)

structref.define_constructor(VehicleParams, VehicleParamsType, PARAM_FIELDS)
structref.define_boxing(VehicleParamsType, VehicleParams)


@jit
def _new_vehicle_params(*values: Any) -> VehicleParams:
    """VehicleParams(*values) compiled once and cached (the proxy's own constructor is not)."""
    return VehicleParams(*values)


def hull_height(sections: Mapping[str, Section]) -> float:
    """The hull's height where it meets the surface or the seabed, m: the diameter of a cylinder
    of the hull's length that displaces the vehicle's buoyancy, sqrt(4 V / (pi L)) with
    V = B / (rho g) (the vehicle file gives no diameter; remus100: 0.155 m, its real hull
    0.19 m; docs/equations.md, "The sea")."""
    rb, env = sections["rigid_body"], sections["environment"]
    volume = rb.buoyancy / (env.rho * env.g)
    return math.sqrt(4.0 * volume / (math.pi * sections["hull"].length))


def vehicle_params(
    sections: Mapping[str, Section],
    lift_keys: Sequence[float],
    m_rb: np.ndarray,
    m_a: np.ndarray,
    m: np.ndarray,
    m_inv: np.ndarray,
) -> VehicleParams:
    """The kernels' named parameters: every key of the vehicle's `sections` (already in SI
    units; vectors as float64 arrays), and the matrices derived from them (see VehicleParams;
    `lift_keys` are [damping] d_yv ... d_kp in that order)."""
    yv, yr, nv, nr, zw, zq, mw, mq, kp = lift_keys
    lift = np.zeros((6, 6))
    lift[1, 1], lift[1, 5], lift[5, 1], lift[5, 5] = yv, yr, nv, nr  # sway-yaw
    lift[2, 2], lift[2, 4], lift[4, 2], lift[4, 4] = zw, zq, mw, mq  # heave-pitch
    lift[3, 3] = kp  # roll

    def mat(x: object) -> np.ndarray:  # a private, C-contiguous float64 copy
        return np.array(x, dtype=np.float64, order="C")

    named: dict[str, Any] = dict(
        M=mat(m),
        Minv=mat(m_inv),
        M_RB=mat(m_rb),
        M_A=mat(m_a),
        D_lift=lift,
        hull_height=hull_height(sections),
    )
    for key in VEHICLE_KEYS:
        value = getattr(sections[key.section], key.name)
        named[key.param] = (
            mat(value)
            if isinstance(value, tuple)
            else value
            if isinstance(value, bool)
            else float(value)
        )
    if JIT_DISABLED:  # the kernels run as Python: any object with these names
        return SimpleNamespace(**named)  # type: ignore[return-value]  # duck-typed: the same names
    return _new_vehicle_params(*(named[k] for k in PARAM_FIELDS))


def _f64(x: Sequence[float] | np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


# --------------------------------------------------------------------------- dynamics


@jit
def _add_m2c(out: np.ndarray, m: np.ndarray, x: np.ndarray, translational: bool) -> None:
    """out += C(x) x for C(x) = [[0, -S(a1)], [-S(a1), -S(a2)]], a = m x (Fossen 2021,
    eq. 3.63): rows 1-3 get x2 x a1, rows 4-6 x1 x a1 + x2 x a2 (N, N m). With
    translational=False the off-diagonal blocks are dropped (C = blockdiag(0, -S(a2))), which
    is still skew."""
    u, v, w, p, q, r = x[0], x[1], x[2], x[3], x[4], x[5]
    a0, a1, a2 = mat6_row_vec(m, 0, x), mat6_row_vec(m, 1, x), mat6_row_vec(m, 2, x)
    a3, a4, a5 = mat6_row_vec(m, 3, x), mat6_row_vec(m, 4, x), mat6_row_vec(m, 5, x)
    out[3] += q * a5 - r * a4
    out[4] += r * a3 - p * a5
    out[5] += p * a4 - q * a3
    if translational:
        out[0] += q * a2 - r * a1
        out[1] += r * a0 - p * a2
        out[2] += p * a1 - q * a0
        out[3] += v * a2 - w * a1
        out[4] += w * a0 - u * a2
        out[5] += u * a1 - v * a0


# The kernels write into arrays they are given (the `_into` kernels): the plant's RK4 step
# and the control law each allocate one workspace, since each small array is a heap
# allocation, ~30 ns, and one derivative made twelve. The allocating forms (plain Python, for
# the public functions below) wrap them: the same sums in the same order.


def _coriolis(prm: VehicleParams, nu: np.ndarray, nu_r: np.ndarray) -> np.ndarray:
    """C(nu) nu of (2) (_coriolis_into, in a new array)."""
    out = np.empty(6)
    _coriolis_into(prm, nu, nu_r, out)
    return out


@jit
def _coriolis_into(prm: VehicleParams, nu: np.ndarray, nu_r: np.ndarray, out: np.ndarray) -> None:
    """C(nu) nu of (2) = C_RB(nu) nu + C_A(nu_r) nu_r into out (N, N m); nu_r relative to
    the water."""
    for i in range(6):
        out[i] = 0.0
    _add_m2c(out, prm.M_RB, nu, True)
    _add_m2c(out, prm.M_A, nu_r, prm.coriolis_munk_moment)


def _damping(prm: VehicleParams, nu: np.ndarray) -> np.ndarray:
    """D(nu) nu of (2) (_damping_into, in a new array)."""
    out = np.empty(6)
    _damping_into(prm, nu, out)
    return out


@jit
def _damping_into(prm: VehicleParams, nu: np.ndarray, out: np.ndarray) -> None:
    """D(nu) nu of (2) into out (N, N m): (D_lin + D_ls exp(-k_U U)) nu + |u| D_lift nu
    + D_quad |nu| nu."""
    u, v, w = nu[0], nu[1], nu[2]
    fade = math.exp(-prm.damping_low_speed_decay * math.sqrt(u * u + v * v + w * w))
    au = abs(u)
    for i in range(6):  # element by element (numba compiles an array expression in ~0.1 s)
        d_lin = (prm.damping_linear[i] + prm.damping_linear_low_speed[i] * fade) * nu[i]
        lift = mat6_row_vec(prm.D_lift, i, nu)  # (D_lift nu)_i
        out[i] = d_lin + au * lift + prm.damping_quadratic[i] * abs(nu[i]) * nu[i]


@jit
def _restoring_into(prm: VehicleParams, eta: np.ndarray, out: np.ndarray) -> None:
    """g(eta) of (2) into out, weight W and buoyancy B at r_g, r_b (Fossen 2021, eq. 4.6),
    N and N m."""
    _restoring_with_into(prm, eta, prm.rigid_body_buoyancy, out)


@jit
def _restoring_with_into(prm: VehicleParams, eta: np.ndarray, B: float, out: np.ndarray) -> None:
    """g(eta) of (2) with the buoyancy B (N; less than the vehicle's own where its hull is out
    of the water) into out."""
    cf, sf = math.cos(eta[3]), math.sin(eta[3])
    ct, st = math.cos(eta[4]), math.sin(eta[4])
    W, r_g, r_b = prm.rigid_body_weight, prm.rigid_body_r_g, prm.rigid_body_r_b
    dx = r_g[0] * W - r_b[0] * B  # x_g W - x_b B, N m
    dy = r_g[1] * W - r_b[1] * B
    dz = r_g[2] * W - r_b[2] * B
    out[0] = (W - B) * st
    out[1] = -(W - B) * ct * sf
    out[2] = -(W - B) * ct * cf
    out[3] = -dy * ct * cf + dz * ct * sf
    out[4] = dz * st + dx * ct * cf
    out[5] = -dx * ct * sf - dy * st


def _n_vector(prm: VehicleParams, eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """N(eta, nu) of (35)-(39) (_n_vector_into, in a new array)."""
    n = np.empty(6)
    _n_vector_into(prm, eta, nu, n, np.empty(12))
    return n


@jit
def _n_vector_into(
    prm: VehicleParams, eta: np.ndarray, nu: np.ndarray, n: np.ndarray, work: np.ndarray
) -> None:
    """N(eta, nu) = C(nu) nu + D(nu) nu + g(eta), the n_i of (35)-(39) (N, N m), into n;
    work: 12 floats."""
    d, g = work[0:6], work[6:12]
    _coriolis_into(prm, nu, nu, n)
    _damping_into(prm, nu, d)
    _restoring_into(prm, eta, g)
    for i in range(6):  # element by element: numba compiles an array expression in ~0.1 s
        n[i] = n[i] + d[i] + g[i]


#: the floats of workspace _nu_dot_into and _nu_dot_in_current_into take
NU_DOT_WORK = 42


@jit
def _nu_dot_into(
    prm: VehicleParams,
    eta: np.ndarray,
    nu: np.ndarray,
    tau: np.ndarray,
    w_b: np.ndarray,
    current_ned: np.ndarray,
    out: np.ndarray,
    work: np.ndarray,
) -> None:
    """Eq. (2) solved for nu_dot = M^-1 (tau + w_b - N(eta, nu)) into out; w_b = J^-1(eta) w;
    work: NU_DOT_WORK floats.

    With a constant, irrotational current (m/s, NED; zeros for none) the hydrodynamic terms
    see the relative velocity nu_r = nu - nu_c (Fossen 2021, eq. 10.2). The current is not
    part of the paper's model: it is the simulator's unmodelled disturbance.
    """
    if current_ned[0] == 0.0 and current_ned[1] == 0.0 and current_ned[2] == 0.0:
        # N = C nu + D nu + g, then tau + w_b - N, element by element
        n, f = work[0:6], work[18:24]
        _n_vector_into(prm, eta, nu, n, work[6:18])
        for i in range(6):
            f[i] = tau[i] + w_b[i] - n[i]
        mat6_vec_into(prm.Minv, f, out)
        return
    v_c = _current_in_body(eta, current_ned)
    _nu_dot_in_current_into(prm, eta, nu, tau, w_b, v_c, out, work)


@jit
def _current_in_body(eta: np.ndarray, current_ned: np.ndarray) -> tuple[float, float, float]:
    """R^T(Theta) v_c of (5)-(7): a current (m/s, NED) in the body frame, as three floats (no array:
    each small array is a heap allocation, ~30 ns)."""
    R = rotation_rows(eta[3], eta[4], eta[5])
    c0, c1, c2 = current_ned[0], current_ned[1], current_ned[2]
    return (
        R[0][0] * c0 + R[1][0] * c1 + R[2][0] * c2,
        R[0][1] * c0 + R[1][1] * c1 + R[2][1] * c2,
        R[0][2] * c0 + R[1][2] * c1 + R[2][2] * c2,
    )


@jit
def _nu_dot_in_current_into(
    prm: VehicleParams,
    eta: np.ndarray,
    nu: np.ndarray,
    tau: np.ndarray,
    w_b: np.ndarray,
    v_c: tuple[float, float, float],
    out: np.ndarray,
    work: np.ndarray,
) -> None:
    """_nu_dot_into with a current whose body-frame velocity is v_c (_current_in_body): the
    hydrodynamic terms on nu_r = nu - nu_c, plus M_A nu_c_dot (Fossen 2021, eq. 10.2)."""
    f, nu_r, nu_c_dot = work[0:6], work[6:12], work[12:18]
    c, d, g, m_a = work[18:24], work[24:30], work[30:36], work[36:42]
    for i in range(6):  # nu - nu_c, nu_c = (R^T v_c, 0)
        nu_r[i] = nu[i]
    for i in range(3):
        nu_r[i] -= v_c[i]
    p, q, r = nu[3], nu[4], nu[5]
    # d/dt of the body-frame current: nu_c x omega
    nu_c_dot[0] = v_c[1] * r - v_c[2] * q
    nu_c_dot[1] = v_c[2] * p - v_c[0] * r
    nu_c_dot[2] = v_c[0] * q - v_c[1] * p
    nu_c_dot[3], nu_c_dot[4], nu_c_dot[5] = 0.0, 0.0, 0.0
    _coriolis_into(prm, nu, nu_r, c)
    _damping_into(prm, nu_r, d)
    _restoring_into(prm, eta, g)
    mat6_vec_into(prm.M_A, nu_c_dot, m_a)
    for i in range(6):  # tau + w_b - N + M_A nu_c_dot, element by element (as _n_vector)
        f[i] = tau[i] + w_b[i] - (c[i] + d[i] + g[i]) + m_a[i]
    mat6_vec_into(prm.Minv, f, out)


@jit
def _thrust(prm: VehicleParams, n_rpm: float, u: float) -> float:
    """T(n, u) of Sec. V in N: (1 - t_d)(k_T0 n|n| + k_T1 u|n|) for n > 0 (n in rev/s),
    (1 - t_d) k_T0 n|n| otherwise."""
    n = n_rpm / 60.0
    if n > 0.0:
        return (1.0 - prm.propeller_thrust_deduction) * (
            prm.propeller_kt0 * n * n + prm.propeller_kt1 * u * n
        )
    return (1.0 - prm.propeller_thrust_deduction) * prm.propeller_kt0 * n * abs(n)


@jit
def _torque(prm: VehicleParams, n_rpm: float, u: float) -> float:
    """Q(n, u) of Sec. V in N m, the propeller's roll moment on the hull: k_Q0 n|n| + k_Q1 u|n|
    for n > 0 (rev/s), k_Q0 n|n| otherwise."""
    n = n_rpm / 60.0
    if n > 0.0:
        return prm.propeller_kq0 * n * n + prm.propeller_kq1 * u * n
    return prm.propeller_kq0 * n * abs(n)


@jit
def _rpm_for_thrust(prm: VehicleParams, t_des: float, u: float) -> float:
    """T^-1(tau_1, u) in rpm, the allocation's inverse of T(n, u) (unsaturated)."""
    t = t_des / (1.0 - prm.propeller_thrust_deduction)
    if t <= 0.0:
        return -60.0 * math.sqrt(-t / prm.propeller_kt0)
    b = prm.propeller_kt1 * u
    return 60.0 * (-b + math.sqrt(b * b + 4.0 * prm.propeller_kt0 * t)) / (2.0 * prm.propeller_kt0)


def _actuator_wrench(
    prm: VehicleParams, n_rpm: float, d_r: float, d_s: float, u: float
) -> np.ndarray:
    """tau(n, delta_r, delta_s) of Sec. V as docs/paper.md reads it (N, N m):
    tau = (T(n, u), Y, Z, Q(n, u), -x_s Z, x_r Y), Y = Y_delta u^2 delta_r, Z = Z_delta u^2 delta_s
    (fin forces go as u^2; fins aft: x_r, x_s < 0)."""
    tau = np.empty(6)
    _actuator_wrench_into(prm, n_rpm, d_r, d_s, u, tau)
    return tau


@jit
def _actuator_wrench_into(
    prm: VehicleParams, n_rpm: float, d_r: float, d_s: float, u: float, tau: np.ndarray
) -> None:
    """_actuator_wrench into tau (6)."""
    Y = prm.rudder_force_coefficient * u * u * d_r
    Z = prm.dive_planes_force_coefficient * u * u * d_s
    tau[0] = _thrust(prm, n_rpm, u)
    tau[1] = Y
    tau[2] = Z
    tau[3] = _torque(prm, n_rpm, u)
    tau[4] = -prm.dive_planes_x * Z
    tau[5] = prm.rudder_x * Y


# --------------------------------------------------------------------------- public API


def coriolis_product(
    veh: Vehicle, nu: Sequence[float], nu_r: Sequence[float] | None = None
) -> np.ndarray:
    """C(nu) nu = C_RB(nu) nu + C_A(nu_r) nu_r; nu_r (relative to a current) defaults to nu."""
    nu_a = _f64(nu)
    return _coriolis(veh.p, nu_a, nu_a if nu_r is None else _f64(nu_r))


def coriolis_matrix(veh: Vehicle, nu: Sequence[float]) -> np.ndarray:
    """C(nu) as a 6x6 array (for tests and analysis; the kernels use the product form)."""

    def blocks(mm: np.ndarray, translational: bool) -> np.ndarray:
        a = mm @ _f64(nu)
        c = np.zeros((6, 6))
        if translational:
            c[0:3, 3:6] = -_skew(a[0:3])
            c[3:6, 0:3] = -_skew(a[0:3])
        c[3:6, 3:6] = -_skew(a[3:6])
        return c

    return blocks(veh.m_rb, True) + blocks(veh.m_a, veh.coriolis.munk_moment)


def damping_product(veh: Vehicle, nu: Sequence[float]) -> np.ndarray:
    """D(nu) nu."""
    return _damping(veh.p, _f64(nu))


def n_vector(veh: Vehicle, eta: Sequence[float], nu: Sequence[float]) -> np.ndarray:
    """N(eta, nu) = C(nu) nu + D(nu) nu + g(eta)."""
    return _n_vector(veh.p, _f64(eta), _f64(nu))


def potential_energy(veh: Vehicle, eta: Sequence[float]) -> float:
    """U(eta) whose gradient, mapped to the body, is g(eta) for W = B (energy checks)."""
    phi, theta = eta[3], eta[4]
    bg = np.subtract(veh.rigid_body.r_g, veh.rigid_body.r_b)
    third_row = (-math.sin(theta), math.cos(theta) * math.sin(phi), math.cos(theta) * math.cos(phi))
    return -veh.rigid_body.weight * float(np.dot(third_row, bg))


_NO_CURRENT = np.zeros(3)


def nu_dot(
    veh: Vehicle,
    eta: Sequence[float],
    nu: Sequence[float],
    tau: Sequence[float],
    w: Sequence[float] = (0.0,) * 6,
    current_ned: Sequence[float] | None = None,
) -> np.ndarray:
    """Eq. (2) solved for nu_dot, with w the constant inertial disturbance (N, N m)."""
    eta_a = _f64(eta)
    cur = _NO_CURRENT if current_ned is None else _f64(current_ned)
    out, work = np.empty(6), np.empty(NU_DOT_WORK)
    _nu_dot_into(veh.p, eta_a, _f64(nu), _f64(tau), j_inverse_apply(eta_a, _f64(w)), cur, out, work)
    return out


def thrust(veh: Vehicle, n_rpm: float, u: float) -> float:
    """T(n, u) in N."""
    return float(_thrust(veh.p, float(n_rpm), float(u)))


def propeller_torque(veh: Vehicle, n_rpm: float, u: float) -> float:
    """Q(n, u) in N m."""
    return float(_torque(veh.p, float(n_rpm), float(u)))


def rpm_for_thrust(veh: Vehicle, t_des: float, u: float) -> float:
    """The rpm that gives thrust t_des at surge u (unsaturated)."""
    return float(_rpm_for_thrust(veh.p, float(t_des), float(u)))


def actuator_wrench(
    veh: Vehicle, n_rpm: float, delta_r: float, delta_s: float, u: float
) -> np.ndarray:
    """tau(n, delta_r, delta_s) at surge u."""
    return _actuator_wrench(veh.p, float(n_rpm), float(delta_r), float(delta_s), float(u))


@functools.cache  # derived from a frozen Vehicle (hashed by identity): computed once each
def top_speed(veh: Vehicle) -> float:
    """Steady surge speed at maximum rpm, m/s: the surge row of (2) with nu_dot = 0, T(n_max, u) =
    (D(u e1) u e1)_1, by bisection.

    In pure surge C(nu) nu has no surge component, so thrust balances drag alone.
    """
    n = veh.propeller.max_rpm

    def excess(u: float) -> float:
        return thrust(veh, n, u) - float(damping_product(veh, (u, 0.0, 0.0, 0.0, 0.0, 0.0))[0])

    lo, hi = 0.0, 1.0
    while excess(hi) > 0.0 and hi < 100.0:
        hi *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) > 0.0 else (lo, mid)
    return 0.5 * (lo + hi)


#: A state is implausible (diverged, or corrupt telemetry) beyond these multiples of what the
#: vehicle can do: linear speed over DIVERGED_SPEED_FACTOR x its top speed, or a body rate
#: over MAX_BODY_RATE_RAD_S (~2 turns per second; a 5 m AUV turns at ~0.1 rad/s).
DIVERGED_SPEED_FACTOR = 5.0


MAX_BODY_RATE_RAD_S = 12.0


#: why a state is implausible, as _implausible reports it
STATE_OK, STATE_NON_FINITE, STATE_SPEED, STATE_BODY_RATE, STATE_POSITION = 0, 1, 2, 3, 4
#: not implausible but the end of a flight: the hull touched the seabed (core/sea.py)
STATE_GROUNDED = 5


@jit
def _implausible(x: np.ndarray, top: float) -> int:
    """Which of state_problem's rules the state x = (eta, nu, ...) breaks (STATE_*, 0: none);
    top is the vehicle's top speed, m/s. The one statement of the rules: the offline closed
    loop checks every plant step with it, state_problem every sample it is given."""
    for i in range(12):
        if not math.isfinite(x[i]):
            return STATE_NON_FINITE
    if math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8]) > DIVERGED_SPEED_FACTOR * top:
        return STATE_SPEED
    if max(abs(x[9]), abs(x[10]), abs(x[11])) > MAX_BODY_RATE_RAD_S:
        return STATE_BODY_RATE
    if math.hypot(x[0], x[1]) > 2 * MAX_LOCAL_RANGE_M or abs(x[2]) > 20e3:
        return STATE_POSITION
    return STATE_OK


@jit
def _flight_end(prm: VehicleParams, x: np.ndarray, top: float, seabed: float) -> int:
    """Why a flight ends after a plant step (STATE_*, 0: it goes on): an implausible state
    (_implausible), or the hull's bottom at the seabed, a depth in m (inf: none; sea.py)."""
    code = _implausible(x, top)
    if code == STATE_OK and x[2] + prm.hull_height >= seabed:
        return STATE_GROUNDED
    return code


def state_problem(eta: Sequence[float], nu: Sequence[float], top: float) -> str | None:
    """Why a vehicle state cannot be real (non-finite, or far beyond what the vehicle can do);
    None if it is plausible. `top` is the vehicle's top speed, m/s (rules: _implausible)."""
    code = _implausible(np.array((*eta[0:6], *nu[0:6]), dtype=np.float64), float(top))
    if code == STATE_OK:
        return None
    if code == STATE_NON_FINITE:
        return "non-finite state"
    if code == STATE_SPEED:
        speed = math.sqrt(nu[0] * nu[0] + nu[1] * nu[1] + nu[2] * nu[2])
        return f"speed {speed:.3g} m/s (top speed {top:.2f} m/s)"
    if code == STATE_BODY_RATE:
        return f"body rate {max(abs(nu[3]), abs(nu[4]), abs(nu[5])):.3g} rad/s"
    return f"position ({eta[0]:.3g}, {eta[1]:.3g}, {eta[2]:.3g}) m"
