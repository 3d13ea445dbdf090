"""The model the controller flies is never a silent default for a live vehicle: wpt-sim says
which model it is (WPT_MODEL, the extended parameter protocol), `wpt run` refuses one that
disagrees, and against a vehicle that does not say (PX4, ArduSub) it needs --vehicle."""

from __future__ import annotations

import subprocess

import pytest

from sim_vehicle.vehicle import SimVehicle
from tests.conftest import ROOT, WPT, start_sim
from tests.simworld import SimWorld
from wpt_service.core.controller import default_config
from wpt_service.core.model import load_vehicle, scaled_vehicle
from wpt_service.core.plant import PlantState
from wpt_service.service.daemon import Service
from wpt_service.service.dry_run import DryRun
from wpt_service.service.errors import ModelMismatchError
from wpt_service.service.settings import ServiceSettings
from wpt_service.wire.autopilots import PROFILES
from wpt_service.wire.codec import MavCodec, mavlink
from wpt_service.wire.geodesy import DEFAULT_ORIGIN
from wpt_service.wire.missions import waypoint_items
from wpt_service.wire.vehicle_model import MODEL_PARAM, model_of, model_request, model_value

NPS = load_vehicle("nps-auv2")
REMUS = load_vehicle("remus100")
ITEMS = waypoint_items([(25.0, 0.0, 2.0)], DEFAULT_ORIGIN, speed=1.5)
MOVING = PlantState(nu=(1.5, 0.0, 0.0, 0.0, 0.0, 0.0))


class SilentOnModel(SimVehicle):
    """A vehicle that answers no extended parameter, as PX4 and ArduSub do not."""

    def handle(self, msg, now, wall=None):  # type: ignore[no-untyped-def]
        if msg.get_type().startswith("PARAM_EXT"):
            return []
        return super().handle(msg, now, wall)


def fly(plant: SimVehicle, model=NPS, model_from: str | None = None, kind=Service):  # type: ignore[no-untyped-def]
    w, lines = SimWorld(plant), []
    settings = ServiceSettings(model_from=model_from)
    svc = kind(
        w.link, model, default_config(model), ITEMS, settings, out=lines.append, clock=w.clock
    )
    return w, svc, lines


def test_the_simulator_says_its_vehicle_files_name_also_when_scaled() -> None:
    sim = SimVehicle(scaled_vehicle(REMUS, {"damping": 1.2}))
    codec = MavCodec(255, 190)
    asked = codec.decode(codec.encode(model_request((1, 1))))[0]
    (answer,) = sim.handle(asked, 0.0)
    assert model_of(answer) == "remus100"
    assert answer.param_type == mavlink.MAV_PARAM_EXT_TYPE_CUSTOM
    # by index (0 of 1) and in a list; another name or index gets nothing
    by_index = mavlink.MAVLink_param_ext_request_read_message(1, 1, b"", 0)
    assert model_of(sim.handle(by_index, 0.0)[0]) == "remus100"
    assert model_of(sim.handle(mavlink.MAVLink_param_ext_request_list_message(1, 1), 0.0)[0])
    assert sim.handle(mavlink.MAVLink_param_ext_request_read_message(1, 1, b"OTHER", -1), 0.0) == []


def test_the_model_parameter_is_read_only() -> None:
    sim = SimVehicle(REMUS)
    set_it = mavlink.MAVLink_param_ext_set_message(
        1, 1, MODEL_PARAM.encode(), b"nps-auv2", mavlink.MAV_PARAM_EXT_TYPE_CUSTOM
    )
    (ack,) = sim.handle(set_it, 0.0)
    assert ack.get_type() == "PARAM_EXT_ACK" and ack.param_result == mavlink.PARAM_ACK_FAILED
    assert sim.model == "remus100" and sim.counters.params_refused == 1


def test_a_model_name_too_long_for_the_parameter_is_refused() -> None:
    with pytest.raises(ValueError, match="does not fit 128"):
        model_value("x" * 129)


def test_the_default_model_against_another_vehicle_is_refused_before_anything_is_sent() -> None:
    w, svc, _ = fly(SimVehicle(REMUS, start=MOVING))
    with pytest.raises(ModelMismatchError) as err:
        svc.run()
    text = str(err.value)
    assert "says it is remus100 (WPT_MODEL)" in text
    assert "nps-auv2 (the default, as no --vehicle was given)" in text
    assert "give --vehicle remus100" in text and "nothing was sent" in text
    assert not w.vehicle.mission.mission and not w.vehicle.armed


def test_a_given_model_the_vehicle_is_not_is_refused() -> None:
    w, svc, _ = fly(SimVehicle(NPS, start=MOVING), REMUS, "--vehicle")
    with pytest.raises(
        ModelMismatchError, match=r"remus100 \(as --vehicle says\): give --vehicle nps-auv2"
    ):
        svc.run()
    assert not w.vehicle.mission.mission


def test_a_confirmed_default_flies_and_the_line_says_where_the_model_came_from() -> None:
    _, svc, lines = fly(SimVehicle(NPS, start=MOVING))
    assert svc.run() is True
    assert "model: nps-auv2 (the default; the vehicle says nps-auv2)" in lines


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_a_vehicle_that_does_not_say_needs_a_model(profile: str) -> None:
    plant = SilentOnModel(NPS, origin=DEFAULT_ORIGIN, profile=PROFILES[profile], start=MOVING)
    w, svc, _ = fly(plant)
    with pytest.raises(ModelMismatchError) as err:
        svc.run()
    title = PROFILES[profile].title
    assert f"system 1 ({title}) does not say which vehicle it is" in str(err.value)
    assert "give --vehicle NAME|FILE.toml" in str(err.value)
    assert not w.vehicle.mission.mission and not w.vehicle.armed


def test_a_vehicle_that_does_not_say_is_flown_with_the_given_model() -> None:
    plant = SilentOnModel(NPS, profile=PROFILES["px4"], start=MOVING)
    _, svc, lines = fly(plant, NPS, "--vehicle")
    assert svc.run() is True
    assert "model: nps-auv2 (--vehicle; the vehicle does not say)" in lines


def test_the_dry_run_prints_the_model_and_its_source() -> None:
    _, svc, lines = fly(SimVehicle(NPS, start=MOVING), NPS, "--vehicle", kind=DryRun)
    assert svc.inspect() == []
    assert "model: nps-auv2 (--vehicle; the vehicle says nps-auv2)" in lines


def test_wpt_run_without_vehicle_against_a_remus100_simulator_says_what_to_give() -> None:
    sim = start_sim("--vehicle", "remus100")
    try:
        done = subprocess.run(
            [*WPT, "run", "--connect", sim.url, "--timeout", "20"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        sim.stop()
    assert done.returncode == 2, done.stdout + done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("wpt: system 1 (wpt-sim's interface) says it is remus100 (WPT_MODEL)"), (
        last
    )
    assert last.endswith("give --vehicle remus100; nothing was sent"), last
    assert "Traceback" not in done.stderr
    assert sim.report()["received"]["setpoints"] == 0
