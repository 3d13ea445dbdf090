"""time_boot_ms wraps after 2**32 ms (49.7 days of uptime; resident AUVs stay out for months):
the flight goes on through the wrap on the profiles that stamp with it (ArduPilot's state
and setpoints, PX4's setpoints), and a clock that goes back because the vehicle rebooted is
still read as going back."""

from __future__ import annotations

import itertools
import re

import pytest

from sim_vehicle.streams import StreamSchedule
from sim_vehicle.vehicle import SimVehicle
from tests.conftest import ROOT, run_wpt, start_sim
from tests.simworld import SimWorld
from wpt_service.core.controller import default_config
from wpt_service.core.model import load_vehicle
from wpt_service.core.plant import PlantState
from wpt_service.service.daemon import Service
from wpt_service.wire.autopilots import PROFILES
from wpt_service.wire.contract import BOOT_MS_WINDOW, BOOT_MS_WRAP, extend_boot_ms
from wpt_service.wire.geodesy import DEFAULT_ORIGIN
from wpt_service.wire.missions import read_mission, waypoint_items

WRAP_S = BOOT_MS_WRAP / 1e3  # 4294967.296 s
VEH = load_vehicle("nps-auv2")
#: ~30 s of flight at 1.5-2 m/s
ITEMS = waypoint_items([(25.0, 0.0, 2.0), (50.0, 5.0, 2.0)], DEFAULT_ORIGIN, speed=2.0)
CASE = ROOT / "missions" / "case_study.plan"


def test_a_stamp_just_past_the_wrap_runs_on_from_the_last() -> None:
    last = BOOT_MS_WRAP - 10
    assert extend_boot_ms(5, last) == BOOT_MS_WRAP + 5
    # a frame from before the wrap, reordered behind one from after it
    assert extend_boot_ms(BOOT_MS_WRAP - 3, BOOT_MS_WRAP + 5) == BOOT_MS_WRAP - 3
    # the next wrap, a day of ms later
    assert extend_boot_ms(20, 2 * BOOT_MS_WRAP - 20) == 2 * BOOT_MS_WRAP + 20


def test_repeating_a_stamp_gives_the_same_time() -> None:
    t = extend_boot_ms(7, BOOT_MS_WRAP - 10)
    assert extend_boot_ms(7, t) == t


def test_a_reboot_still_sends_the_clock_back() -> None:
    assert extend_boot_ms(1_000, 3_600_000) == 1_000  # an hour up, then 1 s after a reboot
    # after the first wrap too: back to the start of the current lap, not ahead by 49 days
    assert extend_boot_ms(1_000, BOOT_MS_WRAP + 3_600_000) == BOOT_MS_WRAP + 1_000


def test_a_jump_beyond_the_window_is_read_as_it_is() -> None:
    assert extend_boot_ms(BOOT_MS_WINDOW + 10, 5) == BOOT_MS_WINDOW + 10  # a long silence


@pytest.mark.parametrize("profile", ["px4", "ardupilot", "wpt"])
def test_the_flight_goes_on_through_the_wrap_in_memory(profile: str) -> None:
    start = PlantState(t=WRAP_S - 15.0, nu=(1.5, 0.0, 0.0, 0.0, 0.0, 0.0))
    w = SimWorld(SimVehicle(VEH, start=start, profile=PROFILES[profile]))
    svc = Service(w.link, VEH, default_config(VEH), ITEMS, out=lambda s: None, clock=w.clock)
    assert svc.run() is True
    t = svc.trace.t
    assert t[0] < WRAP_S < t[-1], "the wrap happened in flight"
    steps = [b - a for a, b in itertools.pairwise(t)]
    # a control cycle at every instant of the vehicle's clock, the wrap's included
    assert max(steps) == pytest.approx(svc.period, abs=1e-6)
    assert min(steps) == pytest.approx(svc.period, abs=1e-6)
    assert svc.timing.overruns == 0 and svc.timing.stale_events == 0


@pytest.mark.integration
@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_wpt_run_flies_the_case_study_through_the_wrap_over_udp(profile: str) -> None:
    home = read_mission(CASE).home
    sim = start_sim(
        "--autopilot",
        profile,
        "--lockstep",
        "--boot-time",
        f"{WRAP_S - 60:.3f}",
        "--disturbance",
        "100,100,100,0,0,0",
        "--start",
        f"{home[0]!r},{home[1]!r}",
        "--u0",
        "1.5",
    )
    try:
        r = run_wpt("run", "--connect", sim.url, "--mission", str(CASE))
    finally:
        sim.stop()
    report = sim.report()
    assert r.returncode == 0, r.stdout + r.stderr
    took = re.search(r"reached 6/6 in (-?[\d.]+) s", r.stdout)
    assert took is not None, r.stdout
    # the mission's time read across the wrap (~250 s; the clock read raw: -4294693.6 s)
    assert 200.0 < float(took.group(1)) < 400.0, took.group(0)
    assert " 0 overruns" in r.stdout and "0 lost on the way" in r.stdout, r.stdout
    assert "stale" not in r.stdout + r.stderr  # the hand-over answered a state it was sent
    assert report["t"] > WRAP_S + 120, "the wrap a minute in, the case study ~200 s after it"
    # the vehicle timed each state's round trip (ODOMETRY, or ArduPilot's pair) to its answer
    assert report["round_trip"]["steps"] > 10_000, report["round_trip"]


@pytest.mark.parametrize("rate", [10, 50])
def test_a_stream_at_the_step_rate_goes_out_at_every_step_on_a_clock_a_year_old(rate: int) -> None:
    # the simulator's clock is anchor + steps * dt, its schedule sums the intervals: the sum
    # runs ahead of the clock by ulps each step (on a clock 13 months old, past the old 1 ns
    # tolerance within 3,000 steps); a day at sea lost an ODOMETRY twice that way, and the
    # lockstep vehicle then waited 0.5 s for an answer to a state it never sent
    dt, now = 1.0 / rate, [3.4e7]
    schedule = StreamSchedule(dt, lambda: now[0])
    anchor, missed = now[0], 0
    for n in range(1, 20_001):
        if "ODOMETRY" not in [name for name, _ in schedule.due()]:
            missed += 1
        now[0] = anchor + n * dt
    assert missed == 0


def test_the_services_control_instants_keep_to_a_vehicles_clock_a_year_old() -> None:
    # the same on the service's side: summed, its instants ran ahead of a clock 13 months
    # old (3.4e7 s) by more than their 10 us tolerance after 3,052 cycles (a minute at
    # 50 Hz), and from then on each sample fell "between instants": no control cycle
    start = PlantState(t=3.4e7, nu=(1.5, 0.0, 0.0, 0.0, 0.0, 0.0))
    far = waypoint_items([(3000.0, 0.0, 2.0)], DEFAULT_ORIGIN, speed=2.0)
    w = SimWorld(SimVehicle(VEH, start=start, profile=PROFILES["wpt"]))
    svc = Service(w.link, VEH, default_config(VEH), far, out=lambda s: None, clock=w.clock)
    w.on_step = lambda world: svc.stop() if world.vehicle.t > 3.4e7 + 150.0 else None
    svc.run()
    t = svc.trace.t
    assert len(t) > 6_000 and svc.timing.overruns == 0
    assert max(b - a for a, b in itertools.pairwise(t)) == pytest.approx(svc.period, abs=1e-6)
