"""`wpt`: the guidance/control service's command line. Logic lives in the modules it calls."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from wpt_service.model import VEHICLE_NAMES, VehicleFileError, load_vehicle


def cmd_vehicles(args: argparse.Namespace) -> int:
    """Print the bundled vehicle models and their main figures."""
    print(f"{'vehicle':<10} {'mass kg':>8} {'length m':>8} {'max rpm':>8} {'fin deg':>8}  M diag")
    for name in VEHICLE_NAMES:
        v = load_vehicle(name)
        diag = " ".join(f"{x:.4g}" for x in np.diag(v.mass_matrix()))
        print(
            f"{name:<10} {v.mass:>8.1f} {v.length:>8.2f} {v.propeller.max_rpm:>8.0f}"
            f" {np.degrees(v.rudder.max_angle):>8.0f}  {diag}"
        )
        print(f"{'':<10} {v.description}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wpt",
        description="Adaptive way-point tracking (Borhaug & Pettersen) for underactuated vehicles.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("vehicles", help="list the bundled vehicle models")
    p.set_defaults(func=cmd_vehicles)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except VehicleFileError as exc:
        print(f"wpt: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
