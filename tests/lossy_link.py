"""A UDP proxy for the tests (not the product): it sits between a client and a vehicle and
drops, duplicates, reorders and delays datagrams with set probabilities, from a seed.

    with LossyLink(("127.0.0.1", sim.port), loss=0.05, seed=1) as link:
        wpt run --connect udpout:127.0.0.1:{link.port}

Each datagram, either way, is dropped with probability `loss`; otherwise it is sent after
`delay` ± `jitter` s (uniform), a copy is sent too with probability `dup`, and with
probability `reorder` it is held back `reorder_s` longer, so that the next ones overtake it.
One thread; bounded: at most MAX_HELD datagrams wait (beyond, they are dropped and counted).
"""

from __future__ import annotations

import contextlib
import heapq
import random
import select
import socket
import threading
import time
from dataclasses import dataclass, field

Address = tuple[str, int]
MAX_HELD = 10_000


@dataclass
class Counts:
    passed: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0


@dataclass
class LossyLink:
    vehicle: Address
    loss: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    jitter: float = 0.0
    reorder_s: float = 0.03
    seed: int = 0
    counts: Counts = field(default_factory=Counts)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the client's side
        self._front.bind(("127.0.0.1", 0))
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the vehicle's side
        self._back.bind(("127.0.0.1", 0))
        self._client: Address | None = None
        self._held: list[tuple[float, int, socket.socket, bytes, Address]] = []
        self._n = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-link", daemon=True)

    @property
    def port(self) -> int:
        """Where the client connects (udpout:127.0.0.1:PORT)."""
        return self._front.getsockname()[1]

    def __enter__(self) -> LossyLink:
        self._thread.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self._stop.set()
        self._thread.join(5)
        self._front.close()
        self._back.close()

    def _schedule(self, sock: socket.socket, data: bytes, to: Address, now: float) -> None:
        r = self._rng
        if r.random() < self.loss:
            self.counts.dropped += 1
            return
        copies = 2 if r.random() < self.dup else 1
        self.counts.duplicated += copies - 1
        late = self.reorder_s if r.random() < self.reorder else 0.0
        self.counts.reordered += late > 0
        for _ in range(copies):
            if len(self._held) >= MAX_HELD:
                self.counts.dropped += 1
                continue
            at = now + max(0.0, self.delay + r.uniform(-self.jitter, self.jitter)) + late
            self._n += 1
            heapq.heappush(self._held, (at, self._n, sock, data, to))
        self.counts.passed += 1

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            while self._held and self._held[0][0] <= now:
                _, _, sock, data, to = heapq.heappop(self._held)
                with contextlib.suppress(OSError):  # the client went away
                    sock.sendto(data, to)
            wait = 0.05 if not self._held else max(0.0, min(0.05, self._held[0][0] - now))
            ready, _, _ = select.select([self._front, self._back], [], [], wait)
            now = time.monotonic()
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if sock is self._front:
                    self._client = addr
                    self._schedule(self._back, data, self.vehicle, now)
                elif self._client is not None:
                    self._schedule(self._front, data, self._client, now)
