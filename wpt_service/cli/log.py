"""`wpt log convert`: a .tlog (wpt's, MAVProxy's, QGroundControl's) to MCAP for Foxglove."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from wpt_service.cli.output import EXIT_OK
from wpt_service.cmdline.args import BadInputError, check_output


def cmd_log_convert(args: argparse.Namespace) -> int:
    """Convert a .tlog to MCAP (view/tlog_mcap.py); a damaged one converts as far as it
    reads, to NAME.partial.mcap, and exits 2 naming where it stopped."""
    output: Path = args.output if args.output is not None else args.tlog.with_suffix(".mcap")
    if output.suffix.lower() != ".mcap":
        raise BadInputError(f"-o {output}: expected a file name ending in .mcap")
    if output.exists() and not args.force:
        raise BadInputError(f"-o {output}: exists (--force replaces it)")
    check_output(output, "-o", (".mcap",))
    from wpt_service.view.tlog_mcap import convert_tlog

    start = time.perf_counter()
    conv = convert_tlog(args.tlog, output, all_json=args.all_json)
    took = time.perf_counter() - start
    kinds = ", ".join(
        f"{k} {n}" for k, n in sorted(conv.by_type.items(), key=lambda kv: -kv[1])[:6]
    )
    print(
        f"wrote {conv.output}: {conv.messages} MAVLink messages ({kinds}"
        f"{', ...' if len(conv.by_type) > 6 else ''}) as {conv.written} MCAP messages in "
        f"{took:.1f} s"
    )
    return EXIT_OK


def register(sub: Any) -> None:
    """`wpt log convert` on the command's subparsers."""
    p = sub.add_parser(
        "log",
        help="convert a .tlog to MCAP for Foxglove",
        description="Work with flight logs. docs/foxglove.md shows how to open the result.",
    )
    ls = p.add_subparsers(dest="log_command", required=True, metavar="ACTION")
    conv = ls.add_parser(
        "convert",
        examples=("wpt log convert out/run.tlog  # to out/run.mcap, for Foxglove",),
        help="convert a .tlog to MCAP",
        description="Convert a .tlog (of wpt run --log, MAVProxy or QGroundControl, from any "
        "vehicle) to MCAP, which Foxglove, PlotJuggler and the ROS 2 tools open. The standard "
        "messages become Foxglove schemas (GLOBAL_POSITION_INT and GPS_RAW_INT: LocationFix; "
        "ODOMETRY: Odometry, PoseInFrame, FrameTransform; LOCAL_POSITION_NED with ATTITUDE: "
        "PoseInFrame, FrameTransform; STATUSTEXT: Log) and every other message stays as JSON "
        "on /mavlink/SYS/COMP/NAME, with a schema from its MAVLink definition. Times are "
        "the .tlog's times of receipt. A damaged .tlog (a record cut short, bytes that are "
        "no MAVLink) converts as far as it reads into NAME.partial.mcap, never NAME.mcap, "
        "and exits 2 saying where. Exit status: 0 converted; 2 bad input or a damaged .tlog.",
    )
    conv.add_argument("tlog", type=Path, metavar="FILE.tlog", help="the log to convert")
    conv.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="FILE.mcap",
        help="the MCAP to write (default: FILE.mcap beside the .tlog)",
    )
    conv.add_argument("--force", action="store_true", help="replace the output if it exists")
    conv.add_argument(
        "--all-json",
        action="store_true",
        help="write the messages that become Foxglove schemas as JSON too (every field, e.g. "
        "ODOMETRY's covariances)",
    )
    conv.set_defaults(func=cmd_log_convert)
