"""The service configuration: defaults, then --config, then flags, each value's origin told;
a bad file names the file and the key, and nothing runs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from wpt_service.cli.config import SETTINGS, controller_config, resolve, show
from wpt_service.cli.main import build_parser, main
from wpt_service.cli.output import EXIT_BAD_INPUT
from wpt_service.cmdline.args import BadInputError
from wpt_service.core.controller import PAPER_GAINS
from wpt_service.core.model import load_vehicle
from wpt_service.wire.missions import Mission, waypoint_items, write_plan


def conf_for(*argv: str):
    return resolve(build_parser().parse_args(["config", "show", *argv]))


def write(tmp_path: Path, text: str) -> Path:
    f = tmp_path / "wpt.toml"
    f.write_text(text)
    return f


def test_without_a_file_every_value_is_its_default() -> None:
    conf = conf_for()
    for s in SETTINGS:
        assert conf[s.key] == s.default and conf.origins[s.key] == "default"


def test_a_flag_overrides_the_file_which_overrides_the_default(tmp_path: Path) -> None:
    f = write(tmp_path, "[service]\nrate_hz = 20\nlink_timeout_s = 3\n[controller]\nk = 0.3\n")
    conf = conf_for("--config", str(f), "--rate", "25", "--no-adapt")
    assert conf["service.rate_hz"] == 25.0 and conf.origins["service.rate_hz"] == "flag --rate"
    assert conf["service.link_timeout_s"] == 3.0
    assert conf.origins["service.link_timeout_s"] == f"file {f}"
    assert conf["controller.adapt"] is False and conf["controller.k"] == 0.3
    assert conf.origins["controller.theta_max_deg"] == "default"


def test_show_prints_toml_that_reads_back_as_the_same_configuration(tmp_path: Path) -> None:
    f = write(tmp_path, '[controller]\ngains = "paper"\ntheta_max_deg = 25\n')
    again = write(tmp_path, show(conf_for("--config", str(f), "--rate", "10")))
    conf = conf_for("--config", str(again))
    assert conf["controller.gains"] == "paper" and conf["controller.theta_max_deg"] == 25.0
    assert conf["service.rate_hz"] == 10.0


BAD = [
    ("[controler]\nk = 1\n", r"unknown section \[controler\]"),
    ("rate_hz = 10\n", r"key 'rate_hz' outside its section: write it under \[service\]"),
    ("[controller]\nkk = 1\n", r"unknown key controller.kk \(known: gains, k, "),
    ("[controller]\nk = -1\n", r"controller.k: -1 must be a positive number \(1/s\)"),
    ("[controller]\nk = [1, 2]\n", r"controller.k: expected a number \(1/s\)"),
    ('[controller]\nloop = "fast"\n', r"controller.loop: expected one of exact, actuator"),
    ("[controller]\nadapt = 1\n", r"controller.adapt: expected true or false"),
    ('[controller]\ngains = "explicit"\nK = [1, 1, 1]\n', r'gains = "explicit" needs'),
    ("[controller]\nK = [1, 1, 1]\n", r"controller.K apply only with gains = \"explicit\""),
    ("[service\n", r"not valid TOML"),
    ("[controller]\ncommand_filter_s = -0.1\n", r"command_filter_s: -0.1 must be zero or a pos"),
    ("[estimator]\nheading_noise_deg = -1\n", r"heading_noise_deg: -1 must be zero or a pos"),
    ("[estimator]\nvelocity_bias_mps = [0.01, 0.01]\n", r"velocity_bias_mps: expected a list of 3"),
    ("[estimator]\nenabled = 0\n", r"estimator.enabled: expected true or false"),
]


@pytest.mark.parametrize(("text", "message"), BAD)
def test_a_bad_file_names_the_file_and_the_key(tmp_path: Path, text: str, message: str) -> None:
    f = write(tmp_path, text)
    with pytest.raises(BadInputError, match=message) as err:
        resolve(build_parser().parse_args(["config", "show", "--config", str(f)]))
    assert str(f) in str(err.value)


def test_the_estimator_runs_in_wpt_run_only_with_the_navigations_figures(tmp_path: Path) -> None:
    from wpt_service.cli.config import describe_estimator, service_settings

    assert service_settings(conf_for(), 5.0, None).estimator is None
    assert "not run" in describe_estimator(conf_for())
    f = write(tmp_path, "[estimator]\nposition_noise_m = 0.5\nheading_noise_deg = 0.5\n")
    conf = conf_for("--config", str(f))
    est = service_settings(conf, 5.0, None).estimator
    assert est is not None and est.noise is not None
    assert est.noise[0] == est.noise[1] == 0.5 and math.isclose(est.noise[5], math.radians(0.5))
    assert est.noise[6] == 0.0 and est.velocity_bias == (0.01, 0.01, 0.01)
    assert describe_estimator(conf).startswith("state estimate: on")
    off = write(tmp_path, "[estimator]\nenabled = false\nposition_noise_m = 0.5\n")
    assert service_settings(conf_for("--config", str(off)), 5.0, None).estimator is None
    assert "off" in describe_estimator(conf_for("--config", str(off)))


def test_the_fin_command_filter_reaches_the_controller(tmp_path: Path) -> None:
    f = write(tmp_path, "[controller]\ncommand_filter_s = 0.2\n")
    cfg = controller_config(conf_for("--config", str(f)), load_vehicle("nps-auv2"))
    assert cfg.command_filter_s == 0.2
    assert controller_config(conf_for(), load_vehicle("nps-auv2")).command_filter_s == 0.0


def test_explicit_gains_reach_the_controller(tmp_path: Path) -> None:
    f = write(
        tmp_path,
        '[controller]\ngains = "explicit"\nK = [0.1, 0.2, 0.3]\nC = [1, 2, 3, 4, 5, 6]\n'
        "Gamma = [6, 5, 4, 3, 2, 1]\ntheta_max_deg = 20\nu_guard_mps = 0.7\n",
    )
    cfg = controller_config(conf_for("--config", str(f)), load_vehicle("remus100"))
    assert cfg.gains.k == (0.1, 0.2, 0.3) and cfg.gains.gamma == (6, 5, 4, 3, 2, 1)
    assert cfg.theta_max == pytest.approx(math.radians(20)) and cfg.u_guard == 0.7
    assert cfg.state_bound is not None  # the vehicle's bounds stay


def test_the_gains_flag_overrides_the_files_rule(tmp_path: Path) -> None:
    f = write(tmp_path, '[controller]\ngains = "scaled"\nk = 0.5\n')
    cfg = controller_config(conf_for("--config", str(f), "--gains", "paper"), load_vehicle("lauv"))
    assert cfg.gains == PAPER_GAINS


def test_simulate_flies_with_the_configuration(tmp_path: Path) -> None:
    plan = tmp_path / "p.plan"
    items = waypoint_items([(40.0, 0.0, 3.0)], speed=1.5)
    write_plan(Mission(items=items, home=(63.44, 10.4, 0.0)), plan)
    f = write(tmp_path, '[controller]\ngains = "paper"\n[guidance]\nacceptance_radius_m = 6\n')
    out = tmp_path / "s.json"
    assert main(["simulate", str(plan), "--config", str(f), "--json", str(out)]) == 0
    s = json.loads(out.read_text())
    assert s["gains"] == "paper" and s["waypoints"][0]["acceptance_radius_m"] == 6.0
    assert 4.0 < s["waypoints"][0]["passing_distance_m"] <= 6.0  # switched on the 6 m sphere


def test_simulate_with_a_bad_configuration_exits_2(tmp_path: Path, capsys) -> None:
    f = write(tmp_path, "[service]\nrate_hz = 0\n")
    assert main(["simulate", "missions/case_study.plan", "--config", str(f)]) == EXIT_BAD_INPUT
    assert "service.rate_hz: 0 must be a positive number (Hz)" in capsys.readouterr().err


def test_plant_scale_changes_the_plant_not_the_controllers_model(tmp_path: Path) -> None:
    """A plant with a quarter of the thrust (top speed ~1.5 m/s) cannot hold a 2 m/s mission;
    a controller whose model had the weak propeller would instead over-command the nominal one."""
    plan = tmp_path / "p.plan"
    items = waypoint_items([(150.0, 0.0, 3.0)], speed=2.0)
    write_plan(Mission(items=items, home=(63.44, 10.4, 0.0)), plan)
    runs = {}
    for name, extra in (("nominal", []), ("weak", ["--plant-scale", "thrust=0.25"])):
        out = tmp_path / f"{name}.json"
        main(["simulate", str(plan), "--u0", "1.0", *extra, "--json", str(out)])
        runs[name] = json.loads(out.read_text())
    assert runs["weak"]["plant"].endswith("(thrust=0.25)") and runs["weak"]["vehicle"] == "nps-auv2"
    nominal, weak = runs["nominal"]["surge_rms_all_mps"], runs["weak"]["surge_rms_all_mps"]
    assert nominal < 0.2 < 0.5 < weak


def test_simulate_surfaces_at_the_end_when_configured(tmp_path: Path) -> None:
    # a way-point the vehicle does not dive past: the surface one is then met from below (the
    # sea has a surface: core/sea.py; a vehicle that overshot to 10 m at 40 m and climbed
    # met the surface beyond the way-point and circled it)
    plan = tmp_path / "p.plan"
    write_plan(
        Mission(items=waypoint_items([(60.0, 0.0, 4.0)], speed=1.5), home=(63.44, 10.4, 0.0)), plan
    )
    f = write(tmp_path, '[guidance]\nend_of_mission = "surface"\n')
    out = tmp_path / "s.json"
    assert main(["simulate", str(plan), "--config", str(f), "--json", str(out)]) == 0
    wps = json.loads(out.read_text())["waypoints"]
    assert len(wps) == 2 and wps[1]["ned_m"][2] == 0.0 and wps[1]["reached"]


def test_the_turn_radius_reaches_wpt_run_and_a_negative_one_is_refused(tmp_path: Path) -> None:
    from wpt_service.cli.config import service_settings

    assert service_settings(conf_for(), 5.0, None).turn_radius == 0.0  # the paper's switching
    f = write(tmp_path, "[guidance]\nturn_radius_m = 15.1\n")
    assert service_settings(conf_for("--config", str(f)), 5.0, None).turn_radius == 15.1
    bad = write(tmp_path, "[guidance]\nturn_radius_m = -1.0\n")
    with pytest.raises(BadInputError, match=r"guidance\.turn_radius_m") as err:
        conf_for("--config", str(bad))
    assert str(bad) in str(err.value)


def test_turn_radius_auto_is_the_vehicles_own_turning_radius(tmp_path: Path) -> None:
    from wpt_service.cli.config import service_settings
    from wpt_service.core.manoeuvres import turning_radius
    from wpt_service.core.model import load_vehicle

    f = write(tmp_path, '[guidance]\nturn_radius_m = "auto"\n')
    conf = conf_for("--config", str(f))
    remus = load_vehicle("remus100")
    assert service_settings(conf, 5.0, None, veh=remus).turn_radius == turning_radius(remus)
    assert 5.0 < turning_radius(remus) < 7.0  # half the 12 m diameter wpt vehicle check prints
    with pytest.raises(BadInputError, match="needs the vehicle"):
        service_settings(conf, 5.0, None)
    bad = write(tmp_path, '[guidance]\nturn_radius_m = "wide"\n')
    with pytest.raises(
        BadInputError, match=r'guidance\.turn_radius_m: expected a number \(m\) or "auto"'
    ):
        conf_for("--config", str(bad))
