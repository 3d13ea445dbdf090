"""`wpt plot`: the Fig.-2-style plot from a .tlog of `wpt run --log`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from wpt_service.cli.output import (
    EXIT_OK,
    plot_suffixes,
)
from wpt_service.cmdline.args import (
    add_vehicle_arg,
    check_output,
)


def cmd_plot(args: argparse.Namespace) -> int:
    """Draw the Fig.-2-style plot from a .tlog written by `wpt run --log`."""
    from wpt_service.analysis.tlog import plot_tlog

    check_output(args.output, "-o", plot_suffixes())
    plot_tlog(args.tlog, args.output, args.vehicle, note=lambda s: print(s, file=sys.stderr))
    print(f"wrote {args.output}")
    return EXIT_OK


def register(sub: Any) -> None:
    """`wpt plot` on the command's subparsers."""
    p = sub.add_parser(
        "plot",
        examples=("wpt plot out/run.tlog -o out/run.png  # a flight wpt run logged",),
        help="draw the Fig.-2-style plot from a .tlog",
        description="Draw the Fig.-2-style plot (trajectories, surge vs u_d, "
        "actuators) from a .tlog written by `wpt run --log`.",
    )
    p.add_argument("tlog", type=Path, help="telemetry log (.tlog) of a wpt run")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="FILE.png",
        help="image to write (.png, .pdf, .svg, ...)",
    )
    add_vehicle_arg(
        p,
        "the vehicle flown (scales the actuator plot; the log does not name it: without "
        "--vehicle, nps-auv2's limits, and a line says so)",
        default=None,
    )
    p.set_defaults(func=cmd_plot)
