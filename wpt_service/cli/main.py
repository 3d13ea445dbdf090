"""`wpt`: the guidance/control service's command line. Each subcommand is one module of this
package with a `register(sub)`; `commands()` lists them in the order --help shows. Logic lives
in the modules they call."""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from wpt_service.cli.signals import StoppedBySignal, raise_interrupted
from wpt_service.cmdline.compile_guard import held_while_compiling
from wpt_service.cmdline.kernel_cache import CacheUnusableError, usable_cache

if TYPE_CHECKING:
    from wpt_service.cmdline.args import Parser

__version__ = "0.1.0"

# Nothing but the signal handling is imported before main() runs: an interrupt at any instant
# ends with one line (the commands' modules import pymavlink; the math, numpy and numba, is
# imported inside the commands that fly, so mission transfers start in a fraction of the time).


def commands() -> tuple[Callable[[Any], None], ...]:
    """Every subcommand's registration, in --help's order."""
    from wpt_service.cli import (
        clear,
        compile,
        download,
        keys,
        log,
        plot,
        router,
        run,
        simulate,
        sweep,
        upload,
    )
    from wpt_service.cli.config import add_config_commands
    from wpt_service.cli.vehicle_check import add_vehicle_commands

    return (
        add_vehicle_commands,  # vehicles, vehicle check
        add_config_commands,  # config show
        compile.register,
        simulate.register,
        sweep.register,
        upload.register,
        download.register,
        clear.register,
        run.register,
        router.register,
        keys.register,
        plot.register,
        log.register,
    )


def build_parser() -> Parser:
    from wpt_service.cmdline.args import Parser

    parser = Parser(
        prog="wpt",
        description="Adaptive way-point tracking (Borhaug & Pettersen) for underactuated "
        "vehicles: fly missions offline or on a vehicle over MAVLink/Zenoh, move missions.",
        epilog="Exit status: 0 done; 1 the mission did not complete (or diverged, or the "
        "vehicle was lost); 2 bad input (nothing was run or sent); 3 no vehicle; 4 the "
        "vehicle refused or the link failed; 5 (wpt run) the flight was aborted for safety: "
        "the vehicle left the fence or went below the maximum depth; 130/143 stopped by "
        "SIGINT/SIGTERM.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for register in commands():
        register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, held_while_compiling(raise_interrupted))
    try:
        usable_cache()  # before numba is imported: a read-only image, any uid
    except CacheUnusableError as exc:
        print(f"wpt: {exc}", file=sys.stderr)
        return 2  # EXIT_BAD_INPUT (cli/output.py, not imported this early)
    try:
        args = build_parser().parse_args(argv)
        from wpt_service.cli.output import json_on_stdout

        with json_on_stdout(getattr(args, "json", None)):
            status = int(args.func(args))
        sys.stdout.flush()  # here, not at the interpreter's exit: a closed pipe ends quietly
        return status
    except StoppedBySignal as exc:
        print(f"wpt: stopped by {exc}", file=sys.stderr)
        return 128 + exc.signum
    except BrokenPipeError as exc:
        if not _stdout_gone():  # another pipe or socket: not the reader's doing
            return _failed(exc)
        # the reader of stdout left (`wpt simulate ... | head`): end quietly, as a Unix tool
        # on SIGPIPE does, with nothing left for the interpreter to flush into the pipe
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except Exception as exc:
        return _failed(exc)


def _stdout_gone() -> bool:
    """stdout is a pipe whose reader has closed it (poll reports an error on it)."""
    import select

    try:
        p = select.poll()
        p.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & select.POLLERR for _, ev in p.poll(0))
    except (OSError, ValueError, AttributeError):  # no poll, or stdout not a file
        return False


def _failed(exc: Exception) -> int:
    """The exit status and the one line of an exception that ends a command (WPT_DEBUG:
    the traceback instead of an internal error's line)."""
    from wpt_service.cli.output import EXIT_INTERNAL, exit_status_of

    status = exit_status_of(exc)
    if status is not None:
        print(f"wpt: {exc}", file=sys.stderr)
        return status
    if os.environ.get("WPT_DEBUG"):
        raise exc
    print(
        f"wpt: internal error: {type(exc).__name__}: {exc} (a bug: please report it; "
        "WPT_DEBUG=1 shows the traceback)",
        file=sys.stderr,
    )
    return EXIT_INTERNAL


if __name__ == "__main__":
    raise SystemExit(main())
