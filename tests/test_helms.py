"""The helms (core/helms.py): the paper's controller against LOS over the autopilots' inner
loops and a PID, as compiled offline flights. One home: the offline px4 and ardupilot helms
fly the flight `wpt run` flies against `wpt-sim --autopilot px4|ardupilot` (the same inner-
loop kernels, core/inner_loops.py), within a stated tolerance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sim_vehicle.vehicle import SimVehicle
from tests.simworld import SimWorld
from wpt_service.core.closed_loop import FlightSpec, run_closed_loop
from wpt_service.core.controller import default_config
from wpt_service.core.helms import HELMS, helm_row
from wpt_service.core.inner_loops import H_DEPTH_I, H_DEPTH_P, H_HEADING_I, H_KIND, inner_gains
from wpt_service.core.model import load_vehicle
from wpt_service.core.plant import Environment, PlantState
from wpt_service.service.daemon import Service
from wpt_service.wire.autopilots import PROFILES
from wpt_service.wire.missions import mission_waypoints, read_plan

ROOT = Path(__file__).resolve().parent.parent
VEH = load_vehicle("nps-auv2")
PLAN = read_plan(ROOT / "missions" / "case_study.plan")
PAPER_W = Environment((100.0, 100.0, 100.0, 0.0, 0.0, 0.0))


def test_every_helm_has_a_kind_of_its_own_and_the_pid_its_outer_loops() -> None:
    kinds = {name: int(helm_row(name, VEH, VEH)[H_KIND]) for name in HELMS}
    assert sorted(kinds.values()) == list(range(len(HELMS))) and kinds["paper"] == 0
    pid = helm_row("pid", VEH, VEH)
    assert pid[H_HEADING_I] > 0 and pid[H_DEPTH_P] > 0 and pid[H_DEPTH_I] > 0
    assert helm_row("px4", VEH, VEH)[H_DEPTH_P] == 0.0  # the autopilots have no depth loop


def test_the_autopilots_helms_are_tuned_on_the_vehicle_and_the_pid_on_the_model() -> None:
    """An autopilot is tuned on the vehicle it flies (the plant); the PID is the controller's
    own, derived on its model."""
    heavy = load_vehicle("remus100")
    px4 = helm_row("px4", VEH, heavy)
    pid = helm_row("pid", VEH, heavy)
    assert px4[1] == pytest.approx(inner_gains(heavy).heading_p)
    assert pid[1] == pytest.approx(inner_gains(VEH).heading_p)


def _truth_and_service(profile: str) -> tuple[dict[float, PlantState], Service]:
    """The case study through wpt-sim's `profile` (in-process, tests/simworld.py): every step's
    true state by vehicle time, and the service that flew it."""
    sim = SimVehicle(VEH, PAPER_W, origin=PLAN.home[0:2], profile=PROFILES[profile])
    sim.state = PlantState(nu=(1.5, 0, 0, 0, 0, 0))
    w = SimWorld(sim)
    truth: dict[float, PlantState] = {}
    w.on_step = lambda world: truth.__setitem__(round(world.vehicle.t, 4), world.vehicle.state)
    svc = Service(w.link, VEH, default_config(VEH), PLAN.items, out=lambda s: None, clock=w.clock)
    assert svc.run() is True
    return truth, svc


@pytest.mark.slow
@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_the_offline_helm_flies_the_flight_wpt_run_flies_against_wpt_sim(profile: str) -> None:
    """From the state at the service's first control period on, the offline helm's flight
    and the SITL flight agree within 5 cm of position over the whole case study. Not to
    the last digit: the setpoints cross the wire in float32 (the attitude quaternion, the
    thrust, the velocity), and the service sees the state in float32 (ODOMETRY; ArduSub's
    ATTITUDE and LOCAL_POSITION_NED), and these rounding differences grow along 250 s."""
    truth, svc = _truth_and_service(profile)
    seen = svc.trace.arrays()
    t0 = round(float(seen["t"][0]), 4)
    start = truth[t0]
    wps = mission_waypoints(PLAN, PLAN.home[0:2])
    spec = FlightSpec(VEH, VEH, default_config(VEH), wps, start, PAPER_W, 0.02, 400.0,
                      helm=profile)  # fmt: skip
    res = run_closed_loop(spec)
    assert res.complete and len(svc.events) == len(res.events) == 6
    off = res.arrays()
    diffs = []
    for t, eta in zip(off["t"], off["eta"], strict=True):
        s = truth.get(round(float(t), 4))
        if s is not None:
            diffs.append(np.abs(np.subtract(s.eta[0:3], eta[0:3])).max())
    assert len(diffs) > 10_000
    worst = max(diffs)
    print(f"{profile}: max position difference {worst:.3e} m over {len(diffs)} samples")
    assert worst < 0.05
    times = [e.t for e in svc.events], [e.t for e in res.events]
    assert np.allclose(*times, atol=0.5), times


def test_the_other_helms_fly_on_the_navigation_and_the_paper_on_its_estimate() -> None:
    """The estimate predicts with the paper's w_hat: a helm that learns none flies on the
    navigation itself, whether the estimator is on or off; the paper's flight differs."""
    from wpt_service.core.estimator import EstimatorConfig
    from wpt_service.core.perturbed_loop import Perturbations, run_perturbed
    from wpt_service.core.sensors import NavigationErrors

    noise = Perturbations(NavigationErrors(heading_noise_deg=0.3, latency_s=0.05), seed=3)
    wps = mission_waypoints(PLAN, PLAN.home[0:2])
    start = PlantState(nu=(1.5, 0, 0, 0, 0, 0))

    def path(helm: str, enabled: bool) -> np.ndarray:
        spec = FlightSpec(VEH, VEH, default_config(VEH), wps, start, PAPER_W, 0.02, 20.0,
                          helm=helm)  # fmt: skip
        res = run_perturbed(spec, noise, EstimatorConfig(enabled=enabled), record=False)
        return res.arrays()["eta"]

    for helm in ("px4", "ardupilot", "pid"):
        assert np.array_equal(path(helm, True), path(helm, False)), helm
    assert not np.array_equal(path("paper", True), path("paper", False))
