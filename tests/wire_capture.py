"""The frames of a deterministic flight (tests/simworld.py: a service and a simulated vehicle
on a simulated clock), every datagram both ways, by kind and sender: how many, and a digest of
each frame but its sequence number and checksum (the checksum covers the sequence number).

`python -m tests.wire_capture` writes tests/data/wire_frames.json, the capture that
tests/test_wire_frames.py holds today's frames to.
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
from collections import Counter, defaultdict
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from sim_vehicle.vehicle import SimVehicle
from tests.simworld import SimWorld
from wpt_service.core.controller import default_config
from wpt_service.core.model import load_vehicle
from wpt_service.core.plant import Environment, PlantState
from wpt_service.links import memory
from wpt_service.service.daemon import Service
from wpt_service.wire.autopilots import PROFILES
from wpt_service.wire.missions import read_plan

ROOT = Path(__file__).resolve().parent.parent
CAPTURE = ROOT / "tests" / "data" / "wire_frames.json"
FLIGHT_S = 60.0  # s of vehicle time
CAPTURED = ("wpt", "px4", "ardupilot")


def host_cpu() -> str:
    """The CPU numba compiles for: floating point, and so the frames, may differ on another."""
    import llvmlite.binding as llvm

    return f"{platform.machine()} {llvm.get_host_cpu_name()}"


def capture(profile: str) -> dict[str, list]:
    """{"KIND from SYSTEM": [frames, digest]} of a FLIGHT_S flight of the case study."""
    digests: defaultdict[str, hashlib._Hash] = defaultdict(hashlib.sha256)
    counts: Counter[str] = Counter()
    parsers: dict[object, mavlink.MAVLink] = {}
    plain_send = memory.MemoryTransport.send

    def send(self: memory.MemoryTransport, data: bytes, topic: str = "") -> None:
        parser = parsers.setdefault(self.name, mavlink.MAVLink(None))
        parser.robust_parsing = True
        for m in parser.parse_buffer(bytes(data)) or []:
            frame = bytes(m.get_msgbuf())
            key = f"{m.get_type()} from {m.get_srcSystem()}"
            digests[key].update(frame[0:4] + frame[5:-2])  # not the sequence, not the CRC
            counts[key] += 1
        plain_send(self, data, topic)

    veh = load_vehicle("nps-auv2")
    plan = read_plan(ROOT / "missions" / "case_study.plan")
    env = Environment((100.0, 100.0, 100.0, 0.0, 0.0, 0.0))
    world = SimWorld(SimVehicle(veh, env, origin=plan.home[0:2], profile=PROFILES[profile]))
    world.vehicle.state = PlantState(nu=(1.5, 0, 0, 0, 0, 0))
    svc = Service(world.link, veh, default_config(veh), plan.items, out=lambda s: None,
                  clock=world.clock)  # fmt: skip
    end = world.clock.now() + FLIGHT_S

    def on_step(w: SimWorld) -> None:
        if w.clock.now() >= end:
            svc.stop()

    world.on_step = on_step
    memory.MemoryTransport.send = send  # type: ignore[method-assign]
    try:
        svc.run()
    finally:
        memory.MemoryTransport.send = plain_send  # type: ignore[method-assign]
    return {k: [counts[k], digests[k].hexdigest()] for k in sorted(counts)}


def main() -> None:
    doc = {"cpu": host_cpu(), "flight_s": FLIGHT_S,
           "profiles": {p: capture(p) for p in CAPTURED}}  # fmt: skip
    CAPTURE.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {CAPTURE} ({doc['cpu']})", file=sys.stderr)


if __name__ == "__main__":
    main()
