"""What every `wpt` command shares on its way out: the exit statuses, and the JSON writer
(with `--json -`, standard output carries the JSON alone), and the kernels' warm-up before a
command talks to anyone. Its own module so that the subcommands' modules (fleet_run,
vehicle_check, ...) and main import it without importing each other."""

from __future__ import annotations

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
EXIT_INTERNAL = 70  # a bug (sysexits EX_SOFTWARE): one line, the traceback with WPT_DEBUG=1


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
