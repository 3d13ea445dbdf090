"""What the simulated vehicle counts: reported by `wpt-sim --json` and its summary."""

from __future__ import annotations

from dataclasses import dataclass, field

from wpt_service.core.closed_loop import Series


@dataclass
class VehicleCounters:
    setpoints: int = 0
    setpoints_ignored: int = 0  # not armed, not OFFBOARD, or non-finite
    handler_errors: int = 0  # messages whose handling raised (logged and dropped)
    commands_denied: int = 0  # COMMAND_ACK with DENIED or UNSUPPORTED
    replies_throttled: int = 0  # answers not sent: the asker exceeded its reply budget
    requesters_refused: int = 0  # senders not remembered: MAX_REQUESTERS live ones already
    backlog_dropped: int = 0  # received in a burst beyond server.MAX_BACKLOG: not answered
    params_refused: int = 0  # PARAM_SET out of range
    setpoint_failsafes: int = 0  # FS_SETPOINT_T passed without a setpoint while controlled
    setpoints_foreign: int = 0  # setpoints from another than the controller holding OFFBOARD
    #: wall seconds from publishing a state to receiving the setpoint that answers it: a
    #: bounded Series (a day at 50 Hz is 4.3 million round trips), `appended` counts them all
    answer_latency: Series = field(default_factory=Series)
    unanswered: int = 0  # states not answered before the next step (once answers flow)
    commands: dict[int, int] = field(default_factory=dict)
