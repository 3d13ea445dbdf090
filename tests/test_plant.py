"""The simulator's plant: energy, published/physical checks and RK4 convergence."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from wpt_service.core.model import load_vehicle, potential_energy
from wpt_service.core.plant import ActuatorCommand, Environment, PlantState, step

DEEP = (0.0, 0.0, 50.0, 0.0, 0.0, 0.0)  # m: clear of the surface (core/sea.py)
NPS = load_vehicle("nps-auv2")
REMUS = load_vehicle("remus100")
DT = 0.02  # s, the 50 Hz control period


def run(veh, state, cmd, seconds, env=Environment(), dt=DT):
    for _ in range(round(seconds / dt)):
        state = step(state, cmd, dt, veh, env)
    return state


def energy(veh, s: PlantState) -> float:
    nu = np.array(s.nu)
    return 0.5 * nu @ veh.mass_matrix() @ nu + potential_energy(veh, s.eta)


@pytest.mark.parametrize("veh", [NPS, REMUS], ids=lambda v: v.name)
def test_energy_never_increases_without_thrust_or_disturbance(veh) -> None:
    assert veh.rigid_body.weight == veh.rigid_body.buoyancy
    rng = np.random.default_rng(7)
    for _ in range(3):
        nu = tuple(rng.uniform(-1, 1, 3)) + tuple(rng.uniform(-0.3, 0.3, 3))
        eta = (0.0, 0.0, 10.0, *rng.uniform(-0.5, 0.5, 3))
        s = PlantState(eta=eta, nu=nu)
        e_prev = energy(veh, s)
        for _ in range(1500):  # 30 s
            s = step(s, ActuatorCommand(), DT, veh)
            e = energy(veh, s)
            assert e <= e_prev + 1e-9 * (1 + abs(e_prev))
            e_prev = e
        assert e_prev < energy(veh, PlantState(eta=eta, nu=nu))


@pytest.mark.parametrize(
    ("veh", "rpm", "expected", "tol"),
    [(NPS, 230.0, 3.0, 0.15), (REMUS, 1525.0, 2.5, 0.15)],
    ids=["nps-auv2", "remus100"],
)
def test_steady_surge_speed_at_max_rpm(veh, rpm, expected, tol) -> None:
    # NPS: 230 rpm reaches ~3 m/s (issue 2, paper Sec. V); REMUS: 1525 rpm ~2.5 m/s (Prestero)
    s = run(
        veh, PlantState(eta=DEEP, nu=(1.0, 0, 0, 0, 0, 0), rpm=rpm), ActuatorCommand(rpm=rpm), 200
    )
    assert s.nu[0] == pytest.approx(expected, abs=tol)
    # the propeller torque rolls the hull a little; straight running stays straight
    assert abs(s.nu[1]) < 0.01 and abs(s.nu[5]) < 0.01


def turning_radius(veh, rpm: float, rudder_deg: float, seconds: float) -> tuple[float, float]:
    s = run(
        veh, PlantState(eta=DEEP, nu=(2.0, 0, 0, 0, 0, 0), rpm=rpm), ActuatorCommand(rpm=rpm), 60
    )
    cmd = ActuatorCommand(rpm=rpm, rudder=math.radians(rudder_deg))
    s = run(veh, s, cmd, seconds)  # settle into the turn
    xs, ys = [], []
    for _ in range(round(seconds / DT)):
        s = step(s, cmd, DT, veh)
        xs.append(s.eta[0])
        ys.append(s.eta[1])
    # least-squares circle through the track
    a = np.column_stack([xs, ys, np.ones(len(xs))])
    b = -(np.array(xs) ** 2 + np.array(ys) ** 2)
    c = np.linalg.lstsq(a, b, rcond=None)[0]
    radius = math.sqrt(c[0] ** 2 / 4 + c[1] ** 2 / 4 - c[2])
    speed = math.hypot(*s.nu[0:2])
    return radius, speed


def test_nps_steady_turn_at_20_deg_rudder() -> None:
    # ~2 m/s: thrust 55.4 u^2 = 222 N -> 153 rpm; Fossen's MSS model turns with ~18 m radius
    # at 20 deg rudder and 2 m/s
    radius, speed = turning_radius(NPS, 153.0, 20.0, 120)
    assert 1.0 < speed < 2.2
    assert 10.0 < radius < 30.0


def test_remus_steady_turn_at_15_deg_rudder() -> None:
    # Prestero 2001 / MSS remus100: minimum turning radius ~10 m
    radius, _ = turning_radius(REMUS, 1300.0, 15.0, 60)
    assert 5.0 < radius < 20.0


def test_constant_disturbance_gives_the_expected_steady_drift() -> None:
    # No thrust, w = 100 N north: drift where drag balances w. Surge drag of nps-auv2:
    # X_uu u^2 + D_ls exp(-3u) u (data file) -> solve for u, expect it within 1 %.
    w = 100.0
    dq, dls = NPS.damping.quadratic[0], NPS.damping.linear_low_speed[0]
    u_exp = brentq(lambda u: dq * u * u + dls * math.exp(-3 * u) * u - w, 0.01, 5)
    env = Environment(disturbance=(w, 0, 0, 0, 0, 0))
    s = run(NPS, PlantState(eta=DEEP), ActuatorCommand(), 400, env)
    assert s.nu[0] == pytest.approx(u_exp, rel=0.01)
    assert abs(s.eta[1]) < 0.05 and abs(s.eta[5]) < 1e-3
    # and 100 N east with heading north: sway drift against the cross-flow drag
    dqv, dlsv = NPS.damping.quadratic[1], NPS.damping.linear_low_speed[1]
    v_exp = brentq(lambda v: dqv * v * v + dlsv * math.exp(-3 * v) * v - w, 0.01, 5)
    s = run(
        NPS,
        PlantState(eta=DEEP),
        ActuatorCommand(),
        400,
        Environment(disturbance=(0, w, 0, 0, 0, 0)),
    )
    assert s.nu[1] == pytest.approx(v_exp, rel=0.01)


def test_current_carries_the_vehicle_along() -> None:
    # a vehicle at rest in a 0.5 m/s east current ends up drifting with it
    env = Environment(current_ned=(0.0, 0.5, 0.0))
    s = run(NPS, PlantState(eta=DEEP), ActuatorCommand(), 300, env)
    v_east = (s.eta[1] - run(NPS, s, ActuatorCommand(), 10, env).eta[1]) / -10
    assert v_east == pytest.approx(0.5, abs=0.02)


def test_actuators_respect_their_limits() -> None:
    cmd = ActuatorCommand(rpm=1e6, rudder=math.radians(90), dive=-math.radians(90))
    s = PlantState(eta=DEEP, nu=(2.0, 0, 0, 0, 0, 0))
    s1 = run(NPS, s, cmd, 1.0)
    # 10 deg/s: after 1 s the fins are at most 10 deg out
    assert math.degrees(s1.rudder) == pytest.approx(10.0, abs=0.05)
    assert math.degrees(s1.dive) == pytest.approx(-10.0, abs=0.05)
    s5 = run(NPS, s1, cmd, 4.0)
    assert math.degrees(s5.rudder) == pytest.approx(20.0, abs=1e-6)
    assert s5.rpm == pytest.approx(230.0, abs=1e-6)
    # non-finite commands are neutral
    s6 = run(NPS, s5, ActuatorCommand(rpm=math.nan, rudder=math.inf, dive=0.0), 5.0)
    assert abs(s6.rpm) < 1e-3 and abs(s6.rudder) < 1e-9


@pytest.mark.parametrize("veh", [NPS, REMUS], ids=lambda v: v.name)
def test_rk4_converges_when_the_step_is_halved(veh) -> None:
    # 100 s of a diving turn held at 50 Hz; substeps 1 vs 2 vs 4.
    rpm = 0.8 * veh.propeller.max_rpm
    cmd = ActuatorCommand(rpm=rpm, rudder=math.radians(10), dive=math.radians(-5))
    s0 = PlantState(nu=(1.5, 0, 0, 0, 0, 0), eta=(0, 0, 5.0, 0, 0, 0))

    def traj(substeps: int) -> np.ndarray:
        s, out = s0, []
        for _ in range(5000):
            s = step(s, cmd, DT, veh, substeps=substeps)
            out.append(s.eta[0:3])
        return np.array(out)

    a, b, c = traj(1), traj(2), traj(4)
    err1 = np.abs(a - c).max()
    err2 = np.abs(b - c).max()
    assert err1 < 1e-2  # m, over a path of ~200 m
    assert err2 < err1  # and halving the step reduces the error
