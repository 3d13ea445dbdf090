"""What `wpt run` is configured with (the configuration file's [service] and [guidance]
sections), its timing constants, and the phases it goes through."""

from __future__ import annotations

import enum
from dataclasses import dataclass

from wpt_service.core.estimator import EstimatorConfig
from wpt_service.core.guidance import DEFAULT_ACCEPTANCE_RADIUS_M, DEFAULT_SPEED_MPS

STALE_S = 0.25  # s of wall clock without ODOMETRY: no control, neutral setpoint
DEBUG_PERIOD_S = 0.2  # s of vehicle time between DEBUG_VECT reports
WAKE_AHEAD_S = 0.001  # and from this long before the next state is due (waking costs more)
BLOCK_WAKE_S = 0.05  # s: a blocking wait wakes at least this often (the link watch's resolution)
REREQUEST_AFTER_S = 1.0  # s without ODOMETRY: ask for the stream again
DIVERGED_AFTER_S = 1.0  # s of implausible samples only: the vehicle's state has diverged
ESTIMATE_GAP_S = 1.0  # s between samples after which the state estimate starts again
LINK_TIMEOUT_S = 10.0  # s without any frame from the vehicle: the run ends
SETUP_TIMEOUT_S = 60.0  # s each setup step is retried for
#: s for the first state after the rates are set: the stream must flow before we arm (a
#: lockstep vehicle steps every 0.5 s until it is flown, answered or not)
STREAM_WAIT_S = 3.0
MODEL_WAIT_S = 1.0  # s for the vehicle's WPT_MODEL (asked twice): a vehicle silent on it has none
MAX_TIME_JUMP_S = 60.0  # s: a sample this far ahead of the last good one (in a flowing
# stream, not after a silence) is not believed
#: a sample this close before the next control instant is that instant's: ODOMETRY carries
#: whole microseconds, and a real vehicle's stamps jitter by a few of them
INSTANT_TOLERANCE_S = 1e-5
RATE_WINDOW_S = 2.0  # s of vehicle time over which the ODOMETRY rate is checked
#: The vehicle's telemetry streams for ground stations that the service never reads (its
#: state is ODOMETRY): a fleet's links skip them on arrival where they can (Link.skip: over
#: Zenoh by key), undecoded: ~40 % of the frames each service was handed; and its services
#: decline them (`Service._decline_skipped`). One vehicle's `wpt run` reads them all, so
#: that its frames lost on the way are counted.
UNREAD_TELEMETRY = frozenset(
    {"ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ACTUATOR_CONTROL_TARGET"}
)
#: vehicle seconds of setpoints sent before asking for the control mode, beyond what the
#: profile says the autopilot needs (PX4: about a second)
PRESTREAM_MARGIN_S = 0.3


class Phase(enum.Enum):
    """Where the service is: each phase's work is one method of `Service`."""

    SETUP = "setup"  # find the vehicle, origin, mission, stream rate, arm and OFFBOARD
    FLYING = "flying"  # a control cycle per control instant of the vehicle's clock
    RECOVERING = "recovering"  # the vehicle left our control (restart, failsafe): set it up
    FINISHING = "finishing"  # thrust zero, fins neutral, HOLD, disarm
    DONE = "done"


class Flight(enum.Enum):
    """What one pass of the flight loop (`Service.fly_once`) leaves its caller to do."""

    ON = "on"  # flying: pass again
    LOST_CONTROL = "lost control"  # the vehicle left our control: `recover()`, then on
    OVER = "over"  # complete, ended early, or stopped: finish


@dataclass(frozen=True)
class ServiceSettings:
    """What `wpt run` is configured with besides the controller (the configuration file's
    [service] and [guidance] sections, wpt_service.cli.config)."""

    rate: float = 50.0  # Hz, control rate (of the vehicle's clock)
    heartbeat_timeout: float = 30.0  # s to wait for the vehicle's first HEARTBEAT
    setup_timeout: float = SETUP_TIMEOUT_S  # s each setup step is retried for
    link_timeout: float = LINK_TIMEOUT_S  # s of silence that ends the run
    #: s of vehicle time between status lines in flight (Service._status); 0: none
    status_every: float = 3600.0
    stale_after: float = STALE_S  # s of wall clock without ODOMETRY: neutral setpoint
    acceptance_radius: float = DEFAULT_ACCEPTANCE_RADIUS_M  # m, for items that give none
    end_of_mission: str = "stop"  # or "surface" first (missions.END_ACTIONS)
    #: m, turn anticipation (guidance.anticipate_turns); 0: the paper's switching
    turn_radius: float = 0.0
    #: u_d until a DO_CHANGE_SPEED: the mission file's cruise speed (a vehicle's mission does
    #: not carry one: flying the vehicle's own mission, the default)
    cruise_speed: float = DEFAULT_SPEED_MPS  # m/s
    #: the vehicle interface profile (wire.autopilots.PROFILES); None: as the vehicle says
    autopilot: str | None = None
    #: where the controller's model came from ("--vehicle", "the fleet file"); None: the
    #: default, which a vehicle must confirm (its WPT_MODEL, wire.vehicle_model)
    model_from: str | None = None
    #: the state estimator the controller flies on (core/estimator.py, with the
    #: navigation's noise figures); None: the telemetry itself
    estimator: EstimatorConfig | None = None
