"""The sea's surface and floor, as the plant meets them (pure kernels; docs/equations.md, "The
sea").

The paper's model (2) is a body deep in the water: its buoyancy and added mass are constant and
its propeller and fins always bite. At the surface none of that holds (Fossen 2021, *Handbook
of Marine Craft Hydrodynamics and Motion Control*, 2nd ed., Ch. 4: the restoring forces of a
submerged body are W and B; of a floating one, the weight of the water displaced by its
submerged part). Here:

- **The hull** meets the sea as a cylinder of height H (`model.hull_height`: the cylinder of
  the hull's length that displaces its buoyancy) below the body origin: depth z = 0 is a
  vehicle at the surface with its top awash, as the paper's case study starts it. A vehicle
  with z >= 0 is submerged and flies the paper's model unchanged, bit for bit.
- **Above the surface** (z < 0) the submerged fraction s of the hull's cross-section (a circle
  of diameter H cut by the waterline) scales what the water gives: the buoyancy (B s, at the
  centre of buoyancy), the added mass and its Coriolis terms (M_A s), and the damping (the hull
  out of the water meets air, neglected). The propeller and each fin give no force when their
  point of the hull (x = -L/2 for the propeller, the fin's x) is more than half out.
  A vehicle with B > W floats where B s = W; a neutral one rests at z = 0; one pushed out
  falls back under its weight.
- **The seabed** is a depth (m, inf: none) that the hull's bottom (z + H) must not reach:
  `grounded` says when it has, and the loops end the flight there, by name.

Not modelled: waves, the free surface's own added mass and wave-making drag, the water-plane
area's restoring moments in roll and pitch (the buoyancy acts at the centre of buoyancy
whatever part of the hull is wet).
"""

from __future__ import annotations

import math

import numpy as np

from wpt_service.core.kinematics import jit, mat6_vec_into
from wpt_service.core.model import (
    VehicleParams,
    _add_m2c,
    _damping_into,
    _restoring_with_into,
    _thrust,
    _torque,
)


@jit
def submerged_fraction(z: float, height: float) -> float:
    """The fraction of a circle of diameter `height` under a waterline `height + z` above its
    bottom (z: the depth of its top, m; 1 when z >= 0, 0 when z <= -height)."""
    if z >= 0.0:
        return 1.0
    h = z + height  # the wetted height
    if h <= 0.0:
        return 0.0
    r = 0.5 * height
    d = r - h  # the waterline's height above the centre
    segment = r * r * math.acos(d / r) - d * math.sqrt(max(r * r - d * d, 0.0))
    return segment / (math.pi * r * r)


@jit
def _point_wet(prm: VehicleParams, eta: np.ndarray, x_body: float) -> bool:
    """Is the hull at body x (on its centre line) more than half under water? The depth of its
    top there is z - x sin(theta) (the third row of R(Theta) in (5)-(7), roll aside)."""
    z = eta[2] - x_body * math.sin(eta[4])
    return z + 0.5 * prm.hull_height >= 0.0


#: the floats of workspace _emerged_nu_dot_into takes
EMERGED_WORK = 36 + 6


@jit
def _emerged_nu_dot_into(
    prm: VehicleParams,
    eta: np.ndarray,
    nu: np.ndarray,
    n_rpm: float,
    d_r: float,
    d_s: float,
    u_flow: float,
    w_b: np.ndarray,
    v_c: tuple[float, float, float],
    out: np.ndarray,
    work: np.ndarray,
) -> None:
    """nu_dot of (2) for a hull partly out of the water (module docstring) into out: the
    actuators that are wet, B s, s M_A, s D; (M_RB + s M_A) nu_dot = tau + w_b - N_s + s M_A
    nu_c_dot (Fossen 2021, eq. 10.2, with the water's share scaled by s). work: EMERGED_WORK."""
    s = submerged_fraction(eta[2], prm.hull_height)
    nu_r, nu_c_dot = work[0:6], work[6:12]
    c_a, d, g = work[12:18], work[18:24], work[24:30]
    tau = work[30:36]
    tau[:] = 0.0
    half = -0.5 * prm.hull_length
    if _point_wet(prm, eta, half):  # the propeller, aft
        tau[0] = _thrust(prm, n_rpm, u_flow)
        tau[3] = _torque(prm, n_rpm, u_flow)
    if _point_wet(prm, eta, prm.rudder_x):
        y = prm.rudder_force_coefficient * u_flow * u_flow * d_r
        tau[1], tau[5] = y, prm.rudder_x * y
    if _point_wet(prm, eta, prm.dive_planes_x):
        zf = prm.dive_planes_force_coefficient * u_flow * u_flow * d_s
        tau[2], tau[4] = zf, -prm.dive_planes_x * zf
    for i in range(6):
        nu_r[i] = nu[i]
    for i in range(3):
        nu_r[i] -= v_c[i]
    p, q, r = nu[3], nu[4], nu[5]
    nu_c_dot[0] = v_c[1] * r - v_c[2] * q
    nu_c_dot[1] = v_c[2] * p - v_c[0] * r
    nu_c_dot[2] = v_c[0] * q - v_c[1] * p
    nu_c_dot[3], nu_c_dot[4], nu_c_dot[5] = 0.0, 0.0, 0.0
    for i in range(6):
        out[i] = 0.0
        c_a[i] = 0.0
    _add_m2c(out, prm.M_RB, nu, True)  # C_RB(nu) nu into out
    _add_m2c(c_a, prm.M_A, nu_r, prm.coriolis_munk_moment)
    _damping_into(prm, nu_r, d)
    _restoring_with_into(prm, eta, prm.rigid_body_buoyancy * s, g)
    mat6_vec_into(prm.M_A, nu_c_dot, nu_r)  # nu_r reused: M_A nu_c_dot
    # allocates: only while the hull is out of the water
    f, m_s = np.empty(6), np.empty((6, 6))
    for i in range(6):
        f[i] = tau[i] + w_b[i] - (out[i] + s * c_a[i] + s * d[i] + g[i]) + s * nu_r[i]
    for i in range(6):
        for j in range(6):
            m_s[i, j] = prm.M_RB[i, j] + s * prm.M_A[i, j]
    out[:] = np.linalg.solve(m_s, f)


@jit
def grounded(z: float, height: float, seabed: float) -> bool:
    """Has a hull of `height` whose top is at depth z (m) reached the seabed (a depth, m)?"""
    return z + height >= seabed
