"""The inner loops' gains from the model (core/inner_loop_design.py): the fins' signs from the
control derivatives, margins against a textbook loop, every bundled vehicle's closed loops
stable with margin, and `wpt vehicle check` naming a thin margin."""

from __future__ import annotations

import copy
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from sim_vehicle.vehicle import SimVehicle
from tests.simworld import SimWorld
from wpt_service.cli.main import main
from wpt_service.core import inner_loop_design as design
from wpt_service.core.inner_loops import fin_signs, inner_gains
from wpt_service.core.manoeuvres import design_speed
from wpt_service.core.model import load_vehicle, vehicle_from_dict, vehicle_path
from wpt_service.core.model_names import VEHICLE_NAMES
from wpt_service.core.plant import Environment, PlantState
from wpt_service.wire.autopilots import PROFILES, px4
from wpt_service.wire.codec import mavlink

GUIDED = [p for p in PROFILES.values() if p.inner_loops]


@pytest.mark.parametrize("name", VEHICLE_NAMES)
def test_the_fins_signs_are_the_signs_of_their_moments(name: str) -> None:
    """N = x_r Y_delta u^2 delta_r and M = -x_s Z_delta u^2 delta_s (Sec. V): remus100's dive
    planes pitch the nose down (a short open-loop run once read them the other way, and the
    pitch loop ran away to -75 deg)."""
    veh = load_vehicle(name)
    signs = fin_signs(veh)
    assert signs.rudder == math.copysign(1.0, veh.rudder.x * veh.rudder.force_coefficient)
    assert signs.dive == math.copysign(1.0, -veh.dive_planes.x * veh.dive_planes.force_coefficient)


def test_remus100s_dive_planes_pitch_it_nose_down() -> None:
    assert fin_signs(load_vehicle("remus100")).dive == -1.0


def test_the_margins_of_an_integrator_with_a_lag_are_the_textbooks() -> None:
    """L(s) = 1 / (s (s + 1)): crossover where w^2 (w^2 + 1) = 1, w_c = 0.786 rad/s, phase
    margin 90 - atan(w_c) = 51.8 deg; the phase never reaches -180 deg: no gain margin."""
    a = np.array([[0.0, 1.0], [0.0, -1.0]])
    b = np.array([0.0, 1.0])
    k = np.array([1.0, 0.0])
    m = design._margins(a, b, k, "test")
    assert m.crossover_rad_s == pytest.approx(0.786, abs=0.01)
    assert m.phase_deg == pytest.approx(51.8, abs=0.5)
    assert math.isinf(m.gain_db)
    # a third pole at -1 brings the phase to -180 at w = 1, where |L| = 1/2: 6.0 dB
    a3 = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    m3 = design._margins(a3, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), "test")
    assert m3.gain_db == pytest.approx(20 * math.log10(2.0), abs=0.2)


@pytest.mark.parametrize("name", VEHICLE_NAMES)
@pytest.mark.parametrize("profile", GUIDED, ids=lambda p: p.name)
def test_every_bundled_vehicles_derived_loops_are_stable_with_margin(name, profile) -> None:
    veh = load_vehicle(name)
    gains = inner_gains(veh)
    assert set(gains.derived) == {"heading_p", "heading_d", "pitch_p", "pitch_d"} | {
        "speed_p",
        "speed_i",
    }
    check = design.check_loops(veh, gains, profile.inner_loops)
    assert check.stable, check
    for m in check.margins:
        assert m.phase_deg >= design.PM_DESIGN_DEG - 1.0, m
        assert m.gain_db >= design.GM_THIN_DB, m
    assert not check.thin


def test_the_design_speed_is_the_papers_or_below_a_slow_vehicles_top_speed() -> None:
    assert design_speed(load_vehicle("nps-auv2")) == 2.0
    lauv = load_vehicle("lauv")
    assert design_speed(lauv) < 2.0


def _px4_world(veh) -> SimWorld:
    return SimWorld(SimVehicle(veh, Environment(), profile=PROFILES["px4"]))


def _send(w: SimWorld, msg) -> None:
    w.link.send(msg)
    end = w.clock.now() + 0.1
    while w.clock.now() < end:
        w.link.receive(end - w.clock.now())


def test_remus100_turns_through_px4_attitude_setpoints_and_holds_its_pitch() -> None:
    """What MAVSDK's offboard.set_attitude(0, 0, 90, 0.8) asked of remus100: the heading
    reaches 90 deg while the pitch stays level (it ran away to -75 deg)."""
    veh = load_vehicle("remus100")
    w = _px4_world(veh)
    v = w.vehicle
    arm = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    _send(w, mavlink.MAVLink_command_long_message(1, 1, arm, 0, 1, 0, 0, 0, 0, 0, 0))

    def attitude() -> None:
        _send(w, px4.attitude_target((1, 1), round(v.t * 1e3), 0.0, math.pi / 2, 0.8))

    for _ in range(12):
        attitude()
    mode = PROFILES["px4"].set_mode_params("OFFBOARD")
    _send(w, mavlink.MAVLink_command_long_message(1, 1, 176, 0, *mode, *[0.0] * (7 - len(mode))))
    assert v.flying
    v.state = PlantState(t=v.t, nu=(1.0, 0, 0, 0, 0, 0))
    worst = 0.0
    for _ in range(600):  # 60 s
        attitude()
        worst = max(worst, abs(v.state.eta[4]))
    assert math.degrees(worst) < 5.0
    assert math.degrees(v.state.eta[5]) == pytest.approx(90.0, abs=3.0)


def _remus_with(tmp_path: Path, inner: dict[str, float]) -> Path:
    data = tomllib.loads(vehicle_path("remus100").read_text())
    units = {"heading_p": "1/rad", "heading_d": "s", "pitch_p": "1/rad", "pitch_d": "s"}
    data["inner_loops"] = {
        k: {"value": v, "unit": units[k], "source": "test"} for k, v in inner.items()
    }
    lines = [f"{k} = {json.dumps(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for section, body in data.items():
        if isinstance(body, dict):
            lines.append(f"[{section}]")
            for k, e in body.items():
                if isinstance(e, dict):
                    val = json.dumps(e["value"]).lower()
                    src = json.dumps(e["source"])
                    lines.append(f'{k} = {{ value = {val}, unit = "{e["unit"]}", source = {src} }}')
                else:
                    lines.append(f"{k} = {json.dumps(e)}")
    f = tmp_path / "remus_fast_pitch.toml"
    f.write_text("\n".join(lines) + "\n")
    vehicle_from_dict(copy.deepcopy(tomllib.loads(f.read_text())), str(f))  # it is valid
    return f


def test_check_prints_each_profiles_inner_loop_margins(tmp_path: Path, capsys) -> None:
    out = tmp_path / "r.json"
    assert main(["vehicle", "check", "remus100", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "derived from the model" in text and "px4       margins" in text
    il = json.loads(out.read_text())["inner_loops"]
    assert [p["profile"] for p in il["profiles"]] == ["px4", "ardupilot"]
    assert all(p["stable"] for p in il["profiles"]) and not il["warnings"]


def test_check_warns_where_a_files_own_gains_leave_a_thin_margin(tmp_path: Path, capsys) -> None:
    """PythonVehicleSimulator's remus100 pitch PID (Kp 5, Kd 2 s per rad of planes) is tuned
    for 0.1 s servos; on this model's 1 s servos its phase margin is thin."""
    d = math.radians(30.0)
    f = _remus_with(tmp_path, {"pitch_p": 5.0 / d, "pitch_d": 2.0 / d})
    assert main(["vehicle", "check", str(f)]) == 0
    warnings = [x for x in capsys.readouterr().out.splitlines() if x.startswith("warning:")]
    assert warnings and all("pitch loop's margins are thin" in x for x in warnings)
    assert {x.split("(")[1].split(")")[0] for x in warnings} == {"px4", "ardupilot"}
