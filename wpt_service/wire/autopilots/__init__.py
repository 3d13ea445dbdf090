"""Vehicle interface profiles, one module each, found through one registry (PROFILES).

Adding an autopilot: a module with a `PROFILE` and one line below.
"""

from __future__ import annotations

from wpt_service.wire.autopilots import ardupilot, px4, wpt
from wpt_service.wire.autopilots.profile import AutopilotProfile
from wpt_service.wire.codec import Message, mavlink

PROFILES: dict[str, AutopilotProfile] = {
    p.name: p for p in (wpt.PROFILE, px4.PROFILE, ardupilot.PROFILE)
}


class UnknownAutopilotError(ValueError):
    """A vehicle no profile recognises: nothing but requests may be sent to it."""


def autopilot_name(mav_autopilot: int) -> str:
    """A HEARTBEAT's autopilot as a user knows it: "PX4 (MAV_AUTOPILOT 12)", or the
    enum's name for one no profile flies ("MAV_AUTOPILOT_PPZ (MAV_AUTOPILOT 9)")."""
    for profile in PROFILES.values():
        if profile.mav_autopilot == mav_autopilot and profile.interface_tag is None:
            return f"{profile.title} (MAV_AUTOPILOT {mav_autopilot})"
    entry = mavlink.enums["MAV_AUTOPILOT"].get(mav_autopilot)
    name = entry.name if entry is not None else "an unknown autopilot"
    return f"{name} (MAV_AUTOPILOT {mav_autopilot})"


def identify(heartbeat: Message, version: Message | None = None) -> AutopilotProfile:
    """The profile of the vehicle that sent this HEARTBEAT (and AUTOPILOT_VERSION, when the
    profile needs its interface tag)."""
    for profile in PROFILES.values():
        if heartbeat.autopilot != profile.mav_autopilot:
            continue
        if (
            profile.interface_tag is not None
            and version is not None
            and bytes(version.flight_custom_version) != profile.interface_tag
        ):
            continue
        return profile
    raise UnknownAutopilotError(
        f"HEARTBEAT autopilot {autopilot_name(heartbeat.autopilot)}, type {heartbeat.type}"
    )


__all__ = ["PROFILES", "AutopilotProfile", "UnknownAutopilotError", "identify"]
