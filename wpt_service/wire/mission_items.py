"""A MAVLink mission item as the files and the protocol carry it, the frames its coordinates
may be in, and the error a mission that cannot be flown raises: what the mission files
(missions.py) and the fence and rally points (fence.py) share, defined once below both."""

from __future__ import annotations

from dataclasses import dataclass

# MAV_FRAME ids (common.xml)
MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_FRAME_MISSION = 2
GLOBAL_FRAMES = {
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
}
#: Mission item parameters travel as float32 (MISSION_ITEM_INT param1-4, z).
FLOAT32_MAX = 3.4028234663852886e38


class MissionFileError(ValueError):
    """A mission file that cannot be flown: the message names the file, item and problem."""


@dataclass(frozen=True)
class MissionItem:
    """One MAVLink mission item (the fields of MISSION_ITEM_INT, coordinates in degrees)."""

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    lat: float = 0.0  # deg
    lon: float = 0.0  # deg
    alt: float = 0.0  # m, relative to home: negative is depth
    autocontinue: bool = True
    current: bool = False
