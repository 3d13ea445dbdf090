"""The sea's surface (core/sea.py): a submerged hull flies the paper's model unchanged, a hull
out of the water loses its buoyancy, added mass and actuators, and no vehicle climbs out of the
sea however it is driven."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from wpt_service.core.inner_loops import fin_signs
from wpt_service.core.model import ActuatorCommand, load_vehicle
from wpt_service.core.model_names import VEHICLE_NAMES
from wpt_service.core.plant import Environment, PlantState, plant_derivative, step
from wpt_service.core.sea import submerged_fraction


def test_the_submerged_fraction_of_a_circle_cut_by_the_waterline() -> None:
    h = 0.4
    assert submerged_fraction(0.0, h) == 1.0 and submerged_fraction(3.0, h) == 1.0
    assert submerged_fraction(-h, h) == 0.0 and submerged_fraction(-2 * h, h) == 0.0
    assert submerged_fraction(-h / 2, h) == pytest.approx(0.5, abs=1e-12)
    # a quarter of the diameter wet: (pi/3 - sqrt(3)/4) / pi of the circle (a 120 deg segment)
    assert submerged_fraction(-0.75 * h, h) == pytest.approx(
        (math.pi / 3 - math.sqrt(3) / 4) / math.pi, rel=1e-9
    )
    zs = np.linspace(-h, 0.0, 41)
    fractions = [submerged_fraction(float(z), h) for z in zs]
    assert all(a < b for a, b in itertools.pairwise(fractions))


@pytest.mark.parametrize("name", VEHICLE_NAMES)
def test_a_submerged_hull_flies_the_same_model_at_every_depth(name: str) -> None:
    """Nothing of (2) depends on the depth below the surface: the derivative at z = 0 and at
    z = 30 m is the same, bit for bit."""
    veh = load_vehicle(name)
    x = np.array([5.0, -3.0, 0.0, 0.05, -0.1, 1.0, 1.2, 0.1, -0.05, 0.01, 0.02, -0.03])
    x = np.concatenate([x, [0.6 * veh.propeller.max_rpm, 0.1, -0.05]])
    cmd = ActuatorCommand(0.6 * veh.propeller.max_rpm, 0.1, -0.05)
    env = Environment((10.0, -5.0, 3.0, 0.0, 0.0, 0.0))
    deep = x.copy()
    deep[2] = 30.0
    a = plant_derivative(0.0, x, cmd, (veh, env))
    b = plant_derivative(0.0, deep, cmd, (veh, env))
    assert a.tobytes() == b.tobytes()


def test_a_propeller_out_of_the_water_gives_no_thrust() -> None:
    veh = load_vehicle("remus100")
    height = veh.hull_height
    x = np.zeros(15)
    x[2], x[6], x[12] = -height, 1.0, veh.propeller.max_rpm  # the whole hull out
    full = plant_derivative(0.0, x, ActuatorCommand(veh.propeller.max_rpm), (veh, Environment()))
    x[12] = 0.0
    none = plant_derivative(0.0, x, ActuatorCommand(0.0), (veh, Environment()))
    assert full[6] == pytest.approx(none[6], abs=1e-12)
    # and out of the water it falls under its weight: no buoyancy, no added mass
    assert none[8] == pytest.approx(veh.environment.g, rel=0.02)


@pytest.mark.parametrize("name", VEHICLE_NAMES)
def test_no_vehicle_climbs_out_of_the_sea_at_full_rpm_and_planes_hard_up(name: str) -> None:
    """What remus100 did through PX4 before its inner loops fitted it (z = -2e4 m): here the
    fins and the propeller are driven to climb, and the vehicle stays at the surface."""
    veh = load_vehicle(name)
    up = -fin_signs(veh).dive * veh.dive_planes.max_angle  # the planes that pitch the nose up
    s = PlantState(eta=(0.0, 0.0, 10.0, 0.0, 0.0, 0.0), nu=(1.0, 0, 0, 0, 0, 0))
    cmd = ActuatorCommand(veh.propeller.max_rpm, 0.0, up)
    highest = math.inf
    for _ in range(round(180 / 0.02)):
        s = step(s, cmd, 0.02, veh)
        highest = min(highest, s.eta[2])
    assert all(math.isfinite(v) for v in (*s.eta, *s.nu))
    assert -highest < 2.0 * veh.hull_height  # its top is out by at most twice its height
    assert s.eta[2] > -veh.hull_height  # and it ends in the water, not above it


def test_a_positively_buoyant_vehicle_floats_at_the_surface_where_b_s_equals_w() -> None:
    veh = load_vehicle("lauv")  # B = W + 1 N
    s = PlantState(eta=(0.0, 0.0, 2.0, 0.0, 0.0, 0.0))
    for _ in range(round(900 / 0.05)):
        s = step(s, ActuatorCommand(), 0.05, veh)
    height = veh.hull_height
    assert -height < s.eta[2] < 0.0 and abs(s.nu[2]) < 1e-3
    w, b = veh.rigid_body.weight, veh.rigid_body.buoyancy
    assert submerged_fraction(s.eta[2], height) == pytest.approx(w / b, abs=1e-4)
