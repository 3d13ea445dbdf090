"""`wpt compile`: every numba kernel into the cache now."""

from __future__ import annotations

import argparse
from typing import Any

from wpt_service.cli.output import EXIT_OK


def cmd_compile(args: argparse.Namespace) -> int:
    """Compile every kernel into numba's cache now (make runs this after installing)."""
    from wpt_service.cmdline.warmup import cache_is_cold, warm_up

    cold = cache_is_cold()
    if cold:
        print("wpt compile: compiling kernels, first run only (10-30 s) ...", flush=True)

    def tick(text: str) -> None:
        if not text.startswith("compiling") and not text.startswith("done"):
            print(f"wpt compile: still compiling: {text.rstrip(' .')}", flush=True)

    w = warm_up("all", tick if cold else None)
    if w.compiled:
        what = f"compiled {w.compiled} kernel specialisations in {w.seconds:.1f} s"
    else:
        what = f"all {w.kernels} kernels were compiled already (loaded in {w.seconds:.1f} s)"
    print(f"wpt compile: {what}; cache: {w.cache_dir or 'none (NUMBA_DISABLE_JIT)'}")
    return EXIT_OK


def register(sub: Any) -> None:
    """`wpt compile` on the command's subparsers."""
    p = sub.add_parser(
        "compile",
        examples=("wpt compile  # once after installing, so that the first flight does not wait",),
        help="compile the numeric kernels into numba's cache",
        description="Compile every numba kernel now (10-30 s), so that no "
        "command compiles on its first run. make runs it after installing; the "
        "cache is NUMBA_CACHE_DIR if set, else __pycache__ beside the modules.",
    )
    p.set_defaults(func=cmd_compile)
