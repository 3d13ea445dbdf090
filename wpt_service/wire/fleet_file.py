"""Fleet files: the vehicles of a fleet, each with its identity, address and mission.

One TOML file serves both sides: `wpt-sim --fleet FILE` simulates every vehicle in it (each
starting at its mission's home, in a local frame centred there), and `wpt run --fleet FILE`
flies each vehicle's mission. Keys of a `[[vehicle]]` table (docs/fleet.md):

- `id` (required): letters, digits, - or _; the vehicle's Zenoh key id (wpt/v1/vehicle/ID)
  and its name in every line of output
- `mission` (required): a .plan or QGC WPL 110 file, relative to the fleet file
- `system_id`: the vehicle's MAVLink system id, 1..254 (default 1 + the table's index)
- `udp`: the vehicle's UDP address HOST:PORT: wpt-sim binds it, wpt run sends to it
  (default 127.0.0.1:(14561 + the table's index))
- `start`: [lat, lon] in deg, where the simulated vehicle starts (default: the mission's home)
- `vehicle`: the vehicle model, a bundled name or a vehicle file (default: the command's
  --vehicle)

Read strictly: an unknown key, a duplicate id, system id or address, or a bad mission names
the file, the vehicle and what is wrong (FleetFileError); nothing is flown.
"""

from __future__ import annotations

import os
import socket
from dataclasses import dataclass
from pathlib import Path

from wpt_service.core.input_file import read_toml
from wpt_service.wire.contract import vehicle_id_ok
from wpt_service.wire.geodesy import latlon_problem
from wpt_service.wire.missions import Mission, MissionFileError, read_mission

MAX_VEHICLES = 254  # MAVLink system ids 1..254 (255 is the ground stations')
FIRST_UDP_PORT = 14561
KEYS = frozenset({"id", "mission", "system_id", "udp", "start", "vehicle"})


class FleetFileError(ValueError):
    """A fleet file that cannot be flown: names the file, the vehicle and the problem."""


@dataclass(frozen=True)
class FleetVehicle:
    id: str
    mission_path: Path
    mission: Mission
    system_id: int
    udp: tuple[str, int]  # (host, port)
    start: tuple[float, float]  # deg, at the surface
    vehicle: str | None  # model name or file; None: the command's --vehicle

    @property
    def home(self) -> tuple[float, float]:
        return (self.mission.home[0], self.mission.home[1])


def id_problem(vehicle_id: object) -> str | None:
    if not isinstance(vehicle_id, str) or not vehicle_id:
        return "id must be a non-empty string"
    if not vehicle_id_ok(vehicle_id):
        return f"id {vehicle_id!r} must be letters, digits, - or _"
    return None


def _udp(value: object, where: str) -> tuple[str, int]:
    if not isinstance(value, str):
        raise FleetFileError(f"{where}: udp must be a string HOST:PORT")
    host, sep, port = value.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise FleetFileError(f"{where}: udp {value!r} is not HOST:PORT with a port 1..65535")
    return (host, int(port))


def _start(start: object, where: str) -> tuple[float, float]:
    if (
        not isinstance(start, list)
        or len(start) != 2
        or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in start)
    ):
        raise FleetFileError(f"{where}: start must be [lat, lon] in degrees")
    problem = latlon_problem(float(start[0]), float(start[1]))
    if problem is not None:
        raise FleetFileError(f"{where}: start: {problem}")
    return (float(start[0]), float(start[1]))


def _vehicle(table: object, index: int, path: Path) -> FleetVehicle:
    where = f"{path}: vehicle {index + 1}"
    if not isinstance(table, dict):
        raise FleetFileError(f"{where}: must be a [[vehicle]] table")
    problem = id_problem(table.get("id"))
    if problem is not None:
        raise FleetFileError(f"{where}: {problem}")
    where = f"{path}: vehicle {table['id']!r}"
    unknown = sorted(set(table) - KEYS)
    if unknown:
        raise FleetFileError(
            f"{where}: unknown key {unknown[0]!r} (keys: {', '.join(sorted(KEYS))})"
        )
    if not isinstance(table.get("mission"), str):
        raise FleetFileError(f"{where}: mission (a file name) is required")
    # absolute, but as the user named it: a symlink is not followed (its errors name the link)
    mission_path = Path(os.path.abspath(path.parent / table["mission"]))
    try:
        mission = read_mission(mission_path)
    except MissionFileError as exc:
        raise FleetFileError(f"{where}: {exc}") from None
    system_id = table.get("system_id", 1 + index)
    if isinstance(system_id, bool) or not isinstance(system_id, int):
        raise FleetFileError(f"{where}: system_id must be an integer 1..{MAX_VEHICLES}")
    if not 1 <= system_id <= MAX_VEHICLES:
        raise FleetFileError(f"{where}: system_id {system_id} is outside 1..{MAX_VEHICLES}")
    udp = _udp(table.get("udp", f"127.0.0.1:{FIRST_UDP_PORT + index}"), where)
    start = _start(table.get("start", [mission.home[0], mission.home[1]]), where)
    model = table.get("vehicle")
    if model is not None and not isinstance(model, str):
        raise FleetFileError(f"{where}: vehicle must be a name or a file")
    if model is not None and model.endswith(".toml"):
        model = os.path.abspath(path.parent / model)
    return FleetVehicle(
        table["id"],
        mission_path,
        mission,
        system_id,
        udp,
        start,
        model,
    )


def _resolved(v: FleetVehicle, path: Path) -> str:
    """The vehicle's UDP address as the socket will bind it (localhost and 127.0.0.1 are one
    address): IP:PORT, resolved through the system's resolver (/etc/hosts for names)."""
    host, port = v.udp
    try:
        infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    except (OSError, UnicodeError) as exc:
        raise FleetFileError(
            f"{path}: vehicle {v.id!r}: udp host {host!r} does not resolve ({exc})"
        ) from None
    return f"{infos[0][4][0]}:{port}"


def read_fleet(path: Path) -> list[FleetVehicle]:
    """The vehicles of a fleet file, checked (FleetFileError naming what is wrong)."""
    _, doc = read_toml(path, "a fleet file (TOML)", error=FleetFileError)
    unknown = sorted(set(doc) - {"vehicle"})
    if unknown:
        raise FleetFileError(f"{path}: unknown section {unknown[0]!r} (only [[vehicle]])")
    tables = doc.get("vehicle")
    if not isinstance(tables, list) or not tables:
        raise FleetFileError(f"{path}: no [[vehicle]] tables")
    if len(tables) > MAX_VEHICLES:
        raise FleetFileError(f"{path}: {len(tables)} vehicles; at most {MAX_VEHICLES}")
    fleet = [_vehicle(t, i, path) for i, t in enumerate(tables)]
    for what, key in (
        ("id", lambda v: v.id),
        ("system_id", lambda v: v.system_id),
        ("udp", lambda v: _resolved(v, path)),
    ):
        seen: dict[object, str] = {}
        for v in fleet:
            k = key(v)
            if k in seen:
                shown = repr(k)
                if what == "udp" and f"{v.udp[0]}:{v.udp[1]}" != k:
                    shown = f"'{v.udp[0]}:{v.udp[1]}' ({k})"
                raise FleetFileError(
                    f"{path}: vehicle {v.id!r}: {what} {shown} is also that of vehicle {seen[k]!r}"
                )
            seen[k] = v.id
    return fleet
