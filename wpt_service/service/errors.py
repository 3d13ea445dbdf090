"""What can end `wpt run`: setup refused or failed, the flight ended early."""

from __future__ import annotations


class ServiceError(RuntimeError):
    """The vehicle refused a command or a setup step failed."""


class VehicleBusyError(ServiceError):
    """Another controller holds the vehicle (armed, OFFBOARD): nothing was sent to it."""


class ModelMismatchError(VehicleBusyError):
    """The vehicle says it is another model than the one the controller would fly, or a live
    vehicle does not say and no model was given (bad input: nothing was sent)."""


class MissionRangeError(ServiceError):
    """The mission cannot be flown in the vehicle's local frame (bad input: nothing sent)."""


class ServiceStoppedError(ServiceError):
    """stop() was called during setup (a fleet's SIGINT/SIGTERM): nothing more is tried."""


class FlightEndedError(RuntimeError):
    """The flight ended without completing: the vehicle was lost or its state diverged."""


class NoProgressError(FlightEndedError):
    """The progress watch ended a flight that went nowhere (core/progress.py): no closer to the
    active way-point for its patience, above the surface, or below the depth envelope."""


class SafetyBreachError(FlightEndedError):
    """The flight was aborted: the vehicle left the fence or went below the maximum depth."""
