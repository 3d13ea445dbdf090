"""The sea's surface (core/sea.py): a submerged hull flies the paper's model unchanged, a hull
out of the water loses its buoyancy, added mass and actuators, and no vehicle climbs out of the
sea however it is driven."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sim_vehicle.vehicle import SimVehicle
from wpt_service.cli.main import main
from wpt_service.cli.output import EXIT_BAD_INPUT, EXIT_GROUNDED
from wpt_service.core.closed_loop import FlightSpec, run_closed_loop, run_stepwise
from wpt_service.core.controller import default_config
from wpt_service.core.inner_loops import fin_signs
from wpt_service.core.model import ActuatorCommand, load_vehicle
from wpt_service.core.model_names import VEHICLE_NAMES
from wpt_service.core.perturbed_loop import run_perturbed
from wpt_service.core.plant import Environment, PlantState, plant_derivative, step
from wpt_service.core.sea import submerged_fraction
from wpt_service.wire.geodesy import to_ned
from wpt_service.wire.missions import mission_waypoints, read_plan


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


# --------------------------------------------------------------------------- the seabed

CASE = Path(__file__).resolve().parent.parent / "missions" / "case_study.plan"


def _case_spec(seabed: float):
    veh = load_vehicle("nps-auv2")
    m = read_plan(CASE)
    origin = m.home[0:2]
    home = to_ned(*m.home, origin)
    start = PlantState(eta=(home[0], home[1], 0, 0, 0, 0), nu=(1.5, 0, 0, 0, 0, 0))
    env = Environment((100.0, 100.0, 100.0, 0.0, 0.0, 0.0), seabed=seabed)
    wps = tuple(mission_waypoints(m, origin))
    return FlightSpec(veh, veh, default_config(veh), wps, start, env=env, duration=400.0)


def test_every_loop_ends_the_flight_where_the_hull_touches_the_seabed() -> None:
    """The case study dives to 30 m; a seabed at 31.3 m is 0.17 m under its 1.13 m hull there
    and it overshoots: grounded, by name, at the same step in the compiled, per-step and
    perturbed loops."""
    spec = _case_spec(31.3)
    res = run_closed_loop(spec)
    assert res.grounded is not None and res.diverged_at is None and not res.complete
    t, depth = res.grounded
    assert 0.0 < t < 400.0
    assert depth + spec.truth.hull_height >= 31.3 > depth
    assert run_stepwise(spec).grounded == res.grounded
    assert run_perturbed(spec).grounded == res.grounded
    clear = run_closed_loop(_case_spec(40.0))  # deep enough: the flight as without a seabed
    assert clear.complete and clear.grounded is None
    assert clear.sim_time_s == run_closed_loop(_case_spec(math.inf)).sim_time_s


def test_simulate_names_the_grounding_and_exits_6(tmp_path: Path, capsys) -> None:
    out = tmp_path / "g.json"
    args = ["simulate", str(CASE), "--disturbance", "100,100,100,0,0,0", "--json", str(out)]
    assert main([*args, "--seabed", "31.3"]) == EXIT_GROUNDED
    assert "wpt: grounded at t = " in capsys.readouterr().err
    grounded = json.loads(out.read_text())["grounded"]
    assert grounded["depth_m"] > 30.0 and grounded["t_s"] > 0


def test_a_way_point_at_the_seabed_is_refused_by_item_before_anything_flies(
    tmp_path: Path, capsys
) -> None:
    out = tmp_path / "g.json"
    assert main(["simulate", str(CASE), "--seabed", "25", "--json", str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "way-point 4 (mission item 5) at depth 30 m" in err and "--seabed" in err
    assert not out.exists()


def test_wpt_sim_stops_a_vehicle_on_the_seabed_and_says_so_once() -> None:
    veh = load_vehicle("remus100")
    start = PlantState(eta=(0.0, 0.0, 4.5, 0.0, 0.0, 0.0), nu=(0.0, 0.0, 0.5, 0.0, 0.0, 0.0))
    sim = SimVehicle(veh, Environment(seabed=5.0), start=start)
    texts = []
    for _ in range(100):  # 2 s
        texts += [m.text for m in sim.advance() if m.get_type() == "STATUSTEXT"]
    assert sim.grounded is not None
    assert [t for t in texts if t.startswith("grounded at t = ")] == texts and len(texts) == 1
    resting = sim.state.eta
    sim.advance()
    assert sim.state.eta == resting and sim.state.nu == (0.0,) * 6
    assert sim.status()["grounded"]["depth_m"] == pytest.approx(sim.grounded[1])


def test_the_configurations_seabed_reaches_simulate_and_the_flag_overrides_it(
    tmp_path: Path, capsys
) -> None:
    conf = tmp_path / "sea.toml"
    conf.write_text("[sea]\nseabed_m = 31.3\n")
    args = ["simulate", str(CASE), "--disturbance", "100,100,100,0,0,0", "--config", str(conf)]
    assert main(args) == EXIT_GROUNDED
    assert main([*args, "--seabed", "40"]) == 0
    capsys.readouterr()


def test_a_sweep_scenario_on_a_seabed_is_recorded_grounded(tmp_path: Path, capsys) -> None:
    spec = tmp_path / "sea.toml"
    spec.write_text(
        f'[sweep]\nsampling = "grid"\nduration_s = 400.0\n[scenario]\nmission = "{CASE}"\n'
        "disturbance_n = [100.0, 100.0, 100.0, 0.0, 0.0, 0.0]\n"
        "seabed_m = [31.3, 40.0]\n"
    )
    out = tmp_path / "records.jsonl"
    main(["sweep", str(spec), "--workers", "1", "-o", str(out)])
    records = [json.loads(line) for line in out.read_text().splitlines()]
    by_bed = {r["params"]["seabed_m"]: r["result"] for r in records}
    assert by_bed[31.3]["grounded_at_s"] > 0 and not by_bed[31.3]["complete"]
    assert by_bed[40.0]["grounded_at_s"] is None and by_bed[40.0]["complete"]
    assert "grounded" in capsys.readouterr().out
