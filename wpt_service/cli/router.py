"""`wpt router`: a Zenoh router for vehicles and services on other hosts."""

from __future__ import annotations

import argparse
import signal
from typing import Any

from wpt_service.cli.output import (
    EXIT_OK,
)
from wpt_service.cmdline.alive import EVERY_S, AliveFile


def cmd_router(args: argparse.Namespace) -> int:
    """A Zenoh router (a zenoh-python session in router mode) until SIGINT/SIGTERM."""
    import threading

    from wpt_service.links.zenoh_link import DEFAULT_ENDPOINT, make_config, open_session

    conf = make_config(args.zenoh_config, listen=[args.listen or DEFAULT_ENDPOINT], mode="router")
    session = open_session(conf)
    stop = threading.Event()
    stopped_by: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stopped_by.append(signum)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    print(f"wpt router: zenoh router {session.zid()} up", flush=True)
    alive = AliveFile.from_env()  # WPT_ALIVE_FILE: the container's health check
    alive.beat()
    while not stop.wait(EVERY_S):
        alive.beat()
    session.close()
    return 128 + stopped_by[0] if stopped_by else EXIT_OK


def register(sub: Any) -> None:
    """`wpt router` on the command's subparsers."""
    p = sub.add_parser(
        "router",
        examples=("wpt router --listen tcp/127.0.0.1:7447  # until Ctrl-C",),
        help="run a Zenoh router for vehicles and services on other hosts",
        description="A zenoh-python session in router mode. Default: listen on "
        "tcp/127.0.0.1:7447, no multicast scouting.",
    )
    p.add_argument("--zenoh-config", metavar="FILE", help="Zenoh's own JSON5 config")
    p.add_argument(
        "--listen",
        metavar="ENDPOINT",
        help="endpoint to listen on without a config file (default tcp/127.0.0.1:7447)",
    )
    p.set_defaults(func=cmd_router)
