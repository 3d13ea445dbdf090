"""Signals held while numba compiles, then delivered: Ctrl-C never lands inside the compiler.

numba's compiler calls back into Python from LLVM (a ctypes callback notifies its object
cache). A signal handler that raises there ends in an "Exception ignored on calling ctypes
callback function" traceback and a kernel left half-built ("no compiled object yet"). A
kernel can compile at any first call, not only in the warm-up (`top_speed` runs the thrust
kernel while a mission is checked), so every handler a command installs is wrapped by
`held_while_compiling`: while numba's global compiler lock is held by this thread the signal
is recorded, and it is raised again when the outermost hold of the lock is released (numba
broadcasts the "numba:compiler_lock" event then, see numba.core.event). The handler in place
at that moment runs as for any signal.

This module imports nothing heavy: numba is looked up only if it is already loaded.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable
from typing import Any

Handler = Callable[[int, Any], None]

#: signals recorded while compiling, oldest first (delivered once, the first of them)
_held: list[int] = []
_listening: list[bool] = []


def compiling() -> bool:
    """True when this thread holds numba's global compiler lock (compiling or loading a
    kernel from the cache). False when numba is not loaded."""
    lock_module = sys.modules.get("numba.core.compiler_lock")
    if lock_module is None:
        return False
    return bool(lock_module.global_compiler_lock.is_locked())


def held_while_compiling(handler: Handler) -> Handler:
    """`handler`, run at once unless numba is compiling in this thread; then the signal is
    held and raised again when the compiler lock is released."""

    def guarded(signum: int, frame: Any) -> None:
        if compiling():
            _hold(signum)
            return
        handler(signum, frame)

    guarded.__doc__ = handler.__doc__
    return guarded


def _hold(signum: int) -> None:
    if not _held:
        _held.append(signum)
    if not _listening:
        _listen()
        _listening.append(True)


def _listen() -> None:
    """Register (once) numba's listener that delivers a held signal when the outermost hold of
    the compiler lock ends."""
    from numba.core import event

    class _DeliverAfterCompiling(event.Listener):
        def on_start(self, _event: event.Event) -> None:
            pass

        def on_end(self, _event: event.Event) -> None:
            main = threading.current_thread() is threading.main_thread()
            if not _held or not main or compiling():
                return
            signum = _held.pop()
            signal.raise_signal(signum)  # the handler now in place runs (and may raise) here

    event.register("numba:compiler_lock", _DeliverAfterCompiling())
