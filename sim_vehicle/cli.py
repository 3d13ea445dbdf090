"""`wpt-sim`: the bundled software-in-the-loop vehicle.

This first version runs the plant with a constant actuator command, paced against the wall
clock (or X times faster), and prints the vehicle's state once per simulated second. The
MAVLink and Zenoh interfaces build on the same plant.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from wpt_service.model import DEFAULT_VEHICLE, VEHICLE_NAMES, VehicleFileError, load_vehicle
from wpt_service.plant import (
    DEFAULT_ORIGIN_LAT_DEG,
    DEFAULT_ORIGIN_LON_DEG,
    ActuatorCommand,
    Environment,
    PlantState,
    step,
)


def parse_floats(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: expected {n} comma-separated numbers") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{what}: expected {n} finite comma-separated numbers")
    return values


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="wpt-sim",
        description="Software-in-the-loop 6-DOF AUV simulator (open-loop run of the plant).",
    )
    p.add_argument("--vehicle", choices=VEHICLE_NAMES, default=DEFAULT_VEHICLE)
    p.add_argument("--rpm", type=float, default=0.0, help="propeller command, rpm (default 0)")
    p.add_argument("--rudder", type=float, default=0.0, help="rudder command, deg")
    p.add_argument("--dive", type=float, default=0.0, help="dive-plane command, deg")
    p.add_argument("--u0", type=float, default=0.0, help="initial surge speed, m/s")
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds (default 60)")
    p.add_argument(
        "--speed", type=float, default=1.0, help="X times real time; 0 = as fast as possible"
    )
    p.add_argument("--rate", type=float, default=50.0, help="plant steps per second (default 50)")
    p.add_argument(
        "--disturbance",
        type=lambda s: parse_floats(s, 6, "--disturbance"),
        default=(0.0,) * 6,
        metavar="Fx,Fy,Fz,Mx,My,Mz",
        help="constant inertial disturbance w, N and N m (default 0)",
    )
    p.add_argument(
        "--current",
        type=lambda s: parse_floats(s, 3, "--current"),
        default=None,
        metavar="N,E,D",
        help="constant current, m/s in NED (default none)",
    )
    p.add_argument(
        "--origin",
        type=lambda s: parse_floats(s, 2, "--origin"),
        default=(DEFAULT_ORIGIN_LAT_DEG, DEFAULT_ORIGIN_LON_DEG),
        metavar="LAT,LON",
        help=f"world origin, deg (default {DEFAULT_ORIGIN_LAT_DEG},{DEFAULT_ORIGIN_LON_DEG})",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.rate <= 0 or args.speed < 0 or args.duration <= 0:
        print("wpt-sim: --rate and --duration must be > 0, --speed >= 0", file=sys.stderr)
        return 2
    try:
        veh = load_vehicle(args.vehicle)
    except VehicleFileError as exc:
        print(f"wpt-sim: {exc}", file=sys.stderr)
        return 2
    env = Environment(disturbance=args.disturbance, current_ned=args.current)
    cmd = ActuatorCommand(args.rpm, math.radians(args.rudder), math.radians(args.dive))
    dt = 1.0 / args.rate
    state = PlantState(nu=(args.u0, 0, 0, 0, 0, 0))
    steps_per_print = max(1, round(args.rate))
    start = time.monotonic()
    print(f"{'t s':>7} {'x m':>9} {'y m':>9} {'z m':>7} {'psi deg':>8} {'u m/s':>6} {'rpm':>6}")
    try:
        for k in range(1, round(args.duration * args.rate) + 1):
            state = step(state, cmd, dt, veh, env)
            if args.speed > 0:
                delay = start + k * dt / args.speed - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            if k % steps_per_print == 0:
                x, y, z, _, _, psi = state.eta
                print(
                    f"{state.t:7.1f} {x:9.2f} {y:9.2f} {z:7.2f} {math.degrees(psi):8.1f}"
                    f" {state.nu[0]:6.2f} {state.rpm:6.0f}",
                    flush=True,
                )
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
