"""The paper's claims as oracles: the Lyapunov identity, V3 decreasing, LOS geometry, allocation."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from wpt_service.core.autopilot import allocate
from wpt_service.core.controller import (
    PAPER_GAINS,
    ControllerState,
    control_law,
    default_config,
    roll_per_thrust,
    scaled_gains,
)
from wpt_service.core.guidance import los_angles
from wpt_service.core.kinematics import eta_dot, euler_rate_matrix, rotation, unwrap_near
from wpt_service.core.model import ActuatorCommand, load_vehicle, nu_dot
from wpt_service.core.plant import Environment, PlantState, plant_derivative, step

NPS = load_vehicle("nps-auv2")


def jacobian(x: np.ndarray) -> np.ndarray:
    """J(eta) = blockdiag(R(Theta), T(Theta)) of (1), as a 6x6 array."""
    j = np.zeros((6, 6))
    j[0:3, 0:3] = rotation(x[3], x[4], x[5])
    j[3:6, 3:6] = euler_rate_matrix(x[3], x[4])
    return j


REMUS = load_vehicle("remus100")
WP = (80.0, 30.0, 10.0)


def rk4(f, x: np.ndarray, h: float) -> np.ndarray:
    """One classical Runge-Kutta step of x_dot = f(x) (the plant's own RK4 integrates the
    plant with its actuators; here the controller's states are integrated with it)."""
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def closed_loop_rhs(x, params):
    """Plant (2) with ideal actuators (tau applied as commanded) + the controller's states.

    Returns x_dot, the law, and the plant's nu_dot (2) under the law's tau."""
    veh, cfg, psi_ref, u_d, w, kappa = params
    x = np.asarray(x, dtype=np.float64)
    eta, nu = x[0:6], x[6:12]
    cs = ControllerState(int_u=x[12], alpha234=tuple(x[13:16]), w_hat=tuple(x[16:22]))
    los = los_angles(WP, eta, nu, psi_ref, cfg.theta_max)
    law = control_law(veh, cfg, cs, eta, nu, los, u_d, kappa=kappa)
    acc = nu_dot(veh, eta, nu, law.tau, w)
    x_dot = np.concatenate((eta_dot(eta, nu), acc, [law.d_int_u], law.d_alpha234, law.d_w_hat))
    return x_dot, law, acc


def integrate(veh, cfg, w, seconds, h):
    """The closed loop over `seconds`: states, laws and the plant's nu_dot at every step."""
    x = np.array((0.0, 0.0, 2.0, 0.05, 0.02, 0.3) + (1.5, 0.1, 0.05, 0.01, 0.0, 0.02) + (0.0,) * 10)
    params = (veh, cfg, 0.3, 2.0, w, roll_per_thrust(veh, 150.0, 2.0))
    xs, laws, accs = [x], [], []
    for _ in range(round(seconds / h)):
        x = rk4(lambda xi: closed_loop_rhs(xi, params)[0], x, h)
        xs.append(x)
    for xi in xs:
        _, law, acc = closed_loop_rhs(xi, params)
        laws.append(law)
        accs.append(acc)
    return np.array(xs), laws, np.array(accs)


@pytest.mark.parametrize("veh", [NPS, REMUS], ids=lambda v: v.name)
def test_lyapunov_identity_holds_in_the_nominal_case(veh) -> None:
    # no disturbance, no saturation (ideal actuators), exact loop, controller in the integrator:
    # dV2/dt = -z1^T K z1 - z2^T C z2 (40), checked by central differences of V2
    cfg = default_config(veh, adapt=False)
    h = 0.005
    _, laws, plant_nu_dot = integrate(veh, cfg, (0.0,) * 6, 8.0, h)
    v2 = np.array([law.v2 for law in laws])
    rhs = np.array([law.v2_dot_nominal for law in laws])
    fd = (v2[2:] - v2[:-2]) / (2 * h)
    rel = np.abs(fd - rhs[1:-1]) / np.abs(rhs[1:-1])
    assert rel.max() <= 1e-3
    assert v2[-1] < 0.5 * v2[0]  # and V2 does decrease
    # the exact loop's nu_dot is the plant's own under the commanded tau (ideal actuators,
    # w = w_hat = 0): the same M^-1 (tau - N) by another association, so equal to rounding:
    # within 1e-12 of the largest acceleration of the run (measured: ~1e-15)
    law_nu_dot = np.array([law.nu_dot for law in laws])
    scale = np.abs(plant_nu_dot).max()
    assert scale > 1e-3  # the run accelerates: the comparison is not between zeros
    assert np.abs(law_nu_dot - plant_nu_dot).max() <= 1e-12 * scale


def test_v3_does_not_increase_with_a_constant_disturbance() -> None:
    veh = NPS
    cfg = default_config(veh, adapt=True, w_hat_bound=None)
    w = (100.0, 100.0, 100.0, 0.0, 0.0, 0.0)
    h = 0.01
    xs, laws, _ = integrate(veh, cfg, w, 40.0, h)
    gamma = np.array(cfg.gains.gamma)
    w_tilde = xs[:, 16:22] - np.array(w)
    v3 = np.array([law.v2 for law in laws]) + 0.5 * np.sum(w_tilde**2 / gamma, axis=1)
    assert np.all(np.diff(v3) <= 1e-9 * np.abs(v3[:-1]))
    # (42): dV3/dt = -z1^T K z1 - z2^T C z2 as well
    rhs = np.array([law.v2_dot_nominal for law in laws])
    fd = (v3[2:] - v3[:-2]) / (2 * h)
    assert np.abs(fd - rhs[1:-1]).max() <= 1e-3 * np.abs(rhs).max()


def test_paper_gains_remain_selectable_and_run() -> None:
    cfg = replace(default_config(NPS), gains=PAPER_GAINS)
    xs, laws, _ = integrate(NPS, cfg, (0.0,) * 6, 2.0, 0.01)
    assert np.all(np.isfinite(xs))
    # the law runs on the paper's K = 35 I, C = 50 I (Sec. V), not on the scaled default:
    # its nominal dV2/dt is -35 |z1|^2 - 50 |z2|^2, and its d/dt w_hat is 10 J^-T z2 (41)
    for law, x in zip(laws[::50], xs[::50]):
        expected = -35.0 * (law.z1 @ law.z1) - 50.0 * (law.z2 @ law.z2)
        assert law.v2_dot_nominal == pytest.approx(expected, rel=1e-12)
        j_inv_t_z2 = np.linalg.solve(jacobian(x).T, law.z2)  # J^-T(eta) z2
        assert np.allclose(law.d_w_hat, 10.0 * j_inv_t_z2, rtol=1e-9, atol=1e-12)


def test_scaled_gains_follow_the_mass_matrix() -> None:
    g_nps, g_remus = scaled_gains(NPS), scaled_gains(REMUS)
    m_nps, m_remus = np.diag(NPS.mass_matrix()), np.diag(REMUS.mass_matrix())
    assert np.allclose(np.array(g_nps.c) / m_nps, np.array(g_remus.c) / m_remus)
    assert np.allclose(np.array(g_nps.gamma) / m_nps, 0.04)


def test_los_rates_match_finite_differences() -> None:
    # a plant trajectory with smooth inputs; rates vs central differences, second
    # derivatives (affine in nu1_dot) vs central differences of the rates
    veh, env = NPS, Environment()
    cmd = ActuatorCommand(rpm=180.0, rudder=0.15, dive=-0.1)
    s = PlantState(
        eta=(0, 0, 5, 0.02, 0.05, 0.4),
        nu=(1.8, 0.1, 0.05, 0.01, 0.02, 0.05),
        rpm=180.0,
        rudder=0.15,
        dive=-0.1,
    )
    h = 1e-3
    states = [s]
    for _ in range(2):  # the plant's own integration (RK4), actuators at the command
        states.append(step(states[-1], cmd, h, veh, env))
    xs = [si.as_vector() for si in states]
    wp = (60.0, 50.0, 20.0)
    los = [los_angles(wp, xi[0:6], xi[6:12], 0.4) for xi in xs]
    mid = los[1]
    assert (los[2].theta_d - los[0].theta_d) / (2 * h) == pytest.approx(mid.theta_d_dot, rel=1e-5)
    assert (los[2].psi_d - los[0].psi_d) / (2 * h) == pytest.approx(mid.psi_d_dot, rel=1e-5)
    nu1_dot = plant_derivative(0.0, xs[1], cmd, (veh, env))[6:9]
    th_dd, psi_dd = mid.second_derivatives(nu1_dot)
    fd_th = (los[2].theta_d_dot - los[0].theta_d_dot) / (2 * h)
    fd_psi = (los[2].psi_d_dot - los[0].psi_d_dot) / (2 * h)
    assert th_dd == pytest.approx(fd_th, rel=1e-4, abs=1e-9)
    assert psi_dd == pytest.approx(fd_psi, rel=1e-4, abs=1e-9)


def test_los_points_toward_the_way_point() -> None:
    eta = (0.0, 0.0, 10.0, 0.0, 0.0, 0.0)
    los = los_angles((10.0, 10.0, 0.0), eta, (0.0,) * 6, 0.0)
    assert los.psi_d == pytest.approx(math.pi / 4)
    assert los.theta_d > 0  # way-point shallower: nose up
    los = los_angles((-10.0, 0.0, 10.0), eta, (0.0,) * 6, 0.0)
    assert abs(los.psi_d) == pytest.approx(math.pi)


def test_theta_d_is_bounded_well_inside_90_deg() -> None:
    eta = (0.0, 0.0, 100.0, 0.0, 0.0, 0.0)
    los = los_angles((0.1, 0.0, 0.0), eta, (0.0,) * 6, 0.0)
    assert abs(los.theta_d) < math.radians(31)


def test_psi_d_stays_on_its_branch_across_due_south() -> None:
    # the atan2 cut at +-pi: psi_d follows the reference instead of jumping by 2 pi
    ref = math.pi
    for east in (1e-3, -1e-3):
        los = los_angles((-50.0, east, 0.0), (0.0,) * 6, (0.0,) * 6, ref)
        assert los.psi_d == pytest.approx(math.pi, abs=1e-3)
    assert unwrap_near(-math.pi + 0.1, 3 * math.pi) == pytest.approx(3 * math.pi + 0.1)


def test_allocation_saturates_and_flags_at_its_limits() -> None:
    prev = ActuatorCommand()
    cmd, sat = allocate(NPS, (1e6, 0, 0, 0, 1e6, -1e6), 2.0, prev, 0.02, 0.5)
    assert cmd.rpm == pytest.approx(230.0)
    assert sat.thrust and sat.rudder and sat.dive
    # 10 deg/s rate limit over one 20 ms period
    assert abs(cmd.rudder) == pytest.approx(math.radians(0.2))
    assert abs(cmd.dive) == pytest.approx(math.radians(0.2))
    # a small demand is met exactly and not flagged
    cmd, sat = allocate(NPS, (100.0, 0, 0, 0, 0.0, 0.0), 2.0, prev, 0.02, 0.5)
    assert not sat.any and cmd.rudder == 0.0 and 0 < cmd.rpm < 230


def test_a_shaped_fin_moves_part_of_the_way_and_is_saturated_only_when_the_shaped_step_is() -> None:
    """Command shaping (docs/equations.md 4.10): with T_f = 0.3 s at 50 Hz a fin moves
    0.02/0.32 of the way to its demand, then the rate limit (0.2 deg a period) applies."""
    prev = ActuatorCommand(rudder=0.0)
    a = 0.02 / 0.32
    # a demand of 2 deg: the shaped step (0.125 deg) is within the rate limit: not saturated
    tau6 = math.radians(2.0) * NPS.rudder.x * NPS.rudder.force_coefficient * 4.0  # u = 2 m/s
    cmd, sat = allocate(NPS, (100.0, 0, 0, 0, 0, tau6), 2.0, prev, 0.02, 0.5, 0.3)
    assert cmd.rudder == pytest.approx(a * math.radians(2.0)) and not sat.rudder
    # unshaped, the same demand meets the rate limit: saturated
    cmd, sat = allocate(NPS, (100.0, 0, 0, 0, 0, tau6), 2.0, prev, 0.02, 0.5)
    assert cmd.rudder == pytest.approx(math.radians(0.2)) and sat.rudder
    # a demand of 10 deg: shaped step 0.625 deg, rate-limited to 0.2: saturated
    cmd, sat = allocate(NPS, (100.0, 0, 0, 0, 0, 5 * tau6), 2.0, prev, 0.02, 0.5, 0.3)
    assert cmd.rudder == pytest.approx(math.radians(0.2)) and sat.rudder


def test_allocation_is_finite_at_zero_speed() -> None:
    for u in (0.0, -0.0, 1e-12, -0.3):
        cmd, _ = allocate(NPS, (50.0, 0, 0, 0, 100.0, 100.0), u, ActuatorCommand(), 0.02, 0.5)
        assert all(math.isfinite(x) for x in (cmd.rpm, cmd.rudder, cmd.dive))


def test_allocation_inverts_the_actuator_map() -> None:
    from wpt_service.core.model import actuator_wrench

    tau = (150.0, 0, 0, 0, -300.0, 200.0)
    prev = ActuatorCommand(rpm=150.0, rudder=0.05, dive=-0.05)
    cmd, sat = allocate(NPS, tau, 2.0, prev, 1.0, 0.5)
    assert not sat.any
    back = actuator_wrench(NPS, cmd.rpm, cmd.rudder, cmd.dive, 2.0)
    assert back[0] == pytest.approx(150.0)
    assert back[4] == pytest.approx(-300.0)
    assert back[5] == pytest.approx(200.0)


def test_the_3x3_solve_matches_numpy() -> None:
    from wpt_service.core.controller import _solve3

    rng = np.random.default_rng(3)
    for _ in range(50):
        a = rng.normal(size=(3, 3)) + 3 * np.eye(3)
        b = rng.normal(size=3)
        assert np.allclose(_solve3(a, b), np.linalg.solve(a, b), rtol=1e-10, atol=1e-12)
