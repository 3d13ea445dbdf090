"""One scenario of `wpt sweep`: the flight its parameters name (sweep_spec.py), flown and
judged. `run_scenario` is a plain function of JSON-able data, so a pool of local processes or a
Dask worker runs it alike, with the same result for the same scenario."""

from __future__ import annotations

import math
import time
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from wpt_service.analysis.recording import effort, steady_cross_track, summarize
from wpt_service.analysis.sweep_spec import Spec, SpecError, vehicle_path
from wpt_service.core.closed_loop import FlightSpec
from wpt_service.core.controller import ControllerConfig, default_config
from wpt_service.core.environment_models import GaussMarkov
from wpt_service.core.estimator import EstimatorConfig
from wpt_service.core.guidance import DEFAULT_THETA_MAX_RAD, Waypoint
from wpt_service.core.manoeuvres import resolve_turn_radius
from wpt_service.core.model import Vehicle, load_vehicle, scaled_vehicle
from wpt_service.core.model_names import VehicleFileError
from wpt_service.core.perturbed_loop import Perturbations, fly
from wpt_service.core.plant import Environment, PlantState
from wpt_service.core.sensors import NavigationErrors
from wpt_service.wire.missions import (
    MissionFileError,
    check_mission_for_vehicle,
    prepare_flight,
    read_mission,
)


@lru_cache(maxsize=8)
def _vehicle(
    name: str, controller: tuple[tuple[str, Any], ...] = ()
) -> tuple[Vehicle, ControllerConfig]:
    """The vehicle and its default controller, with the sweep's overrides of its settings."""
    veh = load_vehicle(name)
    return veh, default_config(veh, **dict(controller))


@lru_cache(maxsize=64)
def _plant(name: str, scales: tuple[tuple[str, float], ...]) -> Vehicle:
    veh = _vehicle(name)[0]
    return scaled_vehicle(veh, dict(scales)) if scales else veh


#: each [guidance] key of wpt's configuration (cli.config.SETTINGS) as prepare_flight's keyword
FLIGHT_KEYWORDS = {
    "acceptance_radius_m": "acceptance_radius",
    "end_of_mission": "end_of_mission",
    "turn_radius_m": "turn_radius",
}


@lru_cache(maxsize=32)
def _mission(
    path: str,
    guidance: tuple[tuple[str, Any], ...] = (),
    theta_max: float = DEFAULT_THETA_MAX_RAD,
    veh: Vehicle | None = None,
) -> tuple[list[Waypoint], tuple[float, float, float]]:
    """The flight of a mission file, with the sweep's [guidance] overrides (none:
    prepare_flight's defaults, 4 m spheres, the paper's switching, then stop; a turn radius
    "auto" is `veh`'s own, manoeuvres.resolve_turn_radius)."""
    given = {FLIGHT_KEYWORDS[k]: v for k, v in guidance}
    if "turn_radius" in given and veh is not None:
        given["turn_radius"] = resolve_turn_radius(given["turn_radius"], veh)
    flight = prepare_flight(read_mission(path), theta_max=theta_max, **given)
    return flight.waypoints, flight.home


@lru_cache(maxsize=64)
def _refusal(path: str, vehicle: str) -> str | None:
    """Why `vehicle` cannot fly the mission file (its envelope: top speed, depth rating,
    wire.missions.check_mission_for_vehicle), or None: such a scenario is refused, by name."""
    mission = read_mission(path)
    try:
        check_mission_for_vehicle(mission, _vehicle(vehicle)[0], None, Path(path).name)
    except MissionFileError as exc:
        return str(exc)
    return None


def preflight(spec: Spec) -> None:
    """Load what every scenario shares as a flight would, before any flies: the vehicles and
    each mission (SpecError naming the specification, the key and the file's own error).
    Loads no kernel (the vehicle's `p` is built when a flight first reads it), so a parent
    whose workers fly starts them sooner."""
    where = "[scenario] vehicle" if dict(spec.arms).get("vehicle") else "[sweep] vehicle"
    for name in spec.vehicles:
        try:
            load_vehicle(name)
        except (VehicleFileError, ValueError) as exc:
            raise SpecError(f"{spec.path}: {where}: {exc}") from None
    for m in spec.missions:
        try:
            _mission(str(spec.path.parent / m))
        except (MissionFileError, ValueError) as exc:
            raise SpecError(f"{spec.path}: [scenario] mission: {exc}") from None


def _section(params: dict[str, Any], prefix: str) -> dict[str, Any]:
    return {k[len(prefix) :]: v for k, v in params.items() if k.startswith(prefix)}


def _process(params: dict[str, Any], name: str, unit: str) -> GaussMarkov | None:
    p = _section(params, f"{name}_variation.")
    if not p or not any(p.get(f"sigma_{unit}", ())):
        return None
    bound = p.get(f"bound_{unit}")
    return GaussMarkov(tuple(p[f"sigma_{unit}"]), p.get("tau_s", 60.0),
                       None if bound is None else tuple(bound))  # fmt: skip


def perturbations(params: dict[str, Any], seed: int) -> Perturbations:
    nav = _section(params, "navigation.")
    if "velocity_bias_mps" in nav:
        nav["velocity_bias_mps"] = tuple(nav["velocity_bias_mps"])
    return Perturbations(
        NavigationErrors(**nav),
        _process(params, "current", "mps"),
        _process(params, "disturbance", "n"),
        seed,
    )


def start_state(params: dict[str, Any], home: tuple[float, float, float]) -> PlantState:
    off = params.get("start_offset_m", (0.0, 0.0, 0.0))
    psi = math.radians(params.get("start_heading_deg", 0.0))
    u0 = params.get("start_speed_mps", 1.5)
    eta = (home[0] + off[0], home[1] + off[1], max(0.0, off[2]), 0.0, 0.0, psi)
    return PlantState(eta=eta, nu=(u0, 0.0, 0.0, 0.0, 0.0, 0.0))


#: every key of a flown scenario's result (a refused plant's has complete and refused)
RESULT_KEYS = (
    "complete",
    "diverged_at_s",
    "grounded_at_s",
    "watch",
    "reached",
    "total",
    "mission_time_s",
    "max_cross_track_m",
    "surge_rms_mps",
    "surge_rms_all_mps",
    "saturation_fraction",
    "w_hat",
    "w_hat_force_error_n",
    "effort_thrust_s",
    "effort_fins",
    "steady_cross_track_m",
    "wall_s",
)


def run_scenario(scenario: dict[str, Any], common: dict[str, Any]) -> dict[str, Any]:
    """Fly one scenario; its record: id, seed, params and the result (metrics)."""
    t0 = time.perf_counter()
    params = scenario["params"]
    overrides = tuple(sorted(common.get("controller", {}).items()))
    vehicle = vehicle_path(params.get("vehicle", common["vehicle"]), common["base"])
    helm = params.get("controller", "paper")  # an arm (sweep_spec.ARM_KEYS), or the paper's
    model, cfg = _vehicle(vehicle, overrides)
    estimator = EstimatorConfig(**common.get("estimator", {}))
    scales = tuple(sorted(_section(params, "plant_scale.").items()))
    mission = str(Path(common["base"]) / params["mission"])
    refused = _refusal(mission, vehicle)
    if refused is not None:  # the vehicle's envelope refuses the mission: not flown
        return {**scenario, "result": {"complete": False, "refused": refused}}
    guidance = tuple(sorted(common.get("guidance", {}).items()))
    waypoints, home = _mission(mission, guidance, cfg.theta_max, model)
    w = tuple(params.get("disturbance_n", (0.0,) * 6))
    cur = params.get("current_mps")
    env = Environment(w, None if cur is None else tuple(cur), params.get("seabed_m", math.inf))
    try:
        plant = _plant(vehicle, scales)
    except ValueError as exc:  # a scaling the physics checks refuse: not flyable
        return {**scenario, "result": {"complete": False, "refused": str(exc)}}
    spec = FlightSpec(
        plant, model, cfg, tuple(waypoints), start_state(params, home), env,
        1.0 / common["rate_hz"], common["duration_s"], helm=helm,
        tuned_on=_vehicle(vehicle)[0],  # the autopilots' loops: on the nominal vehicle
    )  # fmt: skip
    res = fly(spec, perturbations(params, scenario["seed"]), estimator, record=False)
    tr = res.arrays()  # summarize's, effort's and the steady cross-track's
    s = summarize(res, tr)
    crosstrack = [leg["max_cross_track_m"] for leg in s["legs"] if leg["max_cross_track_m"]]
    # the adaptation's figures are the paper's controller's: the other helms learn nothing
    paper = helm == "paper"
    w_err = float(np.linalg.norm(np.subtract(res.final_w_hat[0:3], w[0:3])))
    work = effort(tr, plant.propeller.max_rpm, plant.rudder.max_angle, plant.dive_planes.max_angle)
    result = {
        "complete": res.complete,
        "diverged_at_s": s["diverged_at_s"],
        "grounded_at_s": None if s["grounded"] is None else s["grounded"]["t_s"],
        "watch": s["watch"],
        "reached": s["reached"],
        "total": s["total"],
        "mission_time_s": s["sim_time_s"],
        "max_cross_track_m": max(crosstrack) if crosstrack else None,
        "surge_rms_mps": s["surge_rms_mps"],
        "surge_rms_all_mps": s["surge_rms_all_mps"],
        "saturation_fraction": s["saturation_fraction"],
        "w_hat": s["w_hat"] if paper else None,
        "w_hat_force_error_n": round(w_err, 3) if paper else None,
        **work,
        "steady_cross_track_m": steady_cross_track(res, tr),
        "wall_s": round(time.perf_counter() - t0, 3),
    }
    assert tuple(result) == RESULT_KEYS
    return {**scenario, "result": _finite(result)}


def _finite(value: Any) -> Any:
    """The value with every non-finite float as None (JSON has no NaN; a diverged flight's
    figures may be one), so that the resume file's strict reader takes its own records."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value
