"""`wpt-sim --foxglove`: the simulated vehicle as the simulator knows it (the truth: its pose,
its actuators' state, the disturbance w it applies, the mission, fence and mode it holds),
through the viewer the service uses (wpt_service/view/flight_view.py)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from sim_vehicle.vehicle import SimVehicle
from wpt_service.core.guidance import Waypoint
from wpt_service.view.cycle import Cycle
from wpt_service.view.geometry import fence_zones
from wpt_service.wire.codec import Message
from wpt_service.wire.missions import Mission, MissionItem, prepare_flight

if TYPE_CHECKING:
    from wpt_service.view.flight_view import FlightView


class SimView:
    """After each plant step (`step`): the vehicle's state to `view`, the mission and fence
    again when they change, a note at each change of mode or arming and for each event the
    step raised (failsafes, STATUSTEXT)."""

    def __init__(self, view: FlightView, vehicle: SimVehicle) -> None:
        self.view, self.vehicle = view, vehicle
        view.origin = vehicle.origin
        self._mode: tuple[bool, int] | None = None
        self._plans: tuple[object, object] | None = None  # the mission and fence shown
        self._waypoints: list[Waypoint] = []

    def _waypoints_of(self, items: Sequence[MissionItem]) -> list[Waypoint]:
        v = self.vehicle
        plan = v.profile.from_vehicle(items)
        if not plan:
            return []
        try:
            mission = Mission(items=tuple(plan), home=(v.origin[0], v.origin[1], 0.0))
            return list(prepare_flight(mission, v.origin).waypoints)
        except ValueError:  # MissionFileError among them
            return []  # a mission the vehicle holds but no flight could be made of

    def _active(self) -> int:
        """The way-point of the vehicle's current mission item (MISSION_CURRENT)."""
        current = self.vehicle.mission.current - self.vehicle.profile.seq_offset
        for i, wp in enumerate(self._waypoints):
            if wp.seq >= current:
                return i
        return len(self._waypoints)

    def step(self, events: Sequence[Message] = ()) -> None:
        v, view = self.vehicle, self.view
        t = v.state.t
        for m in events:
            if m.get_type() == "STATUSTEXT":
                text = m.text.decode() if isinstance(m.text, bytes) else m.text
                view.note(text, m.severity, t=t, name="vehicle")
        mode = (v.armed, v.mode)
        if mode != self._mode:
            self._mode = mode
            state = "armed" if v.armed else "disarmed"
            view.note(f"mode {v.profile.mode_name(v.mode)}, {state}", t=t, name="vehicle")
        plans = (v.mission.mission, v.fence)
        shown = self._plans
        if shown is None or plans[0] is not shown[0] or plans[1] is not shown[1]:
            self._plans = plans
            self._waypoints = self._waypoints_of(v.mission.mission)
            view.mission(v.state.eta, self._waypoints, fence_zones(v.envelope.fence), t=t)
        if not view.due(t):
            return
        s = v.state
        view.cycle(
            Cycle(
                t=t,
                eta=tuple(s.eta),
                waypoint=self._active(),
                u=s.nu[0],
                u_d=None,
                actuators=(s.rpm, s.rudder, s.dive),
                w=tuple(float(x) for x in v.env.disturbance),
                source="actual",
            )
        )
