"""Command-line arguments shared by `wpt` and `wpt-sim`: one set of rules for user numbers.

The argparse types below reject what cannot be flown with one line naming the flag. The
physical rules behind them live with what they describe: lat/lon and the local frame's reach
in `wpt_service.wire.geodesy`, a mission against a vehicle in `wpt_service.wire.missions`
(`check_mission_for_vehicle`), a plausible vehicle state in `wpt_service.core.model`
(`state_problem`).
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from wpt_service.core.input_file import path_problem
from wpt_service.core.model_names import DEFAULT_VEHICLE, VEHICLE_NAMES
from wpt_service.wire.geodesy import latlon_problem

if TYPE_CHECKING:  # the model loads numba: not for --help
    from wpt_service.core.model import Vehicle


class Parser(argparse.ArgumentParser):
    """argparse, with a bad argument told in two lines rather than under the whole usage
    (18 lines for `wpt run`): what is wrong, flag named once, and where the help is.

    `examples` are command lines, each with an optional `# comment`, that --help prints last
    and the CLI reference shows (docs/cli.md); tests/test_cli_examples.py runs every one."""

    def __init__(self, *args: Any, examples: Sequence[str] = (), **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.examples = tuple(examples)

    def format_help(self) -> str:
        text = super().format_help()
        if not self.examples:
            return text
        lines = "".join(f"  {ex}\n" for ex in self.examples)
        return f"{text.rstrip()}\n\nexamples:\n{lines}"

    def error(self, message: str) -> NoReturn:
        # the types below name their flag for other callers too: argparse names it again
        message = re.sub(r"^argument (\S+): \1: ", r"argument \1: ", message)
        self.exit(2, f"{self.prog}: error: {message}\n(`{self.prog} --help` lists the options)\n")


def number(what: str, lo: float | None = None, hi: float | None = None, lo_open: bool = False):
    """argparse type: one finite number in [lo, hi] (or (lo, hi] with lo_open)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what}: expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{what}: expected a finite number, got {text!r}")
        if lo is not None and (value < lo or (lo_open and value == lo)):
            op = ">" if lo_open else ">="
            raise argparse.ArgumentTypeError(f"{what}: must be {op} {lo:g}, got {text}")
        if hi is not None and value > hi:
            raise argparse.ArgumentTypeError(f"{what}: must be <= {hi:g}, got {text}")
        return value

    return parse


def whole(what: str, lo: int, hi: int):
    """argparse type: a whole number in [lo, hi]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{what}: expected a whole number, got {text!r}"
            ) from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{what}: must be in [{lo}, {hi}], got {value}")
        return value

    return parse


def floats(n: int, what: str):
    """argparse type: n comma-separated finite numbers."""

    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(x) for x in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{what}: expected {n} comma-separated numbers, got {text!r}"
            ) from None
        if len(values) != n or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"{what}: expected {n} finite numbers, got {text!r}")
        return values

    return parse


def vehicle_choice(what: str):
    """argparse type: a bundled vehicle's name or the path of a vehicle file (.toml). The file
    is read and checked when the command loads it (VehicleFileError names key and check)."""

    def parse(text: str) -> str:
        if text in VEHICLE_NAMES:
            return text
        path = Path(text)
        if path.suffix != ".toml":
            raise argparse.ArgumentTypeError(
                f"{what}: '{text}' is neither a bundled vehicle ({', '.join(VEHICLE_NAMES)}) "
                "nor a vehicle file (.toml)"
            )
        problem = path_problem(path)
        if problem is not None:
            raise argparse.ArgumentTypeError(f"{what}: {text}: {problem}")
        return text

    return parse


def scales(what: str):
    """argparse type: GROUP=FACTOR,... coefficient scales (vehicle_file.SCALE_GROUPS)."""
    from wpt_service.core.vehicle_file import parse_scales

    def parse(text: str) -> dict[str, float]:
        try:
            return parse_scales(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{what}: {exc}") from None

    return parse


VEHICLE_HELP = (
    f"a bundled vehicle ({', '.join(VEHICLE_NAMES)}; default {DEFAULT_VEHICLE}) or a vehicle "
    "file FILE.toml (docs/vehicle-files.md)"
)


def add_vehicle_arg(
    p: argparse.ArgumentParser, role: str, default: str | None = DEFAULT_VEHICLE
) -> None:
    """--vehicle NAME|FILE.toml; role says what the vehicle is to this command."""
    p.add_argument(
        "--vehicle",
        type=vehicle_choice("--vehicle"),
        default=default,
        metavar="NAME|FILE.toml",
        help=f"{role}: {VEHICLE_HELP}",
    )


def latlon(what: str):
    """argparse type: LAT,LON in degrees, each in range."""
    pair = floats(2, what)

    def parse(text: str) -> tuple[float, ...]:
        lat, lon = pair(text)
        problem = latlon_problem(lat, lon)
        if problem is not None:
            raise argparse.ArgumentTypeError(f"{what}: {problem}")
        return (lat, lon)

    return parse


def start_speed_problem(u0: float, veh: Vehicle) -> str | None:
    """Why an initial surge speed (m/s) cannot be flown by `veh`; None if it can."""
    from wpt_service.core.model import top_speed

    vmax = top_speed(veh)
    if u0 > vmax:
        return f"--u0 {u0:g} m/s is above {veh.name}'s top speed {vmax:.2f} m/s"
    return None


def add_environment_args(p: argparse.ArgumentParser) -> None:
    """--disturbance and --current: what the plant feels and the controller does not know."""
    p.add_argument(
        "--disturbance",
        type=floats(6, "--disturbance"),
        default=(0.0,) * 6,
        metavar="Fx,Fy,Fz,Mx,My,Mz",
        help="constant inertial disturbance w of eq. (2), N and N m (default 0)",
    )
    p.add_argument(
        "--current",
        type=floats(3, "--current"),
        default=None,
        metavar="N,E,D",
        help="constant current in m/s, NED (unmodelled by the controller; default none)",
    )
    p.add_argument(
        "--seabed",
        type=number("--seabed", 0.0, 11000.0, lo_open=True),
        default=None,
        metavar="DEPTH",
        help="a seabed at this depth, m: the flight ends, by name, when the hull touches it "
        "(docs/equations.md 4.12; default: none, or wpt simulate's [sea] seabed_m)",
    )


class BadInputError(ValueError):
    """An argument or path that cannot be used: exit 2 before any work."""


def add_wait_arg(p: argparse.ArgumentParser) -> None:
    """--wait: how the loop waits for its next datagram (Link.wait); None: `wait_mode`."""
    from wpt_service.links.link import WAIT_MODES

    p.add_argument(
        "--wait",
        choices=WAIT_MODES,
        default=None,
        help="spin: poll while an answer is imminent (the lowest latency; for one vehicle "
        "on a machine with a core to spare); block: sleep in the kernel until each datagram "
        "(the least CPU, a wake-up per hop; for fleets and busy machines). Default: spin for "
        "one vehicle, block for a --fleet",
    )


def wait_mode(args: argparse.Namespace) -> str:
    """--wait as given, else spin for one vehicle and block for a fleet."""
    if args.wait is not None:
        return str(args.wait)
    return "block" if getattr(args, "fleet", None) is not None else "spin"


def check_output(
    path: Path | None, what: str, suffixes: tuple[str, ...] = (), make_parents: bool = False
) -> None:
    """Before any work: an output path (or "-", standard output) that can be written.

    Its directory must exist, as for cp or curl -o (a mistyped path is an error, not a new
    tree), unless `make_parents` (a default path such as out/, made as writing would make
    it). Proves the file can be opened for writing; a file that did not exist is removed
    again."""
    if path is None or str(path) == "-":
        return
    if path.is_dir():
        raise BadInputError(f"{what} {path}: is a directory (give a file name)")
    if suffixes and path.suffix.lower() not in suffixes:
        raise BadInputError(f"{what} {path}: expected a file name ending in {', '.join(suffixes)}")
    parent = path.parent
    if not make_parents and not parent.is_dir():
        problem = "is not a directory" if parent.exists() else "does not exist"
        raise BadInputError(f"{what} {path}: the directory {parent} {problem} (mkdir -p it first)")
    existed = path.exists()
    try:
        parent.mkdir(parents=True, exist_ok=True)
        with path.open("ab"):
            pass
    except OSError as exc:
        raise BadInputError(f"{what} {path}: cannot write: {exc.strerror or exc}") from None
    if not existed:
        path.unlink()


#: `--foxglove` with no value: Foxglove's own default port, on this host only
FOXGLOVE_DEFAULT = ("127.0.0.1", 8765)


def foxglove_endpoint(text: str) -> tuple[str, int]:
    """argparse type: HOST:PORT (or PORT, on 127.0.0.1) for `--foxglove`."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = FOXGLOVE_DEFAULT[0], text
    host = host.strip("[]") or FOXGLOVE_DEFAULT[0]
    try:
        number_ = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--foxglove: expected HOST:PORT or PORT, got {text!r}"
        ) from None
    if not 0 <= number_ <= 65535:
        raise argparse.ArgumentTypeError(f"--foxglove: port {number_} is not 0..65535")
    return host, number_


def add_foxglove_arg(p: argparse.ArgumentParser, what: str) -> None:
    """`--foxglove [HOST:PORT]`: serve `what` live to the Foxglove app."""
    host, port = FOXGLOVE_DEFAULT
    p.add_argument(
        "--foxglove",
        nargs="?",
        const=FOXGLOVE_DEFAULT,
        default=None,
        type=foxglove_endpoint,
        metavar="HOST:PORT",
        help=f"serve {what} live to the Foxglove app (Open connection, Foxglove WebSocket, "
        f"ws://HOST:PORT; docs/foxglove.md) on {host}:{port} when given no value; port 0: "
        "any free port, printed at start. Unauthenticated and unencrypted: keep it on "
        "127.0.0.1 or a trusted network",
    )


def split_logs(logs: list[Path] | None) -> tuple[Path | None, Path | None]:
    """`--log` given once or twice: (the .tlog, the .mcap), each at most once."""
    tlog = mcap = None
    for path in logs or ():
        if path.is_dir():
            raise BadInputError(f"--log {path}: is a directory (give a file name)")
        suffix = path.suffix.lower()
        if suffix not in (".tlog", ".mcap"):
            raise BadInputError(f"--log {path}: expected a file name ending in .tlog or .mcap")
        if (tlog if suffix == ".tlog" else mcap) is not None:
            raise BadInputError(f"--log {path}: a second {suffix} log (give one of each at most)")
        if suffix == ".tlog":
            tlog = path
        else:
            mcap = path
    return tlog, mcap
