"""Names of the bundled choices and the limits the CLI checks its arguments against, without
numpy (importing this module loads no numerical library)."""

VEHICLE_NAMES = ("nps-auv2", "remus100", "lauv")
DEFAULT_VEHICLE = "nps-auv2"


class VehicleFileError(ValueError):
    """A vehicle data file is missing a number, a unit or a source, or breaks assumption (3)."""


#: The controller's algebraic-loop resolutions (see wpt_service.core.controller).
LOOP_RESOLUTIONS = ("exact", "actuator")


#: How far from its origin the local NED frame is used, m. The plant and the controller work
#: in the origin's tangent plane; at 100 km it lies 0.8 km above the surface (d^2 / 2R) and
#: distorts distances by ~0.01 %; beyond, the local frame stops being a fair picture.
MAX_LOCAL_RANGE_M = 100e3

#: [guidance] turn_radius_m = "auto": anticipate the turns with the vehicle's own full-rudder
#: turning radius (core/manoeuvres.py, resolve_turn_radius)
TURN_RADIUS_AUTO = "auto"
