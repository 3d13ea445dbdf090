"""What the simulated vehicle stores of its plans: the mission, the fence and the rally points,
each its own MissionServer (MAVLink's mission protocol with mission_type,
https://mavlink.io/en/services/mission.html), each item checked against this vehicle before it
is stored, and the geofence action's envelope that the fence and the depth rating make."""

from __future__ import annotations

from wpt_service.core.model import Vehicle
from wpt_service.wire.codec import mavlink
from wpt_service.wire.fence import (
    MISSION_TYPE_FENCE,
    MISSION_TYPE_RALLY,
    Envelope,
    Fence,
    fence_from_items,
    fence_item_problem,
    fence_items_problem,
    fence_range_problem,
    rally_item_problem,
    rally_items_problem,
)
from wpt_service.wire.geodesy import range_problem, to_ned
from wpt_service.wire.mission_commands import Item, VehicleEnvelope, vehicle_problem
from wpt_service.wire.mission_protocol import MissionServer
from wpt_service.wire.missions import MissionItem, item_problem

Problem = tuple[int, str] | None


class PlanStores:
    """The mission, fence and rally servers of one vehicle (system, component) whose local
    frame is about `origin`; a mission server answers for all three types."""

    def __init__(
        self,
        system: int,
        component: int,
        veh: Vehicle,
        origin: tuple[float, float],
        top_speed: float,
        seabed: float,
    ) -> None:
        self.veh, self.origin = veh, origin
        #: what this vehicle allows of a mission (each command's own check, as the file
        #: readers make it): its top speed, its depth rating, its local frame, the seabed
        self.allows = VehicleEnvelope(
            top_speed, veh.limits.max_depth, veh.name, self._out_of_range, seabed, veh.hull_height
        )
        self.mission = MissionServer(system, component, validate=self.item_problem)
        self.fence_server = MissionServer(
            system,
            component,
            validate=self._fence_item_problem,
            mission_type=MISSION_TYPE_FENCE,
            validate_all=fence_items_problem,
            name="fence",
        )
        self.rally_server = MissionServer(
            system,
            component,
            validate=self._rally_item_problem,
            mission_type=MISSION_TYPE_RALLY,
            validate_all=rally_items_problem,
            name="rally points",
        )
        self.mission.add_type(self.fence_server)
        self.mission.add_type(self.rally_server)
        self.fence_server.on_change = self.fence_changed
        self.fence = Fence()
        #: the geofence action's envelope: the uploaded fence and the vehicle file's max_depth
        self.envelope = Envelope(max_depth=veh.limits.max_depth)

    def _out_of_range(self, item: Item) -> str | None:
        n, e, _ = to_ned(item.lat, item.lon, item.alt, self.origin)
        return range_problem(n, e, "way-point", self.origin)  # a STATUSTEXT: 50 characters

    def item_problem(self, item: MissionItem) -> Problem:
        """The file readers' rules, then this vehicle's own: a speed it can reach, a depth it
        is rated for and clear of the seabed, way-points inside its local frame."""
        problem = item_problem(item)
        if problem is not None:
            return problem
        return vehicle_problem(item, self.allows)

    def _fence_item_problem(self, item: MissionItem) -> Problem:
        problem = fence_item_problem(item)
        if problem is None and (text := fence_range_problem(item, self.origin)) is not None:
            return mavlink.MAV_MISSION_INVALID_PARAM5_X, text
        return problem

    def _rally_item_problem(self, item: MissionItem) -> Problem:
        problem = rally_item_problem(item)
        if problem is None and (text := fence_range_problem(item, self.origin)) is not None:
            return mavlink.MAV_MISSION_INVALID_PARAM5_X, text
        return problem

    def fence_changed(self) -> None:
        self.fence = fence_from_items(self.fence_server.mission)  # validated on upload
        self.envelope = Envelope(self.fence.local(self.origin), self.veh.limits.max_depth)
