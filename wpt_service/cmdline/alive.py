"""Proof that a loop is alive, for a container's health check: a file touched once a second.

With `WPT_ALIVE_FILE` set (the image sets /tmp/wpt.alive), `wpt run` touches it from its
control cycles, `wpt-sim` from its serving loop and `wpt router` while it routes, at most once
per `EVERY_S` of wall time (one `os.utime`, ~5 us). The image's HEALTHCHECK only compares the
file's age with the clock in the shell (no Python, no numba): a loop that stops cycling makes
the file older than `STALE_S` and the container unhealthy. Unset, nothing is written.
"""

from __future__ import annotations

import logging
import os
import time

log = logging.getLogger(__name__)

#: the environment variable naming the file
ENV = "WPT_ALIVE_FILE"
#: s of wall time between two touches of the file
EVERY_S = 1.0
#: s: the age the image's health check calls stale (docker/Dockerfile's HEALTHCHECK)
STALE_S = 3


class AliveFile:
    """Touches `path` at most every `every_s` of wall time; a path it cannot write is said
    once (a warning) and then left alone. `path=None`: does nothing."""

    def __init__(self, path: str | None, every_s: float = EVERY_S) -> None:
        self.path = path or None
        self.every_s = every_s
        self._next = 0.0

    @classmethod
    def from_env(cls) -> AliveFile:
        return cls(os.environ.get(ENV))

    def beat(self, now: float | None = None) -> None:
        """The loop is alive at `now` (time.monotonic(), read here if not given)."""
        if self.path is None:
            return
        now = time.monotonic() if now is None else now
        if now < self._next:
            return
        self._next = now + self.every_s
        try:
            os.utime(self.path)
        except FileNotFoundError:
            self._create()
        except OSError as exc:
            self._give_up(exc)

    def _create(self) -> None:
        assert self.path is not None
        try:
            with open(self.path, "a"):
                pass
        except OSError as exc:
            self._give_up(exc)

    def _give_up(self, exc: OSError) -> None:
        log.warning("%s=%s cannot be written (%s): no health signal", ENV, self.path, exc)
        self.path = None
