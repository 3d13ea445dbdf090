"""`wpt-sim`'s entry point. SIGINT and SIGTERM are caught before anything heavy is imported
(numpy, numba, pymavlink: about 0.4 s), so an interrupt at any instant ends with one line,
not a traceback. The command itself is sim_vehicle.command."""

from __future__ import annotations

import argparse
import signal
import sys

from wpt_service.cmdline.compile_guard import held_while_compiling
from wpt_service.cmdline.kernel_cache import CacheUnusableError, usable_cache


class _StoppedEarly(BaseException):
    """SIGINT/SIGTERM before the command installed its own handlers."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _stop_early(signum: int, _frame: object) -> None:
    raise _StoppedEarly(signum)


def main(argv: list[str] | None = None) -> int:
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, held_while_compiling(_stop_early))
    try:
        usable_cache()  # before numba is imported: a read-only image, any uid
    except CacheUnusableError as exc:
        print(f"wpt-sim: {exc}", file=sys.stderr)
        return 2
    try:
        from sim_vehicle.command import main as command

        return command(argv)
    except _StoppedEarly as exc:
        name = signal.Signals(exc.signum).name
        print(f"wpt-sim: stopped by {name} before serving", file=sys.stderr)
        return 128 + exc.signum


def build_parser() -> argparse.ArgumentParser:
    """wpt-sim's argument parser (for the docs' CLI reference)."""
    from sim_vehicle.command import build_parser as parser

    return parser()


if __name__ == "__main__":
    raise SystemExit(main())
