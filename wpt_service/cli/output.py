"""What every `wpt` command shares on its way out: the exit statuses, and the JSON writer
(with `--json -`, standard output carries the JSON alone), and the kernels' warm-up before a
command talks to anyone. Its own module so that the subcommands' modules (fleet_run,
vehicle_check, ...) and main import it without importing each other."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Iterator
from pathlib import Path

EXIT_OK = 0
EXIT_NOT_COMPLETE = 1  # ran, but the mission did not complete (or diverged, or was lost)
EXIT_BAD_INPUT = 2  # bad arguments, a malformed file or an unusable path: nothing run or sent
EXIT_NO_VEHICLE = 3  # no heartbeat from a vehicle
EXIT_TRANSFER_FAILED = 4  # the vehicle refused, or the link failed mid-transfer
EXIT_SAFETY = 5  # wpt run: the flight was aborted by a breach of the fence or the maximum depth
EXIT_GROUNDED = 6  # wpt simulate: the hull touched the seabed (--seabed), and the flight ended
#: the progress watch ended a flight that went nowhere (core/progress.py: no progress, above
#: the surface, below the envelope)
EXIT_NO_PROGRESS = 7
EXIT_INTERNAL = 70  # a bug (sysexits EX_SOFTWARE): one line, the traceback with WPT_DEBUG=1

#: How a flight ended (wpt_service.service.fleet's outcomes) -> `wpt run`'s exit status, for one
#: vehicle and for each of a fleet's (whose own status is the largest); a signal during a
#: single run's flight is 128 + its number instead (wpt run's --help)
EXIT_OF_OUTCOME = {
    "complete": EXIT_OK,
    "incomplete": EXIT_NOT_COMPLETE,
    "stopped": EXIT_NOT_COMPLETE,
    "bad mission": EXIT_BAD_INPUT,
    "no vehicle": EXIT_NO_VEHICLE,
    "refused": EXIT_TRANSFER_FAILED,
    "safety": EXIT_SAFETY,
    "no progress": EXIT_NO_PROGRESS,
    "failed": EXIT_INTERNAL,
}


_json_stream = None  # the real standard output while --json - diverts the rest (below)


@contextlib.contextmanager
def json_on_stdout(json_path: Path | None) -> Iterator[None]:
    """With --json -, standard output carries the JSON alone: every other line goes to
    standard error meanwhile (write_json writes to the real standard output)."""
    global _json_stream
    if json_path is None or str(json_path) != "-":
        yield
        return
    _json_stream = sys.stdout
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        _json_stream = None


def write_json(path: Path, data: dict) -> None:
    text = json.dumps(data, indent=2) + "\n"
    if str(path) == "-":
        stream = _json_stream or sys.stdout
        stream.write(text)
        stream.flush()
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    print(f"wrote {path}")


def warm_up_kernels(prog: str, role: str) -> None:
    """Compile (or load) the kernels before the process talks to anyone (cmdline/warmup.py)."""
    from wpt_service.cmdline.warmup import stderr_notifier, warm_up

    warm_up(role, stderr_notifier(prog))


def print_summary(summary: dict) -> None:
    """The per-way-point table and the one-line summary of a run (simulated or flown)."""
    print(
        f"{'wp':>3} {'item':>4} {'north':>8} {'east':>8} {'depth':>6} {'t s':>8} {'pass m':>7}"
        f" {'max xtrack m':>12}"
    )
    for wp, leg in zip(summary["waypoints"], summary["legs"], strict=True):
        t = "-" if wp["t_reached_s"] is None else f"{wp['t_reached_s']:.1f}"
        d = "-" if wp["passing_distance_m"] is None else f"{wp['passing_distance_m']:.2f}"
        xt = "-" if leg["max_cross_track_m"] is None else f"{leg['max_cross_track_m']:.2f}"
        n, e, z = wp["ned_m"]
        print(
            f"{wp['index'] + 1:>3} {wp['seq'] + 1:>4} {n:>8.1f} {e:>8.1f} {z:>6.1f} {t:>8} {d:>7}"
            f" {xt:>12}"
        )
    sat = summary["saturation_fraction"]
    saturated = "n/a (the autopilot's fins)" if sat is None else f"{sat:.1%}"
    print(
        f"reached {summary['reached']}/{summary['total']} in {summary['sim_time_s']:.1f} s"
        f" (wall {summary['wall_time_s']:.2f} s); surge rms {summary['surge_rms_mps']} m/s"
        f" (all: {summary['surge_rms_all_mps']}); saturated {saturated}"
    )
    print("w_hat [N, N, N, N m, N m, N m]: " + ", ".join(f"{x:.1f}" for x in summary["w_hat"]))


def plot_suffixes() -> tuple[str, ...]:
    """The image formats matplotlib can write (.png, .pdf, .svg, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(f".{k}" for k in sorted(FigureCanvasBase.get_supported_filetypes()))


def add_json_arg(p: argparse.ArgumentParser) -> None:
    """--json FILE.json: the run's summary."""
    p.add_argument(
        "--json",
        type=Path,
        metavar="FILE.json",
        help="write the run's summary as JSON ('-': standard output)",
    )


def exit_status_of(exc: Exception) -> int | None:
    """The exit status an error means, for every command (their --help lists them): bad input
    2, no vehicle 3, a refused or failed transfer 4; None for an error that is a bug."""
    from wpt_service.analysis.tlog import TlogError
    from wpt_service.cmdline.args import BadInputError
    from wpt_service.core.model_names import VehicleFileError
    from wpt_service.service.connection import VehicleNotFoundError
    from wpt_service.view.errors import ConvertError, ViewError
    from wpt_service.wire.codec import LinkError
    from wpt_service.wire.fleet_file import FleetFileError
    from wpt_service.wire.mission_protocol import MissionTransferError
    from wpt_service.wire.missions import MissionFileError

    bad_input = (
        VehicleFileError,
        MissionFileError,
        FleetFileError,
        LinkError,
        BadInputError,
        ViewError,
        ConvertError,
    )
    if isinstance(exc, bad_input):
        return EXIT_BAD_INPUT
    if isinstance(exc, MissionTransferError):
        return EXIT_TRANSFER_FAILED
    if isinstance(exc, VehicleNotFoundError):
        return EXIT_NO_VEHICLE
    if isinstance(exc, TlogError):
        return EXIT_BAD_INPUT
    return None
