"""Mission commands as PX4 and ArduPilot fly them: DO_JUMP counts, jumps to jumps, RTL, items
passed through; docs/own-plan.md's command table is the code's."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from wpt_service.wire.mission_commands import (
    ACTED_ON,
    COMMANDS,
    FLOWN,
    MAX_FLOWN_STEPS,
    MAX_VISITED_ITEMS,
    PASSED_THROUGH,
    REFUSED,
    VehicleEnvelope,
    command_name,
    command_table,
    flight_order,
    role_of,
    vehicle_problem,
)
from wpt_service.wire.missions import (
    Mission,
    MissionItem,
    item_problem,
    mission_problem,
    mission_waypoints,
)

WP, RTL, JUMP, SPEED, CAM = 16, 20, 177, 178, 206
COMMAND_PAGE = Path(__file__).resolve().parent.parent / "docs" / "own-plan.md"


def items(*spec: tuple) -> list[MissionItem]:
    """(command, param1, param2) per item, seq in order; way-points on a line north."""
    out = []
    for seq, (cmd, *p) in enumerate(spec):
        p1, p2 = [*p, 0.0, 0.0][:2]
        pos = (
            dict(frame=3, lat=63.44 + 1e-4 * seq, lon=10.4, alt=-5.0)
            if cmd == WP
            else dict(frame=2)
        )
        out.append(MissionItem(seq=seq, command=cmd, param1=p1, param2=p2, **pos))
    return out


def test_jump_repeats_its_section_the_given_number_of_times() -> None:
    m = items((WP,), (WP,), (JUMP, 0, 2), (WP,))
    assert flight_order(m) == [0, 1, 0, 1, 0, 1, 3]


def test_a_jump_with_count_zero_is_passed() -> None:
    assert flight_order(items((WP,), (JUMP, 0, 0), (WP,))) == [0, 2]


def test_a_jump_to_a_jump_takes_both_counts() -> None:
    # item 3 jumps to item 1, a jump back to item 0 (once): 0 1? no: 0, [2 -> 1 -> 0] ...
    m = items((WP,), (JUMP, 0, 1), (WP,), (JUMP, 1, 1), (WP,))
    # 0, jump(1)->0, 0 again, jump(1) spent, 2, jump(3)->1 (spent, passed), 2, jump(3) spent, 4
    assert flight_order(m) == [0, 0, 2, 2, 4]


def test_repeat_minus_one_flies_for_ever_up_to_the_bound() -> None:
    order = flight_order(items((WP,), (WP,), (JUMP, 0, -1), (WP,)))
    assert len(order) == MAX_FLOWN_STEPS and 3 not in order


def test_the_cost_of_laying_out_jumps_over_many_items_passed_through_is_bounded() -> None:
    """65,000 items passed through between a way-point and a jump back to it: a counted
    jump that needs more than MAX_VISITED_ITEMS visits is refused, a jump for ever stops
    there (the walk, not the flight, is bounded)."""
    body = [(WP,)] + [(CAM,)] * 65_000 + [(WP,)]
    counted = mission_problem(items(*body, (JUMP, 0, 100), (WP,)))
    assert counted is not None and counted[0] == mavlink.MAV_MISSION_INVALID_PARAM1
    assert f"more than {MAX_VISITED_ITEMS:,} items" in counted[1]
    order = flight_order(items(*body, (JUMP, 0, -1), (WP,)))
    assert 2 <= order.count(0) <= MAX_VISITED_ITEMS // 65_000 + 1
    assert flight_order(items(*body, (JUMP, 0, 1), (WP,))).count(0) == 2  # within the bound


def test_jumps_that_fly_no_way_point_are_refused() -> None:
    m = items((WP,), (JUMP, 2, -1), (JUMP, 1, -1))
    assert mission_problem(m) is not None
    assert "loops without flying a way-point" in mission_problem(m)[1]


def test_a_jump_to_no_item_or_to_itself_is_invalid_param1() -> None:
    for target in (7, 1):
        code, text = mission_problem(items((WP,), (JUMP, target, 1), (WP,)))
        assert code == mavlink.MAV_MISSION_INVALID_PARAM1 and "is not another item" in text
    assert item_problem(items((JUMP, 0.5, 1))[0])[0] == mavlink.MAV_MISSION_INVALID_PARAM1
    assert item_problem(items((JUMP, 0, -2))[0])[0] == mavlink.MAV_MISSION_INVALID_PARAM2


def test_rtl_ends_the_mission_with_a_leg_home_at_the_last_depth() -> None:
    m = items((WP,), (WP,), (RTL,), (WP,))
    assert flight_order(m) == [0, 1, 2]
    home = (63.4399, 10.4, 0.0)
    wps = mission_waypoints(Mission(items=tuple(m), home=home), origin=home[0:2])
    assert len(wps) == 3 and wps[2].seq == 2
    assert (wps[2].north, wps[2].east, wps[2].down) == pytest.approx((0.0, 0.0, 5.0), abs=1e-6)


def test_items_passed_through_are_skipped_by_the_guidance_and_speed_is_acted_on() -> None:
    m = items((WP,), (CAM, 25.0), (SPEED, 1, 1.2), (WP,))
    wps = mission_waypoints(Mission(items=tuple(m), home=(63.44, 10.4, 0.0)), (63.44, 10.4))
    assert [w.seq for w in wps] == [0, 3] and wps[1].speed == 1.2
    assert item_problem(m[1]) is None


@pytest.mark.parametrize(
    ("command", "role"),
    [
        (16, "flown"),
        (178, "acted on"),
        (177, "acted on"),
        (20, "acted on"),
        (206, PASSED_THROUGH),
        (530, PASSED_THROUGH),
        (2000, PASSED_THROUGH),
        (183, PASSED_THROUGH),
        (22, REFUSED),
        (21, REFUSED),
        (19, REFUSED),
        (17, REFUSED),
        (112, REFUSED),
        (84, REFUSED),
        (4242, REFUSED),
    ],
)
def test_each_command_has_its_role(command: int, role: str) -> None:
    assert role_of(command)[0] == role


def test_refused_commands_say_why_with_mav_mission_unsupported() -> None:
    code, text = item_problem(items((19,))[0])
    assert (
        code == mavlink.MAV_MISSION_UNSUPPORTED
        and "NAV_LOITER_TIME" in text
        and "cannot hold a position" in text
    )


def test_the_documented_table_is_the_code_table() -> None:
    text = COMMAND_PAGE.read_text()
    for cmd, name, role, _ in command_table():
        row = re.search(rf"^\| {re.escape(cmd)} \| {re.escape(name)} \| {role} \|", text, re.M)
        assert row, f"docs/own-plan.md: no row for {cmd} {name} ({role})"


def test_every_command_that_is_flown_or_acted_on_has_a_flown_meaning() -> None:
    for number, spec in COMMANDS.items():
        assert (spec.flown is not None) == (spec.role in (FLOWN, ACTED_ON)), spec.name
        assert command_name(number) == spec.name


def test_a_way_point_below_the_depth_rating_is_refused_by_the_file_check_and_the_vehicle() -> None:
    """One vehicle check per command: `wpt` reading a file and wpt-sim answering an upload
    give the same reason (MAV_MISSION_INVALID_PARAM7 on the vehicle)."""
    from sim_vehicle.vehicle import SimVehicle
    from wpt_service.core.model import load_vehicle
    from wpt_service.wire.missions import MissionFileError, check_mission_for_vehicle

    veh = load_vehicle("remus100")  # rated for 100 m
    deep = items((WP,), (WP,))
    deep[1] = MissionItem(
        seq=1, command=WP, frame=3, lat=63.4401, lon=10.4, alt=-(veh.limits.max_depth + 1.0)
    )
    mission = Mission(items=tuple(deep), home=(63.44, 10.4, 0.0))
    with pytest.raises(MissionFileError, match=r"mission item 2: depth .* depth rating"):
        check_mission_for_vehicle(mission, veh, (63.44, 10.4), "deep.plan")
    sim = SimVehicle(veh, origin=(63.44, 10.4))
    assert sim.plans.item_problem(deep[0]) is None
    code, text = sim.plans.item_problem(deep[1])  # type: ignore[misc]
    assert code == mavlink.MAV_MISSION_INVALID_PARAM7 and "depth rating" in text


def test_a_speed_above_the_top_speed_is_refused_with_the_vehicle_named() -> None:
    env = VehicleEnvelope(top_speed=2.5, max_depth=100.0, name="boat")
    fast = MissionItem(seq=0, command=SPEED, frame=2, param2=3.0)
    assert vehicle_problem(fast, env) == (
        mavlink.MAV_MISSION_INVALID_PARAM2,
        "DO_CHANGE_SPEED 3 m/s is above boat's top speed 2.50 m/s",
    )
    assert vehicle_problem(MissionItem(seq=0, command=SPEED, frame=2, param2=2.0), env) is None


def test_a_way_point_the_hull_would_touch_the_seabed_at_is_refused_by_the_vehicle() -> None:
    """wpt-sim --seabed refuses an upload whose way-point the hull cannot reach clear of the
    bed, as `wpt simulate --seabed` refuses the file (its hull's height counted)."""
    from sim_vehicle.vehicle import SimVehicle
    from wpt_service.core.model import load_vehicle
    from wpt_service.core.plant import Environment

    veh = load_vehicle("nps-auv2")
    sim = SimVehicle(veh, Environment(seabed=40.0), origin=(63.44, 10.4))

    def at(depth: float) -> MissionItem:
        return MissionItem(seq=1, command=WP, frame=3, lat=63.4401, lon=10.4, alt=-depth)

    clear = 40.0 - veh.hull_height - 0.1
    assert sim.plans.item_problem(at(clear)) is None
    code, text = sim.plans.item_problem(at(clear + 0.2))  # type: ignore[misc]
    assert code == mavlink.MAV_MISSION_INVALID_PARAM7 and "seabed at 40 m" in text
    assert len(f"mission item 12 rejected: {text}") <= 50  # the reason fits a STATUSTEXT
    assert SimVehicle(veh, origin=(63.44, 10.4)).plans.item_problem(at(clear + 0.2)) is None
